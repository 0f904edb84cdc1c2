//! The per-board trajectory formats: golden bytes (computed outside Rust, Python
//! `struct` + LEB128 varints), pinned schema hashes, the split of a whole plan, and
//! the refusals a board gives content of the wrong kind.

use protocol::messages::NackReason;
use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanError, PlanStep, Pose};
use protocol::trajectory::{
    ARM_SCHEMA_HASH, ArmHeader, ArmReader, ArmStep, ArmTrajectory, BoardPart, ContentKind,
    HAND_SCHEMA_HASH, HandHeader, HandStep, HandTrajectory, check_arm, check_hand, nack_reason,
    validate_any,
};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn joints(v: &[f32]) -> heapless::Vec<f32, 4> {
    v.iter().copied().collect()
}

/// Two steps of PUMA joints 5-6 (indices 4, 5).
fn arm_golden() -> ArmTrajectory {
    ArmTrajectory {
        header: ArmHeader::new(4, 2, 2, 0.5),
        steps: vec![
            ArmStep {
                t_s: 0.0,
                joints_rad: joints(&[0.8, 0.1]),
            },
            ArmStep {
                t_s: 0.5,
                joints_rad: joints(&[1.0, -0.5]),
            },
        ],
    }
}

fn hand_golden() -> HandTrajectory {
    HandTrajectory {
        header: HandHeader::new(1, 0.25),
        steps: vec![HandStep {
            t_s: 0.25,
            sliding_finger: 2,
            fingertip_palm_m: [[0.01, 0.02, 0.09]; 3],
            finger_joints_rad: [[0.1, 0.2, 0.3]; 3],
        }],
    }
}

#[test]
fn schema_hashes_are_pinned() {
    // FNV-1a of the schema strings, computed outside Rust (Python): a layout change
    // must change these lines deliberately.
    assert_eq!(ARM_SCHEMA_HASH, 0xfb78fda0);
    assert_eq!(HAND_SCHEMA_HASH, 0xe3d97b60);
}

#[test]
fn arm_trajectory_golden_bytes() {
    // "VARM", version 1, schema hash varint, 2 steps, 0.5 s, first joint 4, 2 joints;
    // then per step t_s, the joint count, the angles.
    let golden = hex(concat!(
        "5641524d01a0fbe3db0f020000003f0402",
        "00000000",
        "02cdcc4c3fcdcccc3d",
        "0000003f",
        "020000803f000000bf",
    ));
    let t = arm_golden();
    assert_eq!(t.encode().unwrap(), golden);
    assert_eq!(ArmTrajectory::decode(&golden).unwrap(), t);
    let reader = ArmReader::new(&golden).unwrap();
    assert_eq!(reader.steps_offset(), 17);
    assert_eq!(check_arm(&golden, 4, 2), Ok(()));
}

#[test]
fn hand_trajectory_golden_bytes() {
    let golden = hex(concat!(
        "56484e4401e0f6e59e0e010000803e",
        "0000803e02",
        "0ad7233c0ad7a33cec51b83d0ad7233c0ad7a33cec51b83d0ad7233c0ad7a33cec51b83d",
        "cdcccc3dcdcc4c3e9a99993ecdcccc3dcdcc4c3e9a99993ecdcccc3dcdcc4c3e9a99993e",
    ));
    let t = hand_golden();
    assert_eq!(t.encode().unwrap(), golden);
    assert_eq!(HandTrajectory::decode(&golden).unwrap(), t);
    assert_eq!(check_hand(&golden), Ok(()));
}

fn plan() -> Plan {
    Plan::new(
        (0..5)
            .map(|i| {
                let t = i as f32 * 0.1;
                PlanStep {
                    t_s: t,
                    object_pose_world: Pose {
                        pos_m: [0.5, 0.0, 0.3 + t],
                        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
                    },
                    sliding_finger: if i == 2 { 1 } else { NO_SLIDING_FINGER },
                    fingertip_palm_m: [[0.03, 0.01 * t, 0.09], [0.0, 0.03, 0.1], [0.0; 3]],
                    finger_joints_rad: [[0.1, 0.5 + t, 0.4]; 3],
                    arm_joints_rad: [0.1, -0.6, 0.9 + t, 0.2, 0.8 - t, 0.3 * t],
                }
            })
            .collect(),
    )
}

#[test]
fn split_keeps_each_boards_fields_exactly() {
    let plan = plan();
    let b1 = ArmTrajectory::decode(
        &plan
            .split(BoardPart::Arm {
                first_joint: 0,
                joint_count: 4,
            })
            .unwrap(),
    )
    .unwrap();
    let b2 = ArmTrajectory::decode(
        &plan
            .split(BoardPart::Arm {
                first_joint: 4,
                joint_count: 2,
            })
            .unwrap(),
    )
    .unwrap();
    let hand = HandTrajectory::decode(&plan.split(BoardPart::Hand).unwrap()).unwrap();
    for (i, s) in plan.steps.iter().enumerate() {
        assert_eq!(b1.steps[i].t_s, s.t_s);
        assert_eq!(&b1.steps[i].joints_rad[..], &s.arm_joints_rad[..4]);
        assert_eq!(&b2.steps[i].joints_rad[..], &s.arm_joints_rad[4..]);
        let h = &hand.steps[i];
        assert_eq!(
            (
                h.t_s,
                h.sliding_finger,
                h.fingertip_palm_m,
                h.finger_joints_rad
            ),
            (
                s.t_s,
                s.sliding_finger,
                s.fingertip_palm_m,
                s.finger_joints_rad
            )
        );
    }
    for h in [
        b1.header.duration_s,
        b2.header.duration_s,
        hand.header.duration_s,
    ] {
        assert_eq!(h, plan.header.duration_s);
    }
    // Headers 17 / 15 bytes; per step t + length byte + 4 / 2 angles, t + finger +
    // 18 floats.
    let len = |p| plan.split(p).unwrap().len();
    assert_eq!(
        len(BoardPart::Arm {
            first_joint: 0,
            joint_count: 4
        }),
        17 + 5 * 21
    );
    assert_eq!(
        len(BoardPart::Arm {
            first_joint: 4,
            joint_count: 2
        }),
        17 + 5 * 13
    );
    assert_eq!(len(BoardPart::Hand), 15 + 5 * 77);
}

