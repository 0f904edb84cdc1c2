//! The wire format is a contract: every message type against recorded bytes.
//!
//! The expected bytes were worked out by hand from postcard's format specification
//! (varint integers, zigzag for signed, enum = varint variant index, f32 little
//! endian, `Option`/`Result` tags), not printed by this code. A failing test here
//! means the wire format changed: bump `PLAN_FORMAT_VERSION` / the protocol version
//! and update the table deliberately. Every vector is also an example in
//! PROTOCOL.md ("Messages"), as its bytes in lowercase hex: the specification's
//! examples cannot drift from the code.

use protocol::messages::*;
use protocol::plan::{PLAN_SCHEMA_HASH, PlanHeader, PlanStep, Pose};
use protocol::{Message, MessageClass};

/// PROTOCOL.md, read once.
fn spec() -> &'static str {
    static SPEC: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    SPEC.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../PROTOCOL.md");
        std::fs::read_to_string(path).expect("PROTOCOL.md at the workspace root")
    })
}

fn check(message: Message<'_>, expected: &[u8]) {
    let mut buf = [0u8; 128];
    let bytes = message.encode(&mut buf).unwrap().to_vec();
    assert_eq!(bytes, expected, "{message:?}");
    assert_eq!(Message::decode(message.class(), &bytes).unwrap(), message);
    let hex: Vec<String> = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let example = format!("`{}`", hex.join(" "));
    assert!(
        spec().contains(&example),
        "PROTOCOL.md has no example {example} for {message:?}"
    );
}

#[test]
fn emergency_stop_and_sync() {
    check(
        Message::EmergencyStop(EmergencyStop {
            reason: StopReason::Operator,
        }),
        &[0x00],
    );
    check(
        Message::EmergencyStop(EmergencyStop {
            reason: StopReason::NodeFault(Faults(0x0081)),
        }),
        // variant 2, then u16 0x81 as varint: 0x81 0x01
        &[0x02, 0x81, 0x01],
    );
    // 300 = 0b1_0010_1100 -> 0xAC 0x02
    check(Message::Sync(Sync { tick: 300 }), &[0xAC, 0x02]);
}

#[test]
fn nmt_heartbeat_boot() {
    check(Message::Nmt(NmtCommand::Reset), &[0]);
    check(Message::Nmt(NmtCommand::EnterOperational), &[2]);
    check(Message::Nmt(NmtCommand::ClearFaults), &[6]);
    check(
        Message::Heartbeat(Heartbeat {
            state: NodeState::Operational,
            drive: DriveState::Fault,
            uptime_s: 128,
            faults: Faults::HEARTBEAT_LOSS.union(Faults::FOLLOWING_ERROR),
            trust: UploadTrust::Provisioned,
        }),
        &[2, 3, 0x80, 0x01, 0x03, 0],
    );
    check(
        Message::Boot(Boot {
            kind: NodeKind::TendonHand,
            version: [1, 2, 3],
            trust: UploadTrust::Development,
        }),
        &[1, 1, 2, 3, 1],
    );
    check(
        Message::Boot(Boot {
            kind: NodeKind::Bootloader,
            version: [0, 0, 0],
            trust: UploadTrust::NoKey,
        }),
        &[2, 0, 0, 0, 2],
    );
}

#[test]
fn setpoints_and_telemetry() {
    // zigzag: 1_000_000 -> 2_000_000 = 0x1E8480 -> 0x80 0x89 0x7A
    // -1 -> 1
    check(
        Message::Setpoint(Setpoint::Axis {
            axis: 3,
            position_urad: 1_000_000,
            velocity_urad_s: -1,
        }),
        &[0, 3, 0x80, 0x89, 0x7A, 0x01],
    );
    check(
        Message::Setpoint(Setpoint::Fingertip {
            finger: 2,
            tip_palm_um: [0, -2, 64],
        }),
        // 64 -> zigzag 128 -> 0x80 0x01
        &[1, 2, 0x00, 0x03, 0x80, 0x01],
    );
    check(
        Message::Telemetry(Telemetry::Axis {
            axis: 0,
            position_urad: -3,
            velocity_urad_s: 2,
            current_ma: -1500,
        }),
        // -3 -> 5; 2 -> 4; -1500 -> 2999 = 0xBB7 -> 0xB7 0x17
        &[0, 0, 5, 4, 0xB7, 0x17],
    );
    check(
        Message::Telemetry(Telemetry::Tendons {
            finger: 1,
            tension_cn: [100, 200, 300, 5],
        }),
        &[1, 1, 100, 0xC8, 0x01, 0xAC, 0x02, 5],
    );
    check(
        Message::Telemetry(Telemetry::Fingertip {
            finger: 0,
            tip_palm_um: [1, 1, 1],
        }),
        &[2, 0, 2, 2, 2],
    );
    check(
        Message::Telemetry(Telemetry::Timing {
            task: 4,
            max_exec_us: 150,
            overruns: 2,
        }),
        &[3, 4, 0x96, 0x01, 2],
    );
    check(
        Message::Telemetry(Telemetry::Bus {
            rx_overruns: 7,
            tx_errors: 0,
            rx_errors: 128,
        }),
        // u8 is a single raw byte in postcard, not a varint
        &[4, 7, 0, 128],
    );
}

