//! Local planner: energy, incremental evaluation, memory of minima, reproducibility.

use planner::global;
use planner::local::{
    self, Algorithm, AsaController, AsaParams, DontLook, IntervalCost, LocalOptions, MinimaMemory,
    Reheat, SegmentProblem, Weights, energy_from_parts, velocity_changes,
};
use planner::mechanics::interval::Mechanics;
use planner::scene::Scene;
use proptest::prelude::*;
use robot_model::Pose;

fn first_subgoal(scene: &Scene) -> Pose {
    let (g, _) = global::global_plan(scene, None).unwrap();
    g.subgoals[0]
}

/// `f` on the demo scene's first segment with `n` intervals and no reference grasp.
fn with_problem(n: usize, f: impl FnOnce(&SegmentProblem)) {
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let goal = first_subgoal(&scene);
    let opts = small_opts(n);
    let p = SegmentProblem::new(&mech, mech.initial_state(), &goal, vec![], &opts).unwrap();
    f(&p)
}

fn small_opts(n: usize) -> LocalOptions {
    LocalOptions {
        intervals: n,
        budget: 60,
        ..LocalOptions::default()
    }
}

#[test]
fn energy_matches_hand_computed_value() {
    let w = Weights {
        k_c: 10.0,
        k_e: 20.0,
        k_w: 40.0,
        k_f: 0.5,
        k_v: 0.25,
        k_g: 100.0,
    };
    let costs = [
        IntervalCost {
            collision: false,
            no_equilibrium: false,
            workspace: false,
            force_sum_n: 2.0,
        },
        IntervalCost {
            collision: true,
            no_equilibrium: true,
            workspace: false,
            force_sum_n: 0.0,
        },
        IntervalCost {
            collision: false,
            no_equilibrium: false,
            workspace: true,
            force_sum_n: 3.0,
        },
    ];
    // V for n = 3, k = 2: [[0, 1], [0, 2], [3, 2]] -> changes: (1,1), (2,0) = 2.
    let v = [0u8, 1, 0, 2, 3, 2];
    assert_eq!(velocity_changes(&v, 2), 2);
    // 10*1 + 20*1 + 40*1 + 0.5*(2+0+3) + 0.25*2 + 100*0.004 = 73.4
    let e = energy_from_parts(&w, &costs, 2, 0.004);
    assert!((e - 73.4).abs() < 1e-12, "{e}");
    assert!(costs[0].admissible() && !costs[1].admissible() && !costs[2].admissible());
}

#[test]
fn segment_energy_is_the_sum_of_its_terms() {
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let goal = first_subgoal(&scene);
    let reference = scene.reference_points();
    let opts = small_opts(4);
    let mut p =
        SegmentProblem::new(&mech, mech.initial_state(), &goal, reference.clone(), &opts).unwrap();
    let v = p.initial();
    let ev = p.evaluate_full(&v);
    let costs: Vec<IntervalCost> = ev.intervals.iter().map(|i| i.cost).collect();
    let end = &ev.intervals.last().unwrap().result.end;
    let dist: f64 = end
        .contacts
        .iter()
        .zip(&reference)
        .map(|(c, r)| (mech.kin.frame(&c.state).p - r).norm())
        .sum();
    let want = energy_from_parts(&opts.weights, &costs, velocity_changes(&v, 3), dist);
    assert_eq!(ev.energy, want);
    // Force term: the LP's forces at each interval end.
    for iv in &ev.intervals {
        if let Ok(planner::mechanics::forces::ForceOutcome::Optimal(s)) = &iv.result.forces {
            let sum: f64 = s.f_n.iter().map(|f| f.norm()).sum();
            assert!((iv.cost.force_sum_n - sum).abs() < 1e-12);
        }
    }
}

