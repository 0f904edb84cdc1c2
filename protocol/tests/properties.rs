//! Property tests: codec round trips, reassembler robustness against arbitrary
//! frames, plan decoding of arbitrary bytes. The transport over a faulty bus is tested
//! with the bus, in virtual-can's tests.

use proptest::prelude::*;
use protocol::messages::*;
use protocol::plan::{Plan, PlanStep, Pose};
use protocol::transport::{FlowStatus, Mode, Reassembler, Segmenter};
use protocol::{Message, MessageClass};

fn faults() -> impl Strategy<Value = Faults> {
    any::<u16>().prop_map(Faults)
}

fn param_id() -> impl Strategy<Value = ParamId> {
    prop_oneof![
        Just(ParamId::HeartbeatPeriodMs),
        Just(ParamId::HostTimeoutMs),
        Just(ParamId::SyncPeriodUs),
        Just(ParamId::TelemetryPeriodMs),
        any::<u8>().prop_map(ParamId::PositionGain),
        any::<u8>().prop_map(ParamId::VelocityGain),
        any::<u8>().prop_map(ParamId::VelocityIntegralGain),
        any::<u8>().prop_map(ParamId::CurrentLimitA),
        any::<u8>().prop_map(ParamId::PositionMinRad),
        any::<u8>().prop_map(ParamId::PositionMaxRad),
        any::<u8>().prop_map(ParamId::FollowingErrorMaxRad),
        Just(ParamId::TensionMinN),
        Just(ParamId::TensionMaxN),
        Just(ParamId::FirmwareVersion),
        Just(ParamId::PlanCrc32),
        Just(ParamId::PlanLength),
        Just(ParamId::UploadCounter(BulkTarget::Plan)),
        Just(ParamId::UploadCounter(BulkTarget::Firmware)),
        Just(ParamId::ReadyForMotion),
        Just(ParamId::ForceAxes),
        any::<u8>().prop_map(ParamId::ForceReferenceN),
        any::<u8>().prop_map(ParamId::ContactForceN),
    ]
}

fn param_value() -> impl Strategy<Value = ParamValue> {
    // NaN != NaN would fail equality; every other float must round-trip exactly.
    prop_oneof![
        any::<u32>().prop_map(ParamValue::U32),
        any::<f32>()
            .prop_filter("not NaN", |f| !f.is_nan())
            .prop_map(ParamValue::F32),
    ]
}

fn node_state() -> impl Strategy<Value = NodeState> {
    prop_oneof![
        Just(NodeState::Initialising),
        Just(NodeState::PreOperational),
        Just(NodeState::Operational),
        Just(NodeState::Stopped)
    ]
}

fn upload_trust() -> impl Strategy<Value = UploadTrust> {
    prop_oneof![
        Just(UploadTrust::Provisioned),
        Just(UploadTrust::Development),
        Just(UploadTrust::NoKey)
    ]
}

fn drive_state() -> impl Strategy<Value = DriveState> {
    prop_oneof![
        Just(DriveState::Disabled),
        Just(DriveState::Enabled),
        Just(DriveState::QuickStop),
        Just(DriveState::Fault)
    ]
}

