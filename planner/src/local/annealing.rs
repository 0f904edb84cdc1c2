//! The optimisers over V, each a [`LocalPlanner`] on the shared search loop
//! ([`super::planner::search`]):
//!
//! - [`AcceleratedSa`], the paper's accelerated SA: a coarse phase over block matrices
//!   ([`super::coarse`]), then freeze phases (temperature 0: stochastic descent over the
//!   one-move neighbourhood, with follow-up moves and don't-look bits) alternating with
//!   short heating periods, and a memory of the local minima found: a matrix 90% equal
//!   to a remembered minimum heats at once ([`AsaController`]);
//! - [`PlainSa`]: Metropolis with random moves and geometric cooling over the budget;
//!   [`PlainSaFromCoarse`] the same from the accelerated SA's coarse start (the fair
//!   baseline);
//! - [`Greedy`]: first-improvement descent scanning the neighbourhood cyclically, ending
//!   at the first local minimum.

use std::collections::VecDeque;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::coarse;
use super::options::{Algorithm, AsaParams, SaParams};
use super::planner::{Flow, LocalPlanner, MoveOutcome, RunLimits, Strategy, evaluate_start};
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

impl Algorithm {
    /// The optimiser this selector names.
    pub fn planner(self) -> &'static dyn LocalPlanner {
        match self {
            Algorithm::Accelerated => &AcceleratedSa,
            Algorithm::Plain => &PlainSa,
            Algorithm::Greedy => &Greedy,
        }
    }
}

/// The accelerated SA (parameters: `LocalOptions::asa`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AcceleratedSa;

impl LocalPlanner for AcceleratedSa {
    fn name(&self) -> &'static str {
        Algorithm::Accelerated.name()
    }

    fn strategy(&self, p: &SegmentProblem, from_neutral: bool) -> Box<dyn Strategy> {
        Box::new(AsaSearch::new(p, from_neutral))
    }
}

/// The state of an accelerated SA run.
struct AsaSearch {
    params: AsaParams,
    asa: AsaController,
    /// The coarse phase runs first (a run from the neutral matrix with the one-sliding
    /// rule and `k >= 2`, if `AsaParams::coarse`).
    coarse: bool,
    /// Moves in the neighbourhood.
    nb: usize,
    perm: Vec<usize>,
    perm_pos: usize,
    sweep_pos: usize,
    /// Follow-up moves to try first in the freeze phase.
    pending: VecDeque<usize>,
    looks: DontLook,
    /// Intervals changed by accepted moves of the current heating period.
    heat_changed: Vec<usize>,
    /// The last move was made in a freeze phase (the first freeze phase sweeps from the
    /// first move).
    was_freezing: bool,
}

impl AsaSearch {
    fn new(p: &SegmentProblem, from_neutral: bool) -> Self {
        let mut params = p.options().asa;
        let coarse = from_neutral && params.coarse && coarse_applies(p);
        let nb = p.neighbourhood();
        if params.patience == 0 {
            params.patience = nb;
        }
        if params.dont_look.is_some() {
            // The bits decide when a freeze phase is at a local minimum.
            params.patience = usize::MAX;
        }
        Self {
            params,
            asa: AsaController::new(params),
            coarse,
            nb,
            perm: (0..nb).collect(),
            perm_pos: 0,
            sweep_pos: 0,
            pending: VecDeque::new(),
            looks: DontLook::new(p.n(), nb / p.n()),
            heat_changed: Vec::new(),
            was_freezing: true,
        }
    }

    /// Freeze-phase move: follow-up moves first, then the permutation, skipping moves
    /// marked by don't-look bits.
    fn freeze_move(&mut self, rng: &mut ChaCha8Rng) -> usize {
        if !self.was_freezing {
            // A new freeze phase: the follow-ups of the last phase are stale; the
            // intervals the heating changed (and their neighbours) are looked at again.
            self.pending.clear();
            if let Some(r) = self.params.dont_look {
                for &jj in &self.heat_changed {
                    self.looks.clear_around(jj, r);
                }
            }
            self.heat_changed.clear();
        }
        if self.looks.all() {
            self.looks.clear_all();
        }
        if let Some(m) = self.pending.pop_front() {
            return m;
        }
        loop {
            if self.perm_pos == 0 {
                shuffle(&mut self.perm, rng);
            }
            let m = self.perm[self.perm_pos];
            self.perm_pos = (self.perm_pos + 1) % self.nb;
            if !self.looks.marked(m) {
                return m;
            }
        }
    }
}

