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
//! A plan upload is accepted only when it is sealed for this node with a key of
//! [`NodeConfig::upload_keys`] (a provisioned key and, during a rotation, its
//! successor; [`protocol::auth::KeyRing`]) and carries an upload counter above the
//! last accepted one: the commit checks the signature first, then the plan inside;
//! an unsigned, wrongly signed or replayed upload is refused with `Unsigned`,
//! `BadSignature` or `Replayed` ([`protocol::messages::NackReason`]) and the
//! committed plan stays as it was, byte for byte (the staging slot took the upload).
//! A node without a key (the default of [`NodeConfig::new`]) refuses every upload
//! at `Begin` with `NoKey`. What the keys mean (provisioned, the public development
//! key, none) goes out in the `Boot` frame and every heartbeat
//! ([`protocol::messages::UploadTrust`]).
//!
//! The last accepted counter is the read-only parameter
//! `ParamId::UploadCounter(BulkTarget::Plan)`. The application records each new one
//! before the plan becomes current ([`Application::record_plan_counter`]); a board
//! with non-volatile storage keeps it there and restores it at boot with
//! [`Node::restore_upload_counter`], one without starts again at 0 after power-up
//! (and without a plan), so an upload recorded before could be accepted once more.
//!
//! ## Firmware uploads
//! Bulk requests for target `Firmware` (a `Begin` naming it, `Activate`, and the
//! chunks, commit and abort of a firmware transfer) go to
//! [`Application::on_firmware_request`]; plan transfers stay with the shell. A
//! board with a bootloader answers them from `bootloader::FirmwareReceiver`; the
//! default refuses them with `BadTarget`.
//!
//! ## Host liveness
//! The host sends `Sync` periodically. While the node is operational or its drives
//! are enabled, no decoded host message for `host_timeout_ms` latches
//! `Faults::HEARTBEAT_LOSS`, puts the drives into `DriveState::Fault` and calls
//! [`Application::enter_safe_state`] within one poll after the deadline. Garbage and
//! broken transfers do not count as the host.
//!
//! ## Sync time base
//! Every `Sync` sets the node's sync point, except while a plan is armed or running
//! ([`Application::time_base`], [`TimeBase`]): then a tick more than
//! [`MAX_SYNC_STEP`] ahead, or (running) one that does not advance, is ignored and
//! counted, so no stray or second clock starts a plan early or moves its time.
//!
//! ## Bus health
//! The board passes its controller's error counters and state with
//! [`Node::note_bus_health`]: bus-off (and error-passive with the drives enabled)
//! latches `Faults::CAN_BUS_ERROR`, and the
//! counters go out in `Telemetry::Bus` when they change.
//!
//! ## Modules
//! The [`Node`] (frame reception, reassembly, dispatch, the transmit queue) is here;
//! each concern it dispatches to has its module, all `impl Node` blocks: `nmt` (the
//! communication and drive state machine, faults, emergency stop), `params`
//! (parameter read and write), `bulk` (plan uploads into the double-buffered store
//! through protocol's upload session, firmware transfers to the application),
//! `watchdog` (host loss), `heartbeat`. `config` holds [`NodeConfig`], `app` the
//! [`Application`] trait with what the shell lends it and [`ShellOnly`], `layer` the
//! [`Layer`] wrapper. [`lines`] is not about the bus: the fail-safe rules for a
//! board's digital safety lines (embedded-hal pins) that every firmware shares.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

use embedded_can::Frame;
use heapless::Deque;
use protocol::bulk::BulkReceiver;
use protocol::messages::{Boot, DriveState, ExecCommand, ExecStatus, Faults, NodeState};
use protocol::transport::{Mode, Reassembler, RxError, Segmenter};
use protocol::{FrameId, Message, MessageClass};

mod app;
mod bulk;
mod config;
mod heartbeat;
mod layer;
pub mod lines;
mod nmt;
mod params;
mod watchdog;

