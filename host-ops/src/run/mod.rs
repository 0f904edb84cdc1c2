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
//!
//! Modules: [`phases`] (one function per [`Phase`]), `session` (the host's side of
//! the running system: sync, log, liveness, emergency stop), [`fault`] (what stops a
//! run), `report` (the run report), [`plans`] (the way back, resuming), `in_process`.

mod fault;
mod in_process;
mod phases;
mod plans;
mod report;
mod session;

use host_link::{Clock, HostLink, SystemClock};
use protocol::auth::SigningKey;
use protocol::messages::Faults;
use protocol::plan::Plan;
use virtual_can::{FaultConfig, FaultyCan};

pub use fault::{ArmFailure, Outcome, RunFault};
pub use in_process::{InProcessSystem, run_in_process};
pub use phases::Phase;
pub use plans::{resume_plan, reversed_plan};
pub use report::{BoardRun, PathSample, RunReport, Tracking, planned_tip_m, write_report};
pub use system_sim::Injection;

use crate::upload::{UploadError, upload_to_with_key};
use session::Session;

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
    Phase(Phase),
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
    /// Boards reporting latched faults while the run was not told to clear them;
    /// nothing was sent to any board.
    #[error("boards with latched faults (clear them with --clear-faults once their cause is gone): {}", .0.iter().map(LatchedBoard::to_string).collect::<Vec<_>>().join(", "))]
    LatchedFaults(Vec<LatchedBoard>),
    /// Bad option.
    #[error("invalid run option: {0}")]
    Option(String),
}

/// A board that reported latched faults before a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatchedBoard {
    /// Board node id.
    pub node: u8,
    /// Its latched faults.
    pub faults: Faults,
}

impl std::fmt::Display for LatchedBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#04x} [{}]", self.node, fault::fault_list(self.faults))
    }
}

/// Run `plan` on the boards of [`topology::BOARDS`] over `host`: each board is
/// uploaded its part, signed with `key`, then driven through every [`Phase`].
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
    on_event(&RunEvent::Phase(Phase::Discovery));
    phases::discover(host, clock, idle, &nodes, opts)?;
    on_event(&RunEvent::Phase(Phase::Upload));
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
    let mut s = Session::new(host, clock, idle, *opts, nodes, t_begin);
    let duration_s = f64::from(plan.header.duration_s);
    let fault = s.drive(duration_s, on_event)?;
    let stop_us = s.now_us;
    let ending = conclude(&mut s, fault, on_event)?;
    let stats = s.host.stats();
    let run_s = s.now_us.saturating_sub(t_begin) as f64 * 1e-6 / opts.time_scale as f64;
    let outcome = match ending.fault {
        None => Outcome::Completed,
        Some(fault) => Outcome::Stopped {
            at_plan_s: s.start_us.map_or(-1.0, |t0| {
                (stop_us as f64 - t0 as f64) * 1e-6 / opts.time_scale as f64
            }),
            all_safe_in_time: ending.all_safe,
            fault,
        },
    };
    let mut report = report::analyse(
        plan,
        &report::RunLog {
            log: &s.log,
            gaps: &s.gaps,
            concluded_us: ending.completed_at_us,
            start_us: s.start_us,
            start_tick: s.start_tick,
            safe_after: &ending.safe_after,
            uploads: &uploads,
        },
        opts,
        outcome,
    );
    report.duration_s = run_s;
    report.not_at_rest = ending.not_at_rest;
    report.add_bus_load(stats_before, stats, run_s);
    Ok(report)
}

/// How the boards were left after the run's phases.
struct Ending {
    /// The fault that stopped the run.
    fault: Option<RunFault>,
    /// After a stop: per board, host us from the first stop frame to safe.
    safe_after: std::collections::BTreeMap<u8, u64>,
    /// After a stop: whether every remaining board was safe within the deadline.
    all_safe: bool,
    /// After a completed run: host time it completed at.
    completed_at_us: Option<u64>,
    /// After a completed run: boards that never confirmed drives off and
    /// pre-operational.
    not_at_rest: Vec<u8>,
}

/// After the phases: on a fault, stop every board and time how fast each was safe;
/// after a completed run, leave the system at rest (drives off, configuration state,
/// each board's heartbeat shows it; commands resent when lost).
fn conclude<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)>(
    s: &mut Session<'_, C, K, I>,
    fault: Option<RunFault>,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<Ending, RunError> {
    let mut ending = Ending {
        fault: None,
        safe_after: Default::default(),
        all_safe: true,
        completed_at_us: None,
        not_at_rest: Vec::new(),
    };
    if let Some(f) = fault {
        on_event(&RunEvent::Fault(f.clone()));
        ending.safe_after = s.stop_all(&f)?;
        let lost = f.lost_node();
        let deadline = s.host_us(s.opts.safe_deadline_us);
        ending.all_safe = s.nodes.iter().all(|n| {
            Some(n.raw()) == lost
                || ending
                    .safe_after
                    .get(&n.raw())
                    .is_some_and(|&t| t <= deadline)
        });
        ending.fault = Some(f);
    } else {
        ending.completed_at_us = Some(s.now_us);
        for n in s.nodes.clone() {
            if !s.rest(n)? {
                ending.not_at_rest.push(n.raw());
            }
        }
    }
    Ok(ending)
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
    let sock = host_link::socket::open(iface).map_err(|source| {
        RunError::Upload(UploadError::Open {
            iface: iface.to_string(),
            source,
        })
    })?;
    let mut host = HostLink::new(FaultyCan::new(sock, host_faults));
    let mut clock = SystemClock::default();
    let mut idle = host_link::socket::nap;
    execute(&mut host, &mut clock, &mut idle, plan, key, opts, on_event)
}
