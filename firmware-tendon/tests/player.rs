//! Plan player: start on the shared sync time base, pause/resume by time-scale ramps,
//! in-place step cursor.

mod common;

use common::*;
use firmware_tendon::player::{ExecError, PlanPlayer};
use node_shell::{Application, SyncPoint};
use protocol::messages::{ExecCommand, ExecState};

fn demo_plan() -> protocol::plan::Plan {
    plan_from_joint_path(0.5, 0.01, |t| [[0.1 * t, 0.5 + 0.4 * t, 0.6 - 0.2 * t]; 3])
}

#[test]
fn start_time_follows_the_sync_points() {
    let plan = demo_plan();
    let bytes = plan.hand_trajectory().encode().unwrap();
    let mut p = PlanPlayer::new(10_000);
    assert_eq!(p.start_at_tick(5, None, None), Err(ExecError::NoPlan));
    p.load(&bytes).unwrap();
    p.start_at_tick(105, Some(&bytes), None).unwrap();
    // Tick 100 arrived at local 1_000_300 us: tick 105 is at 1_050_300 us.
    let sync = Some(SyncPoint {
        tick: 100,
        at_us: 1_000_300,
    });
    let first = p.update(1_000_300, sync, Some(&bytes)).unwrap().unwrap();
    assert_eq!(p.state(), ExecState::Armed);
    let step0 = plan.steps[0].fingertip_palm_m[1].map(f64::from);
    assert!(
        dist(first.tips_palm_m[1], step0) < 1e-9,
        "approach holds step 0"
    );
    p.update(1_050_299, sync, Some(&bytes)).unwrap();
    assert_eq!(p.state(), ExecState::Armed);
    let t = p
        .update(1_050_300 + 123_000, sync, Some(&bytes))
        .unwrap()
        .unwrap();
    assert_eq!(p.state(), ExecState::Running);
    assert!((p.plan_time_s() - 0.123).abs() < 1e-9);
    assert_eq!(p.step(), 12);
    for f in 0..3 {
        assert!(dist(t.tips_palm_m[f], plan_tip_at(&plan, f, 0.123)) < 1e-7);
    }
    // Runs to the end.
    p.update(1_050_300 + 600_000, sync, Some(&bytes)).unwrap();
    assert_eq!(p.state(), ExecState::Done);
    assert_eq!(p.step(), 50);
    // Wrong states.
    assert_eq!(p.resume(), Err(ExecError::WrongState));
    assert_eq!(p.pause(), Err(ExecError::WrongState));
}

#[test]
fn a_sync_kept_from_an_earlier_session_does_not_start_the_plan() {
    let plan = demo_plan();
    let bytes = plan.hand_trajectory().encode().unwrap();
    let mut p = PlanPlayer::new(10_000);
    p.load(&bytes).unwrap();
    // The last sync of the host's previous session, tick 900, is what the board holds
    // when the new session (ticks from 1 again) arms the plan for tick 21.
    let stale = SyncPoint {
        tick: 900,
        at_us: 5_000_000,
    };
    p.start_at_tick(21, Some(&bytes), Some(stale)).unwrap();
    for now in [5_000_100, 6_000_000, 9_000_000] {
        p.update(now, Some(stale), Some(&bytes)).unwrap();
        assert_eq!(p.state(), ExecState::Armed, "at {now} us on the stale sync");
    }
    // The new session's ticks place the start: tick 20 at 9.1 s, so tick 21 at 9.11 s.
    let fresh = Some(SyncPoint {
        tick: 20,
        at_us: 9_100_000,
    });
    p.update(9_100_000, fresh, Some(&bytes)).unwrap();
    assert_eq!(p.state(), ExecState::Armed);
    p.update(9_110_000 + 50_000, fresh, Some(&bytes)).unwrap();
    assert_eq!(p.state(), ExecState::Running);
    assert!((p.plan_time_s() - 0.05).abs() < 1e-9, "{}", p.plan_time_s());
}

#[test]
fn pause_ramps_down_holds_on_the_path_and_resume_continues() {
    let plan = demo_plan();
    let mut h = Harness::new([[0.0, 0.5, 0.6]; 3]);
    h.plan = Some(plan.hand_trajectory().encode().unwrap());
    h.app.on_plan_committed(h.plan.as_deref().unwrap());
    h.enable();
    h.app
        .on_exec(&ExecCommand::StartAtTick { tick: 10 }, h.plan.as_deref());
    h.run_ms(100 + 150);
    let st = h.app.on_exec(&ExecCommand::Pause, h.plan.as_deref());
    assert_eq!(st.state, ExecState::Paused);
    let t_pause = h.app.player().plan_time_s();
    h.run_ms(150);
    let t_held = h.app.player().plan_time_s();
    // A linear ramp of 100 ms loses half of it: the plan advanced about 50 ms more.
    assert!(
        (t_held - t_pause - 0.05).abs() < 0.003,
        "{t_pause} -> {t_held}"
    );
    h.run_ms(100);
    assert!(
        (h.app.player().plan_time_s() - t_held).abs() < 1e-9,
        "frozen"
    );
    // Holding on the path: the fingertip is at the plan point of the frozen time.
    for f in 0..3 {
        let e = dist(h.app.io().tip_palm_m(f), plan_tip_at(&plan, f, t_held));
        assert!(e < 0.3e-3, "finger {f}: {e}");
    }
    let st = h.app.on_exec(&ExecCommand::Resume, h.plan.as_deref());
    assert_eq!(st.state, ExecState::Running);
    h.run_ms(500);
    assert_eq!(h.app.player().state(), ExecState::Done);
    for f in 0..3 {
        let e = dist(h.app.io().tip_palm_m(f), plan_tip_at(&plan, f, 0.5));
        assert!(e < 0.3e-3, "finger {f}: {e}");
    }
    assert!(h.app.faults().is_empty());
}
