//! Hybrid position/force control on the simulated PUMA 560 against a stiff wall.
#![allow(clippy::needless_range_loop)]

use firmware_arc::axis::{Axis, AxisInput, AxisLimits, CascadeGains};
use firmware_arc::drive::{PUMA_NOMINAL_Q_RAD, puma560_drives};
use firmware_arc::hybrid::{HybridController, HybridGains, HybridTarget};
use firmware_arc::plant::{PumaPlant, Wall};
use robot_model::Puma560;
use std::f64::consts::PI;

const K_WALL: f64 = 50_000.0;
const F_PRESS: f64 = 20.0;
const T_SWITCH: f64 = 0.2;
const T_SLIDE: (f64, f64) = (1.2, 1.7);
const SLIDE_M: f64 = 0.03;
const T_END: f64 = 2.1;
const T_SETTLED: f64 = 1.1;

struct Out {
    /// (t, normal force pressed on the wall N, x error m, y error m)
    log: Vec<(f64, f64, f64, f64)>,
    /// Largest change of a joint torque's 5 ms mean across the switch, N m.
    switch_jump_nm: f64,
}

fn slide(t: f64) -> (f64, f64, f64) {
    let d = T_SLIDE.1 - T_SLIDE.0;
    let s = ((t - T_SLIDE.0) / d).clamp(0.0, 1.0);
    let moving = s > 0.0 && s < 1.0;
    let x = SLIDE_M * 0.5 * (1.0 - (PI * s).cos());
    let v = if moving {
        SLIDE_M * 0.5 * PI / d * (PI * s).sin()
    } else {
        0.0
    };
    let a = if moving {
        SLIDE_M * 0.5 * (PI / d).powi(2) * (PI * s).cos()
    } else {
        0.0
    };
    (x, v, a)
}

fn run(bumpless: bool) -> Out {
    let arm = Puma560::standard();
    let drives = puma560_drives(&arm);
    let q0 = PUMA_NOMINAL_Q_RAD;
    let mut plant = PumaPlant::new(q0);
    let tool0 = arm.fk(&q0);
    let p0 = [tool0.pos_m[0], tool0.pos_m[1], tool0.pos_m[2]];
    // Wall 5 mm below the tool, normal up.
    plant.wall = Some(Wall {
        normal_base: [0.0, 0.0, 1.0],
        point_base_m: [0.0, 0.0, p0[2] - 0.005],
        stiffness_n_per_m: K_WALL,
        damping_ns_per_m: 50.0,
    });
    let limits = AxisLimits {
        following_error_max_rad: 1.0,
        ..AxisLimits::default()
    };
    let mut axes: [Axis; 6] = core::array::from_fn(|j| {
        Axis::new(
            drives[j],
            CascadeGains::default_for(&drives[j]),
            limits,
            1e-4,
        )
    });
    let input = |plant: &PumaPlant, j| AxisInput {
        counts: plant.counts(j),
        index: false,
        potentiometer_rad: 0.0,
        home_switch: false,
    };
    for (j, a) in axes.iter_mut().enumerate() {
        a.sense(&input(&plant, j));
        a.shutdown().unwrap();
        a.set_absolute(q0[j]);
        a.enable().unwrap();
    }
    let mut ctl = HybridController::new(HybridGains::default());
    let mut out = Out {
        log: Vec::new(),
        switch_jump_nm: 0.0,
    };
    let (mut before, mut after) = ([0.0; 6], [0.0; 6]);
    let steps = (T_END / 1e-4) as usize;
    for k in 0..steps {
        let now_us = (k as u64 + 1) * 100;
        plant.latch(now_us);
        for (j, a) in axes.iter_mut().enumerate() {
            a.sense(&input(&plant, j));
        }
        if k % 10 != 0 {
            continue;
        }
        let ms = now_us / 1000; // control sample index (1 kHz)
        let t = now_us as f64 * 1e-6;
        let (dx, vx, ax) = slide(t);
        let target = HybridTarget {
            pos_base_m: [p0[0] + dx, p0[1], p0[2]],
            vel_base_m_s: [vx, 0.0, 0.0],
            acc_base_m_s2: [ax, 0.0, 0.0],
            rot_base: tool0.rot,
            ang_vel_base_rad_s: [0.0; 3],
            ang_acc_base_rad_s2: [0.0; 3],
            force_base_n: [0.0, 0.0, -F_PRESS],
            force_axes: [false, false, t >= T_SWITCH],
        };
        let q: [f64; 6] = core::array::from_fn(|j| axes[j].q_rad());
        let qd: [f64; 6] = core::array::from_fn(|j| axes[j].qd_rad_s());
        let tau = ctl.torque_nm(
            &q,
            &qd,
            &target,
            &plant.contact_force_base_n,
            1e-3,
            bumpless,
        );
        let switch_ms = (T_SWITCH * 1e3) as u64;
        for j in 0..6 {
            if ms + 5 >= switch_ms && ms < switch_ms {
                before[j] += tau[j] / 5.0;
            }
            if ms >= switch_ms && ms < switch_ms + 5 {
                after[j] += tau[j] / 5.0;
            }
        }
        if ms == switch_ms + 5 {
            out.switch_jump_nm = (0..6)
                .map(|j| (after[j] - before[j]).abs())
                .fold(0.0, f64::max);
        }
        for j in 0..6 {
            axes[j].set_torque(tau[j], q[j], 0.0).unwrap();
            plant.set_current_a(j, axes[j].current_a());
        }
        let p = arm.fk(&plant.q_rad).pos_m;
        // The tool presses down: the contact force on it points up (+z).
        out.log.push((
            t,
            plant.contact_force_base_n[2],
            p0[0] + dx - p[0],
            p0[1] - p[1],
        ));
    }
    out
}

