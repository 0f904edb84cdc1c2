//! Plans derived from a plan for runs that continue or undo one: the way back, and the
//! rest of a stopped plan from where the boards stopped.

use protocol::plan::{Plan, PlanStep};

use super::error::RunError;

/// `plan` backwards, from its last step to its first with the same timing: the motion
/// that takes the system from the plan's end back to its start.
pub fn reversed_plan(plan: &Plan) -> Plan {
    let end_s = plan.steps.last().map_or(0.0, |s| s.t_s);
    Plan::new(
        plan.steps
            .iter()
            .rev()
            .map(|s| PlanStep {
                t_s: end_s - s.t_s,
                ..*s
            })
            .collect(),
    )
}

/// The rest of `plan` after a stop at plan time `at_s`, retimed to start at 0: first
/// the planned state at `at_s` (joints, fingertips and object position interpolated
/// linearly between the neighbouring steps, as the boards interpolate their references;
/// the orientation normalised-linearly), then the later steps. The boards stopped with
/// a short ramp from that state, so the resumed plan starts where they are.
pub fn resume_plan(plan: &Plan, at_s: f64) -> Result<Plan, RunError> {
    let duration_s = f64::from(plan.header.duration_s);
    if !(0.0..duration_s).contains(&at_s) {
        return Err(RunError::Option(format!(
            "resume time {at_s} s is outside the plan (0 to {duration_s} s, end excluded)"
        )));
    }
    if plan.steps.len() < 2 {
        return Err(RunError::Option(
            "a plan of one step has no motion to resume".into(),
        ));
    }
    let next = plan
        .steps
        .iter()
        .position(|s| f64::from(s.t_s) > at_s)
        .unwrap_or(plan.steps.len() - 1)
        .max(1);
    let (a, b) = (&plan.steps[next - 1], &plan.steps[next]);
    let span_s = f64::from(b.t_s - a.t_s);
    let w = if span_s > 0.0 {
        ((at_s - f64::from(a.t_s)) / span_s).clamp(0.0, 1.0) as f32
    } else {
        0.0
    };
    let lerp = |x: f32, y: f32| x + (y - x) * w;
    let lerp3 = |x: [f32; 3], y: [f32; 3]| [0, 1, 2].map(|i| lerp(x[i], y[i]));
    let mut quat = [0, 1, 2, 3].map(|i| {
        // Same hemisphere, so the blend takes the short way.
        let sign = if a
            .object_pose_world
            .quat_wxyz
            .iter()
            .zip(&b.object_pose_world.quat_wxyz)
            .map(|(p, q)| p * q)
            .sum::<f32>()
            < 0.0
        {
            -1.0
        } else {
            1.0
        };
        lerp(
            a.object_pose_world.quat_wxyz[i],
            sign * b.object_pose_world.quat_wxyz[i],
        )
    });
    let norm = quat.iter().map(|q| q * q).sum::<f32>().sqrt();
    if norm > 0.0 {
        quat = quat.map(|q| q / norm);
    }
    let now = protocol::plan::PlanStep {
        t_s: 0.0,
        object_pose_world: protocol::plan::Pose {
            pos_m: lerp3(a.object_pose_world.pos_m, b.object_pose_world.pos_m),
            quat_wxyz: quat,
        },
        sliding_finger: a.sliding_finger,
        fingertip_palm_m: [0, 1, 2].map(|f| lerp3(a.fingertip_palm_m[f], b.fingertip_palm_m[f])),
        finger_joints_rad: [0, 1, 2].map(|f| lerp3(a.finger_joints_rad[f], b.finger_joints_rad[f])),
        arm_joints_rad: [0, 1, 2, 3, 4, 5].map(|j| lerp(a.arm_joints_rad[j], b.arm_joints_rad[j])),
    };
    let at = at_s as f32;
    let later = plan.steps[next..]
        .iter()
        .filter(|s| s.t_s - at > 1e-6)
        .map(|s| protocol::plan::PlanStep {
            t_s: s.t_s - at,
            ..*s
        });
    Ok(Plan::new(std::iter::once(now).chain(later).collect()))
}
