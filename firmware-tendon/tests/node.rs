//! Node level: the tendon application inside a `node_shell::Node` on the virtual CAN
//! bus, driven by `host_link::HostLink`: upload a plan, NMT operational, enable drives,
//! sync ticks, StartAtTick, run, and check the achieved fingertip path reported in
//! `Telemetry::Fingertip`.

mod common;

use common::*;
use protocol::Message;
use protocol::messages::{ExecCommand, ExecState, NmtCommand, Telemetry};

/// Documented bound: reported fingertip (FK of the joint estimate, micrometre wire
/// resolution, up to one telemetry period of latency) vs the plan, m.
const REPORTED_TIP_ERR_M: f64 = 1.5e-3;

#[test]
fn uploaded_plan_runs_from_the_start_tick_and_is_reported() {
    let q = |t: f64| -> [[f64; 3]; 3] {
        core::array::from_fn(|f| {
            let ph = f as f64 * 0.7;
            [
                0.2 * (2.0 * t + ph).sin(),
                0.5 + 0.3 * (1.8 * t + ph).sin(),
                0.8 + 0.4 * (2.2 * t + ph).cos(),
            ]
        })
    };
    let plan = plan_from_joint_path(1.0, 0.01, q);
    let bytes = plan.hand_trajectory().encode().unwrap();
    let mut rig = NodeRig::new(q(0.0), 0);
    rig.run_us(50_000);
    // A whole plan or an arm trajectory is refused at commit: not the hand's part.
    let arm = plan
        .split(protocol::trajectory::BoardPart::Arm {
            first_joint: 0,
            joint_count: 4,
        })
        .unwrap();
    for wrong in [plan.encode().unwrap(), arm] {
        let r = rig.try_upload(&wrong);
        assert!(
            matches!(
                r,
                Err(host_link::LinkError::Upload {
                    error: protocol::bulk::BulkError::Rejected(
                        protocol::messages::NackReason::WrongContent
                    ),
                    ..
                })
            ),
            "{r:?}"
        );
        assert_eq!(rig.node.plan(), None);
    }
    rig.upload(&bytes);
    assert_eq!(rig.node.plan(), Some(&bytes[..]));
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run_us(200_000);
    let start_tick = rig.tick + 20;
    rig.send(&Message::ExecCommand(ExecCommand::StartAtTick {
        tick: start_tick,
    }));
    let t0_us = start_tick as u64 * 10_000;
    rig.run_us(t0_us - rig.now_us() + 1_300_000);

    // Progress: Armed, then Running, then Done.
    let states: Vec<ExecState> = rig.exec_status().iter().map(|(_, s)| s.state).collect();
    let pos = |s| states.iter().position(|x| *x == s);
    assert!(
        pos(ExecState::Armed) < pos(ExecState::Running),
        "{states:?}"
    );
    assert!(pos(ExecState::Running) < pos(ExecState::Done), "{states:?}");
    assert!(rig.heartbeats().iter().all(|(_, h)| h.faults.is_empty()));

    // Achieved path: every Fingertip report during the run against the plan.
    let mut n = 0;
    let mut worst = 0.0f64;
    for (at_us, t) in rig.telemetry() {
        if let Telemetry::Fingertip {
            finger,
            tip_palm_um,
        } = t
            && at_us > t0_us + 20_000
            && at_us < t0_us + 1_000_000
        {
            let tip = tip_palm_um.map(|v| v as f64 * 1e-6);
            let t_plan = (at_us - t0_us) as f64 * 1e-6;
            // The report was sampled at most one telemetry period (20 ms) earlier.
            let e = (0..=20)
                .map(|k| {
                    dist(
                        tip,
                        plan_tip_at(&plan, finger as usize, t_plan - k as f64 * 1e-3),
                    )
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(e);
            n += 1;
        }
    }
    println!("{n} fingertip reports, worst {:.3} mm", worst * 1e3);
    assert!(n >= 3 * 40, "{n} reports");
    assert!(worst < REPORTED_TIP_ERR_M, "worst {:.3} mm", worst * 1e3);
    // The plant really followed (truth at the end = last plan point).
    for f in 0..3 {
        let e = dist(
            rig.node.app().io().tip_palm_m(f),
            plan_tip_at(&plan, f, 1.0),
        );
        assert!(e < 0.5e-3, "finger {f}: {e}");
    }
    // Tendon and timing telemetry arrived too.
    let tel = rig.telemetry();
    assert!(
        tel.iter()
            .any(|(_, t)| matches!(t, Telemetry::Tendons { .. }))
    );
    assert!(
        tel.iter()
            .any(|(_, t)| matches!(t, Telemetry::Timing { task: 5, .. }))
    );
}
