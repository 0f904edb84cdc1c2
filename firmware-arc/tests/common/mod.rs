//! Shared helpers of the integration tests.
#![allow(dead_code)]

use firmware_arc::axis::{AntiWindup, Axis, AxisInput, AxisLimits, CascadeGains};
use firmware_arc::hw::{CurrentOutput, EncoderInput, IndexSensor};
use firmware_arc::plant::{AxisBoardSim, AxisPlant, AxisPlantParams};
use robot_model::Puma560;

/// Axis loop period, microseconds (10 kHz).
pub const LOOP_US: u64 = 100;

/// The six axes of the whole PUMA on `plant` (its model's drives), enabled and homed
/// at `q0` moving at `qd0` (observers started there), with a following-error limit of
/// 1 rad: the laws compared on them may track badly by design.
pub fn six_axes(plant: &firmware_arc::plant::PumaPlant, q0: [f64; 6], qd0: [f64; 6]) -> [Axis; 6] {
    let drives = firmware_arc::drive::puma560_drives(&Puma560::standard());
    let limits = AxisLimits {
        following_error_max_rad: 1.0,
        ..AxisLimits::default()
    };
    core::array::from_fn(|j| {
        let mut a = Axis::new(
            drives[j],
            CascadeGains::default_for(&drives[j]),
            limits,
            LOOP_US as f64 * 1e-6,
        );
        a.sense(&AxisInput {
            counts: plant.counts(j),
            index: false,
            potentiometer_rad: 0.0,
            home_switch: false,
        });
        a.shutdown().unwrap();
        a.set_absolute(q0[j]);
        a.observer.reset(q0[j], qd0[j]);
        a.enable().unwrap();
        a
    })
}

/// One 10 kHz sample of the six axes on `plant`: latch the encoders at `now_us`
/// (integrating the plant up to then) and feed every axis its count.
pub fn sense_six(plant: &mut firmware_arc::plant::PumaPlant, axes: &mut [Axis; 6], now_us: u64) {
    plant.latch(now_us);
    for (j, a) in axes.iter_mut().enumerate() {
        a.sense(&AxisInput {
            counts: plant.counts(j),
            index: false,
            potentiometer_rad: 0.0,
            home_switch: false,
        });
    }
}

/// One PUMA joint on the single-axis plant plus its axis controller, homed at `q0`.
pub struct AxisRig {
    pub sim: AxisBoardSim,
    pub axis: Axis,
    pub now_us: u64,
}

impl AxisRig {
    pub fn new(joint: usize, q0: f64, anti_windup: AntiWindup) -> Self {
        let arm = Puma560::standard();
        let params = AxisPlantParams::puma560(&arm, joint);
        let plant = AxisPlant::new(params, q0);
        let sim = AxisBoardSim::new([plant; 4], 20);
        let mut gains = CascadeGains::default_for(&params.drive);
        gains.anti_windup = anti_windup;
        let axis = Axis::new(
            params.drive,
            gains,
            AxisLimits::default(),
            LOOP_US as f64 * 1e-6,
        );
        let mut rig = AxisRig {
            sim,
            axis,
            now_us: 0,
        };
        rig.tick();
        rig.axis.shutdown().unwrap();
        rig.axis.set_absolute(q0);
        rig.axis.enable().unwrap();
        rig
    }

    /// A rig whose axis is fresh (not homed, disabled) on the plant at `q0`, its
    /// first sample sensed.
    #[allow(dead_code)]
    pub fn unhomed(joint: usize, q0: f64) -> Self {
        let mut rig = AxisRig::new(joint, q0, AntiWindup::BackCalculation);
        let d = rig.axis.drive;
        rig.axis = Axis::new(
            d,
            CascadeGains::default_for(&d),
            AxisLimits::default(),
            LOOP_US as f64 * 1e-6,
        );
        let input = rig.input();
        rig.axis.sense(&input);
        rig
    }

    pub fn input(&mut self) -> AxisInput {
        AxisInput {
            counts: self.sim.counts(0),
            index: self.sim.index_pulse(0),
            potentiometer_rad: self.sim.potentiometer_rad(0),
            home_switch: self.sim.home_switch(0),
        }
    }

    /// One loop period: latch, sense, control, output.
    pub fn tick(&mut self) {
        self.now_us += LOOP_US;
        self.sim.latch(self.now_us);
        let input = self.input();
        self.axis.sense(&input);
        let i = self.axis.control();
        self.sim.set_current_a(0, i);
    }

