//! The node runtime of the images: `node_shell::Node` on this board's SJA1000, plus the
//! board-level echo diagnostic and a stats line on serial once a second.
//!
//! Echo diagnostic: a data frame on `0x600 + node` (the protocol's diagnostic ids,
//! `protocol::id::DIAGNOSTIC_IDS`) is sent back unchanged on `0x680 + node`; remote frames likewise as remote
//! frames of the same DLC. It measures round trips and lets can-utils talk to a node
//! without knowing the protocol; everything else goes to the node shell.

use crate::board::{Board, BoardCan};
use crate::flash::MemFlash;
use crate::println;
use bootloader::{Config, FirmwareReceiver, SlotManager, TrialDeadline};
use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};
use heapless::Deque;
use node_shell::{Application, Layer, Node, NodeConfig};
use protocol::auth::KeyRing;
use protocol::frame::CanFrame;
use protocol::messages::{
    BulkResponse, BulkTarget, Faults, NackReason, NodeKind, ParamError, ParamId, ParamValue,
};
use protocol::{BulkRequest, NodeId};

/// Plan storage per slot (two slots: current and staging).
pub const PLAN_CAPACITY: usize = 64 * 1024;
/// First id of the echo diagnostic requests (`+ node`).
pub const ECHO_REQUEST_BASE: u16 = *protocol::id::DIAGNOSTIC_IDS.start();
/// First id of the echo diagnostic replies (`+ node`).
pub const ECHO_REPLY_BASE: u16 = 0x680;
/// Flow control window announced to uploaders. QEMU's SJA1000 model has a 64-byte
/// receive FIFO (five 8-byte standard frames) and drops frames silently beyond it,
/// and the bridge from SocketCAN may hand it a whole window at once: 4 frames fit.
pub const UPLOAD_WINDOW: u8 = 4;
/// Stats line period on serial.
pub const STATS_PERIOD_US: u64 = 1_000_000;
/// Longest halt between two polls, board time, us, when the application has no work
/// scheduled (the node shell alone, whose deadlines are milliseconds apart).
pub const IDLE_UNSCHEDULED_US: u64 = 1_000;
/// Longest halt between two polls, real time, us: the SJA1000 model's receive FIFO
/// holds four full frames, half a millisecond of a saturated 1 Mbit/s bus, and a board
/// slowed down (`opt/time_scale`) still drains it in time.
pub const IDLE_WALL_US: u64 = 200;

/// No frame received for this long (board time): the CAN controller is reset once the
/// transmitter is idle. QEMU 7.2's SJA1000 model can wedge its receiver for good after
/// heavy overrun traffic (board-qemu/README.md, "QEMU 7.2 model quirks"); the wedged
/// state reads like an idle bus, so silence is the only sign, and a reset recovers it.
/// On a live bus (the host's sync every 10 ms) it never fires; on a silent one it costs
/// a re-initialisation per second.
pub const RX_SILENCE_RESET_US: u64 = 1_000_000;
/// A trial image that has not confirmed itself this long after its start resets the
/// board, and the boot stage rolls back (board time, us).
pub const TRIAL_DEADLINE_US: u64 = 3_000_000;
/// A healthy trial image confirms itself once its node has run this long (boot
/// message sent, bus serviced, no fault), us.
pub const CONFIRM_AFTER_US: u64 = 500_000;
/// How often the node takes the controller's error counters and bus state (board
/// time, us): three register reads, and a bus-off is latched within this.
pub const BUS_CHECK_PERIOD_US: u64 = 10_000;
/// After an acknowledged `Activate` the board resets this much later, so the ack
/// leaves the controller first, us.
pub const ACTIVATE_RESET_DELAY_US: u64 = 250_000;
/// Trial boots a pending image gets (`bootloader::Config::max_trial_boots`).
pub const MAX_TRIAL_BOOTS: u8 = 1;

static mut PLAN_SLOTS: [[u8; PLAN_CAPACITY]; 2] = [[0; PLAN_CAPACITY]; 2];

