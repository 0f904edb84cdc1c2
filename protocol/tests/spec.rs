//! PROTOCOL.md against the code: every message class, every variant of every wire
//! enum, every parameter, nack reason and fault has its entry in the section where a
//! reader looks for it. The variant lists are checked complete by decoding: the
//! discriminant after the last listed variant must not decode, so a variant added to
//! the code without being listed here fails this test, and one listed here without
//! its entry in PROTOCOL.md fails it too. The golden byte vectors are checked against
//! the document in `golden.rs`.

use protocol::messages::*;
use protocol::{Message, MessageClass};
use serde::Deserialize;

fn spec() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../PROTOCOL.md");
    std::fs::read_to_string(path).expect("PROTOCOL.md at the workspace root")
}

/// The text of the level-2 section `heading` (up to the next level-2 heading).
fn section(spec: &str, heading: &str) -> String {
    let start = spec
        .find(&format!("\n## {heading}\n"))
        .unwrap_or_else(|| panic!("PROTOCOL.md has no section `## {heading}`"));
    let body = &spec[start + heading.len() + 5..];
    body[..body.find("\n## ").unwrap_or(body.len())].to_string()
}

/// The variant name of a value: its Debug form up to the first space or parenthesis.
fn variant_name(v: &impl std::fmt::Debug) -> String {
    let text = format!("{v:?}");
    text.split([' ', '(', '{'])
        .next()
        .unwrap_or_default()
        .to_string()
}

/// `all` lists every variant of `T` in declaration order: each encodes with its index
/// as discriminant, and the next discriminant does not decode.
fn complete<T: serde::Serialize + Deserialize<'static> + std::fmt::Debug>(all: &[T]) {
    for (i, v) in all.iter().enumerate() {
        let bytes = postcard::to_allocvec(v).unwrap();
        assert_eq!(
            usize::from(bytes[0]),
            i,
            "{v:?} is variant {} of {}, listed as {i}",
            bytes[0],
            std::any::type_name::<T>()
        );
    }
    let mut next = vec![all.len() as u8];
    next.extend([0u8; 64]);
    let next: &'static [u8] = Box::leak(next.into_boxed_slice());
    assert!(
        postcard::from_bytes::<T>(next).is_err(),
        "{} has a variant after {:?} that this test does not list",
        std::any::type_name::<T>(),
        all.last()
    );
}

/// Every name in `names` appears in backticks in `text`.
fn listed(text: &str, where_: &str, names: impl IntoIterator<Item = String>) {
    let missing: Vec<String> = names
        .into_iter()
        .filter(|n| !text.contains(&format!("`{n}`")))
        .collect();
    assert!(
        missing.is_empty(),
        "PROTOCOL.md, section {where_}: no entry for {missing:?}"
    );
}

fn names<T: std::fmt::Debug>(all: &[T]) -> Vec<String> {
    all.iter().map(variant_name).collect()
}

