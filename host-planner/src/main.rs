//! `host-planner`: command line front end.

use std::io::{self, IsTerminal};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use host_planner::demo::{self, DemoOptions};
use host_planner::kin::{self, KinModel};
use host_planner::{trace, upload};
use indicatif::{ProgressBar, ProgressStyle};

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
    /// Run the end-to-end demo: build the demo plan, upload it to the simulated boards
    /// over the in-memory CAN bus with faults, verify it, print transfer figures.
    Demo {
        /// Seed of the bus fault generator.
        #[arg(long, default_value_t = DemoOptions::default().seed)]
        seed: u64,
        /// Probability per frame copy of each fault kind (drop, duplicate, reorder, bit flip).
        #[arg(long, default_value_t = DemoOptions::default().fault_rate)]
        fault_rate: f64,
        /// Upload chunk size in bytes (1..=2048).
        #[arg(long, default_value_t = DemoOptions::default().chunk_len)]
        chunk: usize,
        /// Flow control window of the boards, frames (0 = unlimited).
        #[arg(long, default_value_t = DemoOptions::default().window)]
        window: u8,
        /// Number of plan steps.
        #[arg(long, default_value_t = DemoOptions::default().steps)]
        steps: usize,
    },
    /// Upload a plan file to the boards and verify what each board stored.
    Upload {
        /// SocketCAN interface; without it, simulated boards on the in-process bus.
        #[arg(long)]
        iface: Option<String>,
        /// The plan (postcard form, as written by `plan`).
        plan: std::path::PathBuf,
    },
    /// Decode a `candump -L` log file into readable protocol messages.
    Decode {
        /// The log file.
        log: std::path::PathBuf,
    },
    /// Decode live traffic of a SocketCAN interface into readable protocol messages.
    Monitor {
        /// SocketCAN interface, e.g. can0 or vcan0.
        #[arg(long)]
        iface: String,
        /// Stop after this many frames.
        #[arg(long)]
        frames: Option<usize>,
    },
    /// Minimal contact forces: JSON lines on stdin (contacts, wrench, friction model),
    /// one JSON answer per line (see host-planner/MECHANICS.md).
    Forces,
    /// Kinematics and dynamics queries: JSON lines on stdin, one JSON answer per line.
    Kin {
        /// Which model.
        #[arg(value_enum)]
        model: KinModel,
        /// Operation: fk, ik, rne (puma) or fk, ik, tension (finger).
        op: String,
    },
}

/// A byte progress bar on a terminal, nothing otherwise.
fn progress_bar() -> Option<ProgressBar> {
    io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg:32} [{bar:40}] {bytes}/{total_bytes}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo {
            seed,
            fault_rate,
            chunk,
            window,
            steps,
        } => {
            let options = DemoOptions {
                seed,
                fault_rate,
                chunk_len: chunk,
                window,
                steps,
            };
            let bar = progress_bar();
            let result = demo::run(options, |name, done, total| {
                if let Some(bar) = &bar {
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                    bar.set_message(name);
                }
            });
            if let Some(bar) = bar {
                bar.finish_and_clear();
            }
            match result {
                Ok(report) => {
                    println!("{report}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("host-planner demo: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Upload { iface, plan } => {
            let (_, bytes) = match upload::read_plan(&plan) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("host-planner upload: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let bar = progress_bar();
            let progress = |node: protocol::NodeId, done: usize, total: usize| {
                if let Some(bar) = &bar {
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                    bar.set_message(format!("board {:#04x}", node.raw()));
                }
            };
            let result = match &iface {
                Some(iface) => {
                    upload::upload_socketcan(iface, &upload::system_nodes(), &bytes, progress)
                }
                None => upload::upload_in_process(&bytes, progress),
            };
            if let Some(bar) = &bar {
                bar.finish_and_clear();
            }
            match result {
                Ok(results) => {
                    for r in results {
                        println!(
                            "board {:#04x}: {} bytes verified (CRC and length read back), {} retries, {:.2} s",
                            r.node, r.bytes, r.retries, r.seconds
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("host-planner upload: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Decode { log } => {
            let file = match std::fs::File::open(&log) {
                Ok(f) => f,
                Err(e) => {
                    eprintln!("host-planner decode: cannot open {}: {e}", log.display());
                    return ExitCode::FAILURE;
                }
            };
            match trace::decode_log(io::BufReader::new(file), io::stdout().lock()) {
                Ok((frames, bad)) => {
                    eprintln!("{frames} frames decoded, {bad} lines skipped");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("host-planner decode: reading {} failed: {e}", log.display());
                    ExitCode::FAILURE
                }
            }
        }
        Command::Monitor { iface, frames } => {
            match trace::monitor(&iface, frames, io::stdout().lock()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("host-planner monitor: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Forces => {
            match host_planner::mechanics_cli::run_forces(io::stdin().lock(), io::stdout().lock()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("host-planner forces: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Kin { model, op } => {
            let stdin = io::stdin();
            match kin::run(model, &op, stdin.lock(), io::stdout().lock()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("host-planner kin: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
