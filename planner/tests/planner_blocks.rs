//! Block matrices and the accelerated SA's coarse phase.

use planner::global;
use planner::local::coarse::{BlockPattern, CoarseLimits, coarse_descent};
use planner::local::{
    self, AcceleratedSa, LocalOptions, LocalPlanner, RunLimits, SegmentProblem, velocity_changes,
};
use planner::mechanics::interval::Mechanics;
use planner::scene::Scene;

/// The pattern of the hand-written matrices below: 6 intervals, finger 2 slides first,
/// then 0, then 1.
fn pattern() -> BlockPattern {
    BlockPattern {
        order: vec![2, 0, 1],
        bounds: vec![2, 4],
        slide: vec![1, 2, 3],
        other: vec![5, 6, 0],
    }
}

#[test]
fn block_matrix_matches_the_hand_written_one() {
    #[rustfmt::skip]
    let want = [
        5, 6, 3,
        5, 6, 3,
        1, 6, 0,
        1, 6, 0,
        5, 2, 0,
        5, 2, 0,
    ];
    let v = pattern().matrix(6);
    assert_eq!(v, want);
    // Two entries change where the role passes on: 2 + 2.
    assert_eq!(velocity_changes(&v, 3), 4);
    // Equal bounds leave fingers without a block: finger 0 slides throughout.
    let all_first = BlockPattern {
        bounds: vec![0, 6],
        ..pattern()
    };
    assert_eq!(all_first.matrix(6), [1, 6, 0].repeat(6));
    assert_eq!(velocity_changes(&all_first.matrix(6), 3), 0);
}

#[test]
fn neighbours_are_the_distinct_one_parameter_changes() {
    let slides = [1u8, 2, 3, 4];
    let others = [0u8, 5, 6, 7, 8];
    let p = pattern();
    let nb = p.neighbours(6, &slides, &others);
    // Per finger 3 other sliding and 4 other values (21), all fingers to one of 4 sliding
    // and 5 other values (9), 3 transpositions and 2 rotations of the order, each bound
    // moved by -2, -1, +1, +2 (the others leave 0..=6 or pass the other bound): 8.
    assert_eq!(nb.len(), 21 + 9 + 5 + 8);
    for (a, c) in nb.iter().enumerate() {
        assert_ne!(*c, p);
        assert!(nb[..a].iter().all(|d| d != c), "duplicate {c:?}");
        let mut order = c.order.clone();
        order.sort();
        assert_eq!(order, [0, 1, 2]);
        assert!(c.bounds.windows(2).all(|w| w[0] <= w[1]) && c.bounds[1] <= 6);
        let changed = [
            c.order != p.order,
            c.bounds != p.bounds,
            c.slide != p.slide,
            c.other != p.other,
        ];
        assert_eq!(changed.iter().filter(|&&x| x).count(), 1, "{c:?}");
        for i in 0..3 {
            assert!(slides.contains(&c.slide[i]) && others.contains(&c.other[i]));
        }
    }
    // Two fingers: the rotation is the transposition, listed once.
    let two = BlockPattern {
        order: vec![1, 0],
        bounds: vec![3],
        slide: vec![1, 1],
        other: vec![0, 0],
    };
    let nb2 = two.neighbours(6, &slides, &others);
    assert_eq!(nb2.iter().filter(|c| c.order == [0, 1]).count(), 1);
}

fn demo_problem(n: usize, f: impl FnOnce(&mut SegmentProblem)) {
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let (g, _) = global::global_plan(&scene, None).unwrap();
    let goal = g.subgoals[0];
    let reference = scene.reference_points();
    let opts = LocalOptions {
        intervals: n,
        ..LocalOptions::default()
    };
    let mut p = SegmentProblem::new(&mech, mech.initial_state(), &goal, reference, &opts).unwrap();
    f(&mut p)
}

