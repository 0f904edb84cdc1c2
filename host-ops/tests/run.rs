//! `host-planner run` on the in-process system: the planned demo scene executed by the
//! two ARC applications (one shared simulated PUMA 560) and the tendon application (its
//! simulated hand) behind their node shells, and the run stopped safely under injected
//! faults: a board killed, the host stalled (heartbeat loss), an operator e-stop, a
//! lossy bus.

use std::sync::OnceLock;

use host_ops::run::{
    self, Injection, Outcome, RunEvent, RunFault, RunOptions, RunReport, SAFE_DEADLINE_US,
};
use protocol::NodeId;
use protocol::messages::{ExecState, Faults};
use protocol::plan::Plan;
use virtual_can::FaultConfig;

/// Documented tracking bounds of an in-process run: arm joints against the boards'
/// interpolated reference, fingertips against the plan's linearly interpolated tips.
/// The joint bound is twice the firmware's node tests' 5e-4 rad: the demo plan moves
/// the arm with the fingers (the wrist joints up to 0.4 rad/s, with velocity changes
/// of up to 0.24 rad/s from one 0.2 s step to the next), and the base joint, which the
/// plan holds still, takes up the reaction (measured worst 5.6e-4 rad).
const JOINT_BOUND_RAD: f64 = 1e-3;
const TIP_BOUND_M: f64 = 0.5e-3;
/// Joint bound of a resumed plan's first interval: it starts from rest with the
/// motion's velocity (see `run::resume_plan`).
const RESUME_JOINT_BOUND_RAD: f64 = 5e-3;

/// The demo scene's plan as the planner makes it (planner/tests/golden_plan.rs holds
/// the recorded file to what planning the scene gives).
fn demo_plan() -> &'static Plan {
    static PLAN: OnceLock<Plan> = OnceLock::new();
    PLAN.get_or_init(|| {
        Plan::decode(include_bytes!("../../examples/plans/sphere-rotate.plan")).expect("a plan")
    })
}

fn run_with(opts: &RunOptions, inject: &Injection) -> (RunReport, Vec<RunEvent>) {
    let mut events = Vec::new();
    let mut sealer = host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key());
    let report = run::run_in_process(demo_plan(), &mut sealer, opts, inject, &mut |e| {
        events.push(e.clone())
    })
    .expect("the run starts");
    println!("{}", report.to_markdown());
    (report, events)
}

/// Every arm joint and fingertip within its documented bound.
fn assert_tracks_within_bounds(r: &RunReport) {
    let (joint, tip) = (r.max_joint_error_rad(), r.max_fingertip_error_m());
    assert!(joint < JOINT_BOUND_RAD, "worst joint error {joint} rad");
    assert!(tip < TIP_BOUND_M, "worst fingertip error {tip} m");
}

/// Every board's last three execution states are a whole run, and it saw no fault (the
/// states before may be an earlier run's).
fn assert_every_board_ends_done_without_faults(r: &RunReport) {
    for b in &r.boards {
        let n = b.exec_states.len();
        assert!(n >= 3, "{b:?}");
        assert_eq!(
            &b.exec_states[n - 3..],
            [ExecState::Armed, ExecState::Running, ExecState::Done],
            "{b:?}"
        );
        assert!(b.faults_seen.is_empty(), "{b:?}");
    }
}

fn board(r: &RunReport, node: u8) -> &run::BoardRun {
    r.boards.iter().find(|b| b.node == node).expect("board")
}

fn stopped(r: &RunReport) -> (&RunFault, f64, bool) {
    match &r.outcome {
        Outcome::Stopped {
            fault,
            at_plan_s,
            all_safe_in_time,
        } => (fault, *at_plan_s, *all_safe_in_time),
        Outcome::Completed => panic!("the run was expected to stop"),
    }
}

