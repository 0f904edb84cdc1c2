//! A plan between its steps, as the boards play it: the arm joints on the ARC
//! boards' Hermite spline (`protocol::interpolation`, Catmull-Rom rates, at rest at
//! the first and last step), the finger joints linearly (the tendon controller moves
//! the fingertips linearly between steps; the joints follow to second order), the
//! object pose linearly in position and normalised-linearly in orientation. The palm
//! is the arm's forward kinematics. [`crate::slip`] measures slip and [`crate::sweep`]
//! checks collisions on this motion.

use protocol::interpolation::{hermite, knot_rate};
use protocol::plan::{Plan, PlanStep};
use robot_model::Pose;

use crate::geometry::Vec3;
use crate::scene::Scene;

/// The system at one instant of a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Played {
    /// Arm joints, rad.
    pub arm_q_rad: [f64; 6],
    /// Finger joints, rad.
    pub finger_q_rad: [[f64; 3]; 3],
    /// Object pose in world.
    pub object_world: Pose,
}

impl Played {
    /// The palm in world: the arm's forward kinematics.
    pub fn palm_world(&self, scene: &Scene) -> Pose {
        scene.arm_base_world.compose(&scene.arm.fk(&self.arm_q_rad))
    }
}

/// The motion of a plan's steps.
pub struct Playback<'a> {
    steps: &'a [PlanStep],
    arm_spline: bool,
}

impl<'a> Playback<'a> {
    /// The motion of `plan` as the boards play it.
    pub fn new(plan: &'a Plan) -> Self {
        Playback {
            steps: &plan.steps,
            arm_spline: true,
        }
    }

    /// The motion of `plan` with the arm joints, too, interpolated linearly: the
    /// plan's own motion between its steps, without the difference between the arm's
    /// spline and the fingers' linear steps.
    pub fn linear(plan: &'a Plan) -> Self {
        Playback {
            steps: &plan.steps,
            arm_spline: false,
        }
    }

    /// Number of segments (steps - 1).
    pub fn segments(&self) -> usize {
        self.steps.len().saturating_sub(1)
    }

    /// Plan time of step `k`, s.
    pub fn t_s(&self, k: usize) -> f64 {
        f64::from(self.steps[k].t_s)
    }

    /// The spline rate of arm joint `j` at step `k`.
    fn arm_rate(&self, k: usize, j: usize) -> f64 {
        if k == 0 || k + 1 >= self.steps.len() {
            return 0.0;
        }
        let (p, n) = (&self.steps[k - 1], &self.steps[k + 1]);
        knot_rate(
            f64::from(p.t_s),
            f64::from(p.arm_joints_rad[j]),
            f64::from(n.t_s),
            f64::from(n.arm_joints_rad[j]),
        )
    }

    /// The system on segment `k` (steps `k` to `k + 1`) at `s` in [0, 1]; at step `k`
    /// for `s = 0` (and for the last step, whatever `s`).
    pub fn at(&self, k: usize, s: f64) -> Played {
        let a = &self.steps[k.min(self.steps.len() - 1)];
        let Some(b) = self.steps.get(k + 1) else {
            return lerp(a, a, 0.0, a.arm_joints_rad.map(f64::from));
        };
        let h = f64::from(b.t_s - a.t_s);
        let arm = core::array::from_fn(|j| {
            let (qa, qb) = (
                f64::from(a.arm_joints_rad[j]),
                f64::from(b.arm_joints_rad[j]),
            );
            if !self.arm_spline {
                qa + (qb - qa) * s
            } else if h > 0.0 {
                hermite(qa, self.arm_rate(k, j), qb, self.arm_rate(k + 1, j), h, s).0
            } else {
                qb
            }
        });
        lerp(a, b, s, arm)
    }

    /// The system at plan time `t_s` (clamped to the plan).
    pub fn at_time(&self, t_s: f64) -> Played {
        let k = self
            .steps
            .iter()
            .position(|st| f64::from(st.t_s) > t_s)
            .unwrap_or(self.steps.len() - 1)
            .max(1)
            - 1;
        if k + 1 >= self.steps.len() {
            return self.at(k, 0.0);
        }
        let span = self.t_s(k + 1) - self.t_s(k);
        let s = if span > 0.0 {
            ((t_s - self.t_s(k)) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.at(k, s)
    }
}

/// Fingers and object between `a` and `b` at `s`, with the arm at `arm`.
fn lerp(a: &PlanStep, b: &PlanStep, s: f64, arm: [f64; 6]) -> Played {
    let lerp = |x: f32, y: f32| f64::from(x) + (f64::from(y) - f64::from(x)) * s;
    let finger_q_rad = core::array::from_fn(|f| {
        core::array::from_fn(|j| lerp(a.finger_joints_rad[f][j], b.finger_joints_rad[f][j]))
    });
    let (qa, qb) = (a.object_pose_world.quat_wxyz, b.object_pose_world.quat_wxyz);
    let sign = if (0..4).map(|i| qa[i] * qb[i]).sum::<f32>() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let q = nalgebra::Quaternion::new(
        lerp(qa[0], sign * qb[0]),
        lerp(qa[1], sign * qb[1]),
        lerp(qa[2], sign * qb[2]),
        lerp(qa[3], sign * qb[3]),
    );
    let pos = Vec3::from(core::array::from_fn(|i| {
        lerp(a.object_pose_world.pos_m[i], b.object_pose_world.pos_m[i])
    }));
    Played {
        arm_q_rad: arm,
        finger_q_rad,
        object_world: crate::geometry::pose::from_quaternion(
            &nalgebra::UnitQuaternion::from_quaternion(q),
            pos,
        ),
    }
}
