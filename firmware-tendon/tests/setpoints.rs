//! Setpoint steps (Setpoint::Fingertip, no plan): large jumps across the workspace are
//! shaped by the reference follower; every tendon stays in [T_min, T_max] on every
//! tick and the fingertip settles on the target.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use node_shell::Application;
use protocol::messages::Setpoint;

/// Documented bound: fingertip error 700 ms after a setpoint step (joint moves up to 1.6 rad at 3 rad/s, 60 rad/s^2), m.
const SETTLED_ERR_M: f64 = 0.3e-3;

#[test]
fn setpoint_steps_keep_tensions_in_bounds_and_settle() {
    let h = hand();
    let targets = [
        [0.3, 1.2, 1.4],
        [-0.4, -0.1, 0.2],
        [0.45, 1.5, -0.4],
        [0.0, 0.3, 1.8],
        [0.0, 0.5, 0.6],
    ];
    let mut hn = Harness::new(Q0);
    hn.step_ms();
    hn.enable();
    hn.run_ms(100);
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for q in targets {
        let mut tips = [[0.0; 3]; 3];
        for f in 0..3 {
            // Each finger gets a permutation of the joint targets.
            let qf = [q[0] * if f == 1 { -1.0 } else { 1.0 }, q[1], q[2]];
            let p = h.tip_palm_m(f, &qf).unwrap();
            tips[f] = [p.x, p.y, p.z];
            hn.app.on_setpoint(&Setpoint::Fingertip {
                finger: f as u8,
                tip_palm_um: tips[f].map(|v| (v * 1e6).round() as i32),
            });
        }
        for _ in 0..700 {
            hn.step_ms();
            for f in 0..3 {
                for t in hn.app.io().tension_n(f) {
                    lo = lo.min(t);
                    hi = hi.max(t);
                }
            }
        }
        for f in 0..3 {
            let e = dist(hn.app.io().tip_palm_m(f), tips[f]);
            assert!(e < SETTLED_ERR_M, "finger {f} target {q:?}: {e}");
        }
    }
    println!("tensions {lo:.2}..{hi:.2} N");
    assert!(lo >= 2.0 && hi <= 100.0, "{lo}..{hi}");
    assert!(hn.app.faults().is_empty(), "{:?}", hn.app.faults());
}
