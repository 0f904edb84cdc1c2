//! Host link against real `node-shell` nodes on the in-memory bus.

use host_link::{HostLink, SimClock, Upload};
use node_shell::{Application, Node, NodeConfig};
use protocol::messages::{
    BulkTarget, DriveState, ExecCommand, ExecState, ExecStatus, Faults, NmtCommand, NodeKind,
    NodeState, ParamError, ParamId, ParamRequest, ParamValue, Setpoint,
};
use protocol::plan::Plan;
use protocol::{Message, MessageClass, NodeId};
use virtual_can::{FaultConfig, VirtualBus, VirtualCan, VirtualFrame};

#[derive(Default)]
struct TestApp {
    gain: f32,
    safe_calls: u32,
    committed: usize,
}

impl Application for TestApp {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        match id {
            ParamId::PositionGain(0) => Ok(ParamValue::F32(self.gain)),
            _ => Err(ParamError::Unknown),
        }
    }
    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        _: NodeState,
    ) -> Result<(), ParamError> {
        match (id, value) {
            (ParamId::PositionGain(0), ParamValue::F32(v)) if v >= 0.0 => {
                self.gain = v;
                Ok(())
            }
            (ParamId::PositionGain(0), _) => Err(ParamError::OutOfRange),
            _ => Err(ParamError::Unknown),
        }
    }
    fn enter_safe_state(&mut self, _: Faults) {
        self.safe_calls += 1;
    }
    fn enable_drives(&mut self) -> Result<(), Faults> {
        Ok(())
    }
    fn on_setpoint(&mut self, _: &Setpoint) {}
    fn on_exec(&mut self, _: &ExecCommand, _: Option<&[u8]>) -> ExecStatus {
        ExecStatus {
            state: ExecState::Armed,
            step: 0,
            tick: 0,
        }
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.committed = plan.len();
    }
    fn faults(&self) -> Faults {
        Faults::NONE
    }
}

struct Rig {
    bus: VirtualBus,
    host: HostLink<VirtualCan>,
    node_port: VirtualCan,
    clock: SimClock,
}

fn rig(faults: FaultConfig) -> Rig {
    let bus = VirtualBus::new(faults);
    let host = HostLink::new(bus.attach());
    let node_port = bus.attach();
    Rig {
        bus,
        host,
        node_port,
        clock: SimClock {
            now_us: 0,
            step_us: 20,
        },
    }
}

const N5: NodeId = match NodeId::new(5) {
    Some(n) => n,
    None => unreachable!(),
};

#[test]
fn plan_upload_survives_a_faulty_bus_and_arrives_bit_exact() {
    let plan = test_fixtures::upload_plan(300);
    let bytes = plan.encode().unwrap();
    let sealed = test_fixtures::sealed(N5, 1, &bytes);
    for seed in 0..4 {
        let mut r = rig(FaultConfig::uniform(seed, 0.002));
        let (mut a, mut b) = (vec![0u8; 65536], vec![0u8; 65536]);
        let mut node: Node<'_, TestApp, VirtualFrame> = Node::new(
            NodeConfig::new(N5, NodeKind::ArcAxes).with_upload_key(protocol::auth::DEV_PUBLIC_KEY),
            TestApp::default(),
            &mut a,
            &mut b,
        );
        let port = &mut r.node_port;
        let mut idle = |now| node.poll(port, now);
        let report = r
            .host
            .upload(
                Upload {
                    node: N5,
                    target: BulkTarget::Plan,
                    content: &sealed,
                    chunk_len: 1024,
                },
                &mut r.clock,
                &mut idle,
                |_| {},
            )
            .unwrap();
        assert_eq!(node.plan(), Some(&bytes[..]), "seed {seed}");
        assert_eq!(Plan::decode(node.plan().unwrap()).unwrap(), plan);
        assert_eq!(node.app().committed, bytes.len());
        let s = r.bus.stats();
        assert!(
            s.dropped + s.duplicated + s.reordered + s.bit_flips > 0,
            "faults were on: {s:?}"
        );
        assert!(
            report.bulk.retries + report.transport_failures > 0,
            "{report:?}"
        );
    }
}

