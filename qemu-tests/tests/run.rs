//! `host-planner run` against the firmware images: the planned demo scene executed by
//! two ARC images and one tendon image on one SocketCAN bus, started on one sync tick,
//! and so is the step scene's detour around an obstacle, the way a user runs it (the
//! boards started by `cargo xtask boards`, the plan run by the `host-planner` command,
//! its `run.json` checked); then the demo's way back on
//! the same boards, right after the completed run, in three parts: stopped by the
//! operator (e-stop), refused while
//! the boards hold the stop, resumed with the faults cleared and stopped by the boards'
//! watchdogs when the host stalls (heartbeat loss), resumed again with frames dropped
//! and duplicated at the host side and a board killed mid-run.
//!
//! `vm_suite` is the only non-ignored test: it boots one Linux VM (or uses the host's
//! `vcan0`) and runs the `#[ignore]`d scenarios inside it.

use std::process::Command;
use std::time::Duration;

use host_ops::run::{self, Outcome, RunEvent, RunFault, RunOptions, RunReport};
use host_ops::sealer::Sealer;
use protocol::messages::Faults;
use protocol::plan::Plan;
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::suite::{self, VCAN};
use serde::Deserialize;
use virtual_can::FaultConfig;

/// Board clocks run this many times slower than real time: three images with their
/// control loops, each under TCG on the host (the VM's board launcher), share its two
/// cores with the test VM. Measured on the 2-core host at 6x: 12 to 35 of the ARC
/// boards' 10 kHz samples skipped per run, worst joint error 5.6e-4 rad (demo) and
/// 1.2e-4 rad (step plan). 8x keeps a margin for a busier host.
const TIME_SCALE: u64 = 8;

/// Documented bounds of a run on the emulated boards. A joint's bound is twice the
/// in-process bound (host-ops/tests/run.rs) plus what an emulator stall costs at the
/// joint's speed: the emulator's host deschedules a board now and then (samples late,
/// frames missed), and a board that misses d seconds of its loop falls behind by about
/// its joint's speed times d. The speed is the joint's largest step-to-step rate in the
/// plan; d is [`QEMU_STALL_S`], or the board time the boards report they lost, if more
/// (the most loop samples an ARC board skipped times its sample period: the emulator's
/// measured stalls, so a loaded host gets the allowance its stalls cost and no more).
/// Each ARC image also simulates its own arm: board 1's
/// plant holds joints 5-6 at the start pose, board 2's joints 1-4, while the real arm
/// moves them.
///
/// Measured at 6x: the demo plan's worst joint 5.6e-4 rad (12 to 31 ARC samples
/// skipped), the step plan's 1.2e-4 rad (19 to 35 skipped). With the boards nested in
/// the VM, a host that starved the emulators (22,000 to 28,000 samples skipped) once
/// gave the demo's wrist 1.67e-2 rad (joint 4 at 0.225 rad/s: a 74 ms stall).
const QEMU_JOINT_BOUND_RAD: f64 = 2e-3;
/// The emulator stall the joint bounds allow for at least, board time, s.
const QEMU_STALL_S: f64 = 0.1;
/// The ARC boards' axis-loop sample period (10 kHz), s: a skipped sample is this much
/// board time lost.
const ARC_SAMPLE_PERIOD_S: f64 = 1e-4;
const QEMU_TIP_BOUND_M: f64 = 1e-3;

/// The boards' host timeout, s (node-shell's default `host_timeout_ms`).
const BOARD_HOST_TIMEOUT_S: f64 = 0.5;

#[test]
fn vm_suite() {
    suite::outer_test(&["arc-node", "tendon-node"], Duration::from_secs(3000));
}

/// The demo scene's plan as the planner makes it (planner/tests/golden_plan.rs holds
/// the recorded file to what planning the scene gives).
fn demo_plan() -> Plan {
    Plan::decode(include_bytes!("../../examples/plans/sphere-rotate.plan")).expect("a plan")
}

/// The plan of `examples/scenes/sphere-up-a-step.toml`, an obstacle on the straight
/// path (planner/tests/golden_plan.rs holds the file to what planning the scene gives).
fn step_plan() -> Plan {
    Plan::decode(include_bytes!("../../examples/plans/sphere-up-a-step.plan")).expect("a plan")
}

