//! The knobs of a run, all in board time.

/// Deadline for every remaining board to report a safe drive state after the host's
/// emergency stop, board time: the stop frame is handled in the board's next poll and
/// announced in an immediate heartbeat; 100 ms leave room for a lost frame (the stop
/// is sent three times, 20 ms apart) and bus latency.
pub const SAFE_DEADLINE_US: u64 = 100_000;

/// Knobs of a run (board time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Sync tick period, us (the boards' `SyncPeriodUs`).
    pub sync_period_us: u32,
    /// Ticks between arming and the start tick.
    pub start_lead_ticks: u32,
    /// A board silent this long is lost, us (heartbeats come every 100 ms).
    pub heartbeat_timeout_us: u64,
    /// Longest wait for a board to become ready for motion (homing), us.
    pub ready_timeout_us: u64,
    /// Deadline for the remaining boards to go safe after a stop, us.
    pub safe_deadline_us: u64,
    /// Board clocks run this many times slower than the host's (1: real time).
    pub time_scale: u64,
    /// Operator stop at this plan time, s (an e-stop test).
    pub operator_stop_at_s: Option<f64>,
    /// Time allowed beyond the plan's duration for every board to report done, us.
    pub finish_margin_us: u64,
    /// Longest wait for every board to be heard on the bus before anything starts, us
    /// (heartbeats come every 100 ms).
    pub discovery_timeout_us: u64,
    /// Telemetry is stamped with its arrival time at the host: per board, the constant
    /// offset within +-this that fits the plan best is taken out before comparing, us
    /// (0: none; in process the arrival time is the sample time).
    pub max_clock_offset_us: u64,
    /// Clear the boards' latched faults (e.g. the emergency stop of a previous run)
    /// before bring-up. Without it a board that reports latched faults refuses the run
    /// before anything is uploaded ([`RunError::LatchedFaults`](super::RunError::LatchedFaults)): clearing them is the
    /// operator's decision.
    pub clear_faults: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            sync_period_us: 10_000,
            start_lead_ticks: 20,
            heartbeat_timeout_us: 350_000,
            ready_timeout_us: 5_000_000,
            safe_deadline_us: SAFE_DEADLINE_US,
            time_scale: 1,
            operator_stop_at_s: None,
            finish_margin_us: 1_000_000,
            discovery_timeout_us: 1_000_000,
            max_clock_offset_us: 20_000,
            clear_faults: false,
        }
    }
}