/// The CAN device as the node shell sees it: the SJA1000 with echo requests answered
/// here and filtered out.
pub struct EchoDiag<'a> {
    can: &'a mut BoardCan,
    request_id: Id,
    reply_raw: u16,
    pending: Deque<CanFrame, 8>,
    /// Echo requests answered.
    pub echoed: u32,
    /// Echo requests dropped because replies piled up.
    pub dropped: u32,
}

impl<'a> EchoDiag<'a> {
    fn new(can: &'a mut BoardCan, node: NodeId) -> Self {
        let raw = u16::from(node.raw());
        EchoDiag {
            can,
            request_id: Id::Standard(
                StandardId::new(ECHO_REQUEST_BASE + raw).unwrap_or(StandardId::ZERO),
            ),
            reply_raw: ECHO_REPLY_BASE + raw,
            pending: Deque::new(),
            echoed: 0,
            dropped: 0,
        }
    }

    fn flush_replies(&mut self) {
        while let Some(f) = self.pending.front() {
            match self.can.transmit(f) {
                Ok(_) => {
                    self.pending.pop_front();
                }
                Err(_) => break,
            }
        }
    }
}

impl Can for EchoDiag<'_> {
    type Frame = CanFrame;
    type Error = crate::sja1000::Error;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        self.flush_replies();
        self.can.transmit(frame)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        loop {
            let f = self.can.receive()?;
            if f.id() != self.request_id {
                return Ok(f);
            }
            let reply = if f.is_remote_frame() {
                StandardId::new(self.reply_raw).and_then(|id| CanFrame::new_remote(id, f.dlc()))
            } else {
                CanFrame::new_standard(self.reply_raw, f.data())
            };
            match reply.map(|r| self.pending.push_back(r)) {
                Some(Ok(())) => self.echoed = self.echoed.wrapping_add(1),
                _ => self.dropped = self.dropped.wrapping_add(1),
            }
            self.flush_replies();
        }
    }
}

/// Why the board's flash could not be opened as slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlotsError {
    /// No usable flash device.
    Device(crate::flash::OpenError),
    /// The slot manager refused the flash.
    Slots(bootloader::Error<crate::flash::FlashError>),
}

/// Whether the image should run its control application (fw_cfg `opt/application`,
/// default 1). With 0 the node runs the node shell alone ([`node_shell::ShellOnly`]):
/// the bus behaviour without control loops, for protocol tests on emulators too slow
/// to hold the loops' rates in real time (two levels of TCG in the test VM).
pub fn application_enabled() -> bool {
    crate::fw_cfg::read_u32("opt/application") != Some(0)
}

/// The flash side of a node started from a flash slot (or of the boot stage waiting
/// for an image): firmware uploads into the other slot, `Activate` resets into the
/// boot stage, and a trial image confirms itself or resets at its deadline.
pub struct Updater {
    rx: FirmwareReceiver<MemFlash>,
    trial: Option<TrialDeadline>,
    confirm_at_us: Option<u64>,
    reset_at_us: Option<u64>,
}

/// What [`Updater::tick`] asks of the runtime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdaterAction {
    /// Keep running.
    Run,
    /// Reset the board now.
    Reset,
}

impl Updater {
    /// Receives into `slots`; `trial` from the boot handoff; `confirm`: whether this
    /// image confirms itself when healthy (an image that never does is the test of
    /// the rollback).
    pub fn new(slots: SlotManager<MemFlash>, boot_us: u64, trial: bool, confirm: bool) -> Self {
        Updater {
            rx: FirmwareReceiver::new(slots),
            trial: trial.then(|| TrialDeadline::new(boot_us, TRIAL_DEADLINE_US)),
            confirm_at_us: confirm.then_some(boot_us + CONFIRM_AFTER_US),
            reset_at_us: None,
        }
    }

