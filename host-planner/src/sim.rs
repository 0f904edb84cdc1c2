//! Simulated boards for the in-process bus: `node-shell` nodes running the shell alone
//! ([`node_shell::ShellOnly`]): the boards' bus behaviour (boot, heartbeat, NMT,
//! parameters, plan upload and verification) without their control loops. They
//! require uploads signed with the development key
//! ([`protocol::auth::DEV_PUBLIC_KEY`]), as the QEMU images do by default.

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

    /// A board of any configuration (another upload key, or none: development mode).
    pub fn with_config(config: NodeConfig, plan_capacity: usize, port: VirtualCan) -> Self {
        let slot_a: &'static mut [u8] = Box::leak(vec![0u8; plan_capacity].into_boxed_slice());
        let slot_b: &'static mut [u8] = Box::leak(vec![0u8; plan_capacity].into_boxed_slice());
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
