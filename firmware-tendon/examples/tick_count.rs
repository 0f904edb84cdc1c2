//! Runs N whole-hand control ticks against the simulated plant (3 finger IK + tension distribution + 12 motor
//! loops) for instruction counting:
//!
//! ```text
//! cargo build --release -p firmware-tendon --example tick_count
//! valgrind --tool=callgrind --toggle-collect='*HandController*tick*' \
//!     /work/target-tendon/release/examples/tick_count 10000
//! ```
//! Instructions per tick = the collected `Ir` total / N.

use firmware_tendon::control::HandController;
use firmware_tendon::hw::AnalogInput;
use firmware_tendon::plant::HandPlant;

#[path = "../benches/support/tracking.rs"]
mod support;
use support::tracking;

/// A clock type for the size report.
struct Ns;
impl firmware_tendon::hw::Clock for Ns {
    fn now_ns(&mut self) -> u64 {
        0
    }
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let (mut plant, mut ctrl, mut io, targets) = tracking();
    // The plant runs outside the counted function: its pot readings are handed to
    // the controller through FixedIo, the DAC words go back to it.
    for k in 0..n {
        plant.read_all(&mut io.counts);
        ctrl.tick(&mut io, &targets[k % targets.len()]);
        firmware_tendon::hw::AnalogOutput::write_all(&mut plant, &io.dac);
        plant.step(1e-3);
    }
    println!(
        "sizes: HandController {} B, HandPlant {} B, TendonApp<HandPlant, _> {} B",
        core::mem::size_of::<HandController>(),
        core::mem::size_of::<HandPlant>(),
        core::mem::size_of::<firmware_tendon::TendonApp<HandPlant, Ns>>(),
    );
    println!(
        "{n} ticks, last DAC {:?}, ik rejects {}",
        io.dac,
        ctrl.stats().ik_rejects
    );
}
