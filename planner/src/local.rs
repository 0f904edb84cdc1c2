//! The local planner (Vass, Payandeh and Lantos 2000, section 4): simulated annealing
//! over the relative-velocity matrix V between two subgoals.
//!
//! * `V` has `n` intervals x `k` contacts; every entry is an index into
//!   [`LocalOptions::values`], a set of [`RelativeMotion::quantized`] values (default the
//!   paper's `{0, +-vx, +-vy, +-wx, +-wy}`).
//! * One interval is simulated by [`Mechanics::evaluate_interval`] (contact equations on
//!   the object surface, object pose interpolated on SE(3), fingertip centres, finger and
//!   arm IK, collisions, the contact-force LP at the end pose). The end state of interval
//!   `j` is the start of interval `j + 1`, so a change in column `j` re-simulates from
//!   `j` only: [`SegmentProblem`] keeps the per-interval states of the current matrix
//!   and a memo of already simulated prefixes.
//! * The paper's arm + hand modification: in every interval exactly one finger slides
//!   (structural: the move set keeps exactly one sliding entry per column); its
//!   orientation is ignored (3-DOF fingers only place the fingertip centre); its force is
//!   restricted by the LP to `f_n (n + mu d)` (friction boundary along the sliding
//!   direction `d`) and, after the LP, the joint torques `J^T f` of every finger must stay
//!   within [`LocalOptions::tau_max_nm`].
//! * Energy (see [`Weights`]): `Kc sum c_j + Ke sum e_j + Kw sum w_j + Kf sum |f_ij| +
//!   Kv (velocity changes) + Kg sum_i |p_i(end) - p_i(ref)|`.
//! * Optimisers: [`Algorithm::Accelerated`] (a coarse phase over block matrices,
//!   [`crate::block_space`], then stochastic descent at T = 0 mixed with SA heating
//!   cycles and a memory of local minima with the 90%-equal test),
//!   [`Algorithm::Plain`] (Metropolis with geometric cooling) and [`Algorithm::Greedy`]
//!   (first-improvement descent), all over the same energy and move set, reproducible
//!   from a seed (ChaCha8), restarts in parallel on `threads` cores.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_model::Pose;
use serde::{Deserialize, Serialize};

use crate::block_space;
use crate::contact::{RelativeMotion, Vec3};
use crate::forces::{self, ForceOutcome, Friction, Solver};

/// Largest accepted equilibrium residual of an LP solution, N / N m.
pub const EQUILIBRIUM_TOL: f64 = 1e-6;
use crate::scene::interval::{
    GraspState, IntervalOptions, IntervalResult, Mechanics, PalmMotion, interpolate_pose,
};

/// Weights of the energy terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    /// Per interval with a collision (paper `Kc`).
    pub k_c: f64,
    /// Per interval without equilibrium (paper `Ke`).
    pub k_e: f64,
    /// Per interval outside the workspace (finger/arm IK failed, contact stopped at a
    /// sharp edge, joint torque over the limit).
    pub k_w: f64,
    /// Per newton of `sum |f_ij|` (paper `Kf`).
    pub k_f: f64,
    /// Per velocity change `V[j][i] != V[j-1][i]` (the paper's penalty on changes).
    pub k_v: f64,
    /// Per metre of distance of the final contact points from the reference grasp.
    pub k_g: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            k_c: 100.0,
            k_e: 100.0,
            k_w: 100.0,
            k_f: 1.0,
            k_v: 0.05,
            k_g: 100.0,
        }
    }
}

/// Which optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algorithm {
    /// Accelerated SA: freeze (T = 0 descent) / heat cycles with a memory of minima.
    Accelerated,
    /// Plain SA with geometric cooling.
    Plain,
    /// Greedy first-improvement descent.
    Greedy,
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Algorithm::Accelerated => "accelerated-sa",
            Algorithm::Plain => "plain-sa",
            Algorithm::Greedy => "greedy",
        })
    }
}

