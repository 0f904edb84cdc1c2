//! Application messages, one Rust type per [`MessageClass`].
//!
//! Every message is encoded with postcard; the identifier's class says which type the
//! payload holds, so no type tag travels on the wire. Quantities on the wire are fixed
//! point integers whose unit is part of the field name (`position_urad` is in
//! micro-radians, `tension_cn` in centi-newtons); postcard encodes integers as varints,
//! so small values take few bytes.

use serde::{Deserialize, Serialize};

use crate::id::MessageClass;

/// NMT-like communication state of a node (after CANopen's NMT states).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NodeState {
    /// Booting; no application traffic yet.
    Initialising,
    /// Configurable: parameters and uploads accepted, no motion.
    PreOperational,
    /// Running: setpoints and plan execution accepted.
    Operational,
    /// Stopped: drives off, uploads refused, no plan start; NMT, parameters, `Sync`,
    /// emergency stops and `Pause`/`Abort` are still taken, heartbeat and telemetry
    /// still sent.
    Stopped,
}

/// Power/drive state of a node's actuators (after CiA 402).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DriveState {
    /// Actuators unpowered.
    Disabled,
    /// Actuators powered, holding or tracking.
    Enabled,
    /// Ramping down to a safe hold after a stop request.
    QuickStop,
    /// Safe state after a fault; needs `ClearFaults` then `EnableDrives`.
    Fault,
}

/// Set of active fault codes (a bit set; see the associated constants).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Faults(pub u16);

impl Faults {
    /// No fault.
    pub const NONE: Faults = Faults(0);
    /// No host heartbeat/sync within the configured timeout.
    pub const HEARTBEAT_LOSS: Faults = Faults(1 << 0);
    /// Position tracking error above the limit.
    pub const FOLLOWING_ERROR: Faults = Faults(1 << 1);
    /// A joint left its position limits.
    pub const POSITION_LIMIT: Faults = Faults(1 << 2);
    /// Implausible encoder/position reading change.
    pub const ENCODER_JUMP: Faults = Faults(1 << 3);
    /// Current or torque limit hit for too long.
    pub const OVERCURRENT: Faults = Faults(1 << 4);
    /// A tendon tension left [T_min, T_max].
    pub const TENSION_LIMIT: Faults = Faults(1 << 5);
    /// A tendon went slack.
    pub const TENDON_SLACK: Faults = Faults(1 << 6);
    /// Reserved, never latched: CAN receive overruns (frames lost in the controller)
    /// are counted and reported in `Telemetry::Bus`, since a lost frame is recovered by
    /// the protocol's retries and must not stop the robot. The bit stays assigned so
    /// that no later fault reuses it.
    pub const CAN_OVERRUN: Faults = Faults(1 << 7);
    /// The CAN controller went bus-off, or error-passive with the drives enabled
    /// (latched; the controller recovers on its own, the fault stays until
    /// `ClearFaults`).
    pub const CAN_BUS_ERROR: Faults = Faults(1 << 8);
    /// Uploaded plan rejected or inconsistent.
    pub const PLAN_INVALID: Faults = Faults(1 << 9);
    /// The control loop missed its samples or frames while the actuators were under
    /// control (the boards only count misses with the drives disabled).
    pub const LOOP_OVERRUN: Faults = Faults(1 << 10);
    /// Motion requested before homing.
    pub const NOT_HOMED: Faults = Faults(1 << 11);
    /// Emergency stop received or raised.
    pub const EMERGENCY_STOP: Faults = Faults(1 << 12);

    /// Whether every bit of `other` is set.
    pub const fn contains(self, other: Faults) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether no bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The union of both sets.
    pub const fn union(self, other: Faults) -> Faults {
        Faults(self.0 | other.0)
    }

    /// The set without the bits of `other`.
    pub const fn without(self, other: Faults) -> Faults {
        Faults(self.0 & !other.0)
    }

    /// Set the bits of `other`.
    pub fn insert(&mut self, other: Faults) {
        self.0 |= other.0;
    }

    /// Clear the bits of `other`.
    pub fn remove(&mut self, other: Faults) {
        self.0 &= !other.0;
    }

