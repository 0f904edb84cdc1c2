//! `host-planner upload [--iface IFACE] [--key FILE] PLAN`: upload a plan file to the
//! boards.
//!
//! The plan is split into the boards' parts ([`split_plan`]; which board gets which
//! part comes from the roster [`topology::BOARDS`]): each ARC board gets the arm
//! joint trajectory of its axes, the hand controller the hand trajectory
//! ([`protocol::trajectory`]). Each part is sealed for its board
//! ([`protocol::auth`]): the host reads the board's last accepted upload counter
//! (`ParamId::UploadCounter`), signs part, board id and counter + 1, and uploads
//! `part || trailer`. After each upload the host reads the board's `PlanCrc32` and
//! `PlanLength` parameters back and compares them with the sealed content, so a board
//! that acknowledged but stored something else is caught. A board refuses a part that
//! is not its own at commit (`NackReason::WrongContent`); refusals are final, lost
//! frames are retried. Without `--iface` the boards are simulated on the in-process
//! bus, each checking its part.
//!
//! The signing key is a file holding the 32-byte Ed25519 seed as 64 hex digits
//! ([`load_signing_key`]); without `--key` the development key
//! ([`DEV_SIGNING_KEY`], public, never for production) is used, which the simulated
//! boards and the QEMU images accept by default.

use std::path::Path;

use host_link::client::{self, Polled, Retry};
use host_link::{Clock, HostLink, LinkError, SimClock, Upload};
use protocol::auth::{SealError, SigningKey};
use protocol::bulk::BulkError;
use protocol::messages::{BulkTarget, NackReason, ParamId};
use protocol::plan::{Plan, PlanError};
use protocol::{Message, NodeId};

use crate::sealer::{SealFailure, Sealer};
use system_sim::SimBoard;
use topology::BOARDS;

/// One board's upload: its node id and its part of the plan, encoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    /// The board.
    pub node: NodeId,
    /// Its part of the plan, encoded (before sealing).
    pub bytes: Vec<u8>,
}

/// Chunk size of plan uploads, bytes.
pub const CHUNK_LEN: usize = 1024;

/// Seed of the development signing key: RFC 8032's first test key, public, **never
/// for production** (see [`protocol::auth::DEV_SIGNING_SEED`]).
pub const DEV_SIGNING_KEY: [u8; 32] = protocol::auth::DEV_SIGNING_SEED;

/// Parameter reads are resent when no answer comes within a second (reads are
/// idempotent; a lossy bus may drop the request or the response).
const PARAM_READ: Retry = Retry {
    tries: 3,
    timeout_us: 1_000_000,
};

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
    /// The plan could not be split into a board's part.
    #[error("board {node:#04x}: cannot split its part out of the plan: {source}")]
    Split {
        /// Board node id.
        node: u8,
        /// Why.
        source: PlanError,
    },
    /// A board's part breaks a joint limit as the board would play it; nothing was
    /// sent (every board would refuse it at commit).
    #[error("board {node:#04x}: its part is outside the joint limits, nothing was sent: {source}")]
    OutOfLimits {
        /// Board node id.
        node: u8,
        /// The first step and joint, and which limit.
        source: topology::limits::TrajectoryError,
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
    /// The board did not answer the upload counter read (a firmware without signed
    /// uploads answers `Unknown`).
    #[error("board {node:#04x} did not report its upload counter")]
    NoCounter {
        /// Board node id.
        node: u8,
    },
    /// The host will not seal with the counter the board reports, or could not
    /// record the counter it sealed with ([`crate::sealer`]).
    #[error("board {node:#04x}: {source}")]
    Counter {
        /// Board node id.
        node: u8,
        /// Why.
        source: crate::sealer::CounterError,
    },
    /// The signing key file could not be read or is malformed.
    #[error("signing key {path}: {reason}")]
    Key {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The plan could not be sealed for the board.
    #[error("board {node:#04x}: cannot seal the plan: {source}")]
    Seal {
        /// Board node id.
        node: u8,
        /// Why.
        source: SealError,
    },
}

/// Result per board.
#[derive(Clone, Debug)]
pub struct BoardResult {
    /// Board node id.
    pub node: u8,
    /// Bytes uploaded (the sealed content: the board's part and signature trailer).
    pub bytes: usize,
    /// Upload counter the plan was sealed with.
    pub counter: u32,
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

/// After a failed upload, drop what the board staged of it (its current plan or
/// image stays), unless the board refused the `Begin` itself: then nothing of this
/// host's is open, and an `Abort` would end another host's upload (`Busy`).
pub(crate) fn leave_clean<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    node: NodeId,
    error: &LinkError,
) {
    let refused_at_begin = matches!(
        error.refusal(),
        Some(
            NackReason::Busy
                | NackReason::NoKey
                | NackReason::WrongState
                | NackReason::BadTarget
                | NackReason::TooLarge
        )
    );
    if !refused_at_begin {
        let _ = host.send(node, &Message::BulkRequest(protocol::BulkRequest::Abort));
    }
}

/// Read the u32 parameter `id` of `node` ([`PARAM_READ`] tries).
pub(crate) fn read_u32_param<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    node: NodeId,
    id: ParamId,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
) -> Result<u32, UploadError> {
    let mut x = Polled { host, clock, idle };
    client::read_u32(&mut x, node, id, PARAM_READ)
        .map_err(|source| UploadError::Link {
            node: node.raw(),
            source,
        })?
        .ok_or(UploadError::NoAnswer { node: node.raw() })
}

