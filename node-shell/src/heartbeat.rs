//! The heartbeat: state, drive state, uptime, faults and upload trust, every
//! `heartbeat_period_ms` and at once when the drive state changes (with a bus
//! telemetry line when the controller reported new receive overruns). A drive change
//! is announced [`DRIVE_CHANGE_REPEATS`] more times, [`DRIVE_CHANGE_REPEAT_US`] apart:
//! the host times how fast the boards went safe after a stop from that heartbeat, and
//! one lost frame (a host's full receive queue) must not make it wait a whole period.

use embedded_can::Frame;
use protocol::Message;
use protocol::messages::Heartbeat;

use crate::{Application, Node};

/// Heartbeats sent after the first one that announced a drive change.
pub const DRIVE_CHANGE_REPEATS: u8 = 2;
/// Time between the repeats of a drive-change heartbeat, us.
pub const DRIVE_CHANGE_REPEAT_US: u64 = 10_000;

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    pub(crate) fn heartbeat(&self, now_us: u64) -> Heartbeat {
        let uptime_us = now_us.saturating_sub(self.boot_us.unwrap_or(now_us));
        Heartbeat {
            state: self.state,
            drive: self.drive,
            uptime_s: (uptime_us / 1_000_000) as u32,
            faults: self.faults,
            trust: self.config.upload_keys.trust(),
        }
    }

    pub(crate) fn send_heartbeat(&mut self, now_us: u64) {
        self.last_heartbeat_us = now_us;
        self.announced_drive = self.drive;
        self.send(&Message::Heartbeat(self.heartbeat(now_us)));
    }

    /// Send the heartbeat when its period has passed, the drive state changed or a
    /// drive change's repeat is due.
    pub(crate) fn poll_heartbeat(&mut self, now_us: u64) {
        let period_us = self.config.heartbeat_period_ms as u64 * 1000;
        let since_us = now_us.saturating_sub(self.last_heartbeat_us);
        let changed = self.drive != self.announced_drive;
        let repeat = self.change_repeats_left > 0 && since_us >= DRIVE_CHANGE_REPEAT_US;
        if since_us >= period_us || changed || repeat {
            self.change_repeats_left = if changed {
                DRIVE_CHANGE_REPEATS
            } else {
                self.change_repeats_left.saturating_sub(1)
            };
            self.send_heartbeat(now_us);
            let bus = (self.stats.rx_overruns, self.bus);
            if bus != self.reported_bus {
                // Overruns and error counts are reported, not latched as a fault: the
                // protocol's transfers recover from lost frames on their own (bus-off
                // is latched, see `Node::note_bus_health`).
                self.reported_bus = bus;
                self.send(&Message::Telemetry(protocol::Telemetry::Bus {
                    rx_overruns: self.stats.rx_overruns,
                    tx_errors: self.bus.tx_error_counter,
                    rx_errors: self.bus.rx_error_counter,
                }));
            }
        }
    }
}
