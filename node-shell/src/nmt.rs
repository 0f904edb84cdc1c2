//! The NMT-like state machine: communication state (initialising, pre-operational,
//! operational, stopped), drive state (disabled, enabled, quick stop, fault) and the
//! latched faults that move the drives to their safe state.

use embedded_can::Frame;
use protocol::Message;
use protocol::messages::{DriveState, EmergencyStop, Faults, NmtCommand, NodeState, StopReason};

use crate::{Application, Node};

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    /// Latch faults and go to the safe state.
    pub fn raise_fault(&mut self, faults: Faults) {
        self.faults.insert(faults);
        if self.drive != DriveState::Fault {
            self.drive = DriveState::Fault;
            self.app.enter_safe_state(self.faults);
        }
    }

    /// Raise an emergency stop on the bus (from the node) and go safe.
    pub fn emergency_stop(&mut self, faults: Faults) {
        self.raise_fault(faults.union(Faults::EMERGENCY_STOP));
        self.send(&Message::EmergencyStop(EmergencyStop {
            reason: StopReason::NodeFault(self.faults),
        }));
    }

    pub(crate) fn on_nmt(&mut self, cmd: NmtCommand, now_us: u64) {
        match cmd {
            NmtCommand::Reset => {
                // A restart is not a clear: latched faults (an emergency stop above
                // all) stay until an explicit ClearFaults.
                self.disable(Faults::NONE);
                self.boot_us = None;
                self.state = NodeState::Initialising;
            }
            NmtCommand::EnterPreOperational => self.state = NodeState::PreOperational,
            NmtCommand::EnterOperational => {
                if self.faults.is_empty() {
                    self.state = NodeState::Operational;
                }
            }
            NmtCommand::Stop => {
                self.disable(Faults::NONE);
                self.state = NodeState::Stopped;
            }
            NmtCommand::EnableDrives => {
                if self.faults.is_empty() && self.state != NodeState::Stopped {
                    match self.app.enable_drives() {
                        Ok(()) => self.drive = DriveState::Enabled,
                        Err(f) => self.raise_fault(f),
                    }
                }
            }
            NmtCommand::DisableDrives => self.disable(Faults::NONE),
            NmtCommand::ClearFaults => {
                self.faults = Faults::NONE;
                if self.drive == DriveState::Fault {
                    self.drive = DriveState::Disabled;
                }
            }
        }
        // State changes are visible at once, not only at the next period.
        self.send_heartbeat(now_us);
    }

    pub(crate) fn disable(&mut self, faults: Faults) {
        if self.drive == DriveState::Enabled || self.drive == DriveState::QuickStop {
            self.app.enter_safe_state(faults);
        }
        if self.drive != DriveState::Fault {
            self.drive = DriveState::Disabled;
        }
    }
}
