//! [`CliError`]: every way a command can fail, with the exit status it leaves with.
//! `main` prints it after the command's name and exits; no command exits itself.

use std::path::PathBuf;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A bad option value that clap cannot check (ranges, combinations).
    #[error("{0}")]
    Option(String),
    /// The scene file could not be read or is not a valid scene.
    #[error(transparent)]
    Scene(#[from] planner::SceneError),
    /// Planning the scene failed.
    #[error("{}: {source}", path.display())]
    Planning {
        /// The scene file.
        path: PathBuf,
        /// Why.
        source: planner::PlanError,
    },
    /// An output file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The plan report failed.
    #[error(transparent)]
    Report(#[from] planner::ReportError),
    /// A report could not be encoded as JSON.
    #[error("cannot encode the report: {0}")]
    Encode(#[from] serde_json::Error),
    /// The bench did not plan every scene for every seed.
    #[error("not every scene was planned for every seed")]
    BenchIncomplete,
    /// The demo failed.
    #[error(transparent)]
    Demo(#[from] crate::demo::DemoError),
    /// Reading the plan or key, splitting or uploading failed.
    #[error(transparent)]
    Upload(#[from] host_ops::upload::UploadError),
    /// The record of sealed counters could not be read.
    #[error(transparent)]
    Counters(#[from] host_ops::sealer::CounterError),
    /// A run could not start or go on.
    #[error(transparent)]
    Run(#[from] host_ops::run::RunError),
    /// The plan cannot be resumed from that time.
    #[error("--from {at_s}: {source}")]
    Resume {
        /// The resume time, s.
        at_s: f64,
        /// Why.
        source: host_ops::run::RunError,
    },
    /// The run report could not be written.
    #[error("writing the report to {} failed: {source}", dir.display())]
    RunReport {
        /// The report directory.
        dir: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The firmware update failed.
    #[error(transparent)]
    Flash(#[from] host_ops::flash::FlashError),
    /// A directory or file for the command could not be set up.
    #[error("{}: {source}", path.display())]
    Setup {
        /// The path.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// An input file could not be opened.
    #[error("cannot open {}: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Reading an input file failed midway.
    #[error("reading {} failed: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Monitoring the bus failed.
    #[error(transparent)]
    Monitor(#[from] host_ops::trace::MonitorError),
    /// The JSON-lines streams of `forces` failed.
    #[error(transparent)]
    Stream(std::io::Error),
    /// The JSON-lines streams or the models of `kin` failed.
    #[error(transparent)]
    Kin(std::io::Error),
}

impl CliError {
    /// The process exit status for this error.
    pub fn status(&self) -> u8 {
        match self {
            CliError::Kin(_) => 2,
            _ => 1,
        }
    }
}
