//! One segment between two subgoals as the optimisers see it: the relative-velocity
//! matrix V (`n` intervals x `k` contacts, entries index the value set), its moves, and
//! the energy E(V) of its simulation, evaluated incrementally from the first changed
//! interval.

use std::collections::HashMap;
use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::options::{LocalError, LocalOptions, Weights};
use crate::geometry::pose::interpolate_pose;
use crate::geometry::{Pose, Vec3};
use crate::mechanics::contact::RelativeMotion;
use crate::mechanics::forces::{self, ForceOutcome};
use crate::mechanics::interval::{GraspState, IntervalOptions, IntervalResult, Mechanics};

/// Largest accepted equilibrium residual of an LP solution, N / N m.
pub const EQUILIBRIUM_TOL: f64 = 1e-6;

/// Outcome flags and force sum of one interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct IntervalCost {
    /// `c_j`: some sample collides.
    pub collision: bool,
    /// `e_j`: no equilibrium (LP infeasible or rejected).
    pub no_equilibrium: bool,
    /// `w_j`: workspace violated (IK, sharp edge, joint torque).
    pub workspace: bool,
    /// `sum_i |f_ij|`, N (0 without equilibrium).
    pub force_sum_n: f64,
}

impl IntervalCost {
    /// All constraints satisfied.
    pub fn admissible(&self) -> bool {
        !self.collision && !self.no_equilibrium && !self.workspace
    }
}

/// The energy from its parts (the definition; [`SegmentProblem`] uses it).
/// `changes` = number of velocity changes, `grasp_dist_m` = sum of distances of the final
/// contacts from the reference grasp.
pub fn energy_from_parts(
    w: &Weights,
    costs: &[IntervalCost],
    changes: usize,
    grasp_dist_m: f64,
) -> f64 {
    let mut e = 0.0;
    for c in costs {
        e += w.k_c * c.collision as u8 as f64
            + w.k_e * c.no_equilibrium as u8 as f64
            + w.k_w * c.workspace as u8 as f64
            + w.k_f * c.force_sum_n;
    }
    e + w.k_v * changes as f64 + w.k_g * grasp_dist_m
}

/// Velocity changes of `V` (row-major by interval, `k` entries per interval).
pub fn velocity_changes(v: &[u8], k: usize) -> usize {
    (k..v.len()).filter(|&x| v[x] != v[x - k]).count()
}

/// A simulated interval.
#[derive(Debug, Clone)]
pub struct IntervalEval {
    /// Cost flags.
    pub cost: IntervalCost,
    /// The mechanics result.
    pub result: Arc<IntervalResult>,
}

/// One segment between two subgoals: the problem the optimisers work on.
pub struct SegmentProblem<'a> {
    mech: &'a Mechanics<'a>,
    start: GraspState,
    /// Object end pose of every interval, world.
    ends_world: Vec<Pose>,
    /// Reference contact points (object frame) for the grasp term.
    reference_object: Vec<Vec3>,
    opts: LocalOptions,
    iopts: IntervalOptions,
    motions: Vec<RelativeMotion>,
    sliding_value: Vec<bool>,
    /// First non-sliding value (0 if in the set).
    rest_value: u8,
    k: usize,
    memo: HashMap<Vec<u8>, IntervalEval>,
    /// Energy evaluations so far.
    pub evaluations: usize,
    /// Intervals simulated so far (memo misses).
    pub simulated: usize,
}

/// A matrix with its simulation.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// `V`, row-major by interval.
    pub v: Vec<u8>,
    /// Per interval.
    pub intervals: Vec<IntervalEval>,
    /// Energy.
    pub energy: f64,
}

impl Evaluated {
    /// All intervals admissible.
    pub fn admissible(&self) -> bool {
        self.intervals.iter().all(|i| i.cost.admissible())
    }
}

