//! Signed plan uploads through the node's bulk handling: every refusal has its reason
//! and leaves the committed plan as it was, byte for byte.

use super::*;
use proptest::prelude::*;
use protocol::auth::{DEV_PUBLIC_KEY, SigningKey, seal};
use protocol::messages::BulkStage;
use protocol::messages::{
    BulkResponse, BulkTarget, DriveState, ExecCommand, ExecStatus, Faults, NackReason, NodeKind,
    NodeState, ParamError, ParamId, ParamRequest, ParamValue, Setpoint, UploadTrust,
};
use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanStep, Pose};
use protocol::{BulkRequest, NodeId};
use virtual_can::VirtualFrame;

const N: NodeId = match NodeId::new(0x11) {
    Some(n) => n,
    None => panic!(),
};

fn plan_bytes(steps: usize, seed: f32) -> Vec<u8> {
    let steps = (0..steps)
        .map(|i| PlanStep {
            t_s: 0.1 * (i + 1) as f32,
            object_pose_world: Pose::IDENTITY,
            sliding_finger: NO_SLIDING_FINGER,
            fingertip_palm_m: [[0.01 * seed; 3]; 3],
            finger_joints_rad: [[0.1 * i as f32; 3]; 3],
            arm_joints_rad: [seed; 6],
        })
        .collect();
    Plan::new(steps).encode().unwrap()
}

type TestNode = Node<'static, ShellOnly, VirtualFrame>;

fn node(key: Option<protocol::auth::PublicKey>) -> TestNode {
    let a: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let b: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let mut config = NodeConfig::new(N, NodeKind::ArcAxes);
    if let Some(key) = key {
        config = config.with_upload_key(key);
    }
    Node::new(config, ShellOnly::default(), a, b)
}

/// Begin, one chunk, commit; the commit's response.
fn upload(node: &mut TestNode, content: &[u8]) -> BulkResponse {
    let begin = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: content.len() as u32,
        crc32: protocol::crc::crc32(content),
    };
    assert!(matches!(node.on_bulk(&begin, 0), BulkResponse::Ack { .. }));
    let chunk = BulkRequest::Chunk {
        offset: 0,
        data: content,
    };
    assert!(matches!(node.on_bulk(&chunk, 0), BulkResponse::Ack { .. }));
    node.on_bulk(&BulkRequest::Commit, 0)
}

fn read_u32(node: &mut TestNode, id: ParamId) -> u32 {
    match node.on_param(&ParamRequest::Read(id)).result {
        Ok(ParamValue::U32(v)) => v,
        other => panic!("{id:?}: {other:?}"),
    }
}

fn nack_reason(r: BulkResponse) -> Option<NackReason> {
    match r {
        BulkResponse::Nack { reason, .. } => Some(reason),
        BulkResponse::Ack { .. } => None,
    }
}

const COUNTER: ParamId = ParamId::UploadCounter(BulkTarget::Plan);

#[test]
fn a_sealed_plan_is_committed_and_its_counter_recorded() {
    let mut node = node(Some(DEV_PUBLIC_KEY));
    assert_eq!(read_u32(&mut node, COUNTER), 0);
    let plan = plan_bytes(5, 1.0);
    let sealed = seal(&SigningKey::dev(), BulkTarget::Plan, N, 1, &plan).unwrap();
    assert_eq!(
        upload(&mut node, &sealed),
        BulkResponse::Ack {
            stage: BulkStage::Committed,
            next_offset: sealed.len() as u32
        }
    );
    // The application sees the plan alone; the host reads back the sealed content's
    // CRC and length (what it sent) and the counter.
    assert_eq!(node.plan(), Some(&plan[..]));
    assert_eq!(node.plan_content(), Some(&sealed[..]));
    assert_eq!(node.app().committed_len, Some(plan.len()));
    assert_eq!(
        read_u32(&mut node, ParamId::PlanCrc32),
        protocol::crc::crc32(&sealed)
    );
    assert_eq!(
        read_u32(&mut node, ParamId::PlanLength),
        sealed.len() as u32
    );
    assert_eq!(read_u32(&mut node, COUNTER), 1);
    assert_eq!(node.upload_counter(), 1);
    // Read only, and the firmware counter is not the shell's.
    let write = node.on_param(&ParamRequest::Write(COUNTER, ParamValue::U32(0)));
    assert_eq!(write.result, Err(ParamError::ReadOnly));
    let fw = node.on_param(&ParamRequest::Read(ParamId::UploadCounter(
        BulkTarget::Firmware,
    )));
    assert_eq!(fw.result, Err(ParamError::Unknown));
}