#[test]
fn coarse_descent_ends_at_a_block_minimum_below_every_single_slider() {
    demo_problem(4, |p| {
        let mut rng = local::restart_rng(5, 0);
        let mut reports: Vec<(f64, f64)> = Vec::new();
        let e0 = p.evaluations;
        let r = coarse_descent(
            p,
            &mut rng,
            CoarseLimits {
                evaluations: 10_000,
                target: None,
                on_evaluation: &mut |cur, best| reports.push((cur, best)),
            },
        );
        // One report per evaluation; the best never rises and ends at the result.
        assert_eq!(reports.len(), p.evaluations - e0);
        assert!(reports.windows(2).all(|w| w[1].1 <= w[0].1));
        assert_eq!(reports.last().unwrap().1, r.best.energy);
        // The result is its pattern's matrix, and a full evaluation agrees.
        let (n, k) = (p.n(), p.k());
        assert_eq!(r.pattern.matrix(n), r.best.v);
        assert_eq!(p.evaluate_full(&r.best.v).energy, r.best.energy);
        // Below every finger sliding alone with any sliding value (the others resting).
        for f in 0..k {
            for s in p.sliding_values() {
                let mut v = vec![p.rest_value(); n * k];
                for j in 0..n {
                    v[j * k + f] = s;
                }
                assert!(r.best.energy <= p.evaluate_full(&v).energy);
            }
        }
        // No block neighbour is lower.
        let (slides, others) = (p.sliding_values(), p.non_sliding_values());
        for c in r.pattern.neighbours(n, &slides, &others) {
            let e = p.evaluate_full(&c.matrix(n)).energy;
            assert!(e >= r.best.energy, "{c:?}: {e} < {}", r.best.energy);
        }
    });
}

#[test]
fn coarse_descent_stops_at_its_limits() {
    demo_problem(4, |p| {
        let e0 = p.evaluations;
        let mut calls = 0;
        let r = coarse_descent(
            p,
            &mut local::restart_rng(1, 0),
            CoarseLimits {
                evaluations: 7,
                target: None,
                on_evaluation: &mut |_, _| calls += 1,
            },
        );
        assert_eq!((p.evaluations - e0, calls), (7, 7));
        // A target at the result's energy stops the phase at the evaluation that reached it.
        let full = coarse_descent(
            p,
            &mut local::restart_rng(1, 0),
            CoarseLimits {
                evaluations: 10_000,
                target: None,
                on_evaluation: &mut |_, _| {},
            },
        );
        let mut bests = Vec::new();
        let hit = coarse_descent(
            p,
            &mut local::restart_rng(1, 0),
            CoarseLimits {
                evaluations: 10_000,
                target: Some(full.best.energy),
                on_evaluation: &mut |_, best| bests.push(best),
            },
        );
        assert_eq!(hit.best.energy, full.best.energy);
        assert!(
            bests[..bests.len() - 1]
                .iter()
                .all(|&b| b > full.best.energy)
        );
        assert!(r.best.energy >= full.best.energy);
    });
}

#[test]
fn accelerated_run_traces_every_evaluation_of_its_coarse_phase() {
    demo_problem(4, |p| {
        let run = |p: &mut SegmentProblem| {
            let mut rng = local::restart_rng(3, 0);
            let limits = RunLimits {
                budget: 80,
                max_budget: 0,
                target: None,
            };
            AcceleratedSa.run(p, None, &mut rng, limits)
        };
        let r = run(p);
        assert_eq!(r.evaluations, 80);
        let numbers: Vec<usize> = r.trace.iter().map(|t| t.0).collect();
        assert_eq!(numbers, (1..=80).collect::<Vec<_>>());
        assert!(r.trace.windows(2).all(|w| w[1].2 <= w[0].2));
        assert_eq!(r.trace.last().unwrap().2, r.best.energy);
        // The run starts with the coarse phase: its first evaluation is finger 0 sliding
        // alone with the first sliding value.
        let (n, k) = (p.n(), p.k());
        let mut v = vec![p.rest_value(); n * k];
        for j in 0..n {
            v[j * k] = p.sliding_values()[0];
        }
        assert_eq!(r.trace[0].1, p.evaluate_full(&v).energy);
        // Reproducible from the seed.
        let again = run(p);
        assert_eq!(again.trace, r.trace);
        assert_eq!(again.best.v, r.best.v);
    });
}
