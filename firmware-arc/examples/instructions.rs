//! Runs N control updates of one kind, for instruction counting with callgrind:
//!
//! ```text
//! cargo build -p firmware-arc --release --example instructions
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     target/release/examples/instructions cascade 10000
//! ```
//!
//! Run it with N and 2N and divide the difference of the totals by N (removes the
//! start-up cost). Kinds: `cascade` (4 axes), `adaptive`, `ctc` (6 joints); `sizes`
//! prints the memory footprint of the board application and the plant.

use firmware_arc::bench_support::{AdaptiveFixture, CascadeFixture, CtcFixture};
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
            eprintln!("unknown kind {other}: cascade | adaptive | ctc | sizes");
            std::process::exit(2);
        }
    }
    println!("{kind} x {n}: {acc:e}");
}
