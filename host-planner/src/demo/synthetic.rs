//! The synthetic demo plan (`demo --synthetic STEPS`): a smooth motion of any length,
//! for upload figures at sizes the planned scene does not reach.

use protocol::plan::{Plan, PlanStep, Pose};

/// Shortest duration of the synthetic motion, s: its smooth profile then stays within
/// the joint limits (the wrist's turn of pi/2 peaks at 1.5 (pi/2) / T = 1.18 rad/s and
/// 6 (pi/2) / T^2 = 2.4 rad/s^2).
const MIN_DURATION_S: f32 = 2.0;

/// The synthetic demo plan: `steps` steps 10 ms apart (further apart for fewer than
/// 201 steps, so the motion lasts at least [`MIN_DURATION_S`]).
pub fn demo_plan(steps: usize) -> Plan {
    let n = steps.max(2);
    let dt_s = 0.01f32.max(MIN_DURATION_S / (n - 1) as f32);
    let plan_steps = (0..n)
        .map(|i| {
            let s = i as f32 / (n - 1) as f32;
            // Smooth 0 -> 1 profile (zero velocity at both ends).
            let u = s * s * (3.0 - 2.0 * s);
            let yaw = core::f32::consts::FRAC_PI_2 * u;
            let (sy, cy) = (yaw / 2.0).sin_cos();
            let mut tips = [[0.0; 3]; 3];
            for (k, tip) in tips.iter_mut().enumerate() {
                let a = yaw + k as f32 * 2.0 * core::f32::consts::PI / 3.0;
                *tip = [0.035 * a.cos(), 0.035 * a.sin(), 0.09];
            }
            PlanStep {
                t_s: i as f32 * dt_s,
                object_pose_world: Pose {
                    pos_m: [0.55, 0.0, 0.35 + 0.05 * u],
                    quat_wxyz: [cy, 0.0, 0.0, sy],
                },
                sliding_finger: (i * 3 / n) as u8,
                fingertip_palm_m: tips,
                finger_joints_rad: [[0.2 * u, 0.6 + 0.2 * u, 0.4 - 0.1 * u]; 3],
                arm_joints_rad: [0.1 * u, -0.6, 0.5 + 0.05 * u, 0.0, 0.8, yaw],
            }
        })
        .collect();
    Plan::new(plan_steps)
}
