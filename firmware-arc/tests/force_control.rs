//! Hybrid position/force control in the ARC board application: board 1 (joints
//! 1-4, the wrist force sensor) under its node shell, commanded over the bus by
//! parameters, pushing on a compliant wall of the simulated PUMA 560 (board 2's
//! wrist joints held by the simulated board's stand-in), read through the force
//! sensor model (500 Hz, 0.1 N noise, 1/16 N resolution).
//!
//! The sequence of [`press_slide_release`]: holding at the nominal pose, the tool
//! 5 mm above the wall; `ForceReferenceN(2)` = -20 N and `ForceAxes` = z (the switch
//! from position to force control); the tool goes down and presses; a plan turns
//! joint 1 by 0.08 rad (the tool slides about 4 cm along the wall) while it presses;
//! `ForceAxes` = 0 (the switch back): the tool returns to the reference above the
//! wall at 10 mm/s and the cascade takes over.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use firmware_arc::plant::Wall;
use protocol::Message;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, Faults, NmtCommand, ParamError, ParamId, ParamValue,
};
use protocol::messages::{ParamRequest, ParamResponse};
use robot_model::Puma560;

const PRESS_N: f64 = 20.0;
const GAP_M: f64 = 0.005;
/// How long the tool presses before the slide, ms (the force settles in about
/// `Kdf / k` plus the approach: 0.3 s more on the softest wall).
const PRESS_MS: usize = 1_200;
/// Joint 1's turn while pressing, rad, and its duration, s.
const TURN_RAD: f64 = 0.08;
const TURN_S: f64 = 0.8;

/// What one run measured.
#[derive(Debug, Default)]
struct Measured {
    /// Steady pressing, the last 0.2 s before the slide: RMS and largest
    /// |contact force - 20 N| (the sensor's truth: the plant's force), N.
    steady_rms_n: f64,
    steady_max_n: f64,
    /// Largest |contact force - 20 N| while joint 1 turns, and from its stop to
    /// 0.3 s after it (the joints' Coulomb friction flips at the stop), N.
    sliding_max_n: f64,
    stop_max_n: f64,
    /// Largest deviation of the tool from its reference in the free directions
    /// (base x, y) while pressing and sliding, and after the stop, m.
    free_sliding_m: f64,
    free_stop_m: f64,
    /// Largest change of a joint's 5 ms mean current across the switch to force
    /// control and across the switch back, A.
    jump_to_force_a: f64,
    jump_back_a: f64,
    /// Tool height above the wall 1 s after the switch back, m, and its distance
    /// to the reference, m.
    back_height_m: f64,
    back_error_m: f64,
    /// `ContactForceN(2)` read over the bus while pressing, N.
    sensed_n: f64,
    /// Largest contact force over the whole run, N.
    peak_n: f64,
    /// Whether the hybrid law still decided the torques at the end.
    engaged_after_back: bool,
    /// The board's latched faults at the end.
    faults: Faults,
}

/// Per millisecond: the contact force's error to 20 N and the free directions'
/// deviation from the reference.
#[derive(Default)]
struct Track {
    force_err_n: Vec<f64>,
    free_err_m: Vec<f64>,
    peak_n: f64,
}

