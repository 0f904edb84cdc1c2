//! Trajectories checked against the joint limits, as the boards will play them.
//!
//! The limits are robot-model's ([`ARM_JOINT_LIMITS`], [`FINGER_JOINT_LIMITS`]); the
//! motion between steps is the trajectory's interpolation
//! ([`protocol::interpolation`]). The planner checks its plan with `check_plan` (feature `std`)
//! before writing it, the host's `upload` and `run` before sending, and every board at
//! commit ([`check_arm`] and [`check_hand`] with the board's configured ranges), so all
//! of them refuse the same plans. A refusal names the first step (in step order) and
//! joint that breaks a limit, which limit, the value and the limit.
//!
//! * **Arm**: every step's angles within range (all steps first), then on each
//!   segment of the spline the angle's extremes, the largest |rate| and the largest
//!   |acceleration| (exact: the acceleration is linear per segment, the rate
//!   quadratic).
//! * **Hand**: every step's finger joint angles within range; the rate on each
//!   interval is the secant of the linear interpolation; the acceleration at an inner
//!   step is the change of rate over the mean of the adjacent intervals. The first and
//!   last rates are checked as velocities only: the tendon controller's reference
//!   shaper takes the hand from rest into the motion and back within its own
//!   acceleration limit (`firmware-tendon` `ControlParams::qdd_max_rad_s2`).

use protocol::content::PlanError;
use protocol::interpolation::{knot_rate, segment_extremes};
use protocol::messages::{LimitKind, NackReason};
use protocol::trajectory::{ARM_AXES_MAX, ArmReader, BoardPart, HandReader, nack_reason};
use robot_model::limits::{ARM_JOINT_LIMITS, FINGER_JOINT_LIMITS, JointLimit};

/// A joint of the system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointId {
    /// PUMA joint index 0..6.
    Arm(u8),
    /// Finger 0..3, finger joint 0..3.
    Finger {
        /// Finger index.
        finger: u8,
        /// Joint of the finger.
        joint: u8,
    },
}

impl JointId {
    /// The joint number of [`NackReason::OutOfLimits`]: the PUMA joint index, or
    /// `3 * finger + joint`.
    pub const fn wire(self) -> u8 {
        match self {
            JointId::Arm(j) => j,
            JointId::Finger { finger, joint } => 3 * finger + joint,
        }
    }
}

impl core::fmt::Display for JointId {
    /// People's numbering: PUMA joints 1..6, fingers 0..3 with joints 1..3 (as the
    /// planner's refusals name them).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            JointId::Arm(j) => write!(f, "arm joint {}", j + 1),
            JointId::Finger { finger, joint } => {
                write!(f, "finger {finger} joint {}", joint + 1)
            }
        }
    }
}

/// The first place a trajectory breaks a joint limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimitViolation {
    /// Step index (0-based); within a segment the step nearest to the peak.
    pub step: u32,
    /// Which joint.
    pub joint: JointId,
    /// Which limit.
    pub kind: LimitKind,
    /// The value found (rad, rad/s or rad/s^2).
    pub value: f64,
    /// The limit it breaks (the range end nearest to it for positions).
    pub limit: f64,
}

impl LimitViolation {
    /// The board's refusal.
    pub const fn nack(&self) -> NackReason {
        NackReason::OutOfLimits {
            step: self.step,
            joint: self.joint.wire(),
            kind: self.kind,
        }
    }
}

impl core::fmt::Display for LimitViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "step {}: {}: {} ",
            self.step,
            self.joint,
            self.kind.name()
        )?;
        let number = |f: &mut core::fmt::Formatter<'_>, v: f64| {
            if libm::fabs(v) < 1e6 {
                write!(f, "{v:.4}")
            } else {
                write!(f, "{v:.3e}")
            }
        };
        number(f, self.value)?;
        match self.kind {
            LimitKind::Position => {
                let side = if self.value < self.limit {
                    "below"
                } else {
                    "above"
                };
                write!(f, " rad is {side} the joint's range, which ends at ")?;
                number(f, self.limit)?;
                f.write_str(" rad")
            }
            LimitKind::Velocity | LimitKind::Acceleration => {
                let unit = if self.kind == LimitKind::Velocity {
                    "rad/s"
                } else {
                    "rad/s^2"
                };
                write!(f, " {unit} exceeds the limit of +-")?;
                number(f, self.limit)?;
                write!(f, " {unit}")
            }
        }
    }
}