#[test]
fn the_demo_plan_runs_to_the_end_in_lockstep_within_the_tracking_bounds() {
    let (r, events) = run_with(&RunOptions::default(), &Injection::default());
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(r.not_at_rest.is_empty(), "{:?}", r.not_at_rest);
    for b in &r.boards {
        assert_eq!(
            &b.exec_states[..3],
            [ExecState::Armed, ExecState::Running, ExecState::Done],
            "{b:?}"
        );
        assert!(b.faults_seen.is_empty(), "{b:?}");
        assert!(b.heartbeats >= 10, "{b:?}");
    }
    // Every joint and fingertip tracked, sampled over the whole plan.
    assert_eq!(r.joints.len(), 6);
    assert_eq!(r.fingertips.len(), 3);
    let plan_s = r.plan_duration_s;
    assert!(r.joints.iter().all(|j| j.samples as f64 >= 80.0 * plan_s));
    assert_tracks_within_bounds(&r);
    // Host and boards share one simulated clock: compared without any offset.
    assert_eq!(r.clock_offsets_ms, [0.0; 3]);
    // Lockstep: every board started on the common start tick.
    for b in &r.boards {
        assert_eq!(b.started_at_tick, Some(r.start_tick), "{b:?}");
    }
    // The paths in the report are the compared ones: the planned column is the
    // reference, the achieved column follows it.
    let last = r.joint_path.last().expect("joint path");
    for j in 0..6 {
        assert!((last.planned[j] - last.achieved[j]).abs() < JOINT_BOUND_RAD);
    }
    assert!(
        r.tension_range_n
            .is_some_and(|(lo, hi)| lo >= 0.0 && hi > lo)
    );
    assert!(r.bus_load_percent > 1.0 && r.bus_load_percent < 100.0);
    // Progress events reach the end of the plan.
    let uploads = events
        .iter()
        .filter(|e| matches!(e, RunEvent::Uploaded { .. }))
        .count();
    assert_eq!(uploads, 3);
    assert!(events.iter().any(|e| matches!(e, RunEvent::Started { .. })));
}

#[test]
fn a_board_killed_mid_run_is_detected_and_the_others_go_safe_in_time() {
    let opts = RunOptions::default();
    let kill_at_s = 0.8;
    let node = NodeId::new(0x12).unwrap();
    let (r, _) = run_with(
        &opts,
        &Injection {
            kill: Some((node, kill_at_s)),
            ..Injection::default()
        },
    );
    let (fault, at_s, all_safe) = stopped(&r);
    assert!(
        matches!(fault, RunFault::NodeSilent { node: 0x12, .. }),
        "{fault:?}"
    );
    // Silent = no frame for the heartbeat timeout; its last heartbeat came up to one
    // period (100 ms) before the kill.
    let timeout_s = opts.heartbeat_timeout_us as f64 * 1e-6;
    assert!(
        at_s > kill_at_s + timeout_s - 0.1 && at_s < kill_at_s + timeout_s + 0.01,
        "{at_s}"
    );
    assert!(all_safe);
    assert!(board(&r, 0x12).lost);
    for n in [0x11, 0x20] {
        let b = board(&r, n);
        assert!(!b.lost);
        assert!(
            b.safe_after_ms
                .is_some_and(|ms| ms <= SAFE_DEADLINE_US as f64 / 1000.0),
            "{b:?}"
        );
        assert!(b.faults_seen.contains(Faults::EMERGENCY_STOP), "{b:?}");
        assert_eq!(b.exec_states.last(), Some(&ExecState::Aborted));
    }
}

#[test]
fn an_operator_stop_puts_every_board_in_its_safe_state_at_once() {
    let (r, _) = run_with(
        &RunOptions {
            operator_stop_at_s: Some(0.5),
            ..RunOptions::default()
        },
        &Injection::default(),
    );
    let (fault, at_s, all_safe) = stopped(&r);
    assert_eq!(fault, &RunFault::OperatorStop);
    assert!((at_s - 0.5).abs() < 0.001, "{at_s}");
    assert!(all_safe);
    for b in &r.boards {
        // The stop is handled in the board's next poll and announced at once.
        assert!(b.safe_after_ms.is_some_and(|ms| ms < 1.0), "{b:?}");
        assert!(b.faults_seen.contains(Faults::EMERGENCY_STOP), "{b:?}");
    }
    // The tracking analysis stops at the stop.
    assert!(r.joint_path.last().is_some_and(|p| p.t_s <= 0.5 + 1e-9));
}

