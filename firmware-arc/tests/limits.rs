//! Joint limits on an ARC board: the commit check refuses a trajectory outside them
//! with a nack that names the step and joint, and a step outside the axis's range at
//! run time latches a fault and ends the run aborted, never `Done`. The expected steps
//! come from the analytic motion of the cosine profile, not from the check itself.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use firmware_arc::app::ArcConfig;
use firmware_arc::axis::{AxisLimits, HomingMethod};
use firmware_arc::drive::{AxisDrive, PUMA_NOMINAL_Q_RAD};
use protocol::Message;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, Faults, LimitKind, NackReason, NmtCommand, ParamId,
    ParamRequest, ParamValue,
};
use robot_model::{ARM_JOINT_LIMITS, Puma560};

fn refusal(r: Result<(), host_link::LinkError>) -> NackReason {
    let e = r.expect_err("expected a refusal");
    e.refusal()
        .unwrap_or_else(|| panic!("refused for another cause: {e}"))
}

#[test]
fn a_trajectory_outside_the_joint_limits_is_refused_naming_step_and_joint() {
    let q0 = PUMA_NOMINAL_Q_RAD;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node(q0, &mut a, &mut b);
    let mut rig = NodeRig::new();
    rig.run(&mut node, 20_000);
    let good = board1_part(&arm_plan(q0, [0.1; 4], 0.5, 0.6));
    rig.upload(&mut node, &good);

    // 1e30 rad on joint 2 (index 1) from step 7 on.
    let mut huge = arm_plan(q0, [0.0; 4], 0.5, 0.6);
    for s in &mut huge.steps[7..] {
        s.arm_joints_rad[1] = 1e30;
    }
    let r = rig.try_upload(&mut node, &board1_part(&huge));
    assert_eq!(
        refusal(r),
        NackReason::OutOfLimits {
            step: 7,
            joint: 1,
            kind: LimitKind::Position
        }
    );

    // Joint 1 turns 1 rad in 1 s along (1 - cos(pi t))/2: the rate (pi/2) sin(pi t)
    // first exceeds the 1 rad/s limit at t = asin(2/pi)/pi = 0.219 s, near step 22.
    let fast = arm_plan(q0, [1.0, 0.0, 0.0, 0.0], 1.0, 1.0);
    let r = refusal(rig.try_upload(&mut node, &board1_part(&fast)));
    let NackReason::OutOfLimits { step, joint, kind } = r else {
        panic!("{r:?}")
    };
    assert_eq!((joint, kind), (0, LimitKind::Velocity));
    assert!((21..=23).contains(&step), "step {step}");
    assert!(ARM_JOINT_LIMITS[0].velocity_max_rad_s == 1.0);

    // Joint 3 turns 0.5 rad in 0.2 s: peak acceleration 0.5 (pi/0.2)^2 / 2 = 62 rad/s^2
    // at the start, above 10 rad/s^2 (the rate, 3.9 rad/s, is reached later).
    let jerk = arm_plan(q0, [0.0, 0.0, 0.5, 0.0], 0.2, 0.3);
    let r = refusal(rig.try_upload(&mut node, &board1_part(&jerk)));
    let NackReason::OutOfLimits { step, joint, kind } = r else {
        panic!("{r:?}")
    };
    assert_eq!((joint, kind), (2, LimitKind::Acceleration));
    assert!(step <= 1, "step {step}");

    // A range narrowed by parameter is the board's range: joint 4 may now reach only
    // q0 + 0.05, and the good plan moves it by 0.1.
    rig.send(&Message::ParamRequest(ParamRequest::Write(
        ParamId::PositionMaxRad(3),
        ParamValue::F32((q0[3] + 0.05) as f32),
    )));
    rig.run(&mut node, 5_000);
    let r = refusal(rig.try_upload(&mut node, &board1_part(&arm_plan(q0, [0.1; 4], 0.5, 0.7))));
    assert!(
        matches!(
            r,
            NackReason::OutOfLimits {
                joint: 3,
                kind: LimitKind::Position,
                ..
            }
        ),
        "{r:?}"
    );
    // Nothing stored changed, and a refusal is not a fault.
    assert_eq!(node.plan(), Some(&good[..]));
    assert!(node.faults().is_empty(), "{:?}", node.faults());
}