/// Read a signing key file: the 32-byte Ed25519 seed as 64 hex digits (whitespace
/// around them allowed).
pub fn load_signing_key(path: &Path) -> Result<SigningKey, UploadError> {
    let shown = path.display().to_string();
    let text = std::fs::read(path).map_err(|e| UploadError::Key {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    protocol::auth::parse_hex32(&text)
        .and_then(SigningKey::from_seed)
        .ok_or(UploadError::Key {
            path: shown,
            reason: "expected a non-zero 32-byte seed as 64 hex digits".into(),
        })
}

/// The development signing key ([`DEV_SIGNING_KEY`]): public, never for production.
pub fn dev_signing_key() -> SigningKey {
    SigningKey::dev()
}

/// Seal `part` (encoded) for `node`'s next plan upload: read the board's last
/// accepted counter and seal with `sealer`'s next one ([`Sealer::seal`], which
/// records it first). The counter and `part || trailer`.
pub fn seal_next<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    node: NodeId,
    sealer: &mut Sealer,
    part: &[u8],
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
) -> Result<(u32, Vec<u8>), UploadError> {
    let id = ParamId::UploadCounter(BulkTarget::Plan);
    let reported = read_u32_param(host, node, id, clock, idle)
        .map_err(|_| UploadError::NoCounter { node: node.raw() })?;
    let raw = node.raw();
    sealer
        .seal(BulkTarget::Plan, node, reported, part)
        .map_err(|e| match e {
            SealFailure::Counter(source) => UploadError::Counter { node: raw, source },
            SealFailure::Sign(source) => UploadError::Seal { node: raw, source },
        })
}

/// Each roster board ([`BOARDS`]) with its part of `plan`, encoded: what it is
/// uploaded. Every part is checked against the joint limits first
/// ([`topology::limits::check_part`], the boards' own commit check), so a plan a
/// board would refuse is never sent.
pub fn split_plan(plan: &Plan) -> Result<Vec<Part>, UploadError> {
    BOARDS
        .iter()
        .map(|b| (b.node, b.part()))
        .map(|(node, part)| {
            let bytes = plan.split(part).map_err(|source| UploadError::Split {
                node: node.raw(),
                source,
            })?;
            topology::limits::check_part(&bytes, part).map_err(|source| {
                UploadError::OutOfLimits {
                    node: node.raw(),
                    source,
                }
            })?;
            Ok(Part { node, bytes })
        })
        .collect()
}

/// Upload each of `parts` (node, encoded content) over `host`, sealed with the
/// development key ([`DEV_SIGNING_KEY`]), verifying each board. Boards configured with
/// another key refuse it ([`NackReason::BadSignature`]); use [`upload_sealed`]
/// to sign with a configured key.
pub fn upload_to<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    parts: &[Part],
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let mut sealer = Sealer::new(dev_signing_key());
    upload_sealed(host, parts, &mut sealer, clock, idle, progress)
}

