//! Cascade position/velocity control of single PUMA axes on the drive-model plant
//! (rotor + link inertia at the nominal pose, viscous and Coulomb friction, encoder
//! quantisation, current limit). Figures asserted here are the ones in the README.

mod common;
use common::*;
use firmware_arc::axis::AntiWindup;

const DT: f64 = LOOP_US as f64 * 1e-6;

fn step_response(joint: usize, step_rad: f64, aw: AntiWindup, t_s: f64) -> Vec<f64> {
    let mut rig = AxisRig::new(joint, 0.0, aw);
    rig.axis.limits.following_error_max_rad = 2.0;
    rig.axis.set_target(step_rad, 0.0, 0.0).unwrap();
    let n = (t_s / DT) as usize;
    let mut y = Vec::with_capacity(n);
    for _ in 0..n {
        rig.tick();
        y.push(rig.q());
    }
    y
}

/// Small step (0.02 rad, no saturation) on every joint: overshoot < 2 %, 2 % settling
/// < 0.25 s, error after 0.6 s < 0.1 mrad.
#[test]
fn small_step_meets_overshoot_settling_and_steady_state() {
    for joint in 0..6 {
        let y = step_response(joint, 0.02, AntiWindup::BackCalculation, 0.6);
        let (os, ts, ess) = step_figures(&y, DT, 0.0, 0.02);
        println!(
            "joint {joint}: overshoot {:.2} %, settling {ts:.3} s, error {:.2e} rad",
            os * 100.0,
            ess
        );
        assert!(os < 0.02, "joint {joint} overshoot {os}");
        assert!(ts < 0.25, "joint {joint} settling {ts}");
        assert!(ess < 1e-4, "joint {joint} steady-state error {ess}");
    }
}

/// Ramp 0.5 rad/s with velocity feed-forward, setpoints at 1 kHz: following error
/// below 0.2 mrad (RMS over the last 0.3 s of a 0.8 s ramp) on every joint.
#[test]
fn ramp_following_error_is_small() {
    for joint in 0..6 {
        let mut rig = AxisRig::new(joint, 0.0, AntiWindup::BackCalculation);
        let v = 0.5;
        let mut err = Vec::new();
        let n = (0.8 / DT) as usize;
        for k in 0..n {
            let t = k as f64 * DT;
            if k % 10 == 0 {
                rig.axis.set_target(v * t, v, 0.0).unwrap();
            }
            rig.tick();
            if t > 0.5 {
                err.push(v * (t + DT) - rig.q());
            }
        }
        let e = rms(&err);
        println!("joint {joint}: ramp RMS error {e:.2e} rad");
        assert!(e < 2e-4, "joint {joint} ramp error {e}");
    }
}

/// Large step (0.5 rad) on joint 1, which saturates the current: back-calculation
/// and clamping keep the overshoot below 2 % and settle within 0.45 s; without
/// anti-windup the overshoot exceeds 30 % and it has not settled after 1.5 s.
#[test]
fn anti_windup_helps_under_saturation() {
    let fig = |aw| {
        let y = step_response(0, 0.5, aw, 1.5);
        step_figures(&y, DT, 0.0, 0.5)
    };
    let (os_off, ts_off, _) = fig(AntiWindup::Off);
    let (os_bc, ts_bc, e_bc) = fig(AntiWindup::BackCalculation);
    let (os_cl, ts_cl, _) = fig(AntiWindup::Clamping);
    println!(
        "off: {os_off:.3} {ts_off:.3} s; back-calc: {os_bc:.4} {ts_bc:.3} s; clamping: {os_cl:.4} {ts_cl:.3} s"
    );
    assert!(
        os_off > 0.5 && ts_off >= 1.0,
        "windup expected without anti-windup"
    );
    for (os, ts) in [(os_bc, ts_bc), (os_cl, ts_cl)] {
        assert!(os < 0.02 && ts < 0.45, "{os} {ts}");
    }
    assert!(e_bc < 5e-4);
}
