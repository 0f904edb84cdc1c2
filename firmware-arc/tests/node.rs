//! Node level: the ARC application inside a node-shell `Node` on the virtual CAN bus,
//! driven by host_link: upload, NMT, homing, sync, StartAtTick, telemetry; the host
//! checks the tracking error from the telemetry alone.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use protocol::Message;
use protocol::messages::{ExecCommand, ExecState, NmtCommand, Telemetry};

#[test]
fn host_runs_a_plan_and_checks_tracking_from_telemetry() {
    let q0 = PUMA_NOMINAL_Q_RAD;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node(q0, &mut a, &mut b);
    let mut rig = NodeRig::new();
    rig.run(&mut node, 20_000);
    let amp = [0.3, -0.2, 0.25, 0.4];
    let (t_move, t_total) = (0.8, 1.0);
    let plan = arm_plan(q0, amp, t_move, t_total);
    let bytes = board1_part(&plan);
    rig.upload(&mut node, &bytes);
    assert_eq!(node.plan(), Some(&bytes[..]));
    // Operational, drives on: the axes home (index search and return).
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 1_200_000);
    assert!(node.app().ready_for_motion(), "homing finished");
    assert!(node.faults().is_empty(), "{:?}", node.faults());
    // Index homing found the true absolute angles (plant truth, within 3 counts), and
    // the axes returned to where they started.
    for c in 0..4 {
        let axis = node.app().axis(c).unwrap();
        let truth = node.app().hw().plant.q_rad[c];
        let count = axis.drive.rad_per_count().abs();
        assert!(
            (axis.q_measured_rad() - truth).abs() < 3.0 * count,
            "joint {c}: {} vs {truth}, count {count}",
            axis.q_measured_rad()
        );
        assert!((truth - q0[c]).abs() < 2e-3, "joint {c} back at {truth}");
    }
    // Start 5 sync ticks ahead.
    let start_tick = rig.tick + 5;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: start_tick,
    }));
    rig.received.clear();
    rig.run(&mut node, 1_300_000);
    let t0_us = rig
        .sync_sent_us
        .iter()
        .find(|(t, _)| *t == start_tick)
        .unwrap()
        .1;
    let mut errs = Vec::new();
    let mut done = false;
    for r in &rig.received {
        match r.message().unwrap() {
            Message::Telemetry(Telemetry::Axis {
                axis,
                position_urad,
                ..
            }) => {
                let t = (r.at_us as f64 - t0_us as f64) * 1e-6;
                if t < 0.0 {
                    continue;
                }
                let want = plan_interp(&plan, axis as usize, t);
                errs.push((position_urad as f64 * 1e-6 - want).abs());
            }
            Message::ExecStatus(s) if s.state == ExecState::Done => done = true,
            _ => {}
        }
    }
    let max = errs.iter().cloned().fold(0.0, f64::max);
    let rms = rms(&errs);
    let tuner = node.app().tuner(1).unwrap();
    println!(
        "tuner: {} updates, {} resets",
        tuner.updates(),
        tuner.resets()
    );
    println!(
        "{} telemetry samples, tracking error RMS {rms:.2e} rad, max {max:.2e} rad",
        errs.len()
    );
    assert!(done, "ExecStatus Done reported");
    assert!(errs.len() > 400);
    assert!(rms < 1e-4 && max < 5e-4, "rms {rms} max {max}");
    // The arm itself (not just the telemetry) ended at the last step.
    for c in 0..4 {
        let q = node.app().hw().plant.q_rad[c];
        assert!(
            (q - arm_plan_q(q0, amp, t_move, c, t_total)).abs() < 5e-4,
            "joint {c} at {q}"
        );
    }
}

