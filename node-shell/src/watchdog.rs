//! Host liveness: while the node is operational or its drives are enabled, no host
//! message for `host_timeout_ms` latches `Faults::HEARTBEAT_LOSS` and drops the node
//! to pre-operational (the drives go to their safe state).
//!
//! Only a host message that reassembled and decoded feeds the watchdog: frames of
//! other nodes, garbage, broken transfers and undecodable payloads do not, so noise
//! on the bus cannot keep a board "supervised" after its host died. A second sender
//! of well-formed messages still can; the bus is trusted for that (see SECURITY.md).

use embedded_can::Frame;
use protocol::messages::{DriveState, Faults, NodeState};

use crate::{Application, Node};

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    pub(crate) fn watchdog_armed(&self) -> bool {
        self.state == NodeState::Operational || self.drive == DriveState::Enabled
    }

    /// A decoded host message arrived at `now_us`.
    pub(crate) fn host_seen(&mut self, now_us: u64) {
        self.last_host_us = now_us;
    }

    /// Latch the host loss when the host has been silent past its timeout.
    pub(crate) fn check_host(&mut self, now_us: u64) {
        let timeout_us = self.config.host_timeout_ms as u64 * 1000;
        if self.watchdog_armed() && now_us.saturating_sub(self.last_host_us) > timeout_us {
            self.raise_fault(Faults::HEARTBEAT_LOSS);
            self.state = NodeState::PreOperational;
        }
    }
}
