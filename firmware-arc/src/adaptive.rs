//! Self-tuning adaptive control of one axis: recursive least squares identification of
//! a discrete model from the joint torque to the joint rate, and a velocity-loop PI
//! redesigned from the estimate by pole placement (certainty equivalence).
//!
//! ## Model (sampled at `T` = 5 ms, every 50 axis loops)
//!
//! The rate comes from encoder differences: its quantum is one count per `T`, while
//! the signal (the rate change over one sample) grows with `T`; at 1 ms the
//! quantisation swamps the signal, at 5 ms the signal-to-quantum ratio is 25x better
//! and `w T` stays below 0.5 for the 15 Hz velocity loop.
//!
//! ```text
//! V_k = a V_{k-1} + b X_k + c + f sign(V_{k-1})
//! ```
//!
//! `V_k` is the mean joint rate over sample interval k (encoder angle difference over
//! `T`, no filter). `X_k` is the torque input that makes the inertial part exact for
//! interval means: with `S` the impulse of the 10 kHz torque samples over an interval
//! and `R` their impulse weighted by the remaining fraction of the interval,
//! `V_k - V_{k-1} = (S_{k-1} - R_{k-1} + R_k) / J`, so `X_k = (S_{k-1} - R_{k-1} + R_k) / T`
//! (= u for a constant torque), normalised by the axis torque limit. `c` absorbs
//! constant loads (gravity, offsets) and `f` the Coulomb friction. For
//! `J v' = u - B v` the parameters are `a ~ exp(-B T / J)`,
//! `b = (1 - a) / B` (`-> T / J` for small B), so
//! `B = (1 - a) / b`, `J = -B T / ln a` (`J = T / b` when a -> 1).
//!
//! ## Estimator: RLS with forgetting factor `lambda`, and safeguards
//! * **dead zone**: no update while the a-priori error is below `dead_zone` (encoder
//!   quantisation of V);
//! * **excitation check**: no update (and no forgetting) while the filtered power of
//!   the torque increments is below `excitation_min` (prevents covariance wind-up and
//!   bursting in steady state);
//! * **covariance bounds**: `trace P` is scaled down to `trace_max`, and raised to
//!   `trace_min` (keeps the estimator alert without blowing up);
//! * **covariance resetting** on change detection: `reset_after` consecutive errors
//!   above `reset_error` reset `P` to `p0 I`;
//! * **parameter projection**: `a` into `[a_min, 1]`, `b` into the range of
//!   `[j_min, j_max]` inertias, the load `c` to at most the torque limit and the
//!   Coulomb term `f` to `[-b/2, 0]` (friction opposes motion, at most half the torque
//!   limit), so the design never sees a non-physical model and the collinear pair
//!   (c, f) cannot drift apart while the rate keeps its sign.
//!
//! ## Redesign
//! `CascadeGains::pole_placement(J, B, w, zeta)` (velocity loop `kv = 2 zeta w J - B`,
//! `ki = w^2 J`), written into the axis only while the estimate is valid (enough
//! updates since the last reset); the position gain is kept.

use crate::axis::{Axis, CascadeGains};

/// Number of model parameters.
pub const PARAMS: usize = 3;

/// Estimator and design settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveConfig {
    /// Loop samples per estimator sample.
    pub decimation: u32,
    /// Forgetting factor.
    pub forgetting: f64,
    /// Initial / reset covariance (times identity).
    pub p0: f64,
    /// Upper bound of trace P.
    pub trace_max: f64,
    /// Lower bound of trace P.
    pub trace_min: f64,
    /// Dead zone on the a-priori error, rad/s; negative: half an encoder count per
    /// estimator sample (half the quantum of V).
    pub dead_zone_rad_s: f64,
    /// Minimum filtered power of the normalised torque increments.
    pub excitation_min: f64,
    /// No update while |V| is below this (friction reversal region, where the
    /// Coulomb regressor does not describe the plant), rad/s.
    pub rate_dead_band_rad_s: f64,
    /// Error (rad/s) counted as a model change.
    pub reset_error_rad_s: f64,
    /// Consecutive large errors that reset the covariance.
    pub reset_after: u32,
    /// Inertia range for the projection, kg m^2.
    pub j_range_kgm2: (f64, f64),
    /// Updates after a reset before the design uses the estimate.
    pub valid_after: u32,
    /// Velocity-loop bandwidth of the design, rad/s.
    pub omega_v_rad_s: f64,
    /// Velocity-loop damping of the design.
    pub zeta: f64,
}