/// Upload each of `parts` (node, encoded content) over `host`: per board, read its
/// upload counter, seal with `sealer` for that board and its next counter
/// ([`seal_next`]), upload (lost
/// frames retried, a refusal aborts cleanly: the board keeps what it had), and read
/// CRC and length back.
pub fn upload_sealed<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    parts: &[Part],
    sealer: &mut Sealer,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    mut progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let mut results = Vec::new();
    for &Part { node, ref bytes } in parts {
        let link = |source| UploadError::Link {
            node: node.raw(),
            source,
        };
        let t0 = clock.now_us();
        let (counter, sealed) = seal_next(host, node, sealer, bytes, clock, idle)?;
        let expected = protocol::crc::crc32(&sealed);
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: &sealed,
            chunk_len: CHUNK_LEN,
        };
        let outcome = host.upload(upload, clock, idle, |done| {
            progress(node, done, sealed.len())
        });
        let retries = match outcome {
            Ok(report) => report.bulk.retries,
            // The commit went through but its ack was lost and the resent upload now
            // reads as a replay: the read-back below decides.
            Err(LinkError::Upload {
                error: BulkError::Rejected(NackReason::Replayed),
                ..
            }) if read_u32_param(host, node, ParamId::PlanCrc32, clock, idle)
                .is_ok_and(|crc| crc == expected) =>
            {
                0
            }
            Err(e) => {
                leave_clean(host, node, &e);
                return Err(link(e));
            }
        };
        let reported = read_u32_param(host, node, ParamId::PlanCrc32, clock, idle)?;
        let len = read_u32_param(host, node, ParamId::PlanLength, clock, idle)?;
        if reported != expected || len as usize != sealed.len() {
            return Err(UploadError::Verify {
                node: node.raw(),
                reported,
                len,
                expected,
            });
        }
        results.push(BoardResult {
            node: node.raw(),
            bytes: sealed.len(),
            counter,
            retries,
            seconds: (clock.now_us() - t0) as f64 * 1e-6,
        });
    }
    Ok(results)
}

/// Upload `parts` over a SocketCAN interface, sealed by `sealer`.
pub fn upload_socketcan(
    iface: &str,
    parts: &[Part],
    sealer: &mut Sealer,
    progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let sock = host_link::socket::open(iface).map_err(|source| UploadError::Open {
        iface: iface.to_string(),
        source,
    })?;
    host_link::socket::in_real_time(sock, |host, clock, mut idle| {
        upload_sealed(host, parts, sealer, clock, &mut idle, progress)
    })
}