    /// Names of the set bits, for logs.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        const NAMES: [&str; 13] = [
            "heartbeat-loss",
            "following-error",
            "position-limit",
            "encoder-jump",
            "overcurrent",
            "tension-limit",
            "tendon-slack",
            "can-overrun",
            "can-bus-error",
            "plan-invalid",
            "loop-overrun",
            "not-homed",
            "emergency-stop",
        ];
        (0..NAMES.len())
            .filter(move |&i| self.0 & (1 << i) != 0)
            .map(|i| NAMES[i])
    }
}

/// Why an emergency stop was raised.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// An operator pressed stop.
    Operator,
    /// The host detected a fault (lost node, failed check).
    HostFault,
    /// A node raised it because of its own faults.
    NodeFault(Faults),
}

/// Emergency stop (class `EmergencyStop`): every node goes to its safe state at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EmergencyStop {
    /// Why.
    pub reason: StopReason,
}

/// Sync tick (class `Sync`): the common time base. Time = `tick` x the sync period
/// (parameter [`ParamId::SyncPeriodUs`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sync {
    /// Tick counter since the host started the bus schedule.
    pub tick: u32,
}

/// NMT-like command (class `Nmt`). There is no acknowledgement message: the node
/// answers every command with a heartbeat at once, and a command it refuses leaves
/// state and drive as they were, the heartbeat's faults and state telling why (see
/// each command, and PROTOCOL.md "Node behaviour").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NmtCommand {
    /// Restart the node shell, not the board: drives off, a new `Boot` message, then
    /// pre-operational; latched faults stay latched (only `ClearFaults` clears them).
    /// A firmware update's reset is `Activate`.
    Reset,
    /// Go to pre-operational (configuration) state, from any state.
    EnterPreOperational,
    /// Go to operational state; refused while faults are latched (the answering
    /// heartbeat shows them).
    EnterOperational,
    /// Stop: drives off, no uploads, no plan start (only operational nodes with
    /// their drives enabled start one); parameters are still answered.
    Stop,
    /// Power the drives (motion also needs homing); refused while faults are
    /// latched or the node is stopped. An application that cannot enable its
    /// drives latches the fault that says why.
    EnableDrives,
    /// Unpower the drives.
    DisableDrives,
    /// Clear latched faults; drives in fault go to disabled (never straight to
    /// enabled).
    ClearFaults,
}

/// Heartbeat (class `Heartbeat`), sent periodically by every node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Heartbeat {
    /// Communication state.
    pub state: NodeState,
    /// Drive state.
    pub drive: DriveState,
    /// Seconds since boot.
    pub uptime_s: u32,
    /// Active (latched) faults.
    pub faults: Faults,
    /// Who can upload to the node (as in its [`Boot`] frame).
    pub trust: UploadTrust,
}

/// What kind of firmware a node runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NodeKind {
    /// ARC axis board (four axes).
    ArcAxes,
    /// Tendon hand controller.
    TendonHand,
    /// Bootloader waiting for an image.
    Bootloader,
}

/// Who can upload to a node: what its trusted keys mean, announced in its [`Boot`]
/// frame and every [`Heartbeat`] ([`crate::auth::KeyRing::trust`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum UploadTrust {
    /// Uploads signed with a provisioned key only.
    Provisioned,
    /// The node trusts the public development key: anyone can sign for it. Only
    /// development builds; the host warns about it.
    Development,
    /// No key provisioned: the node accepts no upload.
    NoKey,
}

impl UploadTrust {
    /// What the node accepts, to follow "uploads" in messages.
    pub const fn name(self) -> &'static str {
        match self {
            UploadTrust::Provisioned => "signed with a provisioned key",
            UploadTrust::Development => "signed with the DEVELOPMENT KEY (anyone can sign)",
            UploadTrust::NoKey => "refused (no key provisioned)",
        }
    }
}

/// Boot announcement (class `Boot`), sent once after reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Boot {
    /// Firmware kind.
    pub kind: NodeKind,
    /// Firmware version (major, minor, patch).
    pub version: [u8; 3],
    /// Who can upload to the node.
    pub trust: UploadTrust,
}

/// A setpoint (class `Setpoint`), compact fixed point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Setpoint {
    /// Joint position and velocity feed-forward for one axis of the board.
    Axis {
        /// Axis index on the board (0..4).
        axis: u8,
        /// Joint position, micro-radians.
        position_urad: i32,
        /// Joint velocity feed-forward, micro-radians per second.
        velocity_urad_s: i32,
    },
    /// Fingertip position of one finger.
    Fingertip {
        /// Finger index (0..3).
        finger: u8,
        /// Fingertip centre in the palm frame, micrometres.
        tip_palm_um: [i32; 3],
    },
}