#[test]
fn every_message_class_and_wire_enum_variant_is_specified() {
    let spec = spec();
    let ids = section(&spec, "Identifiers");
    listed(&ids, "Identifiers", names(MessageClass::ALL));
    let messages = section(&spec, "Messages");
    listed(&messages, "Messages", names(MessageClass::ALL));
    // One message type per class: the samples cover every class once.
    let samples = [
        Message::EmergencyStop(EmergencyStop {
            reason: StopReason::Operator,
        }),
        Message::Sync(Sync { tick: 0 }),
        Message::Nmt(NmtCommand::Reset),
        Message::Heartbeat(Heartbeat {
            state: NodeState::Initialising,
            drive: DriveState::Disabled,
            uptime_s: 0,
            faults: Faults::NONE,
            trust: UploadTrust::NoKey,
        }),
        Message::Setpoint(Setpoint::Fingertip {
            finger: 0,
            tip_palm_um: [0; 3],
        }),
        Message::Telemetry(Telemetry::Bus {
            rx_overruns: 0,
            tx_errors: 0,
            rx_errors: 0,
        }),
        Message::ExecCommand(ExecCommand::Pause),
        Message::ExecStatus(ExecStatus {
            state: ExecState::Idle,
            step: 0,
            tick: 0,
        }),
        Message::ParamRequest(ParamRequest::Read(ParamId::PlanLength)),
        Message::ParamResponse(ParamResponse {
            id: ParamId::PlanLength,
            result: Ok(ParamValue::U32(0)),
        }),
        Message::BulkRequest(BulkRequest::Commit),
        Message::BulkResponse(BulkResponse::Ack {
            stage: BulkStage::Begun,
            next_offset: 0,
        }),
        Message::Boot(Boot {
            kind: NodeKind::ArcAxes,
            version: [0; 3],
            trust: UploadTrust::NoKey,
        }),
    ];
    let classes: std::collections::BTreeSet<_> = samples.iter().map(|m| m.class()).collect();
    assert_eq!(
        classes.len(),
        MessageClass::ALL.len(),
        "a message per class"
    );
    listed(&messages, "Messages (Message)", names(&samples));
    for message_struct in [
        "EmergencyStop",
        "Sync",
        "Heartbeat",
        "Boot",
        "ExecStatus",
        "ParamResponse",
    ] {
        listed(
            &messages,
            "Messages (structs)",
            [message_struct.to_string()],
        );
    }

    let node_states = [
        NodeState::Initialising,
        NodeState::PreOperational,
        NodeState::Operational,
        NodeState::Stopped,
    ];
    complete(&node_states);
    let drive_states = [
        DriveState::Disabled,
        DriveState::Enabled,
        DriveState::QuickStop,
        DriveState::Fault,
    ];
    complete(&drive_states);
    let nmt = [
        NmtCommand::Reset,
        NmtCommand::EnterPreOperational,
        NmtCommand::EnterOperational,
        NmtCommand::Stop,
        NmtCommand::EnableDrives,
        NmtCommand::DisableDrives,
        NmtCommand::ClearFaults,
    ];
    complete(&nmt);
    let kinds = [
        NodeKind::ArcAxes,
        NodeKind::TendonHand,
        NodeKind::Bootloader,
    ];
    complete(&kinds);
    let trust = [
        UploadTrust::Provisioned,
        UploadTrust::Development,
        UploadTrust::NoKey,
    ];
    complete(&trust);
    let targets = [BulkTarget::Plan, BulkTarget::Firmware];
    complete(&targets);
    let stages = [
        BulkStage::Begun,
        BulkStage::Receiving,
        BulkStage::Committed,
        BulkStage::Activating,
        BulkStage::Aborted,
    ];
    complete(&stages);
    let limits = [
        LimitKind::Position,
        LimitKind::Velocity,
        LimitKind::Acceleration,
    ];
    complete(&limits);
    let exec_states = [
        ExecState::Idle,
        ExecState::Armed,
        ExecState::Running,
        ExecState::Paused,
        ExecState::Done,
        ExecState::Aborted,
    ];
    complete(&exec_states);
    let stops = [
        StopReason::Operator,
        StopReason::HostFault,
        StopReason::NodeFault(Faults::NONE),
    ];
    complete(&stops);
    let setpoints = [
        Setpoint::Axis {
            axis: 0,
            position_urad: 0,
            velocity_urad_s: 0,
        },
        Setpoint::Fingertip {
            finger: 0,
            tip_palm_um: [0; 3],
        },
    ];
    complete(&setpoints);
    let telemetry = [
        Telemetry::Axis {
            axis: 0,
            position_urad: 0,
            velocity_urad_s: 0,
            current_ma: 0,
        },
        Telemetry::Tendons {
            finger: 0,
            tension_cn: [0; 4],
        },
        Telemetry::Fingertip {
            finger: 0,
            tip_palm_um: [0; 3],
        },
        Telemetry::Timing {
            task: 0,
            max_exec_us: 0,
            overruns: 0,
        },
        Telemetry::Bus {
            rx_overruns: 0,
            tx_errors: 0,
            rx_errors: 0,
        },
    ];
    complete(&telemetry);
    let values = [ParamValue::U32(0), ParamValue::F32(0.0)];
    complete(&values);
    let param_requests = [
        ParamRequest::Read(ParamId::HeartbeatPeriodMs),
        ParamRequest::Write(ParamId::HeartbeatPeriodMs, ParamValue::U32(0)),
    ];
    complete(&param_requests);
    let bulk_requests = [
        BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 0,
            crc32: 0,
        },
        BulkRequest::Chunk {
            offset: 0,
            data: &[],
        },
        BulkRequest::Commit,
        BulkRequest::Activate,
        BulkRequest::Abort,
    ];
    complete(&bulk_requests);
    let bulk_responses = [
        BulkResponse::Ack {
            stage: BulkStage::Begun,
            next_offset: 0,
        },
        BulkResponse::Nack {
            reason: NackReason::WrongState,
            next_offset: 0,
        },
    ];
    complete(&bulk_responses);
    let exec = [
        ExecCommand::StartAtTick { tick: 0 },
        ExecCommand::Pause,
        ExecCommand::Resume,
        ExecCommand::Abort,
    ];
    complete(&exec);
    for (what, list) in [
        ("NodeState", names(&node_states)),
        ("DriveState", names(&drive_states)),
        ("NmtCommand", names(&nmt)),
        ("NodeKind", names(&kinds)),
        ("UploadTrust", names(&trust)),
        ("BulkTarget", names(&targets)),
        ("BulkStage", names(&stages)),
        ("LimitKind", names(&limits)),
        ("ExecState", names(&exec_states)),
        ("StopReason", names(&stops)),
        ("Setpoint", names(&setpoints)),
        ("Telemetry", names(&telemetry)),
        ("ParamValue", names(&values)),
        ("ParamRequest", names(&param_requests)),
        ("BulkRequest", names(&bulk_requests)),
        ("BulkResponse", names(&bulk_responses)),
        ("ExecCommand", names(&exec)),
    ] {
        listed(&messages, &format!("Messages ({what})"), list);
    }
}

