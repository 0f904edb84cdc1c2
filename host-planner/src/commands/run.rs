//! `host-planner run`: execute a plan on the boards (a SocketCAN bus, or the simulated
//! system in this process with fault injection), write the run report.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use host_ops::run::{self, Injection, Outcome, RunEvent, RunOptions};
use indicatif::ProgressBar;
use protocol::NodeId;
use protocol::messages::UploadTrust;
use virtual_can::FaultConfig;

use crate::commands::upload::SigningArgs;
use crate::error::CliError;
use crate::progress;

/// `host-planner run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// SocketCAN interface; without it, the simulated system on the in-process bus.
    #[arg(long)]
    iface: Option<String>,
    /// The plan (postcard form, as written by `plan`).
    plan: PathBuf,
    /// Report directory (default: PLAN.run/).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// How uploads are signed.
    #[command(flatten)]
    signing: SigningArgs,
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
}

/// The largest `--time-scale`: the slowest emulated boards run about 100 times slower
/// than real time; beyond this the host's timeouts (scaled by it) would overflow.
const MAX_TIME_SCALE: u64 = 10_000;

/// The injected faults and the options of `args`, checked.
fn injection(args: &RunArgs) -> Result<Injection, CliError> {
    let kill = args.kill.as_deref().map(parse_kill).transpose()?;
    if !(0.0..0.5).contains(&args.fault_rate) {
        return Err(CliError::Option(format!(
            "--fault-rate {}: must be in [0, 0.5)",
            args.fault_rate
        )));
    }
    let host_stall = args.host_stall.as_deref().map(parse_stall).transpose()?;
    if args.iface.is_some() && (kill.is_some() || host_stall.is_some()) {
        return Err(CliError::Option(
            "--kill and --host-stall inject faults into the simulated system; they cannot be used with --iface".into(),
        ));
    }
    if !(1..=MAX_TIME_SCALE).contains(&args.time_scale) {
        return Err(CliError::Option(format!(
            "--time-scale {}: must be at least 1 and at most {MAX_TIME_SCALE}",
            args.time_scale
        )));
    }
    if let Some(t) = args.stop_at
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(CliError::Option(format!(
            "--stop-at {t}: must be a plan time of at least 0 s"
        )));
    }
    Ok(Injection {
        kill,
        host_stall,
        bus: FaultConfig::uniform(1, args.fault_rate),
    })
}

/// Run the plan, write and print the report; exit status 2 when the run was stopped.
pub fn run(args: RunArgs) -> Result<ExitCode, CliError> {
    let (plan, _) = host_ops::upload::read_plan(&args.plan)?;
    let plan = match args.from {
        None => plan,
        Some(at_s) => {
            run::resume_plan(&plan, at_s).map_err(|source| CliError::Resume { at_s, source })?
        }
    };
    let inject = injection(&args)?;
    let mut sealer = args.signing.sealer("run", args.iface.as_deref())?;
    let opts = RunOptions {
        time_scale: args.time_scale,
        operator_stop_at_s: args.stop_at,
        clear_faults: args.clear_faults,
        ..RunOptions::default()
    };
    let bar = progress::bytes_bar();
    let real_bus = args.iface.is_some();
    let mut on_event = |e: &RunEvent| show_event(&bar, real_bus, e);
    let result = match &args.iface {
        Some(iface) => {
            let host_faults = FaultConfig {
                drop: args.fault_rate,
                duplicate: args.fault_rate,
                ..FaultConfig::uniform(1, 0.0)
            };
            run::run_socketcan(iface, &plan, &mut sealer, &opts, host_faults, &mut on_event)
        }
        None => run::run_in_process(&plan, &mut sealer, &opts, &inject, &mut on_event),
    };
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let report = result?;
    let dir = args.out.unwrap_or_else(|| default_report_dir(&args.plan));
    let files = run::write_report(&report, &dir).map_err(|source| CliError::RunReport {
        dir: dir.clone(),
        source,
    })?;
    println!("{}", report.headline());
    println!("run report written to {}/:", dir.display());
    for f in &files {
        if let Some(name) = f.file_name() {
            println!("  {}", name.to_string_lossy());
        }
    }
    if let Some(page) = files.first() {
        println!(
            "open {} in a browser: the run in plots, and its tables",
            page.display()
        );
    }
    Ok(match report.outcome {
        Outcome::Completed => ExitCode::SUCCESS,
        Outcome::Stopped { .. } => ExitCode::from(2),
    })
}

/// `PLAN.run` beside the plan file.
fn default_report_dir(plan: &Path) -> PathBuf {
    let mut p = plan.as_os_str().to_owned();
    p.push(".run");
    p.into()
}

/// Show `e`: on the progress bar, or above it; a board on a real bus that does not
/// require a provisioned key is a red warning line (the simulated boards' trust in
/// the development key was said when the key was chosen).
fn show_event(bar: &Option<ProgressBar>, real_bus: bool, e: &RunEvent) {
    if let RunEvent::Trust { node, trust } = e {
        if real_bus && *trust != UploadTrust::Provisioned {
            progress::warn(
                bar,
                &format!(
                    "host-planner run: board {node:#04x}: uploads {}",
                    trust.name()
                ),
            );
        }
        return;
    }
    let Some(bar) = bar else { return };
    match e {
        RunEvent::Trust { .. } => {}
        RunEvent::UploadProgress { node, done, total } => {
            bar.set_length(*total as u64);
            bar.set_position(*done as u64);
            bar.set_message(format!("upload to board {node:#04x}"));
        }
        RunEvent::Uploaded { node, bytes } => {
            bar.println(format!(
                "board {node:#04x}: {bytes} bytes uploaded and verified"
            ));
        }
        RunEvent::Phase(p) => bar.set_message(p.name()),
        RunEvent::Progress { t_s, duration_s } => {
            bar.set_length((duration_s * 1000.0) as u64);
            bar.set_position((t_s * 1000.0) as u64);
            bar.set_message("executing (plan ms)");
        }
        RunEvent::Started { .. } => {}
        RunEvent::Fault(f) => bar.println(format!("fault: {f}; emergency stop")),
    }
}

/// Parse `NODE@SECONDS` (node decimal or 0x hex).
fn parse_kill(text: &str) -> Result<(NodeId, f64), CliError> {
    let bad = || {
        CliError::Option(format!(
            "--kill {text:?}: expected NODE@SECONDS, e.g. 0x12@1.0"
        ))
    };
    let (node, t) = text.split_once('@').ok_or_else(bad)?;
    let raw = match node.strip_prefix("0x") {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => node.parse(),
    }
    .map_err(|_| bad())?;
    let node = NodeId::new(raw)
        .filter(|n| !n.is_broadcast())
        .ok_or_else(|| CliError::Option(format!("--kill {text:?}: node id must be 1..=127")))?;
    if topology::board(node).is_none() {
        let boards: Vec<String> = topology::BOARDS
            .iter()
            .map(|b| format!("{:#04x}", b.node.raw()))
            .collect();
        return Err(CliError::Option(format!(
            "--kill {text:?}: no board {:#04x} in the system (its boards: {})",
            node.raw(),
            boards.join(", ")
        )));
    }
    let t: f64 = t.parse().map_err(|_| bad())?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(bad());
    }
    Ok((node, t))
}

/// Parse `AT,SECONDS` (both non-negative seconds).
fn parse_stall(text: &str) -> Result<(f64, f64), CliError> {
    let bad = || {
        CliError::Option(format!(
            "--host-stall {text:?}: expected AT,SECONDS, e.g. 1.0,0.8"
        ))
    };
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
