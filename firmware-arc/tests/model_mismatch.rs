//! The control laws against a plant that is not their model: every law uses
//! `Puma560::standard()` while the simulated arm has its link masses and inertias off
//! by +-20 % (alternating by link), 1.5 times the drive friction and a 2 kg payload at
//! the wrist. All six joints follow 0.5 Hz sines of 0.2-0.4 rad, inside the planned
//! joint velocities and accelerations (`robot_model::ARM_JOINT_LIMITS`: the cascade's
//! velocity clamp of 2 rad/s is never reached); the figures go to
//! firmware-arc/README.md ("Model mismatch").
#![allow(clippy::needless_range_loop)]

mod common;
use common::{sense_six, six_axes};
use firmware_arc::adaptive::{AdaptiveConfig, SelfTuning};
use firmware_arc::axis::DEFAULT_OMEGA_V_RAD_S;
use firmware_arc::ctc::{ComputedTorque, CtcGains, DecentralizedPd, JointReference};
use firmware_arc::drive::puma560_drives;
use firmware_arc::plant::PumaPlant;
use robot_model::Puma560;
use robot_model::puma560::DriveTerms;
use std::f64::consts::PI;

const Q0: [f64; 6] = firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
const AMP: [f64; 6] = [0.3, 0.2, 0.25, 0.4, 0.3, 0.4];
const FREQ_HZ: f64 = 0.5;
const OMEGA: f64 = 2.0 * PI * 8.0;
/// Simulated time per run, s; errors count from 0.25 s (start transient).
const T_END: f64 = 1.5;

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

#[derive(Clone, Copy, Debug, PartialEq)]
enum Law {
    /// The axes' cascade with rate feed-forward only.
    Cascade,
    /// The cascade with the model's torque feed-forward on the reference.
    CascadeModelFeedforward,
    /// The cascade with rate feed-forward, velocity loops retuned on line by the
    /// self-tuning estimator.
    Adaptive,
    /// Computed torque at 1 kHz, 8 Hz bandwidth.
    ComputedTorque,
    /// Decentralized PD of the same bandwidth on the nominal inertias.
    Pd,
}

/// The plant: the model, or the model with the mismatch of the module docs.
fn plant_arm(mismatch: bool) -> Puma560 {
    let mut arm = Puma560::standard();
    if mismatch {
        for (i, l) in arm.links.iter_mut().enumerate() {
            let f = if i % 2 == 0 { 1.2 } else { 0.8 };
            l.mass_kg *= f;
            for v in l.inertia_kgm2.iter_mut() {
                *v *= f;
            }
        }
        // A 2 kg payload at the wrist flange (a point mass on link 6's origin).
        let wrist = &mut arm.links[5];
        let m = wrist.mass_kg;
        for k in 0..3 {
            wrist.com_m[k] *= m / (m + 2.0);
        }
        wrist.mass_kg += 2.0;
        for d in arm.drives.iter_mut() {
            d.b_nms_per_rad *= 1.5;
            d.tc_pos_nm *= 1.5;
            d.tc_neg_nm *= 1.5;
        }
    }
    arm
}

