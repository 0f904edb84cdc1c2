//! The host's side of a running system during a run: the sync schedule, the log of
//! everything received, liveness, fault detection and the emergency stop. All
//! durations handed to a [`Session`] are board time; it stretches them by the run's
//! time scale for its own clock.

use std::collections::BTreeMap;

use host_link::client::Exchange;
use host_link::{Clock, HostLink, LinkError, Received, SyncSchedule};
use protocol::messages::{DriveState, EmergencyStop, ExecState, Faults, StopReason};
use protocol::{Message, NodeId};

use super::fault::RunFault;
use super::options::RunOptions;

/// A pause of the host loop longer than this (board time) makes the arrival times of
/// the messages read after it unreliable; they are left out of the tracking analysis.
const HOST_GAP_US: u64 = 20_000;
/// The emergency stop is broadcast this many times.
const STOP_REPEATS: u32 = 3;
/// Board time between the repeats of the emergency stop, us.
const STOP_REPEAT_US: u64 = 20_000;
/// After the safe deadline, the host keeps listening this long (board time) for late
/// safe reports, us, so the report can say how late they were.
const STOP_GRACE_US: u64 = 200_000;

/// The host's side of a running system.
pub(super) struct Session<'a, C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> {
    pub host: &'a mut HostLink<C>,
    pub clock: &'a mut K,
    idle: &'a mut I,
    pub opts: RunOptions,
    pub nodes: Vec<NodeId>,
    pub sync: SyncSchedule,
    /// Everything received, in order.
    pub log: Vec<Received>,
    /// Host time of the last frame from each node.
    last_heard_us: BTreeMap<u8, u64>,
    /// Host time of the latest step.
    pub now_us: u64,
    /// Host times of the first step after the host did not read for longer than
    /// [`HOST_GAP_US`]: messages stamped then have no reliable arrival time.
    pub gaps: Vec<u64>,
    /// Boards whose execution began in this run (an `Armed` or `Running` status seen in
    /// `log[..statuses_scanned]`).
    begun: Vec<NodeId>,
    statuses_scanned: usize,
    /// The sync tick the boards start on (0 before arming).
    pub start_tick: u32,
    /// Host time the start tick went out: plan time 0.
    pub start_us: Option<u64>,
    /// (host time, bits on the bus so far, the host's frames included), every
    /// [`BUS_SAMPLE_US`] of board time: the bus load over the run.
    pub bus_samples: Vec<(u64, u64)>,
}

/// How often the session samples the bus's bit count, board time, us.
pub const BUS_SAMPLE_US: u64 = 50_000;

impl<'a, C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> Session<'a, C, K, I> {
    /// A session over `host` with `nodes` at host time `now_us`, each node counted as
    /// heard then.
    pub fn new(
        host: &'a mut HostLink<C>,
        clock: &'a mut K,
        idle: &'a mut I,
        opts: RunOptions,
        nodes: Vec<NodeId>,
        now_us: u64,
    ) -> Self {
        let sync_period_us = u64::from(opts.sync_period_us) * opts.time_scale.max(1);
        Session {
            last_heard_us: nodes.iter().map(|n| (n.raw(), now_us)).collect(),
            host,
            clock,
            idle,
            opts,
            nodes,
            sync: SyncSchedule::new(sync_period_us),
            log: Vec::new(),
            now_us,
            gaps: Vec::new(),
            begun: Vec::new(),
            statuses_scanned: 0,
            start_tick: 0,
            start_us: None,
            bus_samples: Vec::new(),
        }
    }

    /// Host us for `board_us` of board time.
    pub fn host_us(&self, board_us: u64) -> u64 {
        board_us * self.opts.time_scale.max(1)
    }

    /// Board seconds for `host_us` of host time.
    pub fn board_s(&self, host_us: u64) -> f64 {
        host_us as f64 * 1e-6 / self.opts.time_scale.max(1) as f64
    }

    /// One iteration: the sync tick if due, receive, let the world run.
    pub fn step(&mut self) -> Result<(), LinkError> {
        let now = self.clock.now_us();
        if now.saturating_sub(self.now_us) > self.host_us(HOST_GAP_US) {
            // Everything read now arrived at some time during the gap.
            self.gaps.push(now);
        }
        self.now_us = now;
        self.sync.poll(self.host, now)?;
        self.host.pump(now);
        while let Some(r) = self.host.recv() {
            self.last_heard_us.insert(r.node.raw(), r.at_us);
            self.log.push(r);
        }
        let due = self.host_us(BUS_SAMPLE_US);
        if self
            .bus_samples
            .last()
            .is_none_or(|&(t, _)| now.saturating_sub(t) >= due)
        {
            let st = self.host.stats();
            self.bus_samples.push((now, st.rx_bits + st.tx_bits));
        }
        (self.idle)(now);
        Ok(())
    }

