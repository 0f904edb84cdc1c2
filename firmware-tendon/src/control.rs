//! The hand control law: finger kinematics (IK with branch continuity, joint
//! reference shaping), tension distribution through the null-space pretension,
//! tension estimation without force sensors, and the 12 motor position loops.
//!
//! See the crate README for the equations. All quantities are SI; tendon excursions
//! `x` are metres of tendon taken up by the drum relative to "just taut at q = 0",
//! motor angles are at the motor shaft (`theta = G x / r_drum`).

// Index loops over joints/tendons mirror the equations (A[j][t]).
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, SMatrix};
use robot_model::tendon::{JOINTS, TENDONS};
use robot_model::{Hand, HandParams, Vec3};

use crate::hw::{
    ADC_CHANNELS, AnalogInput, AnalogOutput, DAC_CHANNELS, DAC_ZERO, DacScaling, MOTORS,
    PotCalibration,
};
use crate::{FINGERS, FirmwareError};

/// Control period, s (1 kHz).
pub const DT_S: f64 = 1e-3;
/// Ticks of (nearly) still tendon references before the motor-load view of the
/// tensions is trusted for slack detection.
pub const QUASI_STATIC_TICKS: u16 = 200;
/// First-order filter coefficient of the motor-load tension view (20 ms at 1 kHz).
pub const LOAD_FILTER: f64 = 0.05;
/// Residual below which the damped least-squares IK fallback accepts a target, m.
pub const DLS_TOLERANCE_M: f64 = 0.5e-3;

/// Parameters of the control law (the controller's model of the hand plus gains).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlParams {
    /// Geometry, limits, routing and the tension bounds `t_min_n`/`t_max_n`.
    pub hand: HandParams,
    /// Model tendon stiffness, N/m.
    pub tendon_stiffness_n_per_m: f64,
    /// Margin kept between the tension references and `[T_min, T_max]`, N (covers
    /// the tracking and estimation error).
    pub tension_margin_n: f64,
    /// Joint-space correction gain, N m/rad (per joint).
    pub joint_kp_nm_per_rad: [f64; JOINTS],
    /// Joint viscous friction feed-forward, N m s/rad.
    pub joint_ff_damping_nm_s_per_rad: [f64; JOINTS],
    /// Joint inertia feed-forward, kg m^2.
    pub joint_ff_inertia_kg_m2: [f64; JOINTS],
    /// Bound on the joint correction torque, N m.
    pub tau_max_nm: f64,
    /// Joint reference rate limit, rad/s.
    pub qd_max_rad_s: f64,
    /// Joint reference acceleration limit, rad/s^2.
    pub qdd_max_rad_s2: f64,
    /// Tendon reference slew limit, m/s.
    pub xd_max_m_s: f64,
    /// Motor position loop gain, 1/s.
    pub motor_kp_per_s: [f64; MOTORS],
    /// Motor velocity loop gain, A s/rad (motor shaft).
    pub motor_kv_a_s_per_rad: [f64; MOTORS],
    /// Motor velocity loop integral gain, A/rad.
    pub motor_ki_a_per_rad: [f64; MOTORS],
    /// Model motor + gearbox inertia at the motor shaft, kg m^2.
    pub motor_inertia_kg_m2: f64,
    /// Model motor viscous friction, N m s/rad.
    pub motor_damping_nm_s_per_rad: f64,
    /// Model motor + gearbox Coulomb friction, N m.
    pub motor_friction_nm: f64,
    /// Motor torque constant, N m/A.
    pub torque_constant_nm_per_a: f64,
    /// Position observer gain on the position residual (0..1).
    pub observer_alpha: f64,
    /// Position observer gain of the velocity correction (0..1, times 1/dt).
    pub observer_beta: f64,
    /// Pot calibration.
    pub pot: PotCalibration,
    /// Amplifier scaling.
    pub dac: DacScaling,
    /// Estimated tension below which a tendon counts as slack, N.
    pub slack_threshold_n: f64,
    /// Motor-load view threshold for slack (above `slack_threshold_n`: it carries the
    /// motor friction uncertainty, about 1.3 N), N.
    pub slack_threshold_load_n: f64,
    /// Tolerance of the tension-limit check on the estimate beyond `[T_min, T_max]`, N.
    pub tension_fault_tol_n: f64,
    /// Consecutive ticks a slack/limit condition must persist to raise a fault.
    pub fault_debounce_ticks: u16,
    /// Ticks after enabling before slack/tension checks arm (pretension build-up).
    pub fault_arm_ticks: u16,
    /// Ticks a motor may stay saturated before OVERCURRENT.
    pub saturation_fault_ticks: u16,
    /// Joint limit violation margin of the estimate, rad.
    pub q_limit_margin_rad: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        ControlParams {
            hand: HandParams::default(),
            tendon_stiffness_n_per_m: 50_000.0,
            tension_margin_n: 3.0,
            joint_kp_nm_per_rad: [1.0, 0.5, 0.25],
            joint_ff_damping_nm_s_per_rad: [0.01, 0.005, 0.003],
            joint_ff_inertia_kg_m2: [4e-5, 2e-5, 1e-5],
            tau_max_nm: 0.3,
            qd_max_rad_s: 3.0,
            qdd_max_rad_s2: 60.0,
            xd_max_m_s: 0.06,
            motor_kp_per_s: [80.0; MOTORS],
            motor_kv_a_s_per_rad: [0.03; MOTORS],
            motor_ki_a_per_rad: [0.5; MOTORS],
            motor_inertia_kg_m2: 1e-6,
            motor_damping_nm_s_per_rad: 1e-6,
            motor_friction_nm: 1e-4,
            torque_constant_nm_per_a: 0.01,
            observer_alpha: 0.3,
            observer_beta: 0.05,
            pot: PotCalibration::DEFAULT,
            dac: DacScaling::DEFAULT,
            slack_threshold_n: 0.5,
            slack_threshold_load_n: 1.5,
            tension_fault_tol_n: 0.5,
            fault_debounce_ticks: 5,
            fault_arm_ticks: 300,
            q_limit_margin_rad: 0.1,
            saturation_fault_ticks: 100,
        }
    }
}

