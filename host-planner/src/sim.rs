//! Simulated boards for the in-process bus: [`SimBoard`], a `node-shell` node running
//! the shell alone ([`SimShell`]: boot, heartbeat, NMT, parameters, plan upload and
//! verification, with the content check of the board's part of a plan, no control
//! loops), and [`SystemSim`], the whole system with the firmware applications on
//! simulated plants (what `host-planner run` drives without `--iface`). Both require uploads signed with the development key
//! ([`protocol::auth::DEV_PUBLIC_KEY`]), as the QEMU images do by default.

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use firmware_arc::plant::{PumaPlant, SharedArmPort};
use firmware_arc::{ArcApp, ArcConfig};
use firmware_tendon::{HandPlant, TendonApp};
use node_shell::{Layer, Node, NodeConfig, ShellOnly};
use protocol::NodeId;
use protocol::messages::{NackReason, NodeKind};
use protocol::plan::Plan;

use protocol::trajectory::BoardPart;
use topology::{BOARDS, Board, Role};

/// The node shell alone ([`ShellOnly`]); with `part` set it accepts at commit only
/// that part of a plan, as the board's firmware does, else any valid content.
#[derive(Debug, Default)]
pub struct SimShell {
    /// The shell-only application.
    pub shell: ShellOnly,
    /// The part of a plan the board executes.
    pub part: Option<BoardPart>,
}

impl Layer for SimShell {
    type Inner = ShellOnly;
    fn inner(&self) -> &ShellOnly {
        &self.shell
    }
    fn inner_mut(&mut self) -> &mut ShellOnly {
        &mut self.shell
    }
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        match self.part {
            Some(part) => protocol::trajectory::check_part(payload, part),
            None => protocol::trajectory::validate_any(payload).map(|_| ()),
        }
        .map_err(protocol::trajectory::nack_reason)
    }
}
use virtual_can::{VirtualBus, VirtualCan, VirtualFrame};

/// A simulated board: its node, its bus port and its plan storage.
pub struct SimBoard {
    /// The node (its plan slots are leaked boxes: boards live for the whole run).
    pub node: Node<'static, SimShell, VirtualFrame>,
    /// Its port on the bus.
    pub port: VirtualCan,
}

impl SimBoard {
    /// A board with `plan_capacity` bytes per plan slot, attached to `port`, that
    /// accepts plans signed with the development key.
    pub fn new(
        node_id: NodeId,
        kind: NodeKind,
        plan_capacity: usize,
        upload_window: u8,
        port: VirtualCan,
    ) -> Self {
        let mut config = NodeConfig::new(node_id, kind);
        config.upload_window = upload_window;
        config.upload_key = Some(protocol::auth::DEV_PUBLIC_KEY);
        Self::with_config(config, plan_capacity, port)
    }

    /// Roster board `board`: like [`SimBoard::new`], and it accepts only its part of
    /// a plan.
    pub fn for_board(
        board: &Board,
        plan_capacity: usize,
        upload_window: u8,
        port: VirtualCan,
    ) -> Self {
        let mut b = Self::new(board.node, board.kind(), plan_capacity, upload_window, port);
        b.node.app_mut().part = Some(board.part());
        b
    }

    /// A board of any configuration (another upload key, or none: development mode).
    pub fn with_config(config: NodeConfig, plan_capacity: usize, port: VirtualCan) -> Self {
        let (slot_a, slot_b) = leaked_slots(plan_capacity);
        SimBoard {
            node: Node::new(config, SimShell::default(), slot_a, slot_b),
            port,
        }
    }

    /// Run the node once.
    pub fn poll(&mut self, now_us: u64) {
        self.node.poll(&mut self.port, now_us);
    }
}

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

/// The whole system in one process, as the firmware images run it: the two ARC axis
/// boards (ArcApp, default control mode) sharing one simulated PUMA 560, and the
/// tendon hand controller (TendonApp) on its simulated hand, each behind its node
/// shell on its own port of `bus`. The arm and the fingers start at rest at the
/// plan's first step. [`SystemSim::kill`] cuts a board's power (fault injection).
pub struct SystemSim {
    boards: Vec<(NodeId, AppBoard, VirtualCan, bool)>,
    time: SimNanos,
}

impl SystemSim {
    /// The system of [`BOARDS`] on `bus`, plan slots of `plan_capacity` bytes, at rest
    /// at `plan`'s first step; each ARC application drives the joints of its roster
    /// part.
    pub fn new(bus: &VirtualBus, plan: &Plan, plan_capacity: usize) -> Result<Self, SimError> {
        let first = plan.steps.first().ok_or(SimError::EmptyPlan)?;
        let arm_q0_rad = first.arm_joints_rad.map(f64::from);
        let finger_q0_rad = first.finger_joints_rad.map(|f| f.map(f64::from));
        let arm: &'static RefCell<PumaPlant> =
            Box::leak(Box::new(RefCell::new(PumaPlant::new(arm_q0_rad))));
        let time = SimNanos::default();
        let mut boards = Vec::new();
        for b in &BOARDS {
            let node_id = b.node;
            let mut config = NodeConfig::new(node_id, b.kind());
            config.upload_key = Some(protocol::auth::DEV_PUBLIC_KEY);
            let (slot_a, slot_b) = leaked_slots(plan_capacity);
            let board = match b.role {
                Role::Hand => {
                    let app = TendonApp::simulated(time.clone(), finger_q0_rad, 0)
                        .map_err(SimError::Tendon)?;
                    AppBoard::Hand(Box::new(Node::new(config, app, slot_a, slot_b)))
                }
                Role::Arm(joints) => {
                    let port = SharedArmPort { plant: arm, joints };
                    let mut arc = ArcConfig::new(joints);
                    arc.foreign_q_rad = arm_q0_rad;
                    AppBoard::Arc(Box::new(Node::new(
                        config,
                        ArcApp::new(port, arc),
                        slot_a,
                        slot_b,
                    )))
                }
            };
            boards.push((node_id, board, bus.attach(), true));
        }
        Ok(SystemSim { boards, time })
    }

    /// Run every powered board once at `now_us` (the plants follow).
    pub fn poll(&mut self, now_us: u64) {
        self.time.0.set(now_us);
        for (_, board, port, powered) in &mut self.boards {
            if !*powered {
                continue;
            }
            match board {
                AppBoard::Arc(node) => node.poll(port, now_us),
                AppBoard::Hand(node) => {
                    node.poll(port, now_us);
                    node.app_mut().io_mut().advance_to_us(now_us);
                }
            }
        }
    }

    /// Cut the power of board `node`: it is never polled again (fault injection).
    pub fn kill(&mut self, node: NodeId) {
        for (id, _, _, powered) in &mut self.boards {
            if *id == node {
                *powered = false;
            }
        }
    }

    /// Whether board `node` reports its drives in a safe state (not enabled), as its
    /// application sees it.
    pub fn drive_state(&self, node: NodeId) -> Option<protocol::messages::DriveState> {
        self.boards
            .iter()
            .find(|b| b.0 == node)
            .map(|b| match &b.1 {
                AppBoard::Arc(n) => n.drive(),
                AppBoard::Hand(n) => n.drive(),
            })
    }
}

fn leaked_slots(capacity: usize) -> (&'static mut [u8], &'static mut [u8]) {
    (
        Box::leak(vec![0u8; capacity].into_boxed_slice()),
        Box::leak(vec![0u8; capacity].into_boxed_slice()),
    )
}
