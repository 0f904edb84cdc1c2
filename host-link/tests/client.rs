//! The request/response client against a real `node-shell` node (the shell alone) on
//! the in-memory bus: answers matched to their requests, refusals passed on, lost
//! frames retried, silence bounded by the retry budget.

use host_link::client::{self, Polled, Retry};
use host_link::{HostLink, SimClock};
use node_shell::{Node, NodeConfig, ShellOnly};
use protocol::endpoint::NmtConfirm;
use protocol::messages::{
    DriveState, NmtCommand, NodeKind, NodeState, ParamError, ParamId, ParamValue,
};
use protocol::{MessageClass, NodeId};
use virtual_can::{FaultConfig, VirtualBus, VirtualCan, VirtualFrame};

const RETRY: Retry = Retry {
    tries: 3,
    timeout_us: 50_000,
};

struct Rig {
    host: HostLink<VirtualCan>,
    node: Node<'static, ShellOnly, VirtualFrame>,
    port: VirtualCan,
    /// Sees every message on the bus.
    spy: HostLink<VirtualCan>,
    clock: SimClock,
    /// Whether the node runs (a board without power does not).
    powered: bool,
}

fn id() -> NodeId {
    NodeId::new(0x15).unwrap()
}

fn rig(faults: FaultConfig) -> Rig {
    let bus = VirtualBus::new(faults);
    let host = HostLink::new(bus.attach());
    let port = bus.attach();
    let spy = HostLink::new(bus.attach());
    let slots = (
        Box::leak(vec![0u8; 256].into_boxed_slice()),
        Box::leak(vec![0u8; 256].into_boxed_slice()),
    );
    let node = Node::new(
        NodeConfig::new(id(), NodeKind::ArcAxes),
        ShellOnly::default(),
        slots.0,
        slots.1,
    );
    Rig {
        host,
        node,
        port,
        spy,
        clock: SimClock {
            now_us: 0,
            step_us: 50,
        },
        powered: true,
    }
}

impl Rig {
    /// Run `f` with the host's exchange; the node runs in the idle step.
    fn with<T>(&mut self, f: impl FnOnce(&mut dyn client::Exchange) -> T) -> T {
        let (node, port, powered) = (&mut self.node, &mut self.port, self.powered);
        let mut idle = |now: u64| {
            if powered {
                node.poll(port, now);
            }
        };
        let mut x = Polled {
            host: &mut self.host,
            clock: &mut self.clock,
            idle: &mut idle,
        };
        f(&mut x)
    }

    /// Parameter requests the spy saw on the bus since the last call.
    fn param_requests(&mut self) -> usize {
        self.spy.pump(self.clock.now_us);
        std::iter::from_fn(|| self.spy.recv())
            .filter(|m| m.class == MessageClass::ParamRequest)
            .count()
    }
}

#[test]
fn reads_and_writes_are_answered_and_refusals_passed_on() {
    let mut r = rig(FaultConfig::NONE);
    let len = r.with(|x| client::read_u32(x, id(), ParamId::PlanLength, RETRY));
    assert_eq!(len.unwrap(), Some(0));
    let period = r.with(|x| {
        client::write_param(
            x,
            id(),
            ParamId::HeartbeatPeriodMs,
            ParamValue::U32(250),
            RETRY,
        )
    });
    assert_eq!(period.unwrap(), Some(Ok(ParamValue::U32(250))));
    let read = r.with(|x| client::read_param(x, id(), ParamId::HeartbeatPeriodMs, RETRY));
    assert_eq!(read.unwrap(), Some(Ok(ParamValue::U32(250))));
    let refused = r.with(|x| {
        client::write_param(
            x,
            id(),
            ParamId::HeartbeatPeriodMs,
            ParamValue::U32(5),
            RETRY,
        )
    });
    assert_eq!(refused.unwrap(), Some(Err(ParamError::OutOfRange)));
    let wrong_type = r.with(|x| {
        client::write_param(x, id(), ParamId::HostTimeoutMs, ParamValue::F32(1.0), RETRY)
    });
    assert_eq!(wrong_type.unwrap(), Some(Err(ParamError::WrongType)));
    // A refusal is an answer: each request went out once.
    assert_eq!(r.param_requests(), 5);
}

#[test]
fn a_silent_node_costs_exactly_the_retry_budget() {
    let mut r = rig(FaultConfig::NONE);
    r.powered = false;
    let t0 = r.clock.now_us;
    let len = r.with(|x| client::read_u32(x, id(), ParamId::PlanLength, RETRY));
    assert_eq!(len.unwrap(), None);
    assert_eq!(r.param_requests(), 3);
    let waited = r.clock.now_us - t0;
    assert!(
        (3 * RETRY.timeout_us..4 * RETRY.timeout_us).contains(&waited),
        "waited {waited} us"
    );
}

#[test]
fn lost_frames_are_retried_until_answered() {
    // Half the frames lost: every read still ends with the node's answer.
    let mut r = rig(FaultConfig {
        seed: 7,
        drop: 0.5,
        ..FaultConfig::NONE
    });
    let retry = Retry {
        tries: 40,
        timeout_us: 50_000,
    };
    let mut requests = 0;
    for _ in 0..10 {
        let len = r.with(|x| client::read_u32(x, id(), ParamId::PlanLength, retry));
        assert_eq!(len.unwrap(), Some(0));
        requests += r.param_requests();
    }
    // The spy's copies are lost too, so only a bound: more than one send per read.
    assert!(requests >= 5, "{requests} requests seen for 10 reads");
}

#[test]
fn nmt_counts_as_done_when_a_heartbeat_shows_the_state() {
    let mut r = rig(FaultConfig::NONE);
    let up = NmtConfirm {
        commands: &[NmtCommand::EnterOperational],
        reached: |h| h.state == NodeState::Operational,
    };
    assert!(r.with(|x| client::nmt_until(x, id(), up, RETRY)).unwrap());
    // A state the node never reaches is not confirmed.
    let never = NmtConfirm {
        commands: &[NmtCommand::EnterPreOperational],
        reached: |h| h.drive == DriveState::Fault,
    };
    assert!(
        !r.with(|x| client::nmt_until(x, id(), never, RETRY))
            .unwrap()
    );
}
