//! Cost of the control updates (criterion): one 4-axis cascade loop sample, one
//! adaptive (RLS + redesign) update, one 6-joint computed-torque step, one hybrid
//! position/force step.

use criterion::{Criterion, criterion_group, criterion_main};
#[path = "support/fixtures.rs"]
mod fixtures;

use fixtures::{AdaptiveFixture, CascadeFixture, CtcFixture, HybridFixture};
use std::hint::black_box;

fn control(c: &mut Criterion) {
    let mut cascade = CascadeFixture::new();
    c.bench_function("cascade_4_axes", |b| b.iter(|| black_box(cascade.update())));
    let mut adaptive = AdaptiveFixture::new();
    c.bench_function("adaptive_update", |b| {
        b.iter(|| black_box(adaptive.update()))
    });
    let mut ctc = CtcFixture::new();
    c.bench_function("computed_torque_6_joints", |b| {
        b.iter(|| black_box(ctc.update()))
    });
    let mut hybrid = HybridFixture::new();
    c.bench_function("hybrid_force_6_joints", |b| {
        b.iter(|| black_box(hybrid.update()))
    });
}

criterion_group!(benches, control);
criterion_main!(benches);