#[test]
fn unsigned_wrong_key_tampered_and_replayed_uploads_change_nothing() {
    let mut node = node(Some(DEV_PUBLIC_KEY));
    let dev = SigningKey::dev();
    let first = plan_bytes(5, 1.0);
    let first_sealed = seal(&dev, BulkTarget::Plan, N, 3, &first).unwrap();
    assert_eq!(nack_reason(upload(&mut node, &first_sealed)), None);
    let crc = read_u32(&mut node, ParamId::PlanCrc32);

    let other = plan_bytes(7, 2.0);
    let other_key = SigningKey::from_seed([0x42; 32]).unwrap();
    let mut tampered = seal(&dev, BulkTarget::Plan, N, 4, &other).unwrap();
    tampered[20] ^= 0x01; // a plan byte, after sealing (the Begin CRC covers it)
    let other_node = NodeId::new(0x12).unwrap();
    let cases: [(&str, Vec<u8>, NackReason); 7] = [
        ("unsigned", other.clone(), NackReason::Unsigned),
        (
            "other key",
            seal(&other_key, BulkTarget::Plan, N, 4, &other).unwrap(),
            NackReason::BadSignature,
        ),
        ("tampered", tampered, NackReason::BadSignature),
        (
            "same upload again",
            first_sealed.clone(),
            NackReason::Replayed,
        ),
        (
            "same counter, other plan",
            seal(&dev, BulkTarget::Plan, N, 3, &other).unwrap(),
            NackReason::Replayed,
        ),
        (
            "older counter",
            seal(&dev, BulkTarget::Plan, N, 2, &other).unwrap(),
            NackReason::Replayed,
        ),
        (
            "sealed for another node",
            seal(&dev, BulkTarget::Plan, other_node, 4, &other).unwrap(),
            NackReason::Replayed,
        ),
    ];
    for (i, (what, content, reason)) in cases.iter().enumerate() {
        assert_eq!(
            nack_reason(upload(&mut node, content)),
            Some(*reason),
            "{what}"
        );
        assert_eq!(node.plan_content(), Some(&first_sealed[..]), "{what}");
        assert_eq!(node.plan(), Some(&first[..]), "{what}");
        assert_eq!(read_u32(&mut node, ParamId::PlanCrc32), crc, "{what}");
        assert_eq!(read_u32(&mut node, COUNTER), 3, "{what}");
        assert_eq!(node.stats().uploads_unauthenticated, i as u32 + 1);
    }
    assert_eq!(node.stats().plans_committed, 1);
    assert_eq!(node.app().committed_len, Some(first.len()));
    // Correctly signed but not a valid plan: Invalid, the counter is not consumed.
    let junk = seal(&dev, BulkTarget::Plan, N, 4, b"VPLN not a plan").unwrap();
    assert_eq!(
        nack_reason(upload(&mut node, &junk)),
        Some(NackReason::Invalid)
    );
    assert_eq!(read_u32(&mut node, COUNTER), 3);
    // The next counter is accepted, and counters may skip ahead.
    let next = seal(&dev, BulkTarget::Plan, N, 4, &other).unwrap();
    assert_eq!(nack_reason(upload(&mut node, &next)), None);
    assert_eq!(node.plan(), Some(&other[..]));
    let ahead = seal(&dev, BulkTarget::Plan, N, 100, &first).unwrap();
    assert_eq!(nack_reason(upload(&mut node, &ahead)), None);
    assert_eq!(read_u32(&mut node, COUNTER), 100);
    node.restore_upload_counter(50);
    assert_eq!(node.upload_counter(), 100);
}