/// Pressing 20 N down on a 50 kN/m wall 5 mm below (the approach capped at 10 mm/s:
/// contact about half a second after the switch) while sliding 3 cm along x from 1.2
/// to 1.7 s: from 1.1 s on the normal force stays within 5 % (1 N) of
/// the command, including the slide, and the free directions track within 1 mm; the
/// switch from position to force control at 0.2 s is bumpless: the 5 ms mean joint
/// torques change by less than 4 N m across it (that is the force loop starting to
/// push towards the wall), at least 5x less than with an uninitialised switch.
#[test]
fn force_within_5_percent_while_free_directions_track() {
    let out = run(true);
    let window: Vec<_> = out.log.iter().filter(|r| r.0 >= T_SETTLED).collect();
    let f_err = window
        .iter()
        .map(|r| (r.1 - F_PRESS).abs())
        .fold(0.0, f64::max);
    let x_err = window.iter().map(|r| r.2.abs()).fold(0.0, f64::max);
    let y_err = window.iter().map(|r| r.3.abs()).fold(0.0, f64::max);
    let worst = window
        .iter()
        .max_by(|a, b| (a.1 - F_PRESS).abs().total_cmp(&(b.1 - F_PRESS).abs()))
        .unwrap();
    println!(
        "worst force sample at t = {:.3} s: {:.3} N",
        worst.0, worst.1
    );
    let plain = run(false);
    println!(
        "force error max {f_err:.3} N ({:.2} %), x error {:.3} mm, y error {:.3} mm; torque change across the switch {:.3} N m (uninitialised {:.3})",
        f_err / F_PRESS * 100.0,
        x_err * 1e3,
        y_err * 1e3,
        out.switch_jump_nm,
        plain.switch_jump_nm
    );
    assert!(f_err <= 0.05 * F_PRESS, "force error {f_err} N");
    assert!(x_err < 1e-3 && y_err < 1e-3, "{x_err} {y_err}");
    assert!(out.switch_jump_nm < 4.0, "{}", out.switch_jump_nm);
    assert!(
        plain.switch_jump_nm > 5.0 * out.switch_jump_nm,
        "{}",
        plain.switch_jump_nm
    );
}
