//! The benchmark suite (`host-planner bench`): every built-in scene planned for every
//! seed, with success rate, planning-time percentiles and final energies, and the
//! comparison of local planners on the first segment of every scene (same energy, same
//! move set, same seed): [`run_planners`] runs any list of [`LocalPlanner`]s, as OMPL's
//! Benchmark does; the suite's published comparison ([`Comparison`]) is plain SA (the
//! reference), accelerated SA and greedy.

use std::fmt;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::global;
use crate::local::{
    self, AcceleratedSa, Greedy, LocalPlanner, PlainSa, PlainSaFromCoarse, RunLimits, RunResult,
    SegmentProblem, Strategy,
};
use crate::mechanics::interval::Mechanics;
use crate::pipeline::{PlanOptions, plan_scene};
use crate::scene::Scene;

/// The built-in scenes: (file name, TOML text).
pub const SUITE: [(&str, &str); 8] = [
    (
        "examples/scenes/sphere-rotate.toml",
        include_str!("../../examples/scenes/sphere-rotate.toml"),
    ),
    (
        "examples/scenes/box-lift.toml",
        include_str!("../../examples/scenes/box-lift.toml"),
    ),
    (
        "examples/scenes/cylinder-turn.toml",
        include_str!("../../examples/scenes/cylinder-turn.toml"),
    ),
    (
        "examples/scenes/ellipsoid-regrasp.toml",
        include_str!("../../examples/scenes/ellipsoid-regrasp.toml"),
    ),
    (
        "examples/scenes/polyhedron.toml",
        include_str!("../../examples/scenes/polyhedron.toml"),
    ),
    (
        "examples/scenes/sphere-turn-120.toml",
        include_str!("../../examples/scenes/sphere-turn-120.toml"),
    ),
    (
        "examples/scenes/sphere-tilt.toml",
        include_str!("../../examples/scenes/sphere-tilt.toml"),
    ),
    (
        "examples/scenes/cylinder-tilt.toml",
        include_str!("../../examples/scenes/cylinder-tilt.toml"),
    ),
];

/// The parsed built-in scenes.
pub fn suite_scenes() -> Vec<Scene> {
    SUITE
        .iter()
        .map(|(f, t)| Scene::parse(f, t).expect("built-in scene is valid"))
        .collect()
}

/// Suite options.
#[derive(Debug, Clone, PartialEq)]
pub struct SuiteOptions {
    /// Planner options (the seed is replaced by each suite seed).
    pub plan: PlanOptions,
    /// Evaluation budget of the optimiser comparison (per algorithm and run).
    pub compare_budget: usize,
    /// Run the optimiser comparison.
    pub compare: bool,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        Self {
            plan: PlanOptions::default(),
            compare_budget: 1500,
            compare: true,
        }
    }
}

/// One planning run of the suite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneRun {
    /// Scene name.
    pub scene: String,
    /// Seed.
    pub seed: u64,
    /// Planned successfully.
    pub ok: bool,
    /// Error message.
    pub error: Option<String>,
    /// End-to-end wall time, s.
    pub time_s: f64,
    /// Total energy.
    pub energy: f64,
    /// Segments.
    pub segments: usize,
    /// Per-segment local planner wall times, s.
    pub segment_times_s: Vec<f64>,
    /// Plan steps.
    pub steps: usize,
    /// Iterations of the hand-arm solve at every sample of the plan (empty unless the
    /// palm mode is coordinated).
    pub realisation_iterations: Vec<usize>,
    /// Largest residual of the hand-arm solve over the plan's samples, m.
    pub realisation_residual_m: Option<f64>,
}

/// One optimiser's run in a [`Comparison`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantRun {
    /// Best energy after the run.
    pub energy: f64,
    /// Evaluations used.
    pub evaluations: usize,
    /// The best matrix is admissible.
    pub admissible: bool,
}

impl VariantRun {
    fn of(r: &RunResult) -> Self {
        Self {
            energy: r.best.energy,
            evaluations: r.evaluations,
            admissible: r.best.admissible(),
        }
    }
}