impl Strategy for AsaSearch {
    fn start(
        &mut self,
        p: &mut SegmentProblem,
        init: Option<Vec<u8>>,
        rng: &mut ChaCha8Rng,
        limits: RunLimits,
        trace: &mut Vec<(usize, f64, f64)>,
    ) -> Evaluated {
        run_start(self.coarse, p, init, rng, limits, trace)
    }

    fn next_move(&mut self, p: &SegmentProblem, rng: &mut ChaCha8Rng) -> usize {
        if !self.asa.freezing() {
            return p.random_move(rng);
        }
        if self.params.sweep {
            // A cyclic sweep; a new freeze phase sweeps from a random position.
            if !self.was_freezing {
                self.sweep_pos = rng.random_range(0..self.nb);
            }
            let m = self.sweep_pos;
            self.sweep_pos = (self.sweep_pos + 1) % self.nb;
            return m;
        }
        // Stochastic descent over a random permutation of the neighbourhood (every move
        // tried once before any repeats).
        self.freeze_move(rng)
    }

    fn temperature(&self, _used: usize, _budget: usize) -> f64 {
        self.asa.temperature()
    }

    fn after_move(
        &mut self,
        p: &SegmentProblem,
        o: MoveOutcome,
        cur: &mut Evaluated,
        best: &Evaluated,
    ) -> Flow {
        self.was_freezing = self.asa.freezing();
        let dont_look = self.params.dont_look;
        if !self.was_freezing {
            if o.accepted {
                self.heat_changed.push(o.interval);
            }
        } else if o.improved {
            if let Some(r) = dont_look {
                self.looks.clear_around(o.interval, r);
            }
            if self.params.follow {
                for f in p.follow_moves(&cur.v, o.mv).into_iter().rev() {
                    self.pending.push_front(f);
                }
            }
        } else if dont_look.is_some() {
            self.looks.mark(o.mv);
        }
        let mut reheat = self.asa.after_move(&cur.v, o.improved);
        if reheat.is_none() && self.was_freezing && dont_look.is_some() && self.looks.all() {
            reheat = Some(self.asa.reached_minimum(&cur.v));
        }
        if reheat == Some(Reheat::LocalMinimum)
            && self.params.reheat_from_best
            && best.energy < cur.energy
        {
            // Heat from the best minimum found so far rather than from a worse one (it
            // was the end of a freeze phase: every move there was looked at).
            *cur = best.clone();
            if dont_look.is_some() {
                self.looks.mark_all();
            }
        }
        Flow::Continue
    }

    fn reheats(&self) -> (usize, usize) {
        (self.asa.minimum_reheats, self.asa.memory_reheats)
    }
}

/// The coarse phase can run on `p`: the one-sliding rule and at least two contacts.
fn coarse_applies(p: &SegmentProblem) -> bool {
    p.options().one_sliding && p.k() >= 2
}

/// A run's start: by the coarse phase if `coarse`, else the evaluation of `init`.
fn run_start(
    coarse: bool,
    p: &mut SegmentProblem,
    init: Option<Vec<u8>>,
    rng: &mut ChaCha8Rng,
    limits: RunLimits,
    trace: &mut Vec<(usize, f64, f64)>,
) -> Evaluated {
    if coarse {
        coarse_start(p, rng, limits, trace)
    } else {
        evaluate_start(p, init, trace)
    }
}

/// A run's start by the coarse phase ([`coarse::coarse_descent`] within the run's limits):
/// its best matrix, every evaluation of the phase traced and counted in the run.
fn coarse_start(
    p: &mut SegmentProblem,
    rng: &mut ChaCha8Rng,
    limits: RunLimits,
    trace: &mut Vec<(usize, f64, f64)>,
) -> Evaluated {
    // Every evaluation of the phase reports once, so the trace numbers them.
    let mut record = |current: f64, best: f64| trace.push((trace.len() + 1, current, best));
    coarse::coarse_descent(
        p,
        rng,
        coarse::CoarseLimits {
            evaluations: limits.budget,
            target: limits.target,
            on_evaluation: &mut record,
        },
    )
    .best
}