/// What the motors do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveMode {
    /// Amplifiers at zero current (drives disabled).
    Off,
    /// Hold the frozen joint reference at minimum pretension (safe state).
    Hold,
    /// Track the joint references from the kinematics tasks.
    Track,
}

/// Conditions the control law detected in the last tick (not latched here).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControlFlags {
    /// A tendon's estimated tension stayed below the slack threshold.
    pub slack: bool,
    /// A tendon's estimated tension stayed outside `[T_min, T_max]` (+- tolerance).
    pub tension_limit: bool,
    /// A joint estimate left its limits (+ margin).
    pub position_limit: bool,
    /// A motor stayed at its current limit (or integrator clamp) too long.
    pub overcurrent: bool,
}

/// Why a kinematics target was not accepted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TargetError {
    /// No IK solution within the joint limits.
    Ik(robot_model::hand::FingerIkError),
    /// Finger index out of range.
    BadFinger,
}

/// Per-finger controller state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FingerControl {
    /// Joint target from the last IK (before rate limiting), rad.
    pub q_target_rad: [f64; JOINTS],
    /// Joint target of the previous tick, rad.
    pub q_target_prev_rad: [f64; JOINTS],
    /// Rate-limited joint reference, rad.
    pub q_ref_rad: [f64; JOINTS],
    /// Joint reference rate, rad/s.
    pub qd_ref_rad_s: [f64; JOINTS],
    /// Joint reference acceleration, rad/s^2.
    pub qdd_ref_rad_s2: [f64; JOINTS],
    /// Estimated joint angles, rad.
    pub q_est_rad: [f64; JOINTS],
    /// Estimated joint rates, rad/s.
    pub qd_est_rad_s: [f64; JOINTS],
    /// Observer estimate of the excursions, m.
    pub x_hat_m: [f64; TENDONS],
    /// Observer estimate of the excursion rates, m/s.
    pub xd_hat_m_s: [f64; TENDONS],
    /// Slew-limited excursion references, m.
    pub x_ref_m: [f64; TENDONS],
    /// Excursion reference rates, m/s.
    pub xd_ref_m_s: [f64; TENDONS],
    /// Joint torque the tension references realise, N m.
    pub tau_cmd_nm: [f64; JOINTS],
    /// Tension references, N.
    pub tension_ref_n: [f64; TENDONS],
    /// Estimated tensions, N (may be negative: a slack tendon's missing stretch).
    pub tension_est_n: [f64; TENDONS],
    /// Tensions seen from the motor side, N: `f_ref + (G / r_drum) K_t integ`, the
    /// tension feed-forward corrected by the velocity-loop integrator (which settles
    /// at the load mismatch); low-pass by the integrator, about 1.3 N of motor
    /// friction uncertainty.
    pub tension_load_n: [f64; TENDONS],
    /// Null-space pretension of the references, N.
    pub pretension_n: f64,
    /// Motor current commands, A.
    pub current_a: [f64; TENDONS],
    /// Velocity-loop integrators, A.
    pub integ_a: [f64; TENDONS],
    slack_count: [u16; TENDONS],
    sat_count: [u16; TENDONS],
    still_ticks: u16,
    limit_count: [u16; TENDONS],
    qlim_count: u16,
}