#[test]
fn a_stopped_system_refuses_to_run_until_its_faults_are_cleared_then_resumes_to_the_end() {
    let plan = demo_plan();
    let mut sealer = host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key());
    let mut system = run::InProcessSystem::new(plan).expect("system");
    let stop = RunOptions {
        operator_stop_at_s: Some(0.7),
        ..RunOptions::default()
    };
    let r = system
        .run(plan, &mut sealer, &stop, &Injection::default(), &mut |_| {})
        .expect("first run");
    let (fault, at_s, all_safe) = stopped(&r);
    assert_eq!(fault, &RunFault::OperatorStop);
    assert!(all_safe);
    let rest = run::resume_plan(plan, at_s).expect("resume");

    // The boards still hold the stop: refused, naming every board and its fault.
    let err = system
        .run(
            &rest,
            &mut sealer,
            &RunOptions::default(),
            &Injection::default(),
            &mut |_| {},
        )
        .expect_err("latched faults refuse the run");
    let run::RunError::LatchedFaults(latched) = &err else {
        panic!("{err}");
    };
    let nodes: Vec<u8> = latched.iter().map(|l| l.node).collect();
    assert_eq!(nodes, [0x11, 0x12, 0x20], "{err}");
    for run::LatchedBoard { faults, .. } in latched {
        assert!(faults.contains(Faults::EMERGENCY_STOP), "{err}");
    }
    assert!(err.to_string().contains("--clear-faults"), "{err}");

    // Cleared by the operator: the rest of the plan runs from where the arm stopped.
    let resume = RunOptions {
        clear_faults: true,
        ..RunOptions::default()
    };
    let mut events = Vec::new();
    let r = system
        .run(
            &rest,
            &mut sealer,
            &resume,
            &Injection::default(),
            &mut |e| events.push(e.clone()),
        )
        .expect("resumed run");
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    assert!(events.contains(&RunEvent::Phase(run::Phase::ClearingFaults)));
    // The boards stopped at rest while the plan was moving: the resumed plan asks for
    // that motion's velocity at once, so it starts with a velocity step (the wrist, the
    // fastest joint there, lags 2 mrad at first); on the whole it tracks as usual.
    assert!(
        r.max_joint_error_rad() < RESUME_JOINT_BOUND_RAD,
        "{}",
        r.max_joint_error_rad()
    );
    assert!(
        r.joints.iter().all(|j| j.rms < JOINT_BOUND_RAD),
        "{:?}",
        r.joints
    );
    assert!(
        r.max_fingertip_error_m() < TIP_BOUND_M,
        "{}",
        r.max_fingertip_error_m()
    );
    // Before arming the players still report the stopped run's abort.
    assert_every_board_ends_done_without_faults(&r);
}

#[test]
fn a_completed_run_is_followed_by_the_way_back_on_the_same_boards() {
    let plan = demo_plan();
    let mut sealer = host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key());
    let mut system = run::InProcessSystem::new(plan).expect("system");
    let opts = RunOptions::default();
    let r = system
        .run(plan, &mut sealer, &opts, &Injection::default(), &mut |_| {})
        .expect("first run");
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    // The boards rest at the plan's end pose: the reversed plan starts there.
    let back = run::reversed_plan(plan);
    assert_eq!(
        back.steps[0].arm_joints_rad,
        plan.steps.last().unwrap().arm_joints_rad
    );
    assert_eq!(
        back.steps.last().unwrap().t_s,
        plan.steps.last().unwrap().t_s
    );
    let r = system
        .run(
            &back,
            &mut sealer,
            &opts,
            &Injection::default(),
            &mut |_| {},
        )
        .expect("the way back starts");
    println!("{}", r.to_markdown());
    assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
    assert_every_board_ends_done_without_faults(&r);
    assert_tracks_within_bounds(&r);
}