/// The optimiser comparison on one scene's first segment: every variant on the same
/// problem, energy, single-entry move set and generator seed, for the same budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Scene name.
    pub scene: String,
    /// Seed.
    pub seed: u64,
    /// Plain SA from the neutral matrix.
    pub plain: VariantRun,
    /// Plain SA from the coarse phase's start ([`PlainSaFromCoarse`]): the fair baseline.
    pub plain_from_coarse: VariantRun,
    /// Accelerated SA (coarse phase, then freeze/heat cycles).
    pub asa: VariantRun,
    /// Accelerated SA without the coarse phase (freeze/heat from the neutral matrix).
    pub asa_without_coarse: VariantRun,
    /// Greedy descent from the neutral matrix (stops at its first local minimum).
    pub greedy: VariantRun,
    /// Evaluations until the accelerated SA's best is at or below `plain_from_coarse`'s
    /// final energy (`None`: not within the budget).
    pub asa_to_plain_from_coarse: Option<usize>,
    /// Evaluations until the accelerated SA's best is at or below `plain`'s.
    pub asa_to_plain: Option<usize>,
    /// Evaluations until `asa_without_coarse`'s best is at or below `plain`'s.
    pub asa_without_coarse_to_plain: Option<usize>,
}

/// `evaluations / budget` (infinite if never reached).
fn ratio(reached: Option<usize>, budget: usize) -> f64 {
    reached.map_or(f64::INFINITY, |e| e as f64 / budget.max(1) as f64)
}

impl Comparison {
    /// The headline ratio: evaluations of the accelerated SA to reach the final energy of
    /// the plain SA with the same coarse start, over the plain SA's evaluations.
    pub fn ratio(&self) -> f64 {
        ratio(
            self.asa_to_plain_from_coarse,
            self.plain_from_coarse.evaluations,
        )
    }

    /// The same for the accelerated SA against the plain SA, both from the neutral matrix.
    pub fn ratio_to_plain(&self) -> f64 {
        ratio(self.asa_to_plain, self.plain.evaluations)
    }

    /// The same for the accelerated SA without its coarse phase against the plain SA,
    /// both from the neutral matrix (the paper's two schedules alone).
    pub fn ratio_without_coarse(&self) -> f64 {
        ratio(self.asa_without_coarse_to_plain, self.plain.evaluations)
    }
}

/// The accelerated SA without its coarse phase: the freeze/heat cycles from the neutral
/// matrix.
struct AsaWithoutCoarse;

impl LocalPlanner for AsaWithoutCoarse {
    fn name(&self) -> &'static str {
        "accelerated-sa-without-coarse"
    }

    fn strategy(&self, p: &SegmentProblem, _from_neutral: bool) -> Box<dyn Strategy> {
        AcceleratedSa.strategy(p, false)
    }
}

/// The suite's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    /// Every run.
    pub runs: Vec<SceneRun>,
    /// Fraction of successful runs.
    pub success_rate: f64,
    /// End-to-end time percentiles (50, 90, 100), s.
    pub time_percentiles_s: [f64; 3],
    /// Segment time percentiles (50, 90, 100), s.
    pub segment_time_percentiles_s: [f64; 3],
    /// Optimiser comparisons.
    pub comparisons: Vec<Comparison>,
    /// Median of [`Comparison::ratio`] (the headline ratio).
    pub median_asa_ratio: f64,
    /// Worst [`Comparison::ratio`].
    pub max_asa_ratio: f64,
    /// Median of [`Comparison::ratio_to_plain`].
    pub median_ratio_to_plain: f64,
    /// Median of [`Comparison::ratio_without_coarse`].
    pub median_ratio_without_coarse: f64,
}

