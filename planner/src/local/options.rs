//! The local planner's options: the value set of V, the energy weights, the optimiser
//! and its parameters, budgets, restarts and the seed.

use serde::{Deserialize, Serialize};

use crate::mechanics::finger_load::FingerLoad;
use crate::mechanics::forces::{Friction, Solver};
use crate::mechanics::interval::{IntervalOptions, PalmMotion};
use crate::scene::Scene;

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

/// Which optimiser: the user-facing selector of the [`super::planner::LocalPlanner`]s of
/// [`super::annealing`] (`Algorithm::planner`). Names: `accelerated-sa`, `plain-sa`,
/// `greedy` (also accepted: `asa`/`accelerated`, `sa`/`plain`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Algorithm {
    /// Accelerated SA: freeze (T = 0 descent) / heat cycles with a memory of minima.
    #[cfg_attr(
        feature = "clap",
        value(name = "accelerated-sa", alias = "asa", alias = "accelerated")
    )]
    Accelerated,
    /// Plain SA with geometric cooling.
    #[cfg_attr(
        feature = "clap",
        value(name = "plain-sa", alias = "sa", alias = "plain")
    )]
    Plain,
    /// Greedy first-improvement descent.
    #[cfg_attr(feature = "clap", value(name = "greedy"))]
    Greedy,
}

impl Algorithm {
    /// Every optimiser, in the order the command line lists them.
    pub const ALL: [Algorithm; 3] = [Algorithm::Accelerated, Algorithm::Plain, Algorithm::Greedy];

    /// The name (`accelerated-sa`, `plain-sa`, `greedy`).
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Accelerated => "accelerated-sa",
            Algorithm::Plain => "plain-sa",
            Algorithm::Greedy => "greedy",
        }
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no [`Algorithm`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown algorithm {0:?} (accelerated-sa, plain-sa, greedy)")]
pub struct UnknownAlgorithm(pub String);

impl std::str::FromStr for Algorithm {
    type Err = UnknownAlgorithm;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "accelerated-sa" | "asa" | "accelerated" => Ok(Algorithm::Accelerated),
            "plain-sa" | "sa" | "plain" => Ok(Algorithm::Plain),
            "greedy" => Ok(Algorithm::Greedy),
            _ => Err(UnknownAlgorithm(s.to_string())),
        }
    }
}

/// The algorithm named `s` (see [`Algorithm`]'s names), if any.
pub fn parse_algorithm(s: &str) -> Option<Algorithm> {
    s.parse().ok()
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
    /// a descent over block matrices ([`super::coarse::coarse_descent`]; needs the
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
    /// Duration of one segment, s (`t_s`; an interval lasts `t_s / n`; `None`: the
    /// scene's `[plan] segment_duration_s`, else [`DEFAULT_SEGMENT_DURATION_S`]).
    pub segment_duration_s: Option<f64>,
    /// `v_max` of the quantized set, m/s.
    pub v_max_m_s: f64,
    /// `w_max` of the quantized set, rad/s.
    pub w_max_rad_s: f64,
    /// Value set: indices of [`crate::mechanics::contact::RelativeMotion::quantized`] (0 = no motion).
    pub values: Vec<usize>,
    /// Exactly one sliding finger per interval (the paper's modification).
    pub one_sliding: bool,
    /// Energy weights.
    pub weights: Weights,
    /// Sample times per interval for IK and collisions while searching.
    pub samples: usize,
    /// Plan steps per interval: the chosen V is simulated once more with this many
    /// samples (when more than `samples`), and those are the plan's steps and the
    /// checks it must pass. The boards interpolate between steps ([`crate::playback`])
    /// while the realised joint paths are not those curves: four steps per interval cut
    /// the rolling contacts' slip between steps about fourfold (PLANNER.md, "Hand-arm
    /// realisation").
    pub plan_samples: usize,
    /// RK4 steps per interval.
    pub rk4_steps: usize,
    /// Palm motion during the segment (`None`: the scene's [`crate::scene::PalmMode`]).
    pub palm: Option<PalmMotion>,
    /// What the fingers can exert: joint torque and tendon limits in the force LP.
    pub finger_load: FingerLoad,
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
            segment_duration_s: None,
            v_max_m_s: 0.005,
            w_max_rad_s: 0.2,
            values: (0..9).collect(),
            one_sliding: true,
            weights: Weights::default(),
            samples: 1,
            plan_samples: 4,
            rk4_steps: 2,
            palm: None,
            finger_load: FingerLoad::default(),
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

/// Duration of a segment when neither the options nor the scene give one, s.
pub const DEFAULT_SEGMENT_DURATION_S: f64 = 2.0;

impl LocalOptions {
    /// The duration of each segment of `scene`, s: these options', else the scene's,
    /// else [`DEFAULT_SEGMENT_DURATION_S`].
    pub fn segment_duration_s(&self, scene: &Scene) -> f64 {
        self.segment_duration_s
            .or(scene.segment_duration_s)
            .unwrap_or(DEFAULT_SEGMENT_DURATION_S)
    }

    /// The mechanics options of one interval of a segment planned in `scene`: its
    /// duration, `samples` sample times, the conservative inscribed 8-sided friction
    /// pyramid with the simplex, the palm motion (these options' or the scene's) and
    /// the finger load limits.
    pub fn interval_options(&self, scene: &Scene) -> IntervalOptions {
        IntervalOptions {
            duration_s: self.segment_duration_s(scene) / self.intervals.max(1) as f64,
            rk4_steps: self.rk4_steps.max(1),
            samples: self.samples.max(1),
            friction: Friction::Inscribed(8),
            solver: Solver::Simplex,
            palm: self.palm.unwrap_or_else(|| scene.palm_mode.into()),
            external_wrench: [0.0; 6],
            finger_load: Some(self.finger_load),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_with_their_aliases() {
        for a in Algorithm::ALL {
            assert_eq!(a.to_string().parse::<Algorithm>(), Ok(a));
            assert_eq!(parse_algorithm(a.name()), Some(a));
        }
        for (alias, a) in [
            ("asa", Algorithm::Accelerated),
            ("accelerated", Algorithm::Accelerated),
            ("sa", Algorithm::Plain),
            ("plain", Algorithm::Plain),
        ] {
            assert_eq!(parse_algorithm(alias), Some(a));
        }
        assert_eq!(
            "annealing".parse::<Algorithm>().unwrap_err().to_string(),
            "unknown algorithm \"annealing\" (accelerated-sa, plain-sa, greedy)"
        );
    }

    #[cfg(feature = "clap")]
    #[test]
    fn clap_values_are_the_names() {
        use clap::ValueEnum;
        for a in Algorithm::ALL {
            let v = a.to_possible_value().expect("no skipped variant");
            assert_eq!(v.get_name(), a.name());
            assert_eq!(Algorithm::from_str(a.name(), false), Ok(a));
        }
        assert_eq!(
            Algorithm::from_str("asa", false),
            Ok(Algorithm::Accelerated)
        );
        assert_eq!(Algorithm::from_str("sa", false), Ok(Algorithm::Plain));
    }
}
