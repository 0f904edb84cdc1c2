//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::cell::Cell;
use std::rc::Rc;

use firmware_tendon::app::{AppConfig, TendonApp};
use firmware_tendon::hw::Clock;
use firmware_tendon::hw::MOTORS;
use firmware_tendon::plant::{HandPlant, PlantParams};
use node_shell::{AppContext, Application, Outbox, SyncPoint};
use protocol::messages::{DriveState, NodeState};
use protocol::messages::{ExecCommand, ExecState};
use protocol::plan::Plan;
use robot_model::{Hand, HandParams};

/// Simulated time shared by the test loop and the application's clock; every
/// reading charges `charge_ns`.
#[derive(Clone, Debug, Default)]
pub struct SimTime {
    pub ns: Rc<Cell<u64>>,
    pub charge_ns: u64,
}

impl SimTime {
    pub fn now_us(&self) -> u64 {
        self.ns.get() / 1000
    }
    pub fn set_us(&self, us: u64) {
        self.ns.set(self.ns.get().max(us * 1000));
    }
}

impl Clock for SimTime {
    fn now_ns(&mut self) -> u64 {
        self.ns.set(self.ns.get() + self.charge_ns);
        self.ns.get()
    }
}

pub type SimApp = TendonApp<HandPlant, SimTime>;

pub const Q0: [[f64; 3]; 3] = [[0.0, 0.5, 0.6]; 3];

pub fn app_at(q0: [[f64; 3]; 3], time: SimTime) -> SimApp {
    let plant = HandPlant::new(PlantParams::default(), q0).unwrap();
    TendonApp::new(plant, time, AppConfig::default()).unwrap()
}

/// Drives an application without a node: fake shell context.
pub struct Harness {
    pub app: SimApp,
    pub time: SimTime,
    pub outbox: Outbox,
    pub drive: DriveState,
    pub sync: Option<SyncPoint>,
    pub plan: Option<Vec<u8>>,
}

impl Harness {
    pub fn new(q0: [[f64; 3]; 3]) -> Self {
        let time = SimTime::default();
        Harness {
            app: app_at(q0, time.clone()),
            time,
            outbox: Outbox::default(),
            drive: DriveState::Disabled,
            sync: Some(SyncPoint { tick: 0, at_us: 0 }),
            plan: None,
        }
    }

    pub fn enable(&mut self) {
        self.app.enable_drives().unwrap();
        self.drive = DriveState::Enabled;
    }

    /// One main-loop iteration at the next 1 ms frame: poll, then the plant follows.
    pub fn step_ms(&mut self) {
        let now = self.time.now_us();
        let frame = (now / 1000 + 1) * 1000;
        self.time.set_us(frame);
        let now = self.time.now_us();
        self.outbox = Outbox::default();
        let mut ctx = AppContext {
            plan: self.plan.as_deref(),
            sync: self.sync,
            state: NodeState::Operational,
            drive: self.drive,
            outbox: &mut self.outbox,
        };
        self.app.poll(now, &mut ctx);
        let t = self.time.now_us();
        self.app.io_mut().advance_to_us(t);
    }

    pub fn run_ms(&mut self, ms: u32) {
        for _ in 0..ms {
            self.step_ms();
        }
    }
}

pub fn hand() -> Hand {
    Hand::new(HandParams::default()).unwrap()
}

/// A plan whose fingertips are the FK of `q_of_t` sampled every `dt_s` up to `dur_s`.
#[allow(unused_imports)]
pub use test_fixtures::finger_plan as plan_from_joint_path;

/// Linear interpolation of the plan's fingertip of finger `f` at time `t_s`.
pub fn plan_tip_at(plan: &Plan, f: usize, t_s: f64) -> [f64; 3] {
    let s = &plan.steps;
    let last = s.last().unwrap();
    if t_s >= last.t_s as f64 {
        return last.fingertip_palm_m[f].map(|v| v as f64);
    }
    let i = s.iter().rposition(|st| st.t_s as f64 <= t_s).unwrap_or(0);
    let (a, b) = (&s[i], &s[(i + 1).min(s.len() - 1)]);
    let u = ((t_s - a.t_s as f64) / ((b.t_s - a.t_s) as f64).max(1e-9)).clamp(0.0, 1.0);
    core::array::from_fn(|k| {
        let pa = a.fingertip_palm_m[f][k] as f64;
        pa + u * (b.fingertip_palm_m[f][k] as f64 - pa)
    })
}

pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

pub struct Outcome {
    pub max_err_m: f64,
    pub max_err_at: (u64, usize),
    pub rms_err_m: f64,
    pub t_min_seen: f64,
    pub t_max_seen: f64,
    pub done: bool,
    pub faults: protocol::messages::Faults,
    /// Largest |estimated - true| tension while running, N.
    pub est_err_n: f64,
}

/// Tracking errors are measured from this long after the plan start: the reference
/// follower accelerates (60 rad/s^2) from rest to the plan's initial velocity (up to
/// 2 rad/s on the random paths), a lag of up to v^2 / 2a = 33 mrad for ~70 ms.
pub const START_TRANSIENT_US: u64 = 100_000;

pub fn run_plan(q_start: [[f64; 3]; 3], plan: &protocol::plan::Plan, start_tick: u32) -> Outcome {
    let mut h = Harness::new(q_start);
    h.plan = Some(plan.hand_trajectory().encode().unwrap());
    h.app.on_plan_committed(h.plan.as_deref().unwrap());
    h.enable();
    let status = h.app.on_exec(
        &ExecCommand::StartAtTick { tick: start_tick },
        h.plan.as_deref(),
    );
    assert_eq!(status.state, ExecState::Armed);
    let start_us = start_tick as u64 * 10_000;
    let dur_us = (plan.header.duration_s as f64 * 1e6) as u64;
    let (mut max_err, mut sq, mut n) = (0.0f64, 0.0, 0u32);
    let mut max_at = (0, 0);
    let mut est_err = 0.0f64;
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
        if now > start_us + START_TRANSIENT_US && now <= start_us + dur_us {
            for f in 0..3 {
                let est = h.app.controller().finger(f).tension_est_n;
                let tru = plant.tension_n(f);
                for k in 0..4 {
                    est_err = est_err.max((est[k] - tru[k]).abs());
                }
            }
            let t_plan = (now - start_us) as f64 * 1e-6;
            for f in 0..3 {
                let e = dist(plant.tip_palm_m(f), plan_tip_at(plan, f, t_plan));
                if e > max_err {
                    max_err = e;
                    max_at = (now, f);
                }
                sq += e * e;
                n += 1;
            }
        }
    }
    Outcome {
        max_err_m: max_err,
        max_err_at: max_at,
        est_err_n: est_err,
        faults: h.app.faults(),
        rms_err_m: (sq / n.max(1) as f64).sqrt(),
        t_min_seen: t_lo,
        t_max_seen: t_hi,
        done: h.app.player().state() == ExecState::Done,
    }
}

// ---------------------------------------------------------------------------------
// Node-level rig: the application inside a node_shell::Node on the virtual bus,
// driven by host_link::HostLink.

use host_link::{HostLink, Received};
use node_shell::{Node, NodeConfig};
use protocol::messages::{NodeKind, Sync, Telemetry};
use protocol::{Message, MessageClass, NodeId};
use virtual_can::{FaultConfig, VirtualBus, VirtualCan, VirtualFrame};

pub const HAND_NODE: NodeId = match NodeId::new(9) {
    Some(n) => n,
    None => unreachable!(),
};

/// host_link clock on the shared simulated time (advances `step_us` per reading).
pub struct HostClock {
    pub time: SimTime,
    pub step_us: u64,
}

impl host_link::Clock for HostClock {
    fn now_us(&mut self) -> u64 {
        let t = self.time.now_us() + self.step_us;
        self.time.set_us(t);
        t
    }
}

pub struct NodeRig {
    pub _bus: VirtualBus,
    pub host: HostLink<VirtualCan>,
    pub port: VirtualCan,
    pub node: Node<'static, SimApp, VirtualFrame>,
    pub clock: HostClock,
    pub tick: u32,
    pub next_sync_us: u64,
    pub sync_on: bool,
    pub received: Vec<Received>,
}