impl AdaptiveConfig {
    /// Defaults for an axis with nominal inertia `j_nominal_kgm2` (projection range
    /// 0.3x .. 10x nominal), velocity-loop design bandwidth `omega_v_rad_s`.
    pub fn new(j_nominal_kgm2: f64, omega_v_rad_s: f64) -> Self {
        AdaptiveConfig {
            decimation: 50,
            forgetting: 0.99,
            p0: 100.0,
            trace_max: 1e3,
            trace_min: 1e-3,
            dead_zone_rad_s: -1.0,
            excitation_min: 1e-8,
            rate_dead_band_rad_s: 0.05,
            reset_error_rad_s: 0.01,
            reset_after: 5,
            j_range_kgm2: (0.3 * j_nominal_kgm2, 10.0 * j_nominal_kgm2),
            valid_after: 20,
            omega_v_rad_s,
            zeta: 1.0,
        }
    }
}

/// What one estimator sample did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RlsOutcome {
    /// Not an estimator sample (accumulating).
    Accumulating,
    /// Parameters updated.
    Updated,
    /// Parameters updated and projected back into the admissible set.
    Projected,
    /// Inside the dead zone: no update.
    DeadZone,
    /// Not enough excitation: no update.
    NotExcited,
    /// Model change detected: covariance reset, then updated.
    Reset,
}

/// Recursive least squares with forgetting, fixed size, no heap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rls {
    /// Parameter estimate.
    pub theta: [f64; PARAMS],
    /// Covariance.
    pub p: [[f64; PARAMS]; PARAMS],
}

impl Rls {
    /// Estimate `theta0` with covariance `p0 I`.
    pub fn new(theta0: [f64; PARAMS], p0: f64) -> Self {
        let mut r = Rls {
            theta: theta0,
            p: [[0.0; PARAMS]; PARAMS],
        };
        r.reset(p0);
        r
    }

    /// Covariance back to `p0 I`.
    pub fn reset(&mut self, p0: f64) {
        self.p = [[0.0; PARAMS]; PARAMS];
        for i in 0..PARAMS {
            self.p[i][i] = p0;
        }
    }

    /// A-priori prediction error `y - phi . theta`.
    pub fn error(&self, phi: &[f64; PARAMS], y: f64) -> f64 {
        y - (0..PARAMS).map(|i| phi[i] * self.theta[i]).sum::<f64>()
    }

    /// One RLS step with forgetting `lambda`; returns the a-priori error.
    pub fn update(&mut self, phi: &[f64; PARAMS], y: f64, lambda: f64) -> f64 {
        let e = self.error(phi, y);
        let mut pphi = [0.0; PARAMS];
        for (i, row) in self.p.iter().enumerate() {
            pphi[i] = (0..PARAMS).map(|j| row[j] * phi[j]).sum();
        }
        let denom = lambda + (0..PARAMS).map(|i| phi[i] * pphi[i]).sum::<f64>();
        if denom <= 0.0 || !denom.is_finite() {
            return e;
        }
        for (th, pp) in self.theta.iter_mut().zip(&pphi) {
            *th += pp / denom * e;
        }
        for i in 0..PARAMS {
            for j in 0..PARAMS {
                self.p[i][j] = (self.p[i][j] - pphi[i] * pphi[j] / denom) / lambda;
            }
        }
        e
    }

    /// Trace of P.
    pub fn trace(&self) -> f64 {
        (0..PARAMS).map(|i| self.p[i][i]).sum()
    }

    /// Scale P so that its trace lies in `[lo, hi]`.
    pub fn bound_trace(&mut self, lo: f64, hi: f64) {
        let t = self.trace();
        if t > hi {
            let s = hi / t;
            self.p.iter_mut().flatten().for_each(|v| *v *= s);
        } else if t < lo {
            let add = (lo - t) / PARAMS as f64;
            for i in 0..PARAMS {
                self.p[i][i] += add;
            }
        }
    }
}

