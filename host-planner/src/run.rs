//! `host-planner run [--iface IFACE] PLAN`: execute a plan on the boards.
//!
//! 1. Wait until every board is heard on the bus, then upload the plan to every board
//!    and verify each board's CRC and length ([`crate::upload::upload_to`]).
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
//! [`run_in_process`] drives the simulated system ([`crate::sim::SystemSim`]) on the
//! in-process bus, with fault injection ([`Injection`]); [`run_socketcan`] a real bus.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use firmware_arc::ctc::JointReference;
use firmware_arc::player::PlanPlayer;
use host_link::{Clock, HostLink, Received, SystemClock};
use protocol::messages::{
    DriveState, EmergencyStop, ExecCommand, ExecState, Faults, Heartbeat, NmtCommand, NodeState,
    ParamId, ParamRequest, ParamValue, StopReason, Telemetry,
};
use protocol::plan::Plan;
use protocol::{Message, MessageClass, NodeId, Sync};
use serde::Serialize;
use virtual_can::{FaultConfig, VirtualBus};

use crate::demo::BOARDS;
use crate::upload::{UploadError, upload_to};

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

/// Per-board result of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoardRun {
    /// Node id.
    pub node: u8,
    /// What it is.
    pub name: String,
    /// Upload retransmissions.
    pub upload_retries: u32,
    /// Execution states reported, in order (repeats collapsed).
    pub exec_states: Vec<String>,
    /// Heartbeats received.
    pub heartbeats: usize,
    /// Faults reported at any time.
    pub faults_seen: Vec<String>,
    /// Whether it went silent.
    pub lost: bool,
    /// After a stop: time until its heartbeat showed a safe drive state, ms.
    pub safe_after_ms: Option<f64>,
    /// Largest loop-overrun count any of its tasks reported.
    pub loop_overruns: u32,
    /// Worst task execution time reported, us.
    pub max_exec_us: u32,
}

/// Tracking of one joint or fingertip.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tracking {
    /// Joint index (0..6) or finger index (0..3).
    pub index: usize,
    /// Samples compared.
    pub samples: usize,
    /// RMS error, rad or m.
    pub rms: f64,
    /// Largest error, rad or m.
    pub max: f64,
}

/// One telemetry sample against the plan: plan time, planned and achieved value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathSample {
    /// Plan time, s.
    pub t_s: f64,
    /// Planned (the boards' interpolated reference).
    pub planned: Vec<f64>,
    /// Achieved (telemetry).
    pub achieved: Vec<f64>,
}

/// The run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunReport {
    /// How it ended.
    pub outcome: Outcome,
    /// Plan duration, s.
    pub plan_duration_s: f64,
    /// Sync tick of plan time 0 (0 if never started).
    pub start_tick: u32,
    /// Per board.
    pub boards: Vec<BoardRun>,
    /// Arm joints (world-frame PUMA joint angles), rad.
    pub joints: Vec<Tracking>,
    /// Fingertip centres (palm frame), m.
    pub fingertips: Vec<Tracking>,
    /// Host/board clock offset used for the comparison, ms.
    pub clock_offset_ms: f64,
    /// Smallest and largest tendon tension reported, N.
    pub tension_range_n: Option<(f64, f64)>,
    /// Tendon tension reports.
    pub tension_samples: usize,
    /// Frames on the bus during the run (seen by the host, its own included).
    pub bus_frames: u64,
    /// Bus load at 1 Mbit/s over the run, percent (exact stuffed frame lengths).
    pub bus_load_percent: f64,
    /// Run duration, s (board time).
    pub duration_s: f64,
    /// Joint paths: (plan time, planned 6 joints, achieved 6 joints), 10 ms apart.
    pub joint_path: Vec<PathSample>,
    /// Fingertip paths: (plan time, planned 9 coordinates, achieved 9), m.
    pub fingertip_path: Vec<PathSample>,
}

impl RunReport {
    /// Worst joint error, rad.
    pub fn max_joint_error_rad(&self) -> f64 {
        self.joints.iter().map(|t| t.max).fold(0.0, f64::max)
    }

    /// Worst fingertip error, m.
    pub fn max_fingertip_error_m(&self) -> f64 {
        self.fingertips.iter().map(|t| t.max).fold(0.0, f64::max)
    }

