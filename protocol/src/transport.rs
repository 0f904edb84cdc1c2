//! Transport of one message of up to 65,535 bytes over classic 8-byte CAN frames.
//!
//! Sans-IO: [`Segmenter`] turns a message into frame payloads and [`Reassembler`]
//! turns frame payloads back into the message; the caller moves frames and supplies
//! the time (`now_us`). Neither allocates nor panics on any input.
//!
//! The first data byte of every frame is the protocol control information (PCI):
//!
//! | PCI byte      | frame              | rest of the frame                                  |
//! |---------------|--------------------|----------------------------------------------------|
//! | `0x01..=0x06` | single (SF)        | `len` message bytes, then CRC-8 of PCI + message   |
//! | `0x10 \| fc`  | first (FF)         | message length u16 LE, first 5 payload bytes       |
//! | `0x20 \| st`  | flow control (FC)  | window (frames until next FC, 0 = no limit), next sequence |
//! | `0x30`        | sender abort       | -                                                  |
//! | `0x80 \| seq` | consecutive (CF)   | up to 7 payload bytes                              |
//!
//! **Padding**: a receiver takes the lengths from the PCI (and the first frame's
//! length field) and ignores any bytes after them, so a single frame, a flow control
//! frame or the last consecutive frame padded to 8 bytes (common CAN and ISO-TP
//! practice, any pad value) reads the same as the exact one. This crate's senders never
//! pad. A first frame is always 8 bytes.
//!
//! The *payload* of a multi-frame transfer is the message followed by its CRC-32
//! (ISO-HDLC, little endian), so a transfer of `L` message bytes takes
//! `1 + ceil((L + 4 - 5) / 7)` frames. Sequence numbers count consecutive frames
//! 1, 2, ... modulo 128. `fc` = 1 asks the receiver for flow control: the sender sends
//! the FF, waits for an FC "continue" with a window of `w` frames, sends `w` CFs, waits
//! again. `fc` = 0 is a stream (telemetry-like messages): all frames back to back.
//! FC status `st`: 0 continue, 1 wait, 2 overflow (message too large), 3 abort.
//! A single frame relies on its CRC-8 (every single-bit error of a single frame is
//! detected), a multi-frame transfer on the CRC-32; the receiver never delivers a
//! message whose check fails. The CRC-8 is the weak point: a corrupted frame of
//! another kind that reads as a single frame (a consecutive frame whose sequence bit 7
//! flipped, or a flow-controlled first frame whose bit 4 flipped) passes it with
//! probability 1/256, so corruption that CAN's own CRC-15 missed can, that rarely,
//! deliver a wrong single-frame message (measured in `tests/properties.rs`). Accepting
//! padding widens this a little: a frame longer than its single-frame length is no
//! longer refused for its length, so every such corrupted frame with a PCI of 1..=6
//! reaches the CRC-8 check, where before only the one of exactly the right length did. Bulk content is covered by the CRC-32 of its transfer and
//! the upload's CRC-32 and signature.

use crate::crc::{crc8, crc32};

/// Largest message in one single frame.
pub const SF_MAX: usize = 6;
/// Largest message the transport can carry (u16 length field).
pub const MESSAGE_MAX: usize = u16::MAX as usize;
/// Bytes of CRC-32 appended to a multi-frame message.
pub const CRC_LEN: usize = 4;
/// Payload bytes carried by a first frame.
pub const FF_DATA: usize = 5;
/// Payload bytes carried by a consecutive frame.
pub const CF_DATA: usize = 7;

const PCI_FF: u8 = 0x10;
const PCI_FC: u8 = 0x20;
const PCI_ABORT: u8 = 0x30;
const PCI_CF: u8 = 0x80;

/// Number of frames a message of `len` bytes takes.
pub const fn frames_for(len: usize) -> usize {
    if len <= SF_MAX {
        1
    } else {
        1 + (len + CRC_LEN - FF_DATA).div_ceil(CF_DATA)
    }
}

/// The data bytes of one CAN frame (0..=8).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameData {
    bytes: [u8; 8],
    len: u8,
}

impl FrameData {
    fn new(src: &[u8]) -> Self {
        let mut bytes = [0; 8];
        let len = src.len().min(8);
        bytes[..len].copy_from_slice(&src[..len]);
        FrameData {
            bytes,
            len: len as u8,
        }
    }

