//! `host-planner upload [--iface IFACE] PLAN`: upload a plan file to the boards.
//!
//! Every board gets the whole plan (each firmware reads the fields it needs: the ARC
//! boards the arm joints of their axes, the hand controller the fingertip targets).
//! After each upload the host reads the board's `PlanCrc32` and `PlanLength`
//! parameters back and compares them with the file, so a board that acknowledged but
//! stored something else is caught. Without `--iface` the boards are simulated on the
//! in-process bus.

use std::path::Path;

use host_link::{Clock, HostLink, LinkError, SimClock, SystemClock, Upload};
use protocol::messages::{BulkTarget, ParamId, ParamRequest, ParamValue};
use protocol::plan::{Plan, PlanError};
use protocol::{Message, MessageClass, NodeId};

use crate::demo::BOARDS;
use crate::sim::SimBoard;

/// Chunk size of plan uploads, bytes.
pub const CHUNK_LEN: usize = 1024;

/// Errors of an upload.
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    /// The plan file could not be read.
    #[error("cannot read plan file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a valid plan.
    #[error("{path} is not a valid plan: {source}")]
    Plan {
        /// The file.
        path: String,
        /// Why.
        source: PlanError,
    },
    /// The interface could not be opened.
    #[error("cannot open CAN interface {iface}: {source}")]
    Open {
        /// Interface name.
        iface: String,
        /// Why.
        source: std::io::Error,
    },
    /// The transfer failed.
    #[error("board {node:#04x}: {source}")]
    Link {
        /// Board node id.
        node: u8,
        /// Why.
        source: LinkError,
    },
    /// The board's stored plan differs from the file.
    #[error(
        "board {node:#04x} reports plan CRC {reported:#010x} and length {len}, the file has {expected:#010x}"
    )]
    Verify {
        /// Board node id.
        node: u8,
        /// CRC the board reports.
        reported: u32,
        /// Length the board reports.
        len: u32,
        /// CRC of the file.
        expected: u32,
    },
    /// The board did not answer a parameter read.
    #[error("board {node:#04x} did not answer the plan CRC read")]
    NoAnswer {
        /// Board node id.
        node: u8,
    },
}

/// Result per board.
#[derive(Clone, Debug)]
pub struct BoardResult {
    /// Board node id.
    pub node: u8,
    /// Bytes uploaded.
    pub bytes: usize,
    /// Retransmitted requests.
    pub retries: u32,
    /// Wall (or simulated) seconds.
    pub seconds: f64,
}

/// Read and validate a plan file (postcard form).
pub fn read_plan(path: &Path) -> Result<(Plan, Vec<u8>), UploadError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| UploadError::Read {
        path: shown.clone(),
        source,
    })?;
    let plan = Plan::decode(&bytes).map_err(|source| UploadError::Plan {
        path: shown,
        source,
    })?;
    Ok((plan, bytes))
}

fn read_u32_param<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    node: NodeId,
    id: ParamId,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
) -> Result<u32, UploadError> {
    let link = |source| UploadError::Link {
        node: node.raw(),
        source,
    };
    // Idempotent: asked again when the request or the answer was lost.
    let mut answer = None;
    for _ in 0..3 {
        host.send(node, &Message::ParamRequest(ParamRequest::Read(id)))
            .map_err(link)?;
        answer = host.wait_for(clock, 500_000, idle, |m| {
            m.node == node
                && m.class == MessageClass::ParamResponse
                && matches!(m.message(), Ok(Message::ParamResponse(p)) if p.id == id)
        });
        if answer.is_some() {
            break;
        }
    }
    match answer.as_ref().map(|r| r.message()) {
        Some(Ok(Message::ParamResponse(p))) => match p.result {
            Ok(ParamValue::U32(v)) => Ok(v),
            _ => Err(UploadError::NoAnswer { node: node.raw() }),
        },
        _ => Err(UploadError::NoAnswer { node: node.raw() }),
    }
}

