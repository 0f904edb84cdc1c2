//! `host-planner run [--iface IFACE] PLAN`: execute a plan on the boards.
//!
//! 1. Wait until every board is heard on the bus, then split the plan into the
//!    boards' parts ([`crate::upload::split_plan`], from the roster
//!    [`topology::BOARDS`]), upload each board its part signed for that board, and
//!    verify each board's CRC and length ([`crate::upload::upload_to_with_key`]).
//! 2. Start the sync schedule (a broadcast `Sync` every `sync_period_us`), bring every
//!    board to operational with drives enabled, and wait until each reports
//!    `ReadyForMotion` (the ARC boards home their axes first).
//! 3. Arm every board with `StartAtTick` on one common tick, confirmed by each board's
//!    `ExecStatus::Armed`; the boards start together when that tick arrives.
//! 4. Monitor: heartbeats (a board silent for `heartbeat_timeout_us` is lost), faults
//!    in heartbeats, aborted executions, an operator stop. On the first fault the host
//!    broadcasts an emergency stop and checks that every remaining board reports a
//!    safe drive state within `safe_deadline_us` ([`SAFE_DEADLINE_US`]).
//! 5. When every board reports `Done`, disable the drives and return to
//!    pre-operational.
//!
//! The [`RunReport`] compares planned and achieved joint and fingertip paths (from the
//! boards' telemetry, at the best constant host/board clock offset within
//! +-20 ms), and lists tensions, loop overruns, bus load and what happened to each
//! board. All durations in [`RunOptions`] are board time; with `time_scale` N (boards
//! whose clocks run N times slower, as the emulated ones in the QEMU tests) the host
//! stretches its own waits by N.
//!
//! [`run_in_process`] drives the simulated system ([`system_sim::SystemSim`]) on the
//! in-process bus, with fault injection ([`Injection`]); [`run_socketcan`] a real bus.

mod report;

use std::cell::Cell;
use std::collections::BTreeMap;

use host_link::{Clock, HostLink, Received, SystemClock};
use protocol::auth::SigningKey;
use protocol::messages::{
    DriveState, EmergencyStop, ExecCommand, ExecState, Faults, Heartbeat, NmtCommand, NodeState,
    ParamId, ParamRequest, ParamValue, StopReason,
};
use protocol::plan::{Plan, PlanStep};
use protocol::{Message, MessageClass, NodeId, Sync};
use serde::Serialize;
pub use system_sim::Injection;
use system_sim::SimWorld;
use virtual_can::{FaultConfig, FaultyCan};

pub use report::{BoardRun, PathSample, RunReport, Tracking, planned_tip_m, write_report};

use crate::upload::{UploadError, upload_to_with_key};

/// Deadline for every remaining board to report a safe drive state after the host's
/// emergency stop, board time: the stop frame is handled in the board's next poll and
/// announced in an immediate heartbeat; 100 ms leave room for a lost frame (the stop
/// is sent three times, 20 ms apart) and bus latency.
pub const SAFE_DEADLINE_US: u64 = 100_000;

/// Knobs of a run (board time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Sync tick period, us (the boards' `SyncPeriodUs`).
    pub sync_period_us: u32,
    /// Ticks between arming and the start tick.
    pub start_lead_ticks: u32,
    /// A board silent this long is lost, us (heartbeats come every 100 ms).
    pub heartbeat_timeout_us: u64,
    /// Longest wait for a board to become ready for motion (homing), us.
    pub ready_timeout_us: u64,
    /// Deadline for the remaining boards to go safe after a stop, us.
    pub safe_deadline_us: u64,
    /// Board clocks run this many times slower than the host's (1: real time).
    pub time_scale: u64,
    /// Operator stop at this plan time, s (an e-stop test).
    pub operator_stop_at_s: Option<f64>,
    /// Time allowed beyond the plan's duration for every board to report done, us.
    pub finish_margin_us: u64,
    /// Longest wait for every board to be heard on the bus before anything starts, us
    /// (heartbeats come every 100 ms).
    pub discovery_timeout_us: u64,
    /// Telemetry is stamped with its arrival time at the host: per board, the constant
    /// offset within +-this that fits the plan best is taken out before comparing, us
    /// (0: none; in process the arrival time is the sample time).
    pub max_clock_offset_us: u64,
    /// Clear the boards' latched faults (e.g. the emergency stop of a previous run)
    /// before bring-up. Without it a board that reports latched faults refuses the run
    /// before anything is uploaded ([`RunError::LatchedFaults`]): clearing them is the
    /// operator's decision.
    pub clear_faults: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            sync_period_us: 10_000,
            start_lead_ticks: 20,
            heartbeat_timeout_us: 350_000,
            ready_timeout_us: 5_000_000,
            safe_deadline_us: SAFE_DEADLINE_US,
            time_scale: 1,
            operator_stop_at_s: None,
            finish_margin_us: 1_000_000,
            discovery_timeout_us: 1_000_000,
            max_clock_offset_us: 20_000,
            clear_faults: false,
        }
    }
}