    /// Copy a frame's data field; `None` when longer than 8 bytes.
    pub fn from_slice(src: &[u8]) -> Option<Self> {
        (src.len() <= 8).then(|| FrameData::new(src))
    }

    /// The data bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }

    /// Build a CAN data frame with identifier `id`.
    #[cfg(feature = "can")]
    pub fn to_frame<F: embedded_can::Frame>(&self, id: impl Into<embedded_can::Id>) -> Option<F> {
        F::new(id, self.as_slice())
    }
}

/// What kind of transport frame a data field is (cheap demultiplexing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameKind {
    /// Single frame.
    Single,
    /// First frame of a multi-frame transfer.
    First,
    /// Consecutive frame.
    Consecutive,
    /// Flow control (for the sender of a transfer).
    FlowControl,
    /// Sender abort.
    Abort,
    /// Not a transport frame.
    Invalid,
}

/// Classify a frame's data field by its PCI byte.
pub fn frame_kind(data: &[u8]) -> FrameKind {
    match data.first() {
        None => FrameKind::Invalid,
        Some(&pci) if pci & PCI_CF != 0 => FrameKind::Consecutive,
        Some(&pci) => match pci & 0xF0 {
            0x00 if (1..=SF_MAX as u8).contains(&pci) => FrameKind::Single,
            PCI_FF => FrameKind::First,
            PCI_FC => FrameKind::FlowControl,
            PCI_ABORT => FrameKind::Abort,
            _ => FrameKind::Invalid,
        },
    }
}

/// Flow control status sent by a receiver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowStatus {
    /// Send `window` more frames (0 = all remaining).
    Continue {
        /// Frames allowed before the next flow control.
        window: u8,
    },
    /// Not ready: keep waiting (restarts the sender's timeout).
    Wait,
    /// The message does not fit the receiver's buffer.
    Overflow,
    /// The receiver dropped the transfer (after an error).
    Abort,
}

impl FlowStatus {
    /// Encode as a flow control frame; `next_seq` is the sequence the receiver expects.
    pub fn to_frame_data(self, next_seq: u8) -> FrameData {
        let (st, window) = match self {
            FlowStatus::Continue { window } => (0, window),
            FlowStatus::Wait => (1, 0),
            FlowStatus::Overflow => (2, 0),
            FlowStatus::Abort => (3, 0),
        };
        FrameData::new(&[PCI_FC | st, window, next_seq])
    }

    /// Decode a flow control frame.
    pub fn from_frame_data(data: &[u8]) -> Option<Self> {
        if data.len() < 3 || data[0] & 0xF0 != PCI_FC {
            return None;
        }
        Some(match data[0] & 0x0F {
            0 => FlowStatus::Continue { window: data[1] },
            1 => FlowStatus::Wait,
            2 => FlowStatus::Overflow,
            3 => FlowStatus::Abort,
            _ => return None,
        })
    }
}

/// Transfer mode of a multi-frame message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Receiver paces the sender with flow control frames (bulk transfers).
    FlowControlled,
    /// All frames back to back (short node-to-host messages).
    Stream,
}

/// Errors of the sending side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxError {
    /// Empty message or longer than [`MESSAGE_MAX`].
    BadLength,
    /// No flow control within the timeout.
    TimedOut,
    /// The receiver's buffer is too small for the message.
    RemoteOverflow,
    /// The receiver aborted the transfer.
    RemoteAbort,
    /// A flow control frame that makes no sense now.
    UnexpectedFlowControl,
}

impl core::fmt::Display for TxError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            TxError::BadLength => "message empty or longer than 65535 bytes",
            TxError::TimedOut => "no flow control from the receiver in time",
            TxError::RemoteOverflow => "message larger than the receiver's buffer",
            TxError::RemoteAbort => "receiver aborted the transfer",
            TxError::UnexpectedFlowControl => "unexpected flow control frame",
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TxState {
    SendFirst,
    /// Waiting for flow control since the given time.
    AwaitFlow(u64),
    /// Frames allowed before the next flow control (`None` = unlimited).
    Sending(Option<u8>),
    Done,
    Failed(TxError),
}

/// Splits one message into frames.
#[derive(Debug)]
pub struct Segmenter<'m> {
    message: &'m [u8],
    crc: [u8; CRC_LEN],
    mode: Mode,
    /// Payload bytes (message + CRC) already sent.
    sent: usize,
    seq: u8,
    state: TxState,
    timeout_us: u64,
}

