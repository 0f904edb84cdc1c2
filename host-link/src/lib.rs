//! # host-link: the host side of the protocol over any `embedded_can::nb::Can` bus
//!
//! [`HostLink`] sends messages to nodes, reassembles what every node sends (one
//! reassembler per class and node), and runs plan/firmware uploads with
//! [`protocol::bulk::BulkSender`] over flow-controlled transfers, retrying chunks that
//! the bus lost or corrupted. It works on SocketCAN (`socketcan::CanSocket` in
//! non-blocking mode) and on the in-memory `virtual-can` bus alike. Time comes from a
//! [`Clock`]; on a simulated bus the caller's `idle` closure steps the simulated nodes
//! and advances simulated time, so runs are deterministic.
//!
//! On top of it: [`client`] (requests resent until answered, parameter access, NMT
//! confirmed by heartbeats), [`sync`] (the host's sync schedule) and [`socket`]
//! (opening SocketCAN).

pub mod client;
pub mod socket;
pub mod sync;

pub use client::{Exchange, Polled, Retry};
pub use sync::SyncSchedule;

use std::collections::{HashMap, VecDeque};
use std::time::Instant;

use embedded_can::Frame;
use protocol::bittiming::frame_bits_exact;
use protocol::bulk::{BulkError, BulkSender, BulkStats};
use protocol::messages::{BulkResponse, BulkTarget, CodecError, NackReason};
use protocol::transport::{
    FrameData, FrameKind, Mode, Reassembler, Segmenter, TxError, frame_kind,
};
use protocol::{FrameId, Message, MessageClass, NodeId};

/// Source of time in microseconds.
pub trait Clock {
    /// Current time, microseconds (monotonic).
    fn now_us(&mut self) -> u64;
}

/// Wall-clock time since creation.
#[derive(Debug)]
pub struct SystemClock(Instant);

impl Default for SystemClock {
    fn default() -> Self {
        SystemClock(Instant::now())
    }
}

impl Clock for SystemClock {
    fn now_us(&mut self) -> u64 {
        self.0.elapsed().as_micros() as u64
    }
}

/// Simulated time: every reading advances it by `step_us`.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    /// Current time.
    pub now_us: u64,
    /// Advance per reading.
    pub step_us: u64,
}

impl Clock for SimClock {
    fn now_us(&mut self) -> u64 {
        self.now_us += self.step_us;
        self.now_us
    }
}

/// Errors of the host link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The CAN device refused a frame.
    #[error("CAN transmit failed: {0}")]
    Transmit(String),
    /// Encoding a message failed.
    #[error("encoding failed: {0}")]
    Codec(#[from] CodecError),
    /// A transfer failed at the transport layer.
    #[error("transfer to node {node} failed: {error}")]
    Transport {
        /// Destination node.
        node: u8,
        /// What failed.
        error: TxError,
    },
    /// An upload failed.
    #[error("upload to node {node} failed: {error}")]
    Upload {
        /// Destination node.
        node: u8,
        /// What failed.
        error: BulkError,
    },
    /// No answer in time.
    #[error("timed out waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: &'static str,
    },
}

impl LinkError {
    /// Why the node refused an upload (its nack), if that is what failed.
    pub fn refusal(&self) -> Option<NackReason> {
        match self {
            LinkError::Upload {
                error: BulkError::Rejected(reason),
                ..
            } => Some(*reason),
            _ => None,
        }
    }
}

/// A message received from a node, as bytes (decode with [`Received::message`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Received {
    /// Sending node (or addressed node for host classes seen on the bus).
    pub node: NodeId,
    /// Message class.
    pub class: MessageClass,
    /// Encoded payload.
    pub bytes: Vec<u8>,
    /// Time of the last frame, microseconds.
    pub at_us: u64,
}

impl Received {
    /// Decode the payload.
    pub fn message(&self) -> Result<Message<'_>, CodecError> {
        Message::decode(self.class, &self.bytes)
    }
}