impl<'a> SegmentProblem<'a> {
    /// A segment from `start` to the object pose `goal_world`; `reference_object` are
    /// the contact points (object frame) the grasp term pulls the final contacts to.
    pub fn new(
        mech: &'a Mechanics<'a>,
        start: GraspState,
        goal_world: &Pose,
        reference_object: Vec<Vec3>,
        opts: &LocalOptions,
    ) -> Result<Self, LocalError> {
        let n = opts.intervals;
        if n == 0 || opts.segment_duration_s(mech.scene) <= 0.0 || opts.values.is_empty() {
            return Err(LocalError::BadOptions(
                "intervals, duration and value set must be non-empty/positive".into(),
            ));
        }
        if opts.values.len() > 255 {
            return Err(LocalError::BadOptions("at most 255 values".into()));
        }
        let motions: Vec<RelativeMotion> = opts
            .values
            .iter()
            .map(|&i| {
                RelativeMotion::quantized(i, opts.v_max_m_s, opts.w_max_rad_s)
                    .ok_or_else(|| LocalError::BadOptions(format!("no quantized value {i}")))
            })
            .collect::<Result<_, _>>()?;
        let sliding_value: Vec<bool> = motions.iter().map(|m| m.is_sliding()).collect();
        let k = start.contacts.len();
        if k == 0 {
            return Err(LocalError::BadOptions("no contacts".into()));
        }
        let rest_value = motions
            .iter()
            .position(|m| matches!(m, RelativeMotion::None))
            .or_else(|| sliding_value.iter().position(|s| !s));
        if opts.one_sliding && (rest_value.is_none() || !sliding_value.iter().any(|&s| s)) {
            return Err(LocalError::BadOptions(
                "one_sliding needs sliding and non-sliding values in the set".into(),
            ));
        }
        let mut ends_world = (1..=n)
            .map(|j| interpolate_pose(&start.object_world, goal_world, j as f64 / n as f64))
            .collect::<Vec<_>>();
        *ends_world.last_mut().expect("n > 0") = *goal_world;
        let iopts = opts.interval_options(mech.scene);
        Ok(Self {
            mech,
            start,
            ends_world,
            reference_object,
            opts: opts.clone(),
            iopts,
            motions,
            sliding_value,
            rest_value: rest_value.unwrap_or(0) as u8,
            k,
            memo: HashMap::new(),
            evaluations: 0,
            simulated: 0,
        })
    }

    /// Number of intervals.
    pub fn n(&self) -> usize {
        self.ends_world.len()
    }

    /// Number of contacts.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The value set as relative motions.
    pub fn motions(&self) -> &[RelativeMotion] {
        &self.motions
    }

    /// The mechanics options of its intervals.
    pub fn interval_options(&self) -> &IntervalOptions {
        &self.iopts
    }

    /// The options.
    pub fn options(&self) -> &LocalOptions {
        &self.opts
    }

    /// The start state.
    pub fn start(&self) -> &GraspState {
        &self.start
    }

    /// True if value index `x` is a sliding motion.
    pub fn is_sliding_value(&self, x: u8) -> bool {
        self.sliding_value[x as usize]
    }

    /// The values of the set that slide, ascending.
    pub fn sliding_values(&self) -> Vec<u8> {
        (0..self.motions.len() as u8)
            .filter(|&x| self.is_sliding_value(x))
            .collect()
    }

    /// The values of the set that do not slide (rest and rolling), ascending.
    pub fn non_sliding_values(&self) -> Vec<u8> {
        (0..self.motions.len() as u8)
            .filter(|&x| !self.is_sliding_value(x))
            .collect()
    }

    /// The value of a resting finger: no motion if the set has it, else the first
    /// non-sliding value.
    pub fn rest_value(&self) -> u8 {
        self.rest_value
    }

    /// Contact `i`'s relative motion in interval `j` of `v`.
    pub fn motion(&self, v: &[u8], j: usize, i: usize) -> RelativeMotion {
        self.motions[v[j * self.k + i] as usize]
    }

    /// The sliding contact of interval `j` of `v` (the first, if several).
    pub fn sliding_contact(&self, v: &[u8], j: usize) -> Option<usize> {
        (0..self.k).find(|&i| self.is_sliding_value(v[j * self.k + i]))
    }

