//! # node-shell: the CAN node application shared by every board firmware
//!
//! Everything a board does on the bus that does not depend on what it controls:
//! boot announcement, heartbeat with state and faults, the NMT-like state machine,
//! parameter read/write, plan upload into double-buffered storage with CRC and content
//! verification, execution commands, and the host-loss watchdog that drops the node
//! to its safe state. The firmware-specific part plugs in through [`Application`].
//!
//! `#![no_std]`, no allocation, generic over `embedded_can::nb::Can`: the same code
//! runs on the QEMU board's SJA1000 driver, on SocketCAN and on the in-memory
//! `virtual-can` bus in host tests. Time comes from the caller (`now_us`).
//!
//! ## Signed uploads
//! With [`NodeConfig::upload_key`] set, a plan upload is accepted only when it is
//! sealed with that key for this node and carries an upload counter above the last
//! accepted one ([`protocol::auth`]): the commit checks the signature first, then
//! the plan inside; an unsigned, wrongly signed or replayed upload is refused with
//! [`NackReason::Unsigned`], [`NackReason::BadSignature`] or [`NackReason::Replayed`]
//! and the committed plan stays as it was, byte for byte (the staging slot took the
//! upload). The last accepted counter is the read-only parameter
//! `ParamId::UploadCounter(BulkTarget::Plan)`. It lives in RAM: a board without
//! non-volatile storage starts again at 0 after power-up (and without a plan), so
//! an upload recorded before could be accepted once more then; a board with storage
//! restores it with [`Node::restore_upload_counter`].
//!
//! With `upload_key: None` (development mode, the default of [`NodeConfig::new`])
//! nothing is verified: a plain plan is accepted as before, and a sealed one has its
//! trailer stripped unchecked (so the same host can talk to both kinds of boards).
//!
//! ## Firmware uploads
//! Bulk requests for target `Firmware` (a `Begin` naming it, `Activate`, and the
//! chunks, commit and abort of a firmware transfer) go to
//! [`Application::on_firmware_request`]; plan transfers stay with the shell. A
//! board with a bootloader answers them from `bootloader::FirmwareReceiver`; the
//! default refuses them with `BadTarget`, as before.
//!
//! ## Host liveness
//! The host sends `Sync` periodically. While the node is operational or its drives
//! are enabled, no frame from the host for `host_timeout_ms` latches
//! `Faults::HEARTBEAT_LOSS`, puts the drives into `DriveState::Fault` and calls
//! [`Application::enter_safe_state`] within one poll after the deadline.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

use embedded_can::Frame;
use heapless::Deque;
use protocol::auth::PublicKey;
use protocol::bulk::BulkReceiver;
use protocol::messages::{
    Boot, BulkResponse, BulkTarget, DriveState, EmergencyStop, ExecCommand, ExecStatus, Faults,
    Heartbeat, NackReason, NmtCommand, NodeKind, NodeState, ParamError, ParamId, ParamRequest,
    ParamResponse, ParamValue, Setpoint, StopReason,
};
use protocol::transport::{Mode, Reassembler, RxError, Segmenter};
use protocol::{BulkRequest, FrameId, Message, MessageClass, NodeId};

mod layer;
pub use layer::Layer;

/// Receive buffer for bulk requests: a chunk of [`CHUNK_MAX`] bytes plus overhead.
pub const BULK_RX_BUF: usize = CHUNK_MAX + protocol::messages::CHUNK_OVERHEAD + 4;
/// Largest upload chunk a node accepts.
pub const CHUNK_MAX: usize = 2048;
/// Depth of the transmit queue (frames).
pub const TX_QUEUE: usize = 64;

/// Static configuration of a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeConfig {
    /// This node's id.
    pub node_id: NodeId,
    /// Firmware kind announced at boot.
    pub kind: NodeKind,
    /// Firmware version.
    pub version: [u8; 3],
    /// Heartbeat period, milliseconds.
    pub heartbeat_period_ms: u32,
    /// Host liveness timeout, milliseconds.
    pub host_timeout_ms: u32,
    /// Flow control window announced for uploads (frames).
    pub upload_window: u8,
    /// Key that plan uploads must be signed with; `None` is the development mode
    /// (nothing verified, see the crate docs).
    pub upload_key: Option<PublicKey>,
}

