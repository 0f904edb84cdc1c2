//! What prevents a run ([`RunError`]); faults during a run are in its report.

use protocol::messages::Faults;

use super::fault::fault_list;
use crate::upload::UploadError;

/// Errors that prevent a run (faults during the run are in the report instead).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The upload failed; nothing was started.
    #[error("upload failed, nothing started: {0}")]
    Upload(#[from] UploadError),
    /// The simulated system could not be built.
    #[error(transparent)]
    Sim(#[from] system_sim::SimError),
    /// The bus refused a frame.
    #[error("sending on the bus failed: {0}")]
    Link(#[from] host_link::LinkError),
    /// Boards that were not heard on the bus; nothing was sent to any board.
    #[error("boards not on the bus (no heartbeat): {}", .0.iter().map(|n| format!("{n:#04x}")).collect::<Vec<_>>().join(", "))]
    Missing(Vec<u8>),
    /// Boards reporting latched faults while the run was not told to clear them;
    /// nothing was sent to any board.
    #[error("boards with latched faults (clear them with --clear-faults once their cause is gone): {}", .0.iter().map(LatchedBoard::to_string).collect::<Vec<_>>().join(", "))]
    LatchedFaults(Vec<LatchedBoard>),
    /// Bad option.
    #[error("invalid run option: {0}")]
    Option(String),
}

/// A board that reported latched faults before a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatchedBoard {
    /// Board node id.
    pub node: u8,
    /// Its latched faults.
    pub faults: Faults,
}

impl std::fmt::Display for LatchedBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#04x} [{}]", self.node, fault_list(self.faults))
    }
}
