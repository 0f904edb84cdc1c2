//! Reports of a planning run: SVG plots (plotters, SVG backend, no fonts needed), 3-D
//! views of the plan, a markdown summary and one self-contained HTML page with all of it.
//!
//! Files written to `out_dir`:
//! * `report.html`: the summary, a player of the 3-D motion (time slider, play/pause),
//!   the motion sequences and the plots, inline: it opens from disk without network;
//! * `view-workcell.svg`, `view-hand-side.svg`, `view-hand-top.svg`: perspective views
//!   at the plan's start ([`view3d`]): the PUMA 560, table, obstacles, palm, finger links,
//!   fingertips and the object in its true shape, with the object's and fingertips' paths;
//! * `sequence-segN.svg`: a figure like the paper's Fig. 3 per segment: the hand from
//!   the side at the segment's start and every interval's end, each finger's motion
//!   (rolling, sliding) named, contact forces with their friction cones;
//! * `energy.svg`: current and best energy per evaluation of every segment's best run;
//! * `forces.svg`: contact force magnitude per contact and the LP objective per interval;
//! * `trajectories.svg`: object centre and fingertip centres over time (world x, y, z);
//! * `motion.svg`: the motion sequence as a top-down schematic (world x-y plane): object
//!   outline (convex hull of the projected [`crate::geometry::Shape::outline_samples`],
//!   see [`motion::projected_outline`]), fingertips as circles, contact force arrows;
//! * `summary.md`: the figures as tables.
//!
//! The 3-D views need the scene: the diagnostics carry its text
//! ([`Diagnostics::scene_source`]).

pub mod motion;
pub mod plots;
pub mod summary;
pub mod view3d;

use std::path::{Path, PathBuf};

use protocol::plan::Plan;

use crate::diagnostics::{self, Diagnostics};
use crate::files;
use crate::scene::Scene;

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
    /// The plan in one sentence ([`summary::headline`]).
    pub headline: String,
    /// The report's directory.
    pub dir: PathBuf,
    /// Energy plot.
    pub energy_svg: PathBuf,
    /// Force plot.
    pub forces_svg: PathBuf,
    /// Trajectory plot.
    pub trajectories_svg: PathBuf,
    /// Motion sequence, top-down schematic.
    pub motion_svg: PathBuf,
    /// Summary tables.
    pub summary_md: PathBuf,
    /// The 3-D views at the plan's start, one per [`view3d::View`] (empty when the
    /// diagnostics carry no scene).
    pub views_svg: Vec<PathBuf>,
    /// The 3-D motion sequence of each segment (the paper's Fig. 3).
    pub sequences_svg: Vec<PathBuf>,
    /// The page with all of it and the 3-D player.
    pub report_html: PathBuf,
}

impl ReportFiles {
    /// All paths.
    pub fn all(&self) -> Vec<&Path> {
        let mut all: Vec<&Path> = vec![
            &self.report_html,
            &self.summary_md,
            &self.energy_svg,
            &self.forces_svg,
            &self.trajectories_svg,
            &self.motion_svg,
        ];
        all.extend(self.views_svg.iter().map(PathBuf::as_path));
        all.extend(self.sequences_svg.iter().map(PathBuf::as_path));
        all
    }

