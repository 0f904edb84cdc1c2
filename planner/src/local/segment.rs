//! One segment planned: restarts of the chosen optimiser, in parallel, reproducible
//! whatever the thread count.

use std::time::Instant;

use super::options::{LocalError, LocalOptions};
use super::planner::{LocalPlanner, RunLimits, RunResult, restart_rng};
use super::problem::SegmentProblem;
use crate::geometry::{Pose, Vec3};
use crate::mechanics::interval::{GraspState, Mechanics};

/// Result of [`plan_segment`].
#[derive(Debug, Clone)]
pub struct SegmentResult {
    /// Best run over all restarts (ties: lowest restart index).
    pub best: RunResult,
    /// Energy evaluations over all restarts.
    pub evaluations: usize,
    /// Wall time, s.
    pub time_s: f64,
    /// Best energy per restart.
    pub restart_energies: Vec<f64>,
}

/// Plans one segment from `start` to the object pose `goal_world`: `opts.restarts`
/// independent runs of `planner` (restart 0 from the neutral matrix, the others from
/// random matrices), in parallel on `opts.threads` threads (each worker builds its own
/// [`Mechanics`] of the scene); if none is admissible, up to `opts.retry_restarts` more.
/// Restart `r` uses the ChaCha8 stream `r` of `opts.seed`, so the result does not depend
/// on the thread count. `reference_object` are the contact points (object frame) the
/// grasp term pulls the final contacts to. The optimiser `opts.algorithm` names is
/// `opts.algorithm.planner()`.
pub fn plan_segment(
    planner: &dyn LocalPlanner,
    mech: &Mechanics,
    start: &GraspState,
    goal_world: &Pose,
    reference_object: &[Vec3],
    opts: &LocalOptions,
) -> Result<SegmentResult, LocalError> {
    let t0 = Instant::now();
    let restarts = opts.restarts.max(1);
    let threads = opts.threads.clamp(1, restarts);
    // Validate once.
    SegmentProblem::new(
        mech,
        start.clone(),
        goal_world,
        reference_object.to_vec(),
        opts,
    )?;
    let runs = Restarts {
        planner,
        start,
        goal_world,
        reference_object,
        opts,
    };
    let batch = |from: usize, to: usize| runs.batch(mech, from, to, threads);
    let mut results = batch(0, restarts);
    let mut next = restarts;
    while !results.iter().any(|r| r.best.admissible()) && next < restarts + opts.retry_restarts {
        let to = (next + threads).min(restarts + opts.retry_restarts);
        results.extend(batch(next, to));
        next = to;
    }
    results.sort_by_key(|r| r.restart);
    let evaluations = results.iter().map(|r| r.evaluations).sum();
    let restart_energies = results.iter().map(|r| r.best.energy).collect();
    let best = results
        .into_iter()
        .min_by(|a, b| {
            (!a.best.admissible(), a.best.energy, a.restart)
                .partial_cmp(&(!b.best.admissible(), b.best.energy, b.restart))
                .expect("finite energies")
        })
        .expect("at least one restart");
    Ok(SegmentResult {
        best,
        evaluations,
        time_s: t0.elapsed().as_secs_f64(),
        restart_energies,
    })
}

/// The independent runs of one segment's planner, restart by restart.
struct Restarts<'a> {
    planner: &'a dyn LocalPlanner,
    start: &'a GraspState,
    goal_world: &'a Pose,
    reference_object: &'a [Vec3],
    opts: &'a LocalOptions,
}

impl Restarts<'_> {
    /// Restart `r` on `m`: from the neutral matrix for restart 0, else from a random
    /// one, on the ChaCha8 stream `r` of the seed.
    fn one(&self, r: usize, m: &Mechanics) -> RunResult {
        let opts = self.opts;
        let mut p = SegmentProblem::new(
            m,
            self.start.clone(),
            self.goal_world,
            self.reference_object.to_vec(),
            opts,
        )
        .expect("validated");
        let mut rng = restart_rng(opts.seed, r);
        let init = (r > 0).then(|| p.random(&mut rng));
        let limits = RunLimits {
            budget: opts.budget,
            max_budget: opts.max_budget,
            target: None,
        };
        let mut res = self.planner.run(&mut p, init, &mut rng, limits);
        res.restart = r;
        res
    }

    /// Restarts `from..to`, on `threads` workers (each with its own [`Mechanics`] of
    /// the scene) unless one suffices.
    fn batch(&self, mech: &Mechanics, from: usize, to: usize, threads: usize) -> Vec<RunResult> {
        if threads == 1 || to - from == 1 {
            return (from..to).map(|r| self.one(r, mech)).collect();
        }
        let scene = mech.scene;
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|w| {
                    s.spawn(move || {
                        let m = Mechanics::new(scene);
                        (from + w..to)
                            .step_by(threads)
                            .map(|r| self.one(r, &m))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().expect("restart worker panicked"))
                .collect()
        })
    }
}