/// What stopped a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RunFault {
    /// No heartbeat from a board within the timeout.
    NodeSilent {
        /// Board node id.
        node: u8,
        /// Time since its last frame, ms (board time).
        silent_ms: f64,
    },
    /// A board reported faults.
    NodeFault {
        /// Board node id.
        node: u8,
        /// The faults it reported.
        faults: Vec<String>,
    },
    /// A board aborted its execution.
    Aborted {
        /// Board node id.
        node: u8,
    },
    /// A board did not arm for the start tick.
    NotArmed {
        /// Board node id.
        node: u8,
        /// The state it reported instead (or "no answer").
        state: String,
    },
    /// A board never became ready for motion.
    NotReady {
        /// Board node id.
        node: u8,
    },
    /// A board never reported operational with drives enabled.
    NoBringUp {
        /// Board node id.
        node: u8,
    },
    /// The operator stopped the run.
    OperatorStop,
    /// The boards did not finish in time.
    Timeout,
}

impl std::fmt::Display for RunFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunFault::NodeSilent { node, silent_ms } => {
                write!(f, "board {node:#04x} silent for {silent_ms:.0} ms")
            }
            RunFault::NodeFault { node, faults } => {
                write!(f, "board {node:#04x} reported {}", faults.join(", "))
            }
            RunFault::Aborted { node } => write!(f, "board {node:#04x} aborted its execution"),
            RunFault::NotArmed { node, state } => {
                write!(f, "board {node:#04x} did not arm ({state})")
            }
            RunFault::NotReady { node } => {
                write!(f, "board {node:#04x} never became ready for motion")
            }
            RunFault::NoBringUp { node } => {
                write!(
                    f,
                    "board {node:#04x} never reported operational with drives enabled"
                )
            }
            RunFault::OperatorStop => f.write_str("operator stop"),
            RunFault::Timeout => f.write_str("the boards did not finish in time"),
        }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "result", rename_all = "snake_case")]
pub enum Outcome {
    /// Every board executed the plan to its end.
    Completed,
    /// The run was stopped.
    Stopped {
        /// The first fault.
        fault: RunFault,
        /// Plan time of the stop, s (negative: before the start).
        at_plan_s: f64,
        /// Whether every remaining board reported safe within the deadline.
        all_safe_in_time: bool,
    },
}