/// Counters of the control law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControlStats {
    /// Control ticks run.
    pub ticks: u64,
    /// Targets rejected by the IK.
    pub ik_rejects: u32,
    /// Ticks whose correction torque had to be scaled down to meet the tension bounds.
    pub tension_saturations: u32,
    /// Motor current saturations (motor-ticks).
    pub current_saturations: u32,
}

/// The whole-hand controller (3 fingers, 12 motors).
#[derive(Clone, Debug)]
pub struct HandController {
    params: ControlParams,
    hand: Hand,
    a: [[f64; TENDONS]; JOINTS],
    /// `(A A^T)^-1`.
    m_inv: [[f64; JOINTS]; JOINTS],
    /// `(A A^T)^-1 A` (left inverse of `A^T`).
    l: [[f64; TENDONS]; JOINTS],
    /// motor rad per metre of excursion, `G / r_drum`.
    g_rad_per_m: [f64; TENDONS],
    null: [f64; TENDONS],
    fingers: [FingerControl; FINGERS],
    mode: DriveMode,
    initialised: bool,
    bumpless: bool,
    armed_ticks: u16,
    adc: [u16; ADC_CHANNELS],
    dac: [u16; DAC_CHANNELS],
    flags: ControlFlags,
    stats: ControlStats,
}

fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl HandController {
    /// A controller with these parameters (validated: hand geometry, positive gains
    /// and stiffness, `T_min + 2 margin < T_max / 2`-ish feasibility of the hold).
    pub fn new(params: ControlParams) -> Result<Self, FirmwareError> {
        let hand = Hand::new(params.hand).map_err(FirmwareError::Hand)?;
        Self::check(&params)?;
        let a = params.hand.tendon.structure_m;
        let am = SMatrix::<f64, JOINTS, TENDONS>::from_fn(|j, t| a[j][t]);
        let m: Matrix3<f64> = (am * am.transpose())
            .try_inverse()
            .ok_or(FirmwareError::InvalidParameter)?;
        let lm = m * am;
        let tp = &params.hand.tendon;
        Ok(HandController {
            params,
            hand,
            a,
            m_inv: core::array::from_fn(|r| core::array::from_fn(|c| m[(r, c)])),
            l: core::array::from_fn(|r| core::array::from_fn(|c| lm[(r, c)])),
            g_rad_per_m: core::array::from_fn(|t| tp.gear_ratio[t] / tp.drum_radius_m[t]),
            null: hand.tendons().null_vector(),
            fingers: [FingerControl::default(); FINGERS],
            mode: DriveMode::Off,
            initialised: false,
            bumpless: false,
            armed_ticks: 0,
            adc: [0; ADC_CHANNELS],
            dac: [DAC_ZERO; DAC_CHANNELS],
            flags: ControlFlags::default(),
            stats: ControlStats::default(),
        })
    }

    fn check(p: &ControlParams) -> Result<(), FirmwareError> {
        let t = &p.hand.tendon;
        let lo = t.t_min_n + p.tension_margin_n;
        let hi = t.t_max_n - p.tension_margin_n;
        let ok = p.tendon_stiffness_n_per_m > 0.0
            && p.tension_margin_n >= 0.0
            && t.t_min_n >= 0.0
            // The hold (tau = 0) puts lo on the smallest null component and
            // lo * max(n)/min(n) on the largest; require room for it.
            && lo * 4.0 <= hi
            && p.motor_inertia_kg_m2 > 0.0
            && p.torque_constant_nm_per_a > 0.0
            && (0.0..=1.0).contains(&p.observer_alpha)
            && (0.0..=1.0).contains(&p.observer_beta)
            && p.qd_max_rad_s > 0.0
            && p.qdd_max_rad_s2 > 0.0
            && p.xd_max_m_s > 0.0;
        if ok {
            Ok(())
        } else {
            Err(FirmwareError::InvalidParameter)
        }
    }

    /// Parameters.
    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// Replace the parameters (validated as in [`HandController::new`]; the state is kept).
    pub fn set_params(&mut self, params: ControlParams) -> Result<(), FirmwareError> {
        let hand = Hand::new(params.hand).map_err(FirmwareError::Hand)?;
        Self::check(&params)?;
        if params.hand.tendon.structure_m != self.params.hand.tendon.structure_m
            || params.hand.tendon.gear_ratio != self.params.hand.tendon.gear_ratio
            || params.hand.tendon.drum_radius_m != self.params.hand.tendon.drum_radius_m
        {
            return Err(FirmwareError::InvalidParameter);
        }
        self.params = params;
        self.hand = hand;
        Ok(())
    }

    /// The hand model.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// State of finger `f`.
    pub fn finger(&self, f: usize) -> &FingerControl {
        &self.fingers[f]
    }

    /// Drive mode.
    pub fn mode(&self) -> DriveMode {
        self.mode
    }

    /// Counters.
    pub fn stats(&self) -> ControlStats {
        self.stats
    }

    /// Conditions seen in the last tick.
    pub fn flags(&self) -> ControlFlags {
        self.flags
    }

    /// Whether the references are initialised from the estimates (after the first
    /// control tick since leaving `Off`); targets are accepted only then.
    pub fn ready(&self) -> bool {
        self.initialised && !self.bumpless && self.mode == DriveMode::Track
    }

    /// Whether the slack/tension checks are armed (pretension established).
    pub fn checks_armed(&self) -> bool {
        self.armed_ticks >= self.params.fault_arm_ticks
    }

    /// Estimated fingertip centre of finger `f` in the palm frame (FK of the joint
    /// estimate), m.
    pub fn tip_est_palm_m(&self, f: usize) -> [f64; 3] {
        let p = self
            .hand
            .tip_palm_m(f, &self.fingers[f].q_est_rad)
            .unwrap_or_default();
        [p.x, p.y, p.z]
    }

    /// Switch the drive mode. `Track` and `Hold` from `Off` start bumpless: the joint
    /// references are set to the current estimates and the tendon references to the
    /// measured excursions, from where they slew to the pretensioned references.
    pub fn set_mode(&mut self, mode: DriveMode) {
        if mode == self.mode {
            return;
        }
        if self.mode == DriveMode::Off {
            // Bumpless start at the next control tick, from fresh estimates.
            self.bumpless = true;
            self.armed_ticks = 0;
        }
        if mode == DriveMode::Hold {
            // Freeze where the hand is now (its estimate), stop the references.
            for fc in &mut self.fingers {
                fc.q_target_rad = fc.q_ref_rad;
                fc.qd_ref_rad_s = [0.0; JOINTS];
                fc.qdd_ref_rad_s2 = [0.0; JOINTS];
            }
        }
        self.mode = mode;
    }

    /// Finger kinematics task: fingertip target of finger `f` in the palm frame (m)
    /// -> IK, choosing the solution closest to the current joint reference (branch
    /// continuity) -> rate-limited joint reference. `None` keeps the last target.
    /// In `Hold`/`Off` the target is ignored and the reference is frozen.
    ///
    /// `q_hint_rad` (e.g. the plan's joint angles) selects the branch when given;
    /// otherwise the solution nearest to the linear extrapolation of the previous
    /// targets is taken.
    pub fn kinematics(
        &mut self,
        f: usize,
        tip_palm_m: Option<[f64; 3]>,
        q_hint_rad: Option<[f64; JOINTS]>,
    ) -> Result<(), TargetError> {
        if f >= FINGERS {
            return Err(TargetError::BadFinger);
        }
        let mut result = Ok(());
        if self.mode == DriveMode::Track
            && let Some(tip) = tip_palm_m
        {
            match self.hand.ik_palm(f, &Vec3::new(tip[0], tip[1], tip[2])) {
                Ok(sols) => {
                    // Continuity to first order: the solution nearest to the linear
                    // extrapolation of the target sequence. At the straight-finger
                    // singularity both elbow branches meet; the extrapolation picks
                    // the one the motion continues on.
                    let fc = &self.fingers[f];
                    let q_pred: [f64; JOINTS] = q_hint_rad.unwrap_or(core::array::from_fn(|j| {
                        2.0 * fc.q_target_rad[j] - fc.q_target_prev_rad[j]
                    }));
                    let mut best = (f64::INFINITY, fc.q_target_rad);
                    for s in sols.iter() {
                        let d: f64 = (0..JOINTS)
                            .map(|j| {
                                let e = s.q_rad[j] - q_pred[j];
                                e * e
                            })
                            .sum();
                        if d < best.0 {
                            best = (d, s.q_rad);
                        }
                    }
                    self.fingers[f].q_target_rad = best.1;
                }
                Err(e) => {
                    // Near the workspace boundary (straight finger) the closed form can
                    // miss by rounding; one damped least-squares step from the current
                    // reference decides whether the target is reachable in practice.
                    match self.dls_step(f, &tip, q_hint_rad) {
                        Some(q) => self.fingers[f].q_target_rad = q,
                        None => {
                            self.stats.ik_rejects += 1;
                            result = Err(TargetError::Ik(e));
                        }
                    }
                }
            }
        }
        self.shape_reference(f);
        result
    }

    /// Joint-space target (bypassing the IK) for finger `f`, rad; clamped to the limits.
    pub fn set_joint_target(&mut self, f: usize, q_rad: [f64; JOINTS]) {
        if f < FINGERS && self.mode == DriveMode::Track {
            let fp = &self.params.hand.finger;
            self.fingers[f].q_target_rad =
                core::array::from_fn(|j| q_rad[j].clamp(fp.q_min_rad[j], fp.q_max_rad[j]));
        }
    }

    /// Damped least-squares IK steps towards `tip` (palm frame) from the current
    /// target; `Some` if the residual falls below [`DLS_TOLERANCE_M`].
    fn dls_step(
        &self,
        f: usize,
        tip: &[f64; 3],
        hint: Option<[f64; JOINTS]>,
    ) -> Option<[f64; JOINTS]> {
        let fp = &self.params.hand.finger;
        let fc = &self.fingers[f];
        let mut q = hint.unwrap_or(core::array::from_fn(|j| {
            2.0 * fc.q_target_rad[j] - fc.q_target_prev_rad[j]
        }));
        let target = Vec3::new(tip[0], tip[1], tip[2]);
        for _ in 0..4 {
            let e = target - self.hand.tip_palm_m(f, &q)?;
            if e.norm() < DLS_TOLERANCE_M * 0.1 {
                break;
            }
            let j = self.hand.jacobian_palm(f, &q)?;
            let lambda2 = 1e-6; // (1 mm)^2 per rad^2 of damping
            let jjt = j * j.transpose() + Matrix3::identity() * lambda2;
            let dq = j.transpose() * jjt.try_inverse()? * e;
            for (k, qk) in q.iter_mut().enumerate() {
                *qk = (*qk + dq[k]).clamp(fp.q_min_rad[k], fp.q_max_rad[k]);
            }
        }
        let e = target - self.hand.tip_palm_m(f, &q)?;
        (e.norm() < DLS_TOLERANCE_M).then_some(q)
    }

    fn shape_reference(&mut self, f: usize) {
        let p = &self.params;
        let (v_max, a_max) = (p.qd_max_rad_s, p.qdd_max_rad_s2);
        let fc = &mut self.fingers[f];
        if self.mode != DriveMode::Track {
            fc.qd_ref_rad_s = [0.0; JOINTS];
            fc.qdd_ref_rad_s2 = [0.0; JOINTS];
            fc.q_target_prev_rad = fc.q_target_rad;
            return;
        }
        // Second-order follower: target velocity feed-forward plus a braking-distance
        // law sqrt(2 a |e|), velocity and acceleration limited.
        for j in 0..JOINTS {
            let v_tgt =
                ((fc.q_target_rad[j] - fc.q_target_prev_rad[j]) / DT_S).clamp(-v_max, v_max);
            let e = fc.q_target_rad[j] - fc.q_ref_rad[j];
            let brake = libm::sqrt(2.0 * a_max * libm::fabs(e)).min(libm::fabs(e) / DT_S);
            let v_des = (v_tgt + libm::copysign(brake, e)).clamp(-v_max, v_max);
            let dv = (v_des - fc.qd_ref_rad_s[j]).clamp(-a_max * DT_S, a_max * DT_S);
            let v = fc.qd_ref_rad_s[j] + dv;
            fc.q_ref_rad[j] += v * DT_S;
            fc.qdd_ref_rad_s2[j] = dv / DT_S;
            fc.qd_ref_rad_s[j] = v;
        }
        fc.q_target_prev_rad = fc.q_target_rad;
    }

    /// Hand control law task: sample the pots, estimate joints and tensions, check
    /// slack/limits, distribute tensions and run the 12 motor loops, write the DAC.
    pub fn control<IO: AnalogInput + AnalogOutput>(&mut self, io: &mut IO) {
        io.read_all(&mut self.adc);
        self.flags = ControlFlags::default();
        for f in 0..FINGERS {
            self.control_finger(f);
        }
        self.initialised = true;
        if self.mode != DriveMode::Off {
            self.bumpless = false;
        }
        if self.mode != DriveMode::Off && self.armed_ticks < u16::MAX {
            self.armed_ticks += 1;
        }
        io.write_all(&self.dac);
        self.stats.ticks += 1;
    }

    /// One full tick of the hand: the three kinematics tasks then the control law.
    #[inline(never)]
    pub fn tick<IO: AnalogInput + AnalogOutput>(
        &mut self,
        io: &mut IO,
        tips_palm_m: &[Option<[f64; 3]>; FINGERS],
    ) {
        for (f, tip) in tips_palm_m.iter().enumerate() {
            let _ = self.kinematics(f, *tip, None);
        }
        self.control(io);
    }

    fn control_finger(&mut self, f: usize) {
        let p = &self.params;
        let k = p.tendon_stiffness_n_per_m;
        let tp = &p.hand.tendon;
        let null = self.null;
        let mode = self.mode;
        let first = !self.initialised;
        let fc = &mut self.fingers[f];
        // 1. Observer of the excursions (alpha-beta with the motor model as input).
        for t in 0..TENDONS {
            let m = f * TENDONS + t;
            let x_meas = p.pot.to_m(self.adc[m]);
            if first {
                fc.x_hat_m[t] = x_meas;
                fc.xd_hat_m_s[t] = 0.0;
                continue;
            }
            let g = self.g_rad_per_m[t];
            let load_n = if mode == DriveMode::Off {
                fc.tension_est_n[t].max(0.0)
            } else {
                fc.tension_ref_n[t]
            };
            let w = fc.xd_hat_m_s[t] * g;
            let acc_rad_s2 = (p.torque_constant_nm_per_a * fc.current_a[t]
                - p.motor_damping_nm_s_per_rad * w
                - load_n / g)
                / p.motor_inertia_kg_m2;
            let acc_m_s2 = acc_rad_s2 / g;
            let x_pred = fc.x_hat_m[t] + fc.xd_hat_m_s[t] * DT_S + 0.5 * acc_m_s2 * DT_S * DT_S;
            let v_pred = fc.xd_hat_m_s[t] + acc_m_s2 * DT_S;
            let r = x_meas - x_pred;
            fc.x_hat_m[t] = x_pred + p.observer_alpha * r;
            fc.xd_hat_m_s[t] = v_pred + p.observer_beta / DT_S * r;
        }
        // 2. Joint estimate: least squares through A^T, corrected by the expected
        //    dynamic joint torque (the elastic stretch it causes), and tensions from
        //    the stretch: f = k (x - A^T q).
        let tau_dyn: [f64; JOINTS] = core::array::from_fn(|j| {
            p.joint_ff_damping_nm_s_per_rad[j] * fc.qd_ref_rad_s[j]
                + p.joint_ff_inertia_kg_m2[j] * fc.qdd_ref_rad_s2[j]
        });
        let a = &self.a;
        for j in 0..JOINTS {
            let ls: f64 = (0..TENDONS).map(|t| self.l[j][t] * fc.x_hat_m[t]).sum();
            let bias = dot3(&self.m_inv[j], &tau_dyn) / k;
            fc.q_est_rad[j] = ls - bias;
            fc.qd_est_rad_s[j] = (0..TENDONS).map(|t| self.l[j][t] * fc.xd_hat_m_s[t]).sum();
        }
        for t in 0..TENDONS {
            let xq =
                a[0][t] * fc.q_est_rad[0] + a[1][t] * fc.q_est_rad[1] + a[2][t] * fc.q_est_rad[2];
            fc.tension_est_n[t] = k * (fc.x_hat_m[t] - xq);
        }
        if self.bumpless {
            fc.q_ref_rad = fc.q_est_rad;
            fc.q_target_rad = fc.q_est_rad;
            fc.q_target_prev_rad = fc.q_est_rad;
            fc.qd_ref_rad_s = [0.0; JOINTS];
            fc.qdd_ref_rad_s2 = [0.0; JOINTS];
            fc.x_ref_m = fc.x_hat_m;
            fc.integ_a = [0.0; TENDONS];
        }
        // 3. Checks (armed once the pretension is established).
        let still = fc.qd_ref_rad_s.iter().all(|v| libm::fabs(*v) < 1e-2);
        fc.still_ticks = if still {
            fc.still_ticks.saturating_add(1)
        } else {
            0
        };
        let quasi_static = fc.still_ticks >= QUASI_STATIC_TICKS;
        let armed = mode != DriveMode::Off && self.armed_ticks >= p.fault_arm_ticks;
        for t in 0..TENDONS {
            let te = fc.tension_est_n[t];
            // Slack if either view sees it: the stretch (motor position vs the
            // joint-implied length) or the motor load (a tendon that came off its
            // pulley leaves the motor unloaded while its position stays put).
            // The load view is used only while the references are quasi-static
            // (the integrator also absorbs acceleration torques during motion).
            let load = if quasi_static {
                fc.tension_load_n[t]
            } else {
                f64::INFINITY
            };
            let slack = armed && (te < p.slack_threshold_n || load < p.slack_threshold_load_n);
            let limit = armed
                && !slack
                && (te < tp.t_min_n - p.tension_fault_tol_n
                    || te > tp.t_max_n + p.tension_fault_tol_n);
            fc.slack_count[t] = if slack {
                fc.slack_count[t].saturating_add(1)
            } else {
                0
            };
            fc.limit_count[t] = if limit {
                fc.limit_count[t].saturating_add(1)
            } else {
                0
            };
            if fc.slack_count[t] >= p.fault_debounce_ticks {
                self.flags.slack = true;
            }
            if fc.limit_count[t] >= p.fault_debounce_ticks {
                self.flags.tension_limit = true;
            }
        }
        let fp = &p.hand.finger;
        let out = (0..JOINTS).any(|j| {
            fc.q_est_rad[j] < fp.q_min_rad[j] - p.q_limit_margin_rad
                || fc.q_est_rad[j] > fp.q_max_rad[j] + p.q_limit_margin_rad
        });
        fc.qlim_count = if out && mode != DriveMode::Off {
            fc.qlim_count.saturating_add(1)
        } else {
            0
        };
        if fc.qlim_count >= p.fault_debounce_ticks {
            self.flags.position_limit = true;
        }
        if mode == DriveMode::Off {
            fc.current_a = [0.0; TENDONS];
            fc.integ_a = [0.0; TENDONS];
            fc.tension_load_n = fc.tension_est_n;
            fc.x_ref_m = fc.x_hat_m;
            for t in 0..TENDONS {
                self.dac[f * TENDONS + t] = DAC_ZERO;
            }
            return;
        }
        // 4. Joint-space control: correction torque + dynamics feed-forward.
        let mut tau = [0.0; JOINTS];
        if mode == DriveMode::Track {
            for j in 0..JOINTS {
                let corr = (p.joint_kp_nm_per_rad[j] * (fc.q_ref_rad[j] - fc.q_est_rad[j]))
                    .clamp(-p.tau_max_nm, p.tau_max_nm);
                tau[j] = corr + tau_dyn[j];
            }
        }
        // 5. Tension distribution: f = A^+ tau + alpha n with the smallest alpha that
        //    keeps every tendon in [T_min + margin, T_max - margin]; halve tau if none.
        let lo = tp.t_min_n + p.tension_margin_n;
        let hi = tp.t_max_n - p.tension_margin_n;
        let tendons = self.hand.tendons();
        let mut sol = None;
        for _ in 0..6 {
            match tendons.tensions_within(&tau, lo, hi) {
                Ok(s) => {
                    sol = Some(s);
                    break;
                }
                Err(_) => {
                    self.stats.tension_saturations += 1;
                    tau = tau.map(|v| 0.5 * v);
                }
            }
        }
        let sol = match sol {
            Some(s) => s,
            None => {
                tau = [0.0; JOINTS];
                let alpha = null
                    .iter()
                    .map(|n| lo / n)
                    .fold(f64::NEG_INFINITY, f64::max);
                robot_model::tendon::TensionSolution {
                    f_n: null.map(|n| alpha * n),
                    alpha_n: alpha,
                }
            }
        };
        fc.tau_cmd_nm = tau;
        fc.tension_ref_n = sol.f_n;
        fc.pretension_n = sol.alpha_n;
        // 6. Tendon references: joint-implied length plus the stretch of the reference
        //    tension, slew limited: x_ref = A^T q_ref + f_ref / k.
        //    Then every reference is kept within the stretch band that gives
        //    [T_min + margin/2, T_max - margin/2] at the *estimated* joint angles, so a
        //    lagging joint can never make the references slacken or overload a tendon.
        let xstep = p.xd_max_m_s * DT_S;
        for t in 0..TENDONS {
            let xq =
                a[0][t] * fc.q_ref_rad[0] + a[1][t] * fc.q_ref_rad[1] + a[2][t] * fc.q_ref_rad[2];
            let want = xq + sol.f_n[t] / k;
            let dx = (want - fc.x_ref_m[t]).clamp(-xstep, xstep);
            let xq_est =
                a[0][t] * fc.q_est_rad[0] + a[1][t] * fc.q_est_rad[1] + a[2][t] * fc.q_est_rad[2];
            let band_lo = xq_est + (tp.t_min_n + 0.5 * p.tension_margin_n) / k;
            let band_hi = xq_est + (tp.t_max_n - 0.5 * p.tension_margin_n) / k;
            let x_new = (fc.x_ref_m[t] + dx).clamp(band_lo, band_hi);
            let dx = if self.bumpless {
                0.0
            } else {
                x_new - fc.x_ref_m[t]
            };
            fc.x_ref_m[t] += dx;
            fc.xd_ref_m_s[t] = dx / DT_S;
        }
        // 7. Motor loops (motor shaft): P position -> PI velocity -> current, with the
        //    tension and friction feed-forward.
        for t in 0..TENDONS {
            let m = f * TENDONS + t;
            let g = self.g_rad_per_m[t];
            let w_ff = g * fc.xd_ref_m_s[t];
            let w_cmd = w_ff + p.motor_kp_per_s[m] * g * (fc.x_ref_m[t] - fc.x_hat_m[t]);
            let e_w = w_cmd - g * fc.xd_hat_m_s[t];
            // Feed-forward from the (smooth) joint reference: motor inertia times the
            // tendon acceleration A^T qdd_ref, viscous and Coulomb friction at the
            // tendon rate A^T qd_ref, and the reference tension at the drum.
            let xd_q = a[0][t] * fc.qd_ref_rad_s[0]
                + a[1][t] * fc.qd_ref_rad_s[1]
                + a[2][t] * fc.qd_ref_rad_s[2];
            let xdd_q = a[0][t] * fc.qdd_ref_rad_s2[0]
                + a[1][t] * fc.qdd_ref_rad_s2[1]
                + a[2][t] * fc.qdd_ref_rad_s2[2];
            let w_q = g * xd_q;
            let i_ff = (fc.tension_ref_n[t] / g
                + p.motor_inertia_kg_m2 * g * xdd_q
                + p.motor_damping_nm_s_per_rad * w_q
                + p.motor_friction_nm * w_q / (libm::fabs(w_q) + 1.0))
                / p.torque_constant_nm_per_a;
            let i_lim = p.dac.i_max_a;
            let i_raw = p.motor_kv_a_s_per_rad[m] * e_w + fc.integ_a[t] + i_ff;
            if libm::fabs(i_raw) < i_lim {
                fc.integ_a[t] = (fc.integ_a[t] + p.motor_ki_a_per_rad[m] * e_w * DT_S)
                    .clamp(-0.5 * i_lim, 0.5 * i_lim);
            } else {
                self.stats.current_saturations += 1;
            }
            let i = i_raw.clamp(-i_lim, i_lim);
            fc.current_a[t] = i;
            // A drive that stays at its current limit or with its integrator wound to
            // the clamp does not follow (dead amplifier, jammed tendon): OVERCURRENT.
            let stuck =
                libm::fabs(i_raw) >= i_lim || libm::fabs(fc.integ_a[t]) >= 0.5 * i_lim - 1e-9;
            fc.sat_count[t] = if stuck {
                fc.sat_count[t].saturating_add(1)
            } else {
                0
            };
            if fc.sat_count[t] >= p.saturation_fault_ticks && self.armed_ticks >= p.fault_arm_ticks
            {
                self.flags.overcurrent = true;
            }
            let raw = fc.tension_ref_n[t] + g * p.torque_constant_nm_per_a * fc.integ_a[t];
            fc.tension_load_n[t] += LOAD_FILTER * (raw - fc.tension_load_n[t]);
            self.dac[m] = p.dac.to_counts(i);
        }
    }
}
