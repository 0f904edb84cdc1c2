//! # test-fixtures: synthetic plans and sealed uploads for tests
//!
//! The plans the host tests (firmware-arc, firmware-tendon, host-link) and the QEMU
//! suites (qemu-tests) upload: valid by construction, each a pure function of its
//! arguments, so a test and the board it drives see the same steps. They are whole
//! plans; a test uploads each board its part (`Plan::split`).
//!
//! Dev only (`publish = false`, std): protocol's own tests cannot use it (it depends
//! on protocol) and build their plans themselves.

use protocol::NodeId;
use protocol::auth::{SigningKey, seal};
use protocol::messages::BulkTarget;
use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanStep, Pose};

/// Time between the steps of the sampled plans, s.
pub const STEP_S: f64 = 0.01;

/// `content` (an encoded plan or a board's part) sealed for `node` with upload
/// `counter` and the development key, which the boards accept by default.
pub fn sealed(node: NodeId, counter: u32, content: &[u8]) -> Vec<u8> {
    seal(&SigningKey::dev(), BulkTarget::Plan, node, counter, content).expect("counter and node")
}

/// A plan of `steps` steps at `t = i * 10 ms` (f32), step `i` made by `step(i, t)`.
fn sampled_every_10ms(steps: usize, step: impl Fn(usize, f32) -> PlanStep) -> Plan {
    Plan::new((0..steps).map(|i| step(i, i as f32 * 0.01)).collect())
}

/// A valid plan of `steps` steps 10 ms apart, within every joint limit for any length
/// (`seed` within arm joint 6's range); `seed` changes the content (object position,
/// wrist joint), every field moves with time and the sliding finger cycles.
pub fn test_plan(steps: usize, seed: f32) -> Plan {
    sampled_every_10ms(steps, |i, t| PlanStep {
        t_s: t,
        object_pose_world: Pose {
            pos_m: [0.5, seed, 0.3 + t],
            quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        },
        sliding_finger: (i % 3) as u8,
        fingertip_palm_m: [[0.03, 0.01 * t, 0.09]; 3],
        finger_joints_rad: [[0.1, 0.5 + 0.1 * t.sin(), 0.4]; 3],
        arm_joints_rad: [0.0, -0.6, 0.5, 0.0, 0.8 + 0.1 * t.sin(), seed],
    })
}

/// A valid plan of `steps` steps 10 ms apart, within every joint limit, whose object
/// rises slowly, fingertips and finger joints move with time and the sliding finger
/// cycles: host-link's upload content.
pub fn upload_plan(steps: usize) -> Plan {
    sampled_every_10ms(steps, |i, t| PlanStep {
        t_s: t,
        object_pose_world: Pose {
            pos_m: [0.5, 0.0, 0.3 + 0.01 * t],
            quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        },
        sliding_finger: (i % 3) as u8,
        fingertip_palm_m: [[0.01 * t, 0.02, 0.1]; 3],
        finger_joints_rad: [[0.1, 0.2 + 0.1 * t.sin(), 0.3]; 3],
        arm_joints_rad: [0.0, 0.5, -0.5, 0.0, 0.1 * t.sin(), 0.0],
    })
}

/// A plan whose fingertip targets follow the joint path `q_of_t` (finger joint angles,
/// rad, as a function of time, s) through the hand's forward kinematics: feasible by
/// construction. `dur_s` long, a step every `dt_s`; the arm stays at zero.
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
                    sliding_finger: NO_SLIDING_FINGER,
                    fingertip_palm_m: tips,
                    finger_joints_rad: q.map(|qf| qf.map(|v| v as f32)),
                    arm_joints_rad: [0.0; 6],
                }
            })
            .collect(),
    )
}

/// A plan of the arm alone: joint `j` at `q_of(j, t)` rad, a step every 10 ms
/// ([`STEP_S`]) from 0 to `t_total_s`; the hand stays at zero.
pub fn arm_path_plan(t_total_s: f64, q_of: impl Fn(usize, f64) -> f64) -> Plan {
    Plan::new(
        (0..=(t_total_s / STEP_S).round() as usize)
            .map(|i| {
                let t = i as f64 * STEP_S;
                PlanStep {
                    t_s: t as f32,
                    object_pose_world: Pose::IDENTITY,
                    sliding_finger: NO_SLIDING_FINGER,
                    fingertip_palm_m: [[0.0; 3]; 3],
                    finger_joints_rad: [[0.0; 3]; 3],
                    arm_joints_rad: core::array::from_fn(|j| q_of(j, t) as f32),
                }
            })
            .collect(),
    )
}

/// A plan that moves PUMA joints 1-4 from `q0_rad` by `amp_rad` along a cosine
/// profile in `t_move_s`, then holds until `t_total_s` (steps 10 ms apart); joints 5-6
/// stay at `q0_rad` ([`arm_plan_q`]).
pub fn arm_plan(q0_rad: [f64; 6], amp_rad: [f64; 4], t_move_s: f64, t_total_s: f64) -> Plan {
    arm_path_plan(t_total_s, |j, t| {
        arm_plan_q(q0_rad, amp_rad, t_move_s, j, t)
    })
}

/// The continuous joint motion [`arm_plan`] samples, rad: joint `j` at `t_s`.
pub fn arm_plan_q(q0_rad: [f64; 6], amp_rad: [f64; 4], t_move_s: f64, j: usize, t_s: f64) -> f64 {
    if j >= 4 {
        return q0_rad[j];
    }
    let s = (t_s / t_move_s).clamp(0.0, 1.0);
    q0_rad[j] + amp_rad[j] * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fixture_is_a_valid_plan_with_the_steps_it_names() {
        let arm = arm_plan(
            [0.0, -0.5, 0.5, 0.0, 0.3, 0.0],
            [0.1, 0.2, -0.1, 0.3],
            0.5,
            1.0,
        );
        // 0 .. 1.0 s inclusive, 10 ms apart; the joints arrive at q0 + amp and hold.
        assert_eq!(arm.steps.len(), 101);
        let last = arm.steps.last().unwrap();
        assert_eq!(last.t_s, 1.0);
        assert_eq!(last.arm_joints_rad[1], (-0.5f64 + 0.2) as f32);
        assert_eq!(last.arm_joints_rad[4], 0.3);
        let fingers = finger_plan(0.2, 0.01, |t| [[0.1 + 0.2 * t, 0.5, 0.4]; 3]);
        assert_eq!(fingers.steps.len(), 21);
        for plan in [
            test_plan(50, 0.5),
            test_plan(2000, -0.5),
            upload_plan(300),
            arm,
            fingers,
        ] {
            let bytes = plan.encode().unwrap();
            assert_eq!(protocol::plan::validate(&bytes), Ok(()));
            assert_eq!(topology::limits::check_plan(&plan), Ok(()));
            assert_eq!(Plan::decode(&bytes).unwrap(), plan);
        }
        let node = NodeId::new(5).unwrap();
        let content = test_plan(3, 0.0).encode().unwrap();
        let upload = sealed(node, 7, &content);
        let opened = protocol::auth::open(
            &protocol::auth::DEV_PUBLIC_KEY,
            BulkTarget::Plan,
            node,
            6,
            &upload,
        )
        .unwrap();
        assert_eq!((opened.payload, opened.counter), (&content[..], 7));
    }
}
