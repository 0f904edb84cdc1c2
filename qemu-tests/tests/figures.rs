//! Measurements for the README (`cargo xtask figures`): boot-to-heartbeat time, echo
//! round trips, vcan and firmware echo throughput. Prints `FIGURE|name|value|unit` lines.
//! Only runs with `QEMU_TESTS_FIGURES=1` (set by `cargo xtask figures`).

use embedded_can::Frame;
use qemu_tests::bus::{HostBus, data_frame, ids, std_id};
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::suite::{self, VCAN};
use std::time::{Duration, Instant};

fn figure(name: &str, value: f64, unit: &str) {
    println!("FIGURE|{name}|{value:.3}|{unit}");
}

#[test]
fn vm_suite() {
    if std::env::var("QEMU_TESTS_FIGURES").is_ok_and(|v| v == "1") {
        suite::outer_test(&["arc-node"], Duration::from_secs(600));
    } else {
        println!("figures: skipped (cargo xtask figures)");
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn boot_to_first_heartbeat() {
    let mut boot = Vec::new();
    let mut hb = Vec::new();
    for _ in 0..3 {
        let bus = HostBus::open(VCAN).expect("vcan0");
        let c =
            Cluster::start(&[NodeSpec::new("arc-node", 0x11)], VCAN, "fig-boot").expect("start");
        let rx = bus.wait_boot(0x11, Duration::from_secs(30)).expect("boot");
        boot.push((rx.at - c.nodes[0].started).as_secs_f64());
        let rx = bus
            .wait_heartbeat(0x11, Duration::from_secs(5))
            .expect("heartbeat");
        hb.push((rx.at - c.nodes[0].started).as_secs_f64());
    }
    figure(
        "firmware QEMU launch to boot frame (median of 3)",
        median(&mut boot),
        "s",
    );
    figure(
        "firmware QEMU launch to first heartbeat (median of 3)",
        median(&mut hb),
        "s",
    );
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn plan_upload_throughput() {
    use host_link::{Clock, HostLink, SystemClock, Upload};
    use protocol::messages::BulkTarget;
    use socketcan::{CanSocket, Socket};
    let sock = CanSocket::open(VCAN).expect("vcan0");
    sock.set_nonblocking(true).expect("non-blocking");
    let bus = HostBus::open(VCAN).expect("vcan0");
    let _c = Cluster::start(&[NodeSpec::new("arc-node", 0x11)], VCAN, "fig-upload").expect("start");
    bus.wait_boot(0x11, Duration::from_secs(30)).expect("boot");
    drop(bus);
    // Sealed for the board (signed with the development key the images trust): a
    // board refuses an unsigned upload at its end.
    let node = protocol::NodeId::new(0x11).expect("node id");
    let content = qemu_tests::plans::test_plan(500, 0.5)
        .encode()
        .expect("plan");
    let plan = qemu_tests::plans::sealed(node, 1, &content);
    let mut host = HostLink::new(sock);
    let mut clock = SystemClock::default();
    let t0 = clock.now_us();
    let report = host
        .upload(
            Upload {
                node,
                target: BulkTarget::Plan,
                content: &plan,
                chunk_len: 1024,
            },
            &mut clock,
            &mut |_| std::thread::sleep(Duration::from_micros(100)),
            |_| {},
        )
        .expect("upload");
    let secs = (clock.now_us() - t0) as f64 * 1e-6;
    let stats = host.stats();
    figure(
        "plan upload to a firmware node (64 KiB, window 4): payload",
        plan.len() as f64 / secs,
        "B/s",
    );
    figure(
        "plan upload: frames host to node",
        stats.tx_frames as f64 / secs,
        "frames/s",
    );
    figure(
        "plan upload: retransmitted requests",
        f64::from(report.bulk.retries),
        "count",
    );
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn vcan_raw_throughput() {
    const N: usize = 20_000;
    let tx = HostBus::open(VCAN).expect("vcan0");
    let rx = HostBus::open(VCAN).expect("vcan0");
    let t0 = Instant::now();
    let h = std::thread::spawn(move || {
        let mut n = 0usize;
        while n < N {
            match rx.recv(Duration::from_secs(1)) {
                Ok(Some(_)) => n += 1,
                _ => break,
            }
        }
        n
    });
    let f = data_frame(0x123, &[1, 2, 3, 4, 5, 6, 7, 8]).expect("frame");
    for _ in 0..N {
        tx.send_frame(&f).expect("send");
    }
    let got = h.join().expect("rx thread");
    let dt = t0.elapsed().as_secs_f64();
    figure(
        "vcan0 host-to-host frames/s (8-byte frames)",
        got as f64 / dt,
        "frames/s",
    );
    figure(
        "vcan0 host-to-host payload",
        got as f64 * 8.0 / dt,
        "bytes/s",
    );
    figure("vcan0 host-to-host frames lost", (N - got) as f64, "frames");
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn firmware_echo_rtt_and_throughput() {
    let bus = HostBus::open(VCAN).expect("vcan0");
    let _c = Cluster::start(&[NodeSpec::new("arc-node", 0x11)], VCAN, "fig-echo").expect("start");
    bus.wait_boot(0x11, Duration::from_secs(30)).expect("boot");
    let mut rtt = Vec::new();
    for i in 0..300u16 {
        let d = i.to_le_bytes();
        rtt.push(
            bus.echo(
                0x11,
                &[d[0], d[1], 0, 0, 0, 0, 0, 0],
                Duration::from_secs(5),
            )
            .expect("echo")
            .as_secs_f64()
                * 1e3,
        );
    }
    rtt.sort_by(f64::total_cmp);
    figure(
        "echo round trip median (300 sequential)",
        rtt[rtt.len() / 2],
        "ms",
    );
    figure("echo round trip p99", rtt[rtt.len() * 99 / 100], "ms");
    figure("echo round trip max", rtt[rtt.len() - 1], "ms");

    // Windowed echo: at most WINDOW requests outstanding; each carries a sequence number.
    const WINDOW: u32 = 8;
    const TOTAL: u32 = 3000;
    let rep = ids::REPLY_BASE + 0x11;
    let req = ids::REQUEST_BASE + 0x11;
    let (mut sent, mut done, mut lost) = (0u32, 0u32, 0u32);
    let mut outstanding: std::collections::VecDeque<(u32, Instant)> = Default::default();
    let t0 = Instant::now();
    while done + lost < TOTAL {
        while sent < TOTAL && (outstanding.len() as u32) < WINDOW {
            let s = sent.to_le_bytes();
            bus.send(req, &[s[0], s[1], s[2], s[3], 0xEE, 0xEE, 0xEE, 0xEE])
                .expect("send");
            outstanding.push_back((sent, Instant::now()));
            sent += 1;
        }
        if let Some(rx) = bus.recv(Duration::from_millis(50)).expect("recv")
            && std_id(&rx.frame) == Some(rep)
            && rx.frame.data().len() == 8
        {
            let d = rx.frame.data();
            let seq = u32::from_le_bytes([d[0], d[1], d[2], d[3]]);
            if let Some(pos) = outstanding.iter().position(|(s, _)| *s == seq) {
                outstanding.remove(pos);
                done += 1;
            }
        }
        // Requests older than 500 ms count as lost.
        while outstanding
            .front()
            .is_some_and(|(_, t)| t.elapsed() > Duration::from_millis(500))
        {
            outstanding.pop_front();
            lost += 1;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "windowed echo too slow"
        );
    }
    let dt = t0.elapsed().as_secs_f64();
    figure(
        "firmware echo, window 8: round trips/s",
        f64::from(done) / dt,
        "round trips/s",
    );
    figure(
        "firmware echo, window 8: payload each way",
        f64::from(done) * 8.0 / dt,
        "bytes/s",
    );
    figure("firmware echo, window 8: lost", f64::from(lost), "frames");
}
