//! Node scenarios: the node shell in the real firmware images, driven over SocketCAN by
//! the host side of the protocol (`host-link`): boot and heartbeat messages, NMT
//! transitions, parameters, the host-loss watchdog, and plan uploads (a good one, a
//! corrupted one, a truncated one, an invalid one; unsigned, wrongly signed, tampered
//! and replayed ones) with the node's stored plan checked after each.
//!
//! `vm_suite` is the only non-ignored test: it boots one Linux VM (or uses the host's
//! `vcan0`) and runs the `#[ignore]`d scenarios inside it.

use std::time::{Duration, Instant};

use host_link::socket::nap;
use host_link::{Clock, HostLink, Received, SystemClock, Upload};
use protocol::auth::{SigningKey, seal};
use protocol::messages::{
    BulkResponse, BulkStage, BulkTarget, DriveState, Faults, NackReason, NmtCommand, NodeKind,
    NodeState, ParamError, ParamId, ParamRequest, ParamValue,
};
use protocol::{BulkRequest, Message, MessageClass, NodeId};
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::plans::{sealed, test_plan};
use qemu_tests::suite::{self, VCAN};
use socketcan::{CanSocket, Socket};

const BOOT_TIMEOUT_US: u64 = 30_000_000;
const STEP_US: u64 = 5_000_000;

#[test]
fn vm_suite() {
    suite::outer_test(&["arc-node", "tendon-node"], Duration::from_secs(600));
}

fn node(raw: u8) -> NodeId {
    NodeId::new(raw).expect("7-bit node id")
}

struct Rig {
    cluster: Cluster,
    host: HostLink<CanSocket>,
    clock: SystemClock,
}

fn rig(specs: &[NodeSpec], name: &str) -> Rig {
    // Open the socket before starting the nodes so no boot frame is missed.
    let sock = CanSocket::open(VCAN).expect("open vcan0");
    sock.set_nonblocking(true).expect("non-blocking socket");
    let cluster = Cluster::start(specs, VCAN, name).expect("start nodes");
    Rig {
        cluster,
        host: HostLink::new(sock),
        clock: SystemClock::default(),
    }
}

impl Rig {
    fn wait(
        &mut self,
        what: &str,
        timeout_us: u64,
        pred: impl FnMut(&Received) -> bool,
    ) -> Received {
        match self
            .host
            .wait_for(&mut self.clock, timeout_us, &mut nap, pred)
        {
            Some(r) => r,
            None => {
                self.cluster.dump_logs();
                panic!("timed out waiting for {what}");
            }
        }
    }

    /// Forget everything received so far (stale heartbeats would fake timings).
    fn forget(&mut self) {
        let now = self.clock.now_us();
        self.host.pump(now);
        while self.host.recv().is_some() {}
    }

    fn heartbeat_where(
        &mut self,
        n: NodeId,
        what: &str,
        mut pred: impl FnMut(&protocol::Heartbeat) -> bool,
    ) -> (protocol::Heartbeat, u64) {
        let r = self.wait(what, STEP_US, |m| {
            m.node == n && matches!(m.message(), Ok(Message::Heartbeat(h)) if pred(&h))
        });
        let Ok(Message::Heartbeat(h)) = r.message() else {
            unreachable!()
        };
        (h, r.at_us)
    }

    /// Mean heartbeat period of `n` over ten periods, measured from now on.
    fn heartbeat_period_ms(&mut self, n: NodeId) -> f64 {
        self.forget();
        let (_, t0) = self.heartbeat_where(n, "heartbeat", |_| true);
        let mut last = t0;
        for _ in 0..10 {
            last = self.heartbeat_where(n, "heartbeat", |_| true).1;
        }
        (last - t0) as f64 / 10.0 / 1000.0
    }

