//! Joint limits on the tendon controller: the commit check refuses a hand trajectory
//! outside the fingers' limits with a nack naming the step and joint, and a step the
//! hand cannot realise at run time latches a fault and ends the run aborted, not
//! `Done`.

mod common;

use common::*;
use protocol::Message;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, Faults, LimitKind, NackReason, NmtCommand,
};
use robot_model::FINGER_JOINT_LIMITS;

fn refusal(r: Result<(), host_link::LinkError>) -> NackReason {
    let e = r.expect_err("expected a refusal");
    e.refusal()
        .unwrap_or_else(|| panic!("refused for another cause: {e}"))
}

/// A slow, feasible finger motion (rates at most 0.2 rad/s).
fn slow(t: f64) -> [[f64; 3]; 3] {
    [[0.1 * t, 0.5 + 0.2 * t, 0.6 - 0.1 * t]; 3]
}

#[test]
fn a_hand_trajectory_outside_the_finger_limits_is_refused_naming_step_and_joint() {
    let mut rig = NodeRig::new(slow(0.0), 0);
    rig.run_us(50_000);
    let good = plan_from_joint_path(0.5, 0.01, slow)
        .hand_trajectory()
        .encode()
        .unwrap();
    rig.upload(&good);

    // 1e30 rad on finger 1's distal joint (wire joint 3 * 1 + 2) at step 5.
    let mut plan = plan_from_joint_path(0.5, 0.01, slow);
    plan.steps[5].finger_joints_rad[1][2] = 1e30;
    let r = refusal(rig.try_upload(&plan.hand_trajectory().encode().unwrap()));
    assert_eq!(
        r,
        NackReason::OutOfLimits {
            step: 5,
            joint: 5,
            kind: LimitKind::Position
        }
    );

    // Finger 2's proximal flexion at 3 rad/s from t = 0.2 s (limit 2 rad/s): the
    // interval ending at step 21 is the first too fast.
    let fast = plan_from_joint_path(0.5, 0.01, |t| {
        let mut q = slow(t);
        q[2][1] = 0.5 + 3.0 * (t - 0.2).max(0.0);
        q
    });
    let r = refusal(rig.try_upload(&fast.hand_trajectory().encode().unwrap()));
    assert_eq!(
        r,
        NackReason::OutOfLimits {
            step: 21,
            joint: 7,
            kind: LimitKind::Velocity
        }
    );
    assert_eq!(FINGER_JOINT_LIMITS[1].velocity_max_rad_s, 2.0);

    // Finger 0's abduction turns back and forth at 1 rad/s every step: the rate
    // changes by 2 rad/s in 10 ms, 200 rad/s^2 at step 1 (limit 40).
    let shaking = plan_from_joint_path(0.5, 0.01, |t| {
        let mut q = slow(t);
        let k = (t / 0.01).round() as i64;
        q[0][0] = if k % 2 == 1 { 0.01 } else { 0.0 };
        q
    });
    let r = refusal(rig.try_upload(&shaking.hand_trajectory().encode().unwrap()));
    assert_eq!(
        r,
        NackReason::OutOfLimits {
            step: 1,
            joint: 0,
            kind: LimitKind::Acceleration
        }
    );
    assert_eq!(rig.node.plan(), Some(&good[..]));
    assert!(rig.node.faults().is_empty(), "{:?}", rig.node.faults());
}

/// Fingertip targets are the hand's trajectory; its joint angles only pick the IK
/// branch. A tip out of the finger's reach passes the commit check (its joint hints
/// are within limits) and is caught at run time: `PLAN_INVALID`, safe state, aborted.
#[test]
fn an_unreachable_step_at_run_time_faults_and_the_run_is_not_done() {
    let mut rig = NodeRig::new(slow(0.0), 0);
    rig.run_us(50_000);
    let mut plan = plan_from_joint_path(0.5, 0.01, slow);
    for s in &mut plan.steps[25..] {
        s.fingertip_palm_m[1] = [0.0, 0.0, 0.5];
    }
    rig.upload(&plan.hand_trajectory().encode().unwrap());
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(200_000);
    assert_eq!(rig.node.drive(), DriveState::Enabled);
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: rig.tick + 5,
    }));
    rig.run_us(1_000_000);
    assert!(
        rig.node.faults().contains(Faults::PLAN_INVALID),
        "{:?}",
        rig.node.faults()
    );
    assert_eq!(rig.node.drive(), DriveState::Fault);
    let states: Vec<ExecState> = rig.exec_status().iter().map(|(_, s)| s.state).collect();
    assert!(!states.contains(&ExecState::Done), "{states:?}");
    assert_eq!(rig.node.app().player().state(), ExecState::Aborted);
}