#[test]
fn nmt_params_and_watchdog() {
    let mut r = rig(FaultConfig::NONE);
    let (mut a, mut b) = (vec![0u8; 1024], vec![0u8; 1024]);
    let mut node: Node<'_, TestApp, VirtualFrame> = Node::new(
        NodeConfig::new(N5, NodeKind::TendonHand),
        TestApp::default(),
        &mut a,
        &mut b,
    );
    let port = &mut r.node_port;
    let mut idle = |now| node.poll(port, now);
    let is = |class| move |m: &host_link::Received| m.class == class;
    // Boot frame, then heartbeats in pre-operational.
    let boot = r
        .host
        .wait_for(&mut r.clock, 100_000, &mut idle, is(MessageClass::Boot))
        .unwrap();
    assert!(matches!(boot.message().unwrap(), Message::Boot(b) if b.kind == NodeKind::TendonHand));
    // Parameter round trip: write, read back, type and range errors.
    r.host
        .send(
            N5,
            &Message::ParamRequest(ParamRequest::Write(
                ParamId::PositionGain(0),
                ParamValue::F32(12.5),
            )),
        )
        .unwrap();
    let resp = r
        .host
        .wait_for(
            &mut r.clock,
            100_000,
            &mut idle,
            is(MessageClass::ParamResponse),
        )
        .unwrap();
    assert!(
        matches!(resp.message().unwrap(), Message::ParamResponse(p) if p.result == Ok(ParamValue::F32(12.5)))
    );
    r.host
        .send(
            N5,
            &Message::ParamRequest(ParamRequest::Read(ParamId::PositionGain(0))),
        )
        .unwrap();
    let resp = r
        .host
        .wait_for(
            &mut r.clock,
            100_000,
            &mut idle,
            is(MessageClass::ParamResponse),
        )
        .unwrap();
    assert!(
        matches!(resp.message().unwrap(), Message::ParamResponse(p) if p.result == Ok(ParamValue::F32(12.5)))
    );
    r.host
        .send(
            N5,
            &Message::ParamRequest(ParamRequest::Write(
                ParamId::PositionGain(0),
                ParamValue::U32(3),
            )),
        )
        .unwrap();
    let resp = r
        .host
        .wait_for(
            &mut r.clock,
            100_000,
            &mut idle,
            is(MessageClass::ParamResponse),
        )
        .unwrap();
    assert!(
        matches!(resp.message().unwrap(), Message::ParamResponse(p) if p.result == Err(ParamError::WrongType))
    );
    // Operational with drives: the heartbeat says so.
    r.host
        .send(N5, &Message::Nmt(NmtCommand::EnterOperational))
        .unwrap();
    r.host
        .send(N5, &Message::Nmt(NmtCommand::EnableDrives))
        .unwrap();
    let hb = r
        .host
        .wait_for(&mut r.clock, 200_000, &mut idle, |m| {
            matches!(m.message(), Ok(Message::Heartbeat(h)) if h.state == NodeState::Operational && h.drive == DriveState::Enabled)
        });
    assert!(hb.is_some());
    // The host goes silent: within timeout + one heartbeat the node reports the fault.
    let silent_from = r.clock.now_us;
    let hb = r
        .host
        .wait_for(&mut r.clock, 1_000_000, &mut idle, |m| {
            matches!(m.message(), Ok(Message::Heartbeat(h)) if h.faults.contains(Faults::HEARTBEAT_LOSS))
        })
        .expect("heartbeat loss detected");
    let hb_msg = hb.message().unwrap();
    let Message::Heartbeat(h) = hb_msg else {
        unreachable!()
    };
    assert_eq!(h.drive, DriveState::Fault);
    let elapsed = hb.at_us - silent_from;
    assert!(
        elapsed <= 500_000 + 100_000 + 1_000,
        "detected after {elapsed} us"
    );
    assert!(node.app().safe_calls >= 1);
    // Setpoints are refused until the fault is cleared (no EnterOperational with faults).
    assert_eq!(node.state(), NodeState::PreOperational);
}
