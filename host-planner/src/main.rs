//! `host-planner`: command line front end.

use std::io::{self, IsTerminal};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use host_ops::{flash, trace, upload};
use host_planner::demo::{self, DemoOptions};
use host_planner::kin::{self, KinModel};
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
    /// Run the end-to-end demo: plan the built-in scene, upload the plan to the
    /// simulated boards over the in-memory CAN bus with faults, verify it, print figures.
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
        /// Upload a synthetic plan of this many steps instead of planning the scene
        /// (500 steps make about 64 KiB).
        #[arg(long)]
        synthetic: Option<usize>,
    },
    /// Plan a scene file: writes PLAN (postcard), PLAN.json and PLAN.diag.json.
    Plan {
        /// Scene file (TOML, see examples/scenes/).
        scene: std::path::PathBuf,
        /// Output plan file (default: the scene's name with extension .plan).
        #[arg(short, long)]
        output: Option<std::path::PathBuf>,
        /// Seed of the local planner.
        #[arg(long)]
        seed: Option<u64>,
        /// Local optimiser: accelerated-sa, plain-sa or greedy.
        #[arg(long, default_value = "accelerated-sa")]
        algorithm: String,
    },
    /// Write a report (SVG plots and a summary table) for a plan written by `plan`.
    Report {
        /// The plan file (its PLAN.diag.json is read too).
        plan: std::path::PathBuf,
        /// Output directory (default: PLAN.report).
        #[arg(short, long)]
        output: Option<std::path::PathBuf>,
    },
    /// Plan the built-in scene suite for several seeds; print success rate, planning
    /// times, energies and the optimiser comparison as tables (and JSON).
    Bench {
        /// Seeds 1..=N.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// Also write the report as JSON to this file.
        #[arg(long)]
        json: Option<std::path::PathBuf>,
    },
    /// Split a plan file into the boards' parts (arm joint trajectories, hand
    /// trajectory), upload each board its part and verify what each board stored.
    Upload {
        /// SocketCAN interface; without it, simulated boards on the in-process bus.
        #[arg(long)]
        iface: Option<String>,
        /// Signing key file: the 32-byte Ed25519 seed as 64 hex digits. Without it the
        /// public development key (never for production) signs.
        #[arg(long)]
        key: Option<std::path::PathBuf>,
        /// The plan (postcard form, as written by `plan`).
        plan: std::path::PathBuf,
    },
    /// Execute a plan: upload, bring the boards up, start them on a common sync tick,
    /// monitor, stop everything on the first fault; writes a run report.
    Run {
        /// SocketCAN interface; without it, the simulated system on the in-process bus.
        #[arg(long)]
        iface: Option<String>,
        /// The plan (postcard form, as written by `plan`).
        plan: std::path::PathBuf,
        /// Report directory (default: PLAN.run/).
        #[arg(short, long)]
        out: Option<std::path::PathBuf>,
        /// Signing key file: the 32-byte Ed25519 seed as 64 hex digits. Without it the
        /// public development key (never for production) signs.
        #[arg(long)]
        key: Option<std::path::PathBuf>,
        /// Board clocks run this many times slower than real time (emulated boards).
        #[arg(long, default_value_t = 1)]
        time_scale: u64,
        /// Operator emergency stop at this plan time, s.
        #[arg(long)]
        stop_at: Option<f64>,
        /// Resume a stopped plan: run it from the last step at or before this plan
        /// time, s (the `at_plan_s` of the stopped run's report).
        #[arg(long)]
        from: Option<f64>,
        /// Clear the boards' latched faults (e.g. the previous run's emergency stop)
        /// before bring-up; without it such boards refuse the run.
        #[arg(long)]
        clear_faults: bool,
        /// In-process only: cut a board's power, NODE@SECONDS of plan time (e.g. 0x12@1.0).
        #[arg(long)]
        kill: Option<String>,
        /// In-process only: the host stalls, AT,SECONDS (plan time, duration), e.g. 1.0,0.8.
        #[arg(long)]
        host_stall: Option<String>,
        /// Probability of each bus fault per frame: in process drop, duplicate, reorder
        /// and bit flip on the simulated bus; with --iface drop and duplicate at the host
        /// side (both directions).
        #[arg(long, default_value_t = 0.0)]
        fault_rate: f64,
    },
    /// Update a board's firmware over CAN: seal the image for the board, upload it
    /// into the inactive slot, activate, wait for the board to boot the new version
    /// and watch for a rollback.
    Flash {
        /// SocketCAN interface; without it, a simulated bootloader board on the
        /// in-process bus with a file-backed flash in a temporary directory.
        #[arg(long)]
        iface: Option<String>,
        /// The board's node id (decimal or 0x hex).
        #[arg(long, value_parser = parse_node)]
        node: protocol::NodeId,
        /// Signing key file: the 32-byte Ed25519 seed as 64 hex digits. Without it the
        /// public development key (never for production) signs.
        #[arg(long)]
        key: Option<std::path::PathBuf>,
        /// IMAGE is a raw binary: put an image info with this version (X.Y.Z) in front.
        #[arg(long)]
        wrap: Option<String>,
        /// How long to watch for a rollback after the new image booted, ms.
        #[arg(long, default_value_t = 3000)]
        health_window_ms: u64,
        /// How long to wait for the board's `Boot` message after `Activate`, ms.
        #[arg(long, default_value_t = 5000)]
        boot_timeout_ms: u64,
        /// The firmware image (starting with its VFW1 image info, unless --wrap).
        image: std::path::PathBuf,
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
        /// Fail when no frame arrives for this many seconds (default: wait forever).
        #[arg(long)]
        silence_s: Option<f64>,
    },
    /// Minimal contact forces: JSON lines on stdin (contacts, wrench, friction model),
    /// one JSON answer per line (see planner/MECHANICS.md).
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