impl NodeConfig {
    /// Defaults: heartbeat 100 ms, host timeout 500 ms, upload window 8 frames, no
    /// upload key (development mode).
    pub const fn new(node_id: NodeId, kind: NodeKind) -> Self {
        NodeConfig {
            node_id,
            kind,
            version: [0, 1, 0],
            heartbeat_period_ms: 100,
            host_timeout_ms: 500,
            upload_window: 8,
            upload_key: None,
        }
    }

    /// The same configuration requiring uploads signed with `key`.
    pub const fn with_upload_key(mut self, key: PublicKey) -> Self {
        self.upload_key = Some(key);
        self
    }
}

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
        protocol::trajectory::validate_any(payload)
            .map(|_| ())
            .map_err(protocol::trajectory::nack_reason)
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
    /// Called on every [`Node::poll`] after the received frames were handled: run
    /// what is due (control, plan player) and queue telemetry in `ctx`.
    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        let _ = (now_us, ctx);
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

/// Counters of the node, for telemetry and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Frames received.
    pub rx_frames: u32,
    /// Receive overruns the CAN controller reported (frames lost before we read them).
    pub rx_overruns: u32,
    /// Other receive errors the CAN controller reported.
    pub rx_errors: u32,
    /// Frames ignored (not for this node, unknown class, wrong direction).
    pub rx_ignored: u32,
    /// Transport errors while reassembling.
    pub transport_errors: u32,
    /// Messages that failed to decode.
    pub decode_errors: u32,
    /// Frames dropped because the transmit queue was full.
    pub tx_dropped: u32,
    /// Plans committed.
    pub plans_committed: u32,
    /// Upload requests refused.
    pub uploads_refused: u32,
    /// Commits refused because of the signature (unsigned, bad or replayed).
    pub uploads_unauthenticated: u32,
}

/// One board's bus node.
pub struct Node<'s, A: Application, F: Frame> {
    config: NodeConfig,
    app: A,
    state: NodeState,
    drive: DriveState,
    faults: Faults,
    boot_us: Option<u64>,
    last_heartbeat_us: u64,
    /// Drive state in the last heartbeat sent: a change (a fault, an emergency stop)
    /// is announced at once, not only at the next period.
    announced_drive: DriveState,
    last_host_us: u64,
    plan: BulkReceiver<'s>,
    /// Last upload counter accepted for plans.
    plan_upload_counter: u32,
    /// The open bulk transfer is a firmware one (routed to the application).
    firmware_transfer: bool,
    bulk_rx: Reassembler<BULK_RX_BUF>,
    param_rx: Reassembler<64>,
    setpoint_rx: Reassembler<64>,
    small_rx: Reassembler<16>,
    tx: Deque<F, TX_QUEUE>,
    stats: NodeStats,
    sync: Option<SyncPoint>,
    outbox: Outbox,
    reported_overruns: u32,
}

fn plan_validator(bytes: &[u8]) -> Result<(), NackReason> {
    protocol::trajectory::validate_any(bytes)
        .map(|_| ())
        .map_err(protocol::trajectory::nack_reason)
}