    /// A parameter access, sent again (it is idempotent) when no answer comes within
    /// 1.5 s: the emulated bus loses a frame now and then.
    fn param(&mut self, n: NodeId, request: ParamRequest) -> Result<ParamValue, ParamError> {
        for _ in 0..4 {
            self.forget();
            self.host
                .send(n, &Message::ParamRequest(request))
                .expect("send param request");
            let answer = self
                .host
                .wait_for(&mut self.clock, 1_500_000, &mut nap, |m| {
                    m.node == n && m.class == MessageClass::ParamResponse
                });
            if let Some(r) = answer {
                let Ok(Message::ParamResponse(p)) = r.message() else {
                    panic!("bad parameter response {r:?}")
                };
                return p.result;
            }
        }
        self.cluster.dump_logs();
        panic!("no parameter response to {request:?} after 4 tries");
    }

    fn nmt(&mut self, n: NodeId, cmd: NmtCommand) {
        self.host.send(n, &Message::Nmt(cmd)).expect("send NMT");
    }

    /// Send an NMT command until a heartbeat satisfying `pred` shows its effect (NMT
    /// commands are idempotent; a lost frame is sent again after 1.5 s).
    fn nmt_until(
        &mut self,
        n: NodeId,
        cmd: NmtCommand,
        what: &str,
        mut pred: impl FnMut(&protocol::Heartbeat) -> bool,
    ) -> (protocol::Heartbeat, u64) {
        for _ in 0..4 {
            self.nmt(n, cmd);
            let r = self
                .host
                .wait_for(&mut self.clock, 1_500_000, &mut nap, |m| {
                    m.node == n && matches!(m.message(), Ok(Message::Heartbeat(h)) if pred(&h))
                });
            if let Some(r) = r {
                let Ok(Message::Heartbeat(h)) = r.message() else {
                    unreachable!()
                };
                return (h, r.at_us);
            }
        }
        self.cluster.dump_logs();
        panic!("timed out waiting for {what} after {cmd:?}");
    }

