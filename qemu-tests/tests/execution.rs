//! Plan execution on the firmware images: the board's part of a plan uploaded over CAN
//! (after the board refused the whole plan), started on a sync tick, executed on the
//! board's simulated plant, and the achieved path checked from the telemetry the
//! board streams; and a running ARC board stopped by its emergency-stop button (the
//! emulated machine's power button, the board's chain input).
//!
//! `vm_suite` is the only non-ignored test: it boots one Linux VM (or uses the host's
//! `vcan0`) and runs the `#[ignore]`d scenarios inside it.

use std::time::Duration;

use host_link::{Clock, HostLink, Received, SystemClock, Upload};
use host_ops::run::planned_tip_m;
use host_ops::sealer::Sealer;
use protocol::messages::{
    BulkTarget, DriveState, ExecCommand, ExecState, Faults, LimitKind, NackReason, NmtCommand,
    NodeState, Telemetry,
};
use protocol::plan::Plan;
use protocol::trajectory::BoardPart;
use protocol::{Message, MessageClass, NodeId, Sync};
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::plans::finger_plan;
use qemu_tests::suite::{self, VCAN};
use socketcan::{CanSocket, Socket};

/// Sync tick period the boards assume (parameter `SyncPeriodUs` default), board us.
const SYNC_PERIOD_US: u64 = 10_000;
/// The tendon board runs this many times slower than real time: under TCG, beside the
/// test VM on a 2-core host, its emulation cannot be relied on to hold a 1 kHz control
/// loop in real time (measured at 4x: worst fingertip 0.093 mm). Host timing below is
/// in board time and scaled by this factor.
const TIME_SCALE: u64 = 5;

#[test]
fn vm_suite() {
    suite::outer_test(&["tendon-node", "arc-node"], Duration::from_secs(1500));
}

fn nap(_: u64) {
    std::thread::sleep(Duration::from_micros(200));
}

/// The host during execution: sends a sync tick every 10 ms and collects everything.
struct SyncedHost {
    host: HostLink<CanSocket>,
    time_scale: u64,
    clock: SystemClock,
    tick: u32,
    next_sync_us: u64,
    /// Host time of each tick sent.
    tick_times_us: Vec<(u32, u64)>,
    received: Vec<Received>,
}

impl SyncedHost {
    fn new(time_scale: u64) -> Self {
        let sock = CanSocket::open(VCAN).expect("open vcan0");
        sock.set_nonblocking(true).expect("non-blocking");
        SyncedHost {
            host: HostLink::new(sock),
            time_scale,
            clock: SystemClock::default(),
            tick: 0,
            next_sync_us: 0,
            tick_times_us: Vec::new(),
            received: Vec::new(),
        }
    }

    /// Run for `us` of board time, keeping the sync schedule.
    fn run_us(&mut self, us: u64) {
        let end = self.clock.now_us() + us * self.time_scale;
        loop {
            let now = self.clock.now_us();
            if now >= end {
                break;
            }
            if now >= self.next_sync_us {
                self.tick += 1;
                self.host
                    .send(NodeId::BROADCAST, &Message::Sync(Sync { tick: self.tick }))
                    .expect("send sync");
                self.tick_times_us.push((self.tick, now));
                self.next_sync_us = now.max(self.next_sync_us) + SYNC_PERIOD_US * self.time_scale;
            }
            self.host.pump(now);
            while let Some(r) = self.host.recv() {
                self.received.push(r);
            }
            nap(now);
        }
    }

    /// [`SyncedHost::try_operational_with_drives`] for a scenario run: `Err` when a loop
    /// overrun latched first (the run measured a starved emulator and is run again);
    /// any other failure panics with the boards' logs.
    fn operational_unless_stalled(
        &mut self,
        node: NodeId,
        cluster: &Cluster,
    ) -> Result<(), String> {
        match self.try_operational_with_drives(node) {
            Ok(()) => Ok(()),
            Err(f) if f.contains(Faults::LOOP_OVERRUN) => Err(
                "the board's emulator stalled: a loop overrun latched before the drives were enabled"
                    .into(),
            ),
            Err(f) => {
                cluster.dump_logs();
                panic!(
                    "node {:#04x} never reported operational with drives enabled (faults {:#06x})",
                    node.raw(),
                    f.0
                );
            }
        }
    }

