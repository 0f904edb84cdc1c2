//! # protocol: the wire contract between the host and every board
//!
//! `#![no_std]`, no allocation (the `std` feature adds host conveniences: `Plan` with
//! `Vec` steps and `std::error::Error` impls). Everything here is sans-IO: it builds and
//! parses frame data, the caller moves frames on whatever bus it has (SocketCAN, the
//! SJA1000 driver of the QEMU board, the in-memory `virtual-can` bus) and supplies time.
//!
//! ## Layers
//! 1. [`id`]: 11-bit identifiers = message class (4 bits, priority order) + node (7 bits).
//! 2. [`messages`]: one postcard-encoded type per class ([`Message`]).
//! 3. [`transport`]: any message up to 65,535 bytes over 8-byte classic CAN frames:
//!    single-frame fast path with CRC-8, multi-frame with 7-bit sequence numbers,
//!    flow control windows for bulk data, end-to-end CRC-32, timeouts.
//! 4. [`bulk`]: plan and firmware upload sessions (begin, chunks, commit, ack/nack).
//! 5. [`plan`]: the versioned plan format; [`trajectory`]: the per-board parts split
//!    from it (arm joint trajectories for the ARC boards, the hand trajectory for the
//!    tendon controller), which is what the boards are uploaded. Both are formats of
//!    [`content`] (content kinds and magics, schema hash, the shared in-place reader
//!    and encoder); `plan` depends on `content` alone, `trajectory` on `content` and
//!    `plan` (it derives the parts from a whole plan: `Plan::split`).
//!    [`interpolation`] says how boards move between the steps (the spline of the arm
//!    trajectories, linear steps of the hand), which the limit checks evaluate.
//! 6. [`endpoint`]: which message answers which request (parameter access, bulk
//!    sessions, NMT confirmed by the heartbeat).
//! 7. [`auth`]: signed uploads (Ed25519 trailer over domain tag, target, node,
//!    counter and payload); boards accept only content sealed with their key.
//!
//! [`frame`] is a concrete classic CAN frame ([`frame::CanFrame`], an
//! `embedded_can::Frame`) for the buses the workspace implements itself.
//!
//! [`bittiming`] computes frame lengths on the wire (exact and worst-case stuffing) for
//! bus time and load figures.
//!
//! ## Identifier map
//!
//! `id = class << 7 | node`; lower ids win arbitration. `n` = node id (1..=127; 0 in
//! a host-to-node class = all nodes).
//!
//! | ids            | class            | direction     | payload                        | transport |
//! |----------------|------------------|---------------|--------------------------------|-----------|
//! | `0x000 + n`    | `EmergencyStop`  | host or node  | [`EmergencyStop`]              | single    |
//! | `0x080`        | `Sync`           | host -> all   | [`Sync`]                       | single    |
//! | `0x100 + n`    | `Nmt`            | host -> node  | [`NmtCommand`]                 | single    |
//! | `0x180 + n`    | `Heartbeat`      | node -> host  | [`Heartbeat`]                  | single*   |
//! | `0x200 + n`    | `Setpoint`       | host -> node  | [`Setpoint`]                   | stream    |
//! | `0x280 + n`    | `Telemetry`      | node -> host  | [`Telemetry`]                  | stream    |
//! | `0x300 + n`    | `ExecCommand`    | host -> node  | [`ExecCommand`]                | single    |
//! | `0x380 + n`    | `ExecStatus`     | node -> host  | [`ExecStatus`]                 | stream    |
//! | `0x400 + n`    | `ParamRequest`   | host -> node  | [`ParamRequest`]               | stream    |
//! | `0x480 + n`    | `ParamResponse`  | node -> host  | [`ParamResponse`]              | stream    |
//! | `0x500 + n`    | `BulkToNode`     | host -> node  | [`BulkRequest`]                | flow-controlled |
//! | `0x580 + n`    | `BulkFromNode`   | node -> host  | [`BulkResponse`], flow control | single*   |
//! | `0x700 + n`    | `Boot`           | node -> host  | [`Boot`]                       | single    |
//!
//! `0x600..=0x6FF` ([`id::DIAGNOSTIC_IDS`]) belongs to board diagnostics (the QEMU
//! board's echo, `0x600 + n` answered on `0x680 + n`); `0x780..=0x7FF`
//! ([`id::TOOL_IDS`]) is left to tools and tests: no board sends or answers it.
//! "single" messages always fit one frame; "single*" fit one frame in normal operation
//! (a heartbeat takes two once its encoding passes 6 bytes: uptime from 128 s with a
//! fault code of bit 7 or above set, or from 4.5 hours; a nack with `OutOfLimits` takes
//! two or three); "stream" messages take one to four frames without flow control.
//!
//! ## Example
//! ```
//! use protocol::{FrameId, Message, MessageClass, NodeId, messages::Heartbeat};
//! use protocol::messages::{DriveState, Faults, NodeState, UploadTrust};
//! use protocol::transport::{Mode, Reassembler, Segmenter};
//!
//! let hb = Message::Heartbeat(Heartbeat {
//!     state: NodeState::Operational,
//!     drive: DriveState::Enabled,
//!     uptime_s: 42,
//!     faults: Faults::NONE,
//!     trust: UploadTrust::Provisioned,
//! });
//! let mut buf = [0u8; 32];
//! let bytes = hb.encode(&mut buf).unwrap();
//! let mut tx = Segmenter::new(bytes, Mode::Stream).unwrap();
//! let frame = tx.poll_frame(0).unwrap().unwrap(); // one frame: 8 data bytes or fewer
//! let id = FrameId::new(MessageClass::Heartbeat, NodeId::new(5).unwrap());
//! assert_eq!(id.standard_id().as_raw(), 0x185);
//!
//! let mut rx = Reassembler::<64>::new();
//! let len = rx.push(frame.as_slice(), 0).unwrap().unwrap();
//! let decoded = Message::decode(MessageClass::Heartbeat, &rx.message()[..len]).unwrap();
//! assert_eq!(decoded, hb);
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

pub mod auth;
#[cfg(feature = "can")]
pub mod bittiming;
pub mod bulk;
pub mod content;
pub mod crc;
pub mod endpoint;
#[cfg(feature = "can")]
pub mod frame;
pub mod id;
pub mod interpolation;
pub mod messages;
pub mod plan;
pub mod trajectory;
pub mod transport;

pub use id::{FrameId, MessageClass, NodeId};
pub use messages::{
    Boot, BulkRequest, BulkResponse, EmergencyStop, ExecCommand, ExecStatus, Heartbeat, Message,
    NmtCommand, ParamRequest, ParamResponse, Setpoint, Sync, Telemetry,
};