    pub fn q(&self) -> f64 {
        self.sim.axes[0].q_rad
    }
}

/// Overshoot (fraction of the step), 2 % settling time (s) and final error (rad) of
/// a step response `y` sampled every `dt`, from `y0` to `y1`.
pub fn step_figures(y: &[f64], dt: f64, y0: f64, y1: f64) -> (f64, f64, f64) {
    let h = y1 - y0;
    let peak = y.iter().map(|v| (v - y0) / h).fold(f64::MIN, f64::max);
    let overshoot = (peak - 1.0).max(0.0);
    let band = 0.02 * h.abs();
    let last_out = y
        .iter()
        .rposition(|v| (v - y1).abs() > band)
        .map_or(0, |i| i + 1);
    let settling = last_out as f64 * dt;
    let final_err = (y[y.len() - 1] - y1).abs();
    (overshoot, settling, final_err)
}

pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

// ---------------------------------------------------------------------------------
// Node-level rig: the ARC application in a node-shell Node on the virtual bus.

use firmware_arc::app::{ArcApp, ArcConfig};
use firmware_arc::plant::SimBoard;
use host_link::{HostLink, Received, SimClock};
use node_shell::{Node, NodeConfig};
use protocol::messages::{NodeKind, Sync};
use protocol::plan::Plan;
use protocol::{Message, NodeId};
use virtual_can::{FaultConfig, VirtualBus, VirtualCan, VirtualFrame};

pub const NODE: NodeId = match NodeId::new(11) {
    Some(n) => n,
    None => unreachable!(),
};
/// Host sync period, microseconds.
pub const SYNC_US: u64 = 10_000;

pub struct NodeRig {
    pub bus: VirtualBus,
    pub host: HostLink<VirtualCan>,
    pub port: VirtualCan,
    pub clock: SimClock,
    pub tick: u32,
    pub next_sync_us: u64,
    pub syncing: bool,
    /// Time each sync tick was sent.
    pub sync_sent_us: Vec<(u32, u64)>,
    pub received: Vec<Received>,
}

pub type ArcNode<'s> = Node<'s, ArcApp<SimBoard>, VirtualFrame>;

pub fn arc_node<'s>(q0: [f64; 6], slot_a: &'s mut [u8], slot_b: &'s mut [u8]) -> ArcNode<'s> {
    arc_node_with(q0, ArcConfig::new(topology::ARC_1_JOINTS), slot_a, slot_b)
}

pub fn arc_node_with<'s>(
    q0: [f64; 6],
    config: ArcConfig,
    slot_a: &'s mut [u8],
    slot_b: &'s mut [u8],
) -> ArcNode<'s> {
    let hw = SimBoard::new(topology::ARC_1_JOINTS, q0);
    let app = ArcApp::new(hw, config);
    Node::new(
        NodeConfig::new(NODE, NodeKind::ArcAxes).with_upload_key(protocol::auth::DEV_PUBLIC_KEY),
        app,
        slot_a,
        slot_b,
    )
}

impl NodeRig {
    pub fn new() -> Self {
        let bus = VirtualBus::new(FaultConfig::NONE);
        let host = HostLink::new(bus.attach());
        let port = bus.attach();
        NodeRig {
            bus,
            host,
            port,
            clock: SimClock {
                now_us: 0,
                step_us: 50,
            },
            tick: 0,
            next_sync_us: 0,
            syncing: true,
            sync_sent_us: Vec::new(),
            received: Vec::new(),
        }
    }

    /// Run the host loop (syncs when `syncing`) and the node for `dt_us`.
    pub fn run(&mut self, node: &mut ArcNode<'_>, dt_us: u64) {
        let end = self.clock.now_us + dt_us;
        while self.clock.now_us < end {
            self.clock.now_us += self.clock.step_us;
            let now = self.clock.now_us;
            if self.syncing && now >= self.next_sync_us {
                self.host
                    .send(NodeId::BROADCAST, &Message::Sync(Sync { tick: self.tick }))
                    .unwrap();
                self.sync_sent_us.push((self.tick, now));
                self.tick += 1;
                self.next_sync_us = now + SYNC_US;
            }
            node.poll(&mut self.port, now);
            self.host.pump(now);
            while let Some(r) = self.host.recv() {
                self.received.push(r);
            }
        }
    }

