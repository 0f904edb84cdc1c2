//! The heartbeat: state, drive state, uptime, faults and upload trust, every
//! `heartbeat_period_ms` and at once when the drive state changes (with a bus
//! telemetry line when the controller reported new receive overruns).

use embedded_can::Frame;
use protocol::Message;
use protocol::messages::Heartbeat;

use crate::{Application, Node};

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

    /// Send the heartbeat when its period has passed or the drive state changed.
    pub(crate) fn poll_heartbeat(&mut self, now_us: u64) {
        let period_us = self.config.heartbeat_period_ms as u64 * 1000;
        if now_us.saturating_sub(self.last_heartbeat_us) >= period_us
            || self.drive != self.announced_drive
        {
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
