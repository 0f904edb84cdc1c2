//! [`SimBoard`]: a `node-shell` node running the shell alone ([`SimShell`]: boot,
//! heartbeat, NMT, parameters, plan upload and verification, with the content check
//! of the board's part of a plan, no control loops) on a port of the in-memory bus.

use node_shell::{Layer, Node, NodeConfig, ShellOnly};
use protocol::NodeId;
use protocol::messages::{NackReason, NodeKind};
use protocol::trajectory::BoardPart;
use topology::Board;
use virtual_can::{VirtualCan, VirtualFrame};

use crate::leaked_slots;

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
            Some(part) => topology::limits::check_part(payload, part).map_err(|e| e.nack()),
            None => protocol::trajectory::validate_any(payload)
                .map(|_| ())
                .map_err(protocol::trajectory::nack_reason),
        }
    }
}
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
        let mut config =
            NodeConfig::new(node_id, kind).with_upload_key(protocol::auth::DEV_PUBLIC_KEY);
        config.upload_window = upload_window;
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

    /// A board of any configuration (another upload key, or none: no upload accepted).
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
