//! What a second sender on the bus, with no key, cannot do to an ARC board: keep its
//! watchdog fed with garbage, widen its joint limits or move them under the loop,
//! loosen the host supervision, restart a stopped axis with a setpoint, or wipe a
//! latched emergency stop with a restart. (Well-formed commands from a second sender
//! are still obeyed: the control plane is not authenticated, see SECURITY.md.)

mod common;
use common::*;
use embedded_can::Frame;
use embedded_can::nb::Can;
use firmware_arc::axis::AxisState;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use protocol::id::{FrameId, MessageClass};
use protocol::messages::{
    DriveState, EmergencyStop, ExecCommand, Faults, NmtCommand, ParamError, ParamId, ParamRequest,
    ParamValue, Setpoint, StopReason,
};
use protocol::transport::{Mode, Segmenter};
use protocol::{Message, NodeId};
use robot_model::ARM_JOINT_LIMITS;
use virtual_can::{VirtualCan, VirtualFrame};

/// Board 1's part of a plan moving joints 1-4 from the nominal pose.
fn moving_plan() -> Vec<u8> {
    board1_part(&arm_plan(
        PUMA_NOMINAL_Q_RAD,
        [0.3, -0.2, 0.25, 0.4],
        0.8,
        1.0,
    ))
}

/// The node's answer to a parameter request from the host (host-link's client, one
/// try: a lost answer is a test failure here).
fn param(
    rig: &mut NodeRig,
    node: &mut ArcNode<'_>,
    req: ParamRequest,
) -> Result<ParamValue, ParamError> {
    use host_link::client::{self, Polled, Retry};
    let port = &mut rig.port;
    let mut idle = |now| node.poll(port, now);
    let mut x = Polled {
        host: &mut rig.host,
        clock: &mut rig.clock,
        idle: &mut idle,
    };
    let retry = Retry {
        tries: 1,
        timeout_us: 5_000,
    };
    let answer = match req {
        ParamRequest::Read(id) => client::read_param(&mut x, NODE, id, retry),
        ParamRequest::Write(id, value) => client::write_param(&mut x, NODE, id, value, retry),
    };
    answer.expect("the link").expect("a parameter response")
}

/// One frame to `NODE` on `class` carrying `payload` in the transport's framing.
fn framed(class: MessageClass, payload: &[u8]) -> VirtualFrame {
    let data = Segmenter::new(payload, Mode::Stream)
        .unwrap()
        .poll_frame(0)
        .unwrap()
        .unwrap();
    data.to_frame(FrameId::new(class, NODE).id()).unwrap()
}

#[test]
fn garbage_from_a_second_sender_does_not_feed_the_watchdog() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    let mut intruder: VirtualCan = rig.bus.attach();
    // Frames on host-to-node ids: broken framing, and well framed payloads that do
    // not decode (an NMT command that does not exist, a truncated parameter request).
    let garbage = [
        VirtualFrame::new(FrameId::new(MessageClass::Nmt, NODE).id(), &[0xFF; 8]).unwrap(),
        framed(MessageClass::Nmt, &[0x7F]),
        framed(MessageClass::ParamRequest, &[0x01]),
        VirtualFrame::new(
            FrameId::new(MessageClass::Sync, NodeId::BROADCAST).id(),
            &[0xC0, 0xFF, 0xEE],
        )
        .unwrap(),
    ];
    rig.syncing = false;
    let timeout_us = 500_000;
    let mut sent = 0;
    for _ in 0..(2 * timeout_us / 5_000) {
        intruder.transmit(&garbage[sent % garbage.len()]).unwrap();
        sent += 1;
        rig.run(&mut node, 5_000);
        if node.faults().contains(Faults::HEARTBEAT_LOSS) {
            break;
        }
    }
    assert!(
        node.faults().contains(Faults::HEARTBEAT_LOSS),
        "still supervised after {sent} garbage frames: {:?}",
        node.faults()
    );
    assert!(node.stats().transport_errors + node.stats().decode_errors > 0);
    assert_ne!(node.drive(), DriveState::Enabled);
}

#[test]
fn joint_limits_never_widen_and_do_not_move_under_the_loop() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    let write = |v: f32| ParamRequest::Write(ParamId::PositionMaxRad(0), ParamValue::F32(v));
    // Enabled: not even a narrower range.
    for v in [1.0e6, 1.0] {
        assert_eq!(
            param(&mut rig, &mut node, write(v)),
            Err(ParamError::WrongState),
            "{v}"
        );
    }
    rig.send(&Message::Nmt(NmtCommand::DisableDrives));
    rig.run(&mut node, 300_000);
    assert!(!node.app().closed_loop(), "every axis unpowered");
    // Disabled: narrower within the hard range only; the hard limit itself, read
    // back as f32, may be written again.
    let hard = ARM_JOINT_LIMITS[0].max_rad;
    assert_eq!(
        param(&mut rig, &mut node, write(1.0e6)),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        param(&mut rig, &mut node, write(hard as f32 + 1e-3)),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        param(&mut rig, &mut node, write(1.0)),
        Ok(ParamValue::F32(1.0))
    );
    assert_eq!(
        param(&mut rig, &mut node, write(hard as f32)),
        Ok(ParamValue::F32(hard as f32))
    );
    assert!(node.app().axis(0).unwrap().drive.q_max_rad <= hard);
    let min = ParamRequest::Write(ParamId::PositionMinRad(0), ParamValue::F32(-1.0e6));
    assert_eq!(param(&mut rig, &mut node, min), Err(ParamError::OutOfRange));
}