/// RMS and max tracking error (rad, all joints, from 0.25 s) of `law`.
fn run(law: Law, mismatch: bool) -> (f64, f64) {
    let model = Puma560::standard();
    let drives = puma560_drives(&model);
    let r0 = reference(0.0);
    let mut plant = PumaPlant::new(r0.q_rad);
    plant.arm = plant_arm(mismatch);
    plant.qd_rad_s = r0.qd_rad_s;
    let mut axes = six_axes(&plant, r0.q_rad, r0.qd_rad_s);
    let mut tuners: Vec<SelfTuning> = axes
        .iter()
        .map(|a| {
            SelfTuning::new(
                a,
                AdaptiveConfig::new(a.drive.inertia_nominal_kgm2, DEFAULT_OMEGA_V_RAD_S),
            )
        })
        .collect();
    let ctc = ComputedTorque::new(CtcGains::bandwidth(OMEGA, 1.0));
    let inertia: [f64; 6] = core::array::from_fn(|j| drives[j].inertia_nominal_kgm2);
    let pd = DecentralizedPd::bandwidth(&inertia, OMEGA, 1.0);
    let (mut sq, mut n, mut max_e) = (0.0, 0usize, 0.0f64);
    let torque_mode = matches!(law, Law::ComputedTorque | Law::Pd);
    for k in 0..(T_END / 1e-4) as usize {
        let now_us = (k as u64 + 1) * 100;
        sense_six(&mut plant, &mut axes, now_us);
        let t = now_us as f64 * 1e-6;
        // The trajectory rate: 1 kHz.
        if k % 10 == 0 {
            let r = reference(t);
            let q: [f64; 6] = core::array::from_fn(|j| axes[j].q_rad());
            let qd: [f64; 6] = core::array::from_fn(|j| axes[j].qd_rad_s());
            match law {
                Law::ComputedTorque | Law::Pd => {
                    let tau = if law == Law::Pd {
                        pd.torque_nm(&q, &qd, &r)
                    } else {
                        ctc.torque_nm(&q, &qd, &r)
                    };
                    for j in 0..6 {
                        axes[j]
                            .set_torque(tau[j], r.q_rad[j], r.qd_rad_s[j])
                            .unwrap();
                    }
                }
                Law::Cascade | Law::Adaptive | Law::CascadeModelFeedforward => {
                    let ff = if law == Law::CascadeModelFeedforward {
                        let mut tau = model.inverse_dynamics(
                            &r.q_rad,
                            &r.qd_rad_s,
                            &r.qdd_rad_s2,
                            DriveTerms {
                                motor_inertia: true,
                                friction: false,
                            },
                        );
                        let f = model.friction_torque(&r.qd_rad_s);
                        for j in 0..6 {
                            tau[j] += f[j];
                        }
                        tau
                    } else {
                        [0.0; 6]
                    };
                    for j in 0..6 {
                        axes[j]
                            .set_target(r.q_rad[j], r.qd_rad_s[j], ff[j])
                            .unwrap();
                    }
                }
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
        // The axis loops: 10 kHz.
        for (j, a) in axes.iter_mut().enumerate() {
            if !torque_mode {
                a.control();
                if law == Law::Adaptive {
                    tuners[j].update(a);
                }
            }
            plant.set_current_a(j, a.current_a());
        }
    }
    ((sq / n as f64).sqrt(), max_e)
}

/// Every law tracks on the mismatched plant. What the model is worth there, as
/// measured: computed torque, exact on its model, loses two orders of magnitude (its
/// 8 Hz outer loop has no integral action against the payload's gravity and the wrong
/// inertias) and falls behind the cascade, whose stiff local loops do not rely on the
/// model; it still beats the decentralized PD of the same bandwidth. The model's
/// torque feed-forward on top of the cascade stays the best law, and the self-tuning
/// velocity loops beat the fixed ones.
#[test]
fn every_law_on_a_plant_that_is_not_its_model() {
    let laws = [
        Law::Cascade,
        Law::Adaptive,
        Law::CascadeModelFeedforward,
        Law::ComputedTorque,
        Law::Pd,
    ];
    let mut rows = Vec::new();
    for law in laws {
        let (rms0, max0) = run(law, false);
        let (rms1, max1) = run(law, true);
        println!(
            "{law:?}: model {rms0:.2e} / {max0:.2e} rad, mismatch {rms1:.2e} / {max1:.2e} rad (RMS / max)"
        );
        rows.push((law, rms0, rms1));
    }
    let rms = |law: Law, mismatch: bool| {
        rows.iter()
            .find(|r| r.0 == law)
            .map(|r| if mismatch { r.2 } else { r.1 })
            .unwrap()
    };
    for law in laws {
        // Nothing goes unstable or off the trajectory on the wrong plant.
        assert!(rms(law, true) < 2e-2, "{law:?} {:.2e}", rms(law, true));
    }
    let ctc = rms(Law::ComputedTorque, true);
    assert!(
        ctc > 10.0 * rms(Law::ComputedTorque, false),
        "CTC {ctc:.2e}"
    );
    assert!(rms(Law::Cascade, true) < ctc, "cascade vs CTC {ctc:.2e}");
    assert!(ctc < 0.6 * rms(Law::Pd, true), "CTC {ctc:.2e} vs PD");
    assert!(
        rms(Law::CascadeModelFeedforward, true) < 0.6 * rms(Law::Cascade, true),
        "model feed-forward on the wrong plant"
    );
    assert!(
        rms(Law::Adaptive, true) < 0.9 * rms(Law::Cascade, true),
        "self-tuning on the wrong plant"
    );
}
