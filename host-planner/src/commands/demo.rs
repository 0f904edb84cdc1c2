//! `host-planner demo`: the end-to-end demo ([`crate::demo`]) with a progress bar.

use std::process::ExitCode;

use crate::demo::{self, DemoOptions};
use crate::error::CliError;
use crate::progress;

/// `host-planner demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Seed of the bus fault generator.
    #[arg(long, default_value_t = DemoOptions::default().seed)]
    seed: u64,
    /// Probability per frame copy of each fault kind (drop, duplicate, reorder, bit flip).
    #[arg(long, default_value_t = DemoOptions::default().fault_rate)]
    fault_rate: f64,
    /// Upload chunk size in bytes (1..=2048).
    #[arg(long, default_value_t = DemoOptions::default().chunk_len)]
    chunk: usize,
    /// Flow control window of the boards, frames (0 = unlimited).
    #[arg(long, default_value_t = DemoOptions::default().window)]
    window: u8,
    /// Upload a synthetic plan of this many steps (2..=10000) instead of planning the
    /// scene (500 steps make about 64 KiB).
    #[arg(long, value_parser = clap::value_parser!(u64).range(2..=10_000))]
    synthetic: Option<u64>,
}

/// Run the demo and print its report.
pub fn run(args: DemoArgs) -> Result<ExitCode, CliError> {
    let options = DemoOptions {
        seed: args.seed,
        fault_rate: args.fault_rate,
        chunk_len: args.chunk,
        window: args.window,
        synthetic_steps: args.synthetic.map(|n| n as usize),
    };
    let bar = progress::bytes_bar();
    let result = demo::run(options, |name, done, total| {
        progress::show(&bar, name, done, total)
    });
    progress::finish(bar);
    println!("{}", result?);
    Ok(ExitCode::SUCCESS)
}
