//! Faults at node level: heartbeat loss, encoder jump, following error and motion
//! before homing. Each must bring the board's joints to rest with the brakes engaged
//! within the documented deadline, and no setpoint is accepted until the faults are
//! cleared.
//!
//! Deadlines (README): heartbeat loss: `host_timeout_ms` (500 ms) + 150 ms after the
//! last host frame; encoder jump and following error: 150 ms after the event
//! (detection in the same 100 us loop sample, stop ramp at 20 rad/s^2 from at most
//! 2 rad/s = 100 ms, then the brakes).
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use protocol::Message;
use protocol::messages::{DriveState, ExecCommand, Faults, NmtCommand, Setpoint};

fn braked_and_still(node: &ArcNode<'_>) -> bool {
    let p = &node.app().hw().plant;
    (0..4).all(|c| p.brake[c] && p.qd_rad_s[c] == 0.0)
}

fn setpoint(axis: u8, q: f64) -> Message<'static> {
    Message::Setpoint(Setpoint::Axis {
        axis,
        position_urad: (q * 1e6) as i32,
        velocity_urad_s: 0,
    })
}

/// Run in 1 ms slices until `cond`; returns the time taken (us) or None after `max_us`.
fn time_until(
    rig: &mut NodeRig,
    node: &mut ArcNode<'_>,
    max_us: u64,
    mut cond: impl FnMut(&ArcNode<'_>) -> bool,
) -> Option<u64> {
    let start = rig.clock.now_us;
    while rig.clock.now_us - start <= max_us {
        if cond(node) {
            return Some(rig.clock.now_us - start);
        }
        rig.run(node, 1_000);
    }
    None
}

#[test]
fn heartbeat_loss_stops_and_brakes_then_refuses_setpoints_until_cleared() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    // Moving when the host goes silent: axis 0 on its way to +0.3 rad.
    let q_target = node.app().axis(0).unwrap().q_rad() + 0.3;
    node.app_mut()
        .axis_mut(0)
        .unwrap()
        .move_to(q_target, 0.5)
        .unwrap();
    rig.run(&mut node, 100_000);
    assert!(node.app().hw().plant.qd_rad_s[0].abs() > 0.4);
    rig.syncing = false;
    let silent_from = rig.sync_sent_us.last().unwrap().1;
    let t = time_until(&mut rig, &mut node, 1_000_000, braked_and_still).expect("safe state");
    let since_last_frame = rig.clock.now_us - silent_from;
    println!("heartbeat loss: braked and still {since_last_frame} us after the last host frame");
    assert!(since_last_frame <= 650_000, "{since_last_frame} us");
    assert!(t > 0);
    assert!(node.faults().contains(Faults::HEARTBEAT_LOSS));
    assert_eq!(node.drive(), DriveState::Fault);
    // The host is back: a setpoint is not accepted while the fault is latched.
    rig.syncing = true;
    let q_held = node.app().hw().plant.q_rad[1];
    rig.send(&setpoint(1, q_held + 0.02));
    rig.run(&mut node, 200_000);
    assert!(
        (node.app().hw().plant.q_rad[1] - q_held).abs() < 1e-9,
        "did not move"
    );
    assert!((node.app().axis(1).unwrap().q_ref_rad() - q_held).abs() < 1e-3);
    // Clear, operational, enable: now it is accepted.
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    assert!(node.faults().is_empty(), "{:?}", node.faults());
    assert_eq!(node.drive(), DriveState::Enabled);
    rig.send(&setpoint(1, q_held + 0.02));
    rig.run(&mut node, 400_000);
    let q = node.app().hw().plant.q_rad[1];
    assert!(
        (q - (q_held + 0.02)).abs() < 1e-3,
        "moved to the setpoint: {q}"
    );
}

#[test]
fn encoder_jump_brakes_within_deadline_and_needs_rehoming() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    node.app_mut().hw_mut().plant.encoder_glitch_counts[2] = 3_000;
    let t = time_until(&mut rig, &mut node, 500_000, braked_and_still).expect("safe state");
    println!("encoder jump: braked and still after {t} us");
    assert!(t <= 150_000);
    assert!(node.faults().contains(Faults::ENCODER_JUMP));
    assert!(!node.app().axis(2).unwrap().is_homed());
    rig.send(&setpoint(0, node.app().hw().plant.q_rad[0] + 0.01));
    let q0 = node.app().hw().plant.q_rad[0];
    rig.run(&mut node, 100_000);
    assert_eq!(node.app().hw().plant.q_rad[0], q0, "setpoint refused");
    // After clearing, enabling re-homes the faulty axis before motion is possible.
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 20_000);
    assert!(node.app().axis(2).unwrap().is_homed(), "pot homing again");
}

#[test]
fn following_error_brakes_within_deadline() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    let q_before = node.app().hw().plant.q_rad[0];
    // A setpoint jump larger than the 0.1 rad following-error limit.
    rig.send(&setpoint(0, q_before + 0.15));
    let t = time_until(&mut rig, &mut node, 500_000, braked_and_still).expect("safe state");
    println!("following error: braked and still after {t} us");
    assert!(t <= 150_000);
    assert!(node.faults().contains(Faults::FOLLOWING_ERROR));
    assert!((node.app().hw().plant.q_rad[0] - q_before).abs() < 0.02);
}

#[test]
fn motion_before_homing_latches_not_homed() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node(PUMA_NOMINAL_Q_RAD, &mut a, &mut b);
    rig.run(&mut node, 10_000);
    let plan = arm_plan(PUMA_NOMINAL_Q_RAD, [0.1; 4], 0.3, 0.4);
    rig.upload(&mut node, &board1_part(&plan));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 20_000);
    assert!(!node.app().homed(), "index homing still searching");
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: rig.tick + 2,
    }));
    rig.run(&mut node, 10_000);
    assert!(
        node.faults().contains(Faults::NOT_HOMED),
        "{:?}",
        node.faults()
    );
    assert_eq!(node.drive(), DriveState::Fault);
}
