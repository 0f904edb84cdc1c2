//! What a firmware plugs into the shell: the [`Application`] trait, what the shell
//! lends it on every poll ([`AppContext`], its [`Outbox`]), and [`ShellOnly`], the
//! application with nothing to control.

use protocol::messages::{
    BulkResponse, DriveState, ExecCommand, ExecStatus, Faults, NackReason, NodeState, ParamError,
    ParamId, ParamValue, Setpoint,
};
use protocol::{BulkRequest, Message, MessageClass};

/// What the shell tells the application and asks of it.
pub trait Application {
    /// Read an application parameter.
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError>;
    /// Write an application parameter (the shell checks type and read-only first).
    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        state: NodeState,
    ) -> Result<(), ParamError>;
    /// Go to the safe state now (hold at minimum effort); called on faults, e-stop,
    /// host loss and drive disable.
    fn enter_safe_state(&mut self, faults: Faults);
    /// Drives enabled on request; return the faults that forbid it (e.g. not homed).
    fn enable_drives(&mut self) -> Result<(), Faults>;
    /// A setpoint arrived (only delivered while operational with drives enabled).
    fn on_setpoint(&mut self, setpoint: &Setpoint);
    /// An execution command arrived; `plan` is the current committed plan.
    fn on_exec(&mut self, command: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus;
    /// A plan upload was committed.
    fn on_plan_committed(&mut self, plan: &[u8]);
    /// The content check of a plan upload at commit (after the signature): whether
    /// `payload` is what this application executes. Refuse valid content of another
    /// kind (a whole plan, another board's trajectory) with
    /// [`NackReason::WrongContent`], broken content with [`NackReason::Invalid`]. The
    /// default, for nodes without a control application, accepts any valid content of
    /// a known kind ([`protocol::trajectory::validate_any`]).
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        plan_validator(payload)
    }
    /// Keep `counter`, the counter of a plan upload about to be accepted, in
    /// non-volatile storage (a board with flash; the node restores it at boot with
    /// `Node::restore_upload_counter`). Called at commit after the signature and
    /// content checks, before the plan becomes current; an error refuses the commit
    /// and the committed plan stays. The default keeps nothing: the counter lives in
    /// RAM and starts at 0 after a reset.
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        let _ = counter;
        Ok(())
    }
    /// Faults the application detects on its own (latched by the shell).
    fn faults(&self) -> Faults;
    /// A firmware upload request: `Begin` with target `Firmware`, `Activate`, and
    /// `Chunk`/`Commit`/`Abort` while a firmware transfer is the open one. Return
    /// the response (a board with a bootloader feeds it to
    /// `bootloader::FirmwareReceiver`); `None`, the default, answers `BadTarget`.
    /// The shell's state checks (no uploads while executing or stopped) come first.
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        let _ = request;
        None
    }
    /// Whether a firmware upload is open in the application (a `Begin` was acked and
    /// neither committed nor aborted): the shell then refuses a plan `Begin` that
    /// would take the bus's chunks over ([`protocol::messages::NackReason::Busy`]).
    /// The default takes no firmware, so none is ever open.
    fn firmware_upload_open(&self) -> bool {
        false
    }
    /// Called on every [`Node::poll`](crate::Node::poll) after the received frames were handled: run
    /// what is due (control, plan player) and queue telemetry in `ctx`.
    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        let _ = (now_us, ctx);
    }
    /// Board time of the application's next scheduled work (its next control sample),
    /// us; `None`, the default, when nothing is scheduled. A board may sleep until then
    /// if no frame is waiting: a poll earlier than this has no control work to do.
    fn next_work_us(&self) -> Option<u64> {
        None
    }
    /// How the application uses the sync time base now; [`TimeBase::Free`], the
    /// default, when no plan is under way. The shell follows sync ticks by it
    /// ([`crate::MAX_SYNC_STEP`]).
    fn time_base(&self) -> TimeBase {
        TimeBase::Free
    }
}

/// How an application uses the sync time base, which decides the ticks the shell
/// follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeBase {
    /// No plan under way: any tick (a new host session numbers from 1).
    Free,
    /// A plan waits for its start tick: no tick more than `MAX_SYNC_STEP` ahead of
    /// the last (it could reach the start at once); a tick back only delays the start.
    Armed,
    /// A plan runs or is paused: only ticks 1 to `MAX_SYNC_STEP` ahead of the last.
    Running,
}

