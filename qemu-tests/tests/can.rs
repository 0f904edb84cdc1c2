//! CAN scenarios: firmware images in QEMU on `vcan0`, driven from SocketCAN.
//!
//! `vm_suite` is the only non-ignored test: it boots one Linux VM (or uses the host's
//! `vcan0`) and runs the `#[ignore]`d scenarios below inside it, one at a time.

use qemu_tests::bus::{HostBus, heartbeat_node, std_id};
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::suite::{self, VCAN};
use std::time::{Duration, Instant};

const BOOT_TIMEOUT: Duration = Duration::from_secs(30);
const STEP: Duration = Duration::from_secs(5);

#[test]
fn vm_suite() {
    suite::outer_test(&["arc-node", "tendon-node"], Duration::from_secs(600));
}

fn cluster(specs: &[NodeSpec], name: &str) -> (Cluster, HostBus) {
    // Open the socket before starting the nodes so no boot frame is missed.
    let bus = HostBus::open(VCAN).expect("open vcan0");
    let c = Cluster::start(specs, VCAN, name).expect("start nodes");
    (c, bus)
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn both_images_boot_and_heartbeat() {
    let (c, bus) = cluster(
        &[
            NodeSpec::new("arc-node", 0x11),
            NodeSpec::new("tendon-node", 0x20),
        ],
        "boot",
    );
    let boots = bus
        .wait_boots(&[0x11, 0x20], BOOT_TIMEOUT)
        .expect("boot frames");
    for n in &c.nodes {
        let rx = &boots[&n.spec.node_id];
        println!(
            "boot frame of {} 0x{:02x} after {:.2} s",
            n.spec.image,
            n.spec.node_id,
            (rx.at - n.started).as_secs_f64()
        );
    }
    // Heartbeats: 5 from each, spaced about 100 ms.
    let mut seen: std::collections::BTreeMap<u8, Vec<Instant>> = Default::default();
    let deadline = Instant::now() + STEP;
    while seen.values().filter(|v| v.len() >= 5).count() < 2 {
        assert!(Instant::now() < deadline, "heartbeats missing: {seen:?}");
        if let Some(rx) = bus.recv(Duration::from_millis(200)).expect("recv")
            && let Some(node) = heartbeat_node(&rx.frame)
        {
            seen.entry(node).or_default().push(rx.at);
        }
    }
    for (node, times) in &seen {
        let gaps: Vec<f64> = times
            .windows(2)
            .map(|w| (w[1] - w[0]).as_secs_f64() * 1000.0)
            .collect();
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        println!("node 0x{node:02x} heartbeat mean period {mean:.1} ms");
        // Arrival times are read by a process that shares two cores with the VM and two
        // nested QEMUs: a starved reader sees queued heartbeats in a burst.
        assert!((30.0..=250.0).contains(&mean), "heartbeat period {mean} ms");
    }
    let serial = c.nodes[0].serial();
    assert!(serial.contains("arc-node node_id=0x11"), "banner: {serial}");
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn echo_round_trip() {
    let (c, bus) = cluster(&[NodeSpec::new("arc-node", 0x11)], "echo");
    bus.wait_boot(0x11, BOOT_TIMEOUT).expect("boot frame");
    let mut rtts = Vec::new();
    for i in 0..50u8 {
        let data = [i, 0xA5, i.wrapping_mul(3), 0x5A, 1, 2, 3, i];
        let len = usize::from(i % 9);
        rtts.push(bus.echo(0x11, &data[..len], STEP).expect("echo"));
    }
    rtts.sort();
    println!(
        "echo rtt median {:?} max {:?}",
        rtts[rtts.len() / 2],
        rtts[rtts.len() - 1]
    );

    // An extended frame with the same numeric id is not a request: no reply. A standard
    // request sent right after it is answered, so the extended one was seen and ignored.
    use embedded_can::{ExtendedId, Frame, StandardId};
    let ext = socketcan::CanFrame::new(ExtendedId::new(0x611).unwrap(), &[0xEE]).unwrap();
    bus.send_frame(&ext).expect("send extended");
    bus.send(0x611, &[0x42]).expect("send");
    let rx = bus
        .wait_for("reply 0x691", STEP, |f| std_id(f) == Some(0x691))
        .expect("reply");
    assert_eq!(rx.frame.data(), [0x42], "the extended frame was echoed");

    // Remote request (DLC 0) is answered with a remote frame.
    let rtr = socketcan::CanFrame::new_remote(StandardId::new(0x611).unwrap(), 0).unwrap();
    bus.send_frame(&rtr).expect("send rtr");
    let rx = bus
        .wait_for("remote reply 0x691", STEP, |f| std_id(f) == Some(0x691))
        .expect("remote reply");
    assert!(rx.frame.is_remote_frame(), "reply is not a remote frame");
    drop(c);
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn three_nodes_and_host_share_the_bus() {
    let specs = NodeSpec::system();
    let ids: Vec<u8> = specs.iter().map(|s| s.node_id).collect();
    let (c, bus) = cluster(&specs, "three");
    bus.wait_boots(&ids, BOOT_TIMEOUT).expect("boot frames");
    // Interleaved echoes: each node answers only its own request id.
    for round in 0..20u8 {
        for s in &specs {
            bus.echo(s.node_id, &[s.node_id, round], STEP)
                .expect("echo");
        }
    }
    // No node answered for another: replies only on 0x680 + own id.
    let frames = bus.collect(Duration::from_millis(300)).expect("collect");
    for rx in &frames {
        if let Some(id) = std_id(&rx.frame) {
            assert!(!(0x680..0x700).contains(&id), "unexpected reply 0x{id:03x}");
        }
    }
    drop(c);
}

fn run(cmd: &str, args: &[&str]) -> std::process::Output {
    let out = std::process::Command::new(cmd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{cmd}: {e}"));
    assert!(
        out.status.success(),
        "{cmd} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The Linux SJA1000 driver as a real peer: the test VM has two kvaser_pci on one QEMU
/// can-bus (`can0`, `can1`); `can-gw` routes `can1 <-> vcan0`, where the firmware's
/// QEMU is bridged. A frame from `can0` crosses the kernel driver twice
/// (can0 TX -> QEMU bus -> can1 RX) before it reaches the firmware, and back.
#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn kernel_sja1000_driver_and_can_utils_interop() {
    assert!(
        qemu_tests::interface_exists("can0") && qemu_tests::interface_exists("can1"),
        "can0/can1 (kvaser_pci in the VM) missing"
    );
    let _ = std::process::Command::new("cangw").arg("-F").status();
    run("cangw", &["-A", "-s", "can1", "-d", VCAN, "-e"]);
    run("cangw", &["-A", "-s", VCAN, "-d", "can1", "-e"]);
    struct Flush;
    impl Drop for Flush {
        fn drop(&mut self) {
            let _ = std::process::Command::new("cangw").arg("-F").status();
        }
    }
    let _flush = Flush;
    let can0 = HostBus::open("can0").expect("open can0");
    let c = Cluster::start(&[NodeSpec::new("arc-node", 0x11)], VCAN, "kernel").expect("start");
    // Boot frame: firmware -> vcan0 -> gw -> can1 (kernel TX) -> QEMU bus -> can0 (kernel RX).
    can0.wait_boot(0x11, BOOT_TIMEOUT)
        .expect("boot frame on can0");
    // Rust socket on can0 -> firmware -> can0.
    let rtt = can0
        .echo(0x11, &[0xC0, 0xFF, 0xEE], STEP)
        .expect("echo via kernel driver");
    println!("echo via kernel sja1000 driver: {rtt:?}");
    // can-utils: candump on can0 waits for the reply to a cansend on can0. candump has no
    // ready signal, so the request is repeated until candump has seen one reply.
    let mut dump = std::process::Command::new("candump")
        .args(["-L", "-n", "1", "-T", "8000", "can0,691:7FF"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("candump");
    let deadline = Instant::now() + Duration::from_secs(8);
    while dump.try_wait().expect("candump status").is_none() && Instant::now() < deadline {
        run("cansend", &["can0", "611#DEADBEEF"]);
        std::thread::sleep(Duration::from_millis(300));
    }
    let out = dump.wait_with_output().expect("candump output"); // -T bounds it
    let text = String::from_utf8_lossy(&out.stdout);
    println!("candump: {}", text.trim());
    assert!(text.contains("691#DEADBEEF"), "candump saw: {text:?}");
    let serial = c.nodes[0].serial();
    assert!(serial.contains("arc-node node 0x11 up"), "{serial}");
    drop(c);
}

fn last_stats(serial: &str) -> Option<std::collections::BTreeMap<String, u64>> {
    let line = serial.lines().rev().find(|l| l.starts_with("stats "))?;
    Some(
        line.split_whitespace()
            .filter_map(|kv| kv.split_once('='))
            .filter_map(|(k, v)| Some((k.to_string(), v.parse().ok()?)))
            .collect(),
    )
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn cangen_flood_never_crashes_a_node() {
    let (mut c, bus) = cluster(&[NodeSpec::new("arc-node", 0x11)], "flood");
    bus.wait_boot(0x11, BOOT_TIMEOUT).expect("boot frame");
    let t0 = Instant::now();
    // Unpaced random floods: standard, extended and RTR frames, random ids/lengths/data.
    // RTR frames use DLC 0: QEMU 7.2's SJA1000 model stores the DLC data bytes of an RTR
    // frame in its RX FIFO but releases only the header, which wedges its receiver for
    // good (a model bug, see board-qemu/README.md; real SJA1000s store no data for RTR).
    for args in [
        &[
            "-g", "0", "-i", "-I", "r", "-L", "r", "-D", "r", "-n", "20000",
        ][..],
        &[
            "-g", "0", "-i", "-e", "-I", "r", "-L", "r", "-D", "r", "-n", "10000",
        ][..],
        &["-g", "0", "-i", "-R", "-I", "r", "-L", "0", "-n", "5000"][..],
        &[
            "-g", "0", "-i", "-I", "611", "-L", "r", "-D", "r", "-n", "5000",
        ][..],
    ] {
        let mut a = vec![VCAN];
        a.extend_from_slice(args);
        run("cangen", &a);
    }
    println!("flood sent in {:.2} s", t0.elapsed().as_secs_f64());
    // Still alive: heartbeats continue and echo works.
    for _ in 0..3 {
        bus.wait_heartbeat(0x11, Duration::from_secs(2))
            .expect("heartbeat after flood");
    }
    // Echo works again. Heavy overruns can wedge QEMU's SJA1000 receiver for good; the
    // node resets its controller after 1 s without a frame
    // (board-qemu `RX_SILENCE_RESET_US`), so a request lost to the wedge is retried.
    let echoed = (0..3).find_map(|_| bus.echo(0x11, &[1, 2, 3], Duration::from_secs(2)).ok());
    assert!(echoed.is_some(), "no echo after the flood");
    std::thread::sleep(Duration::from_millis(1100)); // one stats period
    assert!(c.nodes[0].is_running(), "node exited");
    let serial = c.nodes[0].serial();
    assert!(!serial.contains("PANIC"), "{serial}");
    let stats = last_stats(&serial).expect("stats line");
    println!("after flood: {stats:?}");
    assert!(stats["rx"] > 100, "node received too little: {stats:?}");
    assert!(
        stats["overruns"] > 0,
        "no overrun reported on serial: {stats:?}"
    );
    assert!(serial.contains("overrun: total"), "no overrun line");
}