#[test]
fn joint_ranges_beyond_the_board_or_the_arm_are_refused() {
    let plan = plan();
    for (first, count) in [(0, 0), (0, 5), (3, 4), (6, 1)] {
        assert_eq!(
            plan.split(BoardPart::Arm {
                first_joint: first,
                joint_count: count
            }),
            Err(PlanError::BadJoints),
            "{first}+{count}"
        );
    }
    // A header claiming 2 joints over steps of 3 is malformed.
    let mut t = arm_golden();
    t.steps[1].joints_rad.push(0.0).unwrap();
    assert_eq!(t.encode(), Err(PlanError::Malformed { step: Some(1) }));
    let mut t = arm_golden();
    t.steps[0].joints_rad[1] = f32::INFINITY;
    assert_eq!(t.encode(), Err(PlanError::NotFinite { step: 0 }));
}

#[test]
fn wrong_kinds_are_refused_with_wrong_content_and_broken_ones_as_invalid() {
    let plan = plan();
    let whole = plan.encode().unwrap();
    let b1 = plan
        .split(BoardPart::Arm {
            first_joint: 0,
            joint_count: 4,
        })
        .unwrap();
    let b2 = plan
        .split(BoardPart::Arm {
            first_joint: 4,
            joint_count: 2,
        })
        .unwrap();
    let hand = plan.split(BoardPart::Hand).unwrap();
    assert_eq!(validate_any(&whole), Ok(ContentKind::Plan));
    assert_eq!(validate_any(&b1), Ok(ContentKind::Arm));
    assert_eq!(validate_any(&hand), Ok(ContentKind::Hand));

    // Board 2 (joints 4, 5) is given a whole plan, the hand's part, board 1's part.
    let board2 = |c: &[u8]| check_arm(c, 4, 2).map_err(nack_reason);
    assert_eq!(
        check_arm(&whole, 4, 2),
        Err(PlanError::WrongKind {
            found: ContentKind::Plan
        })
    );
    assert_eq!(board2(&whole), Err(NackReason::WrongContent));
    assert_eq!(board2(&hand), Err(NackReason::WrongContent));
    assert_eq!(check_arm(&b1, 4, 2), Err(PlanError::WrongJoints));
    assert_eq!(board2(&b1), Err(NackReason::WrongContent));
    assert_eq!(board2(&b2), Ok(()));
    // The hand controller refuses arm trajectories and whole plans.
    assert_eq!(
        check_hand(&b1).map_err(nack_reason),
        Err(NackReason::WrongContent)
    );
    assert_eq!(
        check_hand(&whole).map_err(nack_reason),
        Err(NackReason::WrongContent)
    );
    // And the whole-plan reader names what it got.
    assert_eq!(
        protocol::plan::validate(&hand),
        Err(PlanError::WrongKind {
            found: ContentKind::Hand
        })
    );

    // Broken content of the right kind is Invalid: truncated, trailing byte, bad
    // schema hash, unknown magic.
    assert_eq!(board2(&b2[..b2.len() - 1]), Err(NackReason::Invalid));
    let mut longer = b2.clone();
    longer.push(0);
    assert_eq!(check_arm(&longer, 4, 2), Err(PlanError::TrailingBytes));
    let mut schema = b2.clone();
    schema[5] ^= 0x01;
    assert!(matches!(
        check_arm(&schema, 4, 2),
        Err(PlanError::SchemaMismatch {
            expected: ARM_SCHEMA_HASH,
            ..
        })
    ));
    assert_eq!(board2(b"XXXX1234"), Err(NackReason::Invalid));
    assert_eq!(board2(b""), Err(NackReason::Invalid));
}

#[test]
fn json_mirrors_name_the_fields_and_round_trip() {
    let arm = arm_golden();
    let json = serde_json::to_string(&arm).unwrap();
    for field in ["first_joint", "joint_count", "joints_rad", "schema_hash"] {
        assert!(json.contains(field), "{field} missing in {json}");
    }
    assert_eq!(serde_json::from_str::<ArmTrajectory>(&json).unwrap(), arm);
    let hand = hand_golden();
    let json = serde_json::to_string(&hand).unwrap();
    for field in ["fingertip_palm_m", "finger_joints_rad", "sliding_finger"] {
        assert!(json.contains(field), "{field} missing in {json}");
    }
    assert_eq!(serde_json::from_str::<HandTrajectory>(&json).unwrap(), hand);
}

#[test]
fn readers_never_panic_on_mutated_content() {
    // Every single-byte corruption and every truncation of valid content is either
    // refused or still valid; none panics.
    let plan = plan();
    for part in [
        BoardPart::Arm {
            first_joint: 0,
            joint_count: 4,
        },
        BoardPart::Hand,
    ] {
        let good = plan.split(part).unwrap();
        for i in 0..good.len() {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut b = good.clone();
                b[i] ^= flip;
                let _ = validate_any(&b);
            }
            let _ = validate_any(&good[..i]);
        }
    }
}
