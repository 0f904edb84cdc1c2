//! N+1 tendon routing of one TUB-PC finger: 4 tendons drive 3 joints.
//!
//! Structure matrix `A` (3x4, metres): `A[j][t]` is the signed pulley radius of tendon `t`
//! at joint `j` (`+r` = pulling tendon `t` drives joint `j` in the positive direction,
//! 0 = tendon does not cross the joint). Statics: `tau = A f` (N m, tensions f >= 0 in N).
//! Kinematics (by virtual work): `x = A^T q`, where `x_t` (m) is the length of tendon `t`
//! **taken up** (pulled in) by its motor relative to `q = 0`. Motor angle:
//! `theta_motor_rad = gear_ratio * x / drum_radius_m`.

use nalgebra::{Matrix3, SMatrix, Vector3, Vector4};

/// Joints per finger.
pub const JOINTS: usize = 3;
/// Tendons per finger (N + 1).
pub const TENDONS: usize = 4;

/// 3x4 structure matrix type.
pub type Structure = SMatrix<f64, JOINTS, TENDONS>;

/// Tendon routing and drive parameters of one finger (all fingers identical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TendonParams {
    /// Structure matrix rows = joints, columns = tendons: signed pulley radii, metres.
    pub structure_m: [[f64; TENDONS]; JOINTS],
    /// Radius of the drum on each tendon motor's gearbox output, metres.
    pub drum_radius_m: [f64; TENDONS],
    /// Gear ratio of each tendon drive (motor angle / drum angle).
    pub gear_ratio: [f64; TENDONS],
    /// Minimum allowed tension (keeps tendons taut), N.
    pub t_min_n: f64,
    /// Maximum allowed tension, N.
    pub t_max_n: f64,
}

impl TendonParams {
    /// The classic N+1 routing used by default, from the pulley radii `r_m[j]` of joint j:
    ///
    /// ```text
    ///            t1    t2    t3    t4
    ///   j1  [   +r1   -r1   +r1   -r1 ]
    ///   j2  [   +r2   +r2   -r2    0  ]
    ///   j3  [   +r3   -r3    0     0  ]
    /// ```
    /// Rank 3 for any non-zero radii; null space spanned by `(1, 1, 2, 2)` (strictly positive).
    pub fn n_plus_1(r_m: [f64; JOINTS]) -> [[f64; TENDONS]; JOINTS] {
        let [r1, r2, r3] = r_m;
        [[r1, -r1, r1, -r1], [r2, r2, -r2, 0.0], [r3, -r3, 0.0, 0.0]]
    }
}

impl Default for TendonParams {
    /// Pulley radii 8/6/5 mm, drum radius 5 mm, gear ratio 64, tensions in
    /// [`TENDON_TENSION_RANGE_N`] ([2, 100] N).
    fn default() -> Self {
        let (t_min_n, t_max_n) = crate::limits::TENDON_TENSION_RANGE_N;
        Self {
            structure_m: Self::n_plus_1([0.008, 0.006, 0.005]),
            drum_radius_m: [0.005; TENDONS],
            gear_ratio: [64.0; TENDONS],
            t_min_n,
            t_max_n,
        }
    }
}

/// Why a routing is rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TendonError {
    /// A parameter is NaN/inf, a drum radius or gear ratio is zero, or `t_min_n > t_max_n`.
    InvalidParams,
    /// `A` has rank < 3: some joint motion cannot be controlled.
    RankDeficient,
    /// The null vector of `A` has a component of either sign or a zero component:
    /// not all tensions can be raised together by pretension.
    NoPositiveNullVector,
}

impl core::fmt::Display for TendonError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TendonError::InvalidParams => write!(f, "invalid tendon parameters"),
            TendonError::RankDeficient => write!(f, "structure matrix has rank < 3"),
            TendonError::NoPositiveNullVector => {
                write!(
                    f,
                    "structure matrix null space has no strictly positive vector"
                )
            }
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for TendonError {}

/// Why a torque cannot be produced with tensions in `[t_min_n, t_max_n]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TensionError {
    /// Torque vector contains NaN/inf.
    NonFinite,
    /// The lower bound of tendon `lower_tendon` needs `alpha >= alpha_min_n` but the upper
    /// bound of tendon `upper_tendon` needs `alpha <= alpha_max_n < alpha_min_n`.
    Infeasible {
        /// Tendon (0-based) whose lower bound sets the minimal pretension.
        lower_tendon: usize,
        /// Tendon (0-based) whose upper bound is then violated.
        upper_tendon: usize,
        /// Smallest alpha meeting all lower bounds, N.
        alpha_min_n: f64,
        /// Largest alpha meeting all upper bounds, N.
        alpha_max_n: f64,
    },
}