#[test]
fn moves_keep_exactly_one_sliding_finger() {
    with_problem(3, |p| {
        let v0 = p.initial();
        let one = |v: &[u8]| {
            (0..p.n()).all(|j| {
                (0..p.k())
                    .filter(|&i| p.is_sliding_value(v[j * p.k() + i]))
                    .count()
                    == 1
            })
        };
        assert!(one(&v0));
        for mv in 0..p.neighbourhood() {
            let mut v = v0.clone();
            let j = p.apply_move(&mut v, mv);
            assert!(one(&v), "move {mv}");
            assert_ne!(v, v0, "move {mv} changes V");
            // Only column j changed.
            for jj in 0..p.n() {
                if jj != j {
                    assert_eq!(v[jj * 3..jj * 3 + 3], v0[jj * 3..jj * 3 + 3]);
                }
            }
        }
    });
}

#[test]
fn follow_moves_put_the_new_value_in_the_neighbouring_intervals() {
    with_problem(3, |p| {
        // Values 0..9 (1..=4 slide), 8 moves per entry. Neutral V for n = 3, k = 3: finger j
        // slides (+vx = 1) in interval j.
        let v0 = p.initial();
        assert_eq!(v0, vec![1, 0, 0, 0, 1, 0, 0, 0, 1]);
        // Entry (1, 0) = cell 3 from 0 to 5 (+wx, rolling): move 3 * 8 + (5 - 0 - 1) = 28.
        assert_eq!(p.move_setting(&v0, 3, 5), Some(28));
        assert_eq!(p.move_setting(&v0, 3, 0), None);
        let mut v = v0.clone();
        assert_eq!(p.apply_move(&mut v, 28), 1);
        assert_eq!(v, vec![1, 0, 0, 5, 1, 0, 0, 0, 1]);
        // Follow-ups: 5 at (2, 0) = cell 6 (from 0: 6 * 8 + 4 = 52), then at (0, 0) = cell 0
        // (from 1: 0 * 8 + (5 - 1 - 1) = 3).
        assert_eq!(p.follow_moves(&v, 28), vec![52, 3]);
        let mut a = v.clone();
        p.apply_move(&mut a, 52);
        assert_eq!(a, vec![1, 0, 0, 5, 1, 0, 5, 0, 1]);
        let mut b = v.clone();
        p.apply_move(&mut b, 3);
        // Finger 0 stops sliding in interval 0: finger 1 takes over its value.
        assert_eq!(b, vec![5, 1, 0, 5, 1, 0, 0, 0, 1]);
        // Last interval: only the previous one; (2, 1) = cell 7 to 5 is move 60, the
        // follow-up sets 5 at (1, 1) = cell 4 (from 1: 4 * 8 + 3 = 35).
        let mut c = v0.clone();
        p.apply_move(&mut c, 60);
        assert_eq!(c[7], 5);
        assert_eq!(p.follow_moves(&c, 60), vec![35]);
        // No follow-up where a neighbour already holds the value: after 35, (2, 1) is 5
        // already, only (0, 1) = cell 1 (from 0: 1 * 8 + 4 = 12) remains.
        let mut d = c.clone();
        p.apply_move(&mut d, 35);
        assert_eq!(p.follow_moves(&d, 35), vec![12]);
    });
}

#[test]
fn dont_look_bits_mark_moves_and_clear_by_interval() {
    // 3 intervals, 4 moves each.
    let mut d = DontLook::new(3, 4);
    assert!(!d.all());
    for mv in 0..12 {
        d.mark(mv);
        d.mark(mv);
    }
    assert!(d.all());
    // Radius 0 around interval 1: moves 4..8 only.
    d.clear_around(1, 0);
    assert!(!d.all());
    assert!((0..12).all(|m| d.marked(m) != (4..8).contains(&m)));
    for mv in 4..8 {
        d.mark(mv);
    }
    assert!(d.all());
    // Radius 1 around interval 0: intervals 0 and 1 (no underflow).
    d.clear_around(0, 1);
    assert!((0..12).all(|m| d.marked(m) == (m >= 8)));
    // Radius 1 around the last interval: intervals 1 and 2 (no overflow).
    d.mark_all();
    d.clear_around(2, 1);
    assert!((0..12).all(|m| d.marked(m) == (m < 4)));
    d.clear_all();
    assert!((0..12).all(|m| !d.marked(m)));
}

