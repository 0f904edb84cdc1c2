//! The benchmark suite's engine (fast settings; `host-planner bench` runs the full one).

use planner::bench::{SuiteOptions, compare_first_segment, percentile, run_suite_on, suite_scenes};

/// One scene of the suite with a reduced budget (debug builds are slow); the full
/// budget runs in `host-planner bench`.
fn plans(index: usize) {
    let mut opts = SuiteOptions {
        compare: false,
        ..SuiteOptions::default()
    };
    opts.plan.local.budget = 150;
    opts.plan.local.stall = 40;
    let scenes = suite_scenes();
    let r = run_suite_on(&scenes[index..=index], &[7], &opts);
    assert_eq!(r.runs.len(), 1);
    assert_eq!(r.success_rate, 1.0, "{r}");
    let table = r.to_string();
    assert!(table.contains(&scenes[index].name) && table.contains("success rate 100.0%"));
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"success_rate\":1.0"));
}

#[test]
fn plans_sphere_rotate() {
    plans(0);
}
#[test]
fn plans_box_lift() {
    plans(1);
}
#[test]
fn plans_cylinder_turn() {
    plans(2);
}
#[test]
fn plans_ellipsoid_regrasp() {
    plans(3);
}
#[test]
fn plans_polyhedron() {
    plans(4);
}

#[test]
fn comparison_counts_evaluations_consistently() {
    let scene = &suite_scenes()[0];
    let opts = SuiteOptions {
        compare_budget: 150,
        ..SuiteOptions::default()
    };
    let c = compare_first_segment(scene, &opts, 3).unwrap();
    assert_eq!(c.plain_evaluations, 150);
    assert!(c.greedy_evaluations <= 150);
    if let Some(e) = c.asa_evaluations_to_plain {
        assert!(e <= 150);
        assert!(c.asa_energy <= c.plain_energy);
    } else {
        assert!(c.asa_energy > c.plain_energy);
    }
    // Same seed, same numbers.
    assert_eq!(compare_first_segment(scene, &opts, 3).unwrap(), c);
}

#[test]
fn percentiles_use_nearest_rank() {
    let v = [5.0, 1.0, 3.0, 2.0, 4.0];
    assert_eq!(percentile(&v, 50.0), 3.0);
    assert_eq!(percentile(&v, 100.0), 5.0);
    assert_eq!(percentile(&v, 0.0), 1.0);
}

/// The bench figures of PLANNER.md (release):
/// `cargo test --release -p planner --test planner_suite -- --ignored --nocapture`
#[test]
#[ignore]
fn full_suite_figures() {
    let r = planner::bench::run_suite(&[1, 2, 3, 4, 5], &SuiteOptions::default());
    println!("{r}");
    assert_eq!(r.success_rate, 1.0);
}

/// The comparison against the previous plain SA schedule (T0 = 0.5 -> 0.01), PLANNER.md:
/// `cargo test --release -p planner --test planner_suite -- --ignored --nocapture previous_plain`
#[test]
#[ignore]
fn comparison_against_the_previous_plain_schedule() {
    let mut opts = SuiteOptions::default();
    opts.plan.local.sa = planner::local::SaParams {
        t0: 0.5,
        t_end: 0.01,
    };
    let r = planner::bench::run_suite(&[1, 2, 3, 4, 5], &opts);
    println!("{r}");
}