/// Telemetry (class `Telemetry`), streamed by nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Telemetry {
    /// State of one axis.
    Axis {
        /// Axis index on the board.
        axis: u8,
        /// Joint position, micro-radians.
        position_urad: i32,
        /// Joint velocity, micro-radians per second.
        velocity_urad_s: i32,
        /// Motor current, milliamperes.
        current_ma: i16,
    },
    /// Tendon tensions of one finger.
    Tendons {
        /// Finger index.
        finger: u8,
        /// Tensions of the four tendons, centi-newtons.
        tension_cn: [u16; 4],
    },
    /// Achieved fingertip position of one finger.
    Fingertip {
        /// Finger index.
        finger: u8,
        /// Fingertip centre in the palm frame, micrometres.
        tip_palm_um: [i32; 3],
    },
    /// Timing of one scheduled task.
    Timing {
        /// Task index (node specific).
        task: u8,
        /// Worst execution time seen, microseconds.
        max_exec_us: u32,
        /// Number of budget overruns.
        overruns: u32,
    },
    /// CAN controller statistics.
    Bus {
        /// Frames lost to receive overrun.
        rx_overruns: u32,
        /// Transmit error counter.
        tx_errors: u8,
        /// Receive error counter.
        rx_errors: u8,
    },
}

/// Parameter identifier; each has a fixed value type ([`ParamId::value_type`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ParamId {
    /// Heartbeat period, milliseconds (u32).
    HeartbeatPeriodMs,
    /// Host heartbeat/sync loss timeout, milliseconds (u32; 20..=2000, written only
    /// while the watchdog is not armed: not operational, drives not enabled).
    HostTimeoutMs,
    /// Sync period, microseconds (u32).
    SyncPeriodUs,
    /// Telemetry period, milliseconds (u32).
    TelemetryPeriodMs,
    /// Position loop proportional gain, 1/s (f32).
    PositionGain(u8),
    /// Velocity loop proportional gain, A s/rad (f32).
    VelocityGain(u8),
    /// Velocity loop integral gain, A/rad (f32).
    VelocityIntegralGain(u8),
    /// Motor current limit, amperes (f32).
    CurrentLimitA(u8),
    /// Lower joint limit, radians (f32).
    PositionMinRad(u8),
    /// Upper joint limit, radians (f32).
    PositionMaxRad(u8),
    /// Following error limit, radians (f32).
    FollowingErrorMaxRad(u8),
    /// Minimum tendon tension, newtons (f32).
    TensionMinN,
    /// Maximum tendon tension, newtons (f32).
    TensionMaxN,
    /// Firmware version as 0x00MMmmpp (u32, read only).
    FirmwareVersion,
    /// CRC-32 of the committed plan, 0 when none (u32, read only).
    PlanCrc32,
    /// Length in bytes of the committed plan, 0 when none (u32, read only).
    PlanLength,
    /// Last upload counter accepted for a target, 0 when none (u32, read only); a
    /// signed upload must carry a higher one (see [`crate::auth`]).
    UploadCounter(BulkTarget),
    /// 1 when the board's application can start a plan now (ARC: drives enabled, the
    /// axes homed and at rest; tendon: controller running), else 0 (u32, read only).
    ReadyForMotion,
    /// The base-frame directions of the tool that are force controlled (u32 bit set:
    /// bit 0 x, bit 1 y, bit 2 z; 0 = position control everywhere). ARC board with
    /// the arm's first three joints and a force sensor only.
    ForceAxes,
    /// The force the tool applies to the environment along base axis `i` (0 x, 1 y,
    /// 2 z) in force-controlled directions, newtons (f32).
    ForceReferenceN(u8),
    /// The contact force on the tool along base axis `i`, as the force sensor last
    /// read it, newtons (f32, read only).
    ContactForceN(u8),
}

/// The type of a parameter's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueType {
    /// Unsigned 32-bit integer.
    U32,
    /// 32-bit float.
    F32,
}

impl ParamId {
    /// The value type this parameter holds.
    pub const fn value_type(self) -> ValueType {
        match self {
            ParamId::HeartbeatPeriodMs
            | ParamId::HostTimeoutMs
            | ParamId::SyncPeriodUs
            | ParamId::TelemetryPeriodMs
            | ParamId::FirmwareVersion
            | ParamId::PlanCrc32
            | ParamId::PlanLength
            | ParamId::UploadCounter(_)
            | ParamId::ReadyForMotion
            | ParamId::ForceAxes => ValueType::U32,
            _ => ValueType::F32,
        }
    }

