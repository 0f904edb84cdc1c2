//! The CiA 402-like axis state machine, typed errors and the position-limit monitor,
//! on the single-axis plant.

mod common;
use common::*;
use firmware_arc::axis::{
    AntiWindup, Axis, AxisError, AxisLimits, AxisState, CascadeGains, HomingMethod,
};
use firmware_arc::hw::EncoderInput;
use protocol::messages::Faults;

#[test]
fn no_motion_before_homing_then_potentiometer_homing() {
    let mut rig = AxisRig::new(0, 0.3, AntiWindup::BackCalculation);
    // A fresh axis on the same plant, not homed.
    let d = rig.axis.drive;
    let mut axis = Axis::new(
        d,
        CascadeGains::default_for(&d),
        AxisLimits::default(),
        1e-4,
    );
    assert_eq!(axis.state(), AxisState::Disabled);
    assert_eq!(axis.set_target(0.3, 0.0, 0.0), Err(AxisError::NotHomed));
    assert_eq!(axis.enable(), Err(AxisError::NotHomed));
    assert_eq!(axis.move_to(0.4, 0.1), Err(AxisError::NotHomed));
    assert_eq!(AxisError::NotHomed.fault(), Faults::NOT_HOMED);
    axis.sense(&rig.input());
    axis.home(HomingMethod::Potentiometer).unwrap();
    assert_eq!(axis.state(), AxisState::Homing);
    rig.sim.latch(rig.now_us + 100);
    axis.sense(&rig.input());
    assert_eq!(axis.state(), AxisState::Enabled);
    assert!(axis.is_homed());
    // Within the potentiometer's accuracy.
    assert!((axis.q_rad() - 0.3).abs() < 5e-3, "{}", axis.q_rad());
    assert_eq!(axis.set_target(10.0, 0.0, 0.0), Err(AxisError::OutOfLimits));
    assert_eq!(
        axis.set_target(f64::NAN, 0.0, 0.0),
        Err(AxisError::NotFinite)
    );
    assert!(axis.set_target(0.31, 0.0, 0.0).is_ok());
}

#[test]
fn quick_stop_ramps_to_zero_and_holds() {
    let mut rig = AxisRig::new(0, 0.0, AntiWindup::BackCalculation);
    rig.axis.move_to(1.0, 1.0).unwrap();
    for _ in 0..3000 {
        rig.tick();
    }
    let v0 = rig.sim.axes[0].qd_rad_s;
    assert!((v0 - 1.0).abs() < 0.05, "moving at {v0}");
    rig.axis.quick_stop();
    assert_eq!(rig.axis.state(), AxisState::QuickStop);
    assert_eq!(
        rig.axis.set_target(0.5, 0.0, 0.0),
        Err(AxisError::NotEnabled)
    );
    // 1 rad/s at 20 rad/s^2: the ramp ends after 50 ms; at rest 50 ms later.
    for _ in 0..1000 {
        rig.tick();
    }
    assert!(rig.axis.stopped());
    assert!(rig.sim.axes[0].qd_rad_s.abs() < 0.02);
    let q_hold = rig.q();
    for _ in 0..2000 {
        rig.tick();
    }
    assert!((rig.q() - q_hold).abs() < 1e-3, "holds");
    // Enable again from quick stop: holding where it is.
    rig.axis.enable().unwrap();
    assert_eq!(rig.axis.state(), AxisState::Enabled);
}

#[test]
fn position_limit_fault_stops_brakes_and_needs_reset() {
    // Joint 1 near its upper limit (2.79 rad), pushed beyond it by an external torque
    // larger than the current limit allows.
    let mut rig = AxisRig::new(0, 2.75, AntiWindup::BackCalculation);
    rig.sim.axes[0].disturbance_nm = 150.0;
    let mut faulted_at = None;
    for k in 0..5000 {
        rig.tick();
        if rig.axis.state() == AxisState::Fault && faulted_at.is_none() {
            faulted_at = Some(k);
        }
        if rig.axis.braked() {
            break;
        }
    }
    assert!(faulted_at.is_some());
    assert!(rig.axis.faults().contains(Faults::POSITION_LIMIT));
    let max = rig.axis.drive.q_max_rad + rig.axis.limits.position_margin_rad;
    assert!(rig.axis.q_rad() > max - 1e-3);
    assert_eq!(rig.axis.set_target(2.7, 0.0, 0.0), Err(AxisError::InFault));
    assert_eq!(rig.axis.enable(), Err(AxisError::InFault));
    rig.axis.reset_fault();
    assert_eq!(rig.axis.state(), AxisState::Ready);
    assert!(rig.axis.faults().is_empty());
    assert!(rig.axis.is_homed(), "a limit fault keeps the homing");
    rig.axis.enable().unwrap();
}

