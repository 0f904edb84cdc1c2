//! Computed torque on the simulated PUMA 560 against decentralized PD of the same
//! bandwidth, and the two-board split of the model evaluation.
#![allow(clippy::needless_range_loop)]

mod common;
use common::{sense_six, six_axes};
use firmware_arc::ctc::{ComputedTorque, CtcGains, DecentralizedPd, JointReference, mix_state};
use firmware_arc::drive::puma560_drives;
use firmware_arc::plant::PumaPlant;
use robot_model::Puma560;
use std::f64::consts::PI;

const Q0: [f64; 6] = firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
const AMP: [f64; 6] = [0.6, 0.4, 0.5, 0.8, 0.6, 0.8];
const FREQ_HZ: f64 = 0.8;
const OMEGA: f64 = 2.0 * PI * 8.0;

fn reference(t: f64) -> JointReference {
    let w = 2.0 * PI * FREQ_HZ;
    let mut r = JointReference::default();
    for i in 0..6 {
        let (s, c) = (w * t).sin_cos();
        r.q_rad[i] = Q0[i] + AMP[i] * s;
        r.qd_rad_s[i] = AMP[i] * w * c;
        r.qdd_rad_s2[i] = -AMP[i] * w * w * s;
    }
    r
}

enum Law {
    Ctc,
    SplitCtc,
    Pd,
}

/// RMS tracking error (rad, over all joints) of `law` on the full PUMA plant, with
/// encoders and observers at 10 kHz and the control law at 1 kHz.
fn run(law: Law, t_end: f64) -> (f64, f64) {
    let arm = Puma560::standard();
    let drives = puma560_drives(&arm);
    let r0 = reference(0.0);
    let mut plant = PumaPlant::new(r0.q_rad);
    // Start with the initial rates of the reference (the sine starts moving).
    plant.qd_rad_s = r0.qd_rad_s;
    let mut axes = six_axes(&plant, r0.q_rad, r0.qd_rad_s);
    let ctc = ComputedTorque::new(CtcGains::bandwidth(OMEGA, 1.0));
    let inertia: [f64; 6] = core::array::from_fn(|j| drives[j].inertia_nominal_kgm2);
    let pd = DecentralizedPd::bandwidth(&inertia, OMEGA, 1.0);
    let mut sq = 0.0;
    let mut n = 0usize;
    let mut max_e: f64 = 0.0;
    let steps = (t_end / 1e-4) as usize;
    for k in 0..steps {
        let now_us = (k as u64 + 1) * 100;
        sense_six(&mut plant, &mut axes, now_us);
        let t = now_us as f64 * 1e-6;
        if k % 10 == 0 {
            let r = reference(t);
            let q: [f64; 6] = core::array::from_fn(|j| axes[j].q_rad());
            let qd: [f64; 6] = core::array::from_fn(|j| axes[j].qd_rad_s());
            let tau = match law {
                Law::Ctc => ctc.torque_nm(&q, &qd, &r),
                Law::Pd => pd.torque_nm(&q, &qd, &r),
                Law::SplitCtc => {
                    let mut tau = [0.0; 6];
                    for board in [topology::ARC_1_JOINTS, topology::ARC_2_JOINTS] {
                        let f = board.first_joint();
                        let n = board.axes();
                        let (qm, qdm) = mix_state(board, &q[f..f + n], &qd[f..f + n], &r);
                        let t = ctc.torque_nm(&qm, &qdm, &r);
                        tau[f..f + n].copy_from_slice(&t[f..f + n]);
                    }
                    tau
                }
            };
            for j in 0..6 {
                let f = axes[j].faults();
                axes[j]
                    .set_torque(tau[j], r.q_rad[j], r.qd_rad_s[j])
                    .unwrap_or_else(|e| panic!("{e:?} joint {j} t {t} faults {f:?}"));
                plant.set_current_a(j, axes[j].current_a());
            }
            if t > 0.25 {
                for j in 0..6 {
                    let e = r.q_rad[j] - plant.q_rad[j];
                    sq += e * e;
                    n += 1;
                    max_e = max_e.max(e.abs());
                }
            }
        }
    }
    ((sq / n as f64).sqrt(), max_e)
}

/// On a fast trajectory (all six joints, 0.8 Hz sines of 0.4-0.8 rad, up to
/// 20 rad/s^2) computed torque tracks at least 5x better (RMS) than decentralized PD
/// of the same bandwidth (8 Hz, critically damped, on the nominal inertias).
#[test]
fn computed_torque_beats_decentralized_pd_by_5x() {
    let (ctc, ctc_max) = run(Law::Ctc, 1.0);
    let (pd, pd_max) = run(Law::Pd, 1.0);
    let (split, split_max) = run(Law::SplitCtc, 1.0);
    println!(
        "RMS error: CTC {ctc:.2e} (max {ctc_max:.2e}), split CTC {split:.2e} (max {split_max:.2e}), PD {pd:.2e} (max {pd_max:.2e}) rad; ratio {:.1}",
        pd / ctc
    );
    assert!(pd > 5.0 * ctc, "PD {pd} vs CTC {ctc}");
    assert!(ctc < 1e-4, "CTC RMS {ctc}");
    assert!(split < 1.5 * ctc + 1e-5, "split {split} vs full {ctc}");
}
