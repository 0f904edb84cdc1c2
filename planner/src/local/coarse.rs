//! Block matrices: the reduced search space of the accelerated SA's coarse phase.
//!
//! The good relative-velocity matrices of the built-in scenes are nearly piecewise
//! constant along each finger's row (every change costs `Kv`), and the sliding role moves
//! from finger to finger in a few contiguous runs of intervals (one finger slides per
//! interval, and a finger that slides too long drifts away from its reference contact).
//! A [`BlockPattern`] describes such a matrix with a handful of parameters: the order in
//! which the fingers take the sliding role, the intervals where the role passes on, and
//! per finger one value while it slides and one while another finger slides.
//!
//! [`coarse_descent`] is a stochastic first-improvement descent over these parameters.
//! The accelerated SA runs it before its first freeze phase (`AsaParams::coarse`), so the
//! paper's single-entry freeze/heat cycles start from a structured matrix instead of the
//! neutral one, whose first descent ends in the nearest trap of the change penalty.
//! Every matrix the phase simulates is an energy evaluation of the run and is counted.

use std::collections::HashSet;

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::problem::{Evaluated, SegmentProblem};

/// A block matrix for `k` fingers and `n` intervals (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BlockPattern {
    /// The fingers in the order they take the sliding role (a permutation of `0..k`).
    pub order: Vec<usize>,
    /// `k - 1` intervals, non-decreasing in `0..=n`: finger `order[b]` slides in intervals
    /// `bounds[b - 1] .. bounds[b]` (from 0, up to `n`); equal bounds leave a finger
    /// without a block.
    pub bounds: Vec<usize>,
    /// Per finger: its value (an index into the problem's value set) while it slides.
    pub slide: Vec<u8>,
    /// Per finger: its value while another finger slides.
    pub other: Vec<u8>,
}

impl BlockPattern {
    /// The matrix `V` (row-major by interval, `n * k` entries).
    pub fn matrix(&self, n: usize) -> Vec<u8> {
        let k = self.order.len();
        let mut v = Vec::with_capacity(n * k);
        for j in 0..n {
            let slider = self.order[self.bounds.iter().filter(|&&b| b <= j).count()];
            v.extend((0..k).map(|i| {
                if i == slider {
                    self.slide[i]
                } else {
                    self.other[i]
                }
            }));
        }
        v
    }

    /// The patterns one parameter change away: one finger's sliding or other value, all
    /// fingers' sliding or other value at once, the order (every transposition and
    /// rotation), or one bound moved by up to 3 intervals.
    pub fn neighbours(&self, n: usize, slides: &[u8], others: &[u8]) -> Vec<BlockPattern> {
        let k = self.order.len();
        let mut out = Vec::new();
        let with = |f: &dyn Fn(&mut BlockPattern)| {
            let mut c = self.clone();
            f(&mut c);
            c
        };
        for i in 0..k {
            for &s in slides.iter().filter(|&&s| s != self.slide[i]) {
                out.push(with(&|c| c.slide[i] = s));
            }
            for &o in others.iter().filter(|&&o| o != self.other[i]) {
                out.push(with(&|c| c.other[i] = o));
            }
        }
        for &s in slides
            .iter()
            .filter(|&&s| self.slide.iter().any(|&x| x != s))
        {
            out.push(with(&|c| c.slide = vec![s; k]));
        }
        for &o in others
            .iter()
            .filter(|&&o| self.other.iter().any(|&x| x != o))
        {
            out.push(with(&|c| c.other = vec![o; k]));
        }
        for a in 0..k {
            for b in a + 1..k {
                out.push(with(&|c| c.order.swap(a, b)));
            }
        }
        for r in 1..k {
            out.push(with(&|c| c.order.rotate_left(r)));
        }
        for b in 0..self.bounds.len() {
            let lo = if b == 0 { 0 } else { self.bounds[b - 1] };
            let hi = self.bounds.get(b + 1).copied().unwrap_or(n);
            for d in [-3i64, -2, -1, 1, 2, 3] {
                let nb = self.bounds[b] as i64 + d;
                if nb >= lo as i64 && nb <= hi as i64 {
                    out.push(with(&|c| c.bounds[b] = nb as usize));
                }
            }
        }
        // Distinct patterns only (for k = 2 the rotation is the transposition).
        let mut distinct: Vec<BlockPattern> = Vec::with_capacity(out.len());
        for c in out {
            if c != *self && !distinct.contains(&c) {
                distinct.push(c);
            }
        }
        distinct
    }
}

