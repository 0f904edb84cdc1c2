//! The optimisers over V: the accelerated SA (freeze/heat cycles, a memory of local
//! minima with the 90%-equal test, don't-look bits), the plain SA and greedy descent,
//! one run each from a seeded generator.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::coarse;
use super::options::{Algorithm, AsaParams};
use super::problem::{Evaluated, SegmentProblem};

/// Memory of explored local minima (the paper's 90%-equal test).
#[derive(Debug, Clone, Default)]
pub struct MinimaMemory {
    /// The remembered matrices.
    pub minima: Vec<Vec<u8>>,
    /// Fraction of equal elements that counts as "close".
    pub similarity: f64,
}

impl MinimaMemory {
    /// An empty memory with the given similarity threshold.
    pub fn new(similarity: f64) -> Self {
        Self {
            minima: Vec::new(),
            similarity,
        }
    }

    /// True if `v` has at least `similarity` of its elements equal to some minimum.
    pub fn is_near(&self, v: &[u8]) -> bool {
        let need = (self.similarity * v.len() as f64 - 1e-9).ceil() as usize;
        self.minima
            .iter()
            .any(|m| m.len() == v.len() && m.iter().zip(v).filter(|(a, b)| a == b).count() >= need)
    }

    /// Remembers `v` (if not already remembered exactly).
    pub fn insert(&mut self, v: &[u8]) {
        if !self.minima.iter().any(|m| m == v) {
            self.minima.push(v.to_vec());
        }
    }
}

/// Why the accelerated SA reheated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reheat {
    /// The freeze phase reached a local minimum (no improvement in `patience` moves).
    LocalMinimum,
    /// The current matrix is within the similarity of a remembered minimum.
    NearMemory,
}

/// The freeze/heat schedule of the accelerated SA (pure logic, testable).
#[derive(Debug, Clone)]
pub struct AsaController {
    /// Parameters.
    pub params: AsaParams,
    /// Explored minima.
    pub memory: MinimaMemory,
    heat_left: usize,
    stall: usize,
    hot_streak: u32,
    /// Reheats for a local minimum.
    pub minimum_reheats: usize,
    /// Reheats for closeness to a remembered minimum.
    pub memory_reheats: usize,
}

impl AsaController {
    /// Starts in a freeze phase.
    pub fn new(params: AsaParams) -> Self {
        Self {
            params,
            memory: MinimaMemory::new(params.similarity),
            heat_left: 0,
            stall: 0,
            hot_streak: 0,
            minimum_reheats: 0,
            memory_reheats: 0,
        }
    }

    /// True in a freeze phase (temperature 0).
    pub fn freezing(&self) -> bool {
        self.heat_left == 0
    }

    /// Current temperature.
    pub fn temperature(&self) -> f64 {
        if self.freezing() {
            0.0
        } else {
            // Escalates while heating keeps ending near remembered minima.
            self.params.t_heat * f64::from(1u32 << self.hot_streak.min(4))
        }
    }

    /// The freeze phase reached a local minimum `v` (by the patience rule or when the
    /// caller knows, e.g. every move is marked by a don't-look bit): remember it and heat.
    pub fn reached_minimum(&mut self, v: &[u8]) -> Reheat {
        self.memory.insert(v);
        self.minimum_reheats += 1;
        self.hot_streak = 0;
        self.heat_left = self.params.heat_len.max(1);
        self.stall = 0;
        Reheat::LocalMinimum
    }