/// Identified continuous model of an axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisModel {
    /// Inertia, kg m^2 (link side).
    pub inertia_kgm2: f64,
    /// Viscous friction, N m s / rad.
    pub viscous_nms_per_rad: f64,
    /// Constant load torque, N m (positive opposes positive torque).
    pub load_nm: f64,
    /// Coulomb friction magnitude, N m.
    pub coulomb_nm: f64,
}

fn clamp_flag(v: &mut f64, lo: f64, hi: f64, changed: &mut bool) {
    if *v < lo || *v > hi {
        *v = v.clamp(lo, hi);
        *changed = true;
    }
}

/// Self-tuning regulator for one [`Axis`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfTuning {
    /// Settings.
    pub config: AdaptiveConfig,
    /// Estimator.
    pub rls: Rls,
    u_scale_nm: f64,
    dt_s: f64,
    count: u32,
    s_nm: f64,
    r_nm: f64,
    carry_nm: f64,
    have_carry: bool,
    q_last_rad: Option<f64>,
    v_prev: f64,
    u_prev: f64,
    excitation: f64,
    large_errors: u32,
    updates_since_reset: u32,
    updates: u32,
    resets: u32,
    last_error_rad_s: f64,
}

impl SelfTuning {
    /// For `axis` (sample period and torque scale from it), initial estimate from
    /// the axis's nominal inertia and friction.
    pub fn new(axis: &Axis, config: AdaptiveConfig) -> Self {
        let t = axis.dt_s() * config.decimation as f64;
        let u_scale = axis.drive.torque_limit_nm();
        let mut config = config;
        if config.dead_zone_rad_s < 0.0 {
            config.dead_zone_rad_s = 0.5 * libm::fabs(axis.drive.rad_per_count()) / t;
        }
        let j = axis.drive.inertia_nominal_kgm2;
        let b = axis.drive.viscous_nominal_nms_per_rad;
        let _ = b;
        let g = t / j * u_scale;
        SelfTuning {
            config,
            rls: Rls::new([g, 0.0, 0.0], config.p0),
            u_scale_nm: u_scale,
            dt_s: t,
            count: 0,
            s_nm: 0.0,
            r_nm: 0.0,
            carry_nm: 0.0,
            have_carry: false,
            q_last_rad: None,
            v_prev: 0.0,
            u_prev: 0.0,
            excitation: 0.0,
            large_errors: 0,
            updates_since_reset: 0,
            updates: 0,
            resets: 0,
            last_error_rad_s: 0.0,
        }
    }

    /// Estimator updates so far.
    pub fn updates(&self) -> u32 {
        self.updates
    }
    /// Covariance resets so far.
    pub fn resets(&self) -> u32 {
        self.resets
    }
    /// Last a-priori prediction error, rad/s.
    pub fn last_error_rad_s(&self) -> f64 {
        self.last_error_rad_s
    }
    /// Whether the design currently uses the estimate.
    pub fn valid(&self) -> bool {
        self.updates_since_reset >= self.config.valid_after
    }

    /// The continuous model the estimate stands for (the viscous term is not
    /// identified: it is nearly collinear with the torque in closed loop).
    pub fn model(&self) -> AxisModel {
        let th = &self.rls.theta;
        let g = th[0] / self.u_scale_nm;
        AxisModel {
            inertia_kgm2: self.dt_s / g,
            viscous_nms_per_rad: 0.0,
            load_nm: -th[1] / g,
            coulomb_nm: -th[2] / g,
        }
    }

    fn project(&mut self) -> bool {
        let (j_lo, j_hi) = self.config.j_range_kgm2;
        let th = &mut self.rls.theta;
        let mut changed = false;
        // Input gain from the inertia range.
        let g_lo = self.dt_s / j_hi * self.u_scale_nm;
        let g_hi = self.dt_s / j_lo * self.u_scale_nm;
        clamp_flag(&mut th[0], g_lo, g_hi, &mut changed);
        let g = th[0];
        clamp_flag(&mut th[1], -g, g, &mut changed);
        clamp_flag(&mut th[2], -0.5 * g, 0.0, &mut changed);
        changed
    }