    /// Whether writes are refused.
    pub const fn read_only(self) -> bool {
        matches!(
            self,
            ParamId::FirmwareVersion
                | ParamId::PlanCrc32
                | ParamId::PlanLength
                | ParamId::UploadCounter(_)
                | ParamId::ReadyForMotion
                | ParamId::ContactForceN(_)
        )
    }
}

/// A parameter value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamValue {
    /// Unsigned integer.
    U32(u32),
    /// Float.
    F32(f32),
}

impl ParamValue {
    /// The type of this value.
    pub const fn value_type(self) -> ValueType {
        match self {
            ParamValue::U32(_) => ValueType::U32,
            ParamValue::F32(_) => ValueType::F32,
        }
    }
}

/// Parameter request (class `ParamRequest`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamRequest {
    /// Read a parameter.
    Read(ParamId),
    /// Write a parameter.
    Write(ParamId, ParamValue),
}

/// Why a parameter access failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamError {
    /// The node has no such parameter (e.g. axis index out of range).
    Unknown,
    /// The parameter cannot be written.
    ReadOnly,
    /// The value has the wrong type.
    WrongType,
    /// The value is outside the allowed range.
    OutOfRange,
    /// Not allowed in the node's current state (e.g. gains while operational).
    WrongState,
}

/// Parameter response (class `ParamResponse`): the value after the access.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamResponse {
    /// The parameter accessed.
    pub id: ParamId,
    /// Its value, or why the access failed.
    pub result: Result<ParamValue, ParamError>,
}

/// What a bulk transfer writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BulkTarget {
    /// A motion plan (see [`crate::plan`]).
    Plan,
    /// A firmware image for the inactive flash slot.
    Firmware,
}

/// Bulk request (class `BulkToNode`): plan upload and firmware transfer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BulkRequest<'a> {
    /// Start a transfer of `total_len` bytes whose CRC-32 (ISO-HDLC) is `crc32`.
    Begin {
        /// Destination.
        target: BulkTarget,
        /// Total size in bytes.
        total_len: u32,
        /// CRC-32 of the whole content.
        crc32: u32,
    },
    /// Bytes at `offset` of the content.
    Chunk {
        /// Byte offset of `data` in the content.
        offset: u32,
        /// The bytes.
        #[serde(borrow)]
        data: &'a [u8],
    },
    /// All bytes sent: verify length and CRC and make the content current.
    Commit,
    /// Firmware only: boot the committed image.
    Activate,
    /// Drop the transfer; the previous content stays current.
    Abort,
}

/// Stage a bulk transfer reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BulkStage {
    /// Transfer started.
    Begun,
    /// Bytes received up to `next_offset`.
    Receiving,
    /// Verified and current.
    Committed,
    /// Firmware activation scheduled.
    Activating,
    /// Transfer dropped.
    Aborted,
}

/// Why a bulk request was refused. Nothing already stored changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NackReason {
    /// Node state does not allow transfers (e.g. operational while executing).
    WrongState,
    /// Chunk, commit or activate without `Begin`.
    NoTransfer,
    /// The target is not supported by this node.
    BadTarget,
    /// Content larger than the node's storage.
    TooLarge,
    /// Chunk does not start where the node expects it.
    BadOffset,
    /// Chunk extends past `total_len`.
    Overrun,
    /// Commit before all bytes arrived.
    Incomplete,
    /// CRC-32 of the received content differs from `Begin`'s.
    CrcMismatch,
    /// Content failed validation (e.g. plan header or schema).
    Invalid,
    /// The signature does not verify with the node's key (wrong key, tampered
    /// payload or trailer).
    BadSignature,
    /// The node requires signed uploads and the content carries no signature trailer.
    Unsigned,
    /// Correctly signed, but not for this node, target or time: the counter is not
    /// above the last accepted one, or it was sealed for another node or target.
    Replayed,
    /// Valid content of a kind this node does not execute (a whole plan or another
    /// board's trajectory, see [`crate::trajectory`]).
    WrongContent,
    /// A trajectory step leaves a joint's limits (position, or the velocity or
    /// acceleration of the board's interpolation): the first such step and joint.
    OutOfLimits {
        /// Index of the step (0-based) in the trajectory.
        step: u32,
        /// The joint: the PUMA joint index (0..6) on an ARC board, `3 * finger +
        /// finger joint` (0..9) on the tendon controller.
        joint: u8,
        /// Which limit.
        kind: LimitKind,
    },
    /// The board could not record the upload in its non-volatile storage (the
    /// upload counter, before the plan becomes current); the committed plan stays.
    Storage,
    /// The board has no upload key provisioned, so it accepts no upload (see
    /// SECURITY.md, "Keys").
    NoKey,
    /// Another upload is open (a second host?) or a verified firmware image waits
    /// for `Activate`: a `Begin` does not replace either, since anyone on the bus can
    /// send one. Finish, abort or activate first; an open upload left idle is dropped
    /// after a while.
    Busy,
}