impl TimeBase {
    /// The time base of a plan player in `state`.
    pub const fn of(state: protocol::messages::ExecState) -> TimeBase {
        use protocol::messages::ExecState;
        match state {
            ExecState::Armed => TimeBase::Armed,
            ExecState::Running | ExecState::Paused => TimeBase::Running,
            ExecState::Idle | ExecState::Done | ExecState::Aborted => TimeBase::Free,
        }
    }
}

/// Largest encoded message an application can queue in one [`Outbox`] entry.
pub const OUTBOX_MESSAGE_MAX: usize = 32;
/// Messages an application can queue per poll.
pub const OUTBOX_DEPTH: usize = 16;

/// Messages the application wants sent, in order (encoded; the shell frames them).
#[derive(Debug, Default)]
pub struct Outbox {
    items: heapless::Vec<(MessageClass, heapless::Vec<u8, OUTBOX_MESSAGE_MAX>), OUTBOX_DEPTH>,
    dropped: u32,
}

impl Outbox {
    /// Queue a message; returns false (and counts it) when the outbox is full or the
    /// message does not encode in [`OUTBOX_MESSAGE_MAX`] bytes.
    pub fn push(&mut self, message: &Message<'_>) -> bool {
        let mut buf = [0u8; OUTBOX_MESSAGE_MAX];
        let ok = message
            .encode(&mut buf)
            .ok()
            .and_then(|b| heapless::Vec::from_slice(b).ok())
            .is_some_and(|bytes| self.items.push((message.class(), bytes)).is_ok());
        if !ok {
            self.dropped += 1;
        }
        ok
    }

    /// Take the queued messages, leaving the outbox empty.
    pub(crate) fn take(
        &mut self,
    ) -> heapless::Vec<(MessageClass, heapless::Vec<u8, OUTBOX_MESSAGE_MAX>), OUTBOX_DEPTH> {
        core::mem::take(&mut self.items)
    }

    /// Messages lost because the outbox was full.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }
}

/// What the shell lends the application on every poll.
#[derive(Debug)]
pub struct AppContext<'a> {
    /// The committed plan, if any.
    pub plan: Option<&'a [u8]>,
    /// Last sync tick received and when (local time, microseconds).
    pub sync: Option<SyncPoint>,
    /// Communication state.
    pub state: NodeState,
    /// Drive state.
    pub drive: DriveState,
    /// Messages to send.
    pub outbox: &'a mut Outbox,
}

/// A received sync tick and the local time of its arrival.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncPoint {
    /// Tick number.
    pub tick: u32,
    /// Local time when it arrived, microseconds.
    pub at_us: u64,
}

/// An application with nothing to control: the shell alone (bus bring-up, protocol
/// tests, boards whose control firmware is not wired yet). It has no parameters of its
/// own, accepts plans and reports execution as armed when a plan is present.
#[derive(Debug, Default, Clone, Copy)]
pub struct ShellOnly {
    /// Length of the last committed plan.
    pub committed_len: Option<usize>,
}

impl Application for ShellOnly {
    fn read_param(&self, _: ParamId) -> Result<ParamValue, ParamError> {
        Err(ParamError::Unknown)
    }
    fn write_param(&mut self, _: ParamId, _: ParamValue, _: NodeState) -> Result<(), ParamError> {
        Err(ParamError::Unknown)
    }
    fn enter_safe_state(&mut self, _: Faults) {}
    fn enable_drives(&mut self) -> Result<(), Faults> {
        Ok(())
    }
    fn on_setpoint(&mut self, _: &Setpoint) {}
    fn on_exec(&mut self, _: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        ExecStatus {
            state: if plan.is_some() {
                protocol::messages::ExecState::Armed
            } else {
                protocol::messages::ExecState::Idle
            },
            step: 0,
            tick: 0,
        }
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.committed_len = Some(plan.len());
    }
    fn faults(&self) -> Faults {
        Faults::NONE
    }
}

/// Any valid content of a known kind (whole plan or trajectory): the content check
/// of a node without a control application.
pub(crate) fn plan_validator(bytes: &[u8]) -> Result<(), NackReason> {
    protocol::trajectory::validate_any(bytes)
        .map(|_| ())
        .map_err(protocol::trajectory::nack_reason)
}
