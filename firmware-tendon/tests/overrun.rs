//! Overrun handling: an artificially slow task (busy-wait on a clock that charges
//! time) is detected, counted and reported in `Telemetry::Timing`; the control law
//! keeps its 1 kHz rate. A control law that cannot keep its frame raises LOOP_OVERRUN.

mod common;

use common::*;
use firmware_tendon::sched::TaskId;
use protocol::Message;
use protocol::messages::{DriveState, Faults, NmtCommand, Telemetry};

fn operational(rig: &mut NodeRig) {
    rig.run_us(20_000);
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(100_000);
}

#[test]
fn slow_information_exchange_is_reported_and_control_keeps_its_rate() {
    // Every clock reading costs 200 ns; the information exchange burns 300 us per run
    // against its 100 us budget.
    let mut rig = NodeRig::new(Q0, 200);
    operational(&mut rig);
    rig.node
        .app_mut()
        .executive_mut()
        .inject_load(TaskId::InfoExchange, 300_000);
    rig.node.app_mut().executive_mut().reset_stats();
    let frames0 = rig.node.app().executive().frames();
    let runs0 = rig.node.app().executive().stats(TaskId::ControlLaw).runs;
    let t_start = rig.now_us();
    rig.run_us(500_000);
    let elapsed_ms = (rig.now_us() - t_start) / 1000;
    let exec = rig.node.app().executive();
    let info = exec.stats(TaskId::InfoExchange);
    let ctrl = exec.stats(TaskId::ControlLaw);
    println!(
        "info {info:?}\ncontrol {ctrl:?}\nframes {} missed {} max gap {} us",
        exec.frames() - frames0,
        exec.missed_frames(),
        exec.max_control_gap_us()
    );
    // Detected: every run of the slow task is an overrun, measured >= 300 us.
    assert!(
        info.runs >= 45 && info.overruns as u64 == info.runs,
        "{info:?}"
    );
    assert!(info.max_exec_ns >= 300_000);
    assert_eq!(ctrl.overruns, 0);
    // The control law kept its rate: one run per elapsed millisecond, no frame
    // missed, no gap longer than a frame plus the 100 us poll granularity.
    assert_eq!(exec.missed_frames(), 0);
    assert!(
        ctrl.runs - runs0 + 1 >= elapsed_ms,
        "{} runs in {elapsed_ms} ms",
        ctrl.runs - runs0
    );
    assert!(
        exec.max_control_gap_us() <= 1_200,
        "{}",
        exec.max_control_gap_us()
    );
    // Reported in telemetry (task 6 = information exchange), and no fault raised.
    let reported = rig.telemetry().iter().any(|(_, t)| {
        matches!(t, Telemetry::Timing { task: 6, max_exec_us, overruns } if *max_exec_us >= 300 && *overruns > 0)
    });
    assert!(reported, "Timing telemetry for task 6 with overruns");
    assert!(rig.heartbeats().iter().all(|(_, h)| h.faults.is_empty()));
    assert_eq!(rig.node.drive(), DriveState::Enabled);
}

#[test]
fn control_law_that_misses_its_frames_raises_loop_overrun() {
    let mut rig = NodeRig::new(Q0, 200);
    operational(&mut rig);
    // The control law now takes 2.5 frames: frames are missed back to back.
    rig.node
        .app_mut()
        .executive_mut()
        .inject_load(TaskId::ControlLaw, 2_500_000);
    rig.run_us(50_000);
    let exec = rig.node.app().executive();
    assert!(exec.missed_frames() >= 3);
    assert!(exec.stats(TaskId::ControlLaw).overruns > 0);
    assert!(
        rig.node.faults().contains(Faults::LOOP_OVERRUN),
        "{:?}",
        rig.node.faults()
    );
    assert_eq!(rig.node.drive(), DriveState::Fault);
    assert!(rig.node.app().is_safe());
    rig.run_us(200_000);
    assert!(
        rig.heartbeats()
            .iter()
            .any(|(_, h)| h.faults.contains(Faults::LOOP_OVERRUN))
    );
}

#[test]
fn missed_frames_with_the_drives_disabled_are_counted_and_do_not_block_the_enable() {
    let mut rig = NodeRig::new(Q0, 200);
    rig.run_us(20_000);
    // Before EnableDrives, the same 2.5-frame control law as above.
    rig.node
        .app_mut()
        .executive_mut()
        .inject_load(TaskId::ControlLaw, 2_500_000);
    rig.run_us(50_000);
    assert!(rig.node.app().executive().missed_frames() >= 3);
    assert!(rig.node.faults().is_empty(), "{:?}", rig.node.faults());
    rig.node
        .app_mut()
        .executive_mut()
        .inject_load(TaskId::ControlLaw, 0);
    operational(&mut rig);
    assert!(rig.node.faults().is_empty(), "{:?}", rig.node.faults());
    assert_eq!(rig.node.drive(), DriveState::Enabled);
}