    /// Run what is due after a node poll at `now_us` (`faults`: the node's latched
    /// faults; a faulted trial image does not confirm).
    pub fn tick(&mut self, now_us: u64, faults: Faults) -> UpdaterAction {
        if self.rx.take_activation() {
            println!("activate: reset into the boot stage");
            self.reset_at_us = Some(now_us + ACTIVATE_RESET_DELAY_US);
        }
        if let Some(deadline) = self.trial {
            let healthy = trial_healthy(faults) && self.confirm_at_us.is_some_and(|t| now_us >= t);
            if healthy {
                match self.rx.manager_mut().confirm_healthy() {
                    Ok(()) => println!("trial image confirmed healthy"),
                    Err(e) => println!("confirm_healthy failed: {}", e),
                }
                self.trial = None;
            } else if deadline.expired(now_us) {
                println!("trial deadline passed without confirmation: reset");
                return UpdaterAction::Reset;
            }
        }
        match self.reset_at_us {
            Some(t) if now_us >= t => UpdaterAction::Reset,
            _ => UpdaterAction::Run,
        }
    }
}

/// Whether a trial image with `faults` latched is healthy: none of its own. An
/// emergency stop comes from the bus (anyone can send one) and says nothing about the
/// image, so it neither confirms nor condemns it; a spoofed stop during the trial
/// window must not force a rollback.
fn trial_healthy(faults: Faults) -> bool {
    faults.without(Faults::EMERGENCY_STOP).is_empty()
}

/// An application with the board's firmware updates added: every call goes to
/// `app`, except firmware requests, `UploadCounter(Firmware)` and the plan counter's
/// record, which the [`Updater`] answers when there is one (without one they reach `app` too, whose
/// default refuses firmware requests with `BadTarget`).
pub struct WithFirmware<A> {
    /// The firmware's application.
    pub app: A,
    /// Flash and update state; `None` for an image booted directly by QEMU.
    pub updater: Option<Updater>,
}

impl<A: Application> Layer for WithFirmware<A> {
    type Inner = A;
    fn inner(&self) -> &A {
        &self.app
    }
    fn inner_mut(&mut self) -> &mut A {
        &mut self.app
    }
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        match (id, &self.updater) {
            (ParamId::UploadCounter(BulkTarget::Firmware), Some(u)) => {
                Ok(ParamValue::U32(u.rx.manager().firmware_counter()))
            }
            _ => self.app.read_param(id),
        }
    }
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        match &mut self.updater {
            Some(u) => Some(u.rx.handle(request)),
            None => self.app.on_firmware_request(request),
        }
    }
    fn firmware_upload_open(&self) -> bool {
        match &self.updater {
            Some(u) => u.rx.in_progress(),
            None => self.app.firmware_upload_open(),
        }
    }
    /// With flash, the plan counter goes into the boot state (restored at the next
    /// start); a flash that fails refuses the upload.
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        match &mut self.updater {
            Some(u) => {
                u.rx.manager_mut()
                    .record_plan_counter(counter)
                    .map_err(|e| {
                        println!("flash: plan counter: {}", e);
                        NackReason::Storage
                    })
            }
            None => self.app.record_plan_counter(counter),
        }
    }
}

/// Opens the board's flash as A/B slots for `node`, trusting `keys` (errors are
/// printed too).
pub fn open_slots(node: NodeId, keys: KeyRing) -> Result<SlotManager<MemFlash>, SlotsError> {
    let flash = crate::flash::open().map_err(|e| {
        println!("flash: {:?}", e);
        SlotsError::Device(e)
    })?;
    println!("flash: ivshmem, {} KiB", flash.len() / 1024);
    let config = Config {
        keys,
        node,
        max_trial_boots: MAX_TRIAL_BOOTS,
    };
    SlotManager::open(flash, config).map_err(|e| {
        println!("flash: {}", e);
        SlotsError::Slots(e)
    })
}

/// How an image runs its node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// Confirm a trial boot once healthy (default); `false` makes an image that
    /// never confirms (the rollback test's unhealthy image).
    pub confirm_trial: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            confirm_trial: true,
        }
    }
}