#[test]
fn a_known_minimum_is_remembered_and_heats() {
    let mut c = AsaController::new(AsaParams {
        heat_len: 2,
        patience: usize::MAX,
        ..AsaParams::default()
    });
    let a = vec![3u8; 10];
    assert_eq!(c.after_move(&a, false), None);
    assert_eq!(c.reached_minimum(&a), Reheat::LocalMinimum);
    assert!(!c.freezing());
    assert_eq!(c.memory.minima, vec![a.clone()]);
    assert_eq!(c.minimum_reheats, 1);
    assert_eq!(c.after_move(&a, false), None);
    assert_eq!(c.after_move(&a, false), None);
    assert!(c.freezing());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]
    #[test]
    fn incremental_evaluation_equals_full(seed in 0u64..1_000_000, moves in proptest::collection::vec(0usize..10_000, 1..6)) {
        let scene = Scene::demo();
        let mech = Mechanics::new(&scene);
        let goal = first_subgoal(&scene);
        let reference = scene.reference_points();
        let opts = small_opts(5);
        let mut p = SegmentProblem::new(&mech, mech.initial_state(), &goal, reference, &opts).unwrap();
        let mut rng = local::restart_rng(seed, 0);
        let v = p.random(&mut rng);
        let mut cur = p.evaluate_from(&v, None, 0);
        for m in moves {
            let mut v2 = cur.v.clone();
            let j = p.apply_move(&mut v2, m % p.neighbourhood());
            let inc = p.evaluate_from(&v2, Some(&cur), j);
            let full = p.evaluate_full(&v2);
            prop_assert_eq!(inc.energy, full.energy);
            for (a, b) in inc.intervals.iter().zip(&full.intervals) {
                prop_assert_eq!(a.cost, b.cost);
                prop_assert_eq!(&a.result.end, &b.result.end);
            }
            cur = inc;
        }
    }
}

#[test]
fn memory_uses_the_ninety_percent_test() {
    let mut m = MinimaMemory::new(0.9);
    let base = vec![1u8; 30];
    m.insert(&base);
    let with_diffs = |d: usize| {
        let mut v = base.clone();
        for x in v.iter_mut().take(d) {
            *x = 2;
        }
        v
    };
    assert!(m.is_near(&with_diffs(0)));
    assert!(m.is_near(&with_diffs(3)), "27 of 30 equal = 90%");
    assert!(!m.is_near(&with_diffs(4)), "26 of 30 equal < 90%");
    // 10 elements: 9 equal is 90%.
    let mut m10 = MinimaMemory::new(0.9);
    m10.insert(&[0u8; 10]);
    assert!(m10.is_near(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 5]));
    assert!(!m10.is_near(&[0, 0, 0, 0, 0, 0, 0, 0, 5, 5]));
}

#[test]
fn reheating_triggers_exactly_when_it_should() {
    let params = AsaParams {
        t_heat: 1.0,
        heat_len: 3,
        patience: 4,
        similarity: 0.9,
        reheat_from_best: false,
        sweep: true,
        ..AsaParams::default()
    };
    let mut c = AsaController::new(params);
    let a = vec![0u8; 10];
    assert!(c.freezing());
    assert_eq!(c.temperature(), 0.0);
    // Improving moves never reheat while nothing is remembered.
    for _ in 0..10 {
        assert_eq!(c.after_move(&a, true), None);
    }
    // patience - 1 rejections: still freezing; the patience-th: local minimum.
    for _ in 0..3 {
        assert_eq!(c.after_move(&a, false), None);
    }
    assert_eq!(c.after_move(&a, false), Some(Reheat::LocalMinimum));
    assert!(!c.freezing());
    assert!(c.temperature() > 0.0);
    assert_eq!(c.memory.minima, vec![a.clone()]);
    // During heating, being near a minimum does not retrigger; heating lasts heat_len.
    for _ in 0..3 {
        assert_eq!(c.after_move(&a, false), None);
    }
    assert!(c.freezing());
    // Freezing again: a matrix 80% equal to the minimum does not reheat ...
    let far = vec![0u8, 0, 0, 0, 0, 0, 0, 0, 1, 1];
    assert_eq!(c.after_move(&far, true), None);
    // ... one 90% equal does, immediately.
    let near = vec![0u8, 0, 0, 0, 0, 0, 0, 0, 0, 1];
    assert_eq!(c.after_move(&near, true), Some(Reheat::NearMemory));
    assert_eq!((c.minimum_reheats, c.memory_reheats), (1, 1));
}