pub use app::{
    AppContext, Application, OUTBOX_DEPTH, OUTBOX_MESSAGE_MAX, Outbox, ShellOnly, SyncPoint,
    TimeBase,
};
pub use bulk::UPLOAD_IDLE_TIMEOUT_US;
pub use config::{HOST_TIMEOUT_RANGE_MS, NodeConfig};
pub use heartbeat::{DRIVE_CHANGE_REPEAT_US, DRIVE_CHANGE_REPEATS};
pub use layer::Layer;

/// Receive buffer for bulk requests: a chunk of [`CHUNK_MAX`] bytes plus overhead.
pub const BULK_RX_BUF: usize = CHUNK_MAX + protocol::messages::CHUNK_OVERHEAD + 4;
/// Largest upload chunk a node accepts.
pub const CHUNK_MAX: usize = 2048;
/// Depth of the transmit queue (frames).
pub const TX_QUEUE: usize = 64;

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
    /// Sync ticks ignored because they broke the time base of an armed or running
    /// plan ([`TimeBase`]).
    pub sync_ignored: u32,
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

/// What the board's CAN controller reports of its health, passed to the node with
/// [`Node::note_bus_health`] (boards without such a report pass none: all zero).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusHealth {
    /// Transmit error counter (TEC).
    pub tx_error_counter: u8,
    /// Receive error counter (REC).
    pub rx_error_counter: u8,
    /// An error counter reached the warning limit (96).
    pub error_warning: bool,
    /// The controller is bus-off (TEC above 255): it sends nothing until it recovered.
    pub bus_off: bool,
}

impl BusHealth {
    /// Error-passive (ISO 11898-1): an error counter above 127. The node's error
    /// frames no longer destroy faulty frames, so its own traffic is no longer
    /// protected, and it is one step from bus-off.
    pub fn error_passive(&self) -> bool {
        self.tx_error_counter > 127 || self.rx_error_counter > 127
    }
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
    /// Repeats of the last drive-change heartbeat still to send
    /// ([`DRIVE_CHANGE_REPEATS`]).
    change_repeats_left: u8,
    last_host_us: u64,
    plan: BulkReceiver<'s>,
    /// Last upload counter accepted for plans.
    plan_upload_counter: u32,
    /// The open bulk transfer is a firmware one (routed to the application).
    firmware_transfer: bool,
    /// When an upload last made progress (an acked `Begin` or chunk), us.
    upload_progress_us: u64,
    bulk_rx: Reassembler<BULK_RX_BUF>,
    param_rx: Reassembler<64>,
    setpoint_rx: Reassembler<64>,
    small_rx: Reassembler<16>,
    tx: Deque<F, TX_QUEUE>,
    stats: NodeStats,
    sync: Option<SyncPoint>,
    outbox: Outbox,
    /// Overruns and controller health in the last `Telemetry::Bus` sent.
    reported_bus: (u32, BusHealth),
    bus: BusHealth,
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
            change_repeats_left: 0,
            last_host_us: 0,
            plan: BulkReceiver::new(
                protocol::messages::BulkTarget::Plan,
                plan_slot_a,
                plan_slot_b,
                app::plan_validator,
            ),
            plan_upload_counter: 0,
            firmware_transfer: false,
            upload_progress_us: 0,
            bulk_rx,
            param_rx: Reassembler::new(),
            setpoint_rx: Reassembler::new(),
            small_rx: Reassembler::new(),
            tx: Deque::new(),
            stats: NodeStats::default(),
            sync: None,
            outbox: Outbox::default(),
            reported_bus: (0, BusHealth::default()),
            bus: BusHealth::default(),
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

    /// Frames queued for the controller that it has not taken yet (its transmit
    /// buffer was busy).
    pub fn tx_queued(&self) -> usize {
        self.tx.len()
    }

    /// The application.
    pub fn app(&self) -> &A {
        &self.app
    }

    /// The application, mutably.
    pub fn app_mut(&mut self) -> &mut A {
        &mut self.app
    }