#[test]
fn encoder_jump_is_detected_in_one_sample_and_unhomes() {
    let mut rig = AxisRig::new(1, 0.5, AntiWindup::BackCalculation);
    for _ in 0..100 {
        rig.tick();
    }
    let mut input = rig.input();
    input.counts = rig.sim.counts(0).wrapping_add(500);
    rig.axis.sense(&input);
    assert_eq!(rig.axis.state(), AxisState::Fault);
    assert!(rig.axis.faults().contains(Faults::ENCODER_JUMP));
    assert!(rig.axis.braked(), "brake at once: the position is unknown");
    assert_eq!(rig.axis.control(), 0.0);
    assert!(!rig.axis.is_homed());
}

/// The encoder-jump monitor allows `speed_plausible_rad_s` over the time since the
/// last sensed sample: after the loop skipped samples (a late poll) a move that spans
/// them is plausible, the same move within one period is a jump.
#[test]
fn encoder_jump_monitor_allows_for_skipped_samples() {
    use firmware_arc::axis::AxisInput;
    let rig = AxisRig::new(0, 0.3, AntiWindup::BackCalculation);
    let d = rig.axis.drive;
    let limits = AxisLimits::default();
    let dt_s = 1e-4;
    // Counts moved in 10 periods at 80% of the plausible speed.
    let counts =
        (0.8 * limits.speed_plausible_rad_s * 10.0 * dt_s / d.rad_per_count().abs()).round() as i32;
    let input = |c: i32| AxisInput {
        counts: c,
        index: false,
        potentiometer_rad: 0.3,
        home_switch: false,
    };
    for (skipped, jump) in [(9, false), (0, true)] {
        let mut axis = Axis::new(d, CascadeGains::default_for(&d), limits, dt_s);
        axis.sense(&input(1000));
        axis.samples_skipped(skipped);
        axis.sense(&input(1000 + counts));
        assert_eq!(
            axis.faults().contains(Faults::ENCODER_JUMP),
            jump,
            "{skipped} skipped"
        );
        // The allowance is for one sample: the next one is judged per period again.
        if !jump {
            axis.sense(&input(1000 + 2 * counts));
            assert!(axis.faults().contains(Faults::ENCODER_JUMP));
        }
    }
}

/// The simulated arm captures an index the joint passed between two latches (an
/// encoder interface's index capture): a loop that samples late still finds it; a
/// second latch at the same instant keeps the capture, the next one after motion
/// clears it.
#[test]
fn an_index_passed_between_two_latches_is_captured() {
    use firmware_arc::drive::{PUMA_NOMINAL_Q_RAD, puma560_drives};
    use firmware_arc::plant::PumaPlant;
    let g = puma560_drives(&robot_model::Puma560::standard())[0].gear_ratio;
    let rev = 2.0 * std::f64::consts::PI / g.abs();
    // Joint 1 a quarter motor revolution before an index, moving through it.
    let q_index = (PUMA_NOMINAL_Q_RAD[0] / rev).round() * rev;
    let mut q0 = PUMA_NOMINAL_Q_RAD;
    q0[0] = q_index - 0.25 * rev;
    let mut p = PumaPlant::new(q0);
    assert!(!p.index_pulse(0));
    p.qd_rad_s[0] = 0.5 * rev / 2e-3;
    // One late sample 2 ms on: the joint passed the index and is half a revolution on.
    p.latch(2_000);
    let past = p.q_rad[0] - q_index;
    assert!(past > 0.1 * rev && past < 0.9 * rev, "{}", past / rev);
    assert!(p.index_pulse(0), "index passed between the latches");
    p.latch(2_000);
    assert!(p.index_pulse(0), "kept by a second latch at the same time");
    p.qd_rad_s[0] = 0.0;
    p.latch(2_200);
    assert!(
        !p.index_pulse(0),
        "cleared once the arm moved on without an index"
    );
}