    /// The same files in `dir`.
    fn moved_to(self, dir: &Path) -> Self {
        let at = |p: PathBuf| {
            p.file_name()
                .map_or_else(|| dir.to_path_buf(), |n| dir.join(n))
        };
        ReportFiles {
            headline: self.headline,
            dir: dir.to_path_buf(),
            energy_svg: at(self.energy_svg),
            forces_svg: at(self.forces_svg),
            trajectories_svg: at(self.trajectories_svg),
            motion_svg: at(self.motion_svg),
            summary_md: at(self.summary_md),
            views_svg: self.views_svg.into_iter().map(at).collect(),
            sequences_svg: self.sequences_svg.into_iter().map(at).collect(),
            report_html: at(self.report_html),
        }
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
    let files =
        crate::files::replace_dir(out_dir, |dir| write_report_into(plan, diagnostics, dir))?;
    Ok(files.moved_to(out_dir))
}

/// Frames of the report page's player, at most.
const PLAYER_FRAMES: usize = 40;

/// The report's files, written into the existing directory `dir`.
fn write_report_into(
    plan: &Plan,
    diagnostics: &Diagnostics,
    dir: &Path,
) -> Result<ReportFiles, ReportError> {
    let mut files = ReportFiles {
        headline: summary::headline(plan, diagnostics),
        dir: dir.to_path_buf(),
        energy_svg: dir.join("energy.svg"),
        forces_svg: dir.join("forces.svg"),
        trajectories_svg: dir.join("trajectories.svg"),
        motion_svg: dir.join("motion.svg"),
        summary_md: dir.join("summary.md"),
        views_svg: Vec::new(),
        sequences_svg: Vec::new(),
        report_html: dir.join("report.html"),
    };
    // Each plot is written once and shown on the page from the same string.
    let plot = |svg: Result<String, PlotError>, path: &Path| -> Result<String, ReportError> {
        let svg = svg.map_err(plot_err(path))?;
        std::fs::write(path, &svg)?;
        Ok(svg)
    };
    let plots = [
        (
            "energy",
            "Energy of the annealing per evaluation (current and best), every segment's best run.",
            plot(plots::energy_svg(diagnostics), &files.energy_svg)?,
        ),
        (
            "forces",
            "Contact force magnitudes and the LP objective per interval.",
            plot(plots::forces_svg(diagnostics), &files.forces_svg)?,
        ),
        (
            "trajectories",
            "Object centre and fingertip centres over time, world frame.",
            plot(
                plots::trajectories_svg(plan, diagnostics),
                &files.trajectories_svg,
            )?,
        ),
        (
            "motion",
            "Motion sequence seen from above (world x-y).",
            plot(motion::motion_svg(diagnostics), &files.motion_svg)?,
        ),
    ];
    let summary = summary_markdown(plan, diagnostics);
    std::fs::write(&files.summary_md, &summary)?;

    let scene = scene_of(diagnostics)?;
    // The pictures first, then the tables: the summary's own title heads the page.
    let title = format!("Plan report: {}", diagnostics.scene);
    let mut page = report_page::Page::new(&title);
    page.heading(1, &title);
    page.markdown(&format!("{}.", files.headline));
    match (&scene, plan.steps.is_empty()) {
        (Some(scene), false) => {
            let views = view3d::PlanViews::new(scene, plan, diagnostics);
            page.heading(2, "Motion in 3-D");
            page.player(&report_page::Player {
                frames: views.player_frames(PLAYER_FRAMES),
                frame_ms: 150,
            });
            for view in view3d::View::ALL {
                let path = dir.join(format!("{}.svg", view.stem()));
                std::fs::write(&path, views.view_svg(view, 0))?;
                files.views_svg.push(path);
            }
            page.heading(2, "Motion sequences");
            for s in 0..views.segments() {
                let path = dir.join(format!("sequence-seg{}.svg", s + 1));
                let svg = views.sequence_svg(s);
                std::fs::write(&path, &svg)?;
                page.figure(
                    &format!("sequence-{}", s + 1),
                    &format!("Segment {}: the hand from the side at the segment's start and each interval's end.", s + 1),
                    &svg,
                );
                files.sequences_svg.push(path);
            }
        }
        (None, _) => {
            page.markdown("*The diagnostics carry no scene (written by an older planner): no 3-D views. Plan again to get them.*");
        }
        (Some(_), true) => {
            page.markdown("*The plan has no steps: no 3-D views.*");
        }
    }
    page.heading(2, "Tables");
    page.markdown(report_page::without_title(&summary));
    page.heading(2, "Plots");
    for (id, caption, svg) in &plots {
        page.figure(id, caption, svg);
    }
    std::fs::write(&files.report_html, page.finish())?;
    Ok(files)
}

/// The scene the diagnostics name, parsed again from its recorded text.
fn scene_of(diagnostics: &Diagnostics) -> Result<Option<Scene>, ReportError> {
    diagnostics
        .scene_source
        .as_ref()
        .map(|src| {
            Scene::parse(&src.file, &src.text).map_err(|e| {
                ReportError::Input(format!("the scene recorded in the diagnostics: {e}"))
            })
        })
        .transpose()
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