#[test]
fn a_resumed_plan_starts_at_the_planned_state_of_the_stop_time() {
    let plan = demo_plan();
    // Between two steps: 30 % of the way from step 4 to step 5.
    let (a, b) = (&plan.steps[4], &plan.steps[5]);
    let at_s = f64::from(a.t_s) + 0.3 * f64::from(b.t_s - a.t_s);
    let rest = run::resume_plan(plan, at_s).expect("resume");
    assert_eq!(rest.steps.len(), plan.steps.len() - 4);
    let first = &rest.steps[0];
    assert_eq!(first.t_s, 0.0);
    for j in 0..6 {
        let want = a.arm_joints_rad[j] + 0.3 * (b.arm_joints_rad[j] - a.arm_joints_rad[j]);
        assert!((first.arm_joints_rad[j] - want).abs() < 1e-6, "joint {j}");
    }
    for f in 0..3 {
        for c in 0..3 {
            let want = a.fingertip_palm_m[f][c]
                + 0.3 * (b.fingertip_palm_m[f][c] - a.fingertip_palm_m[f][c]);
            assert!((first.fingertip_palm_m[f][c] - want).abs() < 1e-7);
        }
    }
    let q = first.object_pose_world.quat_wxyz;
    assert!((q.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-6);
    // Then the later steps, retimed.
    for (r, p) in rest.steps[1..].iter().zip(&plan.steps[5..]) {
        assert!((f64::from(r.t_s) - (f64::from(p.t_s) - at_s)).abs() < 1e-5);
        assert_eq!(r.arm_joints_rad, p.arm_joints_rad);
    }
    // At a step's own time the resumed plan starts with that step's state.
    let at_step = run::resume_plan(plan, f64::from(a.t_s)).expect("resume");
    assert_eq!(at_step.steps[0].arm_joints_rad, a.arm_joints_rad);
    assert_eq!(at_step.steps.len(), plan.steps.len() - 4);
    for bad in [-0.1, f64::from(plan.header.duration_s), f64::NAN] {
        assert!(run::resume_plan(plan, bad).is_err(), "{bad}");
    }
    // A plan of one step, at 1 s: nothing to resume, and no step past the end read.
    let mut one = plan.steps[0];
    one.t_s = 1.0;
    let single = Plan::new(vec![one]);
    let err = run::resume_plan(&single, 0.5).unwrap_err();
    assert!(err.to_string().contains("one step"), "{err}");
}

#[test]
fn a_stalled_host_is_caught_by_every_boards_watchdog() {
    let (r, _) = run_with(
        &RunOptions::default(),
        &Injection {
            host_stall: Some((0.5, 0.8)),
            ..Injection::default()
        },
    );
    let (fault, at_s, all_safe) = stopped(&r);
    assert!(
        matches!(fault, RunFault::NodeFault { faults, .. } if faults.contains(Faults::HEARTBEAT_LOSS)),
        "{fault:?}"
    );
    // The host notices when it is back: at the end of its stall.
    assert!((at_s - 1.3).abs() < 0.01, "{at_s}");
    assert!(all_safe);
    for b in &r.boards {
        // Each went safe on its own (its watchdog latched the loss); the host, whose
        // receive queue overflowed during the stall, learns it from the first
        // heartbeat that reaches it.
        assert!(b.faults_seen.contains(Faults::HEARTBEAT_LOSS), "{b:?}");
        assert!(
            b.safe_after_ms
                .is_some_and(|ms| ms <= SAFE_DEADLINE_US as f64 / 1000.0),
            "{b:?}"
        );
    }
}

#[test]
fn a_lossy_bus_still_uploads_verified_plans_and_runs_them() {
    // Every kind of fault on one frame in 500 per receiver (upload included): the
    // protocol resends what was lost, the boards repeat their status reports.
    let (r, _) = run_with(
        &RunOptions::default(),
        &Injection {
            bus: FaultConfig::uniform(7, 0.002),
            ..Injection::default()
        },
    );
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.max_joint_error_rad() < JOINT_BOUND_RAD);
    assert!(r.max_fingertip_error_m() < TIP_BOUND_M);
}

#[test]
fn bad_options_are_refused_before_anything_starts() {
    let err = run::run_in_process(
        demo_plan(),
        &mut host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key()),
        &RunOptions {
            time_scale: 0,
            ..RunOptions::default()
        },
        &Injection::default(),
        &mut |_| {},
    )
    .expect_err("time scale 0");
    assert!(err.to_string().contains("time scale"), "{err}");
}

