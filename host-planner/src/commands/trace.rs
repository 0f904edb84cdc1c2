//! `host-planner decode` (a `candump -L` log) and `host-planner monitor` (live): bus
//! traffic as readable protocol messages.

use std::io;
use std::path::PathBuf;
use std::process::ExitCode;

use host_ops::trace;

use crate::error::CliError;

/// `host-planner decode`.
#[derive(clap::Args, Debug)]
pub struct DecodeArgs {
    /// The log file.
    log: PathBuf,
}

/// Decode the log to stdout; the counts on stderr.
pub fn decode(args: DecodeArgs) -> Result<ExitCode, CliError> {
    let file = std::fs::File::open(&args.log).map_err(|source| CliError::Open {
        path: args.log.clone(),
        source,
    })?;
    let (frames, bad) =
        trace::decode_log(io::BufReader::new(file), io::stdout().lock()).map_err(|source| {
            CliError::Read {
                path: args.log.clone(),
                source,
            }
        })?;
    eprintln!("{frames} frames decoded, {bad} lines skipped");
    Ok(ExitCode::SUCCESS)
}

/// `host-planner monitor`.
#[derive(clap::Args, Debug)]
pub struct MonitorArgs {
    /// SocketCAN interface, e.g. can0 or vcan0.
    #[arg(long)]
    iface: String,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<usize>,
    /// Fail when no frame arrives for this many seconds (default: wait forever).
    #[arg(long)]
    silence_s: Option<f64>,
}

/// Decode live traffic to stdout.
pub fn monitor(args: MonitorArgs) -> Result<ExitCode, CliError> {
    let silence = match args.silence_s.map(std::time::Duration::try_from_secs_f64) {
        None => None,
        Some(Ok(d)) if !d.is_zero() => Some(d),
        Some(_) => {
            return Err(CliError::Option(
                "--silence-s must be a positive number of seconds".into(),
            ));
        }
    };
    trace::monitor(&args.iface, args.frames, silence, io::stdout().lock())?;
    Ok(ExitCode::SUCCESS)
}