/// Traffic counters of the link (both directions, as seen by the host).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames sent.
    pub tx_frames: u64,
    /// Data bytes of frames sent.
    pub tx_data_bytes: u64,
    /// Exact bits on the wire of frames sent (stuffing included).
    pub tx_bits: u64,
    /// Frames received.
    pub rx_frames: u64,
    /// Data bytes of frames received.
    pub rx_data_bytes: u64,
    /// Exact bits on the wire of frames received.
    pub rx_bits: u64,
    /// Transport errors while reassembling node messages.
    pub rx_transport_errors: u64,
    /// Frames that are not protocol frames.
    pub rx_foreign: u64,
    /// Messages dropped, oldest first, because the inbox held [`INBOX_CAPACITY`]
    /// unread ones (a flood), and flow-control frames dropped beyond
    /// [`FLOW_QUEUE_CAPACITY`] per node.
    pub rx_dropped: u64,
}

/// Result of an upload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UploadReport {
    /// Content bytes.
    pub bytes: usize,
    /// CRC-32 the node verified.
    pub crc32: u32,
    /// Session counters (requests, retries, restarts).
    pub bulk: BulkStats,
    /// Transfers that failed at the transport layer and were retried.
    pub transport_failures: u32,
    /// Duration, microseconds of the clock used.
    pub duration_us: u64,
}

/// What to upload where.
#[derive(Clone, Copy, Debug)]
pub struct Upload<'a> {
    /// Destination node.
    pub node: NodeId,
    /// What the content is.
    pub target: BulkTarget,
    /// The bytes.
    pub content: &'a [u8],
    /// Chunk size, bytes.
    pub chunk_len: usize,
}

/// Flow-controlled transfer receive capacity per node message (responses are small).
const RX_CAPACITY: usize = 4096;

/// Most unread messages the host keeps: at the bus's 1 Mbit/s about a second of
/// single-frame traffic. A flood beyond it pushes out the oldest (counted in
/// [`LinkStats::rx_dropped`]) instead of growing the host's memory without bound.
pub const INBOX_CAPACITY: usize = 8192;
/// Most unread flow-control frames kept per node (an upload needs one at a time).
pub const FLOW_QUEUE_CAPACITY: usize = 64;

/// Appends `item` to `queue`, dropping the oldest entry (counted in
/// [`LinkStats::rx_dropped`]) when it already holds `capacity`.
fn push_bounded<T>(queue: &mut VecDeque<T>, capacity: usize, item: T, stats: &mut LinkStats) {
    if queue.len() >= capacity {
        queue.pop_front();
        stats.rx_dropped += 1;
    }
    queue.push_back(item);
}

/// The host end of the bus.
pub struct HostLink<C: embedded_can::nb::Can> {
    can: C,
    reassemblers: HashMap<(MessageClass, NodeId), Box<Reassembler<RX_CAPACITY>>>,
    inbox: VecDeque<Received>,
    flow: HashMap<NodeId, VecDeque<FrameData>>,
    stats: LinkStats,
    /// Flow control wait before a transfer gives up, microseconds.
    pub flow_timeout_us: u64,
    /// Wait for a node's response to a bulk request before resending it, microseconds.
    pub response_timeout_us: u64,
    /// Consecutive failures of one bulk request before an upload gives up.
    pub max_failures: u32,
}

impl<C: embedded_can::nb::Can> HostLink<C> {
    /// Default flow control and response timeout: generous, because a node under
    /// emulation (or a loaded bus) answers late far more often than frames are lost.
    pub const DEFAULT_TIMEOUT_US: u64 = 500_000;

    /// A link over `can`.
    pub fn new(can: C) -> Self {
        HostLink {
            can,
            reassemblers: HashMap::new(),
            inbox: VecDeque::new(),
            flow: HashMap::new(),
            stats: LinkStats::default(),
            flow_timeout_us: Self::DEFAULT_TIMEOUT_US,
            response_timeout_us: Self::DEFAULT_TIMEOUT_US,
            max_failures: 20,
        }
    }

    /// The most [`HostLink::stretch_timeouts`] multiplies the timeouts by.
    pub const PATIENCE_MAX: u64 = 10;

