//! Mechanics benches: contact kinematics step, force solves (simplex, clarabel LP,
//! clarabel SOCP), full-hand collision check, one interval evaluation.
//!
//! `cargo bench -p planner --bench mechanics -- --quick`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

#[path = "../tests/support/microlp.rs"]
mod microlp;
use planner::geometry::{Shape, Vec3};
use planner::mechanics::collision::{CollisionModel, HandConfig};
use planner::mechanics::contact::{ContactKinematics, RelativeMotion};
use planner::mechanics::forces::{ForceContact, Friction, Solver, gravity_wrench, solve};
use planner::mechanics::interval::{IntervalOptions, Mechanics};
use planner::scene::Scene;

fn kinematics(c: &mut Criterion) {
    let ell = ContactKinematics::new(
        Shape::Ellipsoid {
            semi_axes_m: [0.05, 0.035, 0.025],
        },
        0.008,
    );
    let s0 = ell.initial_state(&ell.object.project(&Vec3::new(0.3, 0.5, 0.2)).0);
    let m = RelativeMotion::Twist {
        v: [0.004, 0.003],
        w: [0.3, 0.2, -0.4],
    };
    // One RK4 step (integrate with steps = 1).
    c.bench_function("contact_rk4_step_ellipsoid", |b| {
        b.iter(|| ell.integrate(black_box(&s0), m, 0.01, 1))
    });
    let bx = ContactKinematics::new(
        Shape::RoundedBox {
            half_extents_m: [0.03, 0.02, 0.02],
            edge_radius_m: 0.005,
        },
        0.008,
    );
    let s1 = bx.initial_state(&Vec3::new(0.0, 0.0, 0.02));
    c.bench_function("contact_rk4_step_rounded_box", |b| {
        b.iter(|| bx.integrate(black_box(&s1), RelativeMotion::RollX(0.5), 0.01, 1))
    });
}

fn grasp() -> (Vec<ForceContact>, [f64; 6]) {
    let beta: f64 = 0.3;
    let c = (0..3)
        .map(|i| {
            let th = 2.0 * std::f64::consts::PI / 3.0 * i as f64;
            let p = Vec3::new(beta.cos() * th.cos(), beta.cos() * th.sin(), -beta.sin()) * 0.03;
            ForceContact::new(p, -p, None, 0.5).unwrap()
        })
        .collect();
    (
        c,
        gravity_wrench(0.1, &Vec3::zeros(), &Vec3::new(0.0, 0.0, -9.81)),
    )
}

fn forces(c: &mut Criterion) {
    let (k, w) = grasp();
    c.bench_function("force_simplex_pyramid4", |b| {
        b.iter(|| solve(black_box(&k), &w, Friction::Pyramid4, Solver::Simplex).unwrap())
    });
    c.bench_function("force_simplex_inscribed8", |b| {
        b.iter(|| solve(black_box(&k), &w, Friction::Inscribed(8), Solver::Simplex).unwrap())
    });
    c.bench_function("force_microlp_pyramid4", |b| {
        b.iter(|| microlp::solve(black_box(&k), &w, Friction::Pyramid4).unwrap())
    });
    c.bench_function("force_clarabel_lp_pyramid4", |b| {
        b.iter(|| solve(black_box(&k), &w, Friction::Pyramid4, Solver::Clarabel).unwrap())
    });
    c.bench_function("force_clarabel_socp_cone", |b| {
        b.iter(|| solve(black_box(&k), &w, Friction::Cone, Solver::Clarabel).unwrap())
    });
}

fn collisions(c: &mut Criterion) {
    let s = Scene::demo();
    let m = CollisionModel::new(&s);
    let mut q = [None; 3];
    for (ct, qf) in s.contacts.iter().zip(&s.finger_q_rad) {
        q[ct.finger] = Some(*qf);
    }
    let cfg = HandConfig {
        palm_world: s.palm_world,
        finger_q_rad: q,
        arm_q_rad: None,
    };
    c.bench_function("collision_full_hand", |b| {
        b.iter(|| m.check(&s, black_box(&s.object.pose_world), &cfg))
    });
    let with_arm = HandConfig {
        arm_q_rad: Some(s.arm_q_rad),
        ..cfg
    };
    c.bench_function("collision_full_hand_and_arm", |b| {
        b.iter(|| m.check(&s, black_box(&s.object.pose_world), &with_arm))
    });
    let mech = Mechanics::new(&s);
    let g = mech.initial_state();
    let mut goal = s.object.pose_world;
    goal.rot = planner::geometry::pose::rpy_rot(&[0.0, 0.0, 10.0]);
    let motions = [
        RelativeMotion::SlideX(0.005),
        RelativeMotion::RollY(0.2),
        RelativeMotion::None,
    ];
    let opts = IntervalOptions::default();
    c.bench_function("interval_demo_20rk4_4samples", |b| {
        b.iter(|| mech.evaluate_interval(black_box(&g), &motions, &goal, &opts))
    });
}

criterion_group!(benches, kinematics, forces, collisions);
criterion_main!(benches);