/// The boot stage without a bootable image: a node of kind `Bootloader`, version
/// 0.0.0, the shell alone, receiving an image into `slots`; `Activate` resets.
pub fn run_bootloader(board: Board, slots: SlotManager<MemFlash>) -> ! {
    let updater = Updater::new(slots, board.clock.now_us(), false, false);
    run_node(
        board,
        NodeKind::Bootloader,
        [0, 0, 0],
        WithFirmware {
            app: node_shell::ShellOnly::default(),
            updater: Some(updater),
        },
        |_, _| {},
    )
}

/// Run the node forever: `app` is the firmware's application.
pub fn run<A: Application>(board: Board, kind: NodeKind, app: A) -> ! {
    run_with(board, kind, app, |_, _| {})
}

/// Like [`run`], with `after_poll(app, now_us)` called after every node poll (a
/// simulated plant follows the real time there).
pub fn run_with<A: Application>(
    board: Board,
    kind: NodeKind,
    app: A,
    after_poll: impl FnMut(&mut A, u64),
) -> ! {
    run_with_options(board, kind, app, Options::default(), after_poll)
}

/// The node id of this board, or exit(3).
pub fn node_id_or_exit(board: &Board) -> NodeId {
    checked_node_id(board.node_id)
}

/// `raw` as a node id (1..=127), or exit(3).
pub fn checked_node_id(raw: u8) -> NodeId {
    match NodeId::new(raw).filter(|n| !n.is_broadcast()) {
        Some(n) => n,
        None => {
            println!("invalid node id 0x{:02x} (1..=127)", raw);
            crate::exit(3)
        }
    }
}

/// The upload keys of this board ([`crate::keys::upload_keys`]), or exit(3).
pub fn upload_keys_or_exit() -> KeyRing {
    match crate::keys::upload_keys() {
        Ok(k) => k,
        Err(e) => {
            println!(
                "invalid upload key in {} (64 hex digits of an Ed25519 public key)",
                e.source
            );
            crate::exit(3)
        }
    }
}

/// Like [`run_with`], with [`Options`]. Started by the boot stage (a
/// [`handoff`](crate::handoff::handoff)), the image reopens the flash, resumes its
/// slot (announcing the slot's version), takes firmware uploads and confirms a
/// trial boot once healthy (see [`Updater`]); booted directly by QEMU it runs
/// without flash, version 0.1.0.
pub fn run_with_options<A: Application>(
    board: Board,
    kind: NodeKind,
    app: A,
    options: Options,
    mut after_poll: impl FnMut(&mut A, u64),
) -> ! {
    let mut version = [0, 1, 0];
    let mut updater = None;
    if let Some(h) = crate::handoff::handoff() {
        println!(
            "started by the boot stage from slot {:?}, trial {}",
            h.slot, h.trial
        );
        let node = node_id_or_exit(&board);
        let opened = open_slots(node, upload_keys_or_exit()).and_then(|mut slots| {
            let header = slots.resume(h.slot).map_err(|e| {
                println!("flash: resume: {}", e);
                SlotsError::Slots(e)
            })?;
            Ok((slots, header))
        });
        match opened {
            Ok((slots, header)) => {
                version = header.version;
                updater = Some(Updater::new(
                    slots,
                    board.clock.now_us(),
                    h.trial,
                    options.confirm_trial,
                ));
            }
            Err(_) => println!("running without flash: no updates, no confirmation"),
        }
    }
    run_node(
        board,
        kind,
        version,
        WithFirmware { app, updater },
        move |w, now| after_poll(&mut w.app, now),
    )
}