impl core::fmt::Display for TensionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TensionError::NonFinite => write!(f, "non-finite joint torque"),
            TensionError::Infeasible {
                lower_tendon,
                upper_tendon,
                alpha_min_n,
                alpha_max_n,
            } => write!(
                f,
                "infeasible tensions: lower bound of tendon {lower_tendon} needs alpha >= {alpha_min_n:.6} N, upper bound of tendon {upper_tendon} needs alpha <= {alpha_max_n:.6} N"
            ),
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for TensionError {}

/// Tensions distributed by [`Tendons::tensions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensionSolution {
    /// Tendon tensions, N, all in `[t_min_n, t_max_n]`.
    pub f_n: [f64; TENDONS],
    /// Pretension along the unit null vector, N (`f = f_p + alpha n`).
    pub alpha_n: f64,
}

/// Joint angles recovered from tendon excursions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointsFromTendons {
    /// Least-squares joint angles `q = (A A^T)^-1 A x`, rad.
    pub q_rad: [f64; JOINTS],
    /// Inconsistent part of the excursions, `n . x` (m, along the unit null vector n):
    /// 0 for consistent input; otherwise the common-mode tendon stretch (< 0) or slack.
    pub stretch_m: f64,
}

/// A validated routing with its precomputed pseudo-inverse and null vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tendons {
    params: TendonParams,
    a: Structure,
    /// Right pseudo-inverse `A^+ = A^T (A A^T)^-1` (4x3).
    pinv: SMatrix<f64, TENDONS, JOINTS>,
    /// `(A A^T)^-1 A` (3x4): left inverse of `A^T`.
    left_inv: SMatrix<f64, JOINTS, TENDONS>,
    null: Vector4<f64>,
}

impl Tendons {
    /// Validates the routing (rank 3, strictly positive null vector) and precomputes.
    pub fn new(params: &TendonParams) -> Result<Self, TendonError> {
        let finite = params
            .structure_m
            .iter()
            .flatten()
            .chain(params.drum_radius_m.iter())
            .chain(params.gear_ratio.iter())
            .chain([params.t_min_n, params.t_max_n].iter())
            .all(|v| v.is_finite());
        if !finite
            || params.drum_radius_m.iter().any(|r| *r <= 0.0)
            || params.gear_ratio.contains(&0.0)
            || params.t_min_n > params.t_max_n
        {
            return Err(TendonError::InvalidParams);
        }
        let a = Structure::from_fn(|j, t| params.structure_m[j][t]);
        // Null vector by signed 3x3 minors (generalised cross product).
        let mut null = Vector4::zeros();
        for t in 0..TENDONS {
            let cols: [usize; 3] = match t {
                0 => [1, 2, 3],
                1 => [0, 2, 3],
                2 => [0, 1, 3],
                _ => [0, 1, 2],
            };
            let m = Matrix3::from_fn(|r, c| a[(r, cols[c])]);
            let sign = if t % 2 == 0 { 1.0 } else { -1.0 };
            null[t] = sign * m.determinant();
        }
        let scale = a.amax().max(f64::MIN_POSITIVE);
        let norm = null.norm();
        if norm <= 1e-12 * scale * scale * scale {
            return Err(TendonError::RankDeficient);
        }
        null /= norm;
        if null.iter().all(|v| *v < 0.0) {
            null = -null;
        }
        if !null.iter().all(|v| *v > 1e-9) {
            return Err(TendonError::NoPositiveNullVector);
        }
        let aat_inv = (a * a.transpose())
            .try_inverse()
            .ok_or(TendonError::RankDeficient)?;
        Ok(Self {
            params: *params,
            a,
            pinv: a.transpose() * aat_inv,
            left_inv: aat_inv * a,
            null,
        })
    }

    /// The parameters this routing was built from.
    pub fn params(&self) -> &TendonParams {
        &self.params
    }

    /// Structure matrix A (3x4, m).
    pub fn structure(&self) -> &Structure {
        &self.a
    }

    /// Unit null vector of A, all components > 0.
    pub fn null_vector(&self) -> [f64; TENDONS] {
        self.null.into()
    }

    /// Joint torques (N m) produced by tendon tensions `f_n` (N): `tau = A f`.
    pub fn joint_torque(&self, f_n: &[f64; TENDONS]) -> [f64; JOINTS] {
        (self.a * Vector4::from(*f_n)).into()
    }

    /// Tendon excursions (m taken up by the motors, relative to q = 0): `x = A^T q`.
    pub fn excursions_m(&self, q_rad: &[f64; JOINTS]) -> [f64; TENDONS] {
        (self.a.transpose() * Vector3::from(*q_rad)).into()
    }

    /// Motor angles (rad, motor shaft) from excursions: `theta = G x / r_drum`.
    pub fn motor_from_excursions_rad(&self, x_m: &[f64; TENDONS]) -> [f64; TENDONS] {
        core::array::from_fn(|t| self.params.gear_ratio[t] * x_m[t] / self.params.drum_radius_m[t])
    }

    /// Excursions (m) from motor angles (rad): `x = theta r_drum / G`.
    pub fn excursions_from_motor_m(&self, theta_motor_rad: &[f64; TENDONS]) -> [f64; TENDONS] {
        core::array::from_fn(|t| {
            theta_motor_rad[t] * self.params.drum_radius_m[t] / self.params.gear_ratio[t]
        })
    }

