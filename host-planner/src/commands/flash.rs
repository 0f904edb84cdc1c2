//! `host-planner flash`: a firmware update of one board over CAN, or of a simulated
//! bootloader board on a temporary file-backed flash.

use std::path::PathBuf;
use std::process::ExitCode;

use host_ops::flash::{self, FlashJob, FlashReport};
use host_ops::sealer::Sealer;
use protocol::NodeId;

use crate::commands::upload::SigningArgs;
use crate::error::CliError;
use crate::progress;

/// The longest `--health-window-ms` and `--boot-timeout-ms`: ten minutes.
const MAX_WAIT_MS: u64 = 600_000;

/// `host-planner flash`.
#[derive(clap::Args, Debug)]
pub struct FlashArgs {
    /// SocketCAN interface; without it, a simulated bootloader board on the
    /// in-process bus with a file-backed flash in a temporary directory.
    #[arg(long)]
    iface: Option<String>,
    /// The board's node id (decimal or 0x hex).
    #[arg(long, value_parser = parse_node)]
    node: NodeId,
    /// How uploads are signed.
    #[command(flatten)]
    signing: SigningArgs,
    /// IMAGE is a raw binary: put an image info with this version (X.Y.Z) in front.
    #[arg(long)]
    wrap: Option<String>,
    /// How long to watch for a rollback after the new image booted, ms (at most ten
    /// minutes).
    #[arg(long, default_value_t = 3000, value_parser = clap::value_parser!(u64).range(0..=MAX_WAIT_MS))]
    health_window_ms: u64,
    /// How long to wait for the board's `Boot` message after `Activate`, ms (at most ten
    /// minutes).
    #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..=MAX_WAIT_MS))]
    boot_timeout_ms: u64,
    /// The firmware image (starting with its VFW1 image info, unless --wrap).
    image: PathBuf,
}

fn parse_node(text: &str) -> Result<NodeId, String> {
    let value = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => text.parse::<u8>(),
    }
    .map_err(|e| format!("{text}: {e}"))?;
    NodeId::new(value)
        .filter(|n| !n.is_broadcast())
        .ok_or_else(|| format!("{text}: node ids are 1..=127"))
}

/// Update the board and print what it booted.
pub fn run(args: FlashArgs) -> Result<ExitCode, CliError> {
    let r = update(args)?;
    println!(
        "board {:#04x}: {} bytes sealed with counter {}, booted version {}.{}.{} and stayed up through the health window, {} retries, {:.2} s",
        r.node, r.bytes, r.counter, r.version[0], r.version[1], r.version[2], r.retries, r.seconds
    );
    Ok(ExitCode::SUCCESS)
}

fn update(args: FlashArgs) -> Result<FlashReport, CliError> {
    let wrap = match &args.wrap {
        Some(text) => Some(
            flash::parse_version(text)
                .ok_or_else(|| CliError::Option(format!("--wrap {text}: expected X.Y.Z")))?,
        ),
        None => None,
    };
    let image = flash::read_image(&args.image, wrap)?;
    let mut sealer = args.signing.sealer("flash", args.iface.as_deref())?;
    let node = args.node;
    let bar = progress::bytes_bar();
    let progress = |done: usize, total: usize| {
        progress::show(&bar, format!("board {:#04x}", node.raw()), done, total)
    };
    let job = FlashJob {
        node,
        image: &image,
        health_window_us: args.health_window_ms * 1000,
        boot_timeout_us: args.boot_timeout_ms * 1000,
    };
    let result = match &args.iface {
        Some(iface) => {
            flash::flash_socketcan(iface, job, &mut sealer, progress).map_err(CliError::from)
        }
        None => flash_simulated(job, &mut sealer, progress),
    };
    progress::finish(bar);
    result
}

/// `job` on a simulated board whose flash file lives in a temporary directory.
fn flash_simulated(
    job: FlashJob<'_>,
    sealer: &mut Sealer,
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, CliError> {
    let dir = std::env::temp_dir().join(format!("host-planner-flash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Setup {
        path: dir.clone(),
        source,
    })?;
    let v = flash::SIM_FACTORY_VERSION;
    eprintln!(
        "host-planner flash: simulated board {:#04x} (factory image {}.{}.{}), flash file in {}",
        job.node.raw(),
        v[0],
        v[1],
        v[2],
        dir.display()
    );
    let r = flash::SimBench::new(job.node, &dir, job.image.len().max(4096)).and_then(|mut b| {
        b.health_window_us = job.health_window_us;
        b.flash(job.image, sealer, progress)
    });
    let _ = std::fs::remove_dir_all(&dir);
    Ok(r?)
}