/// Parameters of the accelerated SA.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AsaParams {
    /// Temperature of a heating period (energy units).
    pub t_heat: f64,
    /// Evaluations per heating period.
    pub heat_len: usize,
    /// Rejected moves in a row that make a freeze phase stop at a local minimum (0: the
    /// neighbourhood size, i.e. a true local minimum of the one-move neighbourhood, since
    /// the freeze phase tries the moves in a random permutation).
    pub patience: usize,
    /// Fraction of equal elements that makes V "close" to a remembered minimum (0.9).
    pub similarity: f64,
    /// After a local minimum worse than the best so far, heat from the best.
    pub reheat_from_best: bool,
    /// Freeze phase order: a cyclic sweep over the moves in interval order, from a random
    /// position after every heating (true), or a random permutation (false).
    pub sweep: bool,
    /// Freeze phase: after an improving move that set entry `(j, i)` to value `x`, first
    /// try `x` at `(j + 1, i)` and `(j - 1, i)` (propagates a good motion along the
    /// finger's row and removes the velocity changes it created).
    pub follow: bool,
    /// Freeze phase with don't-look bits (`Some(r)`): a rejected move is not tried again
    /// until an accepted change within `r` intervals of its interval; the phase ends at a
    /// local minimum when every move is marked (instead of after `patience` rejections).
    pub dont_look: Option<usize>,
    /// Coarse phase before the first freeze phase of a run from the neutral matrix:
    /// a descent over block matrices ([`crate::block_space::coarse_descent`]; needs the
    /// one-sliding rule and `k >= 2`, otherwise skipped).
    pub coarse: bool,
}

impl Default for AsaParams {
    fn default() -> Self {
        Self {
            t_heat: 0.2,
            heat_len: 5,
            patience: 0,
            similarity: 0.9,
            reheat_from_best: true,
            sweep: false,
            follow: true,
            dont_look: Some(0),
            coarse: true,
        }
    }
}

/// Parameters of the plain SA.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SaParams {
    /// Initial temperature.
    pub t0: f64,
    /// Final temperature (reached at the end of the budget, geometric schedule).
    pub t_end: f64,
}

impl Default for SaParams {
    fn default() -> Self {
        Self {
            t0: 0.2,
            t_end: 0.001,
        }
    }
}

/// Local planner options.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalOptions {
    /// Intervals per segment (`n`).
    pub intervals: usize,
    /// Duration of one segment, s (`t_s`; an interval lasts `t_s / n`).
    pub segment_duration_s: f64,
    /// `v_max` of the quantized set, m/s.
    pub v_max_m_s: f64,
    /// `w_max` of the quantized set, rad/s.
    pub w_max_rad_s: f64,
    /// Value set: indices of [`RelativeMotion::quantized`] (0 = no motion).
    pub values: Vec<usize>,
    /// Exactly one sliding finger per interval (the paper's modification).
    pub one_sliding: bool,
    /// Energy weights.
    pub weights: Weights,
    /// Sample times per interval for IK and collisions.
    pub samples: usize,
    /// RK4 steps per interval.
    pub rk4_steps: usize,
    /// Palm motion during the segment.
    pub palm: PalmMotion,
    /// Joint torque limit of the finger joints, N m (`|J^T f|_inf`).
    pub tau_max_nm: f64,
    /// Optimiser.
    pub algorithm: Algorithm,
    /// Energy evaluations per restart.
    pub budget: usize,
    /// While no admissible matrix is found, a restart continues past `budget` up to this
    /// many evaluations (0: stop at `budget`).
    pub max_budget: usize,
    /// Stop a restart after this many evaluations without improvement of its best, once
    /// its best is admissible (0: never).
    pub stall: usize,
    /// Independent restarts.
    pub restarts: usize,
    /// If no restart found an admissible matrix, up to this many further restarts (from
    /// random matrices, in batches of `threads`) are run.
    pub retry_restarts: usize,
    /// Worker threads for the restarts (results do not depend on it).
    pub threads: usize,
    /// Seed.
    pub seed: u64,
    /// Accelerated SA parameters.
    pub asa: AsaParams,
    /// Plain SA parameters.
    pub sa: SaParams,
    /// Entries of the prefix memo before it is cleared.
    pub memo_cap: usize,
}

impl Default for LocalOptions {
    fn default() -> Self {
        Self {
            intervals: 10,
            segment_duration_s: 2.0,
            v_max_m_s: 0.005,
            w_max_rad_s: 0.2,
            values: (0..9).collect(),
            one_sliding: true,
            weights: Weights::default(),
            samples: 1,
            rk4_steps: 2,
            palm: PalmMotion::FollowObject,
            tau_max_nm: 0.5,
            algorithm: Algorithm::Accelerated,
            budget: 400,
            max_budget: 3000,
            stall: 120,
            restarts: 1,
            retry_restarts: 6,
            threads: 1,
            seed: 1,
            asa: AsaParams::default(),
            sa: SaParams::default(),
            memo_cap: 100_000,
        }
    }
}

/// Why the local planner cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocalError {
    /// Bad options.
    #[error("invalid local planner options: {0}")]
    BadOptions(String),
}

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

/// One segment between two subgoals: the problem the optimisers work on.
pub struct SegmentProblem<'a> {
    mech: &'a Mechanics<'a>,
    start: GraspState,
    /// Object end pose of every interval, world.
    ends: Vec<Pose>,
    /// Reference contact points (object frame) for the grasp term.
    reference: Vec<Vec3>,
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