#[test]
fn exec() {
    check(
        Message::ExecCommand(ExecCommand::StartAtTick { tick: 1000 }),
        &[0, 0xE8, 0x07],
    );
    check(Message::ExecCommand(ExecCommand::Abort), &[3]);
    check(
        Message::ExecStatus(ExecStatus {
            state: ExecState::Running,
            step: 17,
            tick: 5,
        }),
        &[2, 17, 5],
    );
}

#[test]
fn params() {
    check(
        Message::ParamRequest(ParamRequest::Read(ParamId::HostTimeoutMs)),
        &[0, 1],
    );
    // 1.5f32 = 0x3FC00000, little endian
    check(
        Message::ParamRequest(ParamRequest::Write(
            ParamId::VelocityGain(2),
            ParamValue::F32(1.5),
        )),
        &[1, 5, 2, 1, 0x00, 0x00, 0xC0, 0x3F],
    );
    check(
        Message::ParamResponse(ParamResponse {
            id: ParamId::FirmwareVersion,
            result: Ok(ParamValue::U32(0x10203)),
        }),
        // Result::Ok = 0; U32 = 0; 0x10203 = 66051 -> 0x83 0x84 0x04
        &[13, 0, 0, 0x83, 0x84, 0x04],
    );
    check(
        Message::ParamResponse(ParamResponse {
            id: ParamId::TensionMaxN,
            result: Err(ParamError::OutOfRange),
        }),
        &[12, 1, 3],
    );
    // UploadCounter is variant 16, then BulkTarget::Plan = 0 / Firmware = 1.
    check(
        Message::ParamRequest(ParamRequest::Read(ParamId::UploadCounter(
            BulkTarget::Firmware,
        ))),
        &[0, 16, 1],
    );
    check(
        Message::ParamResponse(ParamResponse {
            id: ParamId::UploadCounter(BulkTarget::Plan),
            result: Ok(ParamValue::U32(300)),
        }),
        &[16, 0, 0, 0, 0xAC, 0x02],
    );
    // Appending it left the earlier variants' codes as they were.
    check(
        Message::ParamRequest(ParamRequest::Read(ParamId::PlanLength)),
        &[0, 15],
    );
    // ReadyForMotion comes after UploadCounter: variant 17.
    check(
        Message::ParamResponse(ParamResponse {
            id: ParamId::ReadyForMotion,
            result: Ok(ParamValue::U32(1)),
        }),
        &[17, 0, 0, 1],
    );
}

#[test]
fn bulk() {
    check(
        Message::BulkRequest(BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 65536,
            crc32: 0xCBF43926,
        }),
        // 65536 -> 0x80 0x80 0x04; 0xCBF43926 -> 0xA6 0xF2 0xD0 0xDF 0x0C
        &[0, 0, 0x80, 0x80, 0x04, 0xA6, 0xF2, 0xD0, 0xDF, 0x0C],
    );
    check(
        Message::BulkRequest(BulkRequest::Chunk {
            offset: 1024,
            data: &[9, 8, 7],
        }),
        &[1, 0x80, 0x08, 3, 9, 8, 7],
    );
    check(Message::BulkRequest(BulkRequest::Commit), &[2]);
    check(Message::BulkRequest(BulkRequest::Activate), &[3]);
    check(Message::BulkRequest(BulkRequest::Abort), &[4]);
    check(
        Message::BulkResponse(BulkResponse::Ack {
            stage: BulkStage::Receiving,
            next_offset: 2048,
        }),
        &[0, 1, 0x80, 0x10],
    );
    check(
        Message::BulkResponse(BulkResponse::Nack {
            reason: NackReason::CrcMismatch,
            next_offset: 0,
        }),
        &[1, 7, 0],
    );
    // The reasons of signed uploads and WrongContent (per-board trajectories) were
    // appended: BadSignature keeps 9.
    for (reason, code) in [
        (NackReason::Invalid, 8),
        (NackReason::BadSignature, 9),
        (NackReason::Unsigned, 10),
        (NackReason::Replayed, 11),
        (NackReason::WrongContent, 12),
    ] {
        check(
            Message::BulkResponse(BulkResponse::Nack {
                reason,
                next_offset: 130,
            }),
            &[1, code, 0x82, 0x01],
        );
    }
    // OutOfLimits was appended (13): step varint, joint, limit kind.
    check(
        Message::BulkResponse(BulkResponse::Nack {
            reason: NackReason::OutOfLimits {
                step: 300,
                joint: 5,
                kind: LimitKind::Velocity,
            },
            next_offset: 130,
        }),
        &[1, 13, 0xac, 0x02, 5, 1, 0x82, 0x01],
    );
    // Storage, NoKey and Busy were appended after OutOfLimits.
    for (reason, code) in [
        (NackReason::Storage, 14),
        (NackReason::NoKey, 15),
        (NackReason::Busy, 16),
    ] {
        check(
            Message::BulkResponse(BulkResponse::Nack {
                reason,
                next_offset: 130,
            }),
            &[1, code, 0x82, 0x01],
        );
    }
}

