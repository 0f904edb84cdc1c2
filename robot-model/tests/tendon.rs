//! N+1 tendon mapping: statics, tension distribution, motor/joint conversions.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use nalgebra::{SMatrix, Vector3, Vector4};
use proptest::prelude::*;
use robot_model::tendon::{TendonError, TendonParams, Tendons, TensionError};

fn tendons() -> Tendons {
    Tendons::new(&TendonParams::default()).unwrap()
}

/// Independent null vector of the default routing, worked out by hand: (1,1,2,2)/sqrt(10).
fn null_ref() -> Vector4<f64> {
    Vector4::new(1.0, 1.0, 2.0, 2.0) / 10f64.sqrt()
}

/// Independent particular solution via SVD pseudo-inverse.
fn fp_ref(t: &Tendons, tau: &[f64; 3]) -> Vector4<f64> {
    let a: SMatrix<f64, 3, 4> = *t.structure();
    let pinv = a.pseudo_inverse(1e-12).unwrap();
    pinv * Vector3::from(*tau)
}

fn feasible(f: &Vector4<f64>, lo: f64, hi: f64) -> bool {
    f.iter().all(|v| *v >= lo - 1e-12 && *v <= hi + 1e-12)
}

#[test]
fn structure_and_null_vector() {
    let t = tendons();
    let n = Vector4::from(t.null_vector());
    assert!((n - null_ref()).amax() < 1e-14);
    assert!((t.structure() * n).amax() < 1e-15);
    assert_eq!(t.structure()[(2, 2)], 0.0);
    assert_eq!(t.structure()[(1, 3)], 0.0);
}

#[test]
fn bad_routings_rejected() {
    let mut p = TendonParams::default();
    // All tendons on the flexor side of joint 3: no positive null vector.
    p.structure_m[2] = [0.005, 0.005, 0.0, 0.0];
    assert_eq!(Tendons::new(&p), Err(TendonError::NoPositiveNullVector));
    let mut p = TendonParams::default();
    p.structure_m[2] = p.structure_m[1];
    assert_eq!(Tendons::new(&p), Err(TendonError::RankDeficient));
    let mut p = TendonParams::default();
    p.t_min_n = 150.0;
    assert_eq!(Tendons::new(&p), Err(TendonError::InvalidParams));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// A f = tau, bounds hold, and alpha is minimal (brute-force scan); when the solver
    /// reports infeasibility, the scan finds no feasible alpha either.
    #[test]
    fn tension_distribution(tau in proptest::array::uniform3(-0.15f64..0.15)) {
        let t = tendons();
        let (lo, hi) = (t.params().t_min_n, t.params().t_max_n);
        // Brute-force scan of alpha with the independent particular solution.
        let fp = fp_ref(&t, &tau);
        let n = null_ref();
        // Coarse scan, then a fine scan of the step before the first feasible point.
        let scan = |from: f64, to: f64, step: f64| {
            let mut a = from;
            while a <= to {
                if feasible(&(fp + n * a), lo, hi) { return Some(a); }
                a += step;
            }
            None
        };
        let step = 1e-4;
        let first = scan(-400.0, 400.0, 0.05).map(|c| scan(c - 0.05, c, step).unwrap_or(c));
        match t.tensions(&tau) {
            Err(TensionError::Infeasible { alpha_min_n, alpha_max_n, .. }) => {
                prop_assert!(alpha_min_n > alpha_max_n);
                // The scan may only find a sliver narrower than one step.
                prop_assert!(first.is_none() || alpha_min_n - alpha_max_n < 1e-6);
            }
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
            Ok(sol) => {
                let f = Vector4::from(sol.f_n);
                let back = t.structure() * f;
                for j in 0..3 {
                    prop_assert!((back[j] - tau[j]).abs() < 1e-12);
                }
                prop_assert!(feasible(&f, lo, hi));
                // Some tendon is at its lower bound (otherwise alpha could decrease).
                prop_assert!(f.iter().any(|v| (v - lo).abs() < 1e-9));
                if let Some(first) = first {
                    // Our alpha is feasible, and nothing below it (by more than a step) is.
                    prop_assert!(sol.alpha_n <= first + 1e-9);
                    prop_assert!(sol.alpha_n > first - step - 1e-9);
                } else {
                    // Feasible interval narrower than the scan step.
                    prop_assert!(false, "scan found nothing but solver did: {sol:?}");
                }
                prop_assert!((fp + n * sol.alpha_n - f).amax() < 1e-9);
            }
        }
    }

    /// Joint angles -> motor angles -> joint angles is exact; inconsistent input
    /// (tendon stretch along the null vector) is reported and ignored.
    #[test]
    fn motor_joint_round_trip(q in proptest::array::uniform3(-1.5f64..1.5), stretch in -0.01f64..0.01) {
        let t = tendons();
        let x = t.excursions_m(&q);
        // x = A^T q by hand for the default routing.
        let r = [0.008, 0.006, 0.005];
        let xr = [
            r[0] * q[0] + r[1] * q[1] + r[2] * q[2],
            -r[0] * q[0] + r[1] * q[1] - r[2] * q[2],
            r[0] * q[0] - r[1] * q[1],
            -r[0] * q[0],
        ];
        for k in 0..4 { prop_assert!((x[k] - xr[k]).abs() < 1e-15); }
        let m = t.motor_angles_rad(&q);
        for k in 0..4 { prop_assert!((m[k] - 64.0 * x[k] / 0.005).abs() < 1e-12); }
        let back = t.joints_from_motor_angles(&m);
        for k in 0..3 { prop_assert!((back.q_rad[k] - q[k]).abs() < 1e-12); }
        prop_assert!(back.stretch_m.abs() < 1e-12);
        // Add a common-mode stretch along n.
        let n = null_ref();
        let xs: [f64; 4] = core::array::from_fn(|k| x[k] + stretch * n[k]);
        let back = t.joints_from_excursions(&xs);
        for k in 0..3 { prop_assert!((back.q_rad[k] - q[k]).abs() < 1e-12); }
        prop_assert!((back.stretch_m - stretch).abs() < 1e-12);
    }
}