    /// Motor angles (rad) for joint angles (rad).
    pub fn motor_angles_rad(&self, q_rad: &[f64; JOINTS]) -> [f64; TENDONS] {
        self.motor_from_excursions_rad(&self.excursions_m(q_rad))
    }

    /// Joint angles from tendon excursions by least squares (left inverse of `A^T`).
    /// Exact for consistent input (`x = A^T q`); the inconsistent part, which can only
    /// lie along the null vector n, is reported as `stretch_m` and ignored.
    pub fn joints_from_excursions(&self, x_m: &[f64; TENDONS]) -> JointsFromTendons {
        let x = Vector4::from(*x_m);
        JointsFromTendons {
            q_rad: (self.left_inv * x).into(),
            stretch_m: self.null.dot(&x),
        }
    }

    /// Joint angles from motor angles (rad), see [`Tendons::joints_from_excursions`].
    pub fn joints_from_motor_angles(&self, theta_motor_rad: &[f64; TENDONS]) -> JointsFromTendons {
        self.joints_from_excursions(&self.excursions_from_motor_m(theta_motor_rad))
    }

    /// Minimum-norm tensions `f_p = A^+ tau` (may be negative), N.
    pub fn min_norm_tensions(&self, tau_nm: &[f64; JOINTS]) -> [f64; TENDONS] {
        (self.pinv * Vector3::from(*tau_nm)).into()
    }

    /// The joint torques the tendons can exert with tensions in `[t_min_n, t_max_n]`,
    /// as linear rows `u . tau <= b` (N m): `tau` is realisable iff every row holds.
    ///
    /// Why: the tensions are `f = A^+ tau + alpha n` with `n > 0` the null vector, so a
    /// pretension `alpha` exists iff `max_s (t_min - (A^+ tau)_s) / n_s <= min_t (t_max -
    /// (A^+ tau)_t) / n_t`, i.e. for every ordered pair `s != t` of tendons
    /// `((A^+)_t / n_t - (A^+)_s / n_s) . tau <= t_max / n_t - t_min / n_s` (the pairs
    /// `s = t` hold always). [`Tendons::tensions`] decides the same question for one `tau`.
    pub fn torque_rows(&self) -> [([f64; JOINTS], f64); TENDONS * (TENDONS - 1)] {
        let (t_min, t_max) = (self.params.t_min_n, self.params.t_max_n);
        let mut rows = [([0.0; JOINTS], 0.0); TENDONS * (TENDONS - 1)];
        let mut k = 0;
        for t in 0..TENDONS {
            for s in (0..TENDONS).filter(|&s| s != t) {
                let u = core::array::from_fn(|j| {
                    self.pinv[(t, j)] / self.null[t] - self.pinv[(s, j)] / self.null[s]
                });
                rows[k] = (u, t_max / self.null[t] - t_min / self.null[s]);
                k += 1;
            }
        }
        rows
    }

    /// Distributes joint torques (N m) to tensions `f = f_p + alpha n` with the smallest
    /// pretension alpha meeting all lower bounds `t_min_n`, checked against `t_max_n`.
    pub fn tensions(&self, tau_nm: &[f64; JOINTS]) -> Result<TensionSolution, TensionError> {
        self.tensions_within(tau_nm, self.params.t_min_n, self.params.t_max_n)
    }

    /// As [`Tendons::tensions`] with explicit bounds (N).
    pub fn tensions_within(
        &self,
        tau_nm: &[f64; JOINTS],
        t_min_n: f64,
        t_max_n: f64,
    ) -> Result<TensionSolution, TensionError> {
        if tau_nm.iter().any(|v| !v.is_finite()) || !t_min_n.is_finite() || !t_max_n.is_finite() {
            return Err(TensionError::NonFinite);
        }
        let fp = self.min_norm_tensions(tau_nm);
        let (mut lo, mut lo_t) = (f64::NEG_INFINITY, 0);
        let (mut hi, mut hi_t) = (f64::INFINITY, 0);
        for t in 0..TENDONS {
            let n = self.null[t];
            let a_lo = (t_min_n - fp[t]) / n;
            let a_hi = (t_max_n - fp[t]) / n;
            if a_lo > lo {
                lo = a_lo;
                lo_t = t;
            }
            if a_hi < hi {
                hi = a_hi;
                hi_t = t;
            }
        }
        if lo > hi {
            return Err(TensionError::Infeasible {
                lower_tendon: lo_t,
                upper_tendon: hi_t,
                alpha_min_n: lo,
                alpha_max_n: hi,
            });
        }
        let f_n = core::array::from_fn(|t| {
            // Clamp round-off at the active lower bound.
            (fp[t] + lo * self.null[t]).max(t_min_n)
        });
        Ok(TensionSolution { f_n, alpha_n: lo })
    }
}