/// The plain SA: random moves, Metropolis acceptance, geometric cooling from `t0` to
/// `t_end` over the budget (parameters: `LocalOptions::sa`), from the neutral matrix.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlainSa;

impl LocalPlanner for PlainSa {
    fn name(&self) -> &'static str {
        Algorithm::Plain.name()
    }

    fn strategy(&self, p: &SegmentProblem, _from_neutral: bool) -> Box<dyn Strategy> {
        Box::new(Cooling {
            sa: p.options().sa,
            coarse: false,
        })
    }
}

/// The plain SA started where the accelerated SA starts: from the coarse phase's best
/// matrix (its evaluations counted in the budget; the neutral matrix where the coarse
/// phase does not apply), with the same single-entry moves. The fair baseline of the
/// accelerated SA: what remains between the two is the freeze/heat schedule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlainSaFromCoarse;

impl LocalPlanner for PlainSaFromCoarse {
    fn name(&self) -> &'static str {
        "plain-sa-from-coarse"
    }

    fn strategy(&self, p: &SegmentProblem, from_neutral: bool) -> Box<dyn Strategy> {
        Box::new(Cooling {
            sa: p.options().sa,
            coarse: from_neutral && coarse_applies(p),
        })
    }
}

/// The plain SA's schedule, and whether its run starts by the coarse phase.
struct Cooling {
    sa: SaParams,
    coarse: bool,
}

impl Strategy for Cooling {
    fn start(
        &mut self,
        p: &mut SegmentProblem,
        init: Option<Vec<u8>>,
        rng: &mut ChaCha8Rng,
        limits: RunLimits,
        trace: &mut Vec<(usize, f64, f64)>,
    ) -> Evaluated {
        run_start(self.coarse, p, init, rng, limits, trace)
    }

    fn next_move(&mut self, p: &SegmentProblem, rng: &mut ChaCha8Rng) -> usize {
        p.random_move(rng)
    }

    fn temperature(&self, used: usize, budget: usize) -> f64 {
        let sa = &self.sa;
        sa.t0 * (sa.t_end / sa.t0).powf(used as f64 / budget as f64)
    }

    fn after_move(
        &mut self,
        _: &SegmentProblem,
        _: MoveOutcome,
        _: &mut Evaluated,
        _: &Evaluated,
    ) -> Flow {
        Flow::Continue
    }
}

/// Greedy first-improvement descent: scans the neighbourhood cyclically from the move
/// after the last improvement and stops at a local minimum of the whole neighbourhood.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Greedy;

impl LocalPlanner for Greedy {
    fn name(&self) -> &'static str {
        Algorithm::Greedy.name()
    }

    fn strategy(&self, p: &SegmentProblem, _from_neutral: bool) -> Box<dyn Strategy> {
        Box::new(Scan {
            nb: p.neighbourhood(),
            scan: 0,
            scanned: 0,
        })
    }
}

/// The greedy scan: the next move is `scan + scanned` (mod the neighbourhood).
struct Scan {
    nb: usize,
    scan: usize,
    scanned: usize,
}

impl Strategy for Scan {
    fn next_move(&mut self, _: &SegmentProblem, _: &mut ChaCha8Rng) -> usize {
        let m = (self.scan + self.scanned) % self.nb;
        self.scanned += 1;
        m
    }

    fn temperature(&self, _used: usize, _budget: usize) -> f64 {
        0.0
    }

    fn after_move(
        &mut self,
        _: &SegmentProblem,
        o: MoveOutcome,
        _: &mut Evaluated,
        _: &Evaluated,
    ) -> Flow {
        if o.improved {
            self.scan = (self.scan + self.scanned) % self.nb;
            self.scanned = 0;
        } else if self.scanned >= self.nb {
            // Local minimum of the full neighbourhood: greedy stops.
            return Flow::Stop;
        }
        Flow::Continue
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