    /// Operational with drives enabled, seen in a heartbeat; the commands are sent again
    /// when the emulated bus lost one (only then: no heartbeat shows the state within
    /// 200 ms of board time). Else the node's latched faults (its last heartbeat's).
    fn try_operational_with_drives(&mut self, node: NodeId) -> Result<(), Faults> {
        for _ in 0..4 {
            self.send(node, &Message::Nmt(NmtCommand::EnterOperational));
            self.send(node, &Message::Nmt(NmtCommand::EnableDrives));
            let from = self.received.len();
            self.run_us(200_000);
            let enabled = self.received[from..].iter().any(|r| {
                r.node == node
                    && matches!(r.message(), Ok(Message::Heartbeat(h))
                        if h.state == NodeState::Operational && h.drive == DriveState::Enabled)
            });
            if enabled {
                return Ok(());
            }
        }
        Err(self
            .received
            .iter()
            .rev()
            .filter(|r| r.node == node)
            .find_map(|r| match r.message() {
                Ok(Message::Heartbeat(h)) => Some(h.faults),
                _ => None,
            })
            .unwrap_or(Faults::NONE))
    }

    /// Upload `content` (encoded) to `node` as a plan, sealed with the development key
    /// and the board's next upload counter.
    fn try_upload(&mut self, node: NodeId, content: &[u8]) -> Result<(), host_link::LinkError> {
        let mut sealer = Sealer::new(host_ops::upload::dev_signing_key());
        let (_, content) = host_ops::upload::seal_next(
            &mut self.host,
            node,
            &mut sealer,
            content,
            &mut self.clock,
            &mut nap,
        )
        .expect("upload counter");
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: &content,
            chunk_len: 1024,
        };
        // The boards run `time_scale` times slow: the host waits as much longer before
        // it resends (as `host_ops::run` does for its uploads).
        let timeouts = self.host.stretch_timeouts(self.time_scale);
        let r = self
            .host
            .upload(upload, &mut self.clock, &mut nap, |_| {})
            .map(|_| ());
        (self.host.flow_timeout_us, self.host.response_timeout_us) = timeouts;
        r
    }

    /// Upload `node` its part of `plan` (from the roster, [`topology::BOARDS`]),
    /// after checking that the board refuses the whole plan and its part with the last
    /// step out of range at commit.
    fn upload_part(&mut self, node: NodeId, plan: &Plan) {
        let whole = plan.encode().expect("encode");
        let refused = self.try_upload(node, &whole);
        assert!(
            matches!(
                refused,
                Err(host_link::LinkError::Upload {
                    error: protocol::bulk::BulkError::Rejected(NackReason::WrongContent),
                    ..
                })
            ),
            "a whole plan: {refused:?}"
        );
        let board = topology::board(node).expect("a roster board");
        // Its part with the last step out of range: refused, naming step and joint.
        let mut beyond = plan.clone();
        let last = beyond.steps.len() - 1;
        let joint = match board.part() {
            BoardPart::Arm { first_joint, .. } => {
                beyond.steps[last].arm_joints_rad[first_joint as usize] = 1e30;
                first_joint
            }
            BoardPart::Hand => {
                beyond.steps[last].finger_joints_rad[0][0] = 1e30;
                0
            }
        };
        let refused = self.try_upload(node, &beyond.split(board.part()).expect("split"));
        assert!(
            matches!(
                refused,
                Err(host_link::LinkError::Upload {
                    error: protocol::bulk::BulkError::Rejected(NackReason::OutOfLimits {
                        step,
                        joint: j,
                        kind: LimitKind::Position,
                    }),
                    ..
                }) if step as usize == last && j == joint
            ),
            "a step out of range: {refused:?}"
        );
        let part = plan.split(board.part()).expect("split");
        self.try_upload(node, &part).expect("upload");
    }

    /// Execution states `node` reported so far, in order.
    fn exec_states(&self, node: NodeId) -> Vec<ExecState> {
        self.received
            .iter()
            .filter_map(|r| match r.message() {
                Ok(Message::ExecStatus(s)) if r.node == node => Some(s.state),
                _ => None,
            })
            .collect()
    }

    fn send(&mut self, node: NodeId, m: &Message<'_>) {
        self.host.send(node, m).expect("send");
    }

    /// Host time of `tick` (host us).
    fn tick_time_us(&self, tick: u32) -> u64 {
        let (t0, at) = self.tick_times_us[0];
        at + u64::from(tick - t0) * SYNC_PERIOD_US * self.time_scale
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Documented bound for the QEMU run: reported fingertip vs plan, m. The host library
/// test holds 1.5 mm; here the emulator's host deschedules the board for milliseconds
/// at a time (frames missed, telemetry late), so the bound is twice that.
const QEMU_TIP_ERR_M: f64 = 3.0e-3;

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn tendon_board_executes_an_uploaded_plan() {
    for attempt in 1..=STALL_ATTEMPTS {
        match tendon_run() {
            Ok(()) => return,
            Err(why) if attempt < STALL_ATTEMPTS => {
                println!("attempt {attempt}: {why}; running again");
            }
            Err(why) => panic!("{why}"),
        }
    }
}

/// One run of the tendon scenario, or why it could not run for want of CPU.
fn tendon_run() -> Result<(), String> {
    let n = NodeId::new(0x20).expect("node id");
    let mut sh = SyncedHost::new(TIME_SCALE);
    let cluster = Cluster::start(
        &[NodeSpec::new("tendon-node", 0x20).with_application(TIME_SCALE as u32)],
        VCAN,
        "exec-tendon",
    )
    .expect("start");
    let boot = sh.host.wait_for(&mut sh.clock, 30_000_000, &mut nap, |m| {
        m.node == n && m.class == MessageClass::Boot
    });
    assert!(boot.is_some(), "no boot message");

    // A 1 s plan of smooth finger motions, feasible by construction.
    let q = |t: f64| -> [[f64; 3]; 3] {
        core::array::from_fn(|f| {
            let ph = f as f64 * 0.7;
            [
                0.15 * (2.0 * t + ph).sin(),
                0.5 + 0.25 * (1.8 * t + ph).sin(),
                0.7 + 0.3 * (2.2 * t + ph).cos(),
            ]
        })
    };
    let plan = finger_plan(1.0, 0.01, q);
    sh.upload_part(n, &plan);
    sh.operational_unless_stalled(n, &cluster)?;
    sh.run_us(300_000);
    let start_tick = sh.tick + 20;
    sh.send(
        n,
        &Message::ExecCommand(ExecCommand::StartAtTick { tick: start_tick }),
    );
    sh.run_us(20 * SYNC_PERIOD_US + 1_500_000);
    let t0_us = sh.tick_time_us(start_tick);

    let statuses = sh.exec_states(n);
    println!("execution states: {statuses:?}");
    let pos = |s| statuses.iter().position(|x| *x == s);
    if !(pos(ExecState::Running).is_some() && pos(ExecState::Running) < pos(ExecState::Done)) {
        cluster.dump_logs();
        panic!("plan did not run to the end: {statuses:?}");
    }
    let mut reports = 0;
    let mut worst = 0.0f64;
    for r in &sh.received {
        let Ok(Message::Telemetry(Telemetry::Fingertip {
            finger,
            tip_palm_um,
        })) = r.message()
        else {
            continue;
        };
        if r.node != n
            || r.at_us < t0_us + 50_000 * TIME_SCALE
            || r.at_us > t0_us + 1_000_000 * TIME_SCALE
        {
            continue;
        }
        let tip = tip_palm_um.map(|v| f64::from(v) * 1e-6);
        // Plan time (board seconds) of the report's arrival.
        let t = (r.at_us - t0_us) as f64 * 1e-6 / TIME_SCALE as f64;
        // The report was sampled up to one telemetry period (20 ms) plus the bus and
        // scheduling latency earlier: the closest plan point in the last 40 ms.
        let e = (0..=40)
            .map(|k| {
                dist(
                    tip,
                    planned_tip_m(&plan, usize::from(finger), t - f64::from(k) * 1e-3),
                )
            })
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(e);
        reports += 1;
    }
    let tensions = sh
        .received
        .iter()
        .filter(|r| {
            matches!(
                r.message(),
                Ok(Message::Telemetry(Telemetry::Tendons { .. }))
            )
        })
        .count();
    println!(
        "{reports} fingertip reports during the run, worst {:.3} mm from the plan; {tensions} tension reports",
        worst * 1e3
    );
    println!(
        "FIGURE|tendon board under QEMU: worst fingertip error vs plan|{:.3}|mm",
        worst * 1e3
    );
    if reports < 3 * 20 || worst >= QEMU_TIP_ERR_M || tensions == 0 {
        cluster.dump_logs();
        panic!(
            "{reports} reports, worst {:.3} mm, {tensions} tension reports",
            worst * 1e3
        );
    }
    Ok(())
}

/// The ARC board's slow-down: its 10 kHz axis loops and the simulated arm's dynamics
/// cost about 64,000 instructions per board millisecond natively (the image's plant
/// settings, firmware-arc/README.md), under TCG beside the test VM. Measured at 4x:
/// 59 loop samples skipped, RMS 7.7e-5 rad; 5x keeps a margin for a busier host.
const ARC_TIME_SCALE: u64 = 5;

/// One run of the ARC scenario: what the host measured, and how many axis-loop samples
/// the board reported skipped during the plan (`Telemetry::Timing`, task 0).
struct ArcRun {
    cluster: Cluster,
    ran: bool,
    samples: usize,
    rms_rad: f64,
    max_rad: f64,
    skipped: u32,
}

/// Runs of a scenario at most: a run whose board skipped loop samples or latched a
/// loop overrun (its emulator did not get the CPU) measures the host machine, not the
/// controller, and is run again; a run without skipped samples is judged at once.
const STALL_ATTEMPTS: usize = 3;

/// Axis reports a run must have judged: two telemetry windows (20 of the plan's 100
/// periods) of four axes, the rest taken in stalled windows (see `arc_run`).
const ARC_MIN_JUDGED: usize = 4 * 20;

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn arc_board_executes_an_uploaded_joint_trajectory() {
    for attempt in 1..=STALL_ATTEMPTS {
        let r = match arc_run() {
            Ok(r) => r,
            Err(why) if attempt < STALL_ATTEMPTS => {
                println!("attempt {attempt}: {why}; running again");
                continue;
            }
            Err(why) => panic!("{why}"),
        };
        println!(
            "attempt {attempt}: {} axis samples judged during the plan, tracking error RMS {:.2e} rad, max {:.2e} rad, {} loop samples skipped",
            r.samples, r.rms_rad, r.max_rad, r.skipped
        );
        // Documented bound: the host-side node test holds 1e-4 rad RMS and 5e-4 max.
        // Here every sample is judged at the time the host received it, so a report the
        // nested emulators deliver late looks like a late position (speed times delay).
        // Measured: RMS 4.9e-5, max 1.3e-4 on an earlier build host; on the 2-core host
        // of December 2026 RMS 7.6e-5 to 1.9e-4, max 1.7e-4 to 1.2e-3 idle and 3.6e-4,
        // 2.1e-3 beside a package install. Five and six times the node test's bounds.
        let good = r.ran && r.samples >= ARC_MIN_JUDGED && r.rms_rad <= 5e-4 && r.max_rad <= 3e-3;
        if good {
            println!(
                "FIGURE|ARC board under QEMU: tracking error RMS|{:.2e}|rad",
                r.rms_rad
            );
            return;
        }
        if r.skipped == 0 || attempt == STALL_ATTEMPTS {
            r.cluster.dump_logs();
            panic!(
                "ran {}, {} samples, rms {:.2e}, max {:.2e}, {} loop samples skipped",
                r.ran, r.samples, r.rms_rad, r.max_rad, r.skipped
            );
        }
        println!("attempt {attempt}: the board's emulator stalled; running again");
    }
}

/// arc-node `n` with its application (clock [`ARC_TIME_SCALE`] slowed) booted, and
/// the host that syncs it.
fn arc_board(n: NodeId, name: &str) -> (SyncedHost, Cluster) {
    let mut sh = SyncedHost::new(ARC_TIME_SCALE);
    let spec = NodeSpec::new("arc-node", n.raw()).with_application(ARC_TIME_SCALE as u32);
    let cluster = Cluster::start(&[spec], VCAN, name).expect("start");
    let boot = sh.host.wait_for(&mut sh.clock, 30_000_000, &mut nap, |m| {
        m.node == n && m.class == MessageClass::Boot
    });
    assert!(boot.is_some(), "no boot message");
    (sh, cluster)
}

/// One run of the ARC scenario, or why it could not run for want of CPU: the board
/// latched a loop overrun before its drives were enabled.
fn arc_run() -> Result<ArcRun, String> {
    use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    use qemu_tests::plans::{arm_plan, arm_plan_q};
    let n = NodeId::new(0x11).expect("node id");
    let scale = ARC_TIME_SCALE;
    let (mut sh, cluster) = arc_board(n, "exec-arc");
    let q0 = PUMA_NOMINAL_Q_RAD;
    let amp = [0.3, -0.2, 0.25, 0.4];
    let (t_move, t_total) = (0.8, 1.0);
    let plan = arm_plan(q0, amp, t_move, t_total);
    sh.upload_part(n, &plan);
    sh.operational_unless_stalled(n, &cluster)?;
    // Index homing (search and return) takes about 1.2 s of board time.
    sh.run_us(1_400_000);
    let start_tick = sh.tick + 5;
    sh.send(
        n,
        &Message::ExecCommand(ExecCommand::StartAtTick { tick: start_tick }),
    );
    sh.run_us(5 * SYNC_PERIOD_US + 1_100_000);
    let t0_us = sh.tick_time_us(start_tick);
    let statuses = sh.exec_states(n);
    println!("execution states: {statuses:?}");
    // (plan time at arrival, axis, measured angle) of the axis reports during the plan
    // that were taken while the board's loops kept their schedule. The board sends a
    // `Telemetry::Timing` report (its count of skipped loop samples) after every ten
    // telemetry periods, in order with the axis reports: a window between two Timing
    // reports whose count grew saw the emulator stall, and so does the window after
    // it (the axes catch up); their reports measure the host machine, not the
    // controller, and are not judged. Reports after the last Timing report are not
    // judged either.
    let mut samples: Vec<(f64, usize, f64)> = Vec::new();
    let mut window: Vec<(f64, usize, f64)> = Vec::new();
    let (mut last_overruns, mut previous_clean) = (None, false);
    let mut windows = (0usize, 0usize);
    for r in sh.received.iter().filter(|r| r.node == n) {
        match r.message() {
            Ok(Message::Telemetry(Telemetry::Axis {
                axis,
                position_urad,
                ..
            })) if r.at_us >= t0_us => window.push((
                (r.at_us - t0_us) as f64 * 1e-6 / scale as f64,
                usize::from(axis),
                f64::from(position_urad) * 1e-6,
            )),
            Ok(Message::Telemetry(Telemetry::Timing {
                task: 0, overruns, ..
            })) => {
                let clean = last_overruns == Some(overruns);
                if clean && previous_clean {
                    samples.extend(window.iter().filter(|s| s.0 <= t_total));
                }
                if window.iter().any(|s| s.0 <= t_total) {
                    windows.0 += 1;
                    windows.1 += usize::from(clean && previous_clean);
                }
                window.clear();
                (last_overruns, previous_clean) = (Some(overruns), clean);
            }
            _ => {}
        }
    }
    println!(
        "{} of {} telemetry windows during the plan judged (the others or the ones before them stalled)",
        windows.1, windows.0
    );
    // The host knows plan time only from when it sent the start tick, the board from
    // when that tick arrived, and reports arrive a little after they were taken: one
    // constant offset for the whole run. Take the offset (within 20 ms) that fits
    // best, then judge every sample at it.
    let errors_at = |offset_s: f64| -> Vec<f64> {
        samples
            .iter()
            .map(|&(t, axis, q)| (q - arm_plan_q(q0, amp, t_move, axis, t - offset_s)).abs())
            .collect()
    };
    let rms_of = |e: &[f64]| (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
    let offset_s = (-40..=40)
        .map(|k| f64::from(k) * 0.5e-3)
        .min_by(|a, b| rms_of(&errors_at(*a)).total_cmp(&rms_of(&errors_at(*b))))
        .unwrap_or(0.0);
    let errs = errors_at(offset_s);
    let max = errs.iter().copied().fold(0.0, f64::max);
    let rms = rms_of(&errs);
    let serial = cluster.nodes[0].serial();
    let stats = serial.lines().rev().find(|l| l.starts_with("stats"));
    println!("board: {}", stats.unwrap_or("no stats line"));
    println!("clock offset host/board {:.1} ms", offset_s * 1e3);
    // The board's count of skipped axis-loop samples, before the plan and at its end.
    let skipped_by = |until_us: u64| {
        sh.received
            .iter()
            .filter(|r| r.node == n && r.at_us <= until_us)
            .filter_map(|r| match r.message() {
                Ok(Message::Telemetry(Telemetry::Timing {
                    task: 0, overruns, ..
                })) => Some(overruns),
                _ => None,
            })
            .next_back()
            .unwrap_or(0)
    };
    let t_end_us = t0_us + (t_total * 1e6) as u64 * scale + 200_000 * scale;
    let skipped = skipped_by(t_end_us).saturating_sub(skipped_by(t0_us));
    let ran = statuses.contains(&ExecState::Running) && statuses.contains(&ExecState::Done);
    Ok(ArcRun {
        cluster,
        ran,
        samples: errs.len(),
        rms_rad: rms,
        max_rad: max,
        skipped,
    })
}

/// The emergency-stop button of the ARC image (the machine's ACPI power button,
/// pressed through QMP; `board_qemu::estop`) pressed 0.3 s into a plan: the board
/// takes the press (serial `estop: chain open`), latches `emergency-stop`, tells the
/// other boards (an `EmergencyStop` frame), aborts the plan and stops its axes with
/// the brakes on (its heartbeat leaves `Enabled`; its axis reports stop moving).
/// The time from the press to the `EmergencyStop` frame is stated in board time (the
/// firmware's own rule, all axes braked in the sample that reads the open chain, is
/// held by firmware-arc's `safety_lines` test); bound 50 ms of board time, which
/// covers QMP, the main loop's copy of the pin and the frame through the emulated
/// bus. A second press closes the chain; `ClearFaults` then clears the fault.
#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn the_emergency_stop_button_stops_a_running_arc_board() {
    use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    use qemu_tests::plans::arm_plan;
    let n = NodeId::new(0x11).expect("node id");
    let scale = ARC_TIME_SCALE;
    let (mut sh, mut cluster) = arc_board(n, "exec-estop");
    let plan = arm_plan(PUMA_NOMINAL_Q_RAD, [0.3, -0.2, 0.25, 0.4], 0.8, 1.0);
    let board = topology::board(n).expect("a roster board");
    sh.try_upload(n, &plan.split(board.part()).expect("split"))
        .expect("upload");
    let mut ready = Err(String::new());
    for _ in 0..STALL_ATTEMPTS {
        ready = sh.operational_unless_stalled(n, &cluster);
        if ready.is_ok() {
            break;
        }
        sh.send(n, &Message::Nmt(NmtCommand::ClearFaults));
    }
    ready.expect("operational with drives enabled");
    // Index homing (search and return) takes about 1.2 s of board time.
    sh.run_us(1_400_000);
    let start_tick = sh.tick + 5;
    sh.send(
        n,
        &Message::ExecCommand(ExecCommand::StartAtTick { tick: start_tick }),
    );
    sh.run_us(5 * SYNC_PERIOD_US + 300_000);
    assert!(
        sh.exec_states(n).contains(&ExecState::Running),
        "{:?}",
        sh.exec_states(n)
    );
    let from = sh.received.len();
    let pressed_at_us = sh.clock.now_us();
    cluster.nodes[0]
        .press_estop_button()
        .expect("press the button");
    sh.run_us(300_000);
    let after = &sh.received[from..];
    let stop_frame = after
        .iter()
        .find(|r| r.node == n && matches!(r.message(), Ok(Message::EmergencyStop(_))));
    let Some(stop_frame) = stop_frame else {
        cluster.dump_logs();
        panic!("no EmergencyStop frame after the button press");
    };
    let latency_ms = stop_frame.at_us.saturating_sub(pressed_at_us) as f64 * 1e-3 / scale as f64;
    println!(
        "FIGURE|ARC board under QEMU: e-stop button to EmergencyStop frame (board time)|{latency_ms:.1}|ms"
    );
    let last_heartbeat = after
        .iter()
        .rev()
        .filter(|r| r.node == n)
        .find_map(|r| match r.message() {
            Ok(Message::Heartbeat(h)) => Some(h),
            _ => None,
        })
        .expect("a heartbeat after the press");
    let states = sh.exec_states(n);
    // The axes' last reports: at rest (braked), |velocity| below 1 mrad/s.
    let mut last_velocity_urad_s = [i32::MAX; 4];
    for r in after.iter().filter(|r| r.node == n) {
        if let Ok(Message::Telemetry(Telemetry::Axis {
            axis,
            velocity_urad_s,
            ..
        })) = r.message()
            && let Some(v) = last_velocity_urad_s.get_mut(usize::from(axis))
        {
            *v = velocity_urad_s;
        }
    }
    let serial = cluster.nodes[0].serial();
    let ok = latency_ms < 50.0
        && last_heartbeat.faults.contains(Faults::EMERGENCY_STOP)
        && last_heartbeat.drive != DriveState::Enabled
        && states.last() == Some(&ExecState::Aborted)
        && last_velocity_urad_s.iter().all(|v| v.abs() < 1_000)
        && serial.contains("estop: chain open");
    if !ok {
        cluster.dump_logs();
        panic!(
            "after the press: {latency_ms:.1} ms, {last_heartbeat:?}, states {states:?}, velocities {last_velocity_urad_s:?} urad/s"
        );
    }
    // Released (the second press), the fault clears.
    cluster.nodes[0]
        .press_estop_button()
        .expect("release the button");
    sh.run_us(100_000);
    sh.send(n, &Message::Nmt(NmtCommand::ClearFaults));
    let from = sh.received.len();
    sh.run_us(300_000);
    let cleared = sh.received[from..].iter().any(|r| {
        r.node == n
            && matches!(r.message(), Ok(Message::Heartbeat(h)) if !h.faults.contains(Faults::EMERGENCY_STOP))
    });
    if !cleared || !cluster.nodes[0].serial().contains("estop: chain closed") {
        cluster.dump_logs();
        panic!("the fault did not clear after the release and ClearFaults");
    }
}