impl<'m> Segmenter<'m> {
    /// Default time a flow-controlled sender waits for flow control.
    pub const DEFAULT_TIMEOUT_US: u64 = 200_000;

    /// Prepare `message` for sending. Messages of up to [`SF_MAX`] bytes go as one
    /// single frame whatever the mode.
    pub fn new(message: &'m [u8], mode: Mode) -> Result<Self, TxError> {
        if message.is_empty() || message.len() > MESSAGE_MAX {
            return Err(TxError::BadLength);
        }
        Ok(Segmenter {
            message,
            crc: crc32(message).to_le_bytes(),
            mode,
            sent: 0,
            seq: 0,
            state: TxState::SendFirst,
            timeout_us: Self::DEFAULT_TIMEOUT_US,
        })
    }

    /// Change the flow control timeout.
    pub fn with_timeout_us(mut self, timeout_us: u64) -> Self {
        self.timeout_us = timeout_us;
        self
    }

    fn payload_len(&self) -> usize {
        self.message.len() + CRC_LEN
    }

    /// Copy payload bytes (message, then CRC) from `from` into `out`; returns the count.
    fn fill(&self, from: usize, out: &mut [u8]) -> usize {
        let n = out.len().min(self.payload_len() - from);
        let m = self.message.len();
        let mut k = 0;
        if from < m {
            k = (m - from).min(n);
            out[..k].copy_from_slice(&self.message[from..from + k]);
        }
        if k < n {
            let c0 = from + k - m;
            out[k..n].copy_from_slice(&self.crc[c0..c0 + n - k]);
        }
        n
    }

    /// All frames sent.
    pub fn is_done(&self) -> bool {
        self.state == TxState::Done
    }

    /// The next frame to transmit, `Ok(None)` while waiting for flow control or when done.
    pub fn poll_frame(&mut self, now_us: u64) -> Result<Option<FrameData>, TxError> {
        match self.state {
            TxState::Done => Ok(None),
            TxState::Failed(e) => Err(e),
            TxState::AwaitFlow(since) => {
                if now_us.saturating_sub(since) > self.timeout_us {
                    self.state = TxState::Failed(TxError::TimedOut);
                    Err(TxError::TimedOut)
                } else {
                    Ok(None)
                }
            }
            TxState::SendFirst => {
                let len = self.message.len();
                if len <= SF_MAX {
                    let mut buf = [0u8; 8];
                    buf[0] = len as u8;
                    buf[1..=len].copy_from_slice(self.message);
                    buf[len + 1] = crc8(&buf[..=len]);
                    self.state = TxState::Done;
                    return Ok(Some(FrameData::new(&buf[..len + 2])));
                }
                let mut buf = [0u8; 8];
                let fc = matches!(self.mode, Mode::FlowControlled) as u8;
                buf[0] = PCI_FF | fc;
                buf[1..3].copy_from_slice(&(len as u16).to_le_bytes());
                self.sent = self.fill(0, &mut buf[3..8]);
                self.state = match self.mode {
                    Mode::FlowControlled => TxState::AwaitFlow(now_us),
                    Mode::Stream => TxState::Sending(None),
                };
                Ok(Some(FrameData::new(&buf)))
            }
            TxState::Sending(credit) => {
                let mut buf = [0u8; 8];
                self.seq = (self.seq + 1) & 0x7F;
                buf[0] = PCI_CF | self.seq;
                let n = self.fill(self.sent, &mut buf[1..8]);
                self.sent += n;
                self.state = if self.sent == self.payload_len() {
                    TxState::Done
                } else {
                    match credit {
                        None => TxState::Sending(None),
                        Some(1) => TxState::AwaitFlow(now_us),
                        Some(c) => TxState::Sending(Some(c - 1)),
                    }
                };
                Ok(Some(FrameData::new(&buf[..1 + n])))
            }
        }
    }

