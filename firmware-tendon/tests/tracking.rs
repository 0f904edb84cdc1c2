//! Plan tracking against the simulated hand: fingertip error and tension bounds on
//! every tick, for random feasible paths (joint-space paths through FK).

mod common;

use common::*;
use firmware_tendon::hw::MOTORS;
use proptest::prelude::*;
use protocol::messages::{ExecCommand, ExecState};
use node_shell::Application;

/// Documented bound: fingertip (plant truth) vs the plan's interpolated path, m,
/// while the plan runs (after the start).
const TIP_ERR_MAX_M: f64 = 1.0e-3;
/// Documented bound: RMS of the same error, m.
const TIP_ERR_RMS_M: f64 = 0.4e-3;

struct Outcome {
    max_err_m: f64,
    rms_err_m: f64,
    t_min_seen: f64,
    t_max_seen: f64,
    done: bool,
}

fn run_plan(q_start: [[f64; 3]; 3], plan: &protocol::plan::Plan, start_tick: u32) -> Outcome {
    let mut h = Harness::new(q_start);
    h.plan = Some(plan.encode().unwrap());
    h.app.on_plan_committed(h.plan.as_deref().unwrap());
    h.enable();
    let status = h
        .app
        .on_exec(&ExecCommand::StartAtTick { tick: start_tick }, h.plan.as_deref());
    assert_eq!(status.state, ExecState::Armed);
    let start_us = start_tick as u64 * 10_000;
    let dur_us = (plan.header.duration_s as f64 * 1e6) as u64;
    let (mut max_err, mut sq, mut n) = (0.0f64, 0.0, 0u32);
    let (mut t_lo, mut t_hi) = (f64::INFINITY, 0.0f64);
    let end = start_us + dur_us + 100_000;
    while h.time.now_us() < end {
        h.step_ms();
        let now = h.time.now_us();
        let plant = h.app.io();
        // Tension bounds on every tick once the pretension was built up (50 ms).
        if now > 50_000 {
            for m in 0..MOTORS {
                let t = plant.tension_n(m / 4)[m % 4];
                t_lo = t_lo.min(t);
                t_hi = t_hi.max(t);
            }
        }
        if now > start_us && now <= start_us + dur_us {
            let t_plan = (now - start_us) as f64 * 1e-6;
            for f in 0..3 {
                let e = dist(plant.tip_palm_m(f), plan_tip_at(plan, f, t_plan));
                max_err = max_err.max(e);
                sq += e * e;
                n += 1;
            }
        }
    }
    Outcome {
        max_err_m: max_err,
        rms_err_m: (sq / n.max(1) as f64).sqrt(),
        t_min_seen: t_lo,
        t_max_seen: t_hi,
        done: h.app.player().state() == ExecState::Done,
    }
}

#[test]
fn tracks_a_smooth_joint_path() {
    let q = |t: f64| -> [[f64; 3]; 3] {
        core::array::from_fn(|f| {
            let ph = f as f64;
            [
                0.25 * (2.0 * t + ph).sin(),
                0.6 + 0.4 * (1.5 * t + ph).sin(),
                0.7 + 0.5 * (2.5 * t + 0.5 * ph).sin(),
            ]
        })
    };
    let plan = plan_from_joint_path(1.5, 0.01, q);
    let o = run_plan(q(0.0), &plan, 20);
    println!(
        "max {:.3} mm rms {:.3} mm tensions {:.2}..{:.2} N",
        o.max_err_m * 1e3,
        o.rms_err_m * 1e3,
        o.t_min_seen,
        o.t_max_seen
    );
    assert!(o.done);
    assert!(o.max_err_m < TIP_ERR_MAX_M);
    assert!(o.rms_err_m < TIP_ERR_RMS_M);
    assert!(o.t_min_seen >= 2.0 && o.t_max_seen <= 100.0);
}