/// Progress of a run, for a live display.
#[derive(Clone, Debug, PartialEq)]
pub enum RunEvent {
    /// The plan was uploaded to and verified by a board.
    Uploaded {
        /// Board node id.
        node: u8,
        /// Bytes.
        bytes: usize,
    },
    /// Upload progress of a board.
    UploadProgress {
        /// Board node id.
        node: u8,
        /// Acknowledged bytes.
        done: usize,
        /// All bytes.
        total: usize,
    },
    /// A phase began.
    Phase(&'static str),
    /// The boards start at host time `at_us` (plan time 0).
    Started {
        /// Host time of the start tick, us.
        at_us: u64,
    },
    /// Plan time reached, s.
    Progress {
        /// Plan time, s.
        t_s: f64,
        /// Plan duration, s.
        duration_s: f64,
    },
    /// The first fault.
    Fault(RunFault),
}

/// Errors that prevent a run (faults during the run are in the report instead).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The upload failed; nothing was started.
    #[error("upload failed, nothing started: {0}")]
    Upload(#[from] UploadError),
    /// The simulated system could not be built.
    #[error(transparent)]
    Sim(#[from] system_sim::SimError),
    /// The bus refused a frame.
    #[error("sending on the bus failed: {0}")]
    Link(#[from] host_link::LinkError),
    /// Boards that were not heard on the bus; nothing was sent to any board.
    #[error("boards not on the bus (no heartbeat): {}", .0.iter().map(|n| format!("{n:#04x}")).collect::<Vec<_>>().join(", "))]
    Missing(Vec<u8>),
    /// Boards reporting latched faults (node, fault names) while the run was not told
    /// to clear them; nothing was sent to any board.
    #[error("boards with latched faults (clear them with --clear-faults once their cause is gone): {}", .0.iter().map(|(n, f)| format!("{n:#04x} [{}]", f.join(", "))).collect::<Vec<_>>().join(", "))]
    LatchedFaults(Vec<(u8, Vec<String>)>),
    /// Bad option.
    #[error("invalid run option: {0}")]
    Option(String),
}

/// The host's side of a running system: sync schedule, reception log, liveness.
struct Session<'a, C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> {
    host: &'a mut HostLink<C>,
    clock: &'a mut K,
    idle: &'a mut I,
    opts: RunOptions,
    nodes: Vec<NodeId>,
    tick: u32,
    next_sync_us: u64,
    /// Every tick sent and when (host us).
    tick_sent_us: Vec<(u32, u64)>,
    log: Vec<Received>,
    /// Host time of the last frame from each node.
    last_heard_us: BTreeMap<u8, u64>,
    now_us: u64,
    /// Host times of the first step after the host did not read for longer than
    /// [`HOST_GAP_US`]: messages stamped then have no reliable arrival time.
    gaps: Vec<u64>,
    /// Boards whose execution began in this run (an `Armed` or `Running` status seen in
    /// `log[..statuses_scanned]`).
    begun: Vec<NodeId>,
    statuses_scanned: usize,
}

/// A pause of the host loop longer than this (board time) makes the arrival times of
/// the messages read after it unreliable; they are left out of the tracking analysis.
const HOST_GAP_US: u64 = 20_000;

impl<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> Session<'_, C, K, I> {
    /// Host us for `board_us` of board time.
    fn host_us(&self, board_us: u64) -> u64 {
        board_us * self.opts.time_scale.max(1)
    }

    /// One iteration: the sync tick if due, receive, let the world run.
    fn step(&mut self) -> Result<(), RunError> {
        let now = self.clock.now_us();
        if now.saturating_sub(self.now_us) > self.host_us(HOST_GAP_US) {
            // Everything read now arrived at some time during the gap.
            self.gaps.push(now);
        }
        self.now_us = now;
        if now >= self.next_sync_us {
            self.tick = self.tick.wrapping_add(1);
            self.host
                .send(NodeId::BROADCAST, &Message::Sync(Sync { tick: self.tick }))?;
            self.tick_sent_us.push((self.tick, now));
            let period = self.host_us(u64::from(self.opts.sync_period_us));
            // On schedule; after a stall of the host, the next tick a period later.
            self.next_sync_us = if self.next_sync_us + period > now {
                self.next_sync_us + period
            } else {
                now + period
            };
        }
        self.host.pump(now);
        while let Some(r) = self.host.recv() {
            self.last_heard_us.insert(r.node.raw(), r.at_us);
            self.log.push(r);
        }
        (self.idle)(now);
        Ok(())
    }

    /// Run until `pred` holds on the log from index `from` or `board_us` passed.
    fn run_until(
        &mut self,
        board_us: u64,
        from: usize,
        mut pred: impl FnMut(&[Received]) -> bool,
    ) -> Result<bool, RunError> {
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

    fn send(&mut self, node: NodeId, m: &Message<'_>) -> Result<(), RunError> {
        self.host.send(node, m)?;
        Ok(())
    }

    /// Host time at which sync tick `tick` was sent.
    fn tick_sent_at_us(&self, tick: u32) -> Option<u64> {
        self.tick_sent_us
            .iter()
            .rev()
            .find(|(t, _)| *t == tick)
            .map(|&(_, at)| at)
    }

    /// Operational with drives enabled, seen in a heartbeat (commands resent when lost).
    fn bring_up(&mut self, node: NodeId) -> Result<bool, RunError> {
        self.nmt_until(
            node,
            &[NmtCommand::EnterOperational, NmtCommand::EnableDrives],
            |h| h.state == NodeState::Operational && h.drive == DriveState::Enabled,
        )
    }

    /// Drives disabled and pre-operational, seen in a heartbeat (commands resent when
    /// lost); false if the board never showed it.
    fn rest(&mut self, node: NodeId) -> Result<bool, RunError> {
        self.nmt_until(
            node,
            &[NmtCommand::DisableDrives, NmtCommand::EnterPreOperational],
            |h| h.state == NodeState::PreOperational && h.drive != DriveState::Enabled,
        )
    }

    /// Latched faults cleared, seen in a heartbeat (resent when lost).
    fn clear_faults(&mut self, node: NodeId) -> Result<bool, RunError> {
        self.nmt_until(node, &[NmtCommand::ClearFaults], |h| {
            h.faults.is_empty() && h.drive != DriveState::Fault
        })
    }

    /// Send `commands` to `node` until one of its heartbeats satisfies `reached` (NMT
    /// commands are idempotent; up to 5 tries, 300 ms of board time each).
    fn nmt_until(
        &mut self,
        node: NodeId,
        commands: &[NmtCommand],
        reached: impl Fn(&Heartbeat) -> bool,
    ) -> Result<bool, RunError> {
        for _ in 0..5 {
            let from = self.log.len();
            for &c in commands {
                self.send(node, &Message::Nmt(c))?;
            }
            let seen = self.run_until(300_000, from, |log| {
                log.iter().any(|r| {
                    r.node == node
                        && matches!(r.message(), Ok(Message::Heartbeat(h)) if reached(&h))
                })
            })?;
            if seen {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Read a u32 parameter (resent once per 200 ms, up to 5 times).
    fn read_u32(&mut self, node: NodeId, id: ParamId) -> Result<Option<u32>, RunError> {
        for _ in 0..5 {
            let from = self.log.len();
            self.send(node, &Message::ParamRequest(ParamRequest::Read(id)))?;
            let is_answer = |r: &Received| {
                r.node == node
                    && r.class == MessageClass::ParamResponse
                    && matches!(r.message(), Ok(Message::ParamResponse(p)) if p.id == id)
            };
            if self.run_until(200_000, from, |log| log.iter().any(is_answer))? {
                let answer = self.log[from..].iter().find(|r| is_answer(r));
                if let Some(Ok(Message::ParamResponse(p))) = answer.map(Received::message) {
                    return Ok(match p.result {
                        Ok(ParamValue::U32(v)) => Some(v),
                        _ => None,
                    });
                }
            }
        }
        Ok(None)
    }

    /// The first fault reported in the log from `from` on, else an aborted execution,
    /// a silent node or the operator's stop.
    fn check(&mut self, from: usize, start_us: Option<u64>) -> Option<RunFault> {
        for r in &self.log[from..] {
            match r.message() {
                Ok(Message::Heartbeat(h))
                    if self.nodes.contains(&r.node)
                        && (!h.faults.is_empty() || h.drive == DriveState::Fault) =>
                {
                    return Some(RunFault::NodeFault {
                        node: r.node.raw(),
                        faults: fault_names(h.faults),
                    });
                }
                Ok(Message::EmergencyStop(e)) => {
                    let faults = match e.reason {
                        StopReason::NodeFault(f) => fault_names(f),
                        _ => vec!["emergency-stop".to_string()],
                    };
                    return Some(RunFault::NodeFault {
                        node: r.node.raw(),
                        faults,
                    });
                }
                _ => {}
            }
        }
        // An abort is the consequence of a fault a board reports in the same batch
        // (its status comes before its heartbeat): the faults are looked at first. A
        // board repeats its last status, so until this run arms it, it may still report
        // the previous run's end (enabling the drives aborts a finished player): only
        // an abort after the board's `Armed` or `Running` counts.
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
        if let Some(node) = aborted {
            return Some(RunFault::Aborted { node });
        }
        let timeout = self.host_us(self.opts.heartbeat_timeout_us);
        for n in &self.nodes {
            let last = self.last_heard_us.get(&n.raw()).copied().unwrap_or(0);
            if self.now_us.saturating_sub(last) > timeout {
                return Some(RunFault::NodeSilent {
                    node: n.raw(),
                    silent_ms: self.now_us.saturating_sub(last) as f64
                        / self.opts.time_scale.max(1) as f64
                        / 1000.0,
                });
            }
        }
        if let (Some(t_stop), Some(start)) = (self.opts.operator_stop_at_s, start_us)
            && self.now_us >= start + self.host_us((t_stop * 1e6) as u64)
        {
            return Some(RunFault::OperatorStop);
        }
        None
    }

    /// Emergency stop: broadcast three times, 20 ms apart, then wait for every node
    /// not lost to report a safe drive state. Returns per node the time to safe (host
    /// us after the first stop frame).
    fn stop_all(&mut self, fault: &RunFault) -> Result<BTreeMap<u8, u64>, RunError> {
        let reason = match fault {
            RunFault::OperatorStop => StopReason::Operator,
            _ => StopReason::HostFault,
        };
        let stop = Message::EmergencyStop(EmergencyStop { reason });
        let mut scanned = self.log.len();
        let t0 = self.clock.now_us();
        let lost: Vec<u8> = match fault {
            RunFault::NodeSilent { node, .. } => vec![*node],
            _ => Vec::new(),
        };
        // Boards whose latest heartbeat already shows a safe drive state are safe now.
        let mut safe: BTreeMap<u8, u64> = BTreeMap::new();
        for n in &self.nodes {
            let latest = self.log.iter().rev().find_map(|r| match r.message() {
                Ok(Message::Heartbeat(h)) if r.node == *n => Some(h.drive),
                _ => None,
            });
            if latest.is_some_and(|d| d != DriveState::Enabled) {
                safe.insert(n.raw(), 0);
            }
        }
        let deadline = t0 + self.host_us(self.opts.safe_deadline_us);
        let resend = self.host_us(20_000);
        let mut sent = 0;
        let mut next_send = t0;
        loop {
            if sent < 3 && self.clock.now_us() >= next_send {
                self.send(NodeId::BROADCAST, &stop)?;
                sent += 1;
                next_send += resend;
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
                .all(|n| lost.contains(&n.raw()) || safe.contains_key(&n.raw()));
            if (all && sent >= 3) || self.now_us >= deadline + self.host_us(200_000) {
                return Ok(safe);
            }
        }
    }
}

fn fault_names(f: Faults) -> Vec<String> {
    f.names().map(str::to_string).collect()
}

/// Run `plan` on the boards of [`topology::BOARDS`] over `host`: each board is
/// uploaded its part, signed with `key`.
pub fn execute<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    plan: &Plan,
    key: &SigningKey,
    opts: &RunOptions,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    if opts.time_scale == 0 || opts.sync_period_us == 0 {
        return Err(RunError::Option(
            "time scale and sync period must be positive".into(),
        ));
    }
    let parts = crate::upload::split_plan(plan)?;
    let nodes = topology::nodes().collect::<Vec<_>>();
    // Every board must be on the bus (a heartbeat, which shows its latched faults) before anything
    // is sent to any of them.
    on_event(&RunEvent::Phase("discovery"));
    let mut missing = Vec::new();
    let mut latched = Vec::new();
    let start = clock.now_us();
    let limit = opts.discovery_timeout_us * opts.time_scale;
    for &n in &nodes {
        let left = limit.saturating_sub(clock.now_us() - start);
        let heartbeat = host.wait_for(clock, left, idle, |m| {
            m.node == n && m.class == MessageClass::Heartbeat
        });
        match heartbeat.as_ref().map(Received::message) {
            None => missing.push(n.raw()),
            Some(Ok(Message::Heartbeat(h)))
                if !opts.clear_faults && (!h.faults.is_empty() || h.drive == DriveState::Fault) =>
            {
                latched.push((n.raw(), fault_names(h.faults)));
            }
            Some(_) => {}
        }
    }
    if !missing.is_empty() {
        return Err(RunError::Missing(missing));
    }
    if !latched.is_empty() {
        return Err(RunError::LatchedFaults(latched));
    }
    on_event(&RunEvent::Phase("upload"));
    let uploads = upload_to_with_key(host, &parts, key, clock, idle, |n, done, total| {
        on_event(&RunEvent::UploadProgress {
            node: n.raw(),
            done,
            total,
        })
    })?;
    for u in &uploads {
        on_event(&RunEvent::Uploaded {
            node: u.node,
            bytes: u.bytes,
        });
    }
    let stats_before = host.stats();
    let t_begin = clock.now_us();
    let mut s = Session {
        host,
        clock,
        idle,
        opts: *opts,
        nodes: nodes.clone(),
        tick: 0,
        next_sync_us: 0,
        tick_sent_us: Vec::new(),
        log: Vec::new(),
        last_heard_us: BTreeMap::new(),
        now_us: t_begin,
        gaps: Vec::new(),
        begun: Vec::new(),
        statuses_scanned: 0,
    };
    for n in &nodes {
        s.last_heard_us.insert(n.raw(), t_begin);
    }
    let duration_s = f64::from(plan.header.duration_s);
    let mut start_tick = 0;
    let mut start_us = None;
    let fault = 'run: {
        if opts.clear_faults {
            on_event(&RunEvent::Phase("clearing faults"));
            for &n in &nodes {
                if !s.clear_faults(n)? {
                    break 'run Some(RunFault::NoBringUp { node: n.raw() });
                }
            }
        }
        // Faults reported from here on stop the run (the ones just cleared do not).
        let fresh = s.log.len();
        on_event(&RunEvent::Phase("bring-up"));
        for &n in &nodes {
            if !s.bring_up(n)? {
                break 'run Some(RunFault::NoBringUp { node: n.raw() });
            }
        }
        on_event(&RunEvent::Phase("homing"));
        for &n in &nodes {
            let end = s.clock.now_us() + s.host_us(opts.ready_timeout_us);
            loop {
                if s.read_u32(n, ParamId::ReadyForMotion)? == Some(1) {
                    break;
                }
                if let Some(f) = s.check(fresh, None) {
                    break 'run Some(f);
                }
                if s.now_us >= end {
                    break 'run Some(RunFault::NotReady { node: n.raw() });
                }
                let from = s.log.len();
                s.run_until(100_000, from, |_| false)?;
            }
        }
        on_event(&RunEvent::Phase("arming"));
        start_tick = s.tick + opts.start_lead_ticks;
        let arm_from = s.log.len();
        for &n in &nodes {
            let armed = |log: &[Received]| {
                log.iter().any(|r| {
                    r.node == n
                        && matches!(r.message(), Ok(Message::ExecStatus(st)) if st.state == ExecState::Armed)
                })
            };
            let mut ok = false;
            for _ in 0..3 {
                let from = s.log.len();
                s.send(
                    n,
                    &Message::ExecCommand(ExecCommand::StartAtTick { tick: start_tick }),
                )?;
                if s.run_until(30_000, from, armed)? {
                    ok = true;
                    break;
                }
            }
            if !ok {
                let state = s.log[arm_from..]
                    .iter()
                    .rev()
                    .find_map(|r| match r.message() {
                        Ok(Message::ExecStatus(st)) if r.node == n => {
                            Some(format!("{:?}", st.state))
                        }
                        _ => None,
                    })
                    .unwrap_or_else(|| "no answer".to_string());
                break 'run Some(RunFault::NotArmed {
                    node: n.raw(),
                    state,
                });
            }
        }
        if s.tick >= start_tick {
            break 'run Some(RunFault::NotArmed {
                node: 0,
                state: "arming took longer than the start lead".into(),
            });
        }
        // Plan time 0 is when the start tick goes out (the boards start on its arrival).
        while s.tick < start_tick {
            s.step()?;
            if let Some(f) = s.check(arm_from, None) {
                break 'run Some(f);
            }
        }
        let t0 = s.tick_sent_at_us(start_tick).unwrap_or(s.now_us);
        start_us = Some(t0);
        on_event(&RunEvent::Started { at_us: t0 });
        on_event(&RunEvent::Phase("executing"));
        let end = t0 + s.host_us((duration_s * 1e6) as u64 + opts.finish_margin_us);
        let mut checked = s.log.len();
        let mut done: Vec<NodeId> = Vec::new();
        let mut last_progress = 0.0;
        loop {
            s.step()?;
            if let Some(f) = s.check(checked, start_us) {
                break 'run Some(f);
            }
            for r in &s.log[checked..] {
                if let Ok(Message::ExecStatus(st)) = r.message()
                    && st.state == ExecState::Done
                    && !done.contains(&r.node)
                {
                    done.push(r.node);
                }
            }
            checked = s.log.len();
            if nodes.iter().all(|n| done.contains(n)) {
                break 'run None;
            }
            if s.now_us >= end {
                break 'run Some(RunFault::Timeout);
            }
            let t = s.now_us.saturating_sub(t0) as f64 * 1e-6 / opts.time_scale as f64;
            if t >= last_progress + 0.1 {
                last_progress = t;
                on_event(&RunEvent::Progress {
                    t_s: t.min(duration_s),
                    duration_s,
                });
            }
        }
    };
    let mut safe_after = BTreeMap::new();
    let mut all_safe = true;
    let mut completed_at_us = None;
    let mut not_at_rest = Vec::new();
    let stop_us = s.now_us;
    if let Some(f) = &fault {
        on_event(&RunEvent::Fault(f.clone()));
        safe_after = s.stop_all(f)?;
        let lost = match f {
            RunFault::NodeSilent { node, .. } => Some(*node),
            _ => None,
        };
        let deadline = s.host_us(opts.safe_deadline_us);
        all_safe = nodes.iter().all(|n| {
            Some(n.raw()) == lost || safe_after.get(&n.raw()).is_some_and(|&t| t <= deadline)
        });
    } else {
        completed_at_us = Some(s.now_us);
        // Leave the system at rest: drives off, configuration state (each board's
        // heartbeat shows it; commands resent when lost).
        for &n in &nodes {
            if !s.rest(n)? {
                not_at_rest.push(n.raw());
            }
        }
    }
    let outcome = match fault {
        None => Outcome::Completed,
        Some(fault) => Outcome::Stopped {
            at_plan_s: start_us.map_or(-1.0, |t0| {
                (stop_us as f64 - t0 as f64) * 1e-6 / opts.time_scale as f64
            }),
            all_safe_in_time: all_safe,
            fault,
        },
    };
    let stats = s.host.stats();
    let run_s = s.now_us.saturating_sub(t_begin) as f64 * 1e-6 / opts.time_scale as f64;
    let bits = (stats.rx_bits + stats.tx_bits) - (stats_before.rx_bits + stats_before.tx_bits);
    let frames =
        (stats.rx_frames + stats.tx_frames) - (stats_before.rx_frames + stats_before.tx_frames);
    let mut report = report::analyse(
        plan,
        &s.log,
        &s.gaps,
        completed_at_us,
        start_us,
        opts,
        outcome,
        start_tick,
        &safe_after,
        &uploads,
    );
    report.duration_s = run_s;
    report.not_at_rest = not_at_rest;
    report.bus_frames = frames;
    report.bus_load_percent = if run_s > 0.0 {
        bits as f64 / (run_s * 1e6) * 100.0
    } else {
        0.0
    };
    Ok(report)
}