/// The outcome of a coarse phase.
#[derive(Debug, Clone)]
pub struct CoarseResult {
    /// The lowest matrix evaluated.
    pub best: Evaluated,
    /// Its block pattern.
    pub pattern: BlockPattern,
}

/// Limits and bookkeeping of one coarse phase.
pub struct CoarseLimits<'a> {
    /// Stop after this many evaluations of the phase.
    pub evaluations: usize,
    /// Stop once the best energy is at or below this.
    pub target: Option<f64>,
    /// Called once after every evaluation with `(current energy, best energy)`: the
    /// energy of the descent's current matrix (of the evaluated one while the single
    /// sliders are tried) and the lowest so far.
    pub on_evaluation: &'a mut dyn FnMut(f64, f64),
}

/// The coarse phase: every finger sliding alone with each sliding value while the others
/// rest (`k` times the sliding values, which also picks each finger's sliding value), then
/// a stochastic first-improvement descent over [`BlockPattern`]s from two starts (all
/// intervals to the best single slider, and equal blocks in finger order), each stopping
/// when no neighbour is lower. Returns the best matrix evaluated. Matrices already
/// evaluated in the phase, and patterns that give the current matrix, are not evaluated
/// again. Requires the one-sliding rule and `k >= 2`.
pub fn coarse_descent(
    p: &mut SegmentProblem,
    rng: &mut ChaCha8Rng,
    limits: CoarseLimits,
) -> CoarseResult {
    let mut phase = Phase {
        seen: HashSet::new(),
        used: 0,
        limits,
        best: None,
    };
    let Some((single, single_evals)) = single_sliders(p, &mut phase) else {
        return phase.into_best();
    };
    for start in block_starts(p, &single) {
        if phase.stop() {
            break;
        }
        descend(p, rng, &mut phase, start, &single_evals);
    }
    phase.into_best()
}

/// Every finger sliding alone with each sliding value while the others rest: per finger
/// the lowest energy and its sliding value, and the matrices evaluated; `None` if the
/// phase reached its limits.
#[allow(clippy::type_complexity)]
fn single_sliders(
    p: &mut SegmentProblem,
    phase: &mut Phase,
) -> Option<(Vec<(f64, u8)>, Vec<Evaluated>)> {
    let (n, k) = (p.n(), p.k());
    let slides = p.sliding_values();
    let rest = p.rest_value();
    let mut single: Vec<(f64, u8)> = vec![(f64::INFINITY, slides[0]); k];
    let mut single_evals: Vec<Evaluated> = Vec::new();
    for (f, best) in single.iter_mut().enumerate() {
        for &s in &slides {
            let mut pat = BlockPattern {
                order: (0..k).collect(),
                bounds: vec![n; k - 1],
                slide: vec![s; k],
                other: vec![rest; k],
            };
            pat.order.swap(0, f);
            if let Some(e) = phase.evaluate(p, &pat, None) {
                phase.report(e.energy);
                if e.energy < best.0 {
                    *best = (e.energy, s);
                }
                single_evals.push(e);
            }
            if phase.stop() {
                return None;
            }
        }
    }
    Some((single, single_evals))
}