#[test]
fn a_node_without_a_key_refuses_every_upload_at_begin_and_says_so() {
    let mut node = node(None);
    let plan = plan_bytes(3, 1.0);
    let sealed = seal(&SigningKey::dev(), BulkTarget::Plan, N, 1, &plan).unwrap();
    for content in [&plan[..], &sealed[..]] {
        let begin = BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: content.len() as u32,
            crc32: protocol::crc::crc32(content),
        };
        assert_eq!(
            nack_reason(node.on_bulk(&begin, 0)),
            Some(NackReason::NoKey)
        );
        // Nothing was opened: a chunk finds no transfer.
        let chunk = BulkRequest::Chunk {
            offset: 0,
            data: content,
        };
        assert_eq!(
            nack_reason(node.on_bulk(&chunk, 0)),
            Some(NackReason::NoTransfer)
        );
    }
    assert_eq!(node.plan(), None);
    assert_eq!(read_u32(&mut node, COUNTER), 0);
    assert_eq!(node.stats().uploads_unauthenticated, 2);
    assert_eq!(node.heartbeat(0).trust, UploadTrust::NoKey);
}

#[test]
fn the_heartbeat_and_boot_frame_say_who_can_upload() {
    let other = SigningKey::from_seed([7; 32]).unwrap().public_key();
    for (key, trust) in [
        (None, UploadTrust::NoKey),
        (Some(DEV_PUBLIC_KEY), UploadTrust::Development),
        (Some(other), UploadTrust::Provisioned),
    ] {
        let bus = virtual_can::VirtualBus::new(virtual_can::FaultConfig::NONE);
        let mut port = bus.attach();
        let mut listener = bus.attach();
        let mut node = node(key);
        node.poll(&mut port, 0);
        let mut seen = (None, None);
        for m in received_messages(&mut listener) {
            match m {
                Message::Boot(b) => seen.0 = Some(b.trust),
                Message::Heartbeat(h) => seen.1 = Some(h.trust),
                _ => {}
            }
        }
        assert_eq!(seen, (Some(trust), Some(trust)), "{key:?}");
    }
}

/// A drive change is announced at once and twice more 10 ms later, so that one lost
/// frame delays the host's news by 10 ms, not a heartbeat period; then the period
/// (100 ms) runs from the last repeat.
#[test]
fn a_drive_change_is_announced_three_times_then_the_period_resumes() {
    let bus = virtual_can::VirtualBus::new(virtual_can::FaultConfig::NONE);
    let mut port = bus.attach();
    let mut listener = bus.attach();
    let mut node = node(None);
    let mut fault_heartbeats_ms = Vec::new();
    for ms in 0..400u64 {
        if ms == 150 {
            node.raise_fault(Faults::EMERGENCY_STOP);
        }
        node.poll(&mut port, ms * 1000);
        for m in received_messages(&mut listener) {
            if let Message::Heartbeat(h) = m
                && h.drive == DriveState::Fault
            {
                fault_heartbeats_ms.push(ms);
            }
        }
    }
    assert_eq!(fault_heartbeats_ms, [150, 160, 170, 270, 370]);
}

/// A shell whose plan counter goes to a store that can fail.
#[derive(Default)]
struct CountingStore {
    shell: ShellOnly,
    recorded: Option<u32>,
    broken: bool,
}

impl Layer for CountingStore {
    type Inner = ShellOnly;
    fn inner(&self) -> &ShellOnly {
        &self.shell
    }
    fn inner_mut(&mut self) -> &mut ShellOnly {
        &mut self.shell
    }
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        if self.broken {
            return Err(NackReason::Storage);
        }
        self.recorded = Some(counter);
        Ok(())
    }
}

