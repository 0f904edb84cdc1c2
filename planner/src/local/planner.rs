//! The local planner interface, as OMPL's planners: an optimiser is given a problem (one
//! segment, [`SegmentProblem`]) and limits, and returns its best matrix V with a trace.
//!
//! The three optimisers of this crate ([`super::annealing`]) share one search loop,
//! [`search`]: from a start matrix, propose a move, evaluate it incrementally, accept it
//! by the Metropolis rule at the optimiser's temperature, keep the best, stop at the
//! limits. A [`Strategy`] supplies what differs: the start, the move order, the
//! temperature and what happens after a move.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::problem::{Evaluated, SegmentProblem};

/// Evaluation limits of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    /// Energy evaluations of the run (at least 1).
    pub budget: usize,
    /// While the best is not admissible the run continues past `budget` up to this many
    /// evaluations (values below `budget` mean `budget`).
    pub max_budget: usize,
    /// Stop once the best energy is at or below this; without a target, an admissible
    /// best that has not improved for `LocalOptions::stall` evaluations stops the run.
    pub target: Option<f64>,
}

/// Result of one optimiser run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Best matrix found.
    pub best: Evaluated,
    /// `(evaluation, current energy, best energy)` after every evaluation.
    pub trace: Vec<(usize, f64, f64)>,
    /// Evaluations used.
    pub evaluations: usize,
    /// Intervals simulated (memo misses).
    pub simulated: usize,
    /// Reheats (accelerated SA): (local minimum, near memory).
    pub reheats: (usize, usize),
    /// Restart index.
    pub restart: usize,
}

/// An optimiser over the relative-velocity matrix V of one segment.
///
/// An optimiser on the shared search loop supplies its [`Strategy`]; one of another kind
/// overrides [`LocalPlanner::run`]. `Sync`: [`super::segment::plan_segment`] runs
/// restarts of one planner on several threads.
pub trait LocalPlanner: Sync {
    /// The name reports and the command line use (`accelerated-sa`, `plain-sa`, `greedy`).
    fn name(&self) -> &'static str;

    /// The state of one run on `p` (`from_neutral`: the run starts from the problem's
    /// neutral matrix, not from a given one).
    fn strategy(&self, p: &SegmentProblem, from_neutral: bool) -> Box<dyn Strategy>;

    /// One run from `init` (or the problem's neutral matrix) with the generator `rng`,
    /// within `limits`; reproducible from the generator's state.
    fn run(
        &self,
        p: &mut SegmentProblem,
        init: Option<Vec<u8>>,
        rng: &mut ChaCha8Rng,
        limits: RunLimits,
    ) -> RunResult {
        let mut strategy = self.strategy(p, init.is_none());
        search(p, strategy.as_mut(), init, rng, limits)
    }
}

/// Seeded generator of restart `r`.
pub fn restart_rng(seed: u64, r: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(r as u64);
    rng
}

/// `init` (or the neutral matrix) evaluated as the first current matrix of a run, traced
/// as its first evaluation.
pub fn evaluate_start(
    p: &mut SegmentProblem,
    init: Option<Vec<u8>>,
    trace: &mut Vec<(usize, f64, f64)>,
) -> Evaluated {
    let v0 = init.unwrap_or_else(|| p.initial());
    let e = p.evaluate_from(&v0, None, 0);
    trace.push((1, e.energy, e.energy));
    e
}

/// What the search loop does after a move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop the run (the current matrix is a local minimum the optimiser ends at).
    Stop,
}

/// One evaluated move, as the strategy sees it after the acceptance decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveOutcome {
    /// The move (an index into the problem's neighbourhood).
    pub mv: usize,
    /// The first interval it changed.
    pub interval: usize,
    /// The candidate replaced the current matrix.
    pub accepted: bool,
    /// The candidate's energy was lower than the current one.
    pub improved: bool,
}

/// The parts of an optimiser the search loop leaves open.
pub trait Strategy {
    /// The first current matrix, evaluated; every evaluation it makes is traced (the
    /// default evaluates `init` or the neutral matrix once).
    fn start(
        &mut self,
        p: &mut SegmentProblem,
        init: Option<Vec<u8>>,
        _rng: &mut ChaCha8Rng,
        _limits: RunLimits,
        trace: &mut Vec<(usize, f64, f64)>,
    ) -> Evaluated {
        evaluate_start(p, init, trace)
    }

    /// The next move to try.
    fn next_move(&mut self, p: &SegmentProblem, rng: &mut ChaCha8Rng) -> usize;

    /// The temperature of the acceptance test after `used` evaluations of the run.
    fn temperature(&self, used: usize, budget: usize) -> f64;

    /// After the acceptance decision; may replace the current matrix (`best` is the best
    /// so far, not yet updated with this move).
    fn after_move(
        &mut self,
        p: &SegmentProblem,
        outcome: MoveOutcome,
        cur: &mut Evaluated,
        best: &Evaluated,
    ) -> Flow;

    /// Reheats so far: (local minimum, near memory).
    fn reheats(&self) -> (usize, usize) {
        (0, 0)
    }
}

/// The search loop shared by the optimisers: from the strategy's start, `budget`
/// evaluations (up to `max_budget` while the best is not admissible), fewer if the
/// `target` energy is reached or (without a target) the best is admissible and has not
/// improved for `LocalOptions::stall` evaluations, or if the strategy stops.
pub fn search(
    p: &mut SegmentProblem,
    strategy: &mut dyn Strategy,
    init: Option<Vec<u8>>,
    rng: &mut ChaCha8Rng,
    limits: RunLimits,
) -> RunResult {
    let e0 = p.evaluations;
    let s0 = p.simulated;
    let budget = limits.budget.max(1);
    let target = limits.target;
    let mut trace = Vec::new();
    let mut cur = strategy.start(p, init, rng, RunLimits { budget, ..limits }, &mut trace);
    let mut best = cur.clone();
    let stall_limit = p.options().stall;
    let mut since_best = 0usize;
    let hard = limits.max_budget.max(budget);
    let done = |best: &Evaluated, used: usize, since: usize| {
        used >= hard
            || (used >= budget && best.admissible())
            || target.is_some_and(|t| best.energy <= t)
            || (stall_limit > 0 && since >= stall_limit && best.admissible() && target.is_none())
    };
    while !done(&best, p.evaluations - e0, since_best) {
        let mut v = cur.v.clone();
        let mv = strategy.next_move(p, rng);
        let j = p.apply_move(&mut v, mv);
        let cand = p.evaluate_from(&v, Some(&cur), j);
        let de = cand.energy - cur.energy;
        let t = strategy.temperature(p.evaluations - e0, budget);
        let accept = de < 0.0 || (t > 0.0 && rng.random::<f64>() < (-de / t).exp());
        let improved = de < 0.0;
        if accept {
            cur = cand;
        }
        let outcome = MoveOutcome {
            mv,
            interval: j,
            accepted: accept,
            improved,
        };
        if strategy.after_move(p, outcome, &mut cur, &best) == Flow::Stop {
            if cur.energy < best.energy {
                best = cur.clone();
            }
            trace.push((p.evaluations - e0, cur.energy, best.energy));
            break;
        }
        if cur.energy < best.energy {
            best = cur.clone();
            since_best = 0;
        } else {
            since_best += 1;
        }
        trace.push((p.evaluations - e0, cur.energy, best.energy));
    }
    RunResult {
        best,
        trace,
        evaluations: p.evaluations - e0,
        simulated: p.simulated - s0,
        reheats: strategy.reheats(),
        restart: 0,
    }
}