impl Track {
    fn sample(&mut self, arm: &Puma560, node: &ArcNode<'_>) {
        let f = node.app().hw().plant.contact_force_base_n[2];
        self.peak_n = self.peak_n.max(f);
        self.force_err_n.push((f - PRESS_N).abs());
        let (p, r) = tool_and_reference(arm, node);
        self.free_err_m.push((p[0] - r[0]).hypot(p[1] - r[1]));
    }
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The node's answer to `request` over the bus.
fn ask(
    rig: &mut NodeRig,
    node: &mut ArcNode<'_>,
    request: ParamRequest,
) -> Result<ParamValue, ParamError> {
    let id = match request {
        ParamRequest::Read(id) | ParamRequest::Write(id, _) => id,
    };
    rig.received.clear();
    rig.send(&Message::ParamRequest(request));
    rig.run(node, 2_000);
    rig.received
        .iter()
        .find_map(|r| match r.message() {
            Ok(Message::ParamResponse(ParamResponse { id: got, result })) if got == id => {
                Some(result)
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("{request:?} not answered: {:?}", rig.received))
}

fn write(rig: &mut NodeRig, node: &mut ArcNode<'_>, id: ParamId, value: ParamValue) {
    let answer = ask(rig, node, ParamRequest::Write(id, value));
    assert!(answer.is_ok(), "{id:?} = {value:?}: {answer:?}");
}

fn read_f32(rig: &mut NodeRig, node: &mut ArcNode<'_>, id: ParamId) -> f64 {
    match ask(rig, node, ParamRequest::Read(id)) {
        Ok(ParamValue::F32(v)) => f64::from(v),
        other => panic!("{id:?}: {other:?}"),
    }
}

/// Tool position of the plant (truth) and of the board's joint reference, base, m.
fn tool_and_reference(arm: &Puma560, node: &ArcNode<'_>) -> ([f64; 3], [f64; 3]) {
    let p = arm.fk(&node.app().hw().plant.q_rad).pos_m;
    let r = arm.fk(&node.app().reference().q_rad).pos_m;
    ([p[0], p[1], p[2]], [r[0], r[1], r[2]])
}

/// Per-joint currents commanded, sampled every 1 ms over `ms` milliseconds.
fn run_logging(
    rig: &mut NodeRig,
    node: &mut ArcNode<'_>,
    ms: usize,
    mut each: impl FnMut(&ArcNode<'_>),
) -> Vec<[f64; 4]> {
    let mut log = Vec::new();
    for _ in 0..ms {
        rig.run(node, 1_000);
        log.push(node.app().hw().commanded_a);
        each(node);
    }
    log
}

/// Largest change of a joint's 5 ms mean current between the 5 ms before `at` and
/// the 5 ms after it (1 ms samples), A.
fn jump_a(before: &[[f64; 4]], after: &[[f64; 4]]) -> f64 {
    let mean = |s: &[[f64; 4]], j: usize| s.iter().map(|c| c[j]).sum::<f64>() / s.len() as f64;
    let b = &before[before.len() - 5..];
    let a = &after[..5];
    (0..4)
        .map(|j| (mean(a, j) - mean(b, j)).abs())
        .fold(0.0, f64::max)
}

/// The whole sequence (module docs) on a wall of `stiffness_n_per_m`; without
/// `slide` only up to the steady pressing.
fn press_slide_release(stiffness_n_per_m: f64, slide: bool) -> Measured {
    let arm = Puma560::standard();
    let q0 = PUMA_NOMINAL_Q_RAD;
    let plan = arm_plan(q0, [TURN_RAD, 0.0, 0.0, 0.0], TURN_S, TURN_S + 0.2);
    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 32 * 1024], vec![0u8; 32 * 1024]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, Some(&board1_part(&plan)));
    assert!(node.app().force_capable());
    let z0 = arm.fk(&q0).pos_m[2];
    let wall_z = z0 - GAP_M;
    node.app_mut().hw_mut().plant.wall = Some(Wall {
        normal_base: [0.0, 0.0, 1.0],
        point_base_m: [0.0, 0.0, wall_z],
        stiffness_n_per_m,
        damping_ns_per_m: 50.0,
    });
    let mut m = Measured::default();
    let hold = run_logging(&mut rig, &mut node, 100, |_| {});

    // Position -> force control in z.
    write(
        &mut rig,
        &mut node,
        ParamId::ForceReferenceN(2),
        ParamValue::F32(-PRESS_N as f32),
    );
    write(
        &mut rig,
        &mut node,
        ParamId::ForceAxes,
        ParamValue::U32(0b100),
    );
    let mut press = Track::default();
    let currents = run_logging(&mut rig, &mut node, PRESS_MS, |n| press.sample(&arm, n));
    assert!(node.app().force_engaged());
    m.jump_to_force_a = jump_a(&hold, &currents);
    let steady = &press.force_err_n[PRESS_MS - 200..];
    (m.steady_rms_n, m.steady_max_n) = (rms(steady), max(steady));
    m.sensed_n = read_f32(&mut rig, &mut node, ParamId::ContactForceN(2));
    m.peak_n = press.peak_n;
    if !slide {
        return m;
    }

    // Slide: joint 1 turns while the tool presses.
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: rig.tick + 2,
    }));
    let mut sliding = Track::default();
    let turn_ms = (TURN_S * 1e3) as usize + 20;
    run_logging(&mut rig, &mut node, turn_ms + 300, |n| {
        sliding.sample(&arm, n)
    });
    assert_eq!(node.app().player().state(), ExecState::Done);
    m.sliding_max_n = max(&sliding.force_err_n[..turn_ms]);
    m.stop_max_n = max(&sliding.force_err_n[turn_ms..]);
    m.free_sliding_m = max(&press.free_err_m).max(max(&sliding.free_err_m[..turn_ms]));
    m.free_stop_m = max(&sliding.free_err_m[turn_ms..]);
    let turned = node.app().hw().plant.q_rad[0] - q0[0];
    assert!(
        (turned - TURN_RAD).abs() < 2e-3,
        "joint 1 turned {turned} rad"
    );

    // Force -> position control: back up to the reference at the return speed.
    let before_back = run_logging(&mut rig, &mut node, 5, |_| {});
    write(&mut rig, &mut node, ParamId::ForceAxes, ParamValue::U32(0));
    let mut back = Track::default();
    let currents = run_logging(&mut rig, &mut node, 1_000, |n| back.sample(&arm, n));
    m.jump_back_a = jump_a(&before_back, &currents);
    let (p, r) = tool_and_reference(&arm, &node);
    m.back_height_m = p[2] - wall_z;
    m.back_error_m = ((p[0] - r[0]).powi(2) + (p[1] - r[1]).powi(2) + (p[2] - r[2]).powi(2)).sqrt();
    m.engaged_after_back = node.app().force_engaged();
    m.faults = node.faults();
    m.peak_n = m.peak_n.max(sliding.peak_n).max(back.peak_n);
    m
}