    /// One bulk request as a flow-controlled transfer, and the node's response.
    fn bulk(&mut self, n: NodeId, request: BulkRequest<'_>) -> BulkResponse {
        // Responses to earlier (retransmitted) requests must not be taken for this one.
        self.forget();
        let mut buf = vec![0u8; 4096];
        let bytes = Message::BulkRequest(request)
            .encode(&mut buf)
            .expect("encode")
            .to_vec();
        // A frame lost on the emulated bus stalls a flow-controlled transfer; the node
        // then drops the partial request, so sending it again is safe (the uploader in
        // host-link does the same).
        let mut attempts = 0;
        while let Err(e) = self.host.transfer(
            n,
            MessageClass::BulkToNode,
            &bytes,
            &mut self.clock,
            &mut nap,
        ) {
            attempts += 1;
            assert!(attempts < 5, "bulk transfer failed {attempts} times: {e}");
        }
        let r = self.wait("bulk response", STEP_US, |m| {
            m.node == n && m.class == MessageClass::BulkFromNode
        });
        let Ok(Message::BulkResponse(resp)) = r.message() else {
            panic!("bad bulk response {r:?}")
        };
        resp
    }
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn boot_heartbeat_nmt_params_and_watchdog() {
    let (arc, hand) = (node(0x11), node(0x20));
    let mut r = rig(
        &[
            NodeSpec::new("arc-node", 0x11),
            NodeSpec::new("tendon-node", 0x20),
        ],
        "node-nmt",
    );
    // Boot announcements from both, with the right firmware kind.
    for (n, kind) in [(arc, NodeKind::ArcAxes), (hand, NodeKind::TendonHand)] {
        let boot = r.wait("boot message", BOOT_TIMEOUT_US, |m| {
            m.node == n && m.class == MessageClass::Boot
        });
        assert!(
            matches!(boot.message(), Ok(Message::Boot(b)) if b.kind == kind),
            "{boot:?}"
        );
    }
    r.heartbeat_where(arc, "pre-operational heartbeat", |h| {
        h.state == NodeState::PreOperational
    });

    // NMT transitions, each visible in the next heartbeat.
    for (cmd, state) in [
        (NmtCommand::EnterOperational, NodeState::Operational),
        (NmtCommand::Stop, NodeState::Stopped),
        (NmtCommand::EnterPreOperational, NodeState::PreOperational),
    ] {
        r.nmt_until(arc, cmd, "heartbeat after NMT", |h| h.state == state);
    }

    // Parameters: write and read back, the heartbeat period really changes, typed errors.
    // The new period is compared with the default measured the same way: under TCG on a
    // loaded machine every period stretches, the ratio stays.
    let before_ms = r.heartbeat_period_ms(hand);
    let write = ParamRequest::Write(ParamId::HeartbeatPeriodMs, ParamValue::U32(40));
    assert_eq!(r.param(hand, write), Ok(ParamValue::U32(40)));
    let read = ParamRequest::Read(ParamId::HeartbeatPeriodMs);
    assert_eq!(r.param(hand, read), Ok(ParamValue::U32(40)));
    let after_ms = r.heartbeat_period_ms(hand);
    println!(
        "heartbeat period: {before_ms:.1} ms at the default 100 ms, {after_ms:.1} ms after writing 40 ms"
    );
    assert!(
        after_ms >= 35.0 && after_ms < 0.7 * before_ms,
        "{before_ms} ms -> {after_ms} ms"
    );
    assert_eq!(
        r.param(
            hand,
            ParamRequest::Write(ParamId::HeartbeatPeriodMs, ParamValue::F32(1.0))
        ),
        Err(ParamError::WrongType)
    );
    assert_eq!(
        r.param(
            hand,
            ParamRequest::Write(ParamId::HostTimeoutMs, ParamValue::U32(5))
        ),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        r.param(
            hand,
            ParamRequest::Write(ParamId::FirmwareVersion, ParamValue::U32(0))
        ),
        Err(ParamError::ReadOnly)
    );
    assert_eq!(
        r.param(hand, ParamRequest::Read(ParamId::FirmwareVersion)),
        Ok(ParamValue::U32(0x00_00_01_00))
    );

    // Watchdog: drives enabled, then the host falls silent. The node must latch
    // heartbeat loss and go to the fault state within the 500 ms timeout plus one
    // heartbeat period (100 ms) plus scheduling slack of the emulation.
    r.nmt_until(arc, NmtCommand::EnterOperational, "operational", |h| {
        h.state == NodeState::Operational
    });
    r.forget();
    let (_, enabled_at) = r.nmt_until(arc, NmtCommand::EnableDrives, "enabled heartbeat", |h| {
        h.drive == DriveState::Enabled
    });
    let (h, lost_at) = r.heartbeat_where(arc, "heartbeat-loss fault", |h| {
        h.faults.contains(Faults::HEARTBEAT_LOSS)
    });
    let after_ms = (lost_at - enabled_at) as f64 / 1000.0;
    println!("heartbeat loss reported {after_ms:.0} ms after the host's last frame");
    assert_eq!(h.drive, DriveState::Fault);
    assert!(after_ms <= 500.0 + 100.0 + 300.0, "{after_ms} ms");
    // No operation until the fault is cleared.
    r.nmt(arc, NmtCommand::EnterOperational);
    r.heartbeat_where(arc, "still faulted", |h| {
        h.state == NodeState::PreOperational && h.drive == DriveState::Fault
    });
    r.nmt_until(arc, NmtCommand::ClearFaults, "fault cleared", |h| {
        h.faults.is_empty() && h.drive == DriveState::Disabled
    });
}

/// Upload `content` as a plan and return why the node refused it.
fn refused(r: &mut Rig, n: NodeId, content: &[u8]) -> NackReason {
    let err = r
        .host
        .upload(
            Upload {
                node: n,
                target: BulkTarget::Plan,
                content,
                chunk_len: 1024,
            },
            &mut r.clock,
            &mut nap,
            |_| {},
        )
        .expect_err("the upload must be refused");
    err.refusal()
        .unwrap_or_else(|| panic!("refused for another cause: {err}"))
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn plan_uploads_verified_and_bad_ones_rejected() {
    let arc = node(0x11);
    let mut r = rig(&[NodeSpec::new("arc-node", 0x11)], "node-upload");
    r.wait("boot message", BOOT_TIMEOUT_US, |m| {
        m.node == arc && m.class == MessageClass::Boot
    });

    // A 20 KiB upload (board 1's part of a 10 s plan: its arm joint trajectory),
    // sealed for the board with the next counter, CRC and signature verified on the
    // node.
    let part = topology::ARC_1.part();
    let counter_id = ParamId::UploadCounter(BulkTarget::Plan);
    assert_eq!(
        r.param(arc, ParamRequest::Read(counter_id)),
        Ok(ParamValue::U32(0))
    );
    let good_plan = test_plan(1000, 0.25).split(part).expect("split plan");
    assert!(good_plan.len() >= 16 * 1024, "{}", good_plan.len());
    let good = sealed(arc, 1, &good_plan);
    let crc = protocol::crc::crc32(&good);
    let frames_before = r.host.stats();
    let t0 = r.clock.now_us();
    let report = r
        .host
        .upload(
            Upload {
                node: arc,
                target: BulkTarget::Plan,
                content: &good,
                chunk_len: 1024,
            },
            &mut r.clock,
            &mut nap,
            |_| {},
        )
        .expect("upload");
    let secs = (r.clock.now_us() - t0) as f64 * 1e-6;
    let s = r.host.stats();
    let frames = s.tx_frames - frames_before.tx_frames;
    println!(
        "upload: {} bytes in {secs:.2} s = {:.0} B/s, {frames} frames = {:.0} frames/s, {} retries",
        good.len(),
        good.len() as f64 / secs,
        frames as f64 / secs,
        report.bulk.retries
    );
    println!(
        "FIGURE|plan upload throughput on vcan (20 KiB, window 4)|{:.0}|B/s",
        good.len() as f64 / secs
    );
    println!(
        "FIGURE|plan upload frame rate on vcan|{:.0}|frames/s",
        frames as f64 / secs
    );
    assert_eq!(
        r.param(arc, ParamRequest::Read(ParamId::PlanCrc32)),
        Ok(ParamValue::U32(crc))
    );
    assert_eq!(
        r.param(arc, ParamRequest::Read(ParamId::PlanLength)),
        Ok(ParamValue::U32(good.len() as u32))
    );
    r.cluster.nodes[0]
        .wait_serial(
            &format!("plan committed: {} bytes, crc32 0x{crc:08x}", good.len()),
            Duration::from_secs(5),
        )
        .expect("node reports the verified plan");
    assert_eq!(
        r.param(arc, ParamRequest::Read(counter_id)),
        Ok(ParamValue::U32(1))
    );

    let other = test_plan(140, -0.5).split(part).expect("split plan");
    let keep = |r: &mut Rig, what: &str| {
        assert_eq!(
            r.param(arc, ParamRequest::Read(ParamId::PlanCrc32)),
            Ok(ParamValue::U32(crc)),
            "{what}: plan changed"
        );
    };
    // Corrupted: the content does not match the CRC announced in Begin.
    let begin = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: other.len() as u32,
        crc32: crc ^ 1,
    };
    assert!(matches!(
        r.bulk(arc, begin),
        BulkResponse::Ack {
            stage: BulkStage::Begun,
            ..
        }
    ));
    for (i, part) in other.chunks(1024).enumerate() {
        let resp = r.bulk(
            arc,
            BulkRequest::Chunk {
                offset: (i * 1024) as u32,
                data: part,
            },
        );
        assert!(matches!(resp, BulkResponse::Ack { .. }), "{resp:?}");
    }
    assert_eq!(
        r.bulk(arc, BulkRequest::Commit),
        BulkResponse::Nack {
            reason: NackReason::CrcMismatch,
            next_offset: 0
        }
    );
    keep(&mut r, "corrupted upload");
    // Truncated: commit after half the bytes.
    let ocrc = protocol::crc::crc32(&other);
    let begin = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: other.len() as u32,
        crc32: ocrc,
    };
    assert!(matches!(r.bulk(arc, begin), BulkResponse::Ack { .. }));
    let half = other.len() / 2 / 1024 * 1024;
    for (i, part) in other[..half].chunks(1024).enumerate() {
        assert!(matches!(
            r.bulk(
                arc,
                BulkRequest::Chunk {
                    offset: (i * 1024) as u32,
                    data: part
                }
            ),
            BulkResponse::Ack { .. }
        ));
    }
    assert_eq!(
        r.bulk(arc, BulkRequest::Commit),
        BulkResponse::Nack {
            reason: NackReason::Incomplete,
            next_offset: half as u32
        }
    );
    assert!(matches!(
        r.bulk(arc, BulkRequest::Abort),
        BulkResponse::Ack {
            stage: BulkStage::Aborted,
            ..
        }
    ));
    keep(&mut r, "truncated upload");
    // Right CRC and signature, but not a plan: the node's content check refuses it.
    let junk: Vec<u8> = (0..3000u32).map(|i| (i * 7 + 1) as u8).collect();
    assert_eq!(
        refused(&mut r, arc, &sealed(arc, 2, &junk)),
        NackReason::Invalid
    );
    keep(&mut r, "invalid content");
    // Signed uploads: each refusal has its reason and changes nothing.
    let other_key = SigningKey::from_seed([0x42; 32]).expect("non-zero seed");
    let mut tampered = sealed(arc, 2, &other);
    tampered[100] ^= 0x01;
    let cases = [
        ("unsigned", other.clone(), NackReason::Unsigned),
        (
            "other key",
            seal(&other_key, BulkTarget::Plan, arc, 2, &other).expect("seal"),
            NackReason::BadSignature,
        ),
        ("tampered", tampered, NackReason::BadSignature),
        ("replayed", good.clone(), NackReason::Replayed),
        (
            "same counter, other plan",
            sealed(arc, 1, &other),
            NackReason::Replayed,
        ),
        (
            "sealed for another node",
            sealed(node(0x12), 2, &other),
            NackReason::Replayed,
        ),
    ];
    for (what, content, reason) in cases {
        assert_eq!(refused(&mut r, arc, &content), reason, "{what}");
        keep(&mut r, what);
        assert_eq!(
            r.param(arc, ParamRequest::Read(counter_id)),
            Ok(ParamValue::U32(1)),
            "{what}: counter changed"
        );
    }
    // Too large for the node's storage.
    let begin = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 1 << 20,
        crc32: 0,
    };
    assert!(matches!(
        r.bulk(arc, begin),
        BulkResponse::Nack {
            reason: NackReason::TooLarge,
            ..
        }
    ));
    keep(&mut r, "oversized upload");
    // And a second good plan, sealed with the next counter, replaces the first.
    let other = sealed(arc, 2, &other);
    let ocrc = protocol::crc::crc32(&other);
    let t = Instant::now();
    r.host
        .upload(
            Upload {
                node: arc,
                target: BulkTarget::Plan,
                content: &other,
                chunk_len: 1024,
            },
            &mut r.clock,
            &mut nap,
            |_| {},
        )
        .expect("second upload");
    println!(
        "second upload {} bytes in {:.2} s",
        other.len(),
        t.elapsed().as_secs_f64()
    );
    assert_eq!(
        r.param(arc, ParamRequest::Read(ParamId::PlanCrc32)),
        Ok(ParamValue::U32(ocrc))
    );
    assert_eq!(
        r.param(arc, ParamRequest::Read(counter_id)),
        Ok(ParamValue::U32(2))
    );
    std::thread::sleep(Duration::from_millis(1100));
    let serial = r.cluster.nodes[0].serial();
    let stats = serial.lines().rev().find(|l| l.starts_with("stats"));
    println!(
        "node after the uploads: {}",
        stats.unwrap_or("no stats line")
    );
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn host_planner_upload_and_monitor_on_three_boards() {
    use host_ops::upload;
    let mut r = rig(&NodeSpec::system(), "node-cli");
    for n in topology::nodes() {
        r.wait("boot message", BOOT_TIMEOUT_US, |m| {
            m.node == n && m.class == MessageClass::Boot
        });
    }
    // The `monitor` command's engine decodes live traffic: heartbeats of all three.
    let mut out = Vec::new();
    host_ops::trace::monitor(VCAN, Some(12), Some(Duration::from_secs(5)), &mut out)
        .expect("monitor");
    let text = String::from_utf8(out).expect("utf-8");
    println!("{text}");
    assert!(text.contains("Heartbeat: PreOperational"), "{text}");
    // The `upload` command's engine: every board gets its part of the plan (from the
    // roster) sealed for it, stores it and reports the sealed content's CRC.
    let parts = upload::split_plan(&test_plan(120, 0.75)).expect("split");
    let mut sealer = host_ops::sealer::Sealer::new(upload::dev_signing_key());
    let mut progress = std::collections::BTreeMap::new();
    let results = upload::upload_socketcan(VCAN, &parts, &mut sealer, |n, done, total| {
        progress.insert(n.raw(), (done, total));
    })
    .expect("upload");
    assert_eq!(results.len(), 3);
    for (
        (n, result),
        upload::Part {
            node: part_node,
            bytes: part,
        },
    ) in r.cluster.nodes.iter_mut().zip(&results).zip(&parts)
    {
        assert_eq!((result.node, result.counter), (part_node.raw(), 1));
        assert_eq!(progress[&result.node], (result.bytes, result.bytes));
        let content = sealed(node(result.node), result.counter, part);
        let crc = protocol::crc::crc32(&content);
        n.wait_serial(
            &format!("plan committed: {} bytes, crc32 0x{crc:08x}", content.len()),
            Duration::from_secs(5),
        )
        .expect("board reports the plan");
    }
}

