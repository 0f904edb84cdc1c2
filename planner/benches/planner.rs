//! Planner benches: one local-planner segment (n = 10, k = 3, accelerated SA, one
//! restart, one thread), the demo scene end to end, and the checks of a finished plan
//! (the joint limits of every board's part, the dense collision check).
//!
//! `cargo bench -p planner --bench planner -- --quick`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use planner::global;
use planner::local::{self, LocalOptions};
use planner::mechanics::interval::Mechanics;
use planner::pipeline::{PlanOptions, plan_scene};
use planner::scene::Scene;

fn segment(c: &mut Criterion) {
    let scene = Scene::demo();
    let mech = Mechanics::new(&scene);
    let (g, _) = global::global_plan(&scene, None).expect("demo scene has a global path");
    let goal = g.subgoals[0];
    let reference = scene.reference_points();
    let start = mech.initial_state();
    let opts = LocalOptions::default();
    assert_eq!((opts.intervals, start.contacts.len()), (10, 3));
    let mut group = c.benchmark_group("planner");
    group.sample_size(20);
    group.bench_function("local_segment_n10_k3", |b| {
        b.iter(|| {
            local::plan_segment(
                opts.algorithm.planner(),
                &mech,
                black_box(&start),
                &goal,
                &reference,
                &opts,
            )
            .expect("valid options")
        })
    });
    group.bench_function("demo_scene_end_to_end", |b| {
        b.iter(|| {
            plan_scene(black_box(&scene), &PlanOptions::default(), &mut |_| {}).expect("demo plans")
        })
    });
    let plan = plan_scene(&scene, &PlanOptions::default(), &mut |_| {})
        .expect("demo plans")
        .plan;
    group.bench_function("demo_plan_joint_limits", |b| {
        b.iter(|| topology::limits::check_plan(black_box(&plan)).expect("within limits"))
    });
    let sweep = planner::sweep::Sweep::new(&scene);
    group.bench_function("demo_plan_sweep", |b| {
        b.iter(|| sweep.check(black_box(&plan)).expect("no collision"))
    });
    group.finish();
}

criterion_group!(benches, segment);
criterion_main!(benches);