/// `plan` backwards, from its last step to its first with the same timing: the motion
/// that takes the system from the plan's end back to its start.
pub fn reversed_plan(plan: &Plan) -> Plan {
    let end_s = plan.steps.last().map_or(0.0, |s| s.t_s);
    Plan::new(
        plan.steps
            .iter()
            .rev()
            .map(|s| PlanStep {
                t_s: end_s - s.t_s,
                ..*s
            })
            .collect(),
    )
}

/// The rest of `plan` after a stop at plan time `at_s`, retimed to start at 0: first
/// the planned state at `at_s` (joints, fingertips and object position interpolated
/// linearly between the neighbouring steps, as the boards interpolate their references;
/// the orientation normalised-linearly), then the later steps. The boards stopped with
/// a short ramp from that state, so the resumed plan starts where they are.
pub fn resume_plan(plan: &Plan, at_s: f64) -> Result<Plan, RunError> {
    let duration_s = f64::from(plan.header.duration_s);
    if !(0.0..duration_s).contains(&at_s) {
        return Err(RunError::Option(format!(
            "resume time {at_s} s is outside the plan (0 to {duration_s} s, end excluded)"
        )));
    }
    let next = plan
        .steps
        .iter()
        .position(|s| f64::from(s.t_s) > at_s)
        .unwrap_or(plan.steps.len() - 1)
        .max(1);
    let (a, b) = (&plan.steps[next - 1], &plan.steps[next]);
    let span_s = f64::from(b.t_s - a.t_s);
    let w = if span_s > 0.0 {
        ((at_s - f64::from(a.t_s)) / span_s).clamp(0.0, 1.0) as f32
    } else {
        0.0
    };
    let lerp = |x: f32, y: f32| x + (y - x) * w;
    let lerp3 = |x: [f32; 3], y: [f32; 3]| [0, 1, 2].map(|i| lerp(x[i], y[i]));
    let mut quat = [0, 1, 2, 3].map(|i| {
        // Same hemisphere, so the blend takes the short way.
        let sign = if a
            .object_pose_world
            .quat_wxyz
            .iter()
            .zip(&b.object_pose_world.quat_wxyz)
            .map(|(p, q)| p * q)
            .sum::<f32>()
            < 0.0
        {
            -1.0
        } else {
            1.0
        };
        lerp(
            a.object_pose_world.quat_wxyz[i],
            sign * b.object_pose_world.quat_wxyz[i],
        )
    });
    let norm = quat.iter().map(|q| q * q).sum::<f32>().sqrt();
    if norm > 0.0 {
        quat = quat.map(|q| q / norm);
    }
    let now = protocol::plan::PlanStep {
        t_s: 0.0,
        object_pose_world: protocol::plan::Pose {
            pos_m: lerp3(a.object_pose_world.pos_m, b.object_pose_world.pos_m),
            quat_wxyz: quat,
        },
        sliding_finger: a.sliding_finger,
        fingertip_palm_m: [0, 1, 2].map(|f| lerp3(a.fingertip_palm_m[f], b.fingertip_palm_m[f])),
        finger_joints_rad: [0, 1, 2].map(|f| lerp3(a.finger_joints_rad[f], b.finger_joints_rad[f])),
        arm_joints_rad: [0, 1, 2, 3, 4, 5].map(|j| lerp(a.arm_joints_rad[j], b.arm_joints_rad[j])),
    };
    let at = at_s as f32;
    let later = plan.steps[next..]
        .iter()
        .filter(|s| s.t_s - at > 1e-6)
        .map(|s| protocol::plan::PlanStep {
            t_s: s.t_s - at,
            ..*s
        });
    Ok(Plan::new(std::iter::once(now).chain(later).collect()))
}