    /// Run until `pred` holds on the log from index `from` or `board_us` passed.
    pub fn run_until(
        &mut self,
        board_us: u64,
        from: usize,
        mut pred: impl FnMut(&[Received]) -> bool,
    ) -> Result<bool, LinkError> {
        let end = self.clock.now_us() + self.host_us(board_us);
        loop {
            self.step()?;
            if pred(&self.log[from..]) {
                return Ok(true);
            }
            if self.now_us >= end {
                return Ok(false);
            }
        }
    }

    /// The first fault in the log from `from` on, else an aborted execution, a silent
    /// node or the operator's stop.
    pub fn check(&mut self, from: usize) -> Option<RunFault> {
        self.reported_fault(from)
            .or_else(|| self.aborted(from))
            .or_else(|| self.silent())
            .or_else(|| self.operator_stop())
    }

    /// The first fault a board reported from `log[from]` on: in a heartbeat, or as
    /// the reason of its own emergency stop.
    fn reported_fault(&self, from: usize) -> Option<RunFault> {
        self.log[from..].iter().find_map(|r| {
            let faults = match r.message() {
                Ok(Message::Heartbeat(h))
                    if self.nodes.contains(&r.node)
                        && (!h.faults.is_empty() || h.drive == DriveState::Fault) =>
                {
                    h.faults
                }
                Ok(Message::EmergencyStop(e)) => match e.reason {
                    StopReason::NodeFault(f) => f,
                    _ => Faults::EMERGENCY_STOP,
                },
                _ => return None,
            };
            Some(RunFault::NodeFault {
                node: r.node.raw(),
                faults,
            })
        })
    }

    /// The reason of `node`'s abort, when its faults were not in the log at the abort
    /// (a host whose receive queue overflowed, as during a stall, loses the heartbeat
    /// that announced them, while the board's repeated status gets through): the
    /// faults it reports in `log[from..]`, besides the emergency stop the host sent.
    pub fn abort_reason(&self, node: u8, from: usize) -> Option<RunFault> {
        self.log
            .get(from..)?
            .iter()
            .find_map(|r| match r.message() {
                Ok(Message::Heartbeat(h)) if r.node.raw() == node => {
                    let faults = Faults(h.faults.0 & !Faults::EMERGENCY_STOP.0);
                    (!faults.is_empty()).then_some(RunFault::NodeFault { node, faults })
                }
                _ => None,
            })
    }

    /// A board that aborted its execution in this run, from `log[from]` on.
    ///
    /// An abort is the consequence of a fault a board reports in the same batch (its
    /// status comes before its heartbeat): the faults are looked at first. A board
    /// repeats its last status, so until this run arms it, it may still report the
    /// previous run's end (enabling the drives aborts a finished player): only an
    /// abort after the board's `Armed` or `Running` counts.
    fn aborted(&mut self, from: usize) -> Option<RunFault> {
        let mut aborted = None;
        for (i, r) in self.log.iter().enumerate().skip(self.statuses_scanned) {
            if let Ok(Message::ExecStatus(st)) = r.message() {
                let begun = self.begun.contains(&r.node);
                match st.state {
                    ExecState::Armed | ExecState::Running if !begun => self.begun.push(r.node),
                    ExecState::Aborted if begun && i >= from && aborted.is_none() => {
                        aborted = Some(r.node.raw());
                    }
                    _ => {}
                }
            }
        }
        self.statuses_scanned = self.log.len();
        aborted.map(|node| RunFault::Aborted { node })
    }

    /// A board silent for longer than the heartbeat timeout.
    fn silent(&self) -> Option<RunFault> {
        let timeout = self.host_us(self.opts.heartbeat_timeout_us);
        self.nodes.iter().find_map(|n| {
            let last = self.last_heard_us.get(&n.raw()).copied().unwrap_or(0);
            let silent_us = self.now_us.saturating_sub(last);
            (silent_us > timeout).then(|| RunFault::NodeSilent {
                node: n.raw(),
                silent_ms: silent_us as f64 / self.opts.time_scale.max(1) as f64 / 1000.0,
            })
        })
    }

    /// The operator's stop, once its plan time has come.
    fn operator_stop(&self) -> Option<RunFault> {
        let (t_stop_s, start) = (self.opts.operator_stop_at_s?, self.start_us?);
        (self.now_us >= start + self.host_us((t_stop_s * 1e6) as u64))
            .then_some(RunFault::OperatorStop)
    }