/// At the documented stiffness (50 kN/m): steady pressing within 5 % (1 N) RMS of
/// the command, at most 1.5 N off while joint 1 turns and 3 N in the 0.3 s after
/// its stop; the free
/// directions within 1 mm of the reference while sliding, 2 mm in the 0.3 s after
/// the stop (the joints' Coulomb friction, 25 N m at joint 1, flips and the
/// position integrator takes it over); the sensor's reading over the bus within
/// 0.5 N of the force; no overshoot past 50 %; both switches move a joint's 5 ms
/// mean current by less than 0.3 A; 1 s after the switch back the tool is off the
/// wall and within 1 mm of its reference, and the cascade has taken over.
#[test]
fn presses_20_n_on_the_wall_while_sliding_and_switches_cleanly_both_ways() {
    let m = press_slide_release(50_000.0, true);
    println!("{m:#?}");
    assert!(m.steady_rms_n <= 0.05 * PRESS_N, "{m:?}");
    assert!(m.sliding_max_n <= 1.5 && m.stop_max_n <= 3.0, "{m:?}");
    assert!(m.free_sliding_m < 1e-3 && m.free_stop_m < 2e-3, "{m:?}");
    assert!((m.sensed_n - PRESS_N).abs() < 0.5, "{m:?}");
    assert!(m.peak_n < 1.5 * PRESS_N, "{m:?}");
    assert!(m.jump_to_force_a < 0.3 && m.jump_back_a < 0.3, "{m:?}");
    assert!(m.back_height_m > 0.0 && m.back_error_m < 1e-3, "{m:?}");
    assert!(!m.engaged_after_back && m.faults == Faults::NONE, "{m:?}");
}

/// Stable contact over the documented stiffness range, 10 kN/m (a rubber pad) to
/// 200 kN/m (a stiff fixture): 1.0 to 1.2 s after the switch the force is within
/// 5 % RMS of the command at every stiffness, with no overshoot past 50 %. (Softer
/// than 10 kN/m the force loop is underdamped: at 5 kN/m it still swings 2.3 N
/// at that time.)
#[test]
fn contact_is_stable_from_10_to_200_kn_per_m() {
    for k in [10_000.0, 20_000.0, 100_000.0, 200_000.0] {
        let m = press_slide_release(k, false);
        println!("{k} N/m: {m:?}");
        assert!(m.steady_rms_n <= 0.05 * PRESS_N, "{k} N/m: {m:?}");
        assert!(m.peak_n < 1.5 * PRESS_N, "{k} N/m: {m:?}");
    }
}

