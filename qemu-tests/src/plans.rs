//! Plans for upload tests: smooth, valid, and distinct per `seed`. The tests upload
//! each board its part (`Plan::split` with the board's part from host-planner's
//! roster), never the whole plan to a board with a control application.

use protocol::NodeId;
use protocol::auth::{SigningKey, seal};
use protocol::messages::BulkTarget;
use protocol::plan::{Plan, PlanStep, Pose};

/// `content` (an encoded plan or a board's part) sealed for `node` with upload
/// `counter` and the development key, which the images accept by default.
pub fn sealed(node: NodeId, counter: u32, content: &[u8]) -> Vec<u8> {
    seal(&SigningKey::dev(), BulkTarget::Plan, node, counter, content).expect("counter and node")
}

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

/// A plan whose fingertip targets follow the joint path `q_of_t` (finger joint angles,
/// rad, as a function of time, s) through the hand's forward kinematics: feasible by
/// construction. `dur_s` long, a step every `dt_s`.
pub fn finger_plan(dur_s: f64, dt_s: f64, q_of_t: impl Fn(f64) -> [[f64; 3]; 3]) -> Plan {
    let hand = robot_model::Hand::new(robot_model::HandParams::default()).expect("default hand");
    let n = (dur_s / dt_s).round() as usize;
    Plan::new(
        (0..=n)
            .map(|i| {
                let t = i as f64 * dt_s;
                let q = q_of_t(t);
                let tips: [[f32; 3]; 3] = core::array::from_fn(|f| {
                    let p = hand.tip_palm_m(f, &q[f]).expect("finger index");
                    [p.x as f32, p.y as f32, p.z as f32]
                });
                PlanStep {
                    t_s: t as f32,
                    object_pose_world: Pose::IDENTITY,
                    sliding_finger: protocol::plan::NO_SLIDING_FINGER,
                    fingertip_palm_m: tips,
                    finger_joints_rad: q.map(|qf| qf.map(|v| v as f32)),
                    arm_joints_rad: [0.0; 6],
                }
            })
            .collect(),
    )
}

/// A plan that moves PUMA joints 1-4 from `q0_rad` by `amp_rad` along a cosine
/// profile in `t_move_s`, then holds until `t_total_s` (steps 10 ms apart); joints 5-6
/// stay at `q0_rad`.
pub fn arm_plan(q0_rad: [f64; 6], amp_rad: [f64; 4], t_move_s: f64, t_total_s: f64) -> Plan {
    let n = (t_total_s / 0.01).round() as usize + 1;
    Plan::new(
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                PlanStep {
                    t_s: t as f32,
                    object_pose_world: Pose::IDENTITY,
                    sliding_finger: protocol::plan::NO_SLIDING_FINGER,
                    fingertip_palm_m: [[0.0; 3]; 3],
                    finger_joints_rad: [[0.0; 3]; 3],
                    arm_joints_rad: core::array::from_fn(|j| {
                        arm_plan_q(q0_rad, amp_rad, t_move_s, j, t) as f32
                    }),
                }
            })
            .collect(),
    )
}

/// The continuous joint motion [`arm_plan`] samples, rad.
pub fn arm_plan_q(q0_rad: [f64; 6], amp_rad: [f64; 4], t_move_s: f64, j: usize, t_s: f64) -> f64 {
    if j >= 4 {
        return q0_rad[j];
    }
    let s = (t_s / t_move_s).clamp(0.0, 1.0);
    q0_rad[j] + amp_rad[j] * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
}
