//! [`SystemSim`]: the whole system in one process, with the firmware applications on
//! simulated plants (what `host-planner run` drives without `--iface`).

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use firmware_arc::plant::{PumaPlant, SharedArmPort};
use firmware_arc::{ArcApp, ArcConfig};
use firmware_tendon::{HandPlant, TendonApp};
use node_shell::{Node, NodeConfig};
use protocol::NodeId;
use protocol::plan::Plan;
use topology::{BOARDS, Role};
use virtual_can::{VirtualBus, VirtualCan, VirtualFrame};

use crate::leaked_slots;

/// A simulated board running its control application.
enum AppBoard {
    /// An ARC axis board on the shared simulated arm.
    Arc(Box<Node<'static, ArcApp<SharedArmPort<'static>>, VirtualFrame>>),
    /// The tendon hand controller on its simulated hand.
    Hand(Box<Node<'static, TendonApp<HandPlant, SimNanos>, VirtualFrame>>),
}

/// The tendon controller's clock in the simulation: the simulated time.
#[derive(Clone, Debug, Default)]
pub struct SimNanos(Rc<Cell<u64>>);

impl firmware_tendon::Clock for SimNanos {
    fn now_ns(&mut self) -> u64 {
        self.0.get() * 1000
    }
}

/// Why the simulated system could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The plan has no steps to start from.
    #[error("the plan has no steps")]
    EmptyPlan,
    /// The tendon controller rejected its configuration.
    #[error("tendon controller configuration rejected: {0}")]
    Tendon(firmware_tendon::FirmwareError),
}

/// One board of the simulated system: its node, its bus port, whether it has power.
struct PoweredBoard {
    node: NodeId,
    app: AppBoard,
    port: VirtualCan,
    powered: bool,
}

/// The whole system in one process, as the firmware images run it: the two ARC axis
/// boards (ArcApp, default control mode) sharing one simulated PUMA 560, and the
/// tendon hand controller (TendonApp) on its simulated hand, each behind its node
/// shell on its own port of `bus`. The arm and the fingers start at rest at the
/// plan's first step. [`SystemSim::kill`] cuts a board's power (fault injection).
pub struct SystemSim {
    boards: Vec<PoweredBoard>,
    time: SimNanos,
}

impl SystemSim {
    /// The system of [`BOARDS`] on `bus`, plan slots of `plan_capacity` bytes, at rest
    /// at `plan`'s first step; each ARC application drives the joints of its roster
    /// entry.
    pub fn new(bus: &VirtualBus, plan: &Plan, plan_capacity: usize) -> Result<Self, SimError> {
        let first = plan.steps.first().ok_or(SimError::EmptyPlan)?;
        let arm_q0_rad = first.arm_joints_rad.map(f64::from);
        let finger_q0_rad = first.finger_joints_rad.map(|f| f.map(f64::from));
        let arm: &'static RefCell<PumaPlant> =
            Box::leak(Box::new(RefCell::new(PumaPlant::new(arm_q0_rad))));
        let time = SimNanos::default();
        let mut boards = Vec::new();
        for b in &BOARDS {
            let config =
                NodeConfig::new(b.node, b.kind()).with_upload_key(protocol::auth::DEV_PUBLIC_KEY);
            let (slot_a, slot_b) = leaked_slots(plan_capacity);
            let app = match b.role {
                Role::Hand => {
                    let app = TendonApp::simulated(time.clone(), finger_q0_rad, 0)
                        .map_err(SimError::Tendon)?;
                    AppBoard::Hand(Box::new(Node::new(config, app, slot_a, slot_b)))
                }
                Role::Arm(joints) => {
                    let port = SharedArmPort { plant: arm, joints };
                    let mut arc = ArcConfig::new(joints);
                    arc.foreign_q_rad = arm_q0_rad;
                    let app = ArcApp::new(port, arc);
                    AppBoard::Arc(Box::new(Node::new(config, app, slot_a, slot_b)))
                }
            };
            boards.push(PoweredBoard {
                node: b.node,
                app,
                port: bus.attach(),
                powered: true,
            });
        }
        Ok(SystemSim { boards, time })
    }

    /// Run every powered board once at `now_us` (the plants follow).
    pub fn poll(&mut self, now_us: u64) {
        self.time.0.set(now_us);
        for b in self.boards.iter_mut().filter(|b| b.powered) {
            match &mut b.app {
                AppBoard::Arc(node) => node.poll(&mut b.port, now_us),
                AppBoard::Hand(node) => {
                    node.poll(&mut b.port, now_us);
                    node.app_mut().io_mut().advance_to_us(now_us);
                }
            }
        }
    }

    /// Cut the power of board `node`: it is never polled again (fault injection).
    pub fn kill(&mut self, node: NodeId) {
        for b in self.boards.iter_mut().filter(|b| b.node == node) {
            b.powered = false;
        }
    }

    /// Whether board `node` reports its drives in a safe state (not enabled), as its
    /// application sees it.
    pub fn drive_state(&self, node: NodeId) -> Option<protocol::messages::DriveState> {
        self.boards
            .iter()
            .find(|b| b.node == node)
            .map(|b| match &b.app {
                AppBoard::Arc(n) => n.drive(),
                AppBoard::Hand(n) => n.drive(),
            })
    }
}
