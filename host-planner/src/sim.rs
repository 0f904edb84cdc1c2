//! Simulated boards for the in-process bus: `node-shell` nodes with a passive
//! application that keeps parameters and accepts plans but drives nothing.
//!
//! They stand in for the real firmware until the control firmware (firmware-arc,
//! firmware-tendon) provides its own applications and plant simulations.

use std::collections::HashMap;

use node_shell::{Application, Node, NodeConfig};
use protocol::NodeId;
use protocol::messages::{
    ExecCommand, ExecState, ExecStatus, Faults, NodeKind, NodeState, ParamError, ParamId,
    ParamValue, Setpoint,
};
use virtual_can::{VirtualCan, VirtualFrame};

/// Parameters kept, plans accepted, nothing actuated.
#[derive(Debug, Default)]
pub struct PassiveApp {
    params: HashMap<ParamId, ParamValue>,
    /// Length of the last committed plan.
    pub committed_len: Option<usize>,
}

impl Application for PassiveApp {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        self.params.get(&id).copied().ok_or(ParamError::Unknown)
    }
    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        _: NodeState,
    ) -> Result<(), ParamError> {
        self.params.insert(id, value);
        Ok(())
    }
    fn enter_safe_state(&mut self, _: Faults) {}
    fn enable_drives(&mut self) -> Result<(), Faults> {
        Ok(())
    }
    fn on_setpoint(&mut self, _: &Setpoint) {}
    fn on_exec(&mut self, _: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        ExecStatus {
            state: if plan.is_some() {
                ExecState::Armed
            } else {
                ExecState::Idle
            },
            step: 0,
            tick: 0,
        }
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.committed_len = Some(plan.len());
    }
    fn faults(&self) -> Faults {
        Faults::NONE
    }
}

/// A simulated board: its node, its bus port and its plan storage.
pub struct SimBoard {
    /// The node (its plan slots are leaked boxes: boards live for the whole run).
    pub node: Node<'static, PassiveApp, VirtualFrame>,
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
            node: Node::new(config, PassiveApp::default(), slot_a, slot_b),
            port,
        }
    }

    /// Run the node once.
    pub fn poll(&mut self, now_us: u64) {
        self.node.poll(&mut self.port, now_us);
    }
}