    pub fn send(&mut self, message: &Message<'_>) {
        self.host.send(NODE, message).unwrap();
    }

    /// Upload a plan (host_link's flow-controlled upload, sealed with the
    /// development key and the board's next counter).
    pub fn upload(&mut self, node: &mut ArcNode<'_>, bytes: &[u8]) {
        self.try_upload(node, bytes).unwrap();
    }

    /// Upload a plan (sealed as [`NodeRig::upload`]); the board's refusal as an error.
    pub fn try_upload(
        &mut self,
        node: &mut ArcNode<'_>,
        bytes: &[u8],
    ) -> Result<(), host_link::LinkError> {
        let sealed = test_fixtures::sealed(NODE, node.upload_counter() + 1, bytes);
        let bytes = &sealed[..];
        let port = &mut self.port;
        let mut idle = |now| node.poll(port, now);
        self.host
            .upload(
                host_link::Upload {
                    node: NODE,
                    target: protocol::messages::BulkTarget::Plan,
                    content: bytes,
                    chunk_len: 1024,
                },
                &mut self.clock,
                &mut idle,
                |_| {},
            )
            .map(|_| ())
    }
}

/// A plan for board 1's joints: from `q0`, joint c moves by `amp[c] (1 - cos(pi t/T))/2`
/// over `T`, steps every 10 ms, then holds; wrist joints 4, 5 stay at `q0`
/// ([`arm_plan`]), and the continuous motion it samples ([`arm_plan_q`]).
#[allow(unused_imports)]
pub use test_fixtures::{arm_path_plan, arm_plan, arm_plan_q};

/// Piecewise-linear interpolation of the plan's arm joint `j` at time `t`.
pub fn plan_interp(plan: &Plan, j: usize, t: f64) -> f64 {
    let s = &plan.steps;
    if t <= s[0].t_s as f64 {
        return s[0].arm_joints_rad[j] as f64;
    }
    for w in s.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if t <= b.t_s as f64 {
            let u = (t - a.t_s as f64) / (b.t_s as f64 - a.t_s as f64);
            return a.arm_joints_rad[j] as f64
                + u * (b.arm_joints_rad[j] as f64 - a.arm_joints_rad[j] as f64);
        }
    }
    s[s.len() - 1].arm_joints_rad[j] as f64
}

/// What board 1 (joints 1-4) is uploaded of `plan`: its arm trajectory.
pub fn board1_part(plan: &Plan) -> Vec<u8> {
    plan.split(topology::ARC_1_JOINTS.part()).unwrap()
}

/// A node homed by potentiometer (fast), operational with drives enabled at
/// `PUMA_NOMINAL_Q_RAD`, with `plan` (board 1's part) committed first when given.
pub fn enabled_node<'s>(
    rig: &mut NodeRig,
    a: &'s mut [u8],
    b: &'s mut [u8],
    plan: Option<&[u8]>,
) -> ArcNode<'s> {
    use protocol::messages::{DriveState, NmtCommand};
    let mut config = ArcConfig::new(topology::ARC_1_JOINTS);
    config.homing = firmware_arc::axis::HomingMethod::Potentiometer;
    let q0 = firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
    let mut node = arc_node_with(q0, config, a, b);
    rig.run(&mut node, 10_000);
    if let Some(plan) = plan {
        rig.upload(&mut node, plan);
    }
    rig.send(&Message::Nmt(NmtCommand::EnterOperational));
    rig.send(&Message::Nmt(NmtCommand::EnableDrives));
    rig.run(&mut node, 50_000);
    assert!(node.app().ready_for_motion());
    assert_eq!(node.drive(), DriveState::Enabled);
    node
}

/// Polls `app` at `now_us` on its own, as its node would with the drives in
/// `drive` (PreOperational when disabled, else Operational), no plan and no sync.
#[allow(dead_code)]
pub fn poll_alone(app: &mut ArcApp<SimBoard>, now_us: u64, drive: protocol::messages::DriveState) {
    use node_shell::{AppContext, Application, Outbox};
    use protocol::messages::{DriveState, NodeState};
    let mut outbox = Outbox::default();
    let state = if drive == DriveState::Disabled {
        NodeState::PreOperational
    } else {
        NodeState::Operational
    };
    let mut ctx = AppContext {
        plan: None,
        sync: None,
        state,
        drive,
        outbox: &mut outbox,
    };
    app.poll(now_us, &mut ctx);
}
