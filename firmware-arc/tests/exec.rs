//! Plan execution commands at node level: Pause holds the interpolated point, Resume
//! continues to the end, Abort stops; Timing telemetry reports no overruns.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use firmware_arc::app::ArcConfig;
use firmware_arc::axis::HomingMethod;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use protocol::Message;
use protocol::messages::{ExecCommand, ExecState, NmtCommand, Telemetry};

fn started<'s>(rig: &mut NodeRig, a: &'s mut [u8], b: &'s mut [u8]) -> (ArcNode<'s>, [f64; 4]) {
    let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
    config.homing = HomingMethod::Potentiometer;
    let q0 = PUMA_NOMINAL_Q_RAD;
    let mut node = arc_node_with(q0, config, a, b);
    rig.run(&mut node, 10_000);
    let amp = [0.3, -0.2, 0.25, 0.4];
    rig.upload(&mut node, &board1_part(&arm_plan(q0, amp, 0.8, 1.0)));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    let tick = rig.tick + 2;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick { tick }));
    rig.received.clear();
    rig.run(&mut node, 30_000);
    assert_eq!(node.app().player().state(), ExecState::Running);
    (node, amp)
}

fn statuses(rig: &NodeRig) -> Vec<ExecState> {
    rig.received
        .iter()
        .filter_map(|r| match r.message() {
            Ok(Message::ExecStatus(s)) => Some(s.state),
            _ => None,
        })
        .collect()
}

#[test]
fn pause_holds_and_resume_completes() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let (mut node, amp) = started(&mut rig, &mut a, &mut b);
    rig.run(&mut node, 300_000);
    rig.send(&Message::ExecCommand(ExecCommand::Pause));
    rig.run(&mut node, 100_000);
    let t_paused = node.app().player().t_s();
    let q_paused = node.app().hw().plant.q_rad;
    rig.run(&mut node, 300_000);
    assert_eq!(node.app().player().state(), ExecState::Paused);
    assert_eq!(node.app().player().t_s(), t_paused, "plan time frozen");
    for c in 0..4 {
        let q = node.app().hw().plant.q_rad[c];
        assert!(
            (q - q_paused[c]).abs() < 2e-4,
            "joint {c} holds while paused"
        );
    }
    rig.send(&Message::ExecCommand(ExecCommand::Resume));
    rig.run(&mut node, 1_500_000);
    assert_eq!(node.app().player().state(), ExecState::Done);
    // The board's own angle (potentiometer homing: the plant differs by the pot error).
    for c in 0..4 {
        let q = node.app().axis(c).unwrap().q_measured_rad();
        let want = arm_plan_q(PUMA_NOMINAL_Q_RAD, amp, 0.8, c, 1.0);
        assert!(
            (q - want).abs() < 5e-4,
            "joint {c} at the end: {q} vs {want}"
        );
    }
    let s = statuses(&rig);
    assert!(
        s.contains(&ExecState::Paused) && s.contains(&ExecState::Done),
        "{s:?}"
    );
    // Timing telemetry: the 10 kHz loop never skipped a sample.
    let timing: Vec<_> = rig
        .received
        .iter()
        .filter_map(|r| match r.message() {
            Ok(Message::Telemetry(Telemetry::Timing {
                overruns,
                max_exec_us,
                ..
            })) => Some((overruns, max_exec_us)),
            _ => None,
        })
        .collect();
    assert!(timing.len() >= 10, "{}", timing.len());
    assert!(
        // Lateness is the poll jitter of the host loop (the upload polls less often).
        timing.iter().all(|(o, late)| *o == 0 && *late <= 1000),
        "{timing:?}"
    );
}

#[test]
fn abort_stops_and_holds() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let (mut node, _) = started(&mut rig, &mut a, &mut b);
    rig.run(&mut node, 350_000);
    assert!(node.app().hw().plant.qd_rad_s[3].abs() > 0.3, "moving");
    rig.send(&Message::ExecCommand(ExecCommand::Abort));
    rig.run(&mut node, 150_000);
    assert_eq!(node.app().player().state(), ExecState::Aborted);
    let q = node.app().hw().plant.q_rad;
    rig.run(&mut node, 200_000);
    for c in 0..4 {
        assert!(
            node.app().hw().plant.qd_rad_s[c].abs() < 0.02,
            "joint {c} at rest"
        );
        assert!(
            (node.app().hw().plant.q_rad[c] - q[c]).abs() < 2e-3,
            "joint {c} holds"
        );
    }
    assert!(statuses(&rig).contains(&ExecState::Aborted));
    assert!(node.faults().is_empty(), "abort is not a fault");
}

