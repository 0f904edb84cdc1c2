//! The host's sync schedule: a broadcast `Sync` every period, the time base of every
//! board's execution and the host's liveness signal to the boards' watchdogs.

use protocol::{Message, NodeId, Sync};

use crate::{HostLink, LinkError};

/// Broadcast `Sync` ticks every `period_us` (host time), on schedule; after a stall of
/// the host the next tick goes out one period after it is back (missed ticks are not
/// made up). Remembers when each tick went out.
#[derive(Clone, Debug)]
pub struct SyncSchedule {
    period_us: u64,
    tick: u32,
    next_us: u64,
    sent: Vec<(u32, u64)>,
}

impl SyncSchedule {
    /// A schedule whose first tick (tick 1) goes out at the first [`poll`](Self::poll).
    pub fn new(period_us: u64) -> Self {
        SyncSchedule {
            period_us,
            tick: 0,
            next_us: 0,
            sent: Vec::new(),
        }
    }

    /// Send the next tick on `host` if it is due at `now_us`; the tick sent, if any.
    pub fn poll<C: embedded_can::nb::Can>(
        &mut self,
        host: &mut HostLink<C>,
        now_us: u64,
    ) -> Result<Option<u32>, LinkError> {
        if now_us < self.next_us {
            return Ok(None);
        }
        self.tick = self.tick.wrapping_add(1);
        host.send(NodeId::BROADCAST, &Message::Sync(Sync { tick: self.tick }))?;
        self.sent.push((self.tick, now_us));
        self.next_us = if self.next_us + self.period_us > now_us {
            self.next_us + self.period_us
        } else {
            now_us + self.period_us
        };
        Ok(Some(self.tick))
    }

    /// The last tick sent (0 before the first).
    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// Host time at which `tick` was last sent.
    pub fn sent_at_us(&self, tick: u32) -> Option<u64> {
        self.sent
            .iter()
            .rev()
            .find(|(t, _)| *t == tick)
            .map(|&(_, at)| at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::MessageClass;

    #[test]
    fn ticks_keep_their_schedule_and_restart_after_a_stall() {
        let bus = virtual_can::VirtualBus::default();
        let mut host = HostLink::new(bus.attach());
        let mut node = HostLink::new(bus.attach());
        let mut s = SyncSchedule::new(10_000);
        let mut sent = Vec::new();
        // Polled every 3 ms: ticks at 0, 12 (due 10), 21 (due 20), 30; then a stall
        // from 30 to 75: the next tick at 75, then 85 (not 40, 50, ...).
        for now in (0..=30_000).step_by(3_000).chain([75_000, 80_000, 86_000]) {
            if let Some(t) = s.poll(&mut host, now).unwrap() {
                sent.push((t, now));
            }
        }
        assert_eq!(
            sent,
            [
                (1, 0),
                (2, 12_000),
                (3, 21_000),
                (4, 30_000),
                (5, 75_000),
                (6, 86_000)
            ]
        );
        assert_eq!(s.tick(), 6);
        assert_eq!(s.sent_at_us(3), Some(21_000));
        assert_eq!(s.sent_at_us(7), None);
        node.pump(0);
        let ticks: Vec<u32> = std::iter::from_fn(|| node.recv())
            .filter(|r| r.class == MessageClass::Sync)
            .filter_map(|r| match r.message() {
                Ok(Message::Sync(s)) => Some(s.tick),
                _ => None,
            })
            .collect();
        assert_eq!(ticks, [1, 2, 3, 4, 5, 6]);
    }
}
