//! The planner's commands: `plan` (a scene file to a plan file), `report` (plots and a
//! summary of a plan) and `bench` (the scene suite over several seeds).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressStyle};
use planner::{PlanOptions, Progress};

use crate::error::CliError;
use crate::progress;

/// `host-planner plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Scene file (TOML, see examples/scenes/).
    scene: PathBuf,
    /// Output plan file (default: the scene's name with extension .plan).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Seed of the local planner.
    #[arg(long)]
    seed: Option<u64>,
    /// Local optimiser.
    #[arg(long, value_enum, default_value_t = planner::Algorithm::Accelerated)]
    algorithm: planner::Algorithm,
    /// How the palm moves: coordinated (the arm moves the palm with the fingers so the
    /// rolling fingertips roll: the paper's section 5), follow-object (the arm carries
    /// the object, the fingers re-place the contacts; a baseline) or fixed. Default: the
    /// scene file's `[plan] palm`, else coordinated.
    #[arg(long, value_enum)]
    palm: Option<planner::PalmMode>,
    /// Duration of each segment between two subgoals, seconds. Default: the scene
    /// file's `[plan] segment_duration_s`, else 2. Longer segments move slower: a plan
    /// refused for a joint's velocity or acceleration limit fits with a longer duration.
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
    segment_duration: Option<f64>,
}

/// A finite duration above zero, in seconds.
fn positive_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err("must be a finite number of seconds above 0".into())
    }
}

/// Plan the scene, write `PLAN`, `PLAN.json` and `PLAN.diag.json`, print a summary.
pub fn plan(args: PlanArgs) -> Result<ExitCode, CliError> {
    let scene = planner::Scene::load(&args.scene)?;
    let mut options = PlanOptions::default();
    options.local.algorithm = args.algorithm;
    options.local.palm = args.palm.map(Into::into);
    if let Some(seed) = args.seed {
        options.local.seed = seed;
    }
    options.local.segment_duration_s = args.segment_duration;
    let output = args.output.unwrap_or_else(|| default_output(&args.scene));
    let bar = progress::styled(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} segments")
            .expect("static template"),
    );
    let result = planner::plan_scene(&scene, &options, &mut |p| show_progress(&bar, p));
    progress::finish(bar);
    let out = result.map_err(|source| CliError::Planning {
        path: args.scene.clone(),
        source,
    })?;
    planner::write_outputs(&out, &output).map_err(|source| CliError::Write {
        path: output.clone(),
        source,
    })?;
    let d = &out.diagnostics;
    println!(
        "{}: {} segments, {} steps, {:.2} s of motion, total energy {:.3}, planned in {:.3} s -> {}",
        args.scene.display(),
        d.segments.len(),
        out.plan.steps.len(),
        out.plan.header.duration_s,
        d.energy_total,
        d.time_s,
        output.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The scene's file name with extension `.plan`, in the current directory.
fn default_output(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or("scene".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from(format!("{stem}.plan"))
}

fn show_progress(bar: &Option<ProgressBar>, p: Progress) {
    let Some(bar) = bar else { return };
    match p {
        Progress::Global { subgoals, .. } => bar.set_length(subgoals as u64),
        Progress::Segment { index, energy, .. } => {
            bar.set_position(index as u64 + 1);
            bar.set_message(format!("energy {energy:.3}"));
        }
    }
}

/// `host-planner report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// The plan file (its PLAN.diag.json is read too).
    plan: PathBuf,
    /// Output directory (default: PLAN.report).
    #[arg(short, long)]
    output: Option<PathBuf>,
}

/// Write the plan's report and print what was written, with the plan in words.
pub fn report(args: ReportArgs) -> Result<ExitCode, CliError> {
    let files = planner::report_plan_file(&args.plan, args.output.as_deref())?;
    println!(
        "report of {} written to {}/:",
        args.plan.display(),
        files.dir.display()
    );
    for f in files.all() {
        let name = f
            .file_name()
            .map_or_else(|| f.display().to_string(), |n| n.to_string_lossy().into());
        println!("  {name}");
    }
    println!("{}", files.headline);
    if files.views_svg.is_empty() {
        println!(
            "no 3-D views: the plan's diagnostics carry no scene (plan it again with this version)"
        );
    }
    println!(
        "open {} in a browser: summary, 3-D player, motion sequences and plots in one file",
        files.report_html.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `host-planner bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Seeds 1..=N (N at most 1000).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=1000))]
    seeds: u64,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Plan the suite, print its tables (and write JSON); fails unless every scene planned.
pub fn bench(args: BenchArgs) -> Result<ExitCode, CliError> {
    let seeds: Vec<u64> = (1..=args.seeds).collect();
    let report = planner::run_suite(&seeds, &planner::SuiteOptions::default());
    println!("{report}");
    if let Some(path) = args.json {
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(&path, text).map_err(|source| CliError::Write { path, source })?;
    }
    if report.success_rate < 1.0 {
        return Err(CliError::BenchIncomplete);
    }
    Ok(ExitCode::SUCCESS)
}