/// The force parameters keep their documented rules (PROTOCOL.md, ARC axis board):
/// only the board with joints 1-3 and the sensor has them; `ForceAxes` takes bits
/// 0..=2 and a non-zero set only with every axis enabled (0 always); the reference
/// is bounded by `FORCE_REFERENCE_MAX_N` per base axis 0..=2; the sensed force is
/// read only; the safe state (here a disable) ends force control.
#[test]
fn force_parameters_follow_the_documented_rules() {
    use firmware_arc::app::{ArcApp, ArcConfig, FORCE_REFERENCE_MAX_N};
    use firmware_arc::plant::SimBoard;
    use node_shell::Application;
    let q0 = PUMA_NOMINAL_Q_RAD;
    let wrist = ArcApp::new(
        SimBoard::new(topology::ARC_2_JOINTS, q0),
        ArcConfig::new(topology::ARC_2_JOINTS),
    );
    assert!(!wrist.force_capable());
    for id in [
        ParamId::ForceAxes,
        ParamId::ForceReferenceN(0),
        ParamId::ContactForceN(0),
    ] {
        assert_eq!(wrist.read_param(id), Err(ParamError::Unknown), "{id:?}");
    }

    let mut rig = NodeRig::new();
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = arc_node(q0, &mut a, &mut b);
    rig.run(&mut node, 10_000);
    let w = |rig: &mut NodeRig, node: &mut ArcNode<'_>, id, v| {
        ask(rig, node, ParamRequest::Write(id, v))
    };
    let z = ParamValue::U32(0b100);
    assert_eq!(
        w(&mut rig, &mut node, ParamId::ForceAxes, z),
        Err(ParamError::WrongState)
    );
    assert!(w(&mut rig, &mut node, ParamId::ForceAxes, ParamValue::U32(0)).is_ok());
    let max = FORCE_REFERENCE_MAX_N as f32;
    assert_eq!(
        w(
            &mut rig,
            &mut node,
            ParamId::ForceReferenceN(3),
            ParamValue::F32(1.0)
        ),
        Err(ParamError::Unknown)
    );
    assert_eq!(
        w(
            &mut rig,
            &mut node,
            ParamId::ForceReferenceN(0),
            ParamValue::F32(max * 1.01)
        ),
        Err(ParamError::OutOfRange)
    );
    assert!(
        w(
            &mut rig,
            &mut node,
            ParamId::ForceReferenceN(0),
            ParamValue::F32(-max)
        )
        .is_ok()
    );
    assert_eq!(
        w(
            &mut rig,
            &mut node,
            ParamId::ForceReferenceN(1),
            ParamValue::U32(1)
        ),
        Err(ParamError::WrongType)
    );
    assert_eq!(
        w(
            &mut rig,
            &mut node,
            ParamId::ContactForceN(2),
            ParamValue::F32(0.0)
        ),
        Err(ParamError::ReadOnly)
    );

    drop(node);
    let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
    let mut node = enabled_node(&mut rig, &mut a, &mut b, None);
    assert_eq!(
        w(
            &mut rig,
            &mut node,
            ParamId::ForceAxes,
            ParamValue::U32(0b1000)
        ),
        Err(ParamError::OutOfRange)
    );
    assert!(w(&mut rig, &mut node, ParamId::ForceAxes, z).is_ok());
    rig.run(&mut node, 5_000);
    assert!(node.app().force_engaged());
    assert_eq!(
        ask(&mut rig, &mut node, ParamRequest::Read(ParamId::ForceAxes)),
        Ok(z)
    );
    rig.send(&Message::Nmt(NmtCommand::DisableDrives));
    rig.run(&mut node, 10_000);
    assert_eq!(node.drive(), DriveState::Disabled);
    assert!(!node.app().force_engaged());
    assert_eq!(
        ask(&mut rig, &mut node, ParamRequest::Read(ParamId::ForceAxes)),
        Ok(ParamValue::U32(0))
    );
}
