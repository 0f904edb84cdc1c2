//! Criterion benchmarks: one whole-hand control tick (3 finger IK, tension
//! distribution, 12 motor loops), one full executive frame of the application,
//! and one millisecond of plant simulation.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_tendon::app::{AppConfig, TendonApp};
use firmware_tendon::hw::Clock;
use firmware_tendon::plant::{HandPlant, PlantParams};
use node_shell::{AppContext, Application, Outbox, SyncPoint};
use protocol::messages::{DriveState, NodeState};

#[path = "support/tracking.rs"]
mod support;
use support::tracking;

struct Counter(u64);
impl Clock for Counter {
    fn now_ns(&mut self) -> u64 {
        self.0 += 1;
        self.0
    }
}

fn benches(c: &mut Criterion) {
    let (_, mut ctrl, mut io, targets) = tracking();
    let mut k = 0;
    c.bench_function("hand_tick", |b| {
        b.iter(|| {
            ctrl.tick(&mut io, black_box(&targets[k % targets.len()]));
            k += 1;
        })
    });

    let plant = HandPlant::new(PlantParams::default(), [[0.1, 0.6, 0.7]; 3]).unwrap();
    let mut app = TendonApp::new(plant, Counter(0), AppConfig::default()).unwrap();
    app.enable_drives().unwrap();
    let mut now = 0u64;
    c.bench_function("app_frame_with_plant_1ms", |b| {
        b.iter(|| {
            now += 1000;
            let mut outbox = Outbox::default();
            let mut ctx = AppContext {
                plan: None,
                sync: Some(SyncPoint { tick: 0, at_us: 0 }),
                state: NodeState::Operational,
                drive: DriveState::Enabled,
                outbox: &mut outbox,
            };
            app.poll(now, &mut ctx);
            app.io_mut().advance_to_us(now);
        })
    });

    let mut plant = HandPlant::new(PlantParams::default(), [[0.1, 0.6, 0.7]; 3]).unwrap();
    c.bench_function("plant_1ms", |b| b.iter(|| plant.step(black_box(1e-3))));
}

criterion_group!(tick, benches);
criterion_main!(tick);