/// Tracking RMS (rad, from telemetry) and the final joint-2 inertia estimate of a
/// board with a 5 kg payload its model does not know.
fn payload_run(adaptive: bool) -> (f64, f64, f64) {
    let q0 = PUMA_NOMINAL_Q_RAD;
    let mut config = firmware_arc::app::ArcConfig::new(topology::ARC_1_JOINTS);
    config.adaptive = adaptive;
    config.homing = firmware_arc::axis::HomingMethod::Potentiometer;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node_with(q0, config, &mut a, &mut b);
    node.app_mut().hw_mut().plant.arm.links[5].mass_kg += 5.0;
    let j_true = node.app().hw().plant.arm.mass_matrix(&q0, true)[(1, 1)];
    let mut rig = NodeRig::new();
    rig.run(&mut node, 20_000);
    let amp = [0.3, -0.2, 0.25, 0.4];
    let plan = arm_plan(q0, amp, 0.8, 1.0);
    rig.upload(&mut node, &board1_part(&plan));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 100_000);
    assert!(node.app().ready_for_motion());
    let start_tick = rig.tick + 3;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: start_tick,
    }));
    rig.received.clear();
    rig.run(&mut node, 1_100_000);
    assert!(node.faults().is_empty(), "{:?}", node.faults());
    let t0_us = rig
        .sync_sent_us
        .iter()
        .find(|(t, _)| *t == start_tick)
        .unwrap()
        .1;
    let errs: Vec<f64> = rig
        .received
        .iter()
        .filter_map(|r| match r.message() {
            Ok(Message::Telemetry(Telemetry::Axis {
                axis,
                position_urad,
                ..
            })) => {
                let t = (r.at_us as f64 - t0_us as f64) * 1e-6;
                (t >= 0.0).then(|| {
                    (position_urad as f64 * 1e-6 - plan_interp(&plan, axis as usize, t)).abs()
                })
            }
            _ => None,
        })
        .collect();
    let j_hat = node.app().tuner(1).unwrap().model().inertia_kgm2;
    (rms(&errs), j_hat, j_true)
}

/// The same host flow with a 5 kg payload the board's model does not know, with and
/// without the self-tuning regulator: both track within 3e-4 rad RMS, and the
/// identified shoulder inertia (joint 2) moves from the nominal value towards the
/// true one (at least half way).
#[test]
fn adaptive_board_with_an_unknown_payload() {
    let (rms_fixed, _, _) = payload_run(false);
    let (rms_ad, j_hat, j_true) = payload_run(true);
    let j_nominal = firmware_arc::drive::puma560_drives(&robot_model::Puma560::standard())[1]
        .inertia_nominal_kgm2;
    println!(
        "payload 5 kg: tracking RMS fixed {rms_fixed:.2e}, adaptive {rms_ad:.2e} rad; joint 2 inertia nominal {j_nominal:.2}, true {j_true:.2} (at the start pose), estimate {j_hat:.2} kg m^2"
    );
    assert!(rms_fixed < 3e-4 && rms_ad < 3e-4);
    assert!(j_hat - j_nominal > 0.5 * (j_true - j_nominal), "{j_hat}");
}

/// Board 1 refuses, at commit, a whole plan and board 2's trajectory (valid content
/// of the wrong kind) and keeps its own committed trajectory.
#[test]
fn a_board_refuses_content_that_is_not_its_trajectory() {
    use protocol::bulk::BulkError;
    use protocol::messages::NackReason;
    let q0 = PUMA_NOMINAL_Q_RAD;
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = arc_node(q0, &mut a, &mut b);
    let mut rig = NodeRig::new();
    rig.run(&mut node, 20_000);
    let plan = arm_plan(q0, [0.1; 4], 0.3, 0.4);
    let own = board1_part(&plan);
    rig.upload(&mut node, &own);
    let other = plan.split(topology::ARC_2_JOINTS.part()).unwrap();
    for (what, content) in [("whole plan", plan.encode().unwrap()), ("board 2", other)] {
        let r = rig.try_upload(&mut node, &content);
        assert!(
            matches!(
                r,
                Err(host_link::LinkError::Upload {
                    error: BulkError::Rejected(NackReason::WrongContent),
                    ..
                })
            ),
            "{what}: {r:?}"
        );
        assert_eq!(node.plan(), Some(&own[..]), "{what}");
    }
    assert!(node.faults().is_empty(), "{:?}", node.faults());
}