/// Home-switch homing on the single-axis plant, from below the switch (it moves up
/// to the edge) and from above it (down): the axis ends homed and enabled, its angle
/// within two encoder counts of the plant's true angle (no potentiometer is used: the
/// switch's edge tells which index pulse follows), back where it started.
#[test]
fn home_switch_homing_from_either_side_finds_the_true_angle() {
    for joint in [0, 1, 2, 3] {
        let rig = AxisRig::new(joint, 0.0, AntiWindup::BackCalculation);
        let edge = rig.axis.drive.home_switch_rad;
        for (side, q0) in [("below", edge - 0.15), ("above", edge + 0.15)] {
            let mut rig = AxisRig::unhomed(joint, q0);
            let d = rig.axis.drive;
            rig.axis
                .home(HomingMethod::HomeSwitchAndIndex { speed_rad_s: 0.3 })
                .unwrap();
            let mut lowest = f64::MAX;
            let mut highest = f64::MIN;
            for _ in 0..40_000 {
                rig.tick();
                lowest = lowest.min(rig.q());
                highest = highest.max(rig.q());
                if rig.axis.is_homed() && !rig.axis.moving() {
                    break;
                }
            }
            let what = format!("joint {joint} from {side} the switch");
            assert!(rig.axis.is_homed(), "{what}: {:?}", rig.axis.state());
            assert_eq!(rig.axis.state(), AxisState::Enabled, "{what}");
            let count = d.rad_per_count().abs();
            let err = (rig.axis.q_rad() - rig.q()).abs();
            assert!(
                err < 2.0 * count,
                "{what}: {err} rad off ({count} rad per count)"
            );
            // It went through the edge in the direction the switch gave, and back.
            match side {
                "below" => assert!(highest > edge && lowest > q0 - 0.01, "{what}"),
                _ => assert!(lowest < edge && highest < q0 + 0.01, "{what}"),
            }
            assert!((rig.q() - q0).abs() < 2e-3, "{what}: ended at {}", rig.q());
        }
    }
}

/// A home switch that never changes (its wire cut: an unreadable pin reads off, the
/// axis below an edge out of reach) faults `NOT_HOMED` after a travel of the joint's
/// range, instead of running on.
#[test]
fn a_home_switch_that_never_changes_faults_not_homed() {
    let mut rig = AxisRig::unhomed(3, 0.0);
    let d = rig.axis.drive;
    // The plant's switch is out of reach; the axis still expects its edge at 0.1 rad.
    rig.sim.axes[0].params.drive.home_switch_rad = 100.0;
    let speed = 2.0;
    rig.axis
        .home(HomingMethod::HomeSwitchAndIndex { speed_rad_s: speed })
        .unwrap();
    let range = d.q_max_rad - d.q_min_rad;
    let samples = (range / speed / 1e-4) as usize;
    for _ in 0..samples + 2_000 {
        rig.tick();
        if rig.axis.state() == AxisState::Fault {
            break;
        }
    }
    assert_eq!(rig.axis.state(), AxisState::Fault);
    assert!(rig.axis.faults().contains(Faults::NOT_HOMED));
    assert!(!rig.axis.is_homed());
}

/// The board application homes all four axes of board 1 on their home switches
/// (the simulated board's switch pins): ready for motion, every axis within three
/// counts of the arm's true angle.
#[test]
fn the_board_homes_on_its_home_switches() {
    use firmware_arc::app::{ArcApp, ArcConfig};
    use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    use firmware_arc::plant::SimBoard;
    use node_shell::Application;
    use protocol::messages::DriveState;
    let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
    config.homing = HomingMethod::HomeSwitchAndIndex { speed_rad_s: 0.2 };
    let mut app = ArcApp::new(
        SimBoard::new(topology::ARC_1_JOINTS, PUMA_NOMINAL_Q_RAD),
        config,
    );
    let mut now_us = 0;
    poll_alone(&mut app, now_us, DriveState::Disabled);
    app.enable_drives().expect("enable");
    while !app.ready_for_motion() && now_us < 5_000_000 {
        now_us += 50;
        poll_alone(&mut app, now_us, DriveState::Enabled);
    }
    assert!(app.ready_for_motion(), "not homed after {now_us} us");
    for c in 0..4 {
        let axis = app.axis(c).expect("axis");
        let truth = app.hw().plant.q_rad[c];
        let count = axis.drive.rad_per_count().abs();
        assert!(
            (axis.q_rad() - truth).abs() < 3.0 * count,
            "axis {c}: {} vs {truth}",
            axis.q_rad()
        );
    }
    println!("homed on the switches in {:.2} s", now_us as f64 * 1e-6);
}