    /// Multiplies the flow-control and response timeouts by `time_scale` (clamped to
    /// `1..=PATIENCE_MAX`, so a dead board is still given up on within minutes) for
    /// boards whose clocks run that many times slow; returns the previous
    /// `(flow_timeout_us, response_timeout_us)` to restore afterwards.
    pub fn stretch_timeouts(&mut self, time_scale: u64) -> (u64, u64) {
        let previous = (self.flow_timeout_us, self.response_timeout_us);
        let patience = time_scale.clamp(1, Self::PATIENCE_MAX);
        self.flow_timeout_us = previous.0.saturating_mul(patience);
        self.response_timeout_us = previous.1.saturating_mul(patience);
        previous
    }

    /// Counters so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// The CAN device.
    pub fn can_mut(&mut self) -> &mut C {
        &mut self.can
    }

    fn transmit(&mut self, id: embedded_can::Id, data: &FrameData) -> Result<(), LinkError> {
        let frame = data
            .to_frame::<C::Frame>(id)
            .ok_or_else(|| LinkError::Transmit("frame construction failed".into()))?;
        // A full transmit buffer clears as the bus drains; give it a bounded while.
        for _ in 0..100_000 {
            match self.can.transmit(&frame) {
                Ok(_) => {
                    self.stats.tx_frames += 1;
                    self.stats.tx_data_bytes += data.as_slice().len() as u64;
                    self.stats.tx_bits += frame_bits_exact(id, data.as_slice()) as u64;
                    return Ok(());
                }
                Err(nb::Error::WouldBlock) => std::thread::yield_now(),
                Err(nb::Error::Other(e)) => return Err(LinkError::Transmit(format!("{e:?}"))),
            }
        }
        Err(LinkError::Transmit("transmit buffer stayed full".into()))
    }

    /// Send a small message (stream mode) to `node` (broadcast for node 0).
    pub fn send(&mut self, node: NodeId, message: &Message<'_>) -> Result<(), LinkError> {
        let mut buf = vec![0u8; 4096];
        let bytes = message.encode(&mut buf)?;
        let id = FrameId::new(message.class(), node).id();
        let mut seg =
            Segmenter::new(bytes, Mode::Stream).map_err(|error| LinkError::Transport {
                node: node.raw(),
                error,
            })?;
        while let Ok(Some(f)) = seg.poll_frame(0) {
            self.transmit(id, &f)?;
        }
        Ok(())
    }

    /// Receive every frame available now and reassemble node messages.
    pub fn pump(&mut self, now_us: u64) {
        while let Ok(frame) = self.can.receive() {
            self.stats.rx_frames += 1;
            self.stats.rx_data_bytes += frame.data().len() as u64;
            self.stats.rx_bits += frame_bits_exact(frame.id(), frame.data()) as u64;
            let Some(fid) = FrameId::parse(frame.id()) else {
                self.stats.rx_foreign += 1;
                continue;
            };
            if fid.class == MessageClass::BulkFromNode
                && frame_kind(frame.data()) == FrameKind::FlowControl
            {
                if let Some(fc) = FrameData::from_slice(frame.data()) {
                    let queue = self.flow.entry(fid.node).or_default();
                    push_bounded(queue, FLOW_QUEUE_CAPACITY, fc, &mut self.stats);
                }
                continue;
            }
            let rx = self
                .reassemblers
                .entry((fid.class, fid.node))
                .or_insert_with(|| Box::new(Reassembler::new()));
            match rx.push(frame.data(), now_us) {
                Ok(Some(len)) => {
                    let message = Received {
                        node: fid.node,
                        class: fid.class,
                        bytes: rx.message()[..len].to_vec(),
                        at_us: now_us,
                    };
                    push_bounded(&mut self.inbox, INBOX_CAPACITY, message, &mut self.stats);
                }
                Ok(None) => {}
                Err(_) => self.stats.rx_transport_errors += 1,
            }
        }
    }

    /// The next received message, if any.
    pub fn recv(&mut self) -> Option<Received> {
        self.inbox.pop_front()
    }

    /// Take the first received message matching `pred`, keeping the others.
    pub fn take_matching(&mut self, mut pred: impl FnMut(&Received) -> bool) -> Option<Received> {
        let i = self.inbox.iter().position(&mut pred)?;
        self.inbox.remove(i)
    }