/// The two starts of the descent, each finger with its best single sliding value: equal
/// blocks in finger order, and all intervals to the best single slider.
fn block_starts(p: &SegmentProblem, single: &[(f64, u8)]) -> [BlockPattern; 2] {
    let (n, k) = (p.n(), p.k());
    let rest = p.rest_value();
    let slide: Vec<u8> = single.iter().map(|s| s.1).collect();
    let first = (0..k)
        .min_by(|&a, &b| single[a].0.total_cmp(&single[b].0))
        .expect("k >= 2");
    let mut order = vec![first];
    order.extend((0..k).filter(|&f| f != first));
    [
        BlockPattern {
            order: (0..k).collect(),
            bounds: (1..k).map(|b| b * n / k).collect(),
            slide: slide.clone(),
            other: vec![rest; k],
        },
        BlockPattern {
            order,
            bounds: vec![n; k - 1],
            slide,
            other: vec![rest; k],
        },
    ]
}

/// Stochastic first-improvement descent over block patterns from `start` (its matrix
/// taken from `known` if evaluated there), until no neighbour is lower or the phase
/// reaches its limits.
fn descend(
    p: &mut SegmentProblem,
    rng: &mut ChaCha8Rng,
    phase: &mut Phase,
    start: BlockPattern,
    known: &[Evaluated],
) {
    let n = p.n();
    let slides = p.sliding_values();
    let others = p.non_sliding_values();
    let v = start.matrix(n);
    let known = known.iter().find(|e| e.v == v).cloned();
    let Some(mut cur_eval) = known.or_else(|| {
        let e = phase.evaluate(p, &start, None)?;
        phase.report(e.energy);
        Some(e)
    }) else {
        return;
    };
    let mut cur = start;
    'descent: while !phase.stop() {
        let mut cands = cur.neighbours(n, &slides, &others);
        cands.shuffle(rng);
        for cand in cands {
            if let Some(e) = phase.evaluate(p, &cand, Some(&cur_eval)) {
                let improved = e.energy < cur_eval.energy;
                if improved {
                    cur_eval = e;
                    cur = cand;
                }
                phase.report(cur_eval.energy);
                if improved {
                    continue 'descent;
                }
            }
            if phase.stop() {
                break 'descent;
            }
        }
        break;
    }
}

/// Evaluation bookkeeping of a coarse phase.
struct Phase<'a> {
    seen: HashSet<Vec<u8>>,
    used: usize,
    limits: CoarseLimits<'a>,
    best: Option<(Evaluated, BlockPattern)>,
}

impl Phase<'_> {
    /// Evaluates `v` (incrementally from `cur` where given) unless it was evaluated in
    /// this phase already (then `None`); the caller reports it.
    fn evaluate(
        &mut self,
        p: &mut SegmentProblem,
        pattern: &BlockPattern,
        cur: Option<&Evaluated>,
    ) -> Option<Evaluated> {
        let v = pattern.matrix(p.n());
        if !self.seen.insert(v.clone()) {
            return None;
        }
        let from = cur
            .and_then(|c| c.v.iter().zip(&v).position(|(a, b)| a != b))
            .map_or(0, |i| i / p.k());
        let e = p.evaluate_from(&v, cur, from);
        self.used += 1;
        if self.best.as_ref().is_none_or(|b| e.energy < b.0.energy) {
            self.best = Some((e.clone(), pattern.clone()));
        }
        Some(e)
    }

    /// Reports the last evaluation with the search's current energy.
    fn report(&mut self, current: f64) {
        let best = self.best.as_ref().map_or(current, |b| b.0.energy);
        (self.limits.on_evaluation)(current, best);
    }

    fn stop(&self) -> bool {
        self.used >= self.limits.evaluations
            || self
                .limits
                .target
                .is_some_and(|t| self.best.as_ref().is_some_and(|b| b.0.energy <= t))
    }

    fn into_best(self) -> CoarseResult {
        let (best, pattern) = self.best.expect("the phase evaluates at least one matrix");
        CoarseResult { best, pattern }
    }
}