/// `cargo xtask boards` without an interface, as on a host without SocketCAN, with the
/// integration example next to it: both ways the command works at once, since it
/// boots the test VM and runs itself again there on the VM's vcan0 (directly, as on a
/// host with vcan). The three roster boards come up, the example discovers them,
/// reads board 0x12's firmware version, brings it to Operational (sending Sync) and
/// back. Runs outside the VM, after `vm_suite` (`--test-threads=1`).
#[test]
fn xtask_boards_runs_the_system_next_to_the_integration_example() {
    if !suite::runs_outside_the_vm() {
        return;
    }
    let target = qemu_tests::paths::target_dir();
    let xtask = target.join("debug/xtask");
    let example = target.join("debug/examples/bring_up");
    for p in [&xtask, &example] {
        assert!(
            p.exists(),
            "{} missing: cargo build -p xtask -p host-link --example bring_up",
            p.display()
        );
    }
    let out = std::process::Command::new(&xtask)
        .args(["boards", "--no-build", "--"])
        .arg(&example)
        .args([VCAN, "0x12"])
        .output()
        .expect("run xtask boards");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{:?}", out.status);
    for board in topology::BOARDS {
        let line = format!("board {:#04x}: PreOperational", board.node.raw());
        assert!(text.contains(&line), "{line} not in the output");
    }
    assert!(text.contains("board 0x12: firmware 0.1.0"), "{text}");
    assert!(
        text.contains("board 0x12: Operational, drives Disabled"),
        "{text}"
    );
    assert!(
        text.contains("board 0x12: 3 heartbeats while operational, back to pre-operational"),
        "{text}"
    );
    assert!(
        text.contains("boards: in the test VM on its vcan0"),
        "{text}"
    );
    assert!(text.contains("stopping the boards"), "{text}");
}
