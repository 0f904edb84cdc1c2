//! The board's digital lines (embedded-hal pins on the simulated board): the
//! amplifier enables follow the drive state, the hardware emergency-stop chain drops
//! every drive within one control period with the brakes applied and tells the other
//! boards, a limit switch latches a position-limit fault, and the pins fail safe.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use embedded_hal::digital::{ErrorType, InputPin};
use firmware_arc::hw::DigitalLines;
use firmware_arc::plant::LIMIT_SWITCH_MARGIN_RAD;
use node_shell::lines::SimLine;
use protocol::Message;
use protocol::messages::{DriveState, ExecCommand, ExecState, Faults, NmtCommand, StopReason};

fn amplifiers(node: &ArcNode<'_>) -> [bool; 4] {
    core::array::from_fn(|c| node.app().hw().lines.amplifier_enable[c].high)
}

#[test]
fn the_amplifier_enables_follow_the_drive_state() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let q0 = firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    let mut config = firmware_arc::app::ArcConfig::new(topology::ARC_1_JOINTS);
    config.homing = firmware_arc::axis::HomingMethod::Potentiometer;
    let mut node = arc_node_with(q0, config, &mut a, &mut b);
    rig.run(&mut node, 10_000);
    assert_eq!(
        amplifiers(&node),
        [false; 4],
        "off before the drives are enabled"
    );
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    assert_eq!(node.drive(), DriveState::Enabled);
    assert_eq!(amplifiers(&node), [true; 4]);
    let lines = &node.app().hw().lines;
    assert!(
        lines.brake_release.iter().all(|l| l.high),
        "brakes released"
    );
    rig.send(&Message::Nmt(NmtCommand::DisableDrives));
    rig.run(&mut node, 10_000);
    assert_eq!(amplifiers(&node), [false; 4], "off again");
    let lines = &node.app().hw().lines;
    assert!(
        lines.brake_release.iter().all(|l| !l.high),
        "brakes engaged"
    );
}

#[test]
fn an_open_emergency_stop_chain_drops_every_drive_within_one_control_period() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let q0 = firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    let plan = arm_plan(q0, [0.3, -0.2, 0.25, 0.3], 0.8, 1.0);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, Some(&board1_part(&plan)));
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: rig.tick + 2,
    }));
    rig.run(&mut node, 300_000);
    assert_eq!(node.app().player().state(), ExecState::Running);
    let moving = node.app().hw().plant.qd_rad_s;
    assert!(moving[..4].iter().any(|v| v.abs() > 0.1), "{moving:?}");
    // The chain opens (a hardware e-stop button) between two control samples.
    rig.received.clear();
    node.app_mut().hw_mut().lines.estop_chain_closed.high = false;
    rig.run(&mut node, LOOP_US);
    let hw = node.app().hw();
    for c in 0..4 {
        assert!(
            hw.plant.brake[c],
            "joint {c} braked within one control period"
        );
        assert_eq!(hw.commanded_a[c], 0.0, "joint {c}: no current commanded");
    }
    assert_eq!(amplifiers(&node), [false; 4]);
    rig.run(&mut node, 5_000);
    assert!(
        node.faults().contains(Faults::EMERGENCY_STOP),
        "{:?}",
        node.faults()
    );
    assert_eq!(node.drive(), DriveState::Fault);
    assert_ne!(node.app().player().state(), ExecState::Done);
    // The other boards are told (they latch any node's stop).
    let told = rig.received.iter().any(|r| {
        r.node == NODE
            && matches!(
                r.message(),
                Ok(Message::EmergencyStop(e)) if e.reason == StopReason::NodeFault(Faults::EMERGENCY_STOP)
            )
    });
    assert!(told, "EmergencyStop sent");
    // While the chain stays open nothing re-enables, ClearFaults included.
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 20_000);
    assert!(node.faults().contains(Faults::EMERGENCY_STOP));
    assert_eq!(amplifiers(&node), [false; 4]);
    // Chain closed again, faults cleared: the drives come back.
    node.app_mut().hw_mut().lines.estop_chain_closed.high = true;
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    assert!(node.faults().is_empty(), "{:?}", node.faults());
    assert_eq!(node.drive(), DriveState::Enabled);
    assert_eq!(amplifiers(&node), [true; 4]);
}

#[test]
fn a_tripped_limit_switch_latches_a_position_limit_fault_and_brakes() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    rig.run(&mut node, 10_000);
    assert!(node.faults().is_empty());
    // Joint 3 overran its range (a broken coupling): past the switch.
    let q_max = node.app().hw().plant.arm.q_max_rad[2];
    node.app_mut().hw_mut().plant.q_rad[2] = q_max + 1.5 * LIMIT_SWITCH_MARGIN_RAD;
    rig.run(&mut node, LOOP_US);
    assert!(
        node.app()
            .axis(2)
            .unwrap()
            .faults()
            .contains(Faults::POSITION_LIMIT),
        "latched in the same sample"
    );
    rig.run(&mut node, 300_000);
    assert!(node.faults().contains(Faults::POSITION_LIMIT));
    assert_eq!(node.drive(), DriveState::Fault);
    assert!(node.app().hw().plant.brake[2], "braked");
}

/// An input the board cannot read.
struct Unreadable;

impl ErrorType for Unreadable {
    type Error = embedded_hal::digital::ErrorKind;
}

impl InputPin for Unreadable {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Err(embedded_hal::digital::ErrorKind::Other)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Err(embedded_hal::digital::ErrorKind::Other)
    }
}

#[test]
fn the_lines_fail_safe() {
    // Switches and chain are normally closed: a low (broken wire) input trips.
    let mut lines = DigitalLines {
        amplifier_enable: [SimLine::at(true); 4],
        brake_release: [SimLine::at(true); 4],
        limit_ok: [[SimLine::at(true); 2]; 4],
        home: [SimLine::at(false); 4],
        estop_chain_closed: SimLine::at(true),
    };
    assert!(!lines.estop_open() && !lines.limit_tripped(1));
    lines.limit_ok[1][0].high = false;
    lines.estop_chain_closed.high = false;
    assert!(lines.limit_tripped(1) && lines.estop_open());
    assert!(!lines.limit_tripped(0));
    // Outputs are active high for power: engaging the brake drives the release low.
    lines.set_brake(2, true);
    lines.set_amplifier_enable(3, false);
    assert!(!lines.brake_release[2].high && !lines.amplifier_enable[3].high);
    // An input that cannot be read is a tripped switch and an open chain.
    lines.home[0].high = true;
    assert!(lines.home_switch(0) && !lines.home_switch(1));
    let mut broken = DigitalLines {
        amplifier_enable: [SimLine::default(); 4],
        brake_release: [SimLine::default(); 4],
        limit_ok: core::array::from_fn(|_| [Unreadable, Unreadable]),
        home: core::array::from_fn(|_| Unreadable),
        estop_chain_closed: Unreadable,
    };
    assert!(broken.limit_tripped(0) && broken.estop_open());
    // An unreadable home switch reads off (the homing then finds no edge and faults).
    assert!(!broken.home_switch(0));
}