    /// Call once per axis loop sample, after `axis.control()`: accumulates the
    /// torque, and at the first loop sample of each estimator interval (the angle
    /// latched then closes the previous interval) runs the estimator and, when the
    /// estimate is valid, writes the redesigned velocity-loop gains into `axis`.
    pub fn update(&mut self, axis: &mut Axis) -> RlsOutcome {
        let n = self.config.decimation.max(1);
        let mut outcome = RlsOutcome::Accumulating;
        if self.count == 0 {
            let q = axis.q_measured_rad();
            if let Some(q_last) = self.q_last_rad.replace(q) {
                let v = (q - q_last) / self.dt_s;
                let x = (self.carry_nm + self.r_nm) / self.u_scale_nm;
                if self.have_carry {
                    outcome = self.estimate(v, x);
                    self.apply(axis);
                }
                self.v_prev = v;
                self.have_carry = true;
            }
            self.carry_nm = self.s_nm - self.r_nm;
            self.s_nm = 0.0;
            self.r_nm = 0.0;
        }
        let tau = axis.torque_nm();
        // Fraction of the interval left after the middle of this loop sample.
        let remaining = (n as f64 - self.count as f64 - 0.5) / n as f64;
        self.s_nm += tau / n as f64;
        self.r_nm += tau * remaining / n as f64;
        self.count = (self.count + 1) % n;
        outcome
    }

    /// Write the velocity-loop gains designed from the current estimate into `axis`
    /// (no-op while the estimate is not valid).
    pub fn apply(&self, axis: &mut Axis) {
        if !self.valid() {
            return;
        }
        let m = self.model();
        let mut g = CascadeGains::pole_placement(
            m.inertia_kgm2,
            m.viscous_nms_per_rad,
            self.config.omega_v_rad_s,
            self.config.zeta,
        );
        g.kp_1_s = axis.cascade.gains.kp_1_s;
        g.anti_windup = axis.cascade.gains.anti_windup;
        axis.cascade.gains = g;
    }

    /// One estimator sample with the interval-mean rate `v_rad_s` and normalised
    /// torque `u` (public for benchmarks and tests).
    pub fn estimate(&mut self, v_rad_s: f64, u: f64) -> RlsOutcome {
        let v_prev = self.v_prev;
        self.v_prev = v_rad_s;
        let c = &self.config;
        let sign = if v_prev > 0.0 {
            1.0
        } else if v_prev < 0.0 {
            -1.0
        } else {
            0.0
        };
        let phi = [u, 1.0, sign];
        let dv = v_rad_s - v_prev;
        let du = u - self.u_prev;
        self.u_prev = u;
        self.excitation = 0.98 * self.excitation + 0.02 * du * du;
        let e = self.rls.error(&phi, dv);
        self.last_error_rad_s = e;
        if self.excitation < c.excitation_min
            || libm::fabs(v_prev) < c.rate_dead_band_rad_s
            || libm::fabs(v_rad_s) < c.rate_dead_band_rad_s
        {
            return RlsOutcome::NotExcited;
        }
        if libm::fabs(e) < c.dead_zone_rad_s {
            return RlsOutcome::DeadZone;
        }
        let mut outcome = RlsOutcome::Updated;
        if libm::fabs(e) > c.reset_error_rad_s {
            self.large_errors += 1;
            if self.large_errors >= c.reset_after {
                self.rls.reset(c.p0);
                self.large_errors = 0;
                self.updates_since_reset = 0;
                self.resets += 1;
                outcome = RlsOutcome::Reset;
            }
        } else {
            self.large_errors = 0;
        }
        self.rls.update(&phi, dv, c.forgetting);
        self.rls.bound_trace(c.trace_min, c.trace_max);
        if self.project() && outcome == RlsOutcome::Updated {
            outcome = RlsOutcome::Projected;
        }
        self.updates += 1;
        self.updates_since_reset = self.updates_since_reset.saturating_add(1);
        outcome
    }
}
