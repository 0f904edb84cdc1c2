//! The arm trajectory's spline: the Hermite segment against its defining conditions,
//! and the exact extremes against dense sampling of the segment.

use proptest::prelude::*;
use protocol::interpolation::{hermite, knot_rate, segment_extremes};

/// The segment meets its end conditions, and its rate and acceleration are the
/// derivatives of its angle (central differences).
#[test]
fn a_hermite_segment_meets_its_ends_and_its_derivatives() {
    let (qa, va, qb, vb, h) = (0.3, -0.4, 1.1, 0.7, 0.25);
    let (q0, qd0, _) = hermite(qa, va, qb, vb, h, 0.0);
    let (q1, qd1, _) = hermite(qa, va, qb, vb, h, 1.0);
    assert!((q0 - qa).abs() < 1e-15 && (q1 - qb).abs() < 1e-15);
    assert!((qd0 - va).abs() < 1e-12 && (qd1 - vb).abs() < 1e-12);
    let ds = 1e-5;
    for k in 1..10 {
        let s = k as f64 / 10.0;
        let (qm, qdm, _) = hermite(qa, va, qb, vb, h, s - ds);
        let (_, qd, qdd) = hermite(qa, va, qb, vb, h, s);
        let (qp, qdp, _) = hermite(qa, va, qb, vb, h, s + ds);
        assert!((qd - (qp - qm) / (2.0 * ds * h)).abs() < 1e-6, "s {s}");
        assert!((qdd - (qdp - qdm) / (2.0 * ds * h)).abs() < 1e-5, "s {s}");
    }
    assert_eq!(knot_rate(0.0, 1.0, 0.5, 2.0), 2.0);
}

/// From rest to rest (both rates 0) the segment is the smoothstep: its rate peaks at
/// 1.5 dq / h in the middle, its acceleration at 6 dq / h^2 at the ends.
#[test]
fn rest_to_rest_extremes_are_the_smoothstep_figures() {
    let (dq, h) = (0.5, 0.4);
    let x = segment_extremes(0.0, 0.0, dq, 0.0, h);
    assert!((x.qd.value - 1.5 * dq / h).abs() < 1e-12);
    assert!((x.qd.s - 0.5).abs() < 1e-12);
    assert!((x.qdd.value.abs() - 6.0 * dq / (h * h)).abs() < 1e-9);
    assert_eq!((x.q_min.value, x.q_max.value), (0.0, dq));
}

proptest! {
    /// No sample of the segment lies beyond the extremes, and every extreme is
    /// attained (within the sampling's resolution).
    #[test]
    fn extremes_bound_and_are_attained_by_dense_samples(
        qa in -2.0f64..2.0, qb in -2.0f64..2.0,
        va in -5.0f64..5.0, vb in -5.0f64..5.0,
        h in 0.005f64..1.0,
    ) {
        let x = segment_extremes(qa, va, qb, vb, h);
        let (mut qlo, mut qhi, mut vmax, mut amax) = (f64::MAX, f64::MIN, 0.0f64, 0.0f64);
        let n = 4000;
        for k in 0..=n {
            let (q, qd, qdd) = hermite(qa, va, qb, vb, h, k as f64 / n as f64);
            qlo = qlo.min(q);
            qhi = qhi.max(q);
            vmax = vmax.max(qd.abs());
            amax = amax.max(qdd.abs());
        }
        let tol = |v: f64| 1e-9 * (1.0 + v.abs());
        prop_assert!(x.q_min.value <= qlo + tol(qlo) && x.q_max.value >= qhi - tol(qhi));
        prop_assert!(x.qd.value.abs() >= vmax - tol(vmax));
        prop_assert!((x.qdd.value.abs() - amax).abs() <= tol(amax));
        // Attained: the sampling misses a peak by at most second order in its step.
        let slack = |scale: f64| 1e-5 * (1.0 + scale);
        prop_assert!(qlo - x.q_min.value <= slack((qa - qb).abs() + (va.abs() + vb.abs()) * h));
        prop_assert!(x.q_max.value - qhi <= slack((qa - qb).abs() + (va.abs() + vb.abs()) * h));
        prop_assert!(x.qd.value.abs() - vmax <= slack(vmax + amax * h));
    }
}