/// The system's boards at rest at `plan`'s first step.
fn boards(plan: &Plan) -> Vec<NodeSpec> {
    NodeSpec::system()
        .into_iter()
        .map(|spec| {
            spec.with_application(TIME_SCALE as u32)
                .with_start_step(&plan.steps[0])
        })
        .collect()
}

fn opts() -> RunOptions {
    RunOptions {
        time_scale: TIME_SCALE,
        // Boot and homing of three emulators: allow more than on hardware.
        ready_timeout_us: 10_000_000,
        ..RunOptions::default()
    }
}

/// [`opts`], clearing the faults latched by the previous run's stop.
fn cleared() -> RunOptions {
    RunOptions {
        clear_faults: true,
        ..opts()
    }
}

/// A run on the QEMU boards; the boards' logs are printed when it cannot start.
fn run_or_dump(
    cluster: &Cluster,
    sealer: &mut Sealer,
    plan: &Plan,
    opts: &RunOptions,
    host_faults: FaultConfig,
    on_event: &mut dyn FnMut(&RunEvent),
) -> RunReport {
    match run::run_socketcan(VCAN, plan, sealer, opts, host_faults, on_event) {
        Ok(r) => {
            println!("{}", r.to_markdown());
            r
        }
        Err(e) => {
            cluster.dump_logs();
            panic!("run failed: {e}");
        }
    }
}

/// The fault and plan time of a stopped run whose boards all reported safe in time.
fn stopped_safe<'a>(r: &'a RunReport, cluster: &Cluster) -> (&'a RunFault, f64) {
    match &r.outcome {
        Outcome::Stopped {
            fault,
            at_plan_s,
            all_safe_in_time: true,
        } => (fault, *at_plan_s),
        other => {
            cluster.dump_logs();
            panic!(
                "expected a stop with every board safe in time ({}): {other:?} {r:?}",
                safe_times(r)
            );
        }
    }
}

/// Each board's time from the stop to its safe report, for a failure's first line (the
/// board logs print each drive change with its board time).
fn safe_times(r: &RunReport) -> String {
    let times: Vec<String> = r
        .boards
        .iter()
        .map(|b| {
            let safe = b
                .safe_after_ms
                .map_or("none".into(), |ms| format!("{ms:.1} ms"));
            format!("{:#04x} safe after {safe}", b.node)
        })
        .collect();
    format!(
        "deadline {} ms; {}",
        run::SAFE_DEADLINE_US / 1000,
        times.join(", ")
    )
}

/// Print the run's phases (the scenario takes minutes; this shows where it is).
fn show(e: &RunEvent) {
    match e {
        RunEvent::Phase(p) => println!("run: {p}"),
        RunEvent::Fault(f) => println!("run: fault: {f}"),
        RunEvent::Uploaded { node, bytes } => println!("run: board {node:#04x}: {bytes} bytes"),
        _ => {}
    }
}

/// The parts of a run report (`run.json`, as `host-planner run` writes it) the checks
/// read, as a script reading the file would.
#[derive(Debug, Deserialize)]
struct RunJson {
    outcome: serde_json::Value,
    start_tick: u32,
    boards: Vec<BoardJson>,
    joints: Vec<TrackingJson>,
    fingertips: Vec<TrackingJson>,
    not_at_rest: Vec<u8>,
}

#[derive(Debug, Deserialize)]
struct BoardJson {
    node: u8,
    exec_states: Vec<String>,
    started_at_tick: Option<u32>,
    loop_overruns: u32,
}

#[derive(Debug, Deserialize)]
struct TrackingJson {
    index: usize,
    samples: usize,
    max: f64,
}

impl RunJson {
    /// `r` in its `run.json` form.
    fn of(r: &RunReport) -> Self {
        let json = serde_json::to_value(r).expect("a report serialises");
        serde_json::from_value(json).expect("run.json has the fields the checks read")
    }

    fn worst(t: &[TrackingJson]) -> f64 {
        t.iter().map(|t| t.max).fold(0.0, f64::max)
    }
}