    /// The neutral initial matrix: nothing moves except one sliding finger per interval,
    /// rotating through the fingers, each finger sliding back and forth.
    pub fn initial(&self) -> Vec<u8> {
        let mut v = vec![self.rest_value; self.n() * self.k];
        if self.opts.one_sliding {
            let slides: Vec<u8> = (0..self.motions.len() as u8)
                .filter(|&x| self.is_sliding_value(x))
                .collect();
            for j in 0..self.n() {
                let i = j % self.k;
                let visit = j / self.k;
                v[j * self.k + i] = slides[visit % slides.len().min(2)];
            }
        }
        v
    }

    /// A random matrix respecting the sliding rule.
    pub fn random(&self, rng: &mut impl Rng) -> Vec<u8> {
        let m = self.motions.len() as u8;
        let fixed: Vec<u8> = (0..m).filter(|&x| !self.is_sliding_value(x)).collect();
        let slides: Vec<u8> = (0..m).filter(|&x| self.is_sliding_value(x)).collect();
        let mut v = vec![0u8; self.n() * self.k];
        for j in 0..self.n() {
            let s = rng.random_range(0..self.k);
            for i in 0..self.k {
                v[j * self.k + i] = if !self.opts.one_sliding {
                    rng.random_range(0..m)
                } else if i == s {
                    slides[rng.random_range(0..slides.len())]
                } else {
                    fixed[rng.random_range(0..fixed.len())]
                };
            }
        }
        v
    }

    /// Number of moves in the neighbourhood (`n k (m - 1)`).
    pub fn neighbourhood(&self) -> usize {
        self.n() * self.k * (self.motions.len() - 1)
    }

    /// Applies move `mv` (0..neighbourhood) to `v`: entry (j, i) takes the `d`-th other
    /// value; with the sliding rule a deterministic repair keeps one sliding finger (the
    /// previous slider rests if another finger starts sliding; if the slider stops, the
    /// next finger takes over its sliding value). Returns the first changed interval.
    pub fn apply_move(&self, v: &mut [u8], mv: usize) -> usize {
        let m = self.motions.len();
        let per = m - 1;
        let cell = mv / per;
        let d = mv % per;
        let j = cell / self.k;
        let i = cell % self.k;
        let old = v[cell];
        let new = ((old as usize + 1 + d) % m) as u8;
        v[cell] = new;
        if self.opts.one_sliding {
            let was = self.is_sliding_value(old);
            let now = self.is_sliding_value(new);
            if now && !was {
                for i2 in 0..self.k {
                    if i2 != i && self.is_sliding_value(v[j * self.k + i2]) {
                        v[j * self.k + i2] = self.rest_value;
                    }
                }
            } else if was && !now {
                let i2 = (i + 1) % self.k;
                if i2 != i {
                    v[j * self.k + i2] = old;
                } else {
                    v[cell] = old;
                }
            }
        }
        j
    }

    /// The move that sets entry `cell` of `v` to value `x` (`None` if it already is).
    pub fn move_setting(&self, v: &[u8], cell: usize, x: u8) -> Option<usize> {
        let m = self.motions.len();
        let old = v[cell] as usize;
        (old != x as usize).then(|| cell * (m - 1) + (x as usize + m - old - 1) % m)
    }

    /// Follow-up moves of move `mv` that produced `v`: the value `mv` set at `(j, i)`,
    /// put at `(j + 1, i)` and then at `(j - 1, i)` (where it differs).
    pub fn follow_moves(&self, v: &[u8], mv: usize) -> Vec<usize> {
        let cell = mv / (self.motions.len() - 1);
        let (j, i) = (cell / self.k, cell % self.k);
        let x = v[cell];
        [j + 1, j.wrapping_sub(1)]
            .into_iter()
            .filter(|&jj| jj < self.n())
            .filter_map(|jj| self.move_setting(v, jj * self.k + i, x))
            .collect()
    }

    /// A random move index.
    pub fn random_move(&self, rng: &mut impl Rng) -> usize {
        rng.random_range(0..self.neighbourhood())
    }