/// Run `plan` on the simulated system ([`system_sim::SystemSim`]) on the in-process
/// bus, with `inject`ed faults. Simulated time advances [`system_sim::SIM_STEP_US`]
/// per host step.
pub fn run_in_process(
    plan: &Plan,
    key: &SigningKey,
    opts: &RunOptions,
    inject: &Injection,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    InProcessSystem::new(plan)?.run(plan, key, opts, inject, on_event)
}

/// The in-process system of [`run_in_process`] and the host's port on its bus, kept
/// between runs: a stopped run can be followed by another from where the boards
/// stopped (their faults still latched).
pub struct InProcessSystem {
    world: SimWorld,
    host: HostLink<virtual_can::VirtualCan>,
}

impl InProcessSystem {
    /// The boards at rest at `plan`'s first step, with plan slots large enough for it.
    pub fn new(plan: &Plan) -> Result<Self, RunError> {
        let largest = crate::upload::split_plan(plan)?
            .iter()
            .map(|p| p.bytes.len())
            .max()
            .unwrap_or(0);
        // Room for the largest part and its signature trailer.
        let capacity = (largest + protocol::auth::TRAILER_LEN).max(1024);
        let (world, port) = SimWorld::new(plan, capacity)?;
        Ok(InProcessSystem {
            world,
            host: HostLink::new(port),
        })
    }