    /// Wait until a message matching `pred` arrives, up to `timeout_us`.
    pub fn wait_for(
        &mut self,
        clock: &mut impl Clock,
        timeout_us: u64,
        idle: &mut impl FnMut(u64),
        mut pred: impl FnMut(&Received) -> bool,
    ) -> Option<Received> {
        let start = clock.now_us();
        loop {
            let now = clock.now_us();
            self.pump(now);
            if let Some(r) = self.take_matching(&mut pred) {
                return Some(r);
            }
            if now.saturating_sub(start) > timeout_us {
                return None;
            }
            idle(now);
        }
    }

    /// Send one message to `node` as a flow-controlled transfer.
    pub fn transfer(
        &mut self,
        node: NodeId,
        class: MessageClass,
        message: &[u8],
        clock: &mut impl Clock,
        idle: &mut impl FnMut(u64),
    ) -> Result<(), LinkError> {
        let id = FrameId::new(class, node).id();
        let err = |error| LinkError::Transport {
            node: node.raw(),
            error,
        };
        self.flow.remove(&node);
        let mut seg = Segmenter::new(message, Mode::FlowControlled)
            .map_err(err)?
            .with_timeout_us(self.flow_timeout_us);
        loop {
            let now = clock.now_us();
            match seg.poll_frame(now) {
                Ok(Some(f)) => self.transmit(id, &f)?,
                Ok(None) if seg.is_done() => return Ok(()),
                Ok(None) => {
                    idle(now);
                    self.pump(now);
                    if let Some(fc) = self.flow.get_mut(&node).and_then(VecDeque::pop_front) {
                        seg.on_flow_control(fc.as_slice(), now).map_err(err)?;
                    }
                }
                Err(e) => {
                    // Tell the receiver to drop what it has of this transfer.
                    let _ = self.transmit(id, &Segmenter::abort_frame());
                    return Err(err(e));
                }
            }
        }
    }

    /// Run `upload`, retrying lost or corrupted chunks; returns when the node
    /// acknowledged the verified commit. `progress` gets the acknowledged byte count.
    pub fn upload(
        &mut self,
        upload: Upload<'_>,
        clock: &mut impl Clock,
        idle: &mut impl FnMut(u64),
        mut progress: impl FnMut(usize),
    ) -> Result<UploadReport, LinkError> {
        let Upload {
            node,
            target,
            content,
            chunk_len,
        } = upload;
        let upload_err = |error| LinkError::Upload {
            node: node.raw(),
            error,
        };
        let start = clock.now_us();
        let mut sender = BulkSender::new(target, content, chunk_len)
            .map_err(upload_err)?
            .with_retry(self.response_timeout_us, self.max_failures);
        let mut transport_failures = 0;
        let mut buf = vec![0u8; chunk_len + protocol::messages::CHUNK_OVERHEAD + 64];
        let is_response = |r: &Received| r.node == node && r.class == MessageClass::BulkFromNode;
        while !sender.is_done() {
            let now = clock.now_us();
            if let Some(request) = sender.poll_request(now).map_err(upload_err)? {
                let bytes = Message::BulkRequest(request).encode(&mut buf)?;
                let len = bytes.len();
                let message = buf[..len].to_vec();
                if let Err(e) = self.transfer(node, MessageClass::BulkToNode, &message, clock, idle)
                {
                    match e {
                        LinkError::Transport { .. } => {
                            transport_failures += 1;
                            sender.on_transport_error().map_err(upload_err)?;
                            continue;
                        }
                        other => return Err(other),
                    }
                }
            }
            idle(now);
            self.pump(now);
            while let Some(r) = self.take_matching(is_response) {
                if let Ok(Message::BulkResponse(resp)) = r.message() {
                    sender.on_response(resp).map_err(upload_err)?;
                    progress(sender.acked_bytes());
                }
                if let Ok(Message::BulkResponse(BulkResponse::Nack { .. })) = r.message() {
                    // Give the node a moment before the retransmission.
                    idle(now);
                }
            }
        }
        Ok(UploadReport {
            bytes: content.len(),
            crc32: sender.crc32(),
            bulk: sender.stats(),
            transport_failures,
            duration_us: clock.now_us() - start,
        })
    }
}
