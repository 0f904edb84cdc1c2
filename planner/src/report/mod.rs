//! Reports of a planning run: SVG plots (plotters, SVG backend, no fonts needed) and a
//! markdown summary.
//!
//! Files written to `out_dir`:
//! * `energy.svg`: current and best energy per evaluation of every segment's best run;
//! * `forces.svg`: contact force magnitude per contact and the LP objective per interval;
//! * `trajectories.svg`: object centre and fingertip centres over time (world x, y, z);
//! * `motion.svg`: a figure like the paper's Fig. 3: the motion sequence, one panel per
//!   interval end, projected on the world x-y plane: object outline (convex hull of the
//!   projected [`crate::geometry::Shape::outline_samples`], see [`motion::projected_outline`]) with its x axis as a
//!   radial line, fingertips as circles, contact force arrows;
//! * `summary.md`: the figures as tables.

pub mod motion;
pub mod plots;
pub mod summary;

use std::path::{Path, PathBuf};

use protocol::plan::Plan;

use crate::diagnostics::{self, Diagnostics};
use crate::files;

pub use motion::projected_outline;
pub use plots::PlotError;
pub use summary::summary_markdown;

/// Report failures.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system.
    #[error("report i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The plan or its diagnostics cannot be read.
    #[error("{0}")]
    Input(String),
    /// Drawing.
    #[error("plot {file}: {source}")]
    Plot {
        /// Which file.
        file: String,
        /// What failed.
        source: PlotError,
    },
}

/// The files written.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// Energy plot.
    pub energy_svg: PathBuf,
    /// Force plot.
    pub forces_svg: PathBuf,
    /// Trajectory plot.
    pub trajectories_svg: PathBuf,
    /// Motion sequence (Fig. 3).
    pub motion_svg: PathBuf,
    /// Summary tables.
    pub summary_md: PathBuf,
}

impl ReportFiles {
    /// The report's files in `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        ReportFiles {
            energy_svg: dir.join("energy.svg"),
            forces_svg: dir.join("forces.svg"),
            trajectories_svg: dir.join("trajectories.svg"),
            motion_svg: dir.join("motion.svg"),
            summary_md: dir.join("summary.md"),
        }
    }

    /// All paths.
    pub fn all(&self) -> [&Path; 5] {
        [
            &self.energy_svg,
            &self.forces_svg,
            &self.trajectories_svg,
            &self.motion_svg,
            &self.summary_md,
        ]
    }
}

fn plot_err(file: &Path) -> impl Fn(PlotError) -> ReportError + '_ {
    move |source| ReportError::Plot {
        file: file.display().to_string(),
        source,
    }
}

/// Writes the report files into `out_dir` (its parents created if missing). The
/// directory is replaced as a whole: on an error it is as it was before.
pub fn write_report(
    plan: &Plan,
    diagnostics: &Diagnostics,
    out_dir: &Path,
) -> Result<ReportFiles, ReportError> {
    crate::files::replace_dir(out_dir, |dir| write_report_into(plan, diagnostics, dir))?;
    Ok(ReportFiles::in_dir(out_dir))
}

/// The report's files, written into the existing directory `dir`.
fn write_report_into(
    plan: &Plan,
    diagnostics: &Diagnostics,
    dir: &Path,
) -> Result<(), ReportError> {
    let files = ReportFiles::in_dir(dir);
    plots::energy_svg(diagnostics, &files.energy_svg).map_err(plot_err(&files.energy_svg))?;
    plots::forces_svg(diagnostics, &files.forces_svg).map_err(plot_err(&files.forces_svg))?;
    plots::trajectories_svg(plan, diagnostics, &files.trajectories_svg)
        .map_err(plot_err(&files.trajectories_svg))?;
    motion::motion_svg(diagnostics, &files.motion_svg).map_err(plot_err(&files.motion_svg))?;
    std::fs::write(&files.summary_md, summary_markdown(plan, diagnostics))?;
    Ok(())
}

/// `host-planner report PLAN`: reads the postcard plan at `plan_path` and its diagnostics
/// (`PLAN.diag.json`, written by `planner::write_outputs`) and writes the report into
/// `out_dir` (default `PLAN.report/`).
pub fn report_plan_file(
    plan_path: &Path,
    out_dir: Option<&Path>,
) -> Result<ReportFiles, ReportError> {
    let bytes = std::fs::read(plan_path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", plan_path.display())))?;
    let plan = Plan::decode(&bytes).map_err(|e| {
        ReportError::Input(format!("{}: not a valid plan: {e}", plan_path.display()))
    })?;
    let diag_path = diagnostics::diagnostics_path(plan_path);
    let diagnostics = diagnostics::read_diagnostics(&diag_path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", diag_path.display())))?;
    let dir = out_dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| files::with_suffix(plan_path, ".report"));
    write_report(&plan, &diagnostics, &dir)
}