#[test]
fn the_host_timeout_has_a_ceiling_and_is_not_loosened_while_supervised() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    let write = |v: u32| ParamRequest::Write(ParamId::HostTimeoutMs, ParamValue::U32(v));
    assert_eq!(
        param(&mut rig, &mut node, write(60_000)),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        param(&mut rig, &mut node, write(1_000)),
        Err(ParamError::WrongState)
    );
    rig.send(&Message::Nmt(NmtCommand::DisableDrives));
    rig.send(&Message::Nmt(NmtCommand::EnterPreOperational));
    rig.run(&mut node, 10_000);
    let ceiling = *node_shell::HOST_TIMEOUT_RANGE_MS.end();
    assert_eq!(
        param(&mut rig, &mut node, write(ceiling + 1)),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        param(&mut rig, &mut node, write(ceiling)),
        Ok(ParamValue::U32(ceiling))
    );
}

#[test]
fn a_setpoint_does_not_restart_a_quick_stopped_axis() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    rig.send(&Message::ExecCommand(ExecCommand::Abort));
    rig.run(&mut node, 200_000);
    assert_eq!(node.app().axis(0).unwrap().state(), AxisState::QuickStop);
    let q0 = node.app().hw().plant.q_rad[0];
    let rejected = node.app().rejected_setpoints();
    let mut intruder = host_link::HostLink::new(rig.bus.attach());
    intruder
        .send(
            NODE,
            &Message::Setpoint(Setpoint::Axis {
                axis: 0,
                position_urad: ((q0 + 0.2) * 1e6) as i32,
                velocity_urad_s: 0,
            }),
        )
        .unwrap();
    intruder.pump(rig.clock.now_us);
    rig.run(&mut node, 500_000);
    assert_eq!(node.app().axis(0).unwrap().state(), AxisState::QuickStop);
    assert_eq!(node.app().rejected_setpoints(), rejected + 1);
    let moved = (node.app().hw().plant.q_rad[0] - q0).abs();
    assert!(moved < 1e-3, "moved {moved} rad");
    // The explicit enable brings it back.
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 10_000);
    assert_eq!(node.app().axis(0).unwrap().state(), AxisState::Enabled);
}

#[test]
fn a_restart_does_not_clear_a_latched_emergency_stop() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    rig.send(&Message::EmergencyStop(EmergencyStop {
        reason: StopReason::Operator,
    }));
    rig.run(&mut node, 10_000);
    assert!(node.faults().contains(Faults::EMERGENCY_STOP));
    rig.send(&Message::Nmt(NmtCommand::Reset));
    rig.run(&mut node, 10_000);
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 10_000);
    assert!(
        node.faults().contains(Faults::EMERGENCY_STOP),
        "{:?}",
        node.faults()
    );
    assert_ne!(node.drive(), DriveState::Enabled);
    // Only the explicit clear releases it; the drives stay off until enabled.
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.run(&mut node, 10_000);
    assert!(node.faults().is_empty());
    assert_eq!(node.drive(), DriveState::Disabled);
}

#[test]
fn a_second_senders_sync_neither_starts_an_armed_plan_early_nor_turns_time_back() {
    use protocol::messages::{ExecState, Sync};
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, Some(&moving_plan()));
    let start = rig.tick + 1_000;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: start,
    }));
    rig.run(&mut node, 20_000);
    assert_eq!(node.app().player().state(), ExecState::Armed);
    let mut intruder = host_link::HostLink::new(rig.bus.attach());
    let mut spoof = |rig: &mut NodeRig, node: &mut ArcNode<'_>, tick: u32| {
        intruder
            .send(NodeId::BROADCAST, &Message::Sync(Sync { tick }))
            .unwrap();
        intruder.pump(rig.clock.now_us);
        rig.run(node, 3_000);
    };
    // The start tick at once, 1,000 ticks early: not followed.
    spoof(&mut rig, &mut node, start);
    rig.run(&mut node, 20_000);
    assert_eq!(node.app().player().state(), ExecState::Armed);
    assert_eq!(node.stats().sync_ignored, 1);
    // Armed again on a near tick, the plan starts on the host's own ticks; then time
    // turned back under the running plan is not followed either.
    rig.send(&Message::ExecCommand(ExecCommand::Abort));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 20_000);
    let start = rig.tick + 3;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: start,
    }));
    rig.run(&mut node, 60_000);
    assert_eq!(node.app().player().state(), ExecState::Running);
    let now = node.sync().unwrap().tick;
    spoof(&mut rig, &mut node, now - 5);
    assert!(node.sync().unwrap().tick >= now, "{:?}", node.sync());
    assert_eq!(node.stats().sync_ignored, 2);
    assert_eq!(node.app().player().state(), ExecState::Running);
}

/// The host's own session change is still followed: a board armed while it still holds
/// the previous session's last tick (it missed the new session's first ticks) takes
/// the new, lower ticks and starts on them.
#[test]
fn an_armed_board_follows_a_new_host_session_numbering_from_one() {
    use protocol::messages::ExecState;
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    rig.tick = 5_000;
    let mut node = enabled_node(&mut rig, &mut a, &mut b, Some(&moving_plan()));
    assert!(node.sync().unwrap().tick > 5_000);
    // A new host session: ticks from 1, armed before the board saw any of them.
    rig.syncing = false;
    rig.tick = 1;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick { tick: 10 }));
    rig.run(&mut node, 5_000);
    assert_eq!(node.app().player().state(), ExecState::Armed);
    rig.syncing = true;
    rig.run(&mut node, 150_000);
    assert_eq!(node.app().player().state(), ExecState::Running);
    assert_eq!(node.stats().sync_ignored, 0);
}