/// `host-planner plan`.
fn plan_command(
    scene_path: &std::path::Path,
    output: Option<std::path::PathBuf>,
    seed: Option<u64>,
    algorithm: &str,
) -> ExitCode {
    use planner::{PlanOptions, Progress};
    let scene = match planner::Scene::load(scene_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("host-planner plan: {e}");
            return ExitCode::FAILURE;
        }
    };
    let Some(algorithm) = planner::parse_algorithm(algorithm) else {
        eprintln!(
            "host-planner plan: unknown algorithm {algorithm:?} (accelerated-sa, plain-sa, greedy)"
        );
        return ExitCode::from(2);
    };
    let mut options = PlanOptions::default();
    options.local.algorithm = algorithm;
    if let Some(seed) = seed {
        options.local.seed = seed;
    }
    let output = output.unwrap_or_else(|| {
        let stem = scene_path
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
        std::path::PathBuf::from(format!("{stem}.plan"))
    });
    let bar = io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} segments")
                .expect("static template"),
        );
        bar
    });
    let result = planner::plan_scene(&scene, &options, &mut |p| {
        if let Some(bar) = &bar {
            match p {
                Progress::Global { subgoals, .. } => bar.set_length(subgoals as u64),
                Progress::Segment { index, energy, .. } => {
                    bar.set_position(index as u64 + 1);
                    bar.set_message(format!("energy {energy:.3}"));
                }
            }
        }
    });
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let out = match result {
        Ok(out) => out,
        Err(e) => {
            eprintln!("host-planner plan: {}: {e}", scene_path.display());
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = planner::write_outputs(&out, &output) {
        eprintln!("host-planner plan: cannot write {}: {e}", output.display());
        return ExitCode::FAILURE;
    }
    let d = &out.diagnostics;
    println!(
        "{}: {} segments, {} steps, {:.2} s of motion, total energy {:.3}, planned in {:.3} s -> {}",
        scene_path.display(),
        d.segments.len(),
        out.plan.steps.len(),
        out.plan.header.duration_s,
        d.energy_total,
        d.time_s,
        output.display()
    );
    ExitCode::SUCCESS
}

/// A byte progress bar on a terminal, nothing otherwise.
fn bar_style() -> ProgressStyle {
    ProgressStyle::with_template("{msg:32} [{bar:40}] {bytes}/{total_bytes}")
        .expect("static template")
        .progress_chars("=> ")
}

fn progress_bar() -> Option<ProgressBar> {
    io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(0);
        bar.set_style(bar_style());
        bar
    })
}

fn parse_node(text: &str) -> Result<protocol::NodeId, String> {
    let value = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => text.parse::<u8>(),
    }
    .map_err(|e| format!("{text}: {e}"))?;
    protocol::NodeId::new(value)
        .filter(|n| !n.is_broadcast())
        .ok_or_else(|| format!("{text}: node ids are 1..=127"))
}