    /// Take the CAN controller's health. Bus-off latches `Faults::CAN_BUS_ERROR`: a
    /// node that cannot send cannot report its faults, answer the host or pass on a
    /// stop, so its drives go to the safe state. Error-passive
    /// ([`BusHealth::error_passive`]: the node's traffic is no longer protected, one
    /// step from bus-off) latches it only while the drives are enabled: a node
    /// alone on the bus (booted before the others, or before the host) climbs to
    /// error-passive on unacknowledged frames and stays there, and that must not
    /// latch a fault on an idle board. The controller recovers on its own (the
    /// counters count down as frames get through; the board's driver restarts a
    /// bus-off controller); the fault stays until `ClearFaults`. The error counters
    /// and the warning state go out in `Telemetry::Bus` when they change.
    pub fn note_bus_health(&mut self, health: BusHealth) {
        self.bus = health;
        let moving = self.drive == DriveState::Enabled;
        if health.bus_off || (health.error_passive() && moving) {
            self.raise_fault(Faults::CAN_BUS_ERROR);
        }
    }

    /// The last sync tick received.
    pub fn sync(&self) -> Option<SyncPoint> {
        self.sync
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

    /// Run the node once: receive and handle frames, check the watchdog, send the
    /// heartbeat when due, and flush the transmit queue. Call it often (every loop).
    pub fn poll<C: embedded_can::nb::Can<Frame = F>>(&mut self, can: &mut C, now_us: u64) {
        if self.boot_us.is_none() {
            self.boot_us = Some(now_us);
            self.host_seen(now_us);
            self.send(&Message::Boot(Boot {
                kind: self.config.kind,
                version: self.config.version,
                trust: self.config.upload_keys.trust(),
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
        self.check_host(now_us);
        let mut ctx = AppContext {
            plan: self.plan.current(),
            sync: self.sync,
            state: self.state,
            drive: self.drive,
            outbox: &mut self.outbox,
        };
        self.app.poll(now_us, &mut ctx);
        for (class, bytes) in &self.outbox.take() {
            self.send_encoded(*class, bytes);
        }
        self.poll_heartbeat(now_us);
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
        // Host traffic carries this node's id or the broadcast id; an emergency stop
        // raised by another node (its own id) concerns every node too.
        let from_host_to_us = fid.node == self.config.node_id || fid.node.is_broadcast();
        let for_us = from_host_to_us || fid.class == MessageClass::EmergencyStop;
        let from_host = fid.class.direction() != protocol::id::Direction::NodeToHost;
        if !for_us || !from_host || frame.is_remote_frame() {
            self.stats.rx_ignored += 1;
            return;
        }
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
                    Ok(message) => {
                        // Only a whole, decoded host message is a sign of the host.
                        if from_host_to_us {
                            self.host_seen(now_us);
                        }
                        self.on_message(&message, now_us);
                    }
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
                if self.sync_in_sequence(sync.tick) {
                    self.sync = Some(SyncPoint {
                        tick: sync.tick,
                        at_us: now_us,
                    });
                } else {
                    self.stats.sync_ignored += 1;
                }
            }
            Message::Nmt(cmd) => self.on_nmt(*cmd, now_us),
            Message::ParamRequest(req) => {
                let response = self.on_param(req);
                self.send(&Message::ParamResponse(response));
            }
            Message::BulkRequest(req) => {
                let response = self.on_bulk(req, now_us);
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
}

/// The largest step between two sync ticks a node follows while a plan is armed or
/// running: 100 ticks (1 s at the default 10 ms period) covers any run of lost frames
/// the host watchdog lets pass, not a jump to another time base.
pub const MAX_SYNC_STEP: u32 = 100;

impl<A: Application, F: Frame> Node<'_, A, F> {
    /// Whether a sync `tick` continues the time base ([`Application::time_base`]): a
    /// duplicate, a reordered or corrupted frame, or a second sender's clock must
    /// not start an armed plan early or move a running plan's time.
    fn sync_in_sequence(&self, tick: u32) -> bool {
        let Some(last) = self.sync else {
            return true;
        };
        let ahead = i64::from(tick) - i64::from(last.tick);
        match self.app.time_base() {
            TimeBase::Free => true,
            TimeBase::Armed => ahead <= i64::from(MAX_SYNC_STEP),
            TimeBase::Running => (1..=i64::from(MAX_SYNC_STEP)).contains(&ahead),
        }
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

#[cfg(test)]
mod tests;
