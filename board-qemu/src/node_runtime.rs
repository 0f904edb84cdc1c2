//! The node runtime of the images: `node_shell::Node` on this board's SJA1000, plus the
//! board-level echo diagnostic and a stats line on serial once a second.
//!
//! Echo diagnostic: a data frame on `0x600 + node` (the id range the protocol leaves
//! to tools) is sent back unchanged on `0x680 + node`; remote frames likewise as remote
//! frames of the same DLC. It measures round trips and lets can-utils talk to a node
//! without knowing the protocol; everything else goes to the node shell.

use crate::board::{Board, BoardCan};
use crate::frame::CanFrame;
use crate::println;
use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};
use heapless::Deque;
use node_shell::{Application, Node, NodeConfig};
use protocol::NodeId;
use protocol::auth::PublicKey;
use protocol::messages::NodeKind;

/// Plan storage per slot (two slots: current and staging).
pub const PLAN_CAPACITY: usize = 64 * 1024;
/// First id of the echo diagnostic requests (`+ node`).
pub const ECHO_REQUEST_BASE: u16 = 0x600;
/// First id of the echo diagnostic replies (`+ node`).
pub const ECHO_REPLY_BASE: u16 = 0x680;
/// Flow control window announced to uploaders. QEMU's SJA1000 model has a 64-byte
/// receive FIFO (five 8-byte standard frames) and drops frames silently beyond it,
/// and the bridge from SocketCAN may hand it a whole window at once: 4 frames fit.
pub const UPLOAD_WINDOW: u8 = 4;
/// Stats line period on serial.
pub const STATS_PERIOD_US: u64 = 1_000_000;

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

/// Whether the image should run its control application (fw_cfg `opt/application`,
/// default 1). With 0 the node runs the node shell alone ([`node_shell::ShellOnly`]):
/// the bus behaviour without control loops, for protocol tests on emulators too slow
/// to hold the loops' rates in real time (two levels of TCG in the test VM).
pub fn application_enabled() -> bool {
    crate::fw_cfg::read_u32("opt/application") != Some(0)
}

/// The key plan uploads must be signed with: fw_cfg `opt/upload_key` (the Ed25519
/// public key as 64 hex digits) if given, else the development key compiled in
/// ([`protocol::auth::DEV_PUBLIC_KEY`]). `Err` when the option is present but not a
/// valid key: the image then refuses to run rather than fall back to another key.
pub fn upload_key() -> Result<PublicKey, ()> {
    let mut buf = [0u8; 80];
    match crate::fw_cfg::read_file("opt/upload_key", &mut buf) {
        Ok(n) if n <= buf.len() => {
            // fw_cfg strings may carry a trailing NUL.
            let text = &buf[..n];
            let text = text.strip_suffix(&[0]).unwrap_or(text);
            PublicKey::from_hex(text)
                .filter(PublicKey::is_valid)
                .ok_or(())
        }
        Ok(_) => Err(()),
        Err(_) => Ok(protocol::auth::DEV_PUBLIC_KEY),
    }
}

/// Run the node forever: `app` is the firmware's application.
pub fn run<A: Application>(board: Board, kind: NodeKind, app: A) -> ! {
    run_with(board, kind, app, |_, _| {})
}

/// Like [`run`], with `after_poll(app, now_us)` called after every node poll (a
/// simulated plant follows the real time there).
pub fn run_with<A: Application>(
    mut board: Board,
    kind: NodeKind,
    app: A,
    mut after_poll: impl FnMut(&mut A, u64),
) -> ! {
    let Some(node_id) = NodeId::new(board.node_id).filter(|n| !n.is_broadcast()) else {
        println!("invalid node id 0x{:02x} (1..=127)", board.node_id);
        crate::exit(3)
    };
    // SAFETY: `run` never returns and is called once per image, so these are the only
    // references to the plan slots for the rest of the program.
    let [slot_a, slot_b] = unsafe { &mut *core::ptr::addr_of_mut!(PLAN_SLOTS) };
    let Ok(key) = upload_key() else {
        println!("invalid fw_cfg opt/upload_key (64 hex digits of an Ed25519 public key)");
        crate::exit(3)
    };
    let mut config = NodeConfig::new(node_id, kind).with_upload_key(key);
    config.upload_window = UPLOAD_WINDOW;
    let mut node: Node<'_, A, CanFrame> = Node::new(config, app, slot_a, slot_b);
    let id = key.key_id();
    println!(
        "upload key id {:02x}{:02x}{:02x}{:02x}{}",
        id[0],
        id[1],
        id[2],
        id[3],
        if key == protocol::auth::DEV_PUBLIC_KEY {
            " (development key)"
        } else {
            ""
        }
    );
    println!(
        "{} node 0x{:02x} up: boot 0x{:03x}, heartbeat 0x{:03x}, echo 0x{:03x} -> 0x{:03x}",
        board.info.name,
        node_id.raw(),
        protocol::MessageClass::Boot.id(node_id).as_raw(),
        protocol::MessageClass::Heartbeat.id(node_id).as_raw(),
        ECHO_REQUEST_BASE + u16::from(node_id.raw()),
        ECHO_REPLY_BASE + u16::from(node_id.raw()),
    );
    let clock = board.clock;
    let mut next_stats = clock.now_us() + STATS_PERIOD_US;
    let mut plans_seen = 0;
    let mut overruns_seen = 0;
    let mut can = EchoDiag::new(&mut board.can, node_id);
    let mut loops: u32 = 0;
    loop {
        loops = loops.wrapping_add(1);
        let now = clock.now_us();
        node.poll(&mut can, now);
        after_poll(node.app_mut(), now);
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
    }
}