fn run_flash(
    iface: Option<String>,
    node: protocol::NodeId,
    key: Option<std::path::PathBuf>,
    wrap: Option<String>,
    health_window_ms: u64,
    boot_timeout_ms: u64,
    image: std::path::PathBuf,
) -> Result<flash::FlashReport, String> {
    let wrap = match &wrap {
        Some(text) => {
            Some(flash::parse_version(text).ok_or(format!("--wrap {text}: expected X.Y.Z"))?)
        }
        None => None,
    };
    let image = flash::read_image(&image, wrap).map_err(|e| e.to_string())?;
    let key = match &key {
        Some(path) => upload::load_signing_key(path).map_err(|e| e.to_string())?,
        None => {
            eprintln!(
                "host-planner flash: signing with the development key (public, never for production); use --key FILE"
            );
            upload::dev_signing_key()
        }
    };
    let bar = progress_bar();
    let progress = |done: usize, total: usize| {
        if let Some(bar) = &bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(format!("board {:#04x}", node.raw()));
        }
    };
    let job = flash::FlashJob {
        node,
        image: &image,
        key: &key,
        health_window_us: health_window_ms * 1000,
        boot_timeout_us: boot_timeout_ms * 1000,
    };
    let result = match &iface {
        Some(iface) => flash::flash_socketcan(iface, job, progress),
        None => {
            let dir =
                std::env::temp_dir().join(format!("host-planner-flash-{}", std::process::id()));
            std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            eprintln!(
                "host-planner flash: simulated board {:#04x} (factory image {}.{}.{}), flash file in {}",
                node.raw(),
                flash::SIM_FACTORY_VERSION[0],
                flash::SIM_FACTORY_VERSION[1],
                flash::SIM_FACTORY_VERSION[2],
                dir.display()
            );
            let r = flash::SimBench::new(node, &dir, image.len().max(4096)).and_then(|mut b| {
                b.health_window_us = job.health_window_us;
                b.flash(&image, &key, progress)
            });
            let _ = std::fs::remove_dir_all(&dir);
            r
        }
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    result.map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo {
            seed,
            fault_rate,
            chunk,
            window,
            synthetic,
        } => {
            let options = DemoOptions {
                seed,
                fault_rate,
                chunk_len: chunk,
                window,
                synthetic_steps: synthetic,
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
        Command::Plan {
            scene,
            output,
            seed,
            algorithm,
        } => plan_command(&scene, output, seed, &algorithm),
        Command::Report { plan, output } => {
            match planner::report_plan_file(&plan, output.as_deref()) {
                Ok(files) => {
                    println!("{files:#?}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("host-planner report: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Bench { seeds, json } => {
            let seeds: Vec<u64> = (1..=seeds.max(1)).collect();
            let report = planner::run_suite(&seeds, &planner::SuiteOptions::default());
            println!("{report}");
            if let Some(path) = json {
                let text = match serde_json::to_string_pretty(&report) {
                    Ok(t) => t,
                    Err(e) => {
                        eprintln!("host-planner bench: cannot encode the report: {e}");
                        return ExitCode::FAILURE;
                    }
                };
                if let Err(e) = std::fs::write(&path, text) {
                    eprintln!("host-planner bench: cannot write {}: {e}", path.display());
                    return ExitCode::FAILURE;
                }
            }
            if report.success_rate < 1.0 {
                eprintln!("host-planner bench: not every scene was planned for every seed");
                return ExitCode::FAILURE;
            }
            ExitCode::SUCCESS
        }
        Command::Run {
            iface,
            plan,
            out,
            key,
            time_scale,
            stop_at,
            from,
            clear_faults,
            kill,
            host_stall,
            fault_rate,
        } => run_command(
            iface,
            &plan,
            out,
            key,
            time_scale,
            Control {
                stop_at,
                from,
                clear_faults,
            },
            Faults {
                kill,
                host_stall,
                fault_rate,
            },
        ),
        Command::Upload { iface, key, plan } => {
            let parts = match upload::read_plan(&plan).and_then(|(p, _)| upload::split_plan(&p)) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("host-planner upload: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let key = match &key {
                Some(path) => match upload::load_signing_key(path) {
                    Ok(k) => k,
                    Err(e) => {
                        eprintln!("host-planner upload: {e}");
                        return ExitCode::FAILURE;
                    }
                },
                None => {
                    eprintln!(
                        "host-planner upload: signing with the development key (public, never for production); use --key FILE"
                    );
                    upload::dev_signing_key()
                }
            };
            // One progress bar per board (its part, sealed).
            let bars = progress_bar().map(|_| {
                let multi = indicatif::MultiProgress::new();
                let bars: Vec<(protocol::NodeId, ProgressBar)> = parts
                    .iter()
                    .map(|upload::Part { node, bytes }| {
                        let name = topology::board(*node).map_or("board", |b| b.name);
                        // Drawn only once it is in `multi`, with its name and length.
                        let bar = ProgressBar::hidden()
                            .with_style(bar_style())
                            .with_message(format!("{name} ({:#04x})", node.raw()));
                        bar.set_length((bytes.len() + protocol::auth::TRAILER_LEN) as u64);
                        (*node, multi.add(bar))
                    })
                    .collect();
                (multi, bars)
            });
            let progress = |node: protocol::NodeId, done: usize, total: usize| {
                if let Some((_, bars)) = &bars
                    && let Some((_, bar)) = bars.iter().find(|(n, _)| *n == node)
                {
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                }
            };
            let result = match &iface {
                Some(iface) => upload::upload_socketcan(iface, &parts, &key, progress),
                None => upload::upload_in_process(&parts, &key, progress),
            };
            if let Some((multi, bars)) = &bars {
                for (_, bar) in bars {
                    bar.finish();
                }
                let _ = multi.clear();
            }
            match result {
                Ok(results) => {
                    for r in results {
                        let name = topology::board_raw(r.node).map_or("board", |b| b.name);
                        println!(
                            "{name} ({:#04x}): its part, {} bytes sealed with counter {}, verified (CRC and length read back), {} retries, {:.2} s",
                            r.node, r.bytes, r.counter, r.retries, r.seconds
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
        Command::Flash {
            iface,
            node,
            key,
            wrap,
            health_window_ms,
            boot_timeout_ms,
            image,
        } => match run_flash(
            iface,
            node,
            key,
            wrap,
            health_window_ms,
            boot_timeout_ms,
            image,
        ) {
            Ok(r) => {
                println!(
                    "board {:#04x}: {} bytes sealed with counter {}, booted version {}.{}.{} and stayed up through the health window, {} retries, {:.2} s",
                    r.node,
                    r.bytes,
                    r.counter,
                    r.version[0],
                    r.version[1],
                    r.version[2],
                    r.retries,
                    r.seconds
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("host-planner flash: {e}");
                ExitCode::FAILURE
            }
        },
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
        Command::Monitor {
            iface,
            frames,
            silence_s,
        } => {
            let silence = match silence_s.map(std::time::Duration::try_from_secs_f64) {
                None => None,
                Some(Ok(d)) if !d.is_zero() => Some(d),
                Some(_) => {
                    eprintln!(
                        "host-planner monitor: --silence-s must be a positive number of seconds"
                    );
                    return ExitCode::FAILURE;
                }
            };
            match trace::monitor(&iface, frames, silence, io::stdout().lock()) {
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

/// Parse `NODE@SECONDS` (node decimal or 0x hex).
fn parse_kill(text: &str) -> Result<(protocol::NodeId, f64), String> {
    let bad = || format!("--kill {text:?}: expected NODE@SECONDS, e.g. 0x12@1.0");
    let (node, t) = text.split_once('@').ok_or_else(bad)?;
    let raw = match node.strip_prefix("0x") {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => node.parse(),
    }
    .map_err(|_| bad())?;
    let node = protocol::NodeId::new(raw)
        .filter(|n| !n.is_broadcast())
        .ok_or_else(|| format!("--kill {text:?}: node id must be 1..=127"))?;
    let t: f64 = t.parse().map_err(|_| bad())?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(bad());
    }
    Ok((node, t))
}

/// Parse `AT,SECONDS` (both non-negative seconds).
fn parse_stall(text: &str) -> Result<(f64, f64), String> {
    let bad = || format!("--host-stall {text:?}: expected AT,SECONDS, e.g. 1.0,0.8");
    let (at, d) = text.split_once(',').ok_or_else(bad)?;
    let (at, d): (f64, f64) = (
        at.parse().map_err(|_| bad())?,
        d.parse().map_err(|_| bad())?,
    );
    if !(at.is_finite() && d.is_finite() && at >= 0.0 && d > 0.0 && d < 60.0) {
        return Err(bad());
    }
    Ok((at, d))
}

/// The operator's flags of `run`.
struct Control {
    stop_at: Option<f64>,
    from: Option<f64>,
    clear_faults: bool,
}

/// The fault-injection flags of `run`.
struct Faults {
    kill: Option<String>,
    host_stall: Option<String>,
    fault_rate: f64,
}

fn run_command(
    iface: Option<String>,
    plan_path: &std::path::Path,
    out: Option<std::path::PathBuf>,
    key: Option<std::path::PathBuf>,
    time_scale: u64,
    control: Control,
    faults: Faults,
) -> ExitCode {
    let Control {
        stop_at,
        from,
        clear_faults,
    } = control;
    let Faults {
        kill,
        host_stall,
        fault_rate,
    } = faults;
    use host_ops::run;
    let fail = |msg: String| {
        eprintln!("host-planner run: {msg}");
        ExitCode::FAILURE
    };
    let (plan, _) = match upload::read_plan(plan_path) {
        Ok(p) => p,
        Err(e) => return fail(e.to_string()),
    };
    let plan = match from {
        None => plan,
        Some(t_s) => match run::resume_plan(&plan, t_s) {
            Ok(p) => p,
            Err(e) => return fail(format!("--from {t_s}: {e}")),
        },
    };
    let key = match &key {
        Some(path) => match upload::load_signing_key(path) {
            Ok(k) => k,
            Err(e) => return fail(e.to_string()),
        },
        None => {
            if iface.is_some() {
                eprintln!(
                    "host-planner run: signing with the development key (public, never for production); use --key FILE"
                );
            }
            upload::dev_signing_key()
        }
    };
    let kill = match kill.as_deref().map(parse_kill).transpose() {
        Ok(k) => k,
        Err(e) => return fail(e),
    };
    if !(0.0..0.5).contains(&fault_rate) {
        return fail(format!("--fault-rate {fault_rate}: must be in [0, 0.5)"));
    }
    let host_stall = match host_stall.as_deref().map(parse_stall).transpose() {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    if iface.is_some() && (kill.is_some() || host_stall.is_some()) {
        return fail("--kill and --host-stall inject faults into the simulated system; they cannot be used with --iface".into());
    }
    if time_scale == 0 {
        return fail("--time-scale must be at least 1".into());
    }
    let opts = run::RunOptions {
        time_scale,
        operator_stop_at_s: stop_at,
        clear_faults,
        ..run::RunOptions::default()
    };
    let bar = progress_bar();
    let mut on_event = |e: &run::RunEvent| match e {
        run::RunEvent::UploadProgress { node, done, total } => {
            if let Some(bar) = &bar {
                bar.set_length(*total as u64);
                bar.set_position(*done as u64);
                bar.set_message(format!("upload to board {node:#04x}"));
            }
        }
        run::RunEvent::Uploaded { node, bytes } => {
            if let Some(bar) = &bar {
                bar.println(format!(
                    "board {node:#04x}: {bytes} bytes uploaded and verified"
                ));
            }
        }
        run::RunEvent::Phase(p) => {
            if let Some(bar) = &bar {
                bar.set_message((*p).to_string());
            }
        }
        run::RunEvent::Progress { t_s, duration_s } => {
            if let Some(bar) = &bar {
                bar.set_length((duration_s * 1000.0) as u64);
                bar.set_position((t_s * 1000.0) as u64);
                bar.set_message("executing (plan ms)");
            }
        }
        run::RunEvent::Started { .. } => {}
        run::RunEvent::Fault(f) => {
            if let Some(bar) = &bar {
                bar.println(format!("fault: {f}; emergency stop"));
            }
        }
    };
    let result = match &iface {
        Some(iface) => {
            let host_faults = virtual_can::FaultConfig {
                drop: fault_rate,
                duplicate: fault_rate,
                ..virtual_can::FaultConfig::uniform(1, 0.0)
            };
            run::run_socketcan(iface, &plan, &key, &opts, host_faults, &mut on_event)
        }
        None => {
            let inject = run::Injection {
                kill,
                host_stall,
                bus: virtual_can::FaultConfig::uniform(1, fault_rate),
            };
            run::run_in_process(&plan, &key, &opts, &inject, &mut on_event)
        }
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => return fail(e.to_string()),
    };
    let dir = out.unwrap_or_else(|| {
        let mut p = plan_path.as_os_str().to_owned();
        p.push(".run");
        p.into()
    });
    if let Err(e) = run::write_report(&report, &dir) {
        return fail(format!(
            "writing the report to {} failed: {e}",
            dir.display()
        ));
    }
    print!("{}", report.to_markdown());
    println!("\nreport: {}", dir.display());
    match report.outcome {
        run::Outcome::Completed => ExitCode::SUCCESS,
        run::Outcome::Stopped { .. } => ExitCode::from(2),
    }
}