/// Percentile (nearest rank) of unsorted values.
pub fn percentile(values: &[f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil().max(1.0) as usize;
    v[rank.min(v.len()) - 1]
}

/// Runs every planner in `planners` once on the first segment of `scene` (as OMPL's
/// Benchmark: the same problem, energy, move set and generator seed for each, restart 0
/// from the neutral matrix, `options.compare_budget` evaluations, no stall stop), in the
/// order given. `None` if the scene has no global plan or the options no valid problem.
pub fn run_planners(
    scene: &Scene,
    options: &SuiteOptions,
    seed: u64,
    planners: &[&dyn LocalPlanner],
) -> Option<Vec<RunResult>> {
    let mech = Mechanics::new(scene);
    let state = mech.initial_state();
    let (g, _) = global::global_plan(scene, options.plan.global).ok()?;
    let goal = *g.subgoals.first()?;
    let reference = scene.reference_points();
    let mut opts = options.plan.local.clone();
    opts.seed = seed;
    opts.stall = 0;
    let limits = RunLimits {
        budget: options.compare_budget,
        max_budget: 0,
        target: None,
    };
    planners
        .iter()
        .map(|planner| {
            let mut p =
                SegmentProblem::new(&mech, state.clone(), &goal, reference.clone(), &opts).ok()?;
            let mut rng = local::restart_rng(seed, 0);
            Some(planner.run(&mut p, None, &mut rng, limits))
        })
        .collect()
}

/// The published comparison on the first segment of `scene`: plain SA from the neutral
/// matrix and from the coarse start, accelerated SA with and without its coarse phase,
/// and greedy, run by [`run_planners`].
pub fn compare_first_segment(
    scene: &Scene,
    options: &SuiteOptions,
    seed: u64,
) -> Option<Comparison> {
    let runs = run_planners(
        scene,
        options,
        seed,
        &[
            &PlainSa,
            &PlainSaFromCoarse,
            &AcceleratedSa,
            &AsaWithoutCoarse,
            &Greedy,
        ],
    )?;
    let [plain, plain_coarse, asa, asa_fine, greedy] = &runs[..] else {
        unreachable!("one run per planner");
    };
    let reach = |run: &RunResult, target: f64| {
        run.trace
            .iter()
            .find(|(_, _, best)| *best <= target)
            .map(|(e, _, _)| *e)
    };
    Some(Comparison {
        scene: scene.name.clone(),
        seed,
        plain: VariantRun::of(plain),
        plain_from_coarse: VariantRun::of(plain_coarse),
        asa: VariantRun::of(asa),
        asa_without_coarse: VariantRun::of(asa_fine),
        greedy: VariantRun::of(greedy),
        asa_to_plain_from_coarse: reach(asa, plain_coarse.best.energy),
        asa_to_plain: reach(asa, plain.best.energy),
        asa_without_coarse_to_plain: reach(asa_fine, plain.best.energy),
    })
}

/// Runs the suite over the built-in scenes for every seed.
pub fn run_suite(seeds: &[u64], options: &SuiteOptions) -> SuiteReport {
    run_suite_on(&suite_scenes(), seeds, options)
}

/// Runs the suite over the given scenes for every seed.
pub fn run_suite_on(scenes: &[Scene], seeds: &[u64], options: &SuiteOptions) -> SuiteReport {
    let mut runs = Vec::new();
    let mut comparisons = Vec::new();
    for scene in scenes {
        for &seed in seeds {
            let mut po = options.plan.clone();
            po.local.seed = seed;
            let t = Instant::now();
            let r = plan_scene(scene, &po, &mut |_| {});
            let time_s = t.elapsed().as_secs_f64();
            runs.push(match r {
                Ok(o) => SceneRun {
                    scene: scene.name.clone(),
                    seed,
                    ok: true,
                    error: None,
                    time_s,
                    energy: o.diagnostics.energy_total,
                    segments: o.diagnostics.segments.len(),
                    segment_times_s: o.diagnostics.segments.iter().map(|s| s.time_s).collect(),
                    steps: o.plan.steps.len(),
                    realisation_iterations: o
                        .diagnostics
                        .intervals
                        .iter()
                        .flat_map(|i| i.realisation_iterations.iter().copied())
                        .collect(),
                    realisation_residual_m: o
                        .diagnostics
                        .intervals
                        .iter()
                        .filter_map(|i| i.realisation_residual_m)
                        .reduce(f64::max),
                },
                Err(e) => SceneRun {
                    scene: scene.name.clone(),
                    seed,
                    ok: false,
                    error: Some(e.to_string()),
                    time_s,
                    energy: f64::NAN,
                    segments: 0,
                    segment_times_s: Vec::new(),
                    steps: 0,
                    realisation_iterations: Vec::new(),
                    realisation_residual_m: None,
                },
            });
            if options.compare
                && let Some(c) = compare_first_segment(scene, options, seed)
            {
                comparisons.push(c);
            }
        }
    }
    let ok = runs.iter().filter(|r| r.ok).count();
    let times: Vec<f64> = runs.iter().filter(|r| r.ok).map(|r| r.time_s).collect();
    let seg: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.segment_times_s.clone())
        .collect();
    let pct = |v: &[f64]| {
        [
            percentile(v, 50.0),
            percentile(v, 90.0),
            percentile(v, 100.0),
        ]
    };
    let ratios: Vec<f64> = comparisons.iter().map(Comparison::ratio).collect();
    let median_of = |f: fn(&Comparison) -> f64| {
        percentile(&comparisons.iter().map(f).collect::<Vec<_>>(), 50.0)
    };
    SuiteReport {
        success_rate: ok as f64 / runs.len().max(1) as f64,
        time_percentiles_s: pct(&times),
        segment_time_percentiles_s: pct(&seg),
        median_asa_ratio: percentile(&ratios, 50.0),
        max_asa_ratio: ratios.iter().cloned().fold(f64::NAN, f64::max),
        median_ratio_to_plain: median_of(Comparison::ratio_to_plain),
        median_ratio_without_coarse: median_of(Comparison::ratio_without_coarse),
        runs,
        comparisons,
    }
}

