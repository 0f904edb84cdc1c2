//! Plans for upload tests: smooth, valid, and distinct per `seed`.

use protocol::plan::{Plan, PlanStep, Pose};

/// A valid plan of `steps` steps 10 ms apart; `seed` changes the content.
pub fn test_plan(steps: usize, seed: f32) -> Plan {
    Plan::new(
        (0..steps)
            .map(|i| {
                let t = i as f32 * 0.01;
                PlanStep {
                    t_s: t,
                    object_pose_world: Pose {
                        pos_m: [0.5, seed, 0.3 + t],
                        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                    },
                    sliding_finger: (i % 3) as u8,
                    fingertip_palm_m: [[0.03, 0.01 * t, 0.09]; 3],
                    finger_joints_rad: [[0.1, 0.5 + t, 0.4]; 3],
                    arm_joints_rad: [0.0, -0.6, 0.9, 0.0, 0.8 + t, seed],
                }
            })
            .collect(),
    )
}