    /// The report as markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# Run report\n");
        match &self.outcome {
            Outcome::Completed => {
                let _ = writeln!(s, "Outcome: **completed** (every board reported done).\n");
            }
            Outcome::Stopped {
                fault,
                at_plan_s,
                all_safe_in_time,
            } => {
                let _ = writeln!(
                    s,
                    "Outcome: **stopped** at plan time {at_plan_s:.3} s: {fault}. Remaining boards safe within {} ms: {}.\n",
                    SAFE_DEADLINE_US / 1000,
                    if *all_safe_in_time { "yes" } else { "**no**" }
                );
            }
        }
        let _ = writeln!(
            s,
            "Plan {:.2} s, start tick {}, run {:.2} s, {} frames, bus load {:.1} % at 1 Mbit/s, clock offset {:.1} ms.\n",
            self.plan_duration_s,
            self.start_tick,
            self.duration_s,
            self.bus_frames,
            self.bus_load_percent,
            self.clock_offset_ms
        );
        let _ = writeln!(
            s,
            "| board | node | execution | heartbeats | faults | lost | safe after | overruns | max exec |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---|:-:|---:|---:|---:|");
        for b in &self.boards {
            let _ = writeln!(
                s,
                "| {} | {:#04x} | {} | {} | {} | {} | {} | {} | {} us |",
                b.name,
                b.node,
                b.exec_states.join(" > "),
                b.heartbeats,
                if b.faults_seen.is_empty() {
                    "none".to_string()
                } else {
                    b.faults_seen.join(", ")
                },
                if b.lost { "yes" } else { "no" },
                b.safe_after_ms
                    .map_or("-".to_string(), |ms| format!("{ms:.1} ms")),
                b.loop_overruns,
                b.max_exec_us
            );
        }
        let _ = writeln!(s, "\n| tracked | samples | RMS | max |");
        let _ = writeln!(s, "|---|---:|---:|---:|");
        for t in &self.joints {
            let _ = writeln!(
                s,
                "| joint {} | {} | {:.2e} rad | {:.2e} rad |",
                t.index + 1,
                t.samples,
                t.rms,
                t.max
            );
        }
        for t in &self.fingertips {
            let _ = writeln!(
                s,
                "| fingertip {} | {} | {:.3} mm | {:.3} mm |",
                t.index + 1,
                t.samples,
                t.rms * 1e3,
                t.max * 1e3
            );
        }
        if let Some((lo, hi)) = self.tension_range_n {
            let _ = writeln!(
                s,
                "\nTendon tensions: {lo:.2} to {hi:.2} N ({} reports).",
                self.tension_samples
            );
        }
        s
    }
}