#[test]
fn a_missing_board_is_named_before_anything_is_sent() {
    let mut plan = demo_plan().clone();
    plan.steps.truncate(2);
    let bus = virtual_can::VirtualBus::default();
    let mut host = host_link::HostLink::new(bus.attach());
    let mut clock = host_link::SimClock {
        now_us: 0,
        step_us: 20,
    };
    // Only the tendon controller is on this bus, and it never answers: its node is
    // polled once (boot message and heartbeat) and then left alone.
    let mut hand = system_sim::SimBoard::new(
        NodeId::new(0x20).unwrap(),
        protocol::messages::NodeKind::TendonHand,
        4096,
        8,
        bus.attach(),
    );
    hand.poll(0);
    let err = run::execute(
        &mut host,
        &mut clock,
        &mut |_| {},
        &plan,
        &mut host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key()),
        &RunOptions::default(),
        &mut |_| {},
    )
    .expect_err("two boards are missing");
    assert!(
        matches!(&err, run::RunError::Missing(m) if m == &[0x11, 0x12]),
        "{err}"
    );
    assert!(err.to_string().contains("0x11, 0x12"), "{err}");
    // Nothing but the host's own silence: no frame was sent to any board.
    assert_eq!(host.stats().tx_frames, 0);
}

/// The run's time series against the report's totals, and `run.html` with a figure
/// each: heartbeat events one per counted heartbeat, the windowed bus load averaging
/// to the run's load, every tension report inside the hand's tension range, and a
/// stopped run's page with each board's drive change after the stop.
#[test]
fn the_run_page_plots_what_the_report_counts() {
    let (r, _) = run_with(&RunOptions::default(), &Injection::default());
    for b in &r.boards {
        let beats = r
            .events
            .iter()
            .filter(|e| e.node == b.node && e.kind == run::EventKind::Heartbeat)
            .count();
        assert_eq!(beats, b.heartbeats, "{b:?}");
        let exec: Vec<&str> = r
            .events
            .iter()
            .filter(|e| e.node == b.node && e.kind == run::EventKind::Exec)
            .map(|e| e.what.as_str())
            .collect();
        assert!(
            exec.windows(3).any(|w| w == ["Armed", "Running", "Done"]),
            "{exec:?}"
        );
    }
    // Windows of BUS_SAMPLE_US: their mean is the whole run's load (the run's total
    // also counts the frames before the first sample and after the last).
    let mean =
        r.bus_load_path.iter().map(|s| s.load_percent).sum::<f64>() / r.bus_load_path.len() as f64;
    assert!(r.bus_load_path.len() > 40, "{}", r.bus_load_path.len());
    assert!(
        (mean - r.bus_load_percent).abs() < 0.1 * r.bus_load_percent,
        "windows {mean:.1} % against the run's {:.1} %",
        r.bus_load_percent
    );
    assert_eq!(4 * r.tension_path.len(), r.tension_samples);
    let (lo, hi) = robot_model::limits::TENDON_TENSION_RANGE_N;
    assert!(
        r.tension_path
            .iter()
            .all(|s| s.tension_n.iter().all(|t| (lo..=hi).contains(t))),
        "a tension outside {lo}..{hi} N"
    );

    let dir = std::env::temp_dir().join(format!("host-ops-run-page-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = run::write_report(&r, &dir).expect("report written");
    assert_eq!(files[0], dir.join("run.html"));
    let html = std::fs::read_to_string(&files[0]).expect("run.html");
    for id in ["joints", "fingertips", "tracking", "tensions", "bus"] {
        assert!(html.contains(&format!("<figure id=\"{id}\">")), "{id}");
        assert!(files.contains(&dir.join(format!("{id}.svg"))), "{id}.svg");
    }
    assert!(html.contains(&r.headline()), "the run in words");
    for fetch in [" src=", " href=", "<link", "url("] {
        assert!(!html.contains(fetch), "{fetch} in run.html");
    }

    let (stopped_run, _) = run_with(
        &RunOptions {
            operator_stop_at_s: Some(0.5),
            ..RunOptions::default()
        },
        &Injection::default(),
    );
    let (_, at_s, _) = stopped(&stopped_run);
    for b in &stopped_run.boards {
        assert!(
            stopped_run
                .events
                .iter()
                .any(|e| e.node == b.node && e.kind == run::EventKind::Drive && e.t_s >= at_s),
            "board {:#04x}: no drive change after the stop",
            b.node
        );
    }
    let files = run::write_report(&stopped_run, &dir).expect("report written");
    assert!(
        std::fs::read_to_string(&files[0])
            .unwrap()
            .contains("stopped at plan time")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
