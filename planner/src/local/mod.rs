//! The local planner (Vass, Payandeh and Lantos 2000, section 4): an optimiser over the
//! relative-velocity matrix V between two subgoals.
//!
//! - [`options`]: the value set of V, the energy weights, the optimiser selector
//!   [`Algorithm`] and its parameters, budgets, restarts, the seed;
//! - [`problem`]: one segment as the optimisers see it ([`SegmentProblem`]): V, its
//!   moves, and the energy E(V) of its simulation;
//! - [`planner`]: the interface [`LocalPlanner`] (OMPL-like: one run on a problem within
//!   limits) and the search loop the optimisers share;
//! - [`coarse`]: the accelerated SA's coarse phase over block matrices;
//! - [`annealing`]: the optimisers [`AcceleratedSa`], [`PlainSa`], [`Greedy`];
//! - [`segment`]: a segment planned by restarts of one optimiser, in parallel.
//!
//! The problem:
//!
//! * `V` has `n` intervals x `k` contacts; every entry is an index into
//!   [`LocalOptions::values`], a set of
//!   [`RelativeMotion::quantized`](crate::mechanics::contact::RelativeMotion::quantized)
//!   values (default the paper's `{0, +-vx, +-vy, +-wx, +-wy}`).
//! * One interval is simulated by
//!   [`Mechanics::evaluate_interval`](crate::mechanics::interval::Mechanics::evaluate_interval)
//!   (contact equations on the object surface, object pose interpolated on SE(3),
//!   fingertip centres, finger and arm IK, collisions, the contact-force LP at the end
//!   pose). The end state of interval `j` is the start of interval `j + 1`, so a change
//!   in column `j` re-simulates from `j` only: [`SegmentProblem`] keeps the per-interval
//!   states of the current matrix and a memo of already simulated prefixes.
//! * The paper's arm + hand modification: in every interval exactly one finger slides
//!   (structural: the move set keeps exactly one sliding entry per column); its
//!   orientation is ignored (3-DOF fingers only place the fingertip centre); its force is
//!   restricted by the LP to `f_n (n + mu d)` (friction boundary along the sliding
//!   direction `d`), and the LP keeps the joint torques `J^T f` and the tendon tensions
//!   of every finger (or only the sliding one) within their limits
//!   ([`LocalOptions::finger_load`], [`crate::mechanics::finger_load`]).
//! * Energy (see [`Weights`]): `Kc sum c_j + Ke sum e_j + Kw sum w_j + Kf sum |f_ij| +
//!   Kv (velocity changes) + Kg sum_i |p_i(end) - p_i(ref)|`.
//! * The optimisers work on the same energy and move set, reproducible from a seed
//!   (ChaCha8), restarts in parallel on `threads` cores.

pub mod annealing;
pub mod coarse;
pub mod options;
pub mod planner;
pub mod problem;
pub mod segment;

pub use annealing::{
    AcceleratedSa, AsaController, DontLook, Greedy, MinimaMemory, PlainSa, PlainSaFromCoarse,
    Reheat,
};
pub use options::{
    Algorithm, AsaParams, DEFAULT_SEGMENT_DURATION_S, LocalError, LocalOptions, SaParams,
    UnknownAlgorithm, Weights, parse_algorithm,
};
pub use planner::{LocalPlanner, RunLimits, RunResult, Strategy, restart_rng};
pub use problem::{
    EQUILIBRIUM_TOL, Evaluated, IntervalCost, IntervalEval, SegmentProblem, energy_from_parts,
    velocity_changes,
};
pub use segment::{SegmentResult, plan_segment};