#[test]
fn the_counter_is_recorded_before_the_plan_becomes_current_and_a_failed_record_refuses_it() {
    let a: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let b: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let config = NodeConfig::new(N, NodeKind::ArcAxes).with_upload_key(DEV_PUBLIC_KEY);
    let mut node = Node::<_, VirtualFrame>::new(config, CountingStore::default(), a, b);
    let dev = SigningKey::dev();
    let first = plan_bytes(3, 1.0);
    let begin = |c: &[u8]| BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: c.len() as u32,
        crc32: protocol::crc::crc32(c),
    };
    let upload = |node: &mut Node<'static, CountingStore, VirtualFrame>, c: &[u8]| {
        assert_eq!(nack_reason(node.on_bulk(&begin(c), 0)), None);
        let chunk = BulkRequest::Chunk { offset: 0, data: c };
        assert_eq!(nack_reason(node.on_bulk(&chunk, 0)), None);
        nack_reason(node.on_bulk(&BulkRequest::Commit, 0))
    };
    let sealed = seal(&dev, BulkTarget::Plan, N, 7, &first).unwrap();
    assert_eq!(upload(&mut node, &sealed), None);
    assert_eq!(node.app().recorded, Some(7));
    // A refused upload records nothing.
    let replay = seal(&dev, BulkTarget::Plan, N, 7, &plan_bytes(4, 2.0)).unwrap();
    assert_eq!(upload(&mut node, &replay), Some(NackReason::Replayed));
    assert_eq!(node.app().recorded, Some(7));
    // The store fails: the upload is refused, plan and counter stay.
    node.app_mut().broken = true;
    let second = seal(&dev, BulkTarget::Plan, N, 8, &plan_bytes(4, 2.0)).unwrap();
    assert_eq!(upload(&mut node, &second), Some(NackReason::Storage));
    assert_eq!((node.plan(), node.upload_counter()), (Some(&first[..]), 7));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A sealed upload with any one byte flipped, cut or added is refused and the
    /// committed plan stays byte for byte.
    #[test]
    fn a_mutated_sealed_upload_is_never_committed(
        index in any::<prop::sample::Index>(),
        flip in 1u8..,
        kind in 0u8..3,
    ) {
        let mut node = node(Some(DEV_PUBLIC_KEY));
        let dev = SigningKey::dev();
        let first = seal(&dev, BulkTarget::Plan, N, 1, &plan_bytes(2, 1.0)).unwrap();
        prop_assert_eq!(nack_reason(upload(&mut node, &first)), None);
        let mut m = seal(&dev, BulkTarget::Plan, N, 2, &plan_bytes(3, 2.0)).unwrap();
        let i = index.index(m.len());
        match kind {
            0 => m[i] ^= flip,
            1 => { m.remove(i); }
            _ => m.insert(i, flip),
        }
        prop_assert!(nack_reason(upload(&mut node, &m)).is_some());
        prop_assert_eq!(node.plan_content(), Some(&first[..]));
        prop_assert_eq!(node.upload_counter(), 1);
    }
}

/// An application that takes firmware requests and records what it saw.
#[derive(Default)]
struct FirmwareApp {
    shell: ShellOnly,
    seen: Vec<String>,
}

impl Application for FirmwareApp {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        self.shell.read_param(id)
    }
    fn write_param(&mut self, id: ParamId, v: ParamValue, s: NodeState) -> Result<(), ParamError> {
        self.shell.write_param(id, v, s)
    }
    fn enter_safe_state(&mut self, f: Faults) {
        self.shell.enter_safe_state(f)
    }
    fn enable_drives(&mut self) -> Result<(), Faults> {
        self.shell.enable_drives()
    }
    fn on_setpoint(&mut self, sp: &Setpoint) {
        self.shell.on_setpoint(sp)
    }
    fn on_exec(&mut self, c: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        self.shell.on_exec(c, plan)
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.shell.on_plan_committed(plan)
    }
    fn faults(&self) -> Faults {
        Faults::NONE
    }
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        self.seen
            .push(format!("{request:?}").chars().take(5).collect());
        Some(BulkResponse::Ack {
            stage: BulkStage::Begun,
            next_offset: 0,
        })
    }
}