#[test]
fn plan_header_and_step() {
    let header = PlanHeader::new(2, 0.5);
    let mut buf = [0u8; 256];
    let bytes = postcard::to_slice(&header, &mut buf).unwrap().to_vec();
    let mut expected = b"VPLN".to_vec();
    expected.push(1); // format version
    let mut h = PLAN_SCHEMA_HASH;
    while h >= 0x80 {
        expected.push((h as u8) | 0x80);
        h >>= 7;
    }
    expected.push(h as u8);
    expected.push(2);
    expected.extend_from_slice(&0.5f32.to_le_bytes());
    assert_eq!(bytes, expected);

    let step = PlanStep {
        t_s: 1.0,
        object_pose_world: Pose::IDENTITY,
        sliding_finger: 1,
        fingertip_palm_m: [[0.0; 3]; 3],
        finger_joints_rad: [[0.0; 3]; 3],
        arm_joints_rad: [0.0; 6],
    };
    let bytes = postcard::to_slice(&step, &mut buf).unwrap().to_vec();
    // 1 + 3 + 4 floats ... : 1 (t) + 7 (pose) + 9 + 9 + 6 floats = 32 floats, 1 byte.
    assert_eq!(bytes.len(), 32 * 4 + 1);
    assert_eq!(&bytes[..4], &1.0f32.to_le_bytes());
    assert_eq!(&bytes[16..20], &1.0f32.to_le_bytes()); // quaternion w
    assert_eq!(bytes[32], 1); // sliding finger after the pose
}

#[test]
fn schema_hash_is_pinned() {
    // Published FNV-1a test vectors.
    assert_eq!(protocol::plan::fnv1a32(b""), 0x811c9dc5);
    assert_eq!(protocol::plan::fnv1a32(b"a"), 0xe40c292c);
    // The hash of the current schema, computed outside Rust (Python FNV-1a over the
    // string): changing the plan layout must change this line deliberately.
    assert_eq!(PLAN_SCHEMA_HASH, 0xe6722130);
}

#[test]
fn every_class_has_a_golden_case() {
    // Guard: a new class must get a golden case above.
    assert_eq!(MessageClass::ALL.len(), 13);
}

#[test]
fn plan_json_mirror_round_trips_and_names_the_fields() {
    use protocol::plan::Plan;
    let step = PlanStep {
        t_s: 0.25,
        object_pose_world: Pose {
            pos_m: [0.5, 0.0, 0.3],
            quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        },
        sliding_finger: 2,
        fingertip_palm_m: [[0.01, 0.02, 0.09]; 3],
        finger_joints_rad: [[0.1, 0.2, 0.3]; 3],
        arm_joints_rad: [0.0, -0.5, 0.9, 0.0, 0.8, 0.1],
    };
    let plan = Plan::new(vec![step]);
    let json = serde_json::to_string(&plan).unwrap();
    for field in [
        "object_pose_world",
        "fingertip_palm_m",
        "arm_joints_rad",
        "schema_hash",
        "sliding_finger",
    ] {
        assert!(json.contains(field), "{field} missing in {json}");
    }
    let back: Plan = serde_json::from_str(&json).unwrap();
    assert_eq!(back, plan);
    assert_eq!(Plan::decode(&back.encode().unwrap()).unwrap(), plan);
}

#[test]
fn plan_header_must_match_steps() {
    use protocol::plan::{Plan, PlanError};
    let step = |t| PlanStep {
        t_s: t,
        object_pose_world: Pose::IDENTITY,
        sliding_finger: 255,
        fingertip_palm_m: [[0.0; 3]; 3],
        finger_joints_rad: [[0.0; 3]; 3],
        arm_joints_rad: [0.0; 6],
    };
    let mut plan = Plan::new(vec![step(0.0), step(0.1)]);
    plan.header.duration_s = 5.0;
    let mut buf = vec![0u8; 1024];
    let hlen = postcard::to_slice(&plan.header, &mut buf).unwrap().len();
    let mut bytes = buf[..hlen].to_vec();
    for s in &plan.steps {
        bytes.extend_from_slice(postcard::to_slice(s, &mut buf).unwrap());
    }
    assert_eq!(Plan::decode(&bytes), Err(PlanError::DurationMismatch));
    // Times must increase; sliding finger must exist.
    assert_eq!(
        Plan::new(vec![step(0.1), step(0.1)]).encode(),
        Err(PlanError::TimeNotIncreasing { step: 1 })
    );
    let mut bad = step(0.0);
    bad.sliding_finger = 3;
    assert_eq!(
        Plan::new(vec![bad]).encode(),
        Err(PlanError::BadFinger { step: 0 })
    );
    bad.sliding_finger = 0;
    bad.arm_joints_rad[2] = f32::NAN;
    assert_eq!(
        Plan::new(vec![bad]).encode(),
        Err(PlanError::NotFinite { step: 0 })
    );
    assert_eq!(Plan::new(vec![]).encode(), Err(PlanError::Empty));
    assert_eq!(Plan::decode(b"XPLN...."), Err(PlanError::NotAPlan));
}