#[test]
fn every_nack_reason_is_specified() {
    let all = [
        NackReason::WrongState,
        NackReason::NoTransfer,
        NackReason::BadTarget,
        NackReason::TooLarge,
        NackReason::BadOffset,
        NackReason::Overrun,
        NackReason::Incomplete,
        NackReason::CrcMismatch,
        NackReason::Invalid,
        NackReason::BadSignature,
        NackReason::Unsigned,
        NackReason::Replayed,
        NackReason::WrongContent,
        NackReason::OutOfLimits {
            step: 0,
            joint: 0,
            kind: LimitKind::Position,
        },
        NackReason::Storage,
        NackReason::NoKey,
        NackReason::Busy,
    ];
    complete(&all);
    listed(
        &section(&spec(), "Nack reasons"),
        "Nack reasons",
        names(&all),
    );
}

#[test]
fn every_parameter_and_parameter_error_is_specified() {
    let all = [
        ParamId::HeartbeatPeriodMs,
        ParamId::HostTimeoutMs,
        ParamId::SyncPeriodUs,
        ParamId::TelemetryPeriodMs,
        ParamId::PositionGain(0),
        ParamId::VelocityGain(0),
        ParamId::VelocityIntegralGain(0),
        ParamId::CurrentLimitA(0),
        ParamId::PositionMinRad(0),
        ParamId::PositionMaxRad(0),
        ParamId::FollowingErrorMaxRad(0),
        ParamId::TensionMinN,
        ParamId::TensionMaxN,
        ParamId::FirmwareVersion,
        ParamId::PlanCrc32,
        ParamId::PlanLength,
        ParamId::UploadCounter(BulkTarget::Plan),
        ParamId::ReadyForMotion,
        ParamId::ForceAxes,
        ParamId::ForceReferenceN(0),
        ParamId::ContactForceN(0),
    ];
    complete(&all);
    let errors = [
        ParamError::Unknown,
        ParamError::ReadOnly,
        ParamError::WrongType,
        ParamError::OutOfRange,
        ParamError::WrongState,
    ];
    complete(&errors);
    let params = section(&spec(), "Parameters");
    listed(&params, "Parameters", names(&all));
    listed(&params, "Parameters (ParamError)", names(&errors));
}

#[test]
fn every_fault_is_specified() {
    let faults = section(&spec(), "Faults");
    let mut named = 0;
    for bit in 0..16 {
        let f = Faults(1 << bit);
        if let Some(name) = f.names().next() {
            named += 1;
            listed(&faults, "Faults", [name.to_string()]);
            // The bit value on the line that names the fault.
            let hex = format!("0x{:04x}", 1u32 << bit);
            let row = faults
                .lines()
                .any(|l| l.contains(&format!("`{name}`")) && l.to_lowercase().contains(&hex));
            assert!(
                row,
                "PROTOCOL.md, section Faults: no line with `{name}` and its bit value {hex}"
            );
        }
    }
    assert!(named >= 13, "{named}");
}