#[test]
fn infeasible_torque_names_conflicting_tendons() {
    let t = tendons();
    // 5 N m on joint 3 would need ~1000 N in tendon 1.
    let err = t.tensions(&[0.0, 0.0, 5.0]).unwrap_err();
    match err {
        TensionError::Infeasible {
            lower_tendon,
            upper_tendon,
            alpha_min_n,
            alpha_max_n,
        } => {
            assert!(alpha_min_n > alpha_max_n);
            // Check the named bounds against the independent f_p and n.
            let fp = fp_ref(&t, &[0.0, 0.0, 5.0]);
            let n = null_ref();
            let lo: Vec<f64> = (0..4).map(|k| (2.0 - fp[k]) / n[k]).collect();
            let hi: Vec<f64> = (0..4).map(|k| (100.0 - fp[k]) / n[k]).collect();
            assert!((lo[lower_tendon] - alpha_min_n).abs() < 1e-9);
            assert!((hi[upper_tendon] - alpha_max_n).abs() < 1e-9);
            assert!(lo.iter().all(|v| *v <= alpha_min_n + 1e-9));
            assert!(hi.iter().all(|v| *v >= alpha_max_n - 1e-9));
        }
        e => panic!("unexpected {e:?}"),
    }
    assert_eq!(
        t.tensions(&[f64::NAN, 0.0, 0.0]),
        Err(TensionError::NonFinite)
    );
    // Zero torque: pure pretension, smallest tension exactly T_min on tendons 1 and 2.
    let sol = t.tensions(&[0.0; 3]).unwrap();
    assert!((sol.f_n[0] - 2.0).abs() < 1e-12 && (sol.f_n[1] - 2.0).abs() < 1e-12);
    assert!((sol.f_n[2] - 4.0).abs() < 1e-12 && (sol.f_n[3] - 4.0).abs() < 1e-12);
}

/// Whether tensions in `[t_min, t_max]` realise `tau`, decided by an LP over the four
/// tensions (microlp): the independent truth for `Tendons::torque_rows`. Returns the
/// margin: the largest `m` such that tensions within `[t_min + m, t_max - m]` still do
/// (negative: infeasible by that much, capped at -1).
fn tension_margin(t: &Tendons, tau: &[f64; 3]) -> f64 {
    use microlp::{ComparisonOp, OptimizationDirection, Problem};
    let (lo, hi) = (t.params().t_min_n, t.params().t_max_n);
    let mut p = Problem::new(OptimizationDirection::Maximize);
    let f: Vec<_> = (0..4)
        .map(|_| p.add_var(0.0, (lo - 1.0, hi + 1.0)))
        .collect();
    let m = p.add_var(1.0, (-1.0, (hi - lo) / 2.0));
    let a = t.structure();
    for j in 0..3 {
        let terms: Vec<_> = (0..4).map(|k| (f[k], a[(j, k)])).collect();
        p.add_constraint(terms.as_slice(), ComparisonOp::Eq, tau[j]);
    }
    for k in 0..4 {
        p.add_constraint([(f[k], 1.0), (m, -1.0)], ComparisonOp::Ge, lo);
        p.add_constraint([(f[k], 1.0), (m, 1.0)], ComparisonOp::Le, hi);
    }
    match p.solve().map(|o| o.into_solution()) {
        Ok(Ok(s)) => s.var_value(m),
        _ => -1.0,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// The torque rows accept exactly the torques some tensions within the bounds
    /// realise (away from the boundary by 1 mN of tension).
    #[test]
    fn torque_rows_are_the_realisable_torques(tau in proptest::array::uniform3(-0.9f64..0.9)) {
        let t = tendons();
        let margin = tension_margin(&t, &tau);
        prop_assume!(margin.abs() > 1e-3);
        let rows = t.torque_rows();
        let inside = rows
            .iter()
            .all(|(u, b)| u[0] * tau[0] + u[1] * tau[1] + u[2] * tau[2] <= *b);
        prop_assert_eq!(inside, margin > 0.0, "tau {:?}, margin {}", tau, margin);
        prop_assert_eq!(inside, t.tensions(&tau).is_ok());
    }
}