/// Finger joint torques `J^T f` (palm frame) are within `tau_max` for all contacts.
fn torques_ok(mech: &Mechanics, r: &IntervalResult, tau_max: f64) -> bool {
    let Ok(ForceOutcome::Optimal(sol)) = &r.forces else {
        return true;
    };
    let end = &r.end;
    for (i, c) in end.contacts.iter().enumerate() {
        let f_world = end.object_world.rot * sol.f_n[i];
        let f_palm = end.palm_world.rot.transpose() * f_world;
        let q = end.finger_q_rad[i];
        let Some(j) = mech.scene.hand.jacobian_palm(c.finger, &q) else {
            continue;
        };
        let tau = j.transpose() * f_palm;
        if tau.iter().any(|t| t.abs() > tau_max) {
            return false;
        }
    }
    true
}

impl<'a> SegmentProblem<'a> {
    /// A segment from `start` to the object pose `goal_world`; `reference` are the
    /// contact points (object frame) the grasp term pulls the final contacts to.
    pub fn new(
        mech: &'a Mechanics<'a>,
        start: GraspState,
        goal_world: &Pose,
        reference: Vec<Vec3>,
        opts: &LocalOptions,
    ) -> Result<Self, LocalError> {
        let n = opts.intervals;
        if n == 0 || opts.segment_duration_s <= 0.0 || opts.values.is_empty() {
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
        let mut ends = (1..=n)
            .map(|j| interpolate_pose(&start.object_world, goal_world, j as f64 / n as f64))
            .collect::<Vec<_>>();
        *ends.last_mut().expect("n > 0") = *goal_world;
        let iopts = IntervalOptions {
            duration_s: opts.segment_duration_s / n as f64,
            rk4_steps: opts.rk4_steps.max(1),
            samples: opts.samples.max(1),
            friction: Friction::Inscribed(8),
            solver: Solver::Simplex,
            palm: opts.palm,
            external_wrench: [0.0; 6],
        };
        Ok(Self {
            mech,
            start,
            ends,
            reference,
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
        self.ends.len()
    }

    /// Number of contacts.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The value set as relative motions.
    pub fn motions(&self) -> &[RelativeMotion] {
        &self.motions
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

    /// The sliding contact of interval `j` (the first, if several).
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
            .evaluate_interval(start, &motions, &self.ends[j], &self.iopts);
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
        let torque = torques_ok(self.mech, &r, self.opts.tau_max_nm);
        let cost = IntervalCost {
            collision: !r.collisions.is_empty(),
            no_equilibrium: !eq,
            workspace: !r.workspace.is_empty() || !r.edge_events.is_empty() || !torque,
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
            .zip(&self.reference)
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
        block_space::coarse_descent(
            p,
            rng,
            block_space::CoarseLimits {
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

/// Plans one segment: `opts.restarts` independent runs of `opts.algorithm` (restart 0
/// from the neutral matrix, the others from random matrices), in parallel on
/// `opts.threads` threads (each worker builds its own [`Mechanics`] of the scene); if none
/// is admissible, up to `opts.retry_restarts` more. Restart `r` uses the ChaCha8 stream
/// `r` of `opts.seed`, so the result does not depend on the thread count.
pub fn plan_segment(
    mech: &Mechanics,
    start: &GraspState,
    goal_world: &Pose,
    reference: &[Vec3],
    opts: &LocalOptions,
) -> Result<SegmentResult, LocalError> {
    let t0 = Instant::now();
    let restarts = opts.restarts.max(1);
    let threads = opts.threads.clamp(1, restarts);
    // Validate once.
    SegmentProblem::new(mech, start.clone(), goal_world, reference.to_vec(), opts)?;
    let one = |r: usize, m: &Mechanics| -> RunResult {
        let mut p = SegmentProblem::new(m, start.clone(), goal_world, reference.to_vec(), opts)
            .expect("validated");
        let mut rng = restart_rng(opts.seed, r);
        let init = (r > 0).then(|| p.random(&mut rng));
        let mut res = run(
            &mut p,
            opts.algorithm,
            init,
            &mut rng,
            opts.budget,
            opts.max_budget,
            None,
        );
        res.restart = r;
        res
    };
    let batch = |from: usize, to: usize| -> Vec<RunResult> {
        if threads == 1 || to - from == 1 {
            (from..to).map(|r| one(r, mech)).collect()
        } else {
            let scene = mech.scene;
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..threads)
                    .map(|w| {
                        let one = &one;
                        s.spawn(move || {
                            let m = Mechanics::new(scene);
                            (from + w..to)
                                .step_by(threads)
                                .map(|r| one(r, &m))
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
    };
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
