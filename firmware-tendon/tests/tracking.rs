//! Plan tracking against the simulated hand: fingertip error and tension bounds on
//! every tick, for random feasible paths (joint-space paths through FK).

mod common;

use common::*;
use proptest::prelude::*;

/// Documented bound: fingertip (plant truth) vs the plan's interpolated path, m,
/// while the plan runs (from `START_TRANSIENT_US` after the start to its end).
const TIP_ERR_MAX_M: f64 = 1.0e-3;
/// Documented bound: RMS of the same error, m.
const TIP_ERR_RMS_M: f64 = 0.4e-3;
/// Documented bound: estimated (no force sensor) vs true tension while running, N.
const TENSION_EST_ERR_N: f64 = 2.0;

#[test]
fn tracks_a_smooth_joint_path() {
    let q = |t: f64| -> [[f64; 3]; 3] {
        core::array::from_fn(|f| {
            let ph = f as f64;
            [
                0.25 * (2.0 * t + ph).sin(),
                0.6 + 0.4 * (1.5 * t + ph).sin(),
                0.7 + 0.5 * (2.5 * t + 0.5 * ph).sin(),
            ]
        })
    };
    let plan = plan_from_joint_path(1.5, 0.01, q);
    let o = run_plan(q(0.0), &plan, 20);
    println!(
        "max {:.3} mm rms {:.3} mm tensions {:.2}..{:.2} N",
        o.max_err_m * 1e3,
        o.rms_err_m * 1e3,
        o.t_min_seen,
        o.t_max_seen
    );
    assert!(o.done);
    assert!(o.faults.is_empty(), "{:?}", o.faults);
    assert!(o.max_err_m < TIP_ERR_MAX_M);
    assert!(o.rms_err_m < TIP_ERR_RMS_M);
    assert!(o.t_min_seen >= 2.0 && o.t_max_seen <= 100.0);
    println!("tension estimate error {:.2} N", o.est_err_n);
    assert!(o.est_err_n < TENSION_EST_ERR_N);
}

/// One joint of a random path: `c + a sin(w t + phase)`, inside the limits with a
/// 0.1 rad margin, peak rate `a w <= 2 rad/s`.
#[derive(Clone, Copy, Debug)]
struct JointWave {
    c: f64,
    a: f64,
    w: f64,
    phase: f64,
}

fn joint_wave(lo: f64, hi: f64) -> impl Strategy<Value = JointWave> {
    (
        0.0f64..1.0,
        0.0f64..1.0,
        0.5f64..3.0,
        0.0f64..std::f64::consts::TAU,
    )
        .prop_map(move |(uc, ua, w, phase)| {
            let (lo, hi) = (lo + 0.1, hi - 0.1);
            let c = lo + uc * (hi - lo);
            let a_max = (c - lo).min(hi - c).min(2.0 / w);
            JointWave {
                c,
                a: ua * a_max,
                w,
                phase,
            }
        })
}

fn hand_waves() -> impl Strategy<Value = [[JointWave; 3]; 3]> {
    let fp = robot_model::FingerParams::default();
    let finger = move || {
        (
            joint_wave(fp.q_min_rad[0], fp.q_max_rad[0]),
            joint_wave(fp.q_min_rad[1], fp.q_max_rad[1]),
            joint_wave(fp.q_min_rad[2], fp.q_max_rad[2]),
        )
            .prop_map(|(a, b, c)| [a, b, c])
    };
    (finger(), finger(), finger()).prop_map(|(a, b, c)| [a, b, c])
}

proptest! {
    // Fixed seed: the suite is reproducible; TENDON_PROPTEST_SEED=<u64> explores others.
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(
            std::env::var("TENDON_PROPTEST_SEED")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(0x7e4d_0a11),
        ),
        ..ProptestConfig::default()
    })]

    /// Random feasible paths (joint-space sinusoids through FK): the fingertips follow
    /// within the documented error and every tendon stays in [T_min, T_max] = [2, 100] N
    /// on every tick.
    #[test]
    fn random_feasible_paths_are_tracked_within_tension_bounds(waves in hand_waves()) {
        let q = move |t: f64| -> [[f64; 3]; 3] {
            core::array::from_fn(|f| core::array::from_fn(|j| {
                let w = waves[f][j];
                w.c + w.a * (w.w * t + w.phase).sin()
            }))
        };
        let plan = plan_from_joint_path(1.0, 0.01, q);
        let o = run_plan(q(0.0), &plan, 10);
        println!(
            "case: max {:.3} mm rms {:.3} mm tensions {:.2}..{:.2} N est {:.2} N",
            o.max_err_m * 1e3,
            o.rms_err_m * 1e3,
            o.t_min_seen,
            o.t_max_seen,
            o.est_err_n
        );
        prop_assert!(o.est_err_n < TENSION_EST_ERR_N, "estimate error {:.2} N", o.est_err_n);
        prop_assert!(o.done);
        prop_assert!(o.faults.is_empty(), "faults {:?}", o.faults);
        prop_assert!(o.max_err_m < TIP_ERR_MAX_M, "max error {:.3} mm at {:?}, faults {:?}", o.max_err_m * 1e3, o.max_err_at, o.faults);
        prop_assert!(o.rms_err_m < TIP_ERR_RMS_M, "rms error {:.3} mm", o.rms_err_m * 1e3);
        prop_assert!(o.t_min_seen >= 2.0, "min tension {:.2} N", o.t_min_seen);
        prop_assert!(o.t_max_seen <= 100.0, "max tension {:.2} N", o.t_max_seen);
    }
}
