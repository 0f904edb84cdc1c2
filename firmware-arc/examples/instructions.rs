//! Runs N control updates of one kind, for instruction counting with callgrind:
//!
//! ```text
//! cargo build -p firmware-arc --release --example instructions
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     target/release/examples/instructions cascade 10000
//! ```
//!
//! Run it with N and 2N and divide the difference of the totals by N (removes the
//! start-up cost). Kinds: `cascade` (4 axes), `adaptive`, `ctc`, `hybrid` (6 joints);
//! `board` (N = milliseconds of the whole board application on the simulated arm,
//! plant included; `board N M B` with the plant's mass matrix every M and its bias
//! torques every B steps: the QEMU image's `plant::EMULATION_*_UPDATE_EVERY` are 20
//! and 4); `board-force` the same pressing 20 N on a wall under force control
//! (`board-force N M B`); `sizes` prints the memory footprint of the board
//! application and the plant.

#[path = "../benches/support/fixtures.rs"]
mod fixtures;

use fixtures::{AdaptiveFixture, CascadeFixture, CtcFixture, HybridFixture};
use std::hint::black_box;

fn main() {
    let mut args = std::env::args().skip(1);
    let kind = args.next().unwrap_or_else(|| "cascade".into());
    let n: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(10_000);
    let mut acc = 0.0;
    match kind.as_str() {
        "cascade" => {
            let mut f = CascadeFixture::new();
            for _ in 0..n {
                acc += black_box(f.update());
            }
        }
        "adaptive" => {
            let mut f = AdaptiveFixture::new();
            for _ in 0..n {
                acc += black_box(f.update());
            }
        }
        "ctc" => {
            let mut f = CtcFixture::new();
            for _ in 0..n {
                acc += black_box(f.update());
            }
        }
        "hybrid" => {
            let mut f = HybridFixture::new();
            for _ in 0..n {
                acc += black_box(f.update());
            }
        }
        "board" | "board-force" => {
            // The board application on the simulated arm (board 1), drives enabled,
            // holding (or pressing on a wall under force control); polled every 50 us
            // for n ms of simulated time.
            use firmware_arc::{ArcApp, ArcConfig, SimBoard, axis::HomingMethod};
            use node_shell::{AppContext, Application, Outbox};
            use protocol::messages::{DriveState, NodeState};
            let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
            config.homing = HomingMethod::Potentiometer;
            let mut hw = SimBoard::new(
                topology::ARC_1_JOINTS,
                firmware_arc::drive::PUMA_NOMINAL_Q_RAD,
            );
            if let Some(m) = args.next().and_then(|s| s.parse().ok()) {
                hw.plant.mass_update_every = m;
            }
            if let Some(b) = args.next().and_then(|s| s.parse().ok()) {
                hw.plant.bias_update_every = b;
            }
            let force = kind == "board-force";
            if force {
                let z = hw.plant.arm.fk(&hw.plant.q_rad).pos_m[2];
                hw.plant.wall = Some(firmware_arc::plant::Wall {
                    normal_base: [0.0, 0.0, 1.0],
                    point_base_m: [0.0, 0.0, z - 0.001],
                    stiffness_n_per_m: 50_000.0,
                    damping_ns_per_m: 50.0,
                });
            }
            let mut app = ArcApp::new(hw, config);
            let _ = app.enable_drives();
            let mut outbox = Outbox::default();
            for k in 1..=n * 20 {
                if force && k == 200 {
                    // Homed and enabled after 10 ms: press 20 N down.
                    use protocol::messages::{ParamId, ParamValue};
                    let state = NodeState::Operational;
                    let write = |app: &mut ArcApp<SimBoard>, id, v| {
                        app.write_param(id, v, state).expect("a force parameter")
                    };
                    write(
                        &mut app,
                        ParamId::ForceReferenceN(2),
                        ParamValue::F32(-20.0),
                    );
                    write(&mut app, ParamId::ForceAxes, ParamValue::U32(0b100));
                }
                let mut ctx = AppContext {
                    plan: None,
                    sync: None,
                    state: NodeState::Operational,
                    drive: DriveState::Enabled,
                    outbox: &mut outbox,
                };
                app.poll(k * 50, &mut ctx);
                outbox = Outbox::default();
            }
            acc += app.hw().plant.q_rad[1];
        }
        "sizes" => {
            use firmware_arc::{ArcApp, SimBoard, axis::Axis, plant::PumaPlant};
            println!(
                "size_of: ArcApp<SimBoard> {} B, SimBoard {} B, PumaPlant {} B, Axis {} B",
                core::mem::size_of::<ArcApp<SimBoard>>(),
                core::mem::size_of::<SimBoard>(),
                core::mem::size_of::<PumaPlant>(),
                core::mem::size_of::<Axis>()
            );
        }
        other => {
            eprintln!(
                "unknown kind {other}: cascade | adaptive | ctc | hybrid | board | board-force | sizes"
            );
            std::process::exit(2);
        }
    }
    println!("{kind} x {n}: {acc:e}");
}