    /// Called after each evaluated move with the current matrix and whether the move
    /// lowered the current energy. Returns the reheat it triggered, if any.
    pub fn after_move(&mut self, v: &[u8], improved: bool) -> Option<Reheat> {
        if self.heat_left > 0 {
            self.heat_left -= 1;
            if self.heat_left == 0 {
                self.stall = 0;
            }
            return None;
        }
        if improved {
            self.stall = 0;
        } else {
            self.stall += 1;
        }
        if self.stall >= self.params.patience {
            return Some(self.reached_minimum(v));
        }
        if self.memory.is_near(v) {
            self.memory_reheats += 1;
            self.hot_streak += 1;
            self.heat_left = self.params.heat_len.max(1);
            self.stall = 0;
            return Some(Reheat::NearMemory);
        }
        None
    }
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

/// Seeded generator of restart `r`.
pub fn restart_rng(seed: u64, r: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(r as u64);
    rng
}

/// One optimiser run from `init` (or the neutral matrix) with the given generator:
/// `budget` evaluations (up to `max_budget` while the best is not admissible), fewer if
/// `target` energy is reached or (without a target) the best is admissible and has not
/// improved for `stall` evaluations.
pub fn run(
    p: &mut SegmentProblem,
    algorithm: Algorithm,
    init: Option<Vec<u8>>,
    rng: &mut ChaCha8Rng,
    budget: usize,
    max_budget: usize,
    target: Option<f64>,
) -> RunResult {
    let e0 = p.evaluations;
    let s0 = p.simulated;
    let budget = budget.max(1);
    let mut asa_params = p.options().asa;
    let mut trace = Vec::new();
    let coarse = init.is_none()
        && algorithm == Algorithm::Accelerated
        && asa_params.coarse
        && p.options().one_sliding
        && p.k() >= 2;
    let mut cur = if coarse {
        // Every evaluation of the phase reports once, so the trace numbers them.
        let mut record = |current: f64, best: f64| trace.push((trace.len() + 1, current, best));
        coarse::coarse_descent(
            p,
            rng,
            coarse::CoarseLimits {
                evaluations: budget,
                target,
                on_evaluation: &mut record,
            },
        )
        .best
    } else {
        let v0 = init.unwrap_or_else(|| p.initial());
        let e = p.evaluate_from(&v0, None, 0);
        trace.push((1, e.energy, e.energy));
        e
    };
    let mut best = cur.clone();
    if asa_params.patience == 0 {
        asa_params.patience = p.neighbourhood();
    }
    let mut asa = AsaController::new(asa_params);
    let sa = p.options().sa;
    let stall_limit = p.options().stall;
    let mut since_best = 0usize;
    // Greedy: systematic first-improvement scan from a random offset.
    let nb = p.neighbourhood();
    let mut scan = 0usize;
    let mut scanned = 0usize;
    let mut perm: Vec<usize> = (0..nb).collect();
    let mut perm_pos = 0usize;
    let mut sweep_pos = 0usize;
    // Freeze-phase move ordering of the accelerated SA: follow-up moves first, then the
    // permutation, skipping moves marked by don't-look bits.
    let dont_look = asa_params.dont_look;
    if dont_look.is_some() {
        // The bits decide when a freeze phase is at a local minimum.
        asa_params.patience = usize::MAX;
        asa = AsaController::new(asa_params);
    }
    let mut pending: VecDeque<usize> = VecDeque::new();
    let mut looks = DontLook::new(p.n(), nb / p.n());
    let mut heat_changed: Vec<usize> = Vec::new();
    // The first freeze phase sweeps from the first move (interval 0 first).
    let mut was_freezing = true;
    let hard = max_budget.max(budget);
    let done = |best: &Evaluated, used: usize, since: usize| {
        used >= hard
            || (used >= budget && best.admissible())
            || target.is_some_and(|t| best.energy <= t)
            || (stall_limit > 0 && since >= stall_limit && best.admissible() && target.is_none())
    };
    while !done(&best, p.evaluations - e0, since_best) {
        let mut v = cur.v.clone();
        let mv = match algorithm {
            Algorithm::Greedy => {
                let m = (scan + scanned) % nb;
                scanned += 1;
                m
            }
            // Freeze phase: stochastic descent over a random permutation of the
            // neighbourhood (every move tried once before any repeats).
            Algorithm::Accelerated if asa.freezing() && asa_params.sweep => {
                if !was_freezing {
                    // A new freeze phase sweeps from a random position.
                    sweep_pos = rng.random_range(0..nb);
                }
                let m = sweep_pos;
                sweep_pos = (sweep_pos + 1) % nb;
                m
            }
            Algorithm::Accelerated if asa.freezing() => {
                if !was_freezing {
                    // A new freeze phase: the follow-ups of the last phase are stale; the
                    // intervals the heating changed (and their neighbours) are looked at
                    // again.
                    pending.clear();
                    if let Some(r) = dont_look {
                        for &jj in &heat_changed {
                            looks.clear_around(jj, r);
                        }
                    }
                    heat_changed.clear();
                }
                if looks.all() {
                    looks.clear_all();
                }
                if let Some(m) = pending.pop_front() {
                    m
                } else {
                    loop {
                        if perm_pos == 0 {
                            shuffle(&mut perm, rng);
                        }
                        let m = perm[perm_pos];
                        perm_pos = (perm_pos + 1) % nb;
                        if !looks.marked(m) {
                            break m;
                        }
                    }
                }
            }
            _ => p.random_move(rng),
        };
        let j = p.apply_move(&mut v, mv);
        let cand = p.evaluate_from(&v, Some(&cur), j);
        let de = cand.energy - cur.energy;
        let t = match algorithm {
            Algorithm::Accelerated => asa.temperature(),
            Algorithm::Plain => {
                let used = (p.evaluations - e0) as f64;
                sa.t0 * (sa.t_end / sa.t0).powf(used / budget as f64)
            }
            Algorithm::Greedy => 0.0,
        };
        let accept = de < 0.0 || (t > 0.0 && rng.random::<f64>() < (-de / t).exp());
        let improved = de < 0.0;
        if accept {
            cur = cand;
        }
        if algorithm == Algorithm::Greedy {
            if improved {
                scan = (scan + scanned) % nb;
                scanned = 0;
            } else if scanned >= nb {
                // Local minimum of the full neighbourhood: greedy stops.
                if cur.energy < best.energy {
                    best = cur.clone();
                }
                trace.push((p.evaluations - e0, cur.energy, best.energy));
                break;
            }
        }
        was_freezing = asa.freezing();
        if algorithm == Algorithm::Accelerated {
            if !was_freezing {
                if accept {
                    heat_changed.push(j);
                }
            } else if improved {
                if let Some(r) = dont_look {
                    looks.clear_around(j, r);
                }
                if asa_params.follow {
                    for f in p.follow_moves(&cur.v, mv).into_iter().rev() {
                        pending.push_front(f);
                    }
                }
            } else if dont_look.is_some() {
                looks.mark(mv);
            }
            let mut reheat = asa.after_move(&cur.v, improved);
            if reheat.is_none() && was_freezing && dont_look.is_some() && looks.all() {
                reheat = Some(asa.reached_minimum(&cur.v));
            }
            if reheat == Some(Reheat::LocalMinimum)
                && asa_params.reheat_from_best
                && best.energy < cur.energy
            {
                // Heat from the best minimum found so far rather than from a worse one
                // (it was the end of a freeze phase: every move there was looked at).
                cur = best.clone();
                if dont_look.is_some() {
                    looks.mark_all();
                }
            }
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
        reheats: (asa.minimum_reheats, asa.memory_reheats),
        restart: 0,
    }
}

/// Don't-look bits of the freeze phase: one per move, grouped by interval.
#[derive(Debug, Clone)]
pub struct DontLook {
    bits: Vec<bool>,
    per_interval: usize,
    marked: usize,
}

impl DontLook {
    /// No move marked; `per_interval` moves per interval.
    pub fn new(intervals: usize, per_interval: usize) -> Self {
        Self {
            bits: vec![false; intervals * per_interval],
            per_interval,
            marked: 0,
        }
    }

    /// True if move `mv` is marked.
    pub fn marked(&self, mv: usize) -> bool {
        self.bits[mv]
    }

    /// Marks move `mv` (rejected).
    pub fn mark(&mut self, mv: usize) {
        if !self.bits[mv] {
            self.bits[mv] = true;
            self.marked += 1;
        }
    }

    /// Every move marked: the current matrix is a local minimum.
    pub fn all(&self) -> bool {
        self.marked == self.bits.len()
    }

    /// Marks every move.
    pub fn mark_all(&mut self) {
        self.bits.fill(true);
        self.marked = self.bits.len();
    }

    /// Clears every mark.
    pub fn clear_all(&mut self) {
        self.bits.fill(false);
        self.marked = 0;
    }

    /// Clears the marks of the moves in intervals `j - r ..= j + r`.
    pub fn clear_around(&mut self, j: usize, r: usize) {
        let n = self.bits.len() / self.per_interval.max(1);
        for jj in j.saturating_sub(r)..=(j + r).min(n.saturating_sub(1)) {
            for b in &mut self.bits[jj * self.per_interval..(jj + 1) * self.per_interval] {
                if *b {
                    *b = false;
                    self.marked -= 1;
                }
            }
        }
    }
}

fn shuffle(v: &mut [usize], rng: &mut impl Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}