impl fmt::Display for SuiteReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| scene | seed | ok | time ms | segments | median segment ms | energy | steps |"
        )?;
        writeln!(f, "|---|---:|:-:|---:|---:|---:|---:|---:|")?;
        for r in &self.runs {
            writeln!(
                f,
                "| {} | {} | {} | {:.1} | {} | {:.1} | {:.3} | {} |",
                r.scene,
                r.seed,
                if r.ok { "yes" } else { "NO" },
                r.time_s * 1e3,
                r.segments,
                percentile(&r.segment_times_s, 50.0) * 1e3,
                r.energy,
                r.steps
            )?;
            if let Some(e) = &r.error {
                writeln!(f, "|   error: {e} | | | | | | | |")?;
            }
        }
        writeln!(f)?;
        writeln!(
            f,
            "success rate {:.1}% ({} runs); end-to-end time p50/p90/max {:.1}/{:.1}/{:.1} ms; segment time p50/p90/max {:.1}/{:.1}/{:.1} ms",
            self.success_rate * 100.0,
            self.runs.len(),
            self.time_percentiles_s[0] * 1e3,
            self.time_percentiles_s[1] * 1e3,
            self.time_percentiles_s[2] * 1e3,
            self.segment_time_percentiles_s[0] * 1e3,
            self.segment_time_percentiles_s[1] * 1e3,
            self.segment_time_percentiles_s[2] * 1e3,
        )?;
        let iterations: Vec<f64> = self
            .runs
            .iter()
            .flat_map(|r| r.realisation_iterations.iter().map(|&i| i as f64))
            .collect();
        if !iterations.is_empty() {
            let residual = self
                .runs
                .iter()
                .filter_map(|r| r.realisation_residual_m)
                .fold(0.0f64, f64::max);
            writeln!(
                f,
                "hand-arm solve at the plans' {} samples: iterations median/p99/max {}/{}/{}, worst residual {:.1e} m",
                iterations.len(),
                percentile(&iterations, 50.0),
                percentile(&iterations, 99.0),
                percentile(&iterations, 100.0),
                residual
            )?;
        }
        if !self.comparisons.is_empty() {
            self.fmt_comparisons(f)?;
        }
        Ok(())
    }
}