/// A widened range does not widen the arm's: the commit check keeps robot-model's.
#[test]
fn a_widened_range_does_not_admit_angles_beyond_the_arm_limits() {
    let q0 = PUMA_NOMINAL_Q_RAD;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node(q0, &mut a, &mut b);
    let mut rig = NodeRig::new();
    rig.run(&mut node, 20_000);
    rig.send(&Message::ParamRequest(ParamRequest::Write(
        ParamId::PositionMaxRad(0),
        ParamValue::F32(1e6),
    )));
    rig.run(&mut node, 5_000);
    let mut beyond = arm_plan(q0, [0.0; 4], 0.5, 0.6);
    let over = ARM_JOINT_LIMITS[0].max_rad as f32 + 0.01;
    for s in &mut beyond.steps {
        s.arm_joints_rad[0] = over;
    }
    let r = refusal(rig.try_upload(&mut node, &board1_part(&beyond)));
    assert_eq!(
        r,
        NackReason::OutOfLimits {
            step: 0,
            joint: 0,
            kind: LimitKind::Position
        }
    );
}

/// A committed plan that leaves the range the axis has when it runs (narrowed after
/// the commit) is not held in silence: the board latches `POSITION_LIMIT`, drops to
/// its safe state and the run ends aborted.
#[test]
fn a_step_outside_the_range_at_run_time_faults_and_the_run_is_not_done() {
    let q0 = PUMA_NOMINAL_Q_RAD;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
    config.homing = HomingMethod::Potentiometer;
    let mut node = arc_node_with(q0, config, &mut a, &mut b);
    let mut rig = NodeRig::new();
    rig.run(&mut node, 10_000);
    // Joint 1 moves +0.3 rad over 0.8 s.
    let plan = arm_plan(q0, [0.3, 0.0, 0.0, 0.0], 0.8, 1.0);
    rig.upload(&mut node, &board1_part(&plan));
    rig.send(&Message::ParamRequest(ParamRequest::Write(
        ParamId::PositionMaxRad(0),
        ParamValue::F32((q0[0] + 0.1) as f32),
    )));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    assert_eq!(node.drive(), DriveState::Enabled);
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: rig.tick + 2,
    }));
    rig.run(&mut node, 1_500_000);
    assert!(
        node.faults().contains(Faults::POSITION_LIMIT),
        "{:?}",
        node.faults()
    );
    assert_eq!(node.drive(), DriveState::Fault);
    assert_eq!(node.app().player().state(), ExecState::Aborted);
    // It stopped near the narrowed end, not at the plan's goal.
    let q = node.app().hw().plant.q_rad[0];
    assert!(
        q < q0[0] + 0.15,
        "joint 1 at {q}, range ends at {}",
        q0[0] + 0.1
    );
}

/// The relations robot-model's limits document: planned arm velocities stay 0.5 rad/s
/// below the axis loop's velocity clamp, and planned accelerations need at most four
/// fifths of each drive's peak torque at the largest link-side inertia, with gravity,
/// over a grid of arm configurations.
#[test]
fn the_arm_limits_fit_the_drives() {
    let arm = Puma560::standard();
    let clamp = AxisLimits::default().velocity_max_rad_s;
    for (j, l) in ARM_JOINT_LIMITS.iter().enumerate() {
        assert!(l.velocity_max_rad_s + 0.5 <= clamp, "joint {}", j + 1);
        assert_eq!((l.min_rad, l.max_rad), (arm.q_min_rad[j], arm.q_max_rad[j]));
    }
    let mut worst = [0.0f64; 6];
    let steps = 7;
    let grid = |k: usize, j: usize| {
        let l = &ARM_JOINT_LIMITS[j];
        l.min_rad + (l.max_rad - l.min_rad) * k as f64 / (steps - 1) as f64
    };
    for k1 in 0..steps {
        for k2 in 0..steps {
            for k4 in 0..steps {
                for k5 in 0..steps {
                    let q = [0.0, grid(k1, 1), grid(k2, 2), grid(k4, 3), grid(k5, 4), 0.0];
                    let m = arm.mass_matrix(&q, true);
                    let g = arm.gravity_torque(&q);
                    for j in 0..6 {
                        let need = ARM_JOINT_LIMITS[j].accel_max_rad_s2 * m[(j, j)] + g[j].abs();
                        worst[j] = worst[j].max(need);
                    }
                }
            }
        }
    }
    for j in 0..6 {
        let drive = AxisDrive::puma560(&arm, j, &PUMA_NOMINAL_Q_RAD);
        let peak = drive.torque_limit_nm();
        println!("joint {}: {:.1} of {:.1} N m", j + 1, worst[j], peak);
        assert!(
            worst[j] <= 0.8 * peak,
            "joint {}: {:.1} N m of {:.1} N m",
            j + 1,
            worst[j],
            peak
        );
    }
}
