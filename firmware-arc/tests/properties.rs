//! Property tests of the building blocks: limits always hold, conversions invert,
//! the estimator's projection keeps the model physical.

use firmware_arc::adaptive::{AdaptiveConfig, SelfTuning};
use firmware_arc::axis::{AntiWindup, Axis, AxisLimits, Cascade, CascadeGains};
use firmware_arc::drive::puma560_drives;
use proptest::prelude::*;
use robot_model::Puma560;

proptest! {
    /// Whatever the inputs, the cascade output respects the torque limit and the
    /// slew limit, and stays finite.
    #[test]
    fn cascade_output_within_limits(
        steps in proptest::collection::vec((-10.0f64..10.0, -5.0f64..5.0, -50.0f64..50.0), 1..50),
        aw in 0usize..3,
    ) {
        let drive = puma560_drives(&Puma560::standard())[0];
        let mut g = CascadeGains::default_for(&drive);
        g.anti_windup = [AntiWindup::Off, AntiWindup::Clamping, AntiWindup::BackCalculation][aw];
        let mut c = Cascade::new(g);
        let lim = drive.torque_limit_nm();
        let rate = 1000.0;
        let mut last = 0.0;
        for (q_err, qd, ff) in steps {
            let tau = c.update(q_err, 0.0, ff, 0.0, qd, 2.0, lim, rate, 1e-4);
            prop_assert!(tau.is_finite());
            prop_assert!(tau.abs() <= lim + 1e-9);
            prop_assert!((tau - last).abs() <= rate * 1e-4 + 1e-9);
            last = tau;
        }
    }

    /// Current <-> torque and counts -> angle are consistent for every joint.
    #[test]
    fn drive_conversions_invert(joint in 0usize..6, i in -6.0f64..6.0, counts in -1_000_000i64..1_000_000) {
        let d = puma560_drives(&Puma560::standard())[joint];
        let tau = d.current_to_torque_nm(i);
        prop_assert!((d.torque_to_current_a(tau) - i).abs() < 1e-9);
        let q = d.counts_to_rad(counts);
        prop_assert!((q / d.rad_per_count() - counts as f64).abs() < 1e-6);
    }

    /// Arbitrary (even adversarial) data never drives the estimate out of the
    /// projection set.
    #[test]
    fn estimate_stays_physical(data in proptest::collection::vec((-5.0f64..5.0, -1.0f64..1.0), 1..200)) {
        let d = puma560_drives(&Puma560::standard())[1];
        let axis = Axis::new(d, CascadeGains::default_for(&d), AxisLimits::default(), 1e-4);
        let cfg = AdaptiveConfig::new(d.inertia_nominal_kgm2, 90.0);
        let mut st = SelfTuning::new(&axis, cfg);
        for (v, u) in data {
            st.estimate(v, u);
            let m = st.model();
            prop_assert!(m.inertia_kgm2.is_finite());
            prop_assert!(m.inertia_kgm2 >= cfg.j_range_kgm2.0 * (1.0 - 1e-9));
            prop_assert!(m.inertia_kgm2 <= cfg.j_range_kgm2.1 * (1.0 + 1e-9));
            prop_assert!(st.rls.trace() <= cfg.trace_max * (1.0 + 1e-9));
        }
    }
}
