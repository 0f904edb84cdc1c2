//! Joint limits of the arm and the fingers: position range, fastest planned velocity
//! and acceleration, one definition for the planner, the host's upload check and the
//! boards' commit check (`topology::limits` checks trajectories against them).
//!
//! * **Positions**: the PUMA 560 ranges are those tabulated in `puma560.md` (Corke's
//!   `DH.Puma560`); the finger ranges are the hand's design (abduction +-30 deg,
//!   flexion -10..90 deg and -30..110 deg).
//! * **Velocities and accelerations** are this system's operating limits for planned
//!   motion, not catalogue maxima. Arm velocities stay at least 0.5 rad/s below the
//!   ARC axis loop's velocity reference clamp (2 rad/s, `firmware-arc` `AxisLimits`),
//!   which leaves room for position feedback. Arm accelerations leave at least a fifth
//!   of each drive's peak torque for gravity, friction and feedback at the largest
//!   link-side inertia of the workspace. Finger limits stay below the tendon
//!   controller's reference shaper (3 rad/s, 60 rad/s^2). `firmware-arc` and
//!   `firmware-tendon` test these relations against their drive models.

/// Limits of one joint. Angles in rad, rates in rad/s, accelerations in rad/s^2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Lowest angle, rad.
    pub min_rad: f64,
    /// Highest angle, rad.
    pub max_rad: f64,
    /// Largest planned |velocity|, rad/s.
    pub velocity_max_rad_s: f64,
    /// Largest planned |acceleration|, rad/s^2.
    pub accel_max_rad_s2: f64,
}

impl JointLimit {
    /// Whether `angle_rad` is finite and within `[min_rad, max_rad]`.
    pub fn contains(&self, angle_rad: f64) -> bool {
        angle_rad >= self.min_rad && angle_rad <= self.max_rad
    }

    /// The same limit with its position range narrowed to a board's configured
    /// `min_rad ..= max_rad`: a configured range can narrow the joint's, never widen it.
    pub fn narrowed_to(self, min_rad: f64, max_rad: f64) -> JointLimit {
        JointLimit {
            min_rad: self.min_rad.max(min_rad),
            max_rad: self.max_rad.min(max_rad),
            ..self
        }
    }
}

const fn limit(
    min_rad: f64,
    max_rad: f64,
    velocity_max_rad_s: f64,
    accel_max_rad_s2: f64,
) -> JointLimit {
    JointLimit {
        min_rad,
        max_rad,
        velocity_max_rad_s,
        accel_max_rad_s2,
    }
}

/// The PUMA 560's joints 1..6 (indices 0..6).
// Position limits exactly as tabulated (0.785398, not FRAC_PI_4).
#[allow(clippy::approx_constant)]
pub const ARM_JOINT_LIMITS: [JointLimit; 6] = [
    limit(-2.792527, 2.792527, 1.0, 10.0),
    limit(-0.785398, 3.926991, 1.0, 10.0),
    limit(-3.926991, 0.785398, 1.0, 10.0),
    limit(-1.919862, 2.967060, 1.5, 60.0),
    limit(-1.745329, 1.745329, 1.5, 60.0),
    limit(-4.642576, 4.642576, 1.5, 60.0),
];

/// The tendon tension range the hand is specified for, N (lowest, highest): the
/// lowest keeps every tendon taut on its pulleys, the highest is the most a tendon
/// drive is asked to pull. A board may be told to keep a narrower range, never a
/// wider one.
pub const TENDON_TENSION_RANGE_N: (f64, f64) = (2.0, 100.0);

/// The three joints of every finger (abduction, proximal and distal flexion).
pub const FINGER_JOINT_LIMITS: [JointLimit; 3] = [
    limit(-30.0f64.to_radians(), 30.0f64.to_radians(), 2.0, 40.0),
    limit(-10.0f64.to_radians(), 90.0f64.to_radians(), 2.0, 40.0),
    limit(-30.0f64.to_radians(), 110.0f64.to_radians(), 2.0, 40.0),
];