/// A poll that comes 10 ms late skips samples: counted, and `LOOP_OVERRUN` latched
/// (threshold `overrun_fault_samples` = 10 by default) while the axes are under
/// control; 0 disables the fault, and with the drives disabled it is only counted.
#[test]
fn late_poll_counts_overruns_and_latches_loop_overrun_under_control() {
    use firmware_arc::app::ArcApp;
    use firmware_arc::plant::SimBoard;
    use node_shell::Application;
    use protocol::messages::{DriveState, Faults};
    for (threshold, enabled, fault) in [(10, true, true), (0, true, false), (10, false, false)] {
        let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
        config.overrun_fault_samples = threshold;
        config.homing = HomingMethod::Potentiometer;
        let mut app = ArcApp::new(
            SimBoard::new(topology::ARC_1_JOINTS, PUMA_NOMINAL_Q_RAD),
            config,
        );
        let drive = if enabled {
            app.enable_drives().expect("enable");
            DriveState::Enabled
        } else {
            DriveState::Disabled
        };
        poll_alone(&mut app, 100, drive);
        poll_alone(&mut app, 200, drive);
        assert_eq!(app.closed_loop(), enabled, "threshold {threshold}");
        poll_alone(&mut app, 10_200, drive);
        assert!(app.overruns() >= 80, "{}", app.overruns());
        assert_eq!(
            app.faults().contains(Faults::LOOP_OVERRUN),
            fault,
            "threshold {threshold}, enabled {enabled}"
        );
    }
}

/// The application names its next axis sample, so a board may sleep until then.
#[test]
fn the_application_names_its_next_axis_sample() {
    use firmware_arc::app::ArcApp;
    use firmware_arc::plant::SimBoard;
    use node_shell::Application;
    let config = ArcConfig::new(topology::ARC_1_JOINTS);
    let period = u64::from(config.loop_period_us);
    let mut app = ArcApp::new(
        SimBoard::new(topology::ARC_1_JOINTS, PUMA_NOMINAL_Q_RAD),
        config,
    );
    assert_eq!(
        app.next_work_us(),
        None,
        "nothing scheduled before the first poll"
    );
    // Polled at arbitrary instants, late or early: every sample due has run (or was
    // skipped), and the next one is the first point of the loop's grid after now.
    for now_us in [1_234, 1_299, 1_300, 1_301, 5_050, 5_060] {
        poll_alone(&mut app, now_us, protocol::messages::DriveState::Disabled);
        let next = app.next_work_us().expect("scheduled");
        assert_eq!(next, (now_us / period + 1) * period, "polled at {now_us}");
    }
}

/// A resent or duplicated `EnableDrives` (the host retries NMT commands whose
/// answering heartbeat it missed; a bus can duplicate a frame) finds the drives on
/// and changes nothing: a running plan runs to its end.
#[test]
fn a_resent_enable_drives_does_not_abort_a_running_plan() {
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let (mut node, _) = started(&mut rig, &mut a, &mut b);
    rig.run(&mut node, 200_000);
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 1_000_000);
    assert_eq!(node.app().player().state(), ExecState::Done);
    assert_eq!(node.faults(), protocol::messages::Faults::NONE);
    assert!(
        !statuses(&rig).contains(&ExecState::Aborted),
        "{:?}",
        statuses(&rig)
    );
}

/// The same during index homing: the homing goes on and ends ready for motion,
/// without a fault (homing again would be refused by the homing axes).
#[test]
fn a_resent_enable_drives_does_not_interrupt_homing() {
    use protocol::messages::{DriveState, Faults};
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = arc_node(PUMA_NOMINAL_Q_RAD, &mut a, &mut b);
    rig.run(&mut node, 10_000);
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 100_000);
    let homing = (0..4).any(|c| {
        node.app().axis(c).map(|a| a.state()) == Some(firmware_arc::axis::AxisState::Homing)
    });
    assert!(homing, "still homing when the command comes again");
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 2_000_000);
    assert_eq!(node.faults(), Faults::NONE);
    assert_eq!(node.drive(), DriveState::Enabled);
    assert!(node.app().ready_for_motion());
}