fn run_node<A: Application>(
    mut board: Board,
    kind: NodeKind,
    version: [u8; 3],
    app: WithFirmware<A>,
    mut after_poll: impl FnMut(&mut WithFirmware<A>, u64),
) -> ! {
    let node_id = node_id_or_exit(&board);
    // SAFETY: `run_node` never returns and is called once per image, so these are
    // the only references to the plan slots for the rest of the program.
    let [slot_a, slot_b] = unsafe { &mut *core::ptr::addr_of_mut!(PLAN_SLOTS) };
    let keys = upload_keys_or_exit();
    let mut config = NodeConfig::new(node_id, kind).with_upload_keys(keys);
    config.upload_window = UPLOAD_WINDOW;
    config.version = version;
    let plan_counter = app.updater.as_ref().map(|u| u.rx.manager().plan_counter());
    let mut node: Node<'_, WithFirmware<A>, CanFrame> = Node::new(config, app, slot_a, slot_b);
    if let Some(counter) = plan_counter {
        node.restore_upload_counter(counter);
        println!("plan upload counter {} (from flash)", counter);
    }
    for key in keys.keys() {
        let id = key.key_id();
        println!(
            "upload key id {:02x}{:02x}{:02x}{:02x}{}",
            id[0],
            id[1],
            id[2],
            id[3],
            if *key == protocol::auth::DEV_PUBLIC_KEY {
                " (development key)"
            } else {
                ""
            }
        );
    }
    println!("uploads {}", keys.trust().name());
    println!(
        "{} node 0x{:02x} up: boot 0x{:03x}, heartbeat 0x{:03x}, echo 0x{:03x} -> 0x{:03x}, version {}.{}.{}",
        board.info.name,
        node_id.raw(),
        protocol::MessageClass::Boot.id(node_id).as_raw(),
        protocol::MessageClass::Heartbeat.id(node_id).as_raw(),
        ECHO_REQUEST_BASE + u16::from(node_id.raw()),
        ECHO_REPLY_BASE + u16::from(node_id.raw()),
        version[0],
        version[1],
        version[2],
    );
    let clock = board.clock;
    let mut next_stats = clock.now_us() + STATS_PERIOD_US;
    let mut next_bus_check = clock.now_us();
    let mut plans_seen = 0;
    let mut drive_seen = node.drive();
    let mut overruns_seen = 0;
    let mut can = EchoDiag::new(&mut board.can, node_id);
    let mut loops: u32 = 0;
    let idle = crate::idle::Idle::init();
    let time_scale = crate::time::time_scale();
    // (frames received, when that count last changed, resets in this silence)
    let mut rx_seen = (0u32, clock.now_us(), 0u32);
    loop {
        loops = loops.wrapping_add(1);
        let now = clock.now_us();
        let rx_before = can.can.counters().rx_frames;
        node.poll(&mut can, now);
        let rx = can.can.counters().rx_frames;
        if rx != rx_seen.0 {
            rx_seen = (rx, now, 0);
        } else if now.saturating_sub(rx_seen.1) >= RX_SILENCE_RESET_US && can.can.tx_idle() {
            rx_seen.1 = now;
            if can.can.reset().is_ok() {
                rx_seen.2 = rx_seen.2.wrapping_add(1);
                // Once per silence: the first reset is the one that matters.
                if rx_seen.2 == 1 {
                    println!("rx silent for 1 s after {rx} frames: controller reset");
                }
            }
        }
        if now >= next_bus_check {
            next_bus_check = now + BUS_CHECK_PERIOD_US;
            let s = can.can.status();
            node.note_bus_health(node_shell::BusHealth {
                tx_error_counter: s.tx_error_counter,
                rx_error_counter: s.rx_error_counter,
                error_warning: s.error_warning,
                bus_off: s.bus_off,
            });
        }
        after_poll(node.app_mut(), now);
        let faults = node.faults();
        if let Some(u) = node.app_mut().updater.as_mut()
            && u.tick(now, faults) == UpdaterAction::Reset
        {
            crate::reset()
        }
        if node.drive() != drive_seen {
            // Board time of every drive change: a run's stop is judged by when each
            // board went safe, and its log says so even when its report was lost.
            println!(
                "drive: {:?} -> {:?} at t_us={} faults=0x{:04x}",
                drive_seen,
                node.drive(),
                now,
                node.faults().0
            );
            drive_seen = node.drive();
        }
        let stats = node.stats();
        if stats.plans_committed != plans_seen {
            plans_seen = stats.plans_committed;
            if let Some(c) = node.committed_plan() {
                println!(
                    "plan committed: {} bytes, crc32 0x{:08x}, upload counter {}",
                    c.len,
                    c.crc32,
                    node.upload_counter()
                );
            }
        }
        if now >= next_stats {
            next_stats = now + STATS_PERIOD_US;
            if stats.rx_overruns != overruns_seen {
                overruns_seen = stats.rx_overruns;
                println!("overrun: total {}", stats.rx_overruns);
            }
            println!(
                "stats t_ms={} loops={} state={:?} drive={:?} faults=0x{:04x} rx={} ignored={} transport_errors={} decode_errors={} overruns={} plans={} refused={} echo={} tx_dropped={}",
                now / 1000,
                loops,
                node.state(),
                node.drive(),
                node.faults().0,
                stats.rx_frames,
                stats.rx_ignored,
                stats.transport_errors,
                stats.decode_errors,
                stats.rx_overruns,
                stats.plans_committed,
                stats.uploads_refused,
                can.echoed,
                stats.tx_dropped,
            );
            loops = 0;
        }
        // Halt only in a quiet moment and never past the application's next work: a
        // frame received or one waiting to go out means more may follow at once (an
        // upload window, a burst of replies), and an application behind its schedule
        // needs every cycle.
        let quiet = rx == rx_before && node.tx_queued() == 0;
        if quiet && let Some(idle) = &idle {
            let board_us = match Application::next_work_us(node.app()) {
                Some(at) => at.saturating_sub(clock.now_us()),
                None => IDLE_UNSCHEDULED_US,
            };
            let wall_us = board_us.saturating_mul(time_scale).min(IDLE_WALL_US);
            idle.pause_ns(wall_us as u32 * 1_000);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::messages::NackReason;

    /// The node shell alone, refusing every plan content with `reason`.
    struct Refusing(NackReason, node_shell::ShellOnly);

    impl Layer for Refusing {
        type Inner = node_shell::ShellOnly;
        fn inner(&self) -> &node_shell::ShellOnly {
            &self.1
        }
        fn inner_mut(&mut self) -> &mut node_shell::ShellOnly {
            &mut self.1
        }
        fn check_plan(&self, _: &[u8]) -> Result<(), NackReason> {
            Err(self.0)
        }
    }

    #[test]
    fn an_emergency_stop_alone_does_not_fail_a_trial_image() {
        assert!(trial_healthy(Faults::NONE));
        assert!(trial_healthy(Faults::EMERGENCY_STOP));
        for own in [
            Faults::FOLLOWING_ERROR,
            Faults::LOOP_OVERRUN,
            Faults::ENCODER_JUMP,
        ] {
            assert!(!trial_healthy(own), "{own:?}");
            assert!(!trial_healthy(own.union(Faults::EMERGENCY_STOP)), "{own:?}");
        }
    }

    #[test]
    fn the_firmware_wrapper_keeps_the_applications_plan_check() {
        // A whole plan is valid content of a known kind: the default check accepts it,
        // the wrapped application's refusal must win.
        let step = protocol::plan::PlanStep {
            t_s: 0.0,
            object_pose_world: protocol::plan::Pose::IDENTITY,
            sliding_finger: protocol::plan::NO_SLIDING_FINGER,
            fingertip_palm_m: [[0.0; 3]; 3],
            finger_joints_rad: [[0.0; 3]; 3],
            arm_joints_rad: [0.0; 6],
        };
        let mut buf = [0u8; 256];
        let len = protocol::plan::encode_into([&step], &mut buf).expect("encode");
        let plan = &buf[..len];
        let shell = node_shell::ShellOnly::default();
        assert_eq!(shell.check_plan(plan), Ok(()));
        let wrapped = WithFirmware {
            app: Refusing(NackReason::WrongContent, shell),
            updater: None,
        };
        assert_eq!(
            Application::check_plan(&wrapped, plan),
            Err(NackReason::WrongContent)
        );
    }
}
