//! Criterion benches: ns per call of the main model functions.

use criterion::{Criterion, criterion_group, criterion_main};
use robot_model::hand::{Hand, HandParams};
use robot_model::pose::Vec3;
use robot_model::puma560::{DriveTerms, Puma560};
use std::hint::black_box;

fn puma(c: &mut Criterion) {
    let a = Puma560::standard();
    let q = [0.3, 0.4, -0.9, 0.5, 0.7, -0.4];
    let qd = [0.5, -0.3, 0.2, 1.0, -0.8, 0.6];
    let qdd = [1.0, 0.5, -0.5, 2.0, 1.0, -1.0];
    let t = a.fk(&q);
    c.bench_function("puma_fk", |b| b.iter(|| a.fk(black_box(&q))));
    c.bench_function("puma_jacobian", |b| b.iter(|| a.jacobian(black_box(&q))));
    c.bench_function("puma_ik_all", |b| b.iter(|| a.ik(black_box(&t), 0.0)));
    c.bench_function("puma_rne", |b| {
        b.iter(|| a.inverse_dynamics(black_box(&q), &qd, &qdd, DriveTerms::RIGID))
    });
    c.bench_function("puma_rne_drive", |b| {
        b.iter(|| a.inverse_dynamics(black_box(&q), &qd, &qdd, DriveTerms::FULL))
    });
    c.bench_function("puma_mass_matrix", |b| {
        b.iter(|| a.mass_matrix(black_box(&q), false))
    });
    let tau = a.inverse_dynamics(&q, &qd, &qdd, DriveTerms::RIGID);
    c.bench_function("puma_forward_dynamics", |b| {
        b.iter(|| a.forward_dynamics(black_box(&q), &qd, &tau, DriveTerms::RIGID))
    });
}

fn hand(c: &mut Criterion) {
    let h = Hand::new(HandParams::default()).unwrap();
    let f = h.finger(0).unwrap();
    let q = [0.2, 0.6, 0.8];
    let p: Vec3 = f.fk(&q).tip_m;
    c.bench_function("finger_fk", |b| b.iter(|| f.fk(black_box(&q))));
    c.bench_function("finger_ik", |b| b.iter(|| f.ik(black_box(&p))));
    let t = h.tendons();
    let tau = [0.02, -0.03, 0.01];
    c.bench_function("tension_distribution", |b| {
        b.iter(|| t.tensions(black_box(&tau)))
    });
    c.bench_function("motor_to_joint", |b| {
        let m = t.motor_angles_rad(&q);
        b.iter(|| t.joints_from_motor_angles(black_box(&m)))
    });
}

criterion_group!(benches, puma, hand);
criterion_main!(benches);
