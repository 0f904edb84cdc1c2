//! The limit check against analytic figures of the spline, on whole plans as the host
//! checks them, and on the recorded demo plan.

use protocol::messages::{LimitKind, NackReason};
use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanStep, Pose};
use topology::limits::{JointId, LimitViolation, TrajectoryError, check_plan};

/// A plan of the given arm joint angles at the given times, hand at rest.
fn arm_plan(steps: &[(f32, [f32; 6])]) -> Plan {
    Plan::new(
        steps
            .iter()
            .map(|&(t_s, arm_joints_rad)| PlanStep {
                t_s,
                object_pose_world: Pose::IDENTITY,
                sliding_finger: NO_SLIDING_FINGER,
                fingertip_palm_m: [[0.0, 0.0, 0.1]; 3],
                finger_joints_rad: [[0.0, 0.5, 0.5]; 3],
                arm_joints_rad,
            })
            .collect(),
    )
}

fn violation(plan: &Plan) -> LimitViolation {
    match check_plan(plan) {
        Err(e) => match e.error {
            TrajectoryError::Limit(v) => v,
            other => panic!("{other:?}"),
        },
        Ok(()) => panic!("accepted"),
    }
}

const REST: [f32; 6] = [0.0, 0.5, -0.5, 0.0, 0.5, 0.0];

/// Two steps from rest to rest are a smoothstep: peak rate 1.5 dq / h at the middle,
/// peak acceleration 6 dq / h^2 at the ends.
#[test]
fn rest_to_rest_moves_are_judged_by_the_smoothstep_peaks() {
    let to = |j: usize, dq: f32| {
        let mut q = REST;
        q[j] += dq;
        q
    };
    // Joint 1, 0.5 rad: 0.8 s peaks at 0.94 rad/s and 4.7 rad/s^2 (limits 1 and 10).
    assert_eq!(
        check_plan(&arm_plan(&[(0.0, REST), (0.8, to(0, 0.5))])),
        Ok(())
    );
    // In 0.7 s the rate peaks at 1.5 * 0.5 / 0.7 = 1.071 rad/s, nearest to step 1.
    let v = violation(&arm_plan(&[(0.0, REST), (0.7, to(0, 0.5))]));
    assert_eq!(
        (v.step, v.joint, v.kind),
        (1, JointId::Arm(0), LimitKind::Velocity)
    );
    assert!((v.value - 1.5 * 0.5 / 0.7).abs() < 1e-6, "{v:?}");
    assert_eq!(v.limit, 1.0);
    assert_eq!(
        v.to_string(),
        "step 1: arm joint 1: velocity 1.0714 rad/s exceeds the limit of +-1.0000 rad/s"
    );
    assert_eq!(
        v.nack(),
        NackReason::OutOfLimits {
            step: 1,
            joint: 0,
            kind: LimitKind::Velocity
        }
    );
    // Joint 4, 0.05 rad in 70 ms: 1.07 rad/s is within 1.5, but 6 * 0.05 / 0.07^2 =
    // 61.2 rad/s^2 at the start is above the wrist's 60.
    let v = violation(&arm_plan(&[(0.0, REST), (0.07, to(3, 0.05))]));
    assert_eq!(
        (v.step, v.joint, v.kind),
        (0, JointId::Arm(3), LimitKind::Acceleration)
    );
    assert!((v.value - 6.0 * 0.05 / (0.07 * 0.07)).abs() < 1e-3, "{v:?}");
}

/// A whole plan is refused for the first board in roster order whose part breaks a
/// limit, naming it; 1e30 rad is a position refusal, not an overflow.
#[test]
fn a_whole_plan_is_refused_naming_the_board_step_and_joint() {
    let mut far = REST;
    far[5] = 1e30;
    let plan = arm_plan(&[(0.0, REST), (1.0, REST), (2.0, far)]);
    let e = check_plan(&plan).unwrap_err();
    assert_eq!(e.board.node.raw(), 0x12);
    let TrajectoryError::Limit(v) = e.error else {
        panic!("{e:?}")
    };
    assert_eq!(
        (v.step, v.joint, v.kind),
        (2, JointId::Arm(5), LimitKind::Position)
    );
    assert_eq!(v.limit, 4.642576);
    assert!(
        e.to_string().starts_with(
            "ARC board 2 (PUMA axes 5-6): step 2: arm joint 6: position 1.000e30 rad is above"
        ),
        "{e}"
    );
    // The hand's part is checked too.
    let mut plan = arm_plan(&[(0.0, REST), (1.0, REST)]);
    plan.steps[1].finger_joints_rad[2][0] = -1.0;
    let e = check_plan(&plan).unwrap_err();
    assert_eq!(e.board.node.raw(), 0x20);
    assert_eq!(
        e.error.nack(),
        NackReason::OutOfLimits {
            step: 1,
            joint: 6,
            kind: LimitKind::Position
        }
    );
}

/// The recorded demo plan (the QEMU run suite executes it) is within every limit.
#[test]
fn the_recorded_demo_plan_is_within_the_limits() {
    let bytes = include_bytes!("../../examples/plans/sphere-rotate.plan");
    let plan = Plan::decode(bytes).expect("demo plan");
    assert_eq!(check_plan(&plan), Ok(()));
}
