//! The node's side of an upload: one state machine ([`BulkSession`]) over the storage
//! that takes the bytes ([`BulkSink`]).

use crate::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

/// Where the bytes of an upload go and what its commit verifies: the storage side
/// of a [`BulkSession`]. The session keeps the transfer (announced length and
/// CRC-32, bytes received) and answers every request; the sink is called only for
/// what it must do:
///
/// - [`begin`](Self::begin) for a `Begin` of the session's target (the session has
///   dropped any previous transfer);
/// - [`write`](Self::write) for the next bytes of the transfer, `offset` being
///   exactly the bytes received so far and `offset + data.len()` within the
///   announced length (retransmissions of bytes already stored are acked without
///   it);
/// - [`commit`](Self::commit) once all bytes arrived;
/// - [`abort`](Self::abort) and [`activate`](Self::activate).
///
/// An error from `begin`, `write` or `commit` ends the transfer: the session nacks
/// with the sink's reason and `next_offset` 0, and the sender starts over from
/// `Begin` (or gives up, as the reason says).
///
/// Implementations: [`BulkReceiver`](super::BulkReceiver) (RAM, two slots: a staging slot that becomes
/// current at commit) and the bootloader's `FirmwareReceiver` (the inactive flash
/// slot, erased ahead and programmed as the chunks come).
pub trait BulkSink {
    /// The `next_offset` of the ack to a `Commit` repeated after a successful one
    /// (its ack was lost): `false`, 0 (the offset of no transfer, what
    /// [`BulkReceiver`](super::BulkReceiver) answers), `true`, the committed length (the flash
    /// receiver's answer). The host ends the upload on either.
    const REPEATED_COMMIT_ACKS_LEN: bool = false;
    /// The order of the two refusals of a chunk that neither continues the transfer
    /// nor fits it: `false`, [`NackReason::Overrun`] (the length is checked first,
    /// [`BulkReceiver`](super::BulkReceiver)); `true`, [`NackReason::BadOffset`] (the flash receiver).
    const OFFSET_CHECKED_FIRST: bool = false;
    /// Prepare to store `total_len` bytes (a `Begin`): refuse with the reason
    /// ([`NackReason::TooLarge`], [`NackReason::WrongState`], ...).
    fn begin(&mut self, total_len: u32) -> Result<(), NackReason>;
    /// Store `data` at `offset` of the content.
    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), NackReason>;
    /// All `total_len` bytes are stored: verify them against `crc32` (and whatever
    /// else this sink requires) and make them current, or refuse with the reason
    /// leaving the current content as it was.
    fn commit(&mut self, total_len: u32, crc32: u32) -> Result<(), NackReason>;
    /// The transfer in progress is dropped (an `Abort`).
    fn abort(&mut self) {}
    /// An `Activate` of committed firmware (the session has checked that its target
    /// is [`BulkTarget::Firmware`]): `Ok` when there is something to activate.
    fn activate(&mut self) -> Result<(), NackReason>;
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Transfer {
    total_len: u32,
    crc32: u32,
    received: u32,
}

/// The receiving side of upload sessions for one target, over any [`BulkSink`]:
/// `Begin` opens a transfer, `Chunk`s must continue it, `Commit` hands it to the
/// sink once complete, `Abort` drops it; every request gets an `Ack` or a `Nack`
/// carrying the offset the sender continues from. Requests repeated because their
/// ack was lost are answered again without effect: a chunk already received is
/// acked again, and so is a `Commit` right after a successful one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkSession {
    target: BulkTarget,
    transfer: Option<Transfer>,
    /// Length of the content the last request committed (a repeated `Commit` is
    /// acked again).
    just_committed: Option<u32>,
}

impl BulkSession {
    /// A session receiving `target` content.
    pub const fn new(target: BulkTarget) -> Self {
        BulkSession {
            target,
            transfer: None,
            just_committed: None,
        }
    }

    /// The target this session receives.
    pub fn target(&self) -> BulkTarget {
        self.target
    }

    /// Whether a transfer is open.
    pub fn in_progress(&self) -> bool {
        self.transfer.is_some()
    }