    /// Feed a flow control frame from the receiver.
    pub fn on_flow_control(&mut self, data: &[u8], now_us: u64) -> Result<(), TxError> {
        let status = FlowStatus::from_frame_data(data).ok_or(TxError::UnexpectedFlowControl)?;
        let TxState::AwaitFlow(_) = self.state else {
            // A late or duplicated FC while sending is harmless; while done too.
            return match (self.state, status) {
                (TxState::Failed(e), _) => Err(e),
                (_, FlowStatus::Abort) | (_, FlowStatus::Overflow) if !self.is_done() => {
                    let e = if status == FlowStatus::Overflow {
                        TxError::RemoteOverflow
                    } else {
                        TxError::RemoteAbort
                    };
                    self.state = TxState::Failed(e);
                    Err(e)
                }
                _ => Ok(()),
            };
        };
        match status {
            FlowStatus::Continue { window } => {
                self.state = TxState::Sending(if window == 0 { None } else { Some(window) });
                Ok(())
            }
            FlowStatus::Wait => {
                self.state = TxState::AwaitFlow(now_us);
                Ok(())
            }
            FlowStatus::Overflow => {
                self.state = TxState::Failed(TxError::RemoteOverflow);
                Err(TxError::RemoteOverflow)
            }
            FlowStatus::Abort => {
                self.state = TxState::Failed(TxError::RemoteAbort);
                Err(TxError::RemoteAbort)
            }
        }
    }

    /// A sender abort frame, to send when giving up on a transfer.
    pub fn abort_frame() -> FrameData {
        FrameData::new(&[PCI_ABORT])
    }
}

/// Errors of the receiving side. After any error the reassembler is idle again (or
/// already inside the transfer that a new first frame started).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxError {
    /// A frame whose PCI or length is not valid.
    Malformed,
    /// A consecutive frame with no transfer in progress.
    Unexpected,
    /// A consecutive frame out of sequence.
    OutOfOrder {
        /// Sequence number expected.
        expected: u8,
        /// Sequence number received.
        got: u8,
    },
    /// The previous consecutive frame again.
    Duplicate {
        /// Its sequence number.
        seq: u8,
    },
    /// A transfer was cut short: a new transfer started or the sender aborted.
    Truncated,
    /// The message is larger than the receive buffer.
    Oversized {
        /// Announced message length.
        len: u16,
    },
    /// The check sequence does not match: corrupted transfer.
    CrcMismatch,
    /// No frame for longer than the timeout in the middle of a transfer.
    TimedOut,
}