/// Why a trajectory is refused: its format, or a limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrajectoryError {
    /// Not valid content of the expected kind.
    Content(PlanError),
    /// Valid, but a step breaks a joint limit.
    Limit(LimitViolation),
}

impl TrajectoryError {
    /// The board's refusal ([`nack_reason`] for content errors).
    pub fn nack(&self) -> NackReason {
        match self {
            TrajectoryError::Content(e) => nack_reason(*e),
            TrajectoryError::Limit(v) => v.nack(),
        }
    }
}

impl From<PlanError> for TrajectoryError {
    fn from(e: PlanError) -> Self {
        TrajectoryError::Content(e)
    }
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TrajectoryError::Content(e) => e.fmt(f),
            TrajectoryError::Limit(v) => v.fmt(f),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TrajectoryError {}

fn position(
    step: u32,
    joint: JointId,
    angle_rad: f64,
    l: &JointLimit,
) -> Result<(), LimitViolation> {
    if l.contains(angle_rad) {
        return Ok(());
    }
    let limit = if angle_rad < l.min_rad {
        l.min_rad
    } else {
        l.max_rad
    };
    Err(LimitViolation {
        step,
        joint,
        kind: LimitKind::Position,
        value: angle_rad,
        limit,
    })
}

fn bounded(
    step: u32,
    joint: JointId,
    kind: LimitKind,
    value: f64,
    limit: f64,
) -> Result<(), LimitViolation> {
    if libm::fabs(value) <= limit {
        Ok(())
    } else {
        Err(LimitViolation {
            step,
            joint,
            kind,
            value,
            limit,
        })
    }
}

#[derive(Clone, Copy)]
struct Knot {
    t_s: f64,
    q_rad: [f64; ARM_AXES_MAX],
}

/// Check an arm trajectory: its format and joints (`protocol::trajectory::check_arm`),
/// then its spline against `limits`, one per joint of the trajectory in step order
/// (`limits[i]` for joint `first_joint + i`).
pub fn check_arm(
    bytes: &[u8],
    first_joint: u8,
    joint_count: u8,
    limits: &[JointLimit],
) -> Result<(), TrajectoryError> {
    protocol::trajectory::check_arm(bytes, first_joint, joint_count)?;
    let n = (joint_count as usize).min(ARM_AXES_MAX);
    let limits = limits.get(..n).ok_or(PlanError::BadJoints)?;
    let reader = ArmReader::new(bytes)?;
    let count = reader.step_count();
    let joint = |i: usize| JointId::Arm(first_joint + i as u8);
    // Window over the steps: the segment a -> b needs the rates at a and b, i.e. the
    // steps before a and after b.
    let mut steps = reader.steps().map(|s| {
        s.map(|s| Knot {
            t_s: s.t_s as f64,
            q_rad: core::array::from_fn(|i| s.joints_rad.get(i).map_or(0.0, |&q| q as f64)),
        })
    });
    let mut next = || steps.next().transpose();
    let mut prev: Option<Knot> = None;
    let mut a = next()?.ok_or(PlanError::Empty)?;
    let mut b = next()?;
    let mut after = if b.is_some() { next()? } else { None };
    // Every step's angles first, so a bad step is named itself rather than the
    // spline's swing towards it.
    for (k, step) in reader.steps().enumerate() {
        let step = step?;
        for ((i, l), &q) in limits.iter().enumerate().zip(step.joints_rad.iter()) {
            position(k as u32, joint(i), q as f64, l).map_err(TrajectoryError::Limit)?;
        }
    }
    for k in 0..count {
        let Some(bk) = b else { break };
        let h = bk.t_s - a.t_s;
        for (i, l) in limits.iter().enumerate() {
            let va = prev.map_or(0.0, |p| knot_rate(p.t_s, p.q_rad[i], bk.t_s, bk.q_rad[i]));
            let vb = after.map_or(0.0, |n| knot_rate(a.t_s, a.q_rad[i], n.t_s, n.q_rad[i]));
            let x = segment_extremes(a.q_rad[i], va, bk.q_rad[i], vb, h);
            let at = |s: f64| if s < 0.5 { k } else { k + 1 };
            let j = joint(i);
            position(at(x.q_min.s), j, x.q_min.value, l)
                .and_then(|_| position(at(x.q_max.s), j, x.q_max.value, l))
                .and_then(|_| {
                    bounded(
                        at(x.qd.s),
                        j,
                        LimitKind::Velocity,
                        x.qd.value,
                        l.velocity_max_rad_s,
                    )
                })
                .and_then(|_| {
                    bounded(
                        at(x.qdd.s),
                        j,
                        LimitKind::Acceleration,
                        x.qdd.value,
                        l.accel_max_rad_s2,
                    )
                })
                .map_err(TrajectoryError::Limit)?;
        }
        prev = Some(a);
        a = bk;
        b = after;
        after = if b.is_some() { next()? } else { None };
    }
    Ok(())
}

/// Check a hand trajectory: its format, then the finger joint angles against `limits`
/// (the same for every finger).
pub fn check_hand(bytes: &[u8], limits: &[JointLimit; 3]) -> Result<(), TrajectoryError> {
    protocol::trajectory::check_hand(bytes)?;
    let reader = HandReader::new(bytes)?;
    let joint = |f: usize, j: usize| JointId::Finger {
        finger: f as u8,
        joint: j as u8,
    };
    // The previous step, and the rate and duration of the interval that ends there.
    let mut previous: Option<(f64, [[f64; 3]; 3])> = None;
    let mut before: Option<([[f64; 3]; 3], f64)> = None;
    for (k, step) in reader.steps().enumerate() {
        let step = step?;
        let k = k as u32;
        let t = step.t_s as f64;
        let q: [[f64; 3]; 3] = step.finger_joints_rad.map(|f| f.map(f64::from));
        for (f, qf) in q.iter().enumerate() {
            for (j, l) in limits.iter().enumerate() {
                position(k, joint(f, j), qf[j], l).map_err(TrajectoryError::Limit)?;
            }
        }
        if let Some((t0, q0)) = previous {
            let h = t - t0;
            let mut rate = [[0.0f64; 3]; 3];
            for (f, rf) in rate.iter_mut().enumerate() {
                for (j, l) in limits.iter().enumerate() {
                    rf[j] = (q[f][j] - q0[f][j]) / h;
                    bounded(
                        k,
                        joint(f, j),
                        LimitKind::Velocity,
                        rf[j],
                        l.velocity_max_rad_s,
                    )
                    .map_err(TrajectoryError::Limit)?;
                    if let Some((rate_before, h_before)) = before {
                        let accel = (rf[j] - rate_before[f][j]) / (0.5 * (h_before + h));
                        bounded(
                            k - 1,
                            joint(f, j),
                            LimitKind::Acceleration,
                            accel,
                            l.accel_max_rad_s2,
                        )
                        .map_err(TrajectoryError::Limit)?;
                    }
                }
            }
            before = Some((rate, h));
        }
        previous = Some((t, q));
    }
    Ok(())
}

/// The standard limits of a board's joints (robot-model's; a board may have narrowed
/// its position ranges by parameter).
pub fn arm_limits(first_joint: u8, joint_count: u8) -> &'static [JointLimit] {
    let first = (first_joint as usize).min(ARM_JOINT_LIMITS.len());
    let end = (first + joint_count as usize).min(ARM_JOINT_LIMITS.len());
    &ARM_JOINT_LIMITS[first..end]
}