#[test]
fn firmware_transfers_go_to_the_application_and_plans_stay_with_the_shell() {
    // The default application refuses firmware.
    let mut plain = node(None);
    let begin_fw = BulkRequest::Begin {
        target: BulkTarget::Firmware,
        total_len: 4,
        crc32: 0,
    };
    assert_eq!(
        nack_reason(plain.on_bulk(&begin_fw, 0)),
        Some(NackReason::BadTarget)
    );
    assert_eq!(
        nack_reason(plain.on_bulk(&BulkRequest::Activate, 0)),
        Some(NackReason::BadTarget)
    );
    let a: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let b: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let config = NodeConfig::new(N, NodeKind::ArcAxes).with_upload_key(DEV_PUBLIC_KEY);
    let mut n: Node<'static, FirmwareApp, VirtualFrame> =
        Node::new(config, FirmwareApp::default(), a, b);
    let chunk = BulkRequest::Chunk {
        offset: 0,
        data: &[1, 2, 3, 4],
    };
    for req in [begin_fw, chunk, BulkRequest::Commit, BulkRequest::Activate] {
        assert_eq!(nack_reason(n.on_bulk(&req, 0)), None);
    }
    assert_eq!(n.app().seen, ["Begin", "Chunk", "Commi", "Activ"]);
    // A plan transfer afterwards is the shell's: the application sees none of it.
    let payload = plan_bytes(3, 0.5);
    let plan = seal(&SigningKey::dev(), BulkTarget::Plan, N, 1, &payload).unwrap();
    let begin_plan = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: plan.len() as u32,
        crc32: protocol::crc::crc32(&plan),
    };
    assert_eq!(nack_reason(n.on_bulk(&begin_plan, 0)), None);
    let chunk = BulkRequest::Chunk {
        offset: 0,
        data: &plan,
    };
    assert_eq!(nack_reason(n.on_bulk(&chunk, 0)), None);
    assert_eq!(nack_reason(n.on_bulk(&BulkRequest::Commit, 0)), None);
    assert_eq!(n.plan(), Some(&payload[..]));
    assert_eq!(n.app().seen.len(), 4);
}

/// A node application that executes hand trajectories only.
#[derive(Default)]
struct HandOnly(ShellOnly);

impl Application for HandOnly {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        self.0.read_param(id)
    }
    fn write_param(&mut self, id: ParamId, v: ParamValue, s: NodeState) -> Result<(), ParamError> {
        self.0.write_param(id, v, s)
    }
    fn enter_safe_state(&mut self, f: Faults) {
        self.0.enter_safe_state(f)
    }
    fn enable_drives(&mut self) -> Result<(), Faults> {
        self.0.enable_drives()
    }
    fn on_setpoint(&mut self, s: &Setpoint) {
        self.0.on_setpoint(s)
    }
    fn on_exec(&mut self, c: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        self.0.on_exec(c, plan)
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.0.on_plan_committed(plan)
    }
    fn faults(&self) -> Faults {
        Faults::NONE
    }
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        protocol::trajectory::check_hand(payload).map_err(protocol::trajectory::nack_reason)
    }
}

#[test]
fn the_application_refuses_content_of_another_kind_at_commit() {
    use protocol::trajectory::BoardPart;
    let a: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let b: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let config = NodeConfig::new(N, NodeKind::TendonHand).with_upload_key(DEV_PUBLIC_KEY);
    let mut node: Node<'static, HandOnly, VirtualFrame> =
        Node::new(config, HandOnly::default(), a, b);
    let plan = Plan::decode(&plan_bytes(4, 1.0)).unwrap();
    let hand = plan.split(BoardPart::Hand).unwrap();
    let arm = plan
        .split(BoardPart::Arm {
            first_joint: 0,
            joint_count: 4,
        })
        .unwrap();
    let dev = SigningKey::dev();
    let commit = |node: &mut Node<'static, HandOnly, VirtualFrame>, content: &[u8]| {
        let begin = BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: content.len() as u32,
            crc32: protocol::crc::crc32(content),
        };
        assert!(matches!(node.on_bulk(&begin, 0), BulkResponse::Ack { .. }));
        let chunk = BulkRequest::Chunk {
            offset: 0,
            data: content,
        };
        assert!(matches!(node.on_bulk(&chunk, 0), BulkResponse::Ack { .. }));
        nack_reason(node.on_bulk(&BulkRequest::Commit, 0))
    };
    let first = seal(&dev, BulkTarget::Plan, N, 1, &hand).unwrap();
    assert_eq!(commit(&mut node, &first), None);
    // Authentic, valid, but not the hand's part: refused, nothing changes, the counter
    // is not consumed.
    for (what, content) in [("whole plan", plan.encode().unwrap()), ("arm part", arm)] {
        let sealed = seal(&dev, BulkTarget::Plan, N, 2, &content).unwrap();
        assert_eq!(
            commit(&mut node, &sealed),
            Some(NackReason::WrongContent),
            "{what}"
        );
        assert_eq!(node.plan(), Some(&hand[..]), "{what}");
        assert_eq!(node.upload_counter(), 1, "{what}");
    }
    let broken = seal(&dev, BulkTarget::Plan, N, 2, &hand[..hand.len() - 3]).unwrap();
    assert_eq!(commit(&mut node, &broken), Some(NackReason::Invalid));
    assert_eq!(node.app().0.committed_len, Some(hand.len()));
}