/// An energy with a mark for an inadmissible best.
fn energy_cell(r: &VariantRun) -> String {
    if r.admissible {
        format!("{:.3}", r.energy)
    } else {
        format!("{:.3} (inadmissible)", r.energy)
    }
}

/// Evaluations to reach a target, or "not reached".
fn reached_cell(e: Option<usize>) -> String {
    e.map_or("not reached".to_string(), |e| e.to_string())
}

impl SuiteReport {
    /// The optimiser comparison: one row per run, the ratios and the distribution of the
    /// final energies relative to the accelerated SA's.
    fn fmt_comparisons(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let budget = self.comparisons[0].plain.evaluations;
        writeln!(f)?;
        writeln!(
            f,
            "First segment, same energy, single-entry moves, seed and budget ({budget} evaluations): final best energies, and evaluations of the accelerated SA to reach a baseline's final energy"
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "| scene | seed | plain SA | plain SA from coarse | ASA | ASA without coarse | greedy (evals) | ASA to plain-from-coarse | ASA to plain | ASA without coarse to plain |"
        )?;
        writeln!(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for c in &self.comparisons {
            writeln!(
                f,
                "| {} | {} | {} | {} | {} | {} | {} ({}) | {} | {} | {} |",
                c.scene,
                c.seed,
                energy_cell(&c.plain),
                energy_cell(&c.plain_from_coarse),
                energy_cell(&c.asa),
                energy_cell(&c.asa_without_coarse),
                energy_cell(&c.greedy),
                c.greedy.evaluations,
                reached_cell(c.asa_to_plain_from_coarse),
                reached_cell(c.asa_to_plain),
                reached_cell(c.asa_without_coarse_to_plain),
            )?;
        }
        let not_reached = |g: fn(&Comparison) -> f64| {
            self.comparisons
                .iter()
                .filter(|c| g(c).is_infinite())
                .count()
        };
        writeln!(f)?;
        for (name, median, g) in [
            (
                "accelerated SA vs plain SA from the same coarse start (headline)",
                self.median_asa_ratio,
                Comparison::ratio as fn(&Comparison) -> f64,
            ),
            (
                "accelerated SA vs plain SA from the neutral matrix",
                self.median_ratio_to_plain,
                Comparison::ratio_to_plain,
            ),
            (
                "accelerated SA without coarse phase vs plain SA, both from the neutral matrix",
                self.median_ratio_without_coarse,
                Comparison::ratio_without_coarse,
            ),
        ] {
            writeln!(
                f,
                "{name}: evaluations ratio median {median:.3}, not reached in {} of {} runs (goal <= 0.333)",
                not_reached(g),
                self.comparisons.len()
            )?;
        }
        writeln!(f)?;
        for (name, g) in [
            ("plain SA", (|c| &c.plain) as fn(&Comparison) -> &VariantRun),
            ("plain SA from coarse", |c| &c.plain_from_coarse),
            ("accelerated SA without coarse", |c| &c.asa_without_coarse),
            ("greedy", |c| &c.greedy),
        ] {
            let above: Vec<f64> = self
                .comparisons
                .iter()
                .map(|c| 100.0 * (g(c).energy - c.asa.energy) / c.asa.energy)
                .collect();
            writeln!(
                f,
                "{name} final energy above the accelerated SA's: min {:+.1} %, p10 {:+.1} %, median {:+.1} %, p90 {:+.1} %, max {:+.1} %; lower in {}, equal in {}, higher in {} of {} runs",
                percentile(&above, 0.0),
                percentile(&above, 10.0),
                percentile(&above, 50.0),
                percentile(&above, 90.0),
                percentile(&above, 100.0),
                above.iter().filter(|&&a| a < -1e-6).count(),
                above.iter().filter(|&&a| a.abs() <= 1e-6).count(),
                above.iter().filter(|&&a| a > 1e-6).count(),
                above.len()
            )?;
        }
        Ok(())
    }
}