/// Which limit of a joint a trajectory breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LimitKind {
    /// The angle is outside the joint's range (or not finite).
    Position,
    /// The interpolated velocity exceeds the joint's maximum.
    Velocity,
    /// The interpolated acceleration exceeds the joint's maximum.
    Acceleration,
}

impl LimitKind {
    /// Lower-case name, for messages.
    pub const fn name(self) -> &'static str {
        match self {
            LimitKind::Position => "position",
            LimitKind::Velocity => "velocity",
            LimitKind::Acceleration => "acceleration",
        }
    }
}

/// Bulk response (class `BulkFromNode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BulkResponse {
    /// Request accepted; the node expects `next_offset` next.
    Ack {
        /// Stage reached.
        stage: BulkStage,
        /// Offset of the next byte the node expects.
        next_offset: u32,
    },
    /// Request refused; the node expects `next_offset` next.
    Nack {
        /// Why.
        reason: NackReason,
        /// Offset of the next byte the node expects.
        next_offset: u32,
    },
}

/// Plan execution command (class `ExecCommand`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExecCommand {
    /// Start the current plan when the sync tick reaches `tick`.
    StartAtTick {
        /// Sync tick of plan time 0.
        tick: u32,
    },
    /// Hold at the current interpolated point.
    Pause,
    /// Continue after a pause.
    Resume,
    /// Ramp down to a safe hold and drop the execution.
    Abort,
}

/// Execution state of a node's plan player.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExecState {
    /// No execution.
    Idle,
    /// Waiting for the start tick.
    Armed,
    /// Executing.
    Running,
    /// Paused.
    Paused,
    /// Reached the last step.
    Done,
    /// Aborted (by command or fault).
    Aborted,
}

/// Plan execution progress (class `ExecStatus`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExecStatus {
    /// Player state.
    pub state: ExecState,
    /// Index of the current plan step.
    pub step: u32,
    /// Sync tick of this report.
    pub tick: u32,
}

/// Any message, tagged by class in Rust (not on the wire).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message<'a> {
    /// Class `EmergencyStop`.
    EmergencyStop(EmergencyStop),
    /// Class `Sync`.
    Sync(Sync),
    /// Class `Nmt`.
    Nmt(NmtCommand),
    /// Class `Heartbeat`.
    Heartbeat(Heartbeat),
    /// Class `Setpoint`.
    Setpoint(Setpoint),
    /// Class `Telemetry`.
    Telemetry(Telemetry),
    /// Class `ExecCommand`.
    ExecCommand(ExecCommand),
    /// Class `ExecStatus`.
    ExecStatus(ExecStatus),
    /// Class `ParamRequest`.
    ParamRequest(ParamRequest),
    /// Class `ParamResponse`.
    ParamResponse(ParamResponse),
    /// Class `BulkToNode`.
    BulkRequest(BulkRequest<'a>),
    /// Class `BulkFromNode`.
    BulkResponse(BulkResponse),
    /// Class `Boot`.
    Boot(Boot),
}

/// Encoding or decoding a message failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CodecError {
    /// The output buffer is too small.
    BufferTooSmall,
    /// The bytes are not a valid message of the class.
    Malformed,
    /// Bytes left over after the message.
    TrailingBytes,
}

impl core::fmt::Display for CodecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            CodecError::BufferTooSmall => "output buffer too small",
            CodecError::Malformed => "malformed message",
            CodecError::TrailingBytes => "trailing bytes after message",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CodecError {}

