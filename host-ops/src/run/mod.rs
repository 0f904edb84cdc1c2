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
//! Modules, each depending only on those before it: `options`, `fault` (what stops a
//! run), `event` (phases and progress), `error` (what prevents a run), `session` (the
//! host's side of the running system: sync, log, liveness, emergency stop), `phases`
//! (one function per [`Phase`]), `timeline` (the bus load and the boards' events over
//! a run), `report` (the run report), `plots` (its figures and files: `run.html`),
//! `plans` (the way back, resuming), `execute` (a whole run), `in_process` (on the simulated system).

mod error;
mod event;
mod execute;
mod fault;
mod in_process;
mod options;
mod phases;
mod plans;
mod plots;
mod report;
mod session;
mod timeline;

pub use error::{LatchedBoard, RunError};
pub use event::{Phase, RunEvent};
pub use execute::{execute, run_socketcan};
pub use fault::{ArmFailure, Outcome, RunFault};
pub use in_process::{InProcessSystem, run_in_process};
pub use options::{RunOptions, SAFE_DEADLINE_US};
pub use plans::{resume_plan, reversed_plan};
pub use plots::{Figure, write_report};
pub use report::{BoardRun, PathSample, RunReport, TensionSample, Tracking, planned_tip_m};
pub use system_sim::Injection;
pub use timeline::{BUS_BITRATE_BPS, BoardEvent, EventKind, LoadSample};