    /// Run `plan` with `inject`ed faults (the bus faults for this run only).
    pub fn run(
        &mut self,
        plan: &Plan,
        key: &SigningKey,
        opts: &RunOptions,
        inject: &Injection,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<RunReport, RunError> {
        self.world.set_faults(inject.bus);
        let started = Cell::new(None::<u64>);
        let mut events = |e: &RunEvent| {
            if let RunEvent::Started { at_us } = e {
                started.set(Some(*at_us));
            }
            on_event(e);
        };
        // One simulated clock for host and boards: telemetry arrives when it was taken.
        let opts = RunOptions {
            max_clock_offset_us: 0,
            ..*opts
        };
        let report = {
            let (mut clock, mut idle) = self.world.run_parts(inject, &started);
            execute(
                &mut self.host,
                &mut clock,
                &mut idle,
                plan,
                key,
                &opts,
                &mut events,
            )
        };
        self.world.set_faults(FaultConfig::NONE);
        report
    }
}

/// Run `plan` on the boards on SocketCAN interface `iface`; `host_faults` drops and
/// duplicates frames at the host side (both directions; [`FaultConfig::NONE`] for a
/// plain run).
pub fn run_socketcan(
    iface: &str,
    plan: &Plan,
    key: &SigningKey,
    opts: &RunOptions,
    host_faults: FaultConfig,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    let sock = crate::upload::open_socket(iface).map_err(|source| {
        RunError::Upload(UploadError::Open {
            iface: iface.to_string(),
            source,
        })
    })?;
    let mut host = HostLink::new(FaultyCan::new(sock, host_faults));
    let mut clock = SystemClock::default();
    let mut idle = crate::upload::nap;
    execute(&mut host, &mut clock, &mut idle, plan, key, opts, on_event)
}

#[cfg(test)]
mod tests {
    use super::*;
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
        let mut s = Session {
            host: &mut host,
            clock: &mut clock,
            idle: &mut idle,
            opts: RunOptions::default(),
            nodes: Vec::new(),
            tick: 0,
            next_sync_us: 0,
            tick_sent_us: Vec::new(),
            log: Vec::new(),
            last_heard_us: BTreeMap::new(),
            now_us: 0,
            gaps: Vec::new(),
            begun: Vec::new(),
            statuses_scanned: 0,
        };
        // The previous run's end, repeated by the board before this run arms it.
        s.log.push(status(0x12, ExecState::Aborted));
        assert_eq!(s.check(0, None), None);
        s.log.push(status(0x12, ExecState::Armed));
        s.log.push(status(0x11, ExecState::Aborted));
        assert_eq!(s.check(0, None), None, "0x11 was not armed yet");
        s.log.push(status(0x12, ExecState::Running));
        s.log.push(status(0x12, ExecState::Aborted));
        assert_eq!(s.check(2, None), Some(RunFault::Aborted { node: 0x12 }));
    }
}