/// Upload `bytes` to every node of `nodes` over `host`, verifying each board.
pub fn upload_to<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    nodes: &[NodeId],
    bytes: &[u8],
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    mut progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let expected = protocol::crc::crc32(bytes);
    let mut results = Vec::new();
    for &node in nodes {
        let link = |source| UploadError::Link {
            node: node.raw(),
            source,
        };
        let t0 = clock.now_us();
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: bytes,
            chunk_len: CHUNK_LEN,
        };
        let report = match host.upload(upload, clock, idle, |done| {
            progress(node, done, bytes.len())
        }) {
            Ok(r) => r,
            Err(e) => {
                // Leave the board clean: drop whatever it staged (the current plan stays).
                let abort = Message::BulkRequest(protocol::BulkRequest::Abort);
                let _ = host.send(node, &abort);
                return Err(link(e));
            }
        };
        let reported = read_u32_param(host, node, ParamId::PlanCrc32, clock, idle)?;
        let len = read_u32_param(host, node, ParamId::PlanLength, clock, idle)?;
        if reported != expected || len as usize != bytes.len() {
            return Err(UploadError::Verify {
                node: node.raw(),
                reported,
                len,
                expected,
            });
        }
        results.push(BoardResult {
            node: node.raw(),
            bytes: bytes.len(),
            retries: report.bulk.retries,
            seconds: (clock.now_us() - t0) as f64 * 1e-6,
        });
    }
    Ok(results)
}

/// The boards of the system (`demo::BOARDS`).
pub fn system_nodes() -> Vec<NodeId> {
    BOARDS
        .iter()
        .filter_map(|&(id, _, _)| NodeId::new(id))
        .collect()
}

/// Upload over a SocketCAN interface.
pub fn upload_socketcan(
    iface: &str,
    nodes: &[NodeId],
    bytes: &[u8],
    progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    use socketcan::{CanSocket, Socket};
    let open = |source| UploadError::Open {
        iface: iface.to_string(),
        source,
    };
    let sock = CanSocket::open(iface).map_err(open)?;
    sock.set_nonblocking(true).map_err(open)?;
    let mut host = HostLink::new(sock);
    let mut clock = SystemClock::default();
    let mut idle = |_| std::thread::sleep(std::time::Duration::from_micros(100));
    upload_to(&mut host, nodes, bytes, &mut clock, &mut idle, progress)
}

/// Upload to simulated boards on the in-process bus (no faults).
pub fn upload_in_process(
    bytes: &[u8],
    progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let bus = virtual_can::VirtualBus::default();
    let mut host = HostLink::new(bus.attach());
    let mut boards: Vec<SimBoard> = BOARDS
        .iter()
        .filter_map(|&(id, kind, _)| {
            Some(SimBoard::new(
                NodeId::new(id)?,
                kind,
                bytes.len().max(1024),
                32,
                bus.attach(),
            ))
        })
        .collect();
    let mut clock = SimClock {
        now_us: 0,
        step_us: 20,
    };
    let mut idle = |now: u64| {
        for b in boards.iter_mut() {
            b.poll(now);
        }
    };
    upload_to(
        &mut host,
        &system_nodes(),
        bytes,
        &mut clock,
        &mut idle,
        progress,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_process_upload_verifies_every_board() {
        let bytes = crate::demo::demo_plan(100).encode().unwrap();
        let mut seen = std::collections::BTreeSet::new();
        let results = upload_in_process(&bytes, |n, _, _| {
            seen.insert(n.raw());
        })
        .unwrap();
        assert_eq!(results.len(), 3);
        assert!(results.iter().all(|r| r.bytes == bytes.len()));
        assert_eq!(seen.len(), 3);
    }

    #[test]
    fn bad_files_are_refused_with_the_path() {
        let dir = std::env::temp_dir().join(format!("upload-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.plan");
        let e = read_plan(&missing).unwrap_err();
        assert!(e.to_string().contains("missing.plan"), "{e}");
        let junk = dir.join("junk.plan");
        std::fs::write(&junk, b"VPLN but not really a plan").unwrap();
        let e = read_plan(&junk).unwrap_err();
        assert!(matches!(e, UploadError::Plan { .. }), "{e}");
        assert!(e.to_string().contains("junk.plan"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