/// An application that records which of its methods were called (bit `i` for the
/// `i`-th method of [`Application`], in declaration order).
#[derive(Default)]
struct Recorder {
    calls: u16,
}

impl Application for Recorder {
    fn read_param(&self, _: ParamId) -> Result<ParamValue, ParamError> {
        Ok(ParamValue::U32(7))
    }
    fn write_param(&mut self, _: ParamId, _: ParamValue, _: NodeState) -> Result<(), ParamError> {
        self.calls |= 1 << 1;
        Ok(())
    }
    fn enter_safe_state(&mut self, _: Faults) {
        self.calls |= 1 << 2;
    }
    fn enable_drives(&mut self) -> Result<(), Faults> {
        self.calls |= 1 << 3;
        Err(Faults::NOT_HOMED)
    }
    fn on_setpoint(&mut self, _: &Setpoint) {
        self.calls |= 1 << 4;
    }
    fn on_exec(&mut self, _: &ExecCommand, _: Option<&[u8]>) -> ExecStatus {
        self.calls |= 1 << 5;
        ExecStatus {
            state: protocol::messages::ExecState::Running,
            step: 3,
            tick: 9,
        }
    }
    fn on_plan_committed(&mut self, _: &[u8]) {
        self.calls |= 1 << 6;
    }
    fn check_plan(&self, _: &[u8]) -> Result<(), NackReason> {
        Err(NackReason::WrongContent)
    }
    fn faults(&self) -> Faults {
        Faults::FOLLOWING_ERROR
    }
    fn on_firmware_request(&mut self, _: &BulkRequest<'_>) -> Option<BulkResponse> {
        self.calls |= 1 << 9;
        None
    }
    fn poll(&mut self, _: u64, _: &mut AppContext<'_>) {
        self.calls |= 1 << 10;
    }
}

/// A layer over [`Recorder`] that changes only the faults.
struct AddsFaults(Recorder);

impl Layer for AddsFaults {
    type Inner = Recorder;
    fn inner(&self) -> &Recorder {
        &self.0
    }
    fn inner_mut(&mut self) -> &mut Recorder {
        &mut self.0
    }
    fn faults(&self) -> Faults {
        self.0.faults().union(Faults::HEARTBEAT_LOSS)
    }
}

/// Calls every [`Application`] method once and returns what the `&self` ones answered.
fn call_everything(
    app: &mut impl Application,
) -> (
    Result<ParamValue, ParamError>,
    Result<(), NackReason>,
    Faults,
    ExecStatus,
) {
    let read = app.read_param(ParamId::PlanLength);
    app.write_param(
        ParamId::PlanLength,
        ParamValue::U32(1),
        NodeState::PreOperational,
    )
    .unwrap();
    app.enter_safe_state(Faults::NONE);
    assert_eq!(app.enable_drives(), Err(Faults::NOT_HOMED));
    app.on_setpoint(&Setpoint::Axis {
        axis: 0,
        position_urad: 1,
        velocity_urad_s: 2,
    });
    let exec = app.on_exec(&ExecCommand::Pause, None);
    app.on_plan_committed(&[1, 2, 3]);
    let check = app.check_plan(&[1, 2, 3]);
    let faults = app.faults();
    assert_eq!(app.on_firmware_request(&BulkRequest::Commit), None);
    let mut outbox = Outbox::default();
    let mut ctx = AppContext {
        plan: None,
        sync: None,
        state: NodeState::Operational,
        drive: DriveState::Enabled,
        outbox: &mut outbox,
    };
    app.poll(5, &mut ctx);
    (read, check, faults, exec)
}

