//! Step 2 and 3 of the demo: each board's part uploaded to its simulated board over the
//! faulty in-memory bus, verified on the board, and the traffic that took counted.

use embedded_can::Frame;
use host_link::{HostLink, SimClock, Upload};
use host_ops::sealer::Sealer;
use protocol::messages::BulkTarget;
use protocol::plan::Plan;
use protocol::{FrameId, MessageClass};
use system_sim::SimBoard;
use virtual_can::{FaultConfig, VirtualBus};

use super::{BoardUpload, DemoError, DemoOptions, DemoReport, PlanningSummary, Traffic};

/// Split `plan` into the boards' parts, upload each to its simulated board over the
/// faulty bus and verify it.
pub fn upload_plan(
    options: DemoOptions,
    plan: &Plan,
    planning: Option<PlanningSummary>,
    progress: &mut dyn FnMut(&'static str, usize, usize),
) -> Result<DemoReport, DemoError> {
    let bytes = plan.encode()?;
    // The parts in roster order, each checked against the joint limits before any is sent.
    let parts: Vec<Vec<u8>> = host_ops::upload::split_plan(plan)?
        .into_iter()
        .map(|p| p.bytes)
        .collect();
    let bus = VirtualBus::new(FaultConfig::uniform(options.seed, options.fault_rate));
    bus.record();
    let mut rig = Rig {
        host: HostLink::new(bus.attach()),
        boards: sim_boards(&bus, &parts, options.window),
        // 1 Mbit/s: one 8-byte frame takes about 110-135 us; the host polls every 20 us.
        clock: SimClock {
            now_us: 0,
            step_us: 20,
        },
    };
    let mut uploads = Vec::new();
    let mut fault_free = 0;
    for (i, part) in parts.iter().enumerate() {
        let (upload, sealed) = rig.upload(i, part, options.chunk_len, progress)?;
        fault_free += fault_free_data_bytes(&sealed, options.chunk_len);
        uploads.push(upload);
    }
    let (bulk_to_nodes, bulk_from_nodes, other) = traffic(&bus);
    Ok(DemoReport {
        options,
        planning,
        steps: plan.steps.len(),
        plan_bytes: bytes.len(),
        crc32: protocol::crc::crc32(&bytes),
        part_bytes: parts.iter().map(Vec::len).sum(),
        boards: uploads,
        bulk_to_nodes,
        bulk_from_nodes,
        other,
        faults: bus.stats(),
        fault_free_data_bytes: fault_free,
        execution: None,
    })
}

/// The host and the roster's simulated boards (node shells that check their part) on
/// one bus, in simulated time.
struct Rig {
    host: HostLink<virtual_can::VirtualCan>,
    boards: Vec<SimBoard>,
    clock: SimClock,
}

/// The roster's boards, each with plan slots for the largest part and its trailer.
fn sim_boards(bus: &VirtualBus, parts: &[Vec<u8>], window: u8) -> Vec<SimBoard> {
    let capacity = parts.iter().map(Vec::len).max().unwrap_or(0).max(1024);
    topology::BOARDS
        .iter()
        .map(|b| {
            SimBoard::for_board(
                b,
                capacity + protocol::auth::TRAILER_LEN,
                window,
                bus.attach(),
            )
        })
        .collect()
}

impl Rig {
    /// Seal `part` for roster board `i` (its counter + 1, development key), upload it
    /// in `chunk_len` chunks and check what the board stored; the result and the
    /// sealed bytes.
    fn upload(
        &mut self,
        i: usize,
        part: &[u8],
        chunk_len: usize,
        progress: &mut dyn FnMut(&'static str, usize, usize),
    ) -> Result<(BoardUpload, Vec<u8>), DemoError> {
        let board = &topology::BOARDS[i];
        let node = board.node;
        let boards = &mut self.boards;
        let mut idle = |now: u64| {
            for b in boards.iter_mut() {
                b.poll(now);
            }
        };
        let mut sealer = Sealer::new(host_ops::upload::dev_signing_key());
        let (_, sealed) = host_ops::upload::seal_next(
            &mut self.host,
            node,
            &mut sealer,
            part,
            &mut self.clock,
            &mut idle,
        )?;
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: &sealed,
            chunk_len,
        };
        let report = self
            .host
            .upload(upload, &mut self.clock, &mut idle, |done| {
                progress(board.name, done, sealed.len())
            })?;
        verify_stored(&self.boards[i], node.raw(), &sealed, part)?;
        let upload = BoardUpload {
            name: board.name,
            node: node.raw(),
            bytes: part.len(),
            report,
        };
        Ok((upload, sealed))
    }
}

/// Board `node` stored exactly the sealed upload, and its payload is `part`.
fn verify_stored(board: &SimBoard, node: u8, sealed: &[u8], part: &[u8]) -> Result<(), DemoError> {
    let mismatch = |detail: String| DemoError::Mismatch { node, detail };
    if board.node.plan_content() != Some(sealed) {
        return Err(mismatch(
            "stored content differs from the sealed upload".into(),
        ));
    }
    match board.node.plan() {
        Some(s) if s == part => Ok(()),
        Some(s) => Err(mismatch(format!(
            "{} bytes stored, {} sent",
            s.len(),
            part.len()
        ))),
        None => Err(mismatch("nothing committed".into())),
    }
}

/// The bus's recorded frames by group: plan chunks (host to boards), flow control and
/// acks (boards to host), everything else (boot, heartbeats).
fn traffic(bus: &VirtualBus) -> (Traffic, Traffic, Traffic) {
    let mut bulk_to_nodes = Traffic::default();
    let mut bulk_from_nodes = Traffic::default();
    let mut other = Traffic::default();
    for f in bus.take_log() {
        let group = match FrameId::parse(f.id()).map(|id| id.class) {
            Some(MessageClass::BulkToNode) => &mut bulk_to_nodes,
            Some(MessageClass::BulkFromNode) => &mut bulk_from_nodes,
            _ => &mut other,
        };
        group.add(f.id(), f.data());
    }
    (bulk_to_nodes, bulk_from_nodes, other)
}

/// Data bytes of the frames that carry `content` in `chunk_len` chunks, with no
/// retransmission: the exact frames the transport builds.
fn fault_free_data_bytes(content: &[u8], chunk_len: usize) -> u64 {
    let mut buf = vec![0u8; chunk_len + protocol::messages::CHUNK_OVERHEAD];
    let mut total = 0;
    for (i, part) in content.chunks(chunk_len).enumerate() {
        let m = protocol::Message::BulkRequest(protocol::BulkRequest::Chunk {
            offset: (i * chunk_len) as u32,
            data: part,
        });
        let Ok(encoded) = m.encode(&mut buf) else {
            continue;
        };
        let Ok(mut seg) =
            protocol::transport::Segmenter::new(encoded, protocol::transport::Mode::Stream)
        else {
            continue;
        };
        while let Ok(Some(f)) = seg.poll_frame(0) {
            total += f.as_slice().len() as u64;
        }
    }
    total
}