impl core::fmt::Display for RxError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RxError::Malformed => f.write_str("malformed transport frame"),
            RxError::Unexpected => f.write_str("consecutive frame without a transfer"),
            RxError::OutOfOrder { expected, got } => {
                write!(
                    f,
                    "frame out of order: expected sequence {expected}, got {got}"
                )
            }
            RxError::Duplicate { seq } => write!(f, "duplicate frame, sequence {seq}"),
            RxError::Truncated => f.write_str("transfer cut short"),
            RxError::Oversized { len } => write!(f, "message of {len} bytes exceeds the buffer"),
            RxError::CrcMismatch => f.write_str("check sequence mismatch"),
            RxError::TimedOut => f.write_str("transfer timed out"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for RxError {}
#[cfg(feature = "std")]
impl std::error::Error for TxError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RxState {
    Idle,
    Receiving {
        /// Message length announced by the first frame.
        len: usize,
        mode: Mode,
        /// Frames left in the current window (flow-controlled mode).
        window_left: u8,
    },
}

/// Reassembles messages of up to `N` bytes (plus CRC) from frames of one sender.
#[derive(Debug)]
pub struct Reassembler<const N: usize> {
    buf: [u8; N],
    /// Payload bytes received (message + CRC).
    received: usize,
    next_seq: u8,
    state: RxState,
    last_frame_us: u64,
    window: u8,
    timeout_us: u64,
    pending_flow: Option<FlowStatus>,
    delivered_len: usize,
    /// After a failed transfer: ignore its remaining consecutive frames.
    discarding: bool,
    truncated: u32,
}

impl<const N: usize> Default for Reassembler<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Reassembler<N> {
    /// Default window announced in flow control frames.
    pub const DEFAULT_WINDOW: u8 = 8;
    /// Default inter-frame timeout in a transfer.
    pub const DEFAULT_TIMEOUT_US: u64 = 200_000;

    /// An idle reassembler for messages up to `N - 4` bytes (the CRC-32 is buffered too).
    pub const fn new() -> Self {
        Reassembler {
            buf: [0; N],
            received: 0,
            next_seq: 1,
            state: RxState::Idle,
            last_frame_us: 0,
            window: Self::DEFAULT_WINDOW,
            timeout_us: Self::DEFAULT_TIMEOUT_US,
            pending_flow: None,
            delivered_len: 0,
            discarding: false,
            truncated: 0,
        }
    }

    /// Set the window announced to flow-controlled senders (0 = unlimited).
    pub fn set_window(&mut self, window: u8) {
        self.window = window;
    }

    /// Set the inter-frame timeout.
    pub fn set_timeout_us(&mut self, timeout_us: u64) {
        self.timeout_us = timeout_us;
    }

    /// Largest message this reassembler accepts.
    pub const fn capacity(&self) -> usize {
        N.saturating_sub(CRC_LEN)
    }

    /// Transfers cut short by a new transfer from the same sender (reported as
    /// [`RxError::Truncated`] when a first frame interrupts, counted silently when a
    /// single frame does).
    pub fn truncated_count(&self) -> u32 {
        self.truncated
    }

    /// Whether a multi-frame transfer is in progress.
    pub fn in_progress(&self) -> bool {
        self.state != RxState::Idle
    }

    /// Flow control frame to transmit to the sender, if any (call after every push).
    pub fn poll_transmit(&mut self) -> Option<FrameData> {
        self.pending_flow
            .take()
            .map(|st| st.to_frame_data(self.next_seq))
    }

    /// Drop a stale transfer. Call periodically; returns `TimedOut` once per stale transfer.
    pub fn poll_timeout(&mut self, now_us: u64) -> Result<(), RxError> {
        if self.in_progress() && now_us.saturating_sub(self.last_frame_us) > self.timeout_us {
            self.fail(false);
            return Err(RxError::TimedOut);
        }
        Ok(())
    }

    fn fail(&mut self, notify: bool) {
        if notify
            && matches!(
                self.state,
                RxState::Receiving {
                    mode: Mode::FlowControlled,
                    ..
                }
            )
        {
            self.pending_flow = Some(FlowStatus::Abort);
        }
        self.state = RxState::Idle;
        self.received = 0;
    }

    /// The last delivered message (valid until the next push).
    pub fn message(&self) -> &[u8] {
        &self.buf[..self.delivered_len]
    }

    /// Feed one frame's data. Returns `Ok(Some(len))` when a message of `len` bytes is
    /// complete and verified (read it with [`Reassembler::message`]), `Ok(None)` when
    /// more frames are needed or the frame was a flow control frame (not for us).
    pub fn push(&mut self, data: &[u8], now_us: u64) -> Result<Option<usize>, RxError> {
        let kind = frame_kind(data);
        let result = match kind {
            FrameKind::Single => self.on_single(data),
            FrameKind::First => self.on_first(data, now_us),
            FrameKind::Consecutive => self.on_consecutive(data, now_us),
            FrameKind::Abort => {
                if self.in_progress() {
                    self.state = RxState::Idle;
                    self.received = 0;
                    Err(RxError::Truncated)
                } else {
                    Ok(None)
                }
            }
            FrameKind::FlowControl => Ok(None),
            FrameKind::Invalid => Err(RxError::Malformed),
        };
        if result.is_err() && kind == FrameKind::Consecutive && self.in_progress() {
            // Drop the rest of this transfer quietly: the error was reported once.
            self.fail(true);
            self.discarding = true;
        }
        result
    }

    fn on_single(&mut self, data: &[u8]) -> Result<Option<usize>, RxError> {
        let len = data[0] as usize;
        // A single frame in the middle of a transfer means the sender gave that
        // transfer up: count it as truncated, and deliver the (valid) single frame.
        if self.in_progress() {
            self.truncated += 1;
            self.fail(true);
        }
        self.discarding = false;
        // Bytes after the CRC-8 are padding (a frame padded to 8 bytes).
        if data.len() < len + 2 {
            return Err(RxError::Malformed);
        }
        if crc8(&data[..=len]) != data[len + 1] {
            return Err(RxError::CrcMismatch);
        }
        if len > N {
            return Err(RxError::Oversized { len: len as u16 });
        }
        self.buf[..len].copy_from_slice(&data[1..=len]);
        self.delivered_len = len;
        Ok(Some(len))
    }

    fn on_first(&mut self, data: &[u8], now_us: u64) -> Result<Option<usize>, RxError> {
        let interrupted = self.in_progress();
        self.fail(false);
        self.discarding = false;
        if data.len() != 8 {
            return Err(RxError::Malformed);
        }
        let flags = data[0] & 0x0F;
        if flags > 1 {
            return Err(RxError::Malformed);
        }
        let mode = if flags == 1 {
            Mode::FlowControlled
        } else {
            Mode::Stream
        };
        let len = u16::from_le_bytes([data[1], data[2]]) as usize;
        if len <= SF_MAX {
            return Err(RxError::Malformed);
        }
        if len + CRC_LEN > N {
            if mode == Mode::FlowControlled {
                self.pending_flow = Some(FlowStatus::Overflow);
            }
            return Err(RxError::Oversized { len: len as u16 });
        }
        self.buf[..FF_DATA].copy_from_slice(&data[3..8]);
        self.received = FF_DATA;
        self.next_seq = 1;
        self.last_frame_us = now_us;
        self.state = RxState::Receiving {
            len,
            mode,
            window_left: self.window,
        };
        if mode == Mode::FlowControlled {
            self.pending_flow = Some(FlowStatus::Continue {
                window: self.window,
            });
        }
        if interrupted {
            self.truncated += 1;
            Err(RxError::Truncated)
        } else {
            Ok(None)
        }
    }

    fn on_consecutive(&mut self, data: &[u8], now_us: u64) -> Result<Option<usize>, RxError> {
        let RxState::Receiving {
            len,
            mode,
            window_left,
        } = self.state
        else {
            return if self.discarding {
                Ok(None)
            } else {
                Err(RxError::Unexpected)
            };
        };
        let seq = data[0] & 0x7F;
        if seq != self.next_seq {
            let previous = self.next_seq.wrapping_sub(1) & 0x7F;
            return Err(if seq == previous {
                RxError::Duplicate { seq }
            } else {
                RxError::OutOfOrder {
                    expected: self.next_seq,
                    got: seq,
                }
            });
        }
        let total = len + CRC_LEN;
        let remaining = total - self.received;
        // Every CF but the last is full; the last carries what remains, and any bytes
        // after that are padding.
        let expected_n = remaining.min(CF_DATA);
        if data.len() - 1 < expected_n {
            return Err(RxError::Truncated);
        }
        let n = expected_n;
        self.buf[self.received..self.received + n].copy_from_slice(&data[1..=n]);
        self.received += n;
        self.next_seq = (self.next_seq + 1) & 0x7F;
        self.last_frame_us = now_us;
        if self.received == total {
            self.state = RxState::Idle;
            self.received = 0;
            let crc = u32::from_le_bytes([
                self.buf[len],
                self.buf[len + 1],
                self.buf[len + 2],
                self.buf[len + 3],
            ]);
            if crc32(&self.buf[..len]) != crc {
                if mode == Mode::FlowControlled {
                    self.pending_flow = Some(FlowStatus::Abort);
                }
                return Err(RxError::CrcMismatch);
            }
            self.delivered_len = len;
            return Ok(Some(len));
        }
        if mode == Mode::FlowControlled && self.window != 0 {
            let left = window_left.saturating_sub(1);
            if left == 0 {
                self.pending_flow = Some(FlowStatus::Continue {
                    window: self.window,
                });
                self.state = RxState::Receiving {
                    len,
                    mode,
                    window_left: self.window,
                };
            } else {
                self.state = RxState::Receiving {
                    len,
                    mode,
                    window_left: left,
                };
            }
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn send_all<const N: usize>(msg: &[u8], mode: Mode, rx: &mut Reassembler<N>) -> Vec<u8> {
        let mut tx = Segmenter::new(msg, mode).unwrap();
        let mut t = 0;
        let mut frames = 0;
        loop {
            t += 10;
            if let Some(fc) = rx.poll_transmit() {
                tx.on_flow_control(fc.as_slice(), t).unwrap();
            }
            match tx.poll_frame(t).unwrap() {
                Some(f) => {
                    frames += 1;
                    if let Some(len) = rx.push(f.as_slice(), t).unwrap() {
                        assert!(tx.is_done());
                        assert_eq!(frames, frames_for(msg.len()));
                        return rx.message()[..len].to_vec();
                    }
                }
                None => assert!(!tx.is_done(), "sender done before receiver"),
            }
        }
    }

    #[test]
    fn single_and_multi_frame_round_trip_in_both_modes() {
        let mut rx = Reassembler::<300>::new();
        for len in [1, 5, 6, 7, 8, 11, 12, 13, 100, 296] {
            let msg: Vec<u8> = (0..len).map(|i| (i * 7 + 3) as u8).collect();
            for mode in [Mode::Stream, Mode::FlowControlled] {
                assert_eq!(send_all(&msg, mode, &mut rx), msg, "len {len} {mode:?}");
            }
        }
    }

    #[test]
    fn frame_count_formula() {
        assert_eq!(frames_for(6), 1);
        // 7 bytes + 4 CRC = 11: FF carries 5, one CF 6.
        assert_eq!(frames_for(7), 2);
        assert_eq!(frames_for(8), 2);
        // 15 + 4 = 19: FF 5, CFs 7 + 7.
        assert_eq!(frames_for(15), 3);
        assert_eq!(frames_for(16), 4);
        assert_eq!(frames_for(22), 4);
        assert_eq!(frames_for(23), 5);
    }

    #[test]
    fn oversized_flow_controlled_transfer_gets_overflow() {
        let mut rx = Reassembler::<20>::new();
        let msg = [1u8; 40];
        let mut tx = Segmenter::new(&msg, Mode::FlowControlled).unwrap();
        let ff = tx.poll_frame(0).unwrap().unwrap();
        assert_eq!(
            rx.push(ff.as_slice(), 0),
            Err(RxError::Oversized { len: 40 })
        );
        let fc = rx.poll_transmit().unwrap();
        assert_eq!(
            tx.on_flow_control(fc.as_slice(), 1),
            Err(TxError::RemoteOverflow)
        );
    }

    #[test]
    fn sender_times_out_without_flow_control() {
        let msg = [1u8; 40];
        let mut tx = Segmenter::new(&msg, Mode::FlowControlled)
            .unwrap()
            .with_timeout_us(1000);
        assert!(tx.poll_frame(0).unwrap().is_some());
        assert_eq!(tx.poll_frame(500), Ok(None));
        assert_eq!(tx.poll_frame(1001), Err(TxError::TimedOut));
    }

    #[test]
    fn receiver_times_out_and_recovers() {
        let mut rx = Reassembler::<64>::new();
        let msg = [9u8; 30];
        let mut tx = Segmenter::new(&msg, Mode::Stream).unwrap();
        let ff = tx.poll_frame(0).unwrap().unwrap();
        rx.push(ff.as_slice(), 0).unwrap();
        assert_eq!(rx.poll_timeout(1_000_000), Err(RxError::TimedOut));
        assert!(!rx.in_progress());
        assert_eq!(send_all(&msg, Mode::Stream, &mut rx), msg);
    }

    #[test]
    fn duplicate_and_reordered_frames_are_rejected() {
        let msg: Vec<u8> = (0..40).collect();
        let mut tx = Segmenter::new(&msg, Mode::Stream).unwrap();
        let frames: Vec<FrameData> = std::iter::from_fn(|| tx.poll_frame(0).unwrap()).collect();
        let mut rx = Reassembler::<64>::new();
        rx.push(frames[0].as_slice(), 0).unwrap();
        rx.push(frames[1].as_slice(), 0).unwrap();
        assert_eq!(
            rx.push(frames[1].as_slice(), 0),
            Err(RxError::Duplicate { seq: 1 })
        );
        let mut rx = Reassembler::<64>::new();
        rx.push(frames[0].as_slice(), 0).unwrap();
        assert_eq!(
            rx.push(frames[2].as_slice(), 0),
            Err(RxError::OutOfOrder {
                expected: 1,
                got: 2
            })
        );
        assert!(!rx.in_progress());
    }

    #[test]
    fn corrupted_payload_fails_crc() {
        let msg: Vec<u8> = (0..40).collect();
        let mut tx = Segmenter::new(&msg, Mode::Stream).unwrap();
        let mut rx = Reassembler::<64>::new();
        let mut result = Ok(None);
        let mut i = 0;
        while let Some(f) = tx.poll_frame(0).unwrap() {
            let mut d = f.as_slice().to_vec();
            if i == 3 {
                d[4] ^= 0x10;
            }
            i += 1;
            result = rx.push(&d, 0);
        }
        assert_eq!(result, Err(RxError::CrcMismatch));
        let mut sf = Segmenter::new(&[1, 2, 3], Mode::Stream)
            .unwrap()
            .poll_frame(0)
            .unwrap()
            .unwrap()
            .as_slice()
            .to_vec();
        sf[2] ^= 1;
        assert_eq!(rx.push(&sf, 0), Err(RxError::CrcMismatch));
    }
}