/// Messages that own their data (bulk chunks are tested separately).
fn message() -> impl Strategy<Value = Message<'static>> {
    prop_oneof![
        prop_oneof![
            Just(StopReason::Operator),
            Just(StopReason::HostFault),
            faults().prop_map(StopReason::NodeFault)
        ]
        .prop_map(|reason| Message::EmergencyStop(EmergencyStop { reason })),
        any::<u32>().prop_map(|tick| Message::Sync(Sync { tick })),
        (0u8..7).prop_map(|i| Message::Nmt(
            [
                NmtCommand::Reset,
                NmtCommand::EnterPreOperational,
                NmtCommand::EnterOperational,
                NmtCommand::Stop,
                NmtCommand::EnableDrives,
                NmtCommand::DisableDrives,
                NmtCommand::ClearFaults
            ][i as usize]
        )),
        (
            node_state(),
            drive_state(),
            any::<u32>(),
            faults(),
            upload_trust()
        )
            .prop_map(
                |(state, drive, uptime_s, faults, trust)| Message::Heartbeat(Heartbeat {
                    state,
                    drive,
                    uptime_s,
                    faults,
                    trust
                })
            ),
        (any::<u8>(), any::<i32>(), any::<i32>()).prop_map(
            |(axis, position_urad, velocity_urad_s)| Message::Setpoint(Setpoint::Axis {
                axis,
                position_urad,
                velocity_urad_s
            })
        ),
        (any::<u8>(), any::<[i32; 3]>()).prop_map(|(finger, tip_palm_um)| Message::Setpoint(
            Setpoint::Fingertip {
                finger,
                tip_palm_um
            }
        )),
        (any::<u8>(), any::<i32>(), any::<i32>(), any::<i16>()).prop_map(|(axis, p, v, c)| {
            Message::Telemetry(Telemetry::Axis {
                axis,
                position_urad: p,
                velocity_urad_s: v,
                current_ma: c,
            })
        }),
        (any::<u8>(), any::<[u16; 4]>()).prop_map(|(finger, tension_cn)| Message::Telemetry(
            Telemetry::Tendons { finger, tension_cn }
        )),
        (any::<u8>(), any::<u32>(), any::<u32>()).prop_map(|(task, max_exec_us, overruns)| {
            Message::Telemetry(Telemetry::Timing {
                task,
                max_exec_us,
                overruns,
            })
        }),
        (any::<u32>(), any::<u8>(), any::<u8>()).prop_map(|(rx_overruns, tx_errors, rx_errors)| {
            Message::Telemetry(Telemetry::Bus {
                rx_overruns,
                tx_errors,
                rx_errors,
            })
        }),
        any::<u32>().prop_map(|tick| Message::ExecCommand(ExecCommand::StartAtTick { tick })),
        (any::<u32>(), any::<u32>()).prop_map(|(step, tick)| Message::ExecStatus(ExecStatus {
            state: ExecState::Running,
            step,
            tick
        })),
        param_id().prop_map(|id| Message::ParamRequest(ParamRequest::Read(id))),
        (param_id(), param_value())
            .prop_map(|(id, v)| Message::ParamRequest(ParamRequest::Write(id, v))),
        (param_id(), param_value())
            .prop_map(|(id, v)| Message::ParamResponse(ParamResponse { id, result: Ok(v) })),
        (param_id()).prop_map(|id| Message::ParamResponse(ParamResponse {
            id,
            result: Err(ParamError::ReadOnly)
        })),
        (any::<u32>(), any::<u32>()).prop_map(|(total_len, crc32)| Message::BulkRequest(
            BulkRequest::Begin {
                target: BulkTarget::Firmware,
                total_len,
                crc32
            }
        )),
        any::<u32>().prop_map(|next_offset| Message::BulkResponse(BulkResponse::Ack {
            stage: BulkStage::Receiving,
            next_offset
        })),
        (any::<u8>(), any::<[u8; 3]>(), upload_trust()).prop_map(|(k, version, trust)| {
            Message::Boot(Boot {
                kind: if k % 2 == 0 {
                    NodeKind::ArcAxes
                } else {
                    NodeKind::TendonHand
                },
                version,
                trust,
            })
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn every_message_round_trips(m in message()) {
        let mut buf = [0u8; 64];
        let bytes = m.encode(&mut buf).unwrap().to_vec();
        prop_assert!(bytes.len() <= MAX_CONTROL_MESSAGE_LEN);
        prop_assert_eq!(Message::decode(m.class(), &bytes).unwrap(), m);
    }

    #[test]
    fn chunks_round_trip(offset in any::<u32>(), data in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let m = Message::BulkRequest(BulkRequest::Chunk { offset, data: &data });
        let mut buf = vec![0u8; 4096];
        let bytes = m.encode(&mut buf).unwrap().to_vec();
        prop_assert!(bytes.len() <= data.len() + CHUNK_OVERHEAD);
        prop_assert_eq!(Message::decode(MessageClass::BulkToNode, &bytes).unwrap(), m);
    }

    #[test]
    fn decoding_arbitrary_bytes_never_panics(class in 0u8..16, bytes in proptest::collection::vec(any::<u8>(), 0..40)) {
        if let Some(class) = MessageClass::from_code(class) {
            let _ = Message::decode(class, &bytes);
        }
    }
}

proptest! {
    /// Arbitrary frame data never panics the reassembler, and a clean transfer after the
    /// garbage is delivered.
    #[test]
    fn arbitrary_frames_never_panic_and_reassembler_recovers(
        frames in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..=8), 0..200),
        times in proptest::collection::vec(0u64..1_000_000, 200),
    ) {
        let mut rx = Reassembler::<256>::new();
        let mut t = 0;
        for (f, dt) in frames.iter().zip(&times) {
            t += dt;
            let _ = rx.push(f, t);
            let _ = rx.poll_transmit();
            let _ = rx.poll_timeout(t);
        }
        let msg: Vec<u8> = (0..100).collect();
        let mut seg = Segmenter::new(&msg, Mode::Stream).unwrap();
        let mut last = Ok(None);
        // A new first frame starts over whatever was in progress.
        while let Some(f) = seg.poll_frame(t).unwrap() {
            last = rx.push(f.as_slice(), t);
        }
        prop_assert_eq!(last, Ok(Some(100)));
        prop_assert_eq!(rx.message(), &msg[..]);
    }

    /// Frames padded to 8 bytes with any pad value (ISO-TP practice) read as the exact
    /// ones: a single frame, the last consecutive frame and flow control.
    #[test]
    fn padded_frames_read_as_the_exact_ones(
        msg in proptest::collection::vec(any::<u8>(), 1..120),
        pad in any::<u8>(),
    ) {
        let padded = |f: &[u8]| {
            let mut v = f.to_vec();
            v.resize(8, pad);
            v
        };
        let mut exact = Reassembler::<256>::new();
        let mut rx = Reassembler::<256>::new();
        let mut seg = Segmenter::new(&msg, Mode::Stream).unwrap();
        let (mut a, mut b) = (Ok(None), Ok(None));
        while let Some(f) = seg.poll_frame(0).unwrap() {
            a = exact.push(f.as_slice(), 0);
            b = rx.push(&padded(f.as_slice()), 0);
        }
        prop_assert_eq!(a, Ok(Some(msg.len())));
        prop_assert_eq!(b, Ok(Some(msg.len())));
        prop_assert_eq!(rx.message(), &msg[..]);
        for status in [FlowStatus::Continue { window: 8 }, FlowStatus::Wait, FlowStatus::Abort] {
            let f = status.to_frame_data(1);
            prop_assert_eq!(FlowStatus::from_frame_data(&padded(f.as_slice())), Some(status));
        }
    }

    #[test]
    fn plans_round_trip_and_corruption_is_detected(
        n in 1usize..40,
        flips in proptest::collection::vec((any::<usize>(), 0u8..8), 1..4),
        garbage in proptest::collection::vec(any::<u8>(), 0..200),
    ) {
        let steps: Vec<PlanStep> = (0..n).map(|i| PlanStep {
            t_s: i as f32 * 0.1,
            object_pose_world: Pose { pos_m: [i as f32, 0.5, -0.25], quat_wxyz: [1.0, 0.0, 0.0, 0.0] },
            sliding_finger: (i % 3) as u8,
            fingertip_palm_m: [[0.01, 0.02, 0.03]; 3],
            finger_joints_rad: [[0.1, -0.2, 0.3]; 3],
            arm_joints_rad: [0.1; 6],
        }).collect();
        let plan = Plan::new(steps);
        let bytes = plan.encode().unwrap();
        prop_assert_eq!(&Plan::decode(&bytes).unwrap(), &plan);
        // Arbitrary bytes and bit-flipped plans: decode may succeed only if it yields a
        // valid plan; it never panics.
        let _ = Plan::decode(&garbage);
        let mut bad = bytes.clone();
        for (pos, bit) in flips {
            let i = pos % bad.len();
            bad[i] ^= 1 << bit;
        }
        if let Ok(p) = Plan::decode(&bad) {
            prop_assert!(protocol::plan::validate(&p.encode().unwrap()).is_ok());
        }
        // Truncation is always detected.
        prop_assert!(Plan::decode(&bytes[..bytes.len() - 1]).is_err());
    }
}