/// A completed run: every board went armed, running, done and ended at rest.
fn check_completed(r: &RunJson, dump: &dyn Fn(), which: &str) {
    let states_ok = r.boards.iter().all(|b| {
        b.exec_states
            .starts_with(&["Armed".into(), "Running".into(), "Done".into()])
    });
    if r.outcome["result"] != "completed" || !states_ok || !r.not_at_rest.is_empty() {
        dump();
        panic!("the {which} did not complete: {r:?}");
    }
}

/// The largest step-to-step rate of each arm joint in `plan`, rad/s.
fn peak_rates_rad_s(plan: &Plan) -> [f64; 6] {
    let mut peak = [0.0f64; 6];
    for w in plan.steps.windows(2) {
        let dt_s = f64::from(w[1].t_s - w[0].t_s);
        for (j, p) in peak.iter_mut().enumerate() {
            let dq = f64::from(w[1].arm_joints_rad[j] - w[0].arm_joints_rad[j]);
            *p = p.max((dq / dt_s).abs());
        }
    }
    peak
}

/// The run of `plan` tracked it in lockstep within the documented bounds; `which`
/// names the plan in the figures.
fn check_tracking(plan: &Plan, r: &RunJson, dump: &dyn Fn(), which: &str) {
    let worst_joint_rad = RunJson::worst(&r.joints);
    let worst_tip_m = RunJson::worst(&r.fingertips);
    println!("FIGURE|{which} on 3 QEMU boards: worst joint error|{worst_joint_rad:.2e}|rad");
    println!(
        "FIGURE|{which} on 3 QEMU boards: worst fingertip error|{:.3}|mm",
        worst_tip_m * 1e3
    );
    for b in &r.boards {
        println!(
            "FIGURE|{which} on 3 QEMU boards: board {:#04x} loop samples skipped|{}|",
            b.node, b.loop_overruns
        );
    }
    let enough =
        r.joints.len() == 6 && r.fingertips.len() == 3 && r.joints.iter().all(|j| j.samples >= 20);
    let rates = peak_rates_rad_s(plan);
    let most_skipped = r
        .boards
        .iter()
        .filter(|b| topology::board_raw(b.node).is_some_and(|board| board.arm_joints().is_some()))
        .map(|b| b.loop_overruns)
        .max()
        .unwrap_or(0);
    let stall_s = QEMU_STALL_S.max(f64::from(most_skipped) * ARC_SAMPLE_PERIOD_S);
    println!(
        "{which}: joint bounds allow for {:.0} ms of emulator stall",
        stall_s * 1e3
    );
    let bound = |joint: usize| QEMU_JOINT_BOUND_RAD + rates[joint] * stall_s;
    let joints_ok = r
        .joints
        .iter()
        .all(|j| j.index < rates.len() && j.max < bound(j.index));
    // Lockstep: every board started on the common tick.
    let lockstep = r
        .boards
        .iter()
        .all(|b| b.started_at_tick == Some(r.start_tick));
    if !enough || !joints_ok || !lockstep || worst_tip_m >= QEMU_TIP_BOUND_M {
        dump();
        panic!(
            "tracking: {} joints, {} tips, lockstep {lockstep} (start tick {}, boards' first Running at {:?}), worst {worst_joint_rad:.2e} rad, {:.3} mm: {:?}; joint bounds {:?} rad",
            r.joints.len(),
            r.fingertips.len(),
            r.start_tick,
            r.boards
                .iter()
                .map(|b| (b.node, b.started_at_tick))
                .collect::<Vec<_>>(),
            worst_tip_m * 1e3,
            r.joints,
            (0..rates.len()).map(bound).collect::<Vec<_>>()
        );
    }
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn demo_plan_runs_in_lockstep_then_the_way_back_survives_an_operator_stop_a_host_stall_and_a_killed_board()
 {
    let plan = demo_plan();
    let cluster = Cluster::start(&boards(&plan), VCAN, "run-demo").expect("start the boards");
    let t = std::time::Instant::now();
    // One sealer for every run on these boards: each upload is sealed past the
    // counters of the runs before, whatever a restarted board reports.
    let mut sealer = Sealer::new(host_ops::upload::dev_signing_key());
    let report = run_or_dump(
        &cluster,
        &mut sealer,
        &plan,
        &opts(),
        FaultConfig::NONE,
        &mut show,
    );
    println!("run took {:.1} s", t.elapsed().as_secs_f64());
    let dump = || cluster.dump_logs();
    check_completed(&RunJson::of(&report), &dump, "demo plan");
    check_tracking(&plan, &RunJson::of(&report), &dump, "demo plan");

    // The way back on the same boards, right after the completed run, stopped by the
    // operator early on: every board safe at once.
    let back = run::reversed_plan(&plan);
    let mut cluster = cluster;
    let stop = RunOptions {
        operator_stop_at_s: Some(0.3),
        ..opts()
    };
    let report = run_or_dump(
        &cluster,
        &mut sealer,
        &back,
        &stop,
        FaultConfig::NONE,
        &mut show,
    );
    let (fault, stopped_at_s) = stopped_safe(&report, &cluster);
    assert_eq!(fault, &RunFault::OperatorStop);
    for b in &report.boards {
        assert!(b.faults_seen.contains(Faults::EMERGENCY_STOP), "{b:?}");
        println!(
            "FIGURE|QEMU board {:#04x} safe after an operator stop|{:.1}|ms",
            b.node,
            b.safe_after_ms.unwrap_or(f64::NAN)
        );
    }

    // The boards hold the stop: a new run is refused before anything is sent.
    let rest = run::resume_plan(&back, stopped_at_s).expect("resume the way back");
    match run::run_socketcan(
        VCAN,
        &rest,
        &mut sealer,
        &opts(),
        FaultConfig::NONE,
        &mut show,
    ) {
        Err(run::RunError::LatchedFaults(latched)) => {
            let nodes: Vec<u8> = latched.iter().map(|l| l.node).collect();
            assert_eq!(nodes, [0x11, 0x12, 0x20], "{latched:?}");
        }
        other => {
            cluster.dump_logs();
            panic!("a run with latched faults was not refused: {other:?}");
        }
    }

    // Cleared by the operator, the way back resumes; then the host stalls for longer
    // than the boards' host timeout (500 ms of board time): every board's watchdog
    // puts it in its safe state, and the host reports it when it is back.
    let stall = Duration::from_secs_f64(0.65 * TIME_SCALE as f64);
    let mut stalled_at_s = None;
    let report = run_or_dump(
        &cluster,
        &mut sealer,
        &rest,
        &cleared(),
        FaultConfig::NONE,
        &mut |e| {
            show(e);
            if let RunEvent::Progress { t_s, .. } = e
                && *t_s >= 0.2
                && stalled_at_s.is_none()
            {
                stalled_at_s = Some(*t_s);
                println!("run: host stalls for {:.0} s", stall.as_secs_f64());
                std::thread::sleep(stall);
            }
        },
    );
    let (fault, _) = stopped_safe(&report, &cluster);
    // The host's socket buffer overflows during the stall: a board's aborted status
    // (the watchdog's consequence) may be read before its fault heartbeat; the run's
    // fault is then the reason that board reports with its safe state.
    assert!(
        matches!(fault, RunFault::NodeFault { faults, .. } if faults.contains(Faults::HEARTBEAT_LOSS)),
        "{fault:?}"
    );
    for b in &report.boards {
        assert!(b.faults_seen.contains(Faults::HEARTBEAT_LOSS), "{b:?}");
    }
    // The boards stopped when their watchdogs fired, a host timeout after the stall
    // began (the host notices only when it is back).
    let boards_stopped_at_s = stalled_at_s.expect("the host stalled") + BOARD_HOST_TIMEOUT_S;
    let rest = run::resume_plan(&rest, boards_stopped_at_s).expect("resume the way back");

    // The rest of the way back, on a lossy link, with ARC board 2 losing power a third
    // of the way: the host sees it fall silent, stops the others, and they report safe
    // within the deadline.
    let kill_at_s = rest.header.duration_s as f64 / 3.0;
    let victim = cluster
        .nodes
        .iter()
        .position(|n| n.spec.node_id == 0x12)
        .expect("board 0x12");
    let mut victim = Some(cluster.nodes.remove(victim));
    // And the host side loses and duplicates 0.2 % of the frames it sends and receives
    // (at 1 % most 1 KiB chunks, about 150 frames, would need a retransmission).
    let host_faults = FaultConfig {
        drop: 0.002,
        duplicate: 0.002,
        ..FaultConfig::uniform(11, 0.0)
    };
    let report = run::run_socketcan(
        VCAN,
        &rest,
        &mut sealer,
        &cleared(),
        host_faults,
        &mut |e| {
            show(e);
            if let RunEvent::Progress { t_s, .. } = e
                && *t_s >= kill_at_s
                && let Some(mut node) = victim.take()
            {
                node.stop();
            }
        },
    )
    .expect("second run");
    println!("{}", report.to_markdown());
    let Outcome::Stopped {
        fault,
        all_safe_in_time,
        ..
    } = &report.outcome
    else {
        cluster.dump_logs();
        panic!("the way back was not stopped: {:?}", report.outcome);
    };
    assert!(
        matches!(fault, RunFault::NodeSilent { node: 0x12, .. }),
        "{fault:?}"
    );
    if !all_safe_in_time {
        cluster.dump_logs();
        panic!(
            "not every remaining board reported safe in time ({}): {report:?}",
            safe_times(&report)
        );
    }
    for n in [0x11, 0x20] {
        let b = report.boards.iter().find(|b| b.node == n).expect("board");
        println!(
            "FIGURE|QEMU board {n:#04x} safe after a board was lost|{:.1}|ms",
            b.safe_after_ms.unwrap_or(f64::NAN)
        );
    }
}

#[test]
#[ignore = "scenario: run by vm_suite inside the CAN VM"]
fn the_step_scenes_detour_runs_in_lockstep_to_the_end_through_xtask_boards_and_host_planner() {
    let root = qemu_tests::paths::workspace_root();
    let target = qemu_tests::paths::target_dir();
    let plan_file = root.join("examples/plans/sphere-up-a-step.plan");
    let (xtask, host_planner) = (
        target.join("debug/xtask"),
        target.join("debug/host-planner"),
    );
    for p in [&xtask, &host_planner] {
        assert!(
            p.exists(),
            "{} missing: cargo build -p xtask -p host-planner",
            p.display()
        );
    }
    // Under the target dir: the run report stays there after the VM is gone.
    let work = qemu_tests::paths::scratch_dir("run-step").expect("a work dir");
    let report_dir = work.join("report");
    let scale = TIME_SCALE.to_string();
    let t = std::time::Instant::now();
    let out = Command::new(&xtask)
        .args([
            "boards",
            "--no-build",
            "--iface",
            VCAN,
            "--time-scale",
            &scale,
        ])
        .arg("--start-of")
        .arg(&plan_file)
        .arg("--")
        .arg(&host_planner)
        .args(["run", "--iface", VCAN, "--dev-key", "--time-scale", &scale])
        .arg("--counters")
        .arg(work.join("counters.json"))
        .arg("--out")
        .arg(&report_dir)
        .arg(&plan_file)
        .output()
        .expect("run xtask boards");
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));
    println!("run took {:.1} s", t.elapsed().as_secs_f64());
    // The boards' serial logs stay where `xtask boards` said it keeps them.
    let dump = || {
        let dir = text.lines().find_map(|l| {
            l.split_once("serial logs in ")
                .map(|(_, d)| d.trim_end_matches(':'))
        });
        let logs = dir
            .and_then(|d| std::fs::read_dir(d).ok())
            .into_iter()
            .flatten();
        for log in logs.flatten() {
            let serial = std::fs::read_to_string(log.path()).unwrap_or_default();
            println!("----- serial log {} -----\n{serial}", log.path().display());
        }
    };
    let report = std::fs::read_to_string(report_dir.join("run.json"))
        .ok()
        .and_then(|json| serde_json::from_str::<RunJson>(&json).ok());
    let Some(report) = report.filter(|_| out.status.success()) else {
        dump();
        panic!(
            "host-planner run next to xtask boards: {:?}, no completed run.json",
            out.status
        );
    };
    let hint = format!("host-planner run --iface {VCAN} --dev-key --time-scale {scale}");
    assert!(
        text.contains(&hint),
        "xtask boards suggests the run of the plan it started the boards for: {text}"
    );
    let plan = step_plan();
    check_completed(&report, &dump, "step plan");
    check_tracking(&plan, &report, &dump, "step plan");
}