    /// Bytes of the open transfer received so far.
    pub fn received(&self) -> Option<u32> {
        self.transfer.map(|t| t.received)
    }

    fn next_offset(&self) -> u32 {
        self.received().unwrap_or(0)
    }

    fn nack(&self, reason: NackReason) -> BulkResponse {
        BulkResponse::Nack {
            reason,
            next_offset: self.next_offset(),
        }
    }

    fn ack(&self, stage: BulkStage) -> BulkResponse {
        BulkResponse::Ack {
            stage,
            next_offset: self.next_offset(),
        }
    }

    /// End the transfer because the sink refused: nack with offset 0.
    fn fail(&mut self, reason: NackReason) -> BulkResponse {
        self.transfer = None;
        self.nack(reason)
    }

    /// Handle one request with `sink` as the storage and return the response to
    /// send.
    pub fn handle<S: BulkSink>(&mut self, sink: &mut S, request: &BulkRequest<'_>) -> BulkResponse {
        let just_committed = self.just_committed.take();
        match *request {
            BulkRequest::Begin {
                target,
                total_len,
                crc32,
            } => {
                if target != self.target {
                    return self.nack(NackReason::BadTarget);
                }
                // Only the same upload may start again (its Begin's ack was lost): a
                // Begin is not authenticated, so another one must not take over.
                if let Some(open) = self.transfer
                    && (open.total_len, open.crc32) != (total_len, crc32)
                {
                    return self.nack(NackReason::Busy);
                }
                self.transfer = None;
                if let Err(reason) = sink.begin(total_len) {
                    return self.fail(reason);
                }
                self.transfer = Some(Transfer {
                    total_len,
                    crc32,
                    received: 0,
                });
                self.ack(BulkStage::Begun)
            }
            BulkRequest::Chunk { offset, data } => {
                let Some(mut t) = self.transfer else {
                    return self.nack(NackReason::NoTransfer);
                };
                let end = offset as u64 + data.len() as u64;
                if end <= t.received as u64 && offset < t.received {
                    // A retransmission of a chunk we already have: its ack was lost.
                    return self.ack(BulkStage::Receiving);
                }
                let overrun = end > t.total_len as u64;
                let bad_offset = offset != t.received;
                match (S::OFFSET_CHECKED_FIRST, overrun, bad_offset) {
                    (true, _, true) | (false, false, true) => {
                        return self.nack(NackReason::BadOffset);
                    }
                    (_, true, _) => return self.nack(NackReason::Overrun),
                    _ => {}
                }
                if let Err(reason) = sink.write(offset, data) {
                    return self.fail(reason);
                }
                // `end` is within `total_len`, a u32.
                t.received = end as u32;
                self.transfer = Some(t);
                self.ack(BulkStage::Receiving)
            }
            BulkRequest::Commit => {
                let Some(t) = self.transfer else {
                    if let Some(len) = just_committed {
                        self.just_committed = Some(len);
                        return BulkResponse::Ack {
                            stage: BulkStage::Committed,
                            next_offset: if S::REPEATED_COMMIT_ACKS_LEN { len } else { 0 },
                        };
                    }
                    return self.nack(NackReason::NoTransfer);
                };
                if t.received != t.total_len {
                    return self.nack(NackReason::Incomplete);
                }
                if let Err(reason) = sink.commit(t.total_len, t.crc32) {
                    return self.fail(reason);
                }
                self.transfer = None;
                self.just_committed = Some(t.total_len);
                BulkResponse::Ack {
                    stage: BulkStage::Committed,
                    next_offset: t.total_len,
                }
            }
            BulkRequest::Activate => {
                if self.target != BulkTarget::Firmware {
                    return self.nack(NackReason::BadTarget);
                }
                match sink.activate() {
                    Ok(()) => self.ack(BulkStage::Activating),
                    Err(reason) => self.nack(reason),
                }
            }
            BulkRequest::Abort => {
                self.transfer = None;
                sink.abort();
                self.ack(BulkStage::Aborted)
            }
        }
    }
}