fn decode_exact<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, CodecError> {
    let (value, rest) = postcard::take_from_bytes(bytes).map_err(|_| CodecError::Malformed)?;
    if rest.is_empty() {
        Ok(value)
    } else {
        Err(CodecError::TrailingBytes)
    }
}

fn encode_into<'b, T: Serialize>(value: &T, buf: &'b mut [u8]) -> Result<&'b mut [u8], CodecError> {
    postcard::to_slice(value, buf).map_err(|e| match e {
        postcard::Error::SerializeBufferFull => CodecError::BufferTooSmall,
        _ => CodecError::Malformed,
    })
}

impl<'a> Message<'a> {
    /// The class (and so the identifier class) of this message.
    pub const fn class(&self) -> MessageClass {
        match self {
            Message::EmergencyStop(_) => MessageClass::EmergencyStop,
            Message::Sync(_) => MessageClass::Sync,
            Message::Nmt(_) => MessageClass::Nmt,
            Message::Heartbeat(_) => MessageClass::Heartbeat,
            Message::Setpoint(_) => MessageClass::Setpoint,
            Message::Telemetry(_) => MessageClass::Telemetry,
            Message::ExecCommand(_) => MessageClass::ExecCommand,
            Message::ExecStatus(_) => MessageClass::ExecStatus,
            Message::ParamRequest(_) => MessageClass::ParamRequest,
            Message::ParamResponse(_) => MessageClass::ParamResponse,
            Message::BulkRequest(_) => MessageClass::BulkToNode,
            Message::BulkResponse(_) => MessageClass::BulkFromNode,
            Message::Boot(_) => MessageClass::Boot,
        }
    }

    /// Encode the payload (without class) into `buf`; returns the used prefix.
    pub fn encode<'b>(&self, buf: &'b mut [u8]) -> Result<&'b mut [u8], CodecError> {
        match self {
            Message::EmergencyStop(m) => encode_into(m, buf),
            Message::Sync(m) => encode_into(m, buf),
            Message::Nmt(m) => encode_into(m, buf),
            Message::Heartbeat(m) => encode_into(m, buf),
            Message::Setpoint(m) => encode_into(m, buf),
            Message::Telemetry(m) => encode_into(m, buf),
            Message::ExecCommand(m) => encode_into(m, buf),
            Message::ExecStatus(m) => encode_into(m, buf),
            Message::ParamRequest(m) => encode_into(m, buf),
            Message::ParamResponse(m) => encode_into(m, buf),
            Message::BulkRequest(m) => encode_into(m, buf),
            Message::BulkResponse(m) => encode_into(m, buf),
            Message::Boot(m) => encode_into(m, buf),
        }
    }

    /// Decode a payload of `class`. The whole slice must be one message.
    pub fn decode(class: MessageClass, bytes: &'a [u8]) -> Result<Self, CodecError> {
        Ok(match class {
            MessageClass::EmergencyStop => Message::EmergencyStop(decode_exact(bytes)?),
            MessageClass::Sync => Message::Sync(decode_exact(bytes)?),
            MessageClass::Nmt => Message::Nmt(decode_exact(bytes)?),
            MessageClass::Heartbeat => Message::Heartbeat(decode_exact(bytes)?),
            MessageClass::Setpoint => Message::Setpoint(decode_exact(bytes)?),
            MessageClass::Telemetry => Message::Telemetry(decode_exact(bytes)?),
            MessageClass::ExecCommand => Message::ExecCommand(decode_exact(bytes)?),
            MessageClass::ExecStatus => Message::ExecStatus(decode_exact(bytes)?),
            MessageClass::ParamRequest => Message::ParamRequest(decode_exact(bytes)?),
            MessageClass::ParamResponse => Message::ParamResponse(decode_exact(bytes)?),
            MessageClass::BulkToNode => Message::BulkRequest(decode_exact(bytes)?),
            MessageClass::BulkFromNode => Message::BulkResponse(decode_exact(bytes)?),
            MessageClass::Boot => Message::Boot(decode_exact(bytes)?),
        })
    }
}

/// Largest encoded size of any message except `BulkRequest::Chunk`, whose size is
/// its data length plus [`CHUNK_OVERHEAD`].
pub const MAX_CONTROL_MESSAGE_LEN: usize = 32;

/// Worst-case bytes a `BulkRequest::Chunk` adds to its data (tag, offset, length).
pub const CHUNK_OVERHEAD: usize = 1 + 5 + 3;
