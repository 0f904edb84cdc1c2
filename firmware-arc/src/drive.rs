//! Drive parameters of one axis: gear, encoder, motor torque constant, current limit,
//! and the conversions between encoder counts, joint angle, current and joint torque.
//!
//! Conventions (see the crate README):
//! * motor angle = `gear_ratio * q_rad` (the sign of the gear ratio gives the motor
//!   direction, as in robot-model's `DriveParams`);
//! * encoders: 1000 lines, quadrature x4 = [`COUNTS_PER_MOTOR_REV`] counts per motor
//!   revolution, so one count is `2 pi / (4000 |G|)` rad of joint angle
//!   (1.46e-5 rad on joint 2, 2.5e-5 rad on joint 1);
//! * joint (link-side) torque = `gear_ratio * kt * current_a`.

use robot_model::Puma560;

/// Encoder counts per motor revolution: 1000-line encoders, quadrature x4.
pub const COUNTS_PER_MOTOR_REV: u32 = 4000;

/// Drive and sensor parameters of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisDrive {
    /// Gear ratio G (motor angle = G * joint angle), signed.
    pub gear_ratio: f64,
    /// Encoder counts per motor revolution.
    pub counts_per_motor_rev: u32,
    /// Motor torque constant, N m / A (motor side).
    pub kt_nm_per_a: f64,
    /// Motor current limit (DAC reference saturation), A.
    pub current_limit_a: f64,
    /// Lower joint limit, rad.
    pub q_min_rad: f64,
    /// Upper joint limit, rad.
    pub q_max_rad: f64,
    /// Nominal link-side inertia including the reflected rotor `Jm G^2`, kg m^2 (for
    /// the default tuning; the adaptive controller estimates the actual value).
    pub inertia_nominal_kgm2: f64,
    /// Nominal link-side viscous friction `B G^2`, N m s / rad.
    pub viscous_nominal_nms_per_rad: f64,
    /// Joint angle of the home switch's edge, rad: the switch is active at and above
    /// it. Mounted half an index spacing from the index pulses, so the pulse that
    /// follows the edge is known ([`crate::axis::HomingMethod::HomeSwitchAndIndex`]).
    pub home_switch_rad: f64,
}

/// Chosen motor torque constants per joint, N m / A: the three large PUMA motors
/// 0.26, the three wrist motors 0.09.
pub const PUMA_KT_NM_PER_A: [f64; 6] = [0.26, 0.26, 0.26, 0.09, 0.09, 0.09];
/// Chosen current limits per joint, A (6 A large motors, 2.5 A wrist motors).
pub const PUMA_CURRENT_LIMIT_A: [f64; 6] = [6.0, 6.0, 6.0, 2.5, 2.5, 2.5];
/// Where the home switches sit, rad: near these angles (0.1 rad above the nominal
/// pose, [`PUMA_NOMINAL_Q_RAD`]), at the midpoint between two index pulses.
pub const PUMA_HOME_SWITCH_NEAR_RAD: [f64; 6] = [
    0.1,
    core::f64::consts::FRAC_PI_4 + 0.1,
    -3.0 * core::f64::consts::FRAC_PI_4 + 0.1,
    0.1,
    core::f64::consts::FRAC_PI_4 + 0.1,
    0.1,
];

/// The midpoint between two index pulses (joint angles `2 pi k / G`) nearest `q_rad`.
pub fn between_index_pulses_rad(gear_ratio: f64, q_rad: f64) -> f64 {
    let spacing = 2.0 * core::f64::consts::PI / gear_ratio;
    (libm::floor(q_rad / spacing) + 0.5) * spacing
}

impl AxisDrive {
    /// Drive of PUMA joint `joint` (0..6) with the chosen torque constants and current
    /// limits; the nominal inertia is the diagonal of the mass matrix (with rotor
    /// inertia) at `q_nominal_rad`.
    pub fn puma560(arm: &Puma560, joint: usize, q_nominal_rad: &[f64; 6]) -> Self {
        let m = arm.mass_matrix(q_nominal_rad, true);
        let d = &arm.drives[joint];
        AxisDrive {
            gear_ratio: d.gear_ratio,
            counts_per_motor_rev: COUNTS_PER_MOTOR_REV,
            kt_nm_per_a: PUMA_KT_NM_PER_A[joint],
            current_limit_a: PUMA_CURRENT_LIMIT_A[joint],
            q_min_rad: arm.q_min_rad[joint],
            q_max_rad: arm.q_max_rad[joint],
            inertia_nominal_kgm2: m[(joint, joint)],
            viscous_nominal_nms_per_rad: d.b_nms_per_rad * d.gear_ratio * d.gear_ratio,
            home_switch_rad: between_index_pulses_rad(
                d.gear_ratio,
                PUMA_HOME_SWITCH_NEAR_RAD[joint],
            ),
        }
    }

    /// Joint angle of one encoder count, rad (signed like the gear ratio).
    pub fn rad_per_count(&self) -> f64 {
        2.0 * core::f64::consts::PI / (self.counts_per_motor_rev as f64 * self.gear_ratio)
    }

    /// Joint angle change for a count change, rad.
    pub fn counts_to_rad(&self, counts: i64) -> f64 {
        counts as f64 * self.rad_per_count()
    }

    /// Joint torque for a motor current, N m (link side).
    pub fn current_to_torque_nm(&self, current_a: f64) -> f64 {
        self.gear_ratio * self.kt_nm_per_a * current_a
    }

    /// Motor current for a joint torque, A.
    pub fn torque_to_current_a(&self, torque_nm: f64) -> f64 {
        torque_nm / (self.gear_ratio * self.kt_nm_per_a)
    }

    /// Largest joint torque the current limit allows, N m (positive).
    pub fn torque_limit_nm(&self) -> f64 {
        libm::fabs(self.gear_ratio) * self.kt_nm_per_a * self.current_limit_a
    }
}

/// The nominal pose used for the default tuning: arm bent, elbow up, forearm horizontal.
pub const PUMA_NOMINAL_Q_RAD: [f64; 6] = [
    0.0,
    core::f64::consts::FRAC_PI_4,
    -3.0 * core::f64::consts::FRAC_PI_4,
    0.0,
    core::f64::consts::FRAC_PI_4,
    0.0,
];

/// Drives of all six PUMA joints evaluated at [`PUMA_NOMINAL_Q_RAD`].
pub fn puma560_drives(arm: &Puma560) -> [AxisDrive; 6] {
    core::array::from_fn(|j| AxisDrive::puma560(arm, j, &PUMA_NOMINAL_Q_RAD))
}