/// Upload `parts` to the roster's simulated boards on the in-process bus (no faults),
/// sealed by `sealer`; the boards accept the development key and only their own part
/// ([`system_sim::SimBoard::for_board`]).
pub fn upload_in_process(
    parts: &[Part],
    sealer: &mut Sealer,
    progress: impl FnMut(NodeId, usize, usize),
) -> Result<Vec<BoardResult>, UploadError> {
    let bus = virtual_can::VirtualBus::default();
    let mut host = HostLink::new(bus.attach());
    let capacity = parts
        .iter()
        .map(|p| p.bytes.len())
        .max()
        .unwrap_or(0)
        .max(1024);
    let mut boards: Vec<SimBoard> = BOARDS
        .iter()
        .map(|b| SimBoard::for_board(b, capacity + protocol::auth::TRAILER_LEN, 32, bus.attach()))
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
    upload_sealed(&mut host, parts, sealer, &mut clock, &mut idle, progress)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sealer::CounterError;

    /// A valid plan of `steps` steps for every board.
    fn demo_plan(steps: usize) -> Plan {
        test_fixtures::test_plan(steps, 0.25)
    }

    #[test]
    fn in_process_upload_gives_each_board_its_part_and_verifies_it() {
        let plan = demo_plan(100);
        let parts = split_plan(&plan).unwrap();
        // From the roster: joints 1-4, joints 5-6, the hand (100 steps of 21, 13 and
        // 77 bytes after 17, 17 and 15 header bytes).
        let lens: Vec<(u8, usize)> = parts
            .iter()
            .map(|p| (p.node.raw(), p.bytes.len()))
            .collect();
        assert_eq!(lens, [(0x11, 2117), (0x12, 1317), (0x20, 7715)]);
        let mut seen = std::collections::BTreeMap::new();
        let results = upload_in_process(
            &parts,
            &mut Sealer::new(dev_signing_key()),
            |n, done, total| {
                seen.insert(n.raw(), (done, total));
            },
        )
        .unwrap();
        assert_eq!(results.len(), 3);
        for (Part { node, bytes }, r) in parts.iter().zip(&results) {
            let sealed_len = bytes.len() + protocol::auth::TRAILER_LEN;
            assert_eq!((r.node, r.bytes, r.counter), (node.raw(), sealed_len, 1));
            // The last progress report of each board is its complete upload.
            assert_eq!(seen[&node.raw()], (sealed_len, sealed_len));
        }
    }

    #[test]
    fn a_board_given_another_boards_part_refuses_it_and_the_upload_aborts() {
        let plan = demo_plan(20);
        let mut parts = split_plan(&plan).unwrap();
        // Board 2's part to board 1, whole plan to the hand.
        parts[0].bytes = parts[1].bytes.clone();
        let e = upload_in_process(&parts, &mut Sealer::new(dev_signing_key()), |_, _, _| {})
            .unwrap_err();
        assert!(
            matches!(
                e,
                UploadError::Link {
                    node: 0x11,
                    source: LinkError::Upload {
                        error: BulkError::Rejected(NackReason::WrongContent),
                        ..
                    }
                }
            ),
            "{e}"
        );
        let mut parts = split_plan(&plan).unwrap();
        parts[2].bytes = plan.encode().unwrap();
        let e = upload_in_process(&parts, &mut Sealer::new(dev_signing_key()), |_, _, _| {})
            .unwrap_err();
        assert!(
            e.to_string().contains("0x20") && e.to_string().contains("WrongContent"),
            "{e}"
        );
    }

    /// A plan outside the joint limits is refused before anything is sent, naming the
    /// board, step and joint; the simulated boards refuse the same part at commit with
    /// the typed nack when it is sent anyway.
    #[test]
    fn a_plan_outside_the_joint_limits_is_refused_before_sending_and_by_the_boards() {
        let mut plan = demo_plan(20);
        for s in &mut plan.steps[12..] {
            s.arm_joints_rad[2] = 1e30;
        }
        let e = split_plan(&plan).unwrap_err();
        assert!(
            matches!(e, UploadError::OutOfLimits { node: 0x11, .. }),
            "{e}"
        );
        assert!(
            e.to_string()
                .contains("board 0x11: its part is outside the joint limits, nothing was sent: step 12: arm joint 3: position"),
            "{e}"
        );
        let good = split_plan(&demo_plan(20)).unwrap();
        let mut parts = good.clone();
        parts[0].bytes = plan.split(topology::ARC_1.part()).unwrap();
        let e = upload_in_process(&parts, &mut Sealer::new(dev_signing_key()), |_, _, _| {})
            .unwrap_err();
        assert!(
            matches!(
                e,
                UploadError::Link {
                    node: 0x11,
                    source: LinkError::Upload {
                        error: BulkError::Rejected(NackReason::OutOfLimits {
                            step: 12,
                            joint: 2,
                            kind: protocol::messages::LimitKind::Position,
                        }),
                        ..
                    }
                }
            ),
            "{e}"
        );
    }

    /// Two simulated boards on one bus: node 0x11 requires `key`, node 0x12 requires
    /// the development key.
    fn two_boards(
        key: protocol::auth::PublicKey,
    ) -> (HostLink<virtual_can::VirtualCan>, Vec<SimBoard>) {
        let bus = virtual_can::VirtualBus::default();
        let host = HostLink::new(bus.attach());
        let n1 = NodeId::new(0x11).unwrap();
        let n2 = NodeId::new(0x12).unwrap();
        let kind = protocol::messages::NodeKind::ArcAxes;
        let config = node_shell::NodeConfig::new(n1, kind).with_upload_key(key);
        let boards = vec![
            SimBoard::with_config(config, 8192, bus.attach()),
            SimBoard::new(n2, kind, 8192, 32, bus.attach()),
        ];
        (host, boards)
    }

    #[test]
    fn counters_advance_and_only_the_configured_key_is_accepted() {
        let mine = SigningKey::from_seed([0x5a; 32]).unwrap();
        let (mut host, mut boards) = two_boards(mine.public_key());
        let n1 = NodeId::new(0x11).unwrap();
        let first = demo_plan(20).encode().unwrap();
        let second = demo_plan(30).encode().unwrap();
        let mut clock = SimClock {
            now_us: 0,
            step_us: 20,
        };
        let mut sealer = Sealer::new(mine);
        for (round, plan) in [&first, &second, &first].into_iter().enumerate() {
            let r = upload_sealed(
                &mut host,
                &[Part {
                    node: n1,
                    bytes: plan.clone(),
                }],
                &mut sealer,
                &mut clock,
                &mut |now| boards.iter_mut().for_each(|b| b.poll(now)),
                |_, _, _| {},
            )
            .unwrap();
            assert_eq!(r[0].counter, round as u32 + 1);
        }
        let mut idle = |now: u64| boards.iter_mut().for_each(|b| b.poll(now));
        // The development key (upload_to) is refused by this board: nothing changes.
        let e = upload_to(
            &mut host,
            &[Part {
                node: n1,
                bytes: second.clone(),
            }],
            &mut clock,
            &mut idle,
            |_, _, _| {},
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                UploadError::Link {
                    node: 0x11,
                    source: LinkError::Upload {
                        error: BulkError::Rejected(NackReason::BadSignature),
                        ..
                    }
                }
            ),
            "{e}"
        );
        assert_eq!(boards[0].node.plan(), Some(&first[..]));
        assert_eq!(boards[0].node.upload_counter(), 3);
        // The board restarts with its counter at 0 (RAM): the host still seals past
        // what it sealed before, never counter 1 again.
        boards[0].node.restore_upload_counter(0);
        let r = upload_sealed(
            &mut host,
            &[Part {
                node: n1,
                bytes: second.clone(),
            }],
            &mut sealer,
            &mut clock,
            &mut |now| boards.iter_mut().for_each(|b| b.poll(now)),
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(r[0].counter, 4);
    }

    #[test]
    fn a_board_reporting_a_counter_near_the_end_gets_nothing_signed() {
        // What a spoofed answer of u32::MAX - 1 looks like: the board reports it.
        let key = SigningKey::dev();
        let (mut host, mut boards) = two_boards(key.public_key());
        boards[0].node.restore_upload_counter(u32::MAX - 1);
        let mut sealer = Sealer::new(key);
        let plan = demo_plan(20).encode().unwrap();
        let mut clock = SimClock {
            now_us: 0,
            step_us: 20,
        };
        let mut idle = |now: u64| boards.iter_mut().for_each(|b| b.poll(now));
        let e = upload_sealed(
            &mut host,
            &[Part {
                node: NodeId::new(0x11).unwrap(),
                bytes: plan,
            }],
            &mut sealer,
            &mut clock,
            &mut idle,
            |_, _, _| {},
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                UploadError::Counter {
                    node: 0x11,
                    source: CounterError::Implausible { reported }
                } if reported == u32::MAX - 1
            ),
            "{e}"
        );
        assert_eq!(boards[0].node.plan(), None, "nothing uploaded");
        assert_eq!(boards[0].node.upload_counter(), u32::MAX - 1);
    }

    #[test]
    fn a_lost_commit_ack_is_recognised_by_the_read_back() {
        // The board committed counter 1 but the host never saw the ack: uploading the
        // same sealed content again reads as a replay, and the read-back shows the
        // board holds exactly it.
        let (mut host, mut boards) = two_boards(protocol::auth::DEV_PUBLIC_KEY);
        let node = NodeId::new(0x12).unwrap();
        let plan = demo_plan(10).encode().unwrap();
        let sealed =
            protocol::auth::seal(&dev_signing_key(), BulkTarget::Plan, node, 1, &plan).unwrap();
        let mut clock = SimClock {
            now_us: 0,
            step_us: 20,
        };
        let mut idle = |now: u64| boards.iter_mut().for_each(|b| b.poll(now));
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: &sealed,
            chunk_len: CHUNK_LEN,
        };
        host.upload(upload, &mut clock, &mut idle, |_| {}).unwrap();
        let again = host.upload(upload, &mut clock, &mut idle, |_| {});
        assert!(matches!(
            again,
            Err(LinkError::Upload {
                error: BulkError::Rejected(NackReason::Replayed),
                ..
            })
        ));
        let crc = read_u32_param(&mut host, node, ParamId::PlanCrc32, &mut clock, &mut idle);
        assert_eq!(crc.unwrap(), protocol::crc::crc32(&sealed));
        // A fresh upload_to reads the counter and seals with 2.
        let r = upload_to(
            &mut host,
            &[Part {
                node,
                bytes: plan.clone(),
            }],
            &mut clock,
            &mut idle,
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(r[0].counter, 2);
    }

    #[test]
    fn key_files_are_64_hex_digits() {
        let dir = std::env::temp_dir().join(format!("upload-key-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.key");
        let hex: String = DEV_SIGNING_KEY.iter().map(|b| format!("{b:02x}")).collect();
        std::fs::write(&good, format!("{hex}\n")).unwrap();
        let key = load_signing_key(&good).unwrap();
        assert_eq!(key.public_key(), protocol::auth::DEV_PUBLIC_KEY);
        for (name, text) in [("short.key", &hex[..62]), ("zero.key", &"0".repeat(64)[..])] {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            let e = load_signing_key(&path).unwrap_err();
            assert!(matches!(e, UploadError::Key { .. }), "{e}");
            assert!(e.to_string().contains(name), "{e}");
        }
        let e = load_signing_key(&dir.join("missing.key")).unwrap_err();
        assert!(e.to_string().contains("missing.key"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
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
