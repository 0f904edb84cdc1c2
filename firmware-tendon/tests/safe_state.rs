//! Safe state: heartbeat loss and abort end in a hold at minimum pretension within a
//! documented time; slack and over-tension are detected without force sensors.

mod common;

use common::*;
use firmware_tendon::plant::MotorFault;
use node_shell::Application;
use protocol::Message;
use protocol::messages::{DriveState, ExecCommand, ExecState, Faults, NmtCommand, Setpoint};

/// Minimum pretension hold with the defaults (T_min = 2 N, margin 3 N): tendons 1, 2
/// at 5 N and tendons 3, 4 at 10 N (f = alpha n, n = (1, 1, 2, 2)/sqrt 10).
const HOLD_N: [f64; 4] = [5.0, 5.0, 10.0, 10.0];
/// Documented bound: tension error of the hold, N.
const HOLD_TOL_N: f64 = 1.5;
/// Documented bound: time from the safe-state entry (or the end of the abort ramp)
/// to the hold being established, us.
const HOLD_TIME_US: u64 = 60_000;
/// Documented bound: joint drift during the hold, rad.
const HOLD_DRIFT_RAD: f64 = 5e-3;
/// Documented bound: detection time after a failure, ms. A tendon that comes off
/// its pulley unloads its motor (the motor-load view sees it once the velocity-loop
/// integrator has settled, about 100 ms); a runaway drive (stuck at +2 A) winds its
/// tendon past T_max in about 80 ms. Both then need the 5-tick debounce.
const DETECT_MS: u32 = 300;
/// Documented bound: joint speed during the hold (sensor noise), rad/s.
const HOLD_SPEED_RAD_S: f64 = 0.2;

fn assert_holding(plant: &firmware_tendon::HandPlant) {
    for f in 0..3 {
        let t = plant.tension_n(f);
        for k in 0..4 {
            assert!(
                (t[k] - HOLD_N[k]).abs() < HOLD_TOL_N,
                "finger {f} tendon {k}: {t:?}"
            );
        }
        assert!(
            plant.qd_rad_s(f).iter().all(|v| v.abs() < HOLD_SPEED_RAD_S),
            "{:?}",
            plant.qd_rad_s(f)
        );
    }
}