impl NodeRig {
    pub fn new(q0: [[f64; 3]; 3], charge_ns: u64) -> Self {
        let bus = VirtualBus::new(FaultConfig::NONE);
        let host = HostLink::new(bus.attach());
        let port = bus.attach();
        let time = SimTime {
            ns: Default::default(),
            charge_ns,
        };
        let a: &'static mut [u8] = Box::leak(vec![0u8; 65536].into_boxed_slice());
        let b: &'static mut [u8] = Box::leak(vec![0u8; 65536].into_boxed_slice());
        let node = Node::new(
            NodeConfig::new(HAND_NODE, NodeKind::TendonHand)
                .with_upload_key(protocol::auth::DEV_PUBLIC_KEY),
            app_at(q0, time.clone()),
            a,
            b,
        );
        NodeRig {
            _bus: bus,
            host,
            port,
            node,
            clock: HostClock { time, step_us: 100 },
            tick: 0,
            next_sync_us: 0,
            sync_on: true,
            received: Vec::new(),
        }
    }

    pub fn now_us(&self) -> u64 {
        self.clock.time.now_us()
    }

    /// One node poll at `now` followed by the plant.
    fn idle(node: &mut Node<'static, SimApp, VirtualFrame>, port: &mut VirtualCan, now: u64) {
        node.poll(port, now);
        let t = node.app().clock().now_us();
        node.app_mut().io_mut().advance_to_us(t.max(now));
    }

    /// Run `us` of simulated time: host sends Sync every 10 ms (when on), node and
    /// plant run every 100 us, everything received is kept in `received`.
    pub fn run_us(&mut self, us: u64) {
        use host_link::Clock as _;
        let end = self.now_us() + us;
        while self.now_us() < end {
            let now = self.clock.now_us();
            if self.sync_on && now >= self.next_sync_us {
                self.host
                    .send(HAND_NODE, &Message::Sync(Sync { tick: self.tick }))
                    .unwrap();
                self.tick += 1;
                self.next_sync_us += 10_000;
            }
            Self::idle(&mut self.node, &mut self.port, now);
            self.host.pump(now);
            while let Some(r) = self.host.recv() {
                self.received.push(r);
            }
        }
    }

    pub fn send(&mut self, m: &Message<'_>) {
        self.host.send(HAND_NODE, m).unwrap();
    }

    /// Upload `bytes` as the plan, sealed with the development key and the board's
    /// next counter.
    pub fn upload(&mut self, bytes: &[u8]) {
        self.try_upload(bytes).unwrap();
    }

    /// Upload `bytes` as the plan (sealed as [`NodeRig::upload`]); the node's refusal
    /// as the error.
    pub fn try_upload(&mut self, bytes: &[u8]) -> Result<(), host_link::LinkError> {
        let sealed = test_fixtures::sealed(HAND_NODE, self.node.upload_counter() + 1, bytes);
        let bytes = &sealed[..];
        let (node, port) = (&mut self.node, &mut self.port);
        let mut idle = |now| Self::idle(node, port, now);
        let r = self
            .host
            .upload(
                host_link::Upload {
                    node: HAND_NODE,
                    target: protocol::messages::BulkTarget::Plan,
                    content: bytes,
                    chunk_len: 1024,
                },
                &mut self.clock,
                &mut idle,
                |_| {},
            )
            .map(|_| ());
        while let Some(r) = self.host.recv() {
            self.received.push(r);
        }
        r
    }

    pub fn telemetry(&self) -> Vec<(u64, Telemetry)> {
        self.received
            .iter()
            .filter(|r| r.class == MessageClass::Telemetry)
            .filter_map(|r| match r.message() {
                Ok(Message::Telemetry(t)) => Some((r.at_us, t)),
                _ => None,
            })
            .collect()
    }

    pub fn heartbeats(&self) -> Vec<(u64, protocol::messages::Heartbeat)> {
        self.received
            .iter()
            .filter_map(|r| match r.message() {
                Ok(Message::Heartbeat(h)) => Some((r.at_us, h)),
                _ => None,
            })
            .collect()
    }

    pub fn exec_status(&self) -> Vec<(u64, protocol::messages::ExecStatus)> {
        self.received
            .iter()
            .filter_map(|r| match r.message() {
                Ok(Message::ExecStatus(s)) => Some((r.at_us, s)),
                _ => None,
            })
            .collect()
    }
}
