//! Criterion benchmarks: one whole-hand control tick (3 finger IK, tension
//! distribution, 12 motor loops), one full executive frame of the application,
//! and one millisecond of plant simulation.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_tendon::app::{AppConfig, TendonApp};
use firmware_tendon::control::{ControlParams, DriveMode, HandController};
use firmware_tendon::hw::{AnalogInput, Clock, FixedIo};
use firmware_tendon::plant::{HandPlant, PlantParams};
use node_shell::{AppContext, Application, Outbox, SyncPoint};
use protocol::messages::{DriveState, NodeState};

struct Counter(u64);
impl Clock for Counter {
    fn now_ns(&mut self) -> u64 {
        self.0 += 1;
        self.0
    }
}

fn setup() -> (HandController, FixedIo, Vec<[Option<[f64; 3]>; 3]>) {
    let q0 = [[0.1, 0.6, 0.7]; 3];
    let mut plant = HandPlant::new(PlantParams::default(), q0).unwrap();
    let mut counts = [0u16; 16];
    plant.read_all(&mut counts);
    let mut io = FixedIo::new(counts);
    let mut ctrl = HandController::new(ControlParams::default()).unwrap();
    ctrl.control(&mut io);
    ctrl.set_mode(DriveMode::Track);
    ctrl.control(&mut io);
    let hand = *ctrl.hand();
    let targets = (0..1000)
        .map(|k| {
            let a = k as f64 * 0.00628;
            core::array::from_fn(|f| {
                let p = hand
                    .tip_palm_m(f, &[0.1 + 0.05 * a.sin(), 0.6 + 0.05 * a.cos(), 0.7])
                    .unwrap();
                Some([p.x, p.y, p.z])
            })
        })
        .collect();
    (ctrl, io, targets)
}

fn benches(c: &mut Criterion) {
    let (mut ctrl, mut io, targets) = setup();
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