#[test]
fn a_layer_forwards_every_call_it_does_not_change() {
    let mut direct = Recorder::default();
    let want = call_everything(&mut direct);
    let mut layered = AddsFaults(Recorder::default());
    let got = call_everything(&mut layered);
    // Every `&mut self` method reached the inner application.
    assert_eq!(layered.0.calls, direct.calls);
    assert_eq!(direct.calls, 0b110_0111_1110);
    // The `&self` answers are the inner ones, except the changed faults.
    assert_eq!((got.0, got.1, got.3), (want.0, want.1, want.3));
    assert_eq!(got.2, Faults::FOLLOWING_ERROR.union(Faults::HEARTBEAT_LOSS));
}

#[test]
fn a_begin_never_takes_over_an_open_upload_until_it_is_left_idle() {
    let mut node = node(Some(DEV_PUBLIC_KEY));
    let sealed = |counter, seed| {
        seal(
            &SigningKey::dev(),
            BulkTarget::Plan,
            N,
            counter,
            &plan_bytes(5, seed),
        )
        .unwrap()
    };
    let begin = |c: &[u8]| BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: c.len() as u32,
        crc32: protocol::crc::crc32(c),
    };
    let chunk = |offset: usize, data| BulkRequest::Chunk {
        offset: offset as u32,
        data,
    };
    let plan = sealed(1, 1.0);
    let (head, tail) = plan.split_at(plan.len() / 2);
    assert_eq!(nack_reason(node.on_bulk(&begin(&plan), 0)), None);
    assert_eq!(nack_reason(node.on_bulk(&chunk(0, head), 1_000)), None);
    // A second sender's Begin, of a firmware image or of another plan: refused.
    let firmware = BulkRequest::Begin {
        target: BulkTarget::Firmware,
        total_len: 64,
        crc32: 0,
    };
    let other = sealed(2, 2.0);
    for (what, hijack) in [("firmware", firmware), ("other plan", begin(&other))] {
        assert_eq!(
            nack_reason(node.on_bulk(&hijack, 2_000)),
            Some(NackReason::Busy),
            "{what}"
        );
    }
    // The same upload's Begin again (its ack was lost) starts it over.
    assert_eq!(nack_reason(node.on_bulk(&begin(&plan), 3_000)), None);
    assert_eq!(nack_reason(node.on_bulk(&chunk(0, head), 4_000)), None);
    assert_eq!(
        nack_reason(node.on_bulk(&chunk(head.len(), tail), 5_000)),
        None
    );
    assert!(matches!(
        node.on_bulk(&BulkRequest::Commit, 6_000),
        BulkResponse::Ack {
            stage: BulkStage::Committed,
            ..
        }
    ));
    assert_eq!(node.plan(), Some(&plan_bytes(5, 1.0)[..]));
    // An upload whose host went silent is dropped at the next Begin once idle.
    assert_eq!(nack_reason(node.on_bulk(&begin(&other), 10_000)), None);
    let idle_until = 10_000 + UPLOAD_IDLE_TIMEOUT_US;
    let third = sealed(3, 3.0);
    assert_eq!(
        nack_reason(node.on_bulk(&begin(&third), idle_until)),
        Some(NackReason::Busy)
    );
    assert_eq!(
        nack_reason(node.on_bulk(&begin(&third), idle_until + 1)),
        None
    );
    assert_eq!(
        nack_reason(node.on_bulk(&chunk(0, &third), idle_until + 2)),
        None
    );
    assert_eq!(
        nack_reason(node.on_bulk(&BulkRequest::Commit, idle_until + 3)),
        None
    );
    assert_eq!(node.plan(), Some(&plan_bytes(5, 3.0)[..]));
}