/// Errors that prevent a run (faults during the run are in the report instead).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The upload failed; nothing was started.
    #[error("upload failed, nothing started: {0}")]
    Upload(#[from] UploadError),
    /// The simulated system could not be built.
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// The bus refused a frame.
    #[error("sending on the bus failed: {0}")]
    Link(#[from] host_link::LinkError),
    /// Boards that were not heard on the bus; nothing was sent to any board.
    #[error("boards not on the bus (no boot message or heartbeat): {}", .0.iter().map(|n| format!("{n:#04x}")).collect::<Vec<_>>().join(", "))]
    Missing(Vec<u8>),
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
        for _ in 0..5 {
            let from = self.log.len();
            self.send(node, &Message::Nmt(NmtCommand::EnterOperational))?;
            self.send(node, &Message::Nmt(NmtCommand::EnableDrives))?;
            let up = self.run_until(300_000, from, |log| {
                log.iter().any(|r| {
                    r.node == node
                        && matches!(r.message(), Ok(Message::Heartbeat(h))
                            if h.state == NodeState::Operational && h.drive == DriveState::Enabled)
                })
            })?;
            if up {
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
    fn check(&self, from: usize, start_us: Option<u64>) -> Option<RunFault> {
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
        // (its status comes before its heartbeat): the faults are looked at first.
        if let Some(r) = self.log[from..].iter().find(
            |r| matches!(r.message(), Ok(Message::ExecStatus(s)) if s.state == ExecState::Aborted),
        ) {
            return Some(RunFault::Aborted { node: r.node.raw() });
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
        let from = self.log.len();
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
            for r in &self.log[from..] {
                if let Ok(Message::Heartbeat(h)) = r.message()
                    && h.drive != DriveState::Enabled
                {
                    safe.entry(r.node.raw())
                        .or_insert(r.at_us.saturating_sub(t0));
                }
            }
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

/// Run `plan` (encoded as `bytes`) on the boards of [`BOARDS`] over `host`.
pub fn execute<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    plan: &Plan,
    bytes: &[u8],
    opts: &RunOptions,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    if opts.time_scale == 0 || opts.sync_period_us == 0 {
        return Err(RunError::Option(
            "time scale and sync period must be positive".into(),
        ));
    }
    let nodes = crate::upload::system_nodes();
    // Every board must be on the bus (a boot message or a heartbeat) before anything
    // is sent to any of them.
    on_event(&RunEvent::Phase("discovery"));
    let mut missing = Vec::new();
    let start = clock.now_us();
    let limit = opts.discovery_timeout_us * opts.time_scale;
    for &n in &nodes {
        let left = limit.saturating_sub(clock.now_us() - start);
        if host.wait_for(clock, left, idle, |m| m.node == n).is_none() {
            missing.push(n.raw());
        }
    }
    if !missing.is_empty() {
        return Err(RunError::Missing(missing));
    }
    on_event(&RunEvent::Phase("upload"));
    let uploads = upload_to(host, &nodes, bytes, clock, idle, |n, done, total| {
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
    };
    for n in &nodes {
        s.last_heard_us.insert(n.raw(), t_begin);
    }
    let duration_s = f64::from(plan.header.duration_s);
    let mut start_tick = 0;
    let mut start_us = None;
    let fault = 'run: {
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
                if let Some(f) = s.check(0, None) {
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
        // Leave the system at rest: drives off, configuration state.
        for &n in &nodes {
            s.send(n, &Message::Nmt(NmtCommand::DisableDrives))?;
            s.send(n, &Message::Nmt(NmtCommand::EnterPreOperational))?;
        }
        let from = s.log.len();
        s.run_until(50_000, from, |_| false)?;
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
    let mut report = analyse(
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
    report.bus_frames = frames;
    report.bus_load_percent = if run_s > 0.0 {
        bits as f64 / (run_s * 1e6) * 100.0
    } else {
        0.0
    };
    Ok(report)
}

/// The planned arm reference the ARC boards interpolate, sampled every millisecond.
fn arm_reference(plan: &Plan, bytes: &[u8]) -> Vec<[f64; 6]> {
    let mut player = PlanPlayer::default();
    if player.load(bytes).is_err() || player.arm(bytes, 0).is_err() {
        return Vec::new();
    }
    let n = (f64::from(plan.header.duration_s) * 1000.0).ceil() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut r = JointReference::default();
    for k in 0..n {
        let now_us = k as u64 * 1000;
        player.sample(Some(bytes), now_us, Some((0, 0)), 10_000, &mut r);
        out.push(r.q_rad);
    }
    out
}

/// The planned fingertip centre of `finger` at plan time `t_s` (palm frame, m): the
/// plan's steps linearly interpolated, as the tendon controller's player does.
pub fn planned_tip_m(plan: &Plan, finger: usize, t_s: f64) -> [f64; 3] {
    let s = &plan.steps;
    let at = |k: usize| s[k].fingertip_palm_m[finger].map(f64::from);
    if s.is_empty() {
        return [0.0; 3];
    }
    if t_s <= f64::from(s[0].t_s) {
        return at(0);
    }
    for k in 1..s.len() {
        let (t0, t1) = (f64::from(s[k - 1].t_s), f64::from(s[k].t_s));
        if t_s <= t1 {
            let u = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 1.0 };
            let (a, b) = (at(k - 1), at(k));
            return core::array::from_fn(|i| a[i] + u * (b[i] - a[i]));
        }
    }
    at(s.len() - 1)
}

fn joint_of(node: u8, axis: u8) -> Option<usize> {
    match node {
        0x11 if axis < 4 => Some(usize::from(axis)),
        0x12 if axis < 2 => Some(4 + usize::from(axis)),
        _ => None,
    }
}

fn rms_max(e: &[f64]) -> (f64, f64) {
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
    (rms, e.iter().copied().fold(0.0, f64::max))
}

#[allow(clippy::too_many_arguments)]
fn analyse(
    plan: &Plan,
    log: &[Received],
    gaps: &[u64],
    concluded_us: Option<u64>,
    start_us: Option<u64>,
    opts: &RunOptions,
    outcome: Outcome,
    start_tick: u32,
    safe_after: &BTreeMap<u8, u64>,
    uploads: &[crate::upload::BoardResult],
) -> RunReport {
    let scale = opts.time_scale.max(1) as f64;
    let duration_s = f64::from(plan.header.duration_s);
    let plan_t = |at_us: u64| start_us.map(|t0| (at_us as f64 - t0 as f64) * 1e-6 / scale);
    let lost = match &outcome {
        Outcome::Stopped {
            fault: RunFault::NodeSilent { node, .. },
            ..
        } => Some(*node),
        _ => None,
    };
    let end_s = match &outcome {
        Outcome::Stopped { at_plan_s, .. } => at_plan_s.min(duration_s),
        Outcome::Completed => duration_s,
    };
    // Samples during the plan (and before any stop).
    let mut axis: Vec<(f64, usize, f64)> = Vec::new();
    let mut tips: Vec<(f64, usize, [f64; 3])> = Vec::new();
    let mut tensions: Vec<f64> = Vec::new();
    for r in log {
        let Ok(Message::Telemetry(t)) = r.message() else {
            continue;
        };
        if gaps.contains(&r.at_us) {
            continue;
        }
        let Some(ts) = plan_t(r.at_us) else { continue };
        match t {
            _ if ts < 0.0 || ts > end_s => {}
            Telemetry::Tendons { tension_cn, .. } => {
                tensions.extend(tension_cn.iter().map(|&c| f64::from(c) * 0.01));
            }
            Telemetry::Axis {
                axis: a,
                position_urad,
                ..
            } => {
                if let Some(j) = joint_of(r.node.raw(), a) {
                    axis.push((ts, j, f64::from(position_urad) * 1e-6));
                }
            }
            Telemetry::Fingertip {
                finger,
                tip_palm_um,
            } if usize::from(finger) < 3 => {
                tips.push((
                    ts,
                    usize::from(finger),
                    tip_palm_um.map(|v| f64::from(v) * 1e-6),
                ));
            }
            _ => {}
        }
    }
    let bytes = plan.encode().unwrap_or_default();
    let reference = arm_reference(plan, &bytes);
    let ref_at = |t: f64, j: usize| -> f64 {
        if reference.is_empty() {
            return 0.0;
        }
        let k = ((t * 1000.0).round().max(0.0) as usize).min(reference.len() - 1);
        reference[k][j]
    };
    // One constant host/board offset (the host knows plan time from when it sent the
    // start tick, the boards from when it arrived; reports arrive a little after they
    // were taken): the best within +-20 ms, in 0.5 ms steps, from the joints if any.
    let joint_errors = |off: f64| -> Vec<f64> {
        axis.iter()
            .map(|&(t, j, q)| (q - ref_at(t - off, j)).abs())
            .collect()
    };
    let tip_errors = |off: f64| -> Vec<f64> {
        tips.iter()
            .map(|(t, f, p)| {
                let q = planned_tip_m(plan, *f, t - off);
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            })
            .collect()
    };
    let best = |err: &dyn Fn(f64) -> Vec<f64>| -> f64 {
        (-40..=40)
            .map(|k| f64::from(k) * 0.5e-3)
            .min_by(|a, b| rms_max(&err(*a)).0.total_cmp(&rms_max(&err(*b)).0))
            .unwrap_or(0.0)
    };
    let off_joints = if axis.is_empty() {
        0.0
    } else {
        best(&joint_errors)
    };
    let off_tips = if tips.is_empty() {
        0.0
    } else {
        best(&tip_errors)
    };
    let je = joint_errors(off_joints);
    let te = tip_errors(off_tips);
    let joints = (0..6)
        .filter_map(|j| {
            let e: Vec<f64> = axis
                .iter()
                .zip(&je)
                .filter(|((_, jj, _), _)| *jj == j)
                .map(|(_, e)| *e)
                .collect();
            (!e.is_empty()).then(|| {
                let (rms, max) = rms_max(&e);
                Tracking {
                    index: j,
                    samples: e.len(),
                    rms,
                    max,
                }
            })
        })
        .collect();
    let fingertips = (0..3)
        .filter_map(|f| {
            let e: Vec<f64> = tips
                .iter()
                .zip(&te)
                .filter(|((_, ff, _), _)| *ff == f)
                .map(|(_, e)| *e)
                .collect();
            (!e.is_empty()).then(|| {
                let (rms, max) = rms_max(&e);
                Tracking {
                    index: f,
                    samples: e.len(),
                    rms,
                    max,
                }
            })
        })
        .collect();
    // Paths on a 10 ms grid: the latest sample of each joint / tip up to that time.
    let mut joint_path = Vec::new();
    let mut fingertip_path = Vec::new();
    let mut last_q = [f64::NAN; 6];
    let mut last_tip = [[f64::NAN; 3]; 3];
    let (mut ia, mut it) = (0, 0);
    let mut t = 0.0;
    while t <= end_s + 1e-9 {
        while ia < axis.len() && axis[ia].0 - off_joints <= t {
            last_q[axis[ia].1] = axis[ia].2;
            ia += 1;
        }
        while it < tips.len() && tips[it].0 - off_tips <= t {
            last_tip[tips[it].1] = tips[it].2;
            it += 1;
        }
        if !axis.is_empty() {
            joint_path.push(PathSample {
                t_s: t,
                planned: (0..6).map(|j| ref_at(t, j)).collect(),
                achieved: last_q.to_vec(),
            });
        }
        if !tips.is_empty() {
            fingertip_path.push(PathSample {
                t_s: t,
                planned: (0..3).flat_map(|f| planned_tip_m(plan, f, t)).collect(),
                achieved: last_tip.iter().flatten().copied().collect(),
            });
        }
        t += 0.01;
    }
    let boards = BOARDS
        .iter()
        .map(|&(id, _, name)| {
            let mine = || log.iter().filter(move |r| r.node.raw() == id);
            let mut exec_states: Vec<String> = Vec::new();
            let mut faults = Faults::NONE;
            let mut heartbeats = 0;
            let (mut overruns, mut max_exec_us) = (0, 0);
            for r in mine() {
                match r.message() {
                    // After a completed run the host disables the drives: what the
                    // players report then is not part of the run.
                    Ok(Message::ExecStatus(_)) if concluded_us.is_some_and(|t| r.at_us > t) => {}
                    Ok(Message::ExecStatus(st)) => {
                        let name = format!("{:?}", st.state);
                        if exec_states.last() != Some(&name) {
                            exec_states.push(name);
                        }
                    }
                    Ok(Message::Heartbeat(Heartbeat { faults: f, .. })) => {
                        heartbeats += 1;
                        faults.insert(f);
                    }
                    Ok(Message::Telemetry(Telemetry::Timing {
                        max_exec_us: e,
                        overruns: o,
                        ..
                    })) => {
                        overruns = overruns.max(o);
                        max_exec_us = max_exec_us.max(e);
                    }
                    _ => {}
                }
            }
            BoardRun {
                node: id,
                name: name.to_string(),
                upload_retries: uploads
                    .iter()
                    .find(|u| u.node == id)
                    .map_or(0, |u| u.retries),
                exec_states,
                heartbeats,
                faults_seen: fault_names(faults),
                lost: lost == Some(id),
                safe_after_ms: safe_after.get(&id).map(|&us| us as f64 / scale / 1000.0),
                loop_overruns: overruns,
                max_exec_us,
            }
        })
        .collect();
    let tension_range_n = (!tensions.is_empty()).then(|| {
        (
            tensions.iter().copied().fold(f64::INFINITY, f64::min),
            tensions.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    });
    RunReport {
        outcome,
        plan_duration_s: duration_s,
        start_tick,
        boards,
        joints,
        fingertips,
        clock_offset_ms: off_joints * 1e3,
        tension_range_n,
        tension_samples: tensions.len(),
        bus_frames: 0,
        bus_load_percent: 0.0,
        duration_s: 0.0,
        joint_path,
        fingertip_path,
    }
}

/// Faults injected into an in-process run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Injection {
    /// Cut the power of board `node` at plan time `t_s`.
    pub kill: Option<(NodeId, f64)>,
    /// The host stalls at plan time `.0` for `.1` seconds: it sends and reads nothing
    /// while the boards run on (heartbeat loss on the boards' side).
    pub host_stall: Option<(f64, f64)>,
    /// Bus faults (drops, duplicates, reordering, bit flips, with their seed) from the
    /// start, upload included.
    pub bus: FaultConfig,
}

impl Default for Injection {
    fn default() -> Self {
        Injection {
            kill: None,
            host_stall: None,
            bus: FaultConfig::NONE,
        }
    }
}

/// Run `plan` on the simulated system ([`crate::sim::SystemSim`]) on the in-process
/// bus, with `inject`ed faults. Simulated time advances [`SIM_STEP_US`] per host step.
pub fn run_in_process(
    plan: &Plan,
    opts: &RunOptions,
    inject: &Injection,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    let bytes = plan
        .encode()
        .map_err(|e| RunError::Option(format!("plan does not encode: {e}")))?;
    let bus = VirtualBus::default();
    let mut host = HostLink::new(bus.attach());
    let mut sim = crate::sim::SystemSim::new(&bus, plan, bytes.len().max(1024))?;
    bus.set_faults(inject.bus);
    let time_us = Cell::new(0u64);
    let mut clock = SharedClock {
        now_us: &time_us,
        step_us: SIM_STEP_US,
    };
    let started = Cell::new(None::<u64>);
    let mut stall = inject.host_stall;
    let kill = inject.kill;
    let mut idle = |now: u64| {
        let plan_us = |t_s: f64| started.get().map(|t0| t0 + (t_s * 1e6) as u64);
        if let Some((node, t_s)) = kill
            && plan_us(t_s).is_some_and(|t| now >= t)
        {
            sim.kill(node);
        }
        sim.poll(now);
        if let Some((at_s, for_s)) = stall
            && plan_us(at_s).is_some_and(|t| now >= t)
        {
            // The boards run on while the host is away; its clock jumps.
            stall = None;
            let end = now + (for_s * 1e6) as u64;
            let mut t = now;
            while t < end {
                t += SIM_STEP_US;
                sim.poll(t);
            }
            time_us.set(end);
        }
    };
    let mut events = |e: &RunEvent| {
        if let RunEvent::Started { at_us } = e {
            started.set(Some(*at_us));
        }
        on_event(e);
    };
    execute(
        &mut host,
        &mut clock,
        &mut idle,
        plan,
        &bytes,
        opts,
        &mut events,
    )
}

/// Simulated time per host step of an in-process run, us.
const SIM_STEP_US: u64 = 20;

/// A simulated clock that fault injection can move forward (a host stall).
struct SharedClock<'a> {
    now_us: &'a Cell<u64>,
    step_us: u64,
}

impl Clock for SharedClock<'_> {
    fn now_us(&mut self) -> u64 {
        self.now_us.set(self.now_us.get() + self.step_us);
        self.now_us.get()
    }
}

/// Run `plan` on the boards on SocketCAN interface `iface`.
pub fn run_socketcan(
    iface: &str,
    plan: &Plan,
    opts: &RunOptions,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    use socketcan::{CanSocket, Socket};
    let bytes = plan
        .encode()
        .map_err(|e| RunError::Option(format!("plan does not encode: {e}")))?;
    let open = |source| {
        RunError::Upload(UploadError::Open {
            iface: iface.to_string(),
            source,
        })
    };
    let sock = CanSocket::open(iface).map_err(open)?;
    sock.set_nonblocking(true).map_err(open)?;
    let mut host = HostLink::new(sock);
    let mut clock = SystemClock::default();
    let mut idle = |_| std::thread::sleep(std::time::Duration::from_micros(100));
    execute(
        &mut host, &mut clock, &mut idle, plan, &bytes, opts, on_event,
    )
}

/// Write `report` as `run.json` and `summary.md` into `dir` (created), each through
/// a temporary file and a rename.
pub fn write_report(report: &RunReport, dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    for (name, text) in [("run.json", json), ("summary.md", report.to_markdown())] {
        let tmp = dir.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, dir.join(name))?;
    }
    Ok(())
}