    fn simulate(&mut self, start: &GraspState, v: &[u8], j: usize) -> IntervalEval {
        let key = v[..(j + 1) * self.k].to_vec();
        if let Some(e) = self.memo.get(&key) {
            return e.clone();
        }
        self.simulated += 1;
        let motions: Vec<RelativeMotion> = (0..self.k)
            .map(|i| self.motions[v[j * self.k + i] as usize])
            .collect();
        let r = self
            .mech
            .evaluate_interval(start, &motions, &self.ends_world[j], &self.iopts);
        // Equilibrium of the reported forces at the reported end contacts (a guard on
        // the LP result: a solution that does not balance the load counts as none).
        let eq = match &r.forces {
            Ok(ForceOutcome::Optimal(sol)) => {
                let load = self.mech.load_wrench(&r.end.object_world, &[0.0; 6]);
                self.mech
                    .force_contacts(&r.end.contacts, &[])
                    .map(|fc| forces::equilibrium_residual(&fc, &sol.f_n, &load) <= EQUILIBRIUM_TOL)
                    .unwrap_or(false)
            }
            _ => false,
        };
        let cost = IntervalCost {
            collision: !r.collisions.is_empty(),
            no_equilibrium: !eq,
            workspace: !r.workspace.is_empty() || !r.edge_events.is_empty(),
            force_sum_n: match &r.forces {
                Ok(ForceOutcome::Optimal(s)) => s.f_n.iter().map(|f| f.norm()).sum(),
                _ => 0.0,
            },
        };
        let e = IntervalEval {
            cost,
            result: Arc::new(r),
        };
        if self.memo.len() >= self.opts.memo_cap {
            self.memo.clear();
        }
        self.memo.insert(key, e.clone());
        e
    }

    fn energy_of(&self, v: &[u8], intervals: &[IntervalEval]) -> f64 {
        let costs: Vec<IntervalCost> = intervals.iter().map(|i| i.cost).collect();
        let end = &intervals.last().expect("n > 0").result.end;
        let dist: f64 = end
            .contacts
            .iter()
            .zip(&self.reference_object)
            .map(|(c, r)| (self.mech.kin.frame(&c.state).p - r).norm())
            .sum();
        energy_from_parts(
            &self.opts.weights,
            &costs,
            velocity_changes(v, self.k),
            dist,
        )
    }

    /// Full evaluation (simulates every interval, memo disabled for this call).
    pub fn evaluate_full(&mut self, v: &[u8]) -> Evaluated {
        let saved = std::mem::take(&mut self.memo);
        let r = self.evaluate_from(v, None, 0);
        self.memo = saved;
        r
    }

    /// `v` simulated afresh with `samples` sample times per interval (the plan's
    /// density, [`LocalOptions::plan_samples`]); the memo and the counters stay as they
    /// were.
    pub fn evaluate_resampled(&mut self, v: &[u8], samples: usize) -> Evaluated {
        let saved = (self.iopts, self.evaluations, self.simulated);
        self.iopts.samples = samples.max(1);
        let r = self.evaluate_full(v);
        (self.iopts, self.evaluations, self.simulated) = saved;
        r
    }

    /// Evaluation reusing the intervals before `from` of `prev` (which must hold the same
    /// entries there).
    pub fn evaluate_from(&mut self, v: &[u8], prev: Option<&Evaluated>, from: usize) -> Evaluated {
        self.evaluations += 1;
        let n = self.n();
        let mut intervals: Vec<IntervalEval> = Vec::with_capacity(n);
        if let Some(p) = prev {
            intervals.extend(p.intervals[..from.min(n)].iter().cloned());
        }
        for j in intervals.len()..n {
            let start = if j == 0 {
                self.start.clone()
            } else {
                intervals[j - 1].result.end.clone()
            };
            let e = self.simulate(&start, v, j);
            intervals.push(e);
        }
        let energy = self.energy_of(v, &intervals);
        Evaluated {
            v: v.to_vec(),
            intervals,
            energy,
        }
    }
}
