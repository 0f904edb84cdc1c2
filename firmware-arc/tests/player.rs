//! The plan player's start on the shared sync time base.

mod common;

use common::*;
use firmware_arc::ctc::JointReference;
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use firmware_arc::player::PlanPlayer;
use protocol::messages::ExecState;

const SYNC_PERIOD_US: u32 = 10_000;

/// Board 1's part of a 1 s plan, loaded into a player.
fn loaded() -> (Vec<u8>, PlanPlayer) {
    let plan = arm_plan(PUMA_NOMINAL_Q_RAD, [0.3, -0.2, 0.25, 0.4], 0.8, 1.0);
    let bytes = board1_part(&plan);
    let mut p = PlanPlayer::new();
    p.load(&bytes).unwrap();
    (bytes, p)
}

#[test]
fn a_sync_kept_from_an_earlier_session_does_not_start_the_plan() {
    let (bytes, mut p) = loaded();
    let mut r = JointReference::default();
    // The last sync of the host's previous session, tick 900, is what the board holds
    // when the new session (ticks from 1 again) arms the plan for tick 21.
    let stale = Some((900, 5_000_000));
    p.arm(&bytes, 21, stale).unwrap();
    for now in [5_000_100, 6_000_000, 9_000_000] {
        let playing = p.sample(Some(&bytes), now, stale, SYNC_PERIOD_US, &mut r);
        assert!(!playing, "at {now} us on the stale sync");
        assert_eq!(p.state(), ExecState::Armed);
    }
    // The new session's ticks place the start: tick 21 arrives at 9.11 s.
    let before = Some((20, 9_100_000));
    assert!(!p.sample(Some(&bytes), 9_100_000, before, SYNC_PERIOD_US, &mut r));
    assert_eq!(p.state(), ExecState::Armed);
    let start = Some((21, 9_110_000));
    assert!(p.sample(Some(&bytes), 9_110_500, start, SYNC_PERIOD_US, &mut r));
    assert_eq!(p.state(), ExecState::Running);
    assert!((p.t_s() - 0.0005).abs() < 1e-9, "{}", p.t_s());
}

#[test]
fn without_an_earlier_sync_the_first_one_past_the_start_tick_starts_it() {
    let (bytes, mut p) = loaded();
    let mut r = JointReference::default();
    p.arm(&bytes, 5, None).unwrap();
    // Tick 7 at 1.0 s: tick 5 was at 0.98 s, so the plan is 20.2 ms in at 1.0002 s.
    assert!(p.sample(
        Some(&bytes),
        1_000_200,
        Some((7, 1_000_000)),
        SYNC_PERIOD_US,
        &mut r
    ));
    assert!((p.t_s() - 0.0202).abs() < 1e-9, "{}", p.t_s());
}
