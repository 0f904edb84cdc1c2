//! `host-planner upload`: a plan file's parts to the boards, one progress bar each.

use std::path::PathBuf;
use std::process::ExitCode;

use host_ops::sealer::{CounterRecord, Sealer};
use host_ops::upload::{self, Part};
use indicatif::{MultiProgress, ProgressBar};
use protocol::NodeId;
use protocol::auth::SigningKey;

use crate::error::CliError;
use crate::progress;

/// `host-planner upload`.
#[derive(clap::Args, Debug)]
pub struct UploadArgs {
    /// SocketCAN interface; without it, simulated boards on the in-process bus.
    #[arg(long)]
    iface: Option<String>,
    /// How uploads are signed.
    #[command(flatten)]
    signing: SigningArgs,
    /// The plan (postcard form, as written by `plan`).
    plan: PathBuf,
}

/// The signing options of `upload`, `run` and `flash`.
#[derive(clap::Args, Debug)]
pub struct SigningArgs {
    /// Signing key file: the 32-byte Ed25519 seed as 64 hex digits. Required with
    /// --iface unless --dev-key; the simulated boards take the development key.
    #[arg(long, conflicts_with = "dev_key")]
    key: Option<PathBuf>,
    /// Sign with the public development key (never for production), for boards that
    /// trust it (the QEMU images, development builds).
    #[arg(long)]
    dev_key: bool,
    /// The record of the counters this host sealed, per key, board and target (JSON,
    /// written before each upload). With --iface; default
    /// $XDG_STATE_HOME/host-planner/counters.json, else
    /// $HOME/.local/state/host-planner/counters.json.
    #[arg(long, value_name = "FILE")]
    counters: Option<PathBuf>,
}

impl SigningArgs {
    /// What `command` seals with: the key ([`SigningArgs::signing_key`]) and, for real
    /// boards (`iface`), the counter record in `--counters` or its default place; the
    /// simulated boards start afresh every time, so their counters are kept in memory.
    pub fn sealer(&self, command: &str, iface: Option<&str>) -> Result<Sealer, CliError> {
        let key = self.signing_key(command, iface)?;
        let record = match (iface, &self.counters) {
            (_, Some(path)) => CounterRecord::open(path)?,
            (Some(_), None) => CounterRecord::open(&default_counter_record()?)?,
            (None, None) => CounterRecord::in_memory(),
        };
        Ok(Sealer::with_record(key, record))
    }

    /// The key `command` signs with: `--key`'s, or the public development key when
    /// asked for (`--dev-key`) or when the boards are the simulated ones (no `iface`),
    /// saying so on one line of stderr. Real boards (`iface`) are never signed for
    /// with the development key unless asked.
    fn signing_key(&self, command: &str, iface: Option<&str>) -> Result<SigningKey, CliError> {
        if let Some(path) = &self.key {
            return Ok(upload::load_signing_key(path)?);
        }
        match (self.dev_key, iface) {
            (false, Some(iface)) => Err(CliError::Option(format!(
                "no signing key for the boards on {iface}: pass --key FILE, or --dev-key for boards that trust the public development key"
            ))),
            (true, _) => {
                eprintln!(
                    "host-planner {command}: signing with the development key (public, never for production)"
                );
                Ok(upload::dev_signing_key())
            }
            (false, None) => {
                eprintln!(
                    "host-planner {command}: the simulated boards trust the development key; signing with it"
                );
                Ok(upload::dev_signing_key())
            }
        }
    }
}

/// Where the counter record lives without `--counters`: `$XDG_STATE_HOME` or
/// `$HOME/.local/state`, under `host-planner/counters.json`.
fn default_counter_record() -> Result<PathBuf, CliError> {
    let var = |name| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("XDG_STATE_HOME")
        .or_else(|| var("HOME").map(|h| h.join(".local").join("state")))
        .map(|dir| dir.join("host-planner").join("counters.json"))
        .ok_or_else(|| {
            CliError::Option(
                "neither XDG_STATE_HOME nor HOME is set: pass --counters FILE for the record of sealed counters".into(),
            )
        })
}

/// Split, upload and verify; one line per board.
pub fn run(args: UploadArgs) -> Result<ExitCode, CliError> {
    let (plan, _) = upload::read_plan(&args.plan)?;
    let parts = upload::split_plan(&plan)?;
    let mut sealer = args.signing.sealer("upload", args.iface.as_deref())?;
    let bars = board_bars(&parts);
    let progress = |node: NodeId, done: usize, total: usize| {
        if let Some((_, bars)) = &bars
            && let Some((_, bar)) = bars.iter().find(|(n, _)| *n == node)
        {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    };
    let result = match &args.iface {
        Some(iface) => upload::upload_socketcan(iface, &parts, &mut sealer, progress),
        None => upload::upload_in_process(&parts, &mut sealer, progress),
    };
    if let Some((multi, bars)) = &bars {
        for (_, bar) in bars {
            bar.finish();
        }
        let _ = multi.clear();
    }
    for r in result? {
        let name = topology::board_raw(r.node).map_or("board", |b| b.name);
        println!(
            "{name} ({:#04x}): its part, {} bytes sealed with counter {}, verified (CRC and length read back), {} retries, {:.2} s",
            r.node, r.bytes, r.counter, r.retries, r.seconds
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// One byte bar per board (its part, sealed), on a terminal.
fn board_bars(parts: &[Part]) -> Option<(MultiProgress, Vec<(NodeId, ProgressBar)>)> {
    progress::bytes_bar().map(|_| {
        let multi = MultiProgress::new();
        let bars = parts
            .iter()
            .map(|Part { node, bytes }| {
                let name = topology::board(*node).map_or("board", |b| b.name);
                // Drawn only once it is in `multi`, with its name and length.
                let bar = ProgressBar::hidden()
                    .with_style(progress::bytes_style())
                    .with_message(format!("{name} ({:#04x})", node.raw()));
                bar.set_length((bytes.len() + protocol::auth::TRAILER_LEN) as u64);
                (*node, multi.add(bar))
            })
            .collect();
        (multi, bars)
    })
}
