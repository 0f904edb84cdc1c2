//! Both ARC boards on one virtual CAN bus driving one simulated PUMA 560 (board 1:
//! joints 1-4, board 2: joints 5-6), in computed-torque mode with the two-board state
//! mixing; the host uploads each board its part of one plan (its joints' trajectory),
//! starts both at the same sync tick and checks all six joints from the telemetry.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use core::cell::RefCell;
use firmware_arc::app::{ArcApp, ArcConfig, ControlMode};
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use firmware_arc::plant::{PumaPlant, SharedArmPort};
use node_shell::{Node, NodeConfig};
use protocol::auth::DEV_PUBLIC_KEY;
use protocol::messages::{ExecCommand, NmtCommand, NodeKind, Sync, Telemetry};
use protocol::{Message, NodeId};
use virtual_can::VirtualFrame;

const N1: NodeId = match NodeId::new(21) {
    Some(n) => n,
    None => unreachable!(),
};
const N2: NodeId = match NodeId::new(22) {
    Some(n) => n,
    None => unreachable!(),
};
const AMP: [f64; 6] = [0.2, -0.15, 0.2, 0.3, 0.25, 0.4];
const T_MOVE: f64 = 0.6;
const T_TOTAL: f64 = 0.8;

fn q_of(j: usize, t: f64) -> f64 {
    let s = (t / T_MOVE).clamp(0.0, 1.0);
    PUMA_NOMINAL_Q_RAD[j] + AMP[j] * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
}

#[test]
fn two_boards_track_all_six_joints_with_split_computed_torque() {
    let arm = RefCell::new(PumaPlant::new(PUMA_NOMINAL_Q_RAD));
    let config = |board| {
        let mut c = ArcConfig::new(board);
        c.mode = ControlMode::ComputedTorque;
        c
    };
    let app1 = ArcApp::new(
        SharedArmPort {
            plant: &arm,
            joints: topology::ARC_1_JOINTS,
        },
        config(topology::ARC_1_JOINTS),
    );
    let app2 = ArcApp::new(
        SharedArmPort {
            plant: &arm,
            joints: topology::ARC_2_JOINTS,
        },
        config(topology::ARC_2_JOINTS),
    );
    let (mut a1, mut b1, mut a2, mut b2) = (
        vec![0u8; 16384],
        vec![0u8; 16384],
        vec![0u8; 16384],
        vec![0u8; 16384],
    );
    let mut n1: Node<'_, _, VirtualFrame> = Node::new(
        NodeConfig::new(N1, NodeKind::ArcAxes).with_upload_key(DEV_PUBLIC_KEY),
        app1,
        &mut a1,
        &mut b1,
    );
    let mut n2: Node<'_, _, VirtualFrame> = Node::new(
        NodeConfig::new(N2, NodeKind::ArcAxes).with_upload_key(DEV_PUBLIC_KEY),
        app2,
        &mut a2,
        &mut b2,
    );
    let mut rig = NodeRig::new();
    let mut port2 = rig.bus.attach();
    let plan = arm_path_plan(T_TOTAL, q_of);
    // Each board is uploaded its own joints' trajectory, sealed for it.
    let part = |node, joints: topology::ArmJoints| {
        test_fixtures::sealed(node, 1, &plan.split(joints.part()).unwrap())
    };
    let parts = [
        (N1, part(N1, topology::ARC_1_JOINTS)),
        (N2, part(N2, topology::ARC_2_JOINTS)),
    ];
    // Both nodes polled in one loop; the host's own loop below.
    let step = |rig: &mut NodeRig,
                n1: &mut Node<'_, ArcApp<SharedArmPort<'_>>, VirtualFrame>,
                n2: &mut Node<'_, ArcApp<SharedArmPort<'_>>, VirtualFrame>,
                port2: &mut virtual_can::VirtualCan,
                dt_us: u64| {
        let end = rig.clock.now_us + dt_us;
        while rig.clock.now_us < end {
            rig.clock.now_us += rig.clock.step_us;
            let now = rig.clock.now_us;
            if now >= rig.next_sync_us {
                rig.host
                    .send(NodeId::BROADCAST, &Message::Sync(Sync { tick: rig.tick }))
                    .unwrap();
                rig.sync_sent_us.push((rig.tick, now));
                rig.tick += 1;
                rig.next_sync_us = now + SYNC_US;
            }
            n1.poll(&mut rig.port, now);
            n2.poll(port2, now);
            rig.host.pump(now);
            while let Some(r) = rig.host.recv() {
                rig.received.push(r);
            }
        }
    };
    step(&mut rig, &mut n1, &mut n2, &mut port2, 10_000);
    // Upload to each node while polling both (a node not polled would overrun its
    // receive queue with the other's upload traffic).
    for (id, bytes) in &parts {
        let (p1, p2) = (&mut rig.port, &mut port2);
        let (m1, m2) = (&mut n1, &mut n2);
        let mut idle = |now| {
            m1.poll(p1, now);
            m2.poll(p2, now);
        };
        rig.host
            .upload(
                host_link::Upload {
                    node: *id,
                    target: protocol::messages::BulkTarget::Plan,
                    content: bytes,
                    chunk_len: 1024,
                },
                &mut rig.clock,
                &mut idle,
                |_| {},
            )
            .unwrap();
    }
    for cmd in [NmtCommand::EnterOperational, NmtCommand::EnableDrives] {
        rig.host
            .send(NodeId::BROADCAST, &Message::Nmt(cmd))
            .unwrap();
    }
    step(&mut rig, &mut n1, &mut n2, &mut port2, 1_200_000);
    assert!(
        n1.app().ready_for_motion() && n2.app().ready_for_motion(),
        "both homed"
    );
    let start_tick = rig.tick + 5;
    rig.host
        .send(
            NodeId::BROADCAST,
            &Message::ExecCommand(ExecCommand::StartAtTick { tick: start_tick }),
        )
        .unwrap();
    rig.received.clear();
    step(&mut rig, &mut n1, &mut n2, &mut port2, 1_000_000);
    assert!(n1.faults().is_empty() && n2.faults().is_empty());
    let t0 = rig
        .sync_sent_us
        .iter()
        .find(|(t, _)| *t == start_tick)
        .unwrap()
        .1;
    let mut err = [0.0f64; 6];
    let mut count = [0usize; 6];
    for r in &rig.received {
        if let Ok(Message::Telemetry(Telemetry::Axis {
            axis,
            position_urad,
            ..
        })) = r.message()
        {
            let j = axis as usize + if r.node == N2 { 4 } else { 0 };
            let t = (r.at_us as f64 - t0 as f64) * 1e-6;
            if t >= 0.0 {
                err[j] = err[j].max((position_urad as f64 * 1e-6 - plan_interp(&plan, j, t)).abs());
                count[j] += 1;
            }
        }
    }
    println!("max tracking error per joint from telemetry {err:?}, samples {count:?}");
    for j in 0..6 {
        assert!(count[j] > 80, "joint {j} telemetry");
        assert!(err[j] < 5e-4, "joint {j}: {}", err[j]);
        let q = arm.borrow().q_rad[j];
        assert!((q - q_of(j, T_TOTAL)).abs() < 5e-4, "joint {j} ends at {q}");
    }
}
