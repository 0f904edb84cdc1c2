//! Simulated boards for the in-process bus: `node-shell` nodes running the shell alone
//! ([`node_shell::ShellOnly`]): the boards' bus behaviour (boot, heartbeat, NMT,
//! parameters, plan upload and verification) without their control loops.

use node_shell::{Node, NodeConfig, ShellOnly};
use protocol::NodeId;
use protocol::messages::NodeKind;
use virtual_can::{VirtualCan, VirtualFrame};

/// A simulated board: its node, its bus port and its plan storage.
pub struct SimBoard {
    /// The node (its plan slots are leaked boxes: boards live for the whole run).
    pub node: Node<'static, ShellOnly, VirtualFrame>,
    /// Its port on the bus.
    pub port: VirtualCan,
}

impl SimBoard {
    /// A board with `plan_capacity` bytes per plan slot, attached to `port`.
    pub fn new(
        node_id: NodeId,
        kind: NodeKind,
        plan_capacity: usize,
        upload_window: u8,
        port: VirtualCan,
    ) -> Self {
        let slot_a: &'static mut [u8] = Box::leak(vec![0u8; plan_capacity].into_boxed_slice());
        let slot_b: &'static mut [u8] = Box::leak(vec![0u8; plan_capacity].into_boxed_slice());
        let mut config = NodeConfig::new(node_id, kind);
        config.upload_window = upload_window;
        SimBoard {
            node: Node::new(config, ShellOnly::default(), slot_a, slot_b),
            port,
        }
    }

    /// Run the node once.
    pub fn poll(&mut self, now_us: u64) {
        self.node.poll(&mut self.port, now_us);
    }
}