fn drift(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> f64 {
    (0..9)
        .map(|i| (a[i / 3][i % 3] - b[i / 3][i % 3]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn heartbeat_loss_holds_position_at_minimum_pretension() {
    let mut rig = NodeRig::new(Q0, 0);
    rig.run_us(20_000);
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(100_000);
    // Move finger 0 so the loss happens during motion.
    let h = hand();
    let tip = h.tip_palm_m(0, &[0.2, 0.9, 0.9]).unwrap();
    rig.send(&Message::Setpoint(Setpoint::Fingertip {
        finger: 0,
        tip_palm_um: [tip.x, tip.y, tip.z].map(|v| (v * 1e6) as i32),
    }));
    rig.run_us(100_000);
    assert!(
        rig.node
            .app()
            .io()
            .qd_rad_s(0)
            .iter()
            .any(|v| v.abs() > 0.1),
        "moving"
    );
    // The host goes silent.
    rig.sync_on = false;
    let silent_from = rig.now_us();
    while rig.node.drive() != DriveState::Fault {
        rig.run_us(1_000);
        assert!(
            rig.now_us() - silent_from < 700_000,
            "no heartbeat-loss detection"
        );
    }
    let fault_at = rig.now_us();
    assert!(
        fault_at - silent_from <= 500_000 + 2_000,
        "{}",
        fault_at - silent_from
    );
    assert!(
        rig.node.faults().contains(Faults::HEARTBEAT_LOSS),
        "{:?}",
        rig.node.faults()
    );
    assert!(rig.node.app().is_safe());
    rig.run_us(HOLD_TIME_US);
    assert_holding(rig.node.app().io());
    let q_hold: [[f64; 3]; 3] = core::array::from_fn(|f| rig.node.app().io().q_rad(f));
    rig.run_us(500_000);
    assert_holding(rig.node.app().io());
    let q_end: [[f64; 3]; 3] = core::array::from_fn(|f| rig.node.app().io().q_rad(f));
    assert!(drift(q_hold, q_end) < HOLD_DRIFT_RAD);
    // Recovery: the host is back, clears the faults and re-enables; the restart is
    // bumpless (the hand stays where it held) and no new fault appears.
    rig.sync_on = true;
    rig.next_sync_us = rig.now_us();
    rig.send(&Message::Nmt(NmtCommand::ClearFaults));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(400_000);
    assert_eq!(rig.node.drive(), DriveState::Enabled);
    assert!(rig.node.faults().is_empty(), "{:?}", rig.node.faults());
    assert!(!rig.node.app().is_safe());
    let q_back: [[f64; 3]; 3] = core::array::from_fn(|f| rig.node.app().io().q_rad(f));
    assert!(drift(q_end, q_back) < HOLD_DRIFT_RAD);
    for f in 0..3 {
        assert!(
            rig.node
                .app()
                .io()
                .tension_n(f)
                .iter()
                .all(|t| (2.0..=100.0).contains(t))
        );
    }
}

#[test]
fn abort_ramps_down_then_holds_at_minimum_pretension() {
    let q = |t: f64| -> [[f64; 3]; 3] {
        core::array::from_fn(|_| {
            [
                0.2 * (3.0 * t).sin(),
                0.5 + 0.4 * t,
                0.6 + 0.3 * (2.0 * t).sin(),
            ]
        })
    };
    let plan = plan_from_joint_path(1.0, 0.01, q);
    let mut hn = Harness::new(q(0.0));
    hn.plan = Some(plan.hand_trajectory().encode().unwrap());
    hn.app.on_plan_committed(hn.plan.as_deref().unwrap());
    hn.enable();
    hn.app
        .on_exec(&ExecCommand::StartAtTick { tick: 10 }, hn.plan.as_deref());
    hn.run_ms(100 + 400);
    assert_eq!(hn.app.player().state(), ExecState::Running);
    let st = hn.app.on_exec(&ExecCommand::Abort, hn.plan.as_deref());
    assert_eq!(st.state, ExecState::Running, "ramping down");
    let abort_at = hn.time.now_us();
    // Ramp: the plan time keeps advancing but slower, then stops.
    let mut aborted_at = None;
    for _ in 0..200 {
        hn.step_ms();
        if aborted_at.is_none() && hn.app.player().state() == ExecState::Aborted {
            aborted_at = Some(hn.time.now_us());
        }
    }
    let aborted_at = aborted_at.expect("aborted");
    let ramp = aborted_at - abort_at;
    assert!((90_000..=110_000).contains(&ramp), "ramp {ramp} us");
    // 200 ms after the abort: holding (ramp 100 ms + hold time).
    assert!(hn.time.now_us() >= aborted_at + HOLD_TIME_US);
    assert_holding(hn.app.io());
    let q_hold: [[f64; 3]; 3] = core::array::from_fn(|f| hn.app.io().q_rad(f));
    hn.run_ms(300);
    assert_holding(hn.app.io());
    let q_end: [[f64; 3]; 3] = core::array::from_fn(|f| hn.app.io().q_rad(f));
    assert!(drift(q_hold, q_end) < HOLD_DRIFT_RAD);
    assert!(hn.app.faults().is_empty(), "{:?}", hn.app.faults());
}

fn detect(fault: MotorFault, expect: Faults) -> u32 {
    let mut hn = Harness::new(Q0);
    hn.step_ms();
    hn.enable();
    hn.run_ms(400);
    assert!(hn.app.controller().checks_armed());
    assert!(hn.app.faults().is_empty(), "{:?}", hn.app.faults());
    hn.app.io_mut().set_motor_fault(5, fault);
    let mut ms = 0;
    while !hn.app.faults().contains(expect) {
        hn.step_ms();
        ms += 1;
        assert!(
            ms <= DETECT_MS,
            "{expect:?} not detected within {DETECT_MS} ms: {:?}",
            hn.app.faults()
        );
    }
    println!("{fault:?} detected after {ms} ms: {:?}", hn.app.faults());
    ms
}

#[test]
fn dead_drive_is_detected_as_overcurrent() {
    // No torque: the tendon unwinds slowly against the motor friction (it does not go
    // slack), the position loop winds its integrator to the clamp.
    detect(MotorFault::Free, Faults::OVERCURRENT);
}

#[test]
fn snapped_tendon_is_detected_as_slack() {
    detect(MotorFault::Snapped, Faults::TENDON_SLACK);
}

#[test]
fn runaway_drive_is_detected_as_tension_limit() {
    detect(MotorFault::Runaway, Faults::TENSION_LIMIT);
}
