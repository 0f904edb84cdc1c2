//! `host-planner`: the command line of the hand/arm system.
//!
//! One module per subcommand ([`commands`]); the planner is the `planner` crate, the
//! operations on a running system `host-ops`, the simulated boards `system-sim`. Every
//! failure reaches [`main`] as a [`CliError`] and leaves through one exit path: the
//! command's name and the error on stderr, exit status 1 (2 for `kin`, and for a run
//! that was stopped; clap's usage errors are 2 as well).

mod commands;
mod demo;
mod error;
mod json_lines;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands::{demo as demo_cmd, flash, forces, kin, plan, run, trace, upload};
use crate::error::CliError;

#[derive(Parser, Debug)]
#[command(
    name = "host-planner",
    version,
    about = "Planner and tools for in-hand object reconfiguration with a tendon-driven hand on a PUMA 560"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the end-to-end demo: plan the built-in scene, upload the plan to the
    /// simulated boards over the in-memory CAN bus with faults, verify it, print figures.
    Demo(demo_cmd::DemoArgs),
    /// Plan a scene file: writes PLAN (postcard), PLAN.json and PLAN.diag.json.
    Plan(plan::PlanArgs),
    /// Write a report (SVG plots and a summary table) for a plan written by `plan`.
    Report(plan::ReportArgs),
    /// Plan the built-in scene suite for several seeds; print success rate, planning
    /// times, energies and the optimiser comparison as tables (and JSON).
    Bench(plan::BenchArgs),
    /// Split a plan file into the boards' parts (arm joint trajectories, hand
    /// trajectory), upload each board its part and verify what each board stored.
    Upload(upload::UploadArgs),
    /// Execute a plan: upload, bring the boards up, start them on a common sync tick,
    /// monitor, stop everything on the first fault; writes a run report.
    Run(run::RunArgs),
    /// Update a board's firmware over CAN: seal the image for the board, upload it
    /// into the inactive slot, activate, wait for the board to boot the new version
    /// and watch for a rollback.
    Flash(flash::FlashArgs),
    /// Decode a `candump -L` log file into readable protocol messages.
    Decode(trace::DecodeArgs),
    /// Decode live traffic of a SocketCAN interface into readable protocol messages.
    Monitor(trace::MonitorArgs),
    /// Minimal contact forces: JSON lines on stdin (contacts, wrench, friction model),
    /// one JSON answer per line (see planner/MECHANICS.md).
    Forces,
    /// Kinematics and dynamics queries: JSON lines on stdin, one JSON answer per line.
    Kin {
        /// Which model, and the operation.
        #[command(subcommand)]
        model: kin::KinModel,
    },
}

impl Command {
    /// The subcommand's name, as error messages start with it.
    fn name(&self) -> &'static str {
        match self {
            Command::Demo(_) => "demo",
            Command::Plan(_) => "plan",
            Command::Report(_) => "report",
            Command::Bench(_) => "bench",
            Command::Upload(_) => "upload",
            Command::Run(_) => "run",
            Command::Flash(_) => "flash",
            Command::Decode(_) => "decode",
            Command::Monitor(_) => "monitor",
            Command::Forces => "forces",
            Command::Kin { .. } => "kin",
        }
    }

    fn run(self) -> Result<ExitCode, CliError> {
        match self {
            Command::Demo(args) => demo_cmd::run(args),
            Command::Plan(args) => plan::plan(args),
            Command::Report(args) => plan::report(args),
            Command::Bench(args) => plan::bench(args),
            Command::Upload(args) => upload::run(args),
            Command::Run(args) => run::run(args),
            Command::Flash(args) => flash::run(args),
            Command::Decode(args) => trace::decode(args),
            Command::Monitor(args) => trace::monitor(args),
            Command::Forces => forces::run(),
            Command::Kin { model } => kin::run_stdio(model),
        }
    }
}

fn main() -> ExitCode {
    let command = Cli::parse().command;
    let name = command.name();
    command.run().unwrap_or_else(|e| {
        eprintln!("host-planner {name}: {e}");
        ExitCode::from(e.status())
    })
}
