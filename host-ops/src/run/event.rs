//! What a run tells a live display: its phases and progress ([`RunEvent`]).

use protocol::messages::UploadTrust;

use super::fault::RunFault;

/// The phases of a run, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Every board must be heard on the bus before anything is sent.
    Discovery,
    /// Each board is uploaded its part and verified.
    Upload,
    /// Latched faults are cleared (only when the operator asked for it).
    ClearingFaults,
    /// Operational with drives enabled.
    BringUp,
    /// Waiting for `ReadyForMotion` (the ARC boards home their axes).
    Homing,
    /// `StartAtTick` on one common tick, each board's `Armed` confirmed.
    Arming,
    /// The plan runs, monitored.
    Executing,
}

impl Phase {
    /// The phase's name in progress displays.
    pub const fn name(self) -> &'static str {
        match self {
            Phase::Discovery => "discovery",
            Phase::Upload => "upload",
            Phase::ClearingFaults => "clearing faults",
            Phase::BringUp => "bring-up",
            Phase::Homing => "homing",
            Phase::Arming => "arming",
            Phase::Executing => "executing",
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Progress of a run, for a live display.
#[derive(Clone, Debug, PartialEq)]
pub enum RunEvent {
    /// Who can upload to a board, from its heartbeat at discovery
    /// ([`UploadTrust::Development`]: anyone, the public development key).
    Trust {
        /// Board node id.
        node: u8,
        /// What its keys mean.
        trust: UploadTrust,
    },
    /// The plan was uploaded to and verified by a board.
    Uploaded {
        /// Board node id.
        node: u8,
        /// Bytes.
        bytes: usize,
    },
    /// Upload progress of a board.
    UploadProgress {
        /// Board node id.
        node: u8,
        /// Acknowledged bytes.
        done: usize,
        /// All bytes.
        total: usize,
    },
    /// A phase began.
    Phase(Phase),
    /// The boards start at host time `at_us` (plan time 0).
    Started {
        /// Host time of the start tick, us.
        at_us: u64,
    },
    /// Plan time reached, s.
    Progress {
        /// Plan time, s.
        t_s: f64,
        /// Plan duration, s.
        duration_s: f64,
    },
    /// The first fault.
    Fault(RunFault),
}