#[test]
fn an_emergency_stop_raised_by_a_node_stops_the_other_nodes() {
    let bus = virtual_can::VirtualBus::new(virtual_can::FaultConfig::NONE);
    let (mut port_a, mut port_b) = (bus.attach(), bus.attach());
    let mut a = node(None);
    let b_slots: [&'static mut [u8]; 2] = [
        Box::leak(vec![0u8; 4096].into_boxed_slice()),
        Box::leak(vec![0u8; 4096].into_boxed_slice()),
    ];
    let [b_a, b_b] = b_slots;
    let mut b: TestNode = Node::new(
        NodeConfig::new(NodeId::new(0x12).unwrap(), NodeKind::ArcAxes),
        ShellOnly::default(),
        b_a,
        b_b,
    );
    for t in [0, 1_000] {
        a.poll(&mut port_a, t);
        b.poll(&mut port_b, t);
    }
    assert_eq!(a.faults(), Faults::NONE);
    b.emergency_stop(Faults::OVERCURRENT);
    for t in [2_000, 3_000] {
        b.poll(&mut port_b, t);
        a.poll(&mut port_a, t);
    }
    assert!(
        a.faults().contains(Faults::EMERGENCY_STOP),
        "{:?}",
        a.faults()
    );
    assert_eq!(a.drive(), DriveState::Fault);
}

/// Every message `port` received, decoded (single-frame ones: the node's telemetry
/// and heartbeats), as (class, message) in arrival order.
fn received_messages(port: &mut virtual_can::VirtualCan) -> Vec<Message<'static>> {
    use embedded_can::nb::Can;
    let mut out = Vec::new();
    while let Ok(frame) = port.receive() {
        let Some(fid) = FrameId::parse(embedded_can::Frame::id(&frame)) else {
            continue;
        };
        let mut rx: protocol::transport::Reassembler<64> = protocol::transport::Reassembler::new();
        if let Ok(Some(len)) = rx.push(embedded_can::Frame::data(&frame), 0) {
            let bytes: &'static [u8] = Box::leak(rx.message()[..len].to_vec().into_boxed_slice());
            if let Ok(m) = Message::decode(fid.class, bytes) {
                out.push(m);
            }
        }
    }
    out
}

#[test]
fn bus_off_and_error_passive_latch_the_bus_fault_and_the_counters_are_reported() {
    let bus = virtual_can::VirtualBus::new(virtual_can::FaultConfig::NONE);
    let (mut port, mut host) = (bus.attach(), bus.attach());
    let mut node = node(None);
    node.poll(&mut port, 0);
    // Counters at the warning limit: reported with the next heartbeat, no fault.
    node.note_bus_health(BusHealth {
        tx_error_counter: 120,
        rx_error_counter: 7,
        error_warning: true,
        bus_off: false,
    });
    node.poll(&mut port, 200_000);
    let bus_reports: Vec<_> = received_messages(&mut host)
        .into_iter()
        .filter(|m| matches!(m, Message::Telemetry(protocol::Telemetry::Bus { .. })))
        .collect();
    assert_eq!(
        bus_reports,
        [Message::Telemetry(protocol::Telemetry::Bus {
            rx_overruns: 0,
            tx_errors: 120,
            rx_errors: 7
        })]
    );
    assert_eq!(node.faults(), Faults::NONE);
    // Bus-off: latched, the drives go safe, and it stays after the recovery.
    node.note_bus_health(BusHealth {
        tx_error_counter: 255,
        bus_off: true,
        ..BusHealth::default()
    });
    assert!(node.faults().contains(Faults::CAN_BUS_ERROR));
    assert_eq!(node.drive(), DriveState::Fault);
    node.note_bus_health(BusHealth::default());
    node.poll(&mut port, 400_000);
    assert!(node.faults().contains(Faults::CAN_BUS_ERROR));
    // Error-passive (a counter past 127) latches it too while the drives are
    // enabled; on an idle node (alone on the bus: unacknowledged frames) it is
    // reported only.
    for (tec, rec, enabled, latched) in [
        (127, 127, true, false),
        (0, 128, true, true),
        (128, 0, true, true),
        (128, 0, false, false),
    ] {
        let mut fresh = self::node(None);
        fresh.poll(&mut port, 0);
        if enabled {
            fresh.on_nmt(protocol::messages::NmtCommand::EnableDrives, 0);
            assert_eq!(fresh.drive(), DriveState::Enabled);
        }
        fresh.note_bus_health(BusHealth {
            tx_error_counter: tec,
            rx_error_counter: rec,
            error_warning: true,
            bus_off: false,
        });
        assert_eq!(
            fresh.faults().contains(Faults::CAN_BUS_ERROR),
            latched,
            "TEC {tec}, REC {rec}, drives enabled {enabled}"
        );
    }
}