#[test]
fn optimisers_are_reproducible_from_a_seed() {
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let goal = first_subgoal(&scene);
    let reference = scene.reference_points();
    for alg in [Algorithm::Accelerated, Algorithm::Plain, Algorithm::Greedy] {
        let opts = LocalOptions {
            algorithm: alg,
            intervals: 4,
            budget: 80,
            restarts: 2,
            ..LocalOptions::default()
        };
        let plan = |opts: &LocalOptions| {
            local::plan_segment(
                alg.planner(),
                &mech,
                &mech.initial_state(),
                &goal,
                &reference,
                opts,
            )
            .unwrap()
        };
        let a = plan(&opts);
        let b = plan(&opts);
        assert_eq!(a.best.best.v, b.best.best.v, "{alg}");
        assert_eq!(a.best.trace, b.best.trace, "{alg}");
        assert_eq!(a.restart_energies, b.restart_energies, "{alg}");
        // Threads do not change the result.
        let c = plan(&LocalOptions {
            threads: 2,
            ..opts.clone()
        });
        assert_eq!(a.best.best.v, c.best.best.v, "{alg} threads");
        assert_eq!(a.restart_energies, c.restart_energies, "{alg} threads");
        assert!(
            a.best.best.energy <= a.best.trace[0].1,
            "{alg} never worse than its start"
        );
    }
}

/// Every interval's contact forces balance the load, also where the dense simplex ends
/// on a basis that does not (the demo's segment in 0.5 s, re-evaluated at four samples
/// per interval: interval 8 had a residual of 0.44 N before the interior point method
/// was asked to decide such cases).
#[test]
fn every_interval_of_a_fast_demo_segment_balances_its_load() {
    use planner::mechanics::forces::{ForceOutcome, equilibrium_residual};
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let (g, _) = global::global_plan(&scene, None).expect("global path");
    let opts = planner::local::LocalOptions {
        segment_duration_s: Some(0.5),
        ..Default::default()
    };
    let start = mech.initial_state();
    let found = planner::local::plan_segment(
        opts.algorithm.planner(),
        &mech,
        &start,
        &g.subgoals[0],
        &scene.reference_points(),
        &opts,
    )
    .expect("valid options");
    let mut problem = planner::local::SegmentProblem::new(
        &mech,
        start,
        &g.subgoals[0],
        scene.reference_points(),
        &opts,
    )
    .expect("valid options");
    let dense = problem.evaluate_resampled(&found.best.best.v, 4);
    for (j, iv) in dense.intervals.iter().enumerate() {
        let r = &iv.result;
        let Ok(ForceOutcome::Optimal(sol)) = &r.forces else {
            panic!("interval {j}: {:?}", r.forces)
        };
        let load = mech.load_wrench(&r.end.object_world, &[0.0; 6]);
        let contacts = mech.force_contacts(&r.end.contacts, &[]).expect("contacts");
        let residual = equilibrium_residual(&contacts, &sol.f_n, &load);
        assert!(residual < 1e-6, "interval {j}: residual {residual} N");
        assert!(iv.cost.admissible(), "interval {j}: {:?}", iv.cost);
    }
}
