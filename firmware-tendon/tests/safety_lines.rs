//! The hand controller's digital lines (embedded-hal pins on the simulated board):
//! the amplifier enables follow the drive state, and an open emergency-stop chain
//! takes every motor's current away within one frame, latches the emergency stop and
//! tells the other boards.

mod common;

use common::*;
use protocol::Message;
use protocol::messages::{DriveState, Faults, NmtCommand, StopReason};

fn enables(rig: &NodeRig) -> [bool; 3] {
    core::array::from_fn(|f| rig.node.app().io().lines.amplifier_enable[f].high)
}

/// What the controller commands (before the simulated lines decide).
fn commanded(rig: &NodeRig) -> Vec<f64> {
    rig.node.app().io().commanded_a.to_vec()
}

#[test]
fn the_amplifiers_follow_the_drives_and_an_open_chain_cuts_every_motor() {
    let mut rig = NodeRig::new(Q0, 0);
    rig.run_us(20_000);
    assert_eq!(
        enables(&rig),
        [false; 3],
        "off before the drives are enabled"
    );
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(200_000);
    assert_eq!(rig.node.drive(), DriveState::Enabled);
    assert_eq!(enables(&rig), [true; 3]);
    assert!(
        commanded(&rig).iter().any(|i| *i != 0.0),
        "pretension current"
    );
    // The chain opens between two frames: the next frame has every motor off.
    rig.received.clear();
    rig.node.app_mut().io_mut().lines.estop_chain_closed.high = false;
    rig.run_us(1_000);
    assert_eq!(enables(&rig), [false; 3]);
    assert!(
        commanded(&rig).iter().all(|i| i.abs() < 1e-3),
        "{:?}",
        commanded(&rig)
    );
    rig.run_us(10_000);
    assert!(
        rig.node.faults().contains(Faults::EMERGENCY_STOP),
        "{:?}",
        rig.node.faults()
    );
    assert_eq!(rig.node.drive(), DriveState::Fault);
    let told = rig.received.iter().any(|r| {
        matches!(
            r.message(),
            Ok(Message::EmergencyStop(e)) if e.reason == StopReason::NodeFault(Faults::EMERGENCY_STOP)
        )
    });
    assert!(told, "EmergencyStop sent to the other boards");
    // Closed again and cleared: the motors come back.
    rig.node.app_mut().io_mut().lines.estop_chain_closed.high = true;
    rig.run_us(5_000);
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(200_000);
    assert!(rig.node.faults().is_empty(), "{:?}", rig.node.faults());
    assert_eq!(enables(&rig), [true; 3]);
}
