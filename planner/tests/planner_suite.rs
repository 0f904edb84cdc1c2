//! The benchmark suite's engine (fast settings; `host-planner bench` runs the full one).

use planner::bench::{
    SuiteOptions, compare_first_segment, percentile, run_planners, run_suite_on, suite_scenes,
};
use planner::global;
use planner::local::coarse::{CoarseLimits, coarse_descent};
use planner::local::{AcceleratedSa, PlainSa, PlainSaFromCoarse, SegmentProblem, restart_rng};
use planner::mechanics::interval::Mechanics;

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
fn plans_sphere_turn_120() {
    plans(5);
}
#[test]
fn plans_sphere_tilt() {
    plans(6);
}
#[test]
fn plans_cylinder_tilt() {
    plans(7);
}

#[test]
fn comparison_counts_evaluations_consistently() {
    let scene = &suite_scenes()[0];
    let opts = SuiteOptions {
        compare_budget: 150,
        ..SuiteOptions::default()
    };
    let c = compare_first_segment(scene, &opts, 3).unwrap();
    for run in [
        &c.plain,
        &c.plain_from_coarse,
        &c.asa,
        &c.asa_without_coarse,
    ] {
        assert_eq!(run.evaluations, 150, "{c:?}");
    }
    assert!(c.greedy.evaluations <= 150);
    for (reached, asa, target) in [
        (c.asa_to_plain_from_coarse, &c.asa, &c.plain_from_coarse),
        (c.asa_to_plain, &c.asa, &c.plain),
        (
            c.asa_without_coarse_to_plain,
            &c.asa_without_coarse,
            &c.plain,
        ),
    ] {
        match reached {
            Some(e) => assert!(e <= 150 && asa.energy <= target.energy, "{c:?}"),
            None => assert!(asa.energy > target.energy, "{c:?}"),
        }
    }
    // Same seed, same numbers.
    assert_eq!(compare_first_segment(scene, &opts, 3).unwrap(), c);
}

/// The fair baseline starts where the accelerated SA starts: both runs begin with the
/// same coarse phase (same problem, generator stream and evaluations), as the coarse
/// descent run on its own shows, and only then part.
#[test]
fn fair_baseline_shares_the_coarse_start() {
    let scene = &suite_scenes()[0];
    let opts = SuiteOptions {
        compare_budget: 400,
        ..SuiteOptions::default()
    };
    let runs = run_planners(
        scene,
        &opts,
        5,
        &[&PlainSaFromCoarse, &AcceleratedSa, &PlainSa],
    )
    .unwrap();
    let [plain_coarse, asa, plain] = &runs[..] else {
        unreachable!()
    };

    // The coarse phase alone, as the runs set it up.
    let mech = Mechanics::new(scene);
    let (g, _) = global::global_plan(scene, opts.plan.global).unwrap();
    let mut lo = opts.plan.local.clone();
    lo.seed = 5;
    lo.stall = 0;
    let mut p = SegmentProblem::new(
        &mech,
        mech.initial_state(),
        &g.subgoals[0],
        scene.reference_points(),
        &lo,
    )
    .unwrap();
    let mut rng = restart_rng(5, 0);
    let mut coarse_trace = Vec::new();
    let coarse = coarse_descent(
        &mut p,
        &mut rng,
        CoarseLimits {
            evaluations: 400,
            target: None,
            on_evaluation: &mut |cur, best| coarse_trace.push((cur, best)),
        },
    );
    let m = coarse_trace.len();
    assert!(m > 10 && m < 400, "coarse phase of {m} evaluations");
    for run in [plain_coarse, asa] {
        let prefix: Vec<(f64, f64)> = run.trace[..m].iter().map(|&(_, c, b)| (c, b)).collect();
        assert_eq!(prefix, coarse_trace);
        assert!(run.best.energy <= coarse.best.energy);
    }
    // The neutral-start plain SA begins elsewhere: at the neutral matrix's energy.
    assert_ne!(plain.trace[0].2, coarse_trace[0].1);
    assert_ne!(plain_coarse.trace[m..], asa.trace[m..]);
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