/// The commit check of plan uploads: the signature (when a key is configured), then
/// the content inside (`check`, the application's). Returns the payload length and
/// the counter to record.
fn check_plan_upload(
    key: Option<&PublicKey>,
    node: NodeId,
    last_counter: u32,
    content: &[u8],
    check: impl FnOnce(&[u8]) -> Result<(), NackReason>,
) -> Result<(usize, Option<u32>), NackReason> {
    let (payload, counter) = match key {
        Some(key) => {
            let opened = protocol::auth::open(key, BulkTarget::Plan, node, last_counter, content)?;
            (opened.payload, Some(opened.counter))
        }
        // Development mode: strip a trailer unverified, record no counter.
        None => match protocol::auth::split(content) {
            Some((payload, _)) => (payload, None),
            None => (content, None),
        },
    };
    check(payload)?;
    Ok((payload.len(), counter))
}

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    /// A node that stores plans in two slots of equal size.
    pub fn new(
        config: NodeConfig,
        app: A,
        plan_slot_a: &'s mut [u8],
        plan_slot_b: &'s mut [u8],
    ) -> Self {
        let mut bulk_rx = Reassembler::new();
        bulk_rx.set_window(config.upload_window);
        Node {
            config,
            app,
            state: NodeState::Initialising,
            drive: DriveState::Disabled,
            faults: Faults::NONE,
            boot_us: None,
            last_heartbeat_us: 0,
            announced_drive: DriveState::Disabled,
            last_host_us: 0,
            plan: BulkReceiver::new(
                protocol::messages::BulkTarget::Plan,
                plan_slot_a,
                plan_slot_b,
                plan_validator,
            ),
            plan_upload_counter: 0,
            firmware_transfer: false,
            bulk_rx,
            param_rx: Reassembler::new(),
            setpoint_rx: Reassembler::new(),
            small_rx: Reassembler::new(),
            tx: Deque::new(),
            stats: NodeStats::default(),
            sync: None,
            outbox: Outbox::default(),
            reported_overruns: 0,
        }
    }

    /// Communication state.
    pub fn state(&self) -> NodeState {
        self.state
    }

    /// Drive state.
    pub fn drive(&self) -> DriveState {
        self.drive
    }

    /// Latched faults.
    pub fn faults(&self) -> Faults {
        self.faults
    }

    /// Counters.
    pub fn stats(&self) -> NodeStats {
        self.stats
    }

    /// The application.
    pub fn app(&self) -> &A {
        &self.app
    }

    /// The application, mutably.
    pub fn app_mut(&mut self) -> &mut A {
        &mut self.app
    }

    /// Where the committed plan is (slot, length, CRC-32).
    pub fn committed_plan(&self) -> Option<protocol::bulk::Committed> {
        self.plan.committed()
    }

    /// The last sync tick received.
    pub fn sync(&self) -> Option<SyncPoint> {
        self.sync
    }

    /// The committed plan, if any (without its signature trailer).
    pub fn plan(&self) -> Option<&[u8]> {
        self.plan.current()
    }

    /// The committed plan content as uploaded (signature trailer included).
    pub fn plan_content(&self) -> Option<&[u8]> {
        self.plan.current_content()
    }

    /// Last upload counter accepted for plans (0 when none).
    pub fn upload_counter(&self) -> u32 {
        self.plan_upload_counter
    }

    /// Raise the plan upload counter to `counter` (never lowers it): a board that
    /// keeps the counter in non-volatile storage restores it at boot.
    pub fn restore_upload_counter(&mut self, counter: u32) {
        self.plan_upload_counter = self.plan_upload_counter.max(counter);
    }

    /// Latch faults and go to the safe state.
    pub fn raise_fault(&mut self, faults: Faults) {
        self.faults.insert(faults);
        if self.drive != DriveState::Fault {
            self.drive = DriveState::Fault;
            self.app.enter_safe_state(self.faults);
        }
    }

    /// Queue a message for sending (stream mode; it is small).
    pub fn send(&mut self, message: &Message<'_>) {
        let mut buf = [0u8; 64];
        match message.encode(&mut buf) {
            Ok(bytes) => self.send_encoded(message.class(), bytes),
            Err(_) => self.stats.tx_dropped += 1,
        }
    }

    fn send_encoded(&mut self, class: MessageClass, bytes: &[u8]) {
        let id = FrameId::new(class, self.config.node_id).id();
        let Ok(mut seg) = Segmenter::new(bytes, Mode::Stream) else {
            return;
        };
        while let Ok(Some(data)) = seg.poll_frame(0) {
            let queued = data
                .to_frame::<F>(id)
                .is_some_and(|frame| self.tx.push_back(frame).is_ok());
            if !queued {
                self.stats.tx_dropped += 1;
            }
        }
    }

    fn heartbeat(&self, now_us: u64) -> Heartbeat {
        let uptime_us = now_us.saturating_sub(self.boot_us.unwrap_or(now_us));
        Heartbeat {
            state: self.state,
            drive: self.drive,
            uptime_s: (uptime_us / 1_000_000) as u32,
            faults: self.faults,
        }
    }

    fn send_heartbeat(&mut self, now_us: u64) {
        self.last_heartbeat_us = now_us;
        self.announced_drive = self.drive;
        self.send(&Message::Heartbeat(self.heartbeat(now_us)));
    }

    fn watchdog_armed(&self) -> bool {
        self.state == NodeState::Operational || self.drive == DriveState::Enabled
    }

    /// Run the node once: receive and handle frames, check the watchdog, send the
    /// heartbeat when due, and flush the transmit queue. Call it often (every loop).
    pub fn poll<C: embedded_can::nb::Can<Frame = F>>(&mut self, can: &mut C, now_us: u64) {
        if self.boot_us.is_none() {
            self.boot_us = Some(now_us);
            self.last_host_us = now_us;
            self.send(&Message::Boot(Boot {
                kind: self.config.kind,
                version: self.config.version,
            }));
            self.state = NodeState::PreOperational;
            self.send_heartbeat(now_us);
        }
        // Bounded: a flood cannot starve the watchdog and heartbeat below.
        for _ in 0..32 {
            match can.receive() {
                Ok(frame) => self.on_frame(&frame, now_us),
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(e)) => {
                    // The controller lost frames (or saw a bus error); frames still
                    // queued follow, so keep reading.
                    if embedded_can::Error::kind(&e) == embedded_can::ErrorKind::Overrun {
                        self.stats.rx_overruns += 1;
                    } else {
                        self.stats.rx_errors += 1;
                    }
                }
            }
        }
        let receivers: [&mut dyn Reassemble; 4] = [
            &mut self.bulk_rx,
            &mut self.param_rx,
            &mut self.setpoint_rx,
            &mut self.small_rx,
        ];
        for rx in receivers {
            if rx.poll_timeout_dyn(now_us).is_err() {
                self.stats.transport_errors += 1;
            }
        }
        let app_faults = self.app.faults();
        if !app_faults.is_empty() && !self.faults.contains(app_faults) {
            self.raise_fault(app_faults);
        }
        let timeout_us = self.config.host_timeout_ms as u64 * 1000;
        if self.watchdog_armed() && now_us.saturating_sub(self.last_host_us) > timeout_us {
            self.raise_fault(Faults::HEARTBEAT_LOSS);
            self.state = NodeState::PreOperational;
        }
        let mut ctx = AppContext {
            plan: self.plan.current(),
            sync: self.sync,
            state: self.state,
            drive: self.drive,
            outbox: &mut self.outbox,
        };
        self.app.poll(now_us, &mut ctx);
        let items = core::mem::take(&mut self.outbox.items);
        for (class, bytes) in &items {
            self.send_encoded(*class, bytes);
        }
        let period_us = self.config.heartbeat_period_ms as u64 * 1000;
        if now_us.saturating_sub(self.last_heartbeat_us) >= period_us
            || self.drive != self.announced_drive
        {
            self.send_heartbeat(now_us);
            if self.stats.rx_overruns != self.reported_overruns {
                // Overruns are reported, not latched as a fault: the protocol's
                // transfers recover from lost frames on their own.
                self.reported_overruns = self.stats.rx_overruns;
                self.send(&Message::Telemetry(protocol::Telemetry::Bus {
                    rx_overruns: self.stats.rx_overruns,
                    tx_errors: 0,
                    rx_errors: self.stats.rx_errors.min(255) as u8,
                }));
            }
        }
        self.flush(can);
    }

    fn flush<C: embedded_can::nb::Can<Frame = F>>(&mut self, can: &mut C) {
        while let Some(frame) = self.tx.front() {
            match can.transmit(frame) {
                Ok(_) => {
                    self.tx.pop_front();
                }
                Err(_) => break,
            }
        }
    }

    fn on_frame(&mut self, frame: &F, now_us: u64) {
        self.stats.rx_frames += 1;
        let Some(fid) = FrameId::parse(frame.id()) else {
            self.stats.rx_ignored += 1;
            return;
        };
        let for_us = fid.node == self.config.node_id || fid.node.is_broadcast();
        let from_host = fid.class.direction() != protocol::id::Direction::NodeToHost;
        if !for_us || !from_host || frame.is_remote_frame() {
            self.stats.rx_ignored += 1;
            return;
        }
        self.last_host_us = now_us;
        let data = frame.data();
        let rx: &mut dyn Reassemble = match fid.class {
            MessageClass::BulkToNode => &mut self.bulk_rx,
            MessageClass::ParamRequest => &mut self.param_rx,
            MessageClass::Setpoint => &mut self.setpoint_rx,
            _ => &mut self.small_rx,
        };
        let result = rx.push_dyn(data, now_us);
        // Flow control for the uploader goes out at once, ahead of anything queued.
        if let Some(fc) = rx.poll_transmit_dyn() {
            let id = FrameId::new(MessageClass::BulkFromNode, self.config.node_id).id();
            if let Some(f) = fc.to_frame::<F>(id)
                && self.tx.push_front(f).is_err()
            {
                self.stats.tx_dropped += 1;
            }
        }
        match result {
            Ok(Some(len)) => {
                let mut copy = [0u8; BULK_RX_BUF];
                let bytes = rx.message_dyn();
                copy[..len].copy_from_slice(&bytes[..len]);
                match Message::decode(fid.class, &copy[..len]) {
                    Ok(message) => self.on_message(&message, now_us),
                    Err(_) => self.stats.decode_errors += 1,
                }
            }
            Ok(None) => {}
            Err(_) => self.stats.transport_errors += 1,
        }
    }

    fn on_message(&mut self, message: &Message<'_>, now_us: u64) {
        match message {
            Message::EmergencyStop(_) => {
                self.raise_fault(Faults::EMERGENCY_STOP);
            }
            Message::Sync(sync) => {
                self.sync = Some(SyncPoint {
                    tick: sync.tick,
                    at_us: now_us,
                })
            }
            Message::Nmt(cmd) => self.on_nmt(*cmd, now_us),
            Message::ParamRequest(req) => {
                let response = self.on_param(req);
                self.send(&Message::ParamResponse(response));
            }
            Message::BulkRequest(req) => {
                let response = self.on_bulk(req);
                self.send(&Message::BulkResponse(response));
            }
            Message::Setpoint(sp) => {
                if self.state == NodeState::Operational && self.drive == DriveState::Enabled {
                    self.app.on_setpoint(sp);
                }
            }
            Message::ExecCommand(cmd) => {
                let status = if self.state == NodeState::Operational
                    && self.drive == DriveState::Enabled
                    || matches!(cmd, ExecCommand::Abort | ExecCommand::Pause)
                {
                    self.app.on_exec(cmd, self.plan.current())
                } else {
                    ExecStatus {
                        state: protocol::messages::ExecState::Idle,
                        step: 0,
                        tick: 0,
                    }
                };
                self.send(&Message::ExecStatus(status));
            }
            // Node-to-host classes never reach here (filtered by direction).
            _ => self.stats.rx_ignored += 1,
        }
    }

    fn on_nmt(&mut self, cmd: NmtCommand, now_us: u64) {
        match cmd {
            NmtCommand::Reset => {
                self.disable(Faults::NONE);
                self.faults = Faults::NONE;
                self.boot_us = None;
                self.state = NodeState::Initialising;
            }
            NmtCommand::EnterPreOperational => self.state = NodeState::PreOperational,
            NmtCommand::EnterOperational => {
                if self.faults.is_empty() {
                    self.state = NodeState::Operational;
                }
            }
            NmtCommand::Stop => {
                self.disable(Faults::NONE);
                self.state = NodeState::Stopped;
            }
            NmtCommand::EnableDrives => {
                if self.faults.is_empty() && self.state != NodeState::Stopped {
                    match self.app.enable_drives() {
                        Ok(()) => self.drive = DriveState::Enabled,
                        Err(f) => self.raise_fault(f),
                    }
                }
            }
            NmtCommand::DisableDrives => self.disable(Faults::NONE),
            NmtCommand::ClearFaults => {
                self.faults = Faults::NONE;
                if self.drive == DriveState::Fault {
                    self.drive = DriveState::Disabled;
                }
            }
        }
        // State changes are visible at once, not only at the next period.
        self.send_heartbeat(now_us);
    }

    fn disable(&mut self, faults: Faults) {
        if self.drive == DriveState::Enabled || self.drive == DriveState::QuickStop {
            self.app.enter_safe_state(faults);
        }
        if self.drive != DriveState::Fault {
            self.drive = DriveState::Disabled;
        }
    }

    fn on_param(&mut self, req: &ParamRequest) -> ParamResponse {
        let committed = self.plan.committed();
        let upload_counter = self.plan_upload_counter;
        let shell_value = |id: ParamId, cfg: &NodeConfig| -> Option<ParamValue> {
            Some(ParamValue::U32(match id {
                ParamId::PlanCrc32 => committed.map_or(0, |c| c.crc32),
                ParamId::PlanLength => committed.map_or(0, |c| c.len as u32),
                ParamId::UploadCounter(BulkTarget::Plan) => upload_counter,
                ParamId::HeartbeatPeriodMs => cfg.heartbeat_period_ms,
                ParamId::HostTimeoutMs => cfg.host_timeout_ms,
                ParamId::FirmwareVersion => {
                    u32::from_be_bytes([0, cfg.version[0], cfg.version[1], cfg.version[2]])
                }
                _ => return None,
            }))
        };
        match *req {
            ParamRequest::Read(id) => ParamResponse {
                id,
                result: shell_value(id, &self.config).map_or_else(|| self.app.read_param(id), Ok),
            },
            ParamRequest::Write(id, value) => {
                let result = if id.read_only() {
                    Err(ParamError::ReadOnly)
                } else if id.value_type() != value.value_type() {
                    Err(ParamError::WrongType)
                } else {
                    match (id, value) {
                        (ParamId::HeartbeatPeriodMs, ParamValue::U32(v)) => {
                            if (10..=10_000).contains(&v) {
                                self.config.heartbeat_period_ms = v;
                                Ok(value)
                            } else {
                                Err(ParamError::OutOfRange)
                            }
                        }
                        (ParamId::HostTimeoutMs, ParamValue::U32(v)) => {
                            if (20..=60_000).contains(&v) {
                                self.config.host_timeout_ms = v;
                                Ok(value)
                            } else {
                                Err(ParamError::OutOfRange)
                            }
                        }
                        _ => self
                            .app
                            .write_param(id, value, self.state)
                            .and_then(|()| self.app.read_param(id)),
                    }
                };
                ParamResponse { id, result }
            }
        }
    }

    fn on_bulk(&mut self, req: &BulkRequest<'_>) -> BulkResponse {
        // No uploads while executing with drives on: the plan being run must not change.
        let busy = self.state == NodeState::Operational && self.drive == DriveState::Enabled;
        if busy && !matches!(req, BulkRequest::Abort) || self.state == NodeState::Stopped {
            self.stats.uploads_refused += 1;
            return BulkResponse::Nack {
                reason: NackReason::WrongState,
                next_offset: 0,
            };
        }
        let to_firmware = match req {
            BulkRequest::Begin { target, .. } => {
                self.firmware_transfer = *target == BulkTarget::Firmware;
                self.firmware_transfer
            }
            BulkRequest::Activate => true,
            _ => self.firmware_transfer,
        };
        if to_firmware {
            let response = self
                .app
                .on_firmware_request(req)
                .unwrap_or(BulkResponse::Nack {
                    reason: NackReason::BadTarget,
                    next_offset: 0,
                });
            self.count_refusal(&response);
            return response;
        }
        let key = self.config.upload_key;
        let node = self.config.node_id;
        let last = self.plan_upload_counter;
        let mut accepted_counter = None;
        let app = &self.app;
        let response = self.plan.handle_with(req, |content| {
            let (payload_len, counter) =
                check_plan_upload(key.as_ref(), node, last, content, |p| app.check_plan(p))?;
            accepted_counter = counter;
            Ok(payload_len)
        });
        match response {
            BulkResponse::Ack {
                stage: protocol::messages::BulkStage::Committed,
                ..
            } if matches!(req, BulkRequest::Commit) => {
                if let Some(counter) = accepted_counter {
                    self.plan_upload_counter = counter;
                }
                if let Some(plan) = self.plan.current() {
                    self.stats.plans_committed += 1;
                    self.app.on_plan_committed(plan);
                }
            }
            BulkResponse::Nack { .. } => self.count_refusal(&response),
            _ => {}
        }
        response
    }

    fn count_refusal(&mut self, response: &BulkResponse) {
        if let BulkResponse::Nack { reason, .. } = response {
            self.stats.uploads_refused += 1;
            if matches!(
                reason,
                NackReason::Unsigned | NackReason::BadSignature | NackReason::Replayed
            ) {
                self.stats.uploads_unauthenticated += 1;
            }
        }
    }

    /// Raise an emergency stop on the bus (from the node) and go safe.
    pub fn emergency_stop(&mut self, faults: Faults) {
        self.raise_fault(faults.union(Faults::EMERGENCY_STOP));
        self.send(&Message::EmergencyStop(EmergencyStop {
            reason: StopReason::NodeFault(self.faults),
        }));
    }
}

/// Object-safe view of reassemblers of different sizes.
trait Reassemble {
    fn push_dyn(&mut self, data: &[u8], now_us: u64) -> Result<Option<usize>, RxError>;
    fn poll_transmit_dyn(&mut self) -> Option<protocol::transport::FrameData>;
    fn message_dyn(&self) -> &[u8];
    fn poll_timeout_dyn(&mut self, now_us: u64) -> Result<(), RxError>;
}

impl<const N: usize> Reassemble for Reassembler<N> {
    fn push_dyn(&mut self, data: &[u8], now_us: u64) -> Result<Option<usize>, RxError> {
        self.push(data, now_us)
    }
    fn poll_transmit_dyn(&mut self) -> Option<protocol::transport::FrameData> {
        self.poll_transmit()
    }
    fn message_dyn(&self) -> &[u8] {
        self.message()
    }
    fn poll_timeout_dyn(&mut self, now_us: u64) -> Result<(), RxError> {
        self.poll_timeout(now_us)
    }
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

#[cfg(test)]
mod tests;