/// Check the content uploaded to a board executing `part` against the standard
/// limits: what the host checks before sending.
pub fn check_part(bytes: &[u8], part: BoardPart) -> Result<(), TrajectoryError> {
    match part {
        BoardPart::Arm {
            first_joint,
            joint_count,
        } => check_arm(
            bytes,
            first_joint,
            joint_count,
            arm_limits(first_joint, joint_count),
        ),
        BoardPart::Hand => check_hand(bytes, &FINGER_JOINT_LIMITS),
    }
}

/// A whole plan refused for one board's part.
#[cfg(feature = "std")]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanLimitError {
    /// The board whose part is refused.
    pub board: &'static crate::Board,
    /// Why.
    pub error: TrajectoryError,
}

#[cfg(feature = "std")]
impl core::fmt::Display for PlanLimitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.board.name, self.error)
    }
}

#[cfg(feature = "std")]
impl std::error::Error for PlanLimitError {}

/// Check every board's part of a whole plan, in roster order, exactly as the boards
/// will at commit (with their standard limits).
#[cfg(feature = "std")]
pub fn check_plan(plan: &protocol::plan::Plan) -> Result<(), PlanLimitError> {
    for board in &crate::BOARDS {
        let refuse = |error| PlanLimitError { board, error };
        let bytes = plan
            .split(board.part())
            .map_err(|e| refuse(TrajectoryError::Content(e)))?;
        check_part(&bytes, board.part()).map_err(refuse)?;
    }
    Ok(())
}