    /// Emergency stop: broadcast [`STOP_REPEATS`] times, [`STOP_REPEAT_US`] apart,
    /// then wait for every node not lost to report a safe drive state. Returns per
    /// node the time to safe (host us after the first stop frame).
    pub fn stop_all(&mut self, fault: &RunFault) -> Result<BTreeMap<u8, u64>, LinkError> {
        let reason = match fault {
            RunFault::OperatorStop => StopReason::Operator,
            _ => StopReason::HostFault,
        };
        let stop = Message::EmergencyStop(EmergencyStop { reason });
        let mut scanned = self.log.len();
        let t0 = self.clock.now_us();
        let lost = fault.lost_node();
        let mut safe = self.safe_already();
        let deadline = t0 + self.host_us(self.opts.safe_deadline_us);
        let mut sent = 0;
        let mut next_send = t0;
        loop {
            if sent < STOP_REPEATS && self.clock.now_us() >= next_send {
                self.host.send(NodeId::BROADCAST, &stop)?;
                sent += 1;
                next_send += self.host_us(STOP_REPEAT_US);
            }
            self.step()?;
            for r in &self.log[scanned..] {
                if let Ok(Message::Heartbeat(h)) = r.message()
                    && h.drive != DriveState::Enabled
                {
                    safe.entry(r.node.raw())
                        .or_insert(r.at_us.saturating_sub(t0));
                }
            }
            scanned = self.log.len();
            let all = self
                .nodes
                .iter()
                .all(|n| lost == Some(n.raw()) || safe.contains_key(&n.raw()));
            if (all && sent >= STOP_REPEATS)
                || self.now_us >= deadline + self.host_us(STOP_GRACE_US)
            {
                return Ok(safe);
            }
        }
    }

    /// Boards whose latest heartbeat already shows a safe drive state: safe at once.
    fn safe_already(&self) -> BTreeMap<u8, u64> {
        self.nodes
            .iter()
            .filter(|n| {
                let latest = self.log.iter().rev().find_map(|r| match r.message() {
                    Ok(Message::Heartbeat(h)) if r.node == **n => Some(h.drive),
                    _ => None,
                });
                latest.is_some_and(|d| d != DriveState::Enabled)
            })
            .map(|n| (n.raw(), 0))
            .collect()
    }
}

/// A session is an [`Exchange`] in board time: while it waits for an answer it keeps
/// the sync schedule and logs everything.
impl<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> Exchange for Session<'_, C, K, I> {
    fn send(&mut self, node: NodeId, message: &Message<'_>) -> Result<(), LinkError> {
        self.host.send(node, message)
    }

    fn wait_message(
        &mut self,
        timeout_us: u64,
        pred: &mut dyn FnMut(&Received) -> bool,
    ) -> Result<Option<Received>, LinkError> {
        let from = self.log.len();
        if self.run_until(timeout_us, from, |log| log.iter().any(&mut *pred))? {
            Ok(self.log[from..].iter().find(|r| pred(r)).cloned())
        } else {
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use host_link::SystemClock;
    use protocol::messages::ExecStatus;

    fn status(node: u8, state: ExecState) -> Received {
        let m = Message::ExecStatus(ExecStatus {
            state,
            step: 0,
            tick: 0,
        });
        let mut buf = [0u8; 16];
        let bytes = m.encode(&mut buf).expect("encode").to_vec();
        Received {
            node: NodeId::new(node).expect("node id"),
            class: m.class(),
            bytes,
            at_us: 0,
        }
    }

    #[test]
    fn only_an_abort_after_this_runs_arming_stops_the_run() {
        let bus = virtual_can::VirtualBus::default();
        let mut host = HostLink::new(bus.attach());
        let mut clock = SystemClock::default();
        let mut idle = |_: u64| {};
        let opts = RunOptions::default();
        let mut s = Session::new(&mut host, &mut clock, &mut idle, opts, Vec::new(), 0);
        // The previous run's end, repeated by the board before this run arms it.
        s.log.push(status(0x12, ExecState::Aborted));
        assert_eq!(s.check(0), None);
        s.log.push(status(0x12, ExecState::Armed));
        s.log.push(status(0x11, ExecState::Aborted));
        assert_eq!(s.check(0), None, "0x11 was not armed yet");
        s.log.push(status(0x12, ExecState::Running));
        s.log.push(status(0x12, ExecState::Aborted));
        assert_eq!(s.check(2), Some(RunFault::Aborted { node: 0x12 }));
    }
}
