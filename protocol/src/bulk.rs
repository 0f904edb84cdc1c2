//! Bulk upload sessions (plans, firmware images) on top of the transport, sans-IO.
//!
//! The host's [`BulkSender`] sends `Begin { total_len, crc32 }`, then `Chunk`s in
//! order, then `Commit`, and waits for an `Ack` after each (stop and wait per chunk;
//! the transport paces the frames inside a chunk). The node's [`BulkReceiver`] writes
//! chunks into a staging slot and makes it current only when `Commit` finds the length,
//! the CRC-32 and the content check right, so a corrupted, truncated or aborted upload
//! never touches the content already stored. Retransmitted requests (after a lost
//! ack) are answered idempotently.
//!
//! The node side is one state machine, [`BulkSession`], over a [`BulkSink`] that
//! says where the bytes go and what commit verifies: [`BulkReceiver`] is the RAM
//! double buffer (plans), the bootloader's `FirmwareReceiver` the inactive flash
//! slot (firmware images).
//!
//! The content check can also strip a suffix: [`BulkReceiver::handle_with`] takes a
//! check that returns the payload length, so a signed upload (`payload || trailer`,
//! see [`crate::auth`]) is verified whole and [`BulkReceiver::current`] then gives
//! the payload alone, while [`Committed`] keeps the length and CRC-32 of the content
//! as uploaded (what the host reads back to verify its upload).

use crate::crc::CRC32;
use crate::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

/// A content check run at commit (e.g. plan header and schema validation).
pub type Validator = fn(&[u8]) -> Result<(), NackReason>;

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
/// Implementations: [`BulkReceiver`] (RAM, two slots: a staging slot that becomes
/// current at commit) and the bootloader's `FirmwareReceiver` (the inactive flash
/// slot, erased ahead and programmed as the chunks come).
pub trait BulkSink {
    /// The `next_offset` of the ack to a `Commit` repeated after a successful one
    /// (its ack was lost): `false`, 0 (the offset of no transfer, what
    /// [`BulkReceiver`] answers), `true`, the committed length (the flash
    /// receiver's answer). The host ends the upload on either.
    const REPEATED_COMMIT_ACKS_LEN: bool = false;
    /// The order of the two refusals of a chunk that neither continues the transfer
    /// nor fits it: `false`, [`NackReason::Overrun`] (the length is checked first,
    /// [`BulkReceiver`]); `true`, [`NackReason::BadOffset`] (the flash receiver).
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

/// Location of the current content.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Committed {
    /// Slot index (0 or 1).
    pub slot: usize,
    /// Length in bytes of the content as uploaded.
    pub len: usize,
    /// CRC-32 of the content as uploaded.
    pub crc32: u32,
    /// Length of the payload prefix the content check kept (`len` when it kept all).
    pub payload_len: usize,
}

/// Node side: receives one kind of content into two RAM slots (current and
/// staging) through a [`BulkSession`].
#[derive(Debug)]
pub struct BulkReceiver<'s> {
    session: BulkSession,
    slots: [&'s mut [u8]; 2],
    current: Option<Committed>,
    validator: Validator,
}

/// The [`BulkSink`] of a [`BulkReceiver`] for one request: the staging slot is the
/// one not holding the current content; commit checks the CRC-32, then `check`.
struct StagingSlot<'r, 's, C> {
    slots: &'r mut [&'s mut [u8]; 2],
    current: &'r mut Option<Committed>,
    check: Option<C>,
}

impl<C> StagingSlot<'_, '_, C> {
    fn staging(&self) -> usize {
        staging_slot(*self.current)
    }
}

fn staging_slot(current: Option<Committed>) -> usize {
    match current {
        Some(c) => 1 - c.slot,
        None => 0,
    }
}

impl<C: FnOnce(&[u8]) -> Result<usize, NackReason>> BulkSink for StagingSlot<'_, '_, C> {
    fn begin(&mut self, total_len: u32) -> Result<(), NackReason> {
        let capacity = self.slots[0].len().min(self.slots[1].len());
        if total_len as usize > capacity || total_len == 0 {
            return Err(NackReason::TooLarge);
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), NackReason> {
        let slot = self.staging();
        let start = offset as usize;
        let stored = self.slots[slot]
            .get_mut(start..start + data.len())
            .ok_or(NackReason::Overrun)?;
        stored.copy_from_slice(data);
        Ok(())
    }

    fn commit(&mut self, total_len: u32, crc32: u32) -> Result<(), NackReason> {
        let slot = self.staging();
        let len = total_len as usize;
        let content = self.slots[slot].get(..len).ok_or(NackReason::Invalid)?;
        if CRC32.checksum(content) != crc32 {
            return Err(NackReason::CrcMismatch);
        }
        let check = self.check.take().ok_or(NackReason::Invalid)?;
        let payload_len = match check(content) {
            Ok(n) if n <= len => n,
            Ok(_) => return Err(NackReason::Invalid),
            Err(reason) => return Err(reason),
        };
        *self.current = Some(Committed {
            slot,
            len,
            crc32,
            payload_len,
        });
        Ok(())
    }

    fn activate(&mut self) -> Result<(), NackReason> {
        match self.current {
            Some(_) => Ok(()),
            None => Err(NackReason::NoTransfer),
        }
    }
}

impl<'s> BulkReceiver<'s> {
    /// A receiver for `target` content with two storage slots of equal size.
    pub fn new(
        target: BulkTarget,
        slot_a: &'s mut [u8],
        slot_b: &'s mut [u8],
        validator: Validator,
    ) -> Self {
        BulkReceiver {
            session: BulkSession::new(target),
            slots: [slot_a, slot_b],
            current: None,
            validator,
        }
    }

    /// Largest content accepted.
    pub fn capacity(&self) -> usize {
        self.slots[0].len().min(self.slots[1].len())
    }

    /// The current (last committed) payload: the content without what the content
    /// check stripped (a signature trailer).
    pub fn current(&self) -> Option<&[u8]> {
        self.current.map(|c| &self.slots[c.slot][..c.payload_len])
    }

    /// The current content as uploaded (trailer included).
    pub fn current_content(&self) -> Option<&[u8]> {
        self.current.map(|c| &self.slots[c.slot][..c.len])
    }

    /// Where the current content is.
    pub fn committed(&self) -> Option<Committed> {
        self.current
    }

    /// Whether an upload is in progress.
    pub fn in_progress(&self) -> bool {
        self.session.in_progress()
    }

    /// Handle one request with the validator given at construction.
    pub fn handle(&mut self, request: &BulkRequest<'_>) -> BulkResponse {
        let validator = self.validator;
        self.handle_with(request, |content| {
            validator(content).map(|()| content.len())
        })
    }

    /// Handle one request and return the response to send. On `Commit`, after the
    /// length and CRC-32 matched, `check` sees the whole staged content and returns
    /// the length of the payload prefix to make current, or why it is refused; the
    /// content becomes current exactly when `check` returns `Ok` (a length above the
    /// content's is refused as [`NackReason::Invalid`]). Other requests ignore it.
    pub fn handle_with(
        &mut self,
        request: &BulkRequest<'_>,
        check: impl FnOnce(&[u8]) -> Result<usize, NackReason>,
    ) -> BulkResponse {
        let mut sink = StagingSlot {
            slots: &mut self.slots,
            current: &mut self.current,
            check: Some(check),
        };
        self.session.handle(&mut sink, request)
    }
}

/// Run `tx` to the end against a receiver in the same process (`node` answers each
/// request), one tick of time per poll, losing every `lose_every`-th response (0:
/// none): the upload loop of tests and simulations without a bus. Gives up with
/// [`BulkError::RetriesExhausted`] when not done after `max_ticks`.
#[cfg(any(test, feature = "std"))]
pub fn run_in_process(
    tx: &mut BulkSender<'_>,
    mut node: impl FnMut(&BulkRequest<'_>) -> BulkResponse,
    lose_every: usize,
    max_ticks: u64,
) -> Result<BulkStats, BulkError> {
    let (mut t, mut n) = (0, 0);
    while !tx.is_done() {
        t += 1;
        if t >= max_ticks {
            return Err(BulkError::RetriesExhausted);
        }
        if let Some(req) = tx.poll_request(t)? {
            n += 1;
            let resp = node(&req);
            if lose_every == 0 || n % lose_every != 0 {
                tx.on_response(resp)?;
            }
        }
    }
    Ok(tx.stats())
}

/// Why an upload failed on the host side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BulkError {
    /// The node refused for a reason retrying cannot fix.
    Rejected(NackReason),
    /// Too many timeouts or transport failures in a row.
    RetriesExhausted,
    /// The content is empty or larger than 4 GiB.
    BadContent,
}

impl core::fmt::Display for BulkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BulkError::Rejected(r) => write!(f, "node rejected the upload: {r:?}"),
            BulkError::RetriesExhausted => f.write_str("no answer after all retries"),
            BulkError::BadContent => f.write_str("content empty or too large"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for BulkError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Step {
    Begin,
    Chunk,
    Commit,
    Done,
}

/// Counters of one upload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BulkStats {
    /// Requests sent, retransmissions included.
    pub requests: u32,
    /// Retransmissions (timeouts, transport failures, resumes).
    pub retries: u32,
    /// Restarts from `Begin` after a failed commit.
    pub restarts: u32,
}

/// Restarts from `Begin` (failed commits) after which an upload gives up.
pub const MAX_RESTARTS: u32 = 3;

/// Host side: drives one upload.
#[derive(Debug)]
pub struct BulkSender<'c> {
    content: &'c [u8],
    target: BulkTarget,
    crc32: u32,
    chunk_len: usize,
    step: Step,
    offset: usize,
    /// Time the outstanding request was sent, if one is outstanding.
    outstanding_since: Option<u64>,
    /// Consecutive failures of the current request.
    failures: u32,
    max_failures: u32,
    timeout_us: u64,
    stats: BulkStats,
}

impl<'c> BulkSender<'c> {
    /// An upload of `content` in chunks of `chunk_len` bytes (at least 1).
    pub fn new(target: BulkTarget, content: &'c [u8], chunk_len: usize) -> Result<Self, BulkError> {
        if content.is_empty() || u32::try_from(content.len()).is_err() {
            return Err(BulkError::BadContent);
        }
        Ok(BulkSender {
            content,
            target,
            crc32: CRC32.checksum(content),
            chunk_len: chunk_len.max(1),
            step: Step::Begin,
            offset: 0,
            outstanding_since: None,
            failures: 0,
            max_failures: 20,
            timeout_us: 100_000,
            stats: BulkStats::default(),
        })
    }

    /// Response timeout and consecutive-failure limit.
    pub fn with_retry(mut self, timeout_us: u64, max_failures: u32) -> Self {
        self.timeout_us = timeout_us;
        self.max_failures = max_failures;
        self
    }

    /// CRC-32 of the content, as announced in `Begin`.
    pub fn crc32(&self) -> u32 {
        self.crc32
    }

    /// Bytes acknowledged so far.
    pub fn acked_bytes(&self) -> usize {
        match self.step {
            Step::Begin => 0,
            Step::Chunk => self.offset,
            Step::Commit | Step::Done => self.content.len(),
        }
    }

    /// Whether the node acknowledged the commit.
    pub fn is_done(&self) -> bool {
        self.step == Step::Done
    }

    /// Counters.
    pub fn stats(&self) -> BulkStats {
        self.stats
    }

    fn request(&self) -> BulkRequest<'c> {
        match self.step {
            Step::Begin => BulkRequest::Begin {
                target: self.target,
                total_len: self.content.len() as u32,
                crc32: self.crc32,
            },
            Step::Chunk => {
                let end = (self.offset + self.chunk_len).min(self.content.len());
                BulkRequest::Chunk {
                    offset: self.offset as u32,
                    data: &self.content[self.offset..end],
                }
            }
            Step::Commit | Step::Done => BulkRequest::Commit,
        }
    }

    fn fail_once(&mut self) -> Result<(), BulkError> {
        self.failures += 1;
        self.stats.retries += 1;
        self.outstanding_since = None;
        if self.failures > self.max_failures {
            Err(BulkError::RetriesExhausted)
        } else {
            Ok(())
        }
    }

    /// The request to send now: a new one, or a retransmission after a timeout.
    /// `Ok(None)` while a request is outstanding or when done.
    pub fn poll_request(&mut self, now_us: u64) -> Result<Option<BulkRequest<'c>>, BulkError> {
        if self.step == Step::Done {
            return Ok(None);
        }
        if let Some(since) = self.outstanding_since {
            if now_us.saturating_sub(since) <= self.timeout_us {
                return Ok(None);
            }
            self.fail_once()?;
        }
        self.outstanding_since = Some(now_us);
        self.stats.requests += 1;
        Ok(Some(self.request()))
    }

    /// The transport could not deliver the outstanding request: resend it.
    pub fn on_transport_error(&mut self) -> Result<(), BulkError> {
        self.fail_once()
    }

    /// Feed the node's response to the outstanding request.
    pub fn on_response(&mut self, response: BulkResponse) -> Result<(), BulkError> {
        if self.outstanding_since.is_none() || self.step == Step::Done {
            // A stale response (to a request already retransmitted): ignore.
            return Ok(());
        }
        self.outstanding_since = None;
        match response {
            BulkResponse::Ack { stage, next_offset } => {
                match (self.step, stage) {
                    (Step::Begin, BulkStage::Begun) => {
                        self.step = Step::Chunk;
                        self.offset = 0;
                    }
                    (Step::Chunk, BulkStage::Receiving)
                        if next_offset as usize > self.offset
                            && next_offset as usize <= self.content.len() =>
                    {
                        self.offset = next_offset as usize;
                        if self.offset == self.content.len() {
                            self.step = Step::Commit;
                        }
                    }
                    (Step::Commit, BulkStage::Committed) => self.step = Step::Done,
                    // An ack that moves nothing forward (a stale duplicate, or a node
                    // that keeps acknowledging without progress): resend ours, and
                    // count it, so a misbehaving node cannot keep the upload alive.
                    _ => return self.fail_once(),
                }
                self.failures = 0;
                Ok(())
            }
            BulkResponse::Nack {
                reason,
                next_offset,
            } => match reason {
                NackReason::BadOffset => {
                    self.offset = (next_offset as usize).min(self.content.len());
                    self.fail_once()
                }
                NackReason::Incomplete => {
                    self.step = Step::Chunk;
                    self.offset = (next_offset as usize).min(self.content.len());
                    self.fail_once()
                }
                NackReason::CrcMismatch | NackReason::NoTransfer => {
                    self.step = Step::Begin;
                    self.offset = 0;
                    self.stats.restarts += 1;
                    // Each restart resets the per-request count when `Begin` is
                    // acknowledged: bound the restarts themselves too.
                    if self.stats.restarts > MAX_RESTARTS {
                        return Err(BulkError::RetriesExhausted);
                    }
                    self.fail_once()
                }
                other => Err(BulkError::Rejected(other)),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn accept(_: &[u8]) -> Result<(), NackReason> {
        Ok(())
    }

    fn run(
        content: &[u8],
        rx: &mut BulkReceiver<'_>,
        lose_every: usize,
    ) -> Result<BulkStats, BulkError> {
        let mut tx = BulkSender::new(BulkTarget::Plan, content, 100)?.with_retry(10, 5);
        run_in_process(&mut tx, |req| rx.handle(req), lose_every, 100_000)
    }

    #[test]
    fn upload_commits_and_survives_lost_acks() {
        let (mut a, mut b) = ([0u8; 1000], [0u8; 1000]);
        let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
        let content: Vec<u8> = (0..777u32).map(|i| (i * 31) as u8).collect();
        run(&content, &mut rx, 0).unwrap();
        assert_eq!(rx.current(), Some(&content[..]));
        let second: Vec<u8> = (0..555u32).map(|i| (i * 7) as u8).collect();
        let stats = run(&second, &mut rx, 3).unwrap();
        assert!(stats.retries > 0);
        assert_eq!(rx.current(), Some(&second[..]));
    }

    /// Drive a sender against a scripted node until it finishes or gives up.
    fn against(node: impl Fn(&BulkRequest<'_>) -> BulkResponse) -> (Result<(), BulkError>, u32) {
        let content = [7u8; 300];
        let mut tx = BulkSender::new(BulkTarget::Plan, &content, 100)
            .unwrap()
            .with_retry(10, 5);
        for t in 0..100_000 {
            let step = match tx.poll_request(t) {
                Ok(Some(req)) => tx.on_response(node(&req)),
                Ok(None) if tx.is_done() => return (Ok(()), tx.stats().requests),
                Ok(None) => Ok(()),
                Err(e) => Err(e),
            };
            if let Err(e) = step {
                return (Err(e), tx.stats().requests);
            }
        }
        panic!("the sender neither finished nor gave up");
    }

    #[test]
    fn a_node_that_acks_without_progress_exhausts_the_retries() {
        let (result, requests) = against(|req| match req {
            BulkRequest::Begin { .. } => BulkResponse::Ack {
                stage: BulkStage::Begun,
                next_offset: 0,
            },
            _ => BulkResponse::Ack {
                stage: BulkStage::Receiving,
                next_offset: 0,
            },
        });
        assert_eq!(result, Err(BulkError::RetriesExhausted));
        // Begin, then the first chunk and its 5 retransmissions.
        assert_eq!(requests, 1 + 1 + 5);
    }

    #[test]
    fn a_commit_that_always_fails_gives_up_after_the_restart_limit() {
        let (result, requests) = against(|req| match req {
            BulkRequest::Begin { .. } => BulkResponse::Ack {
                stage: BulkStage::Begun,
                next_offset: 0,
            },
            BulkRequest::Chunk { offset, data } => BulkResponse::Ack {
                stage: BulkStage::Receiving,
                next_offset: offset + data.len() as u32,
            },
            BulkRequest::Commit => BulkResponse::Nack {
                reason: NackReason::CrcMismatch,
                next_offset: 0,
            },
            BulkRequest::Activate | BulkRequest::Abort => unreachable!(),
        });
        assert_eq!(result, Err(BulkError::RetriesExhausted));
        // Each attempt is Begin + 3 chunks + Commit; the fourth failed commit gives up.
        assert_eq!(requests, (MAX_RESTARTS + 1) * 5);
    }

    #[test]
    fn corrupted_upload_keeps_previous_content() {
        let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
        let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
        let first = [1u8; 40];
        run(&first, &mut rx, 0).unwrap();
        // Begin announces a CRC that the content does not have.
        let r = rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 4,
            crc32: 0,
        });
        assert!(matches!(
            r,
            BulkResponse::Ack {
                stage: BulkStage::Begun,
                ..
            }
        ));
        rx.handle(&BulkRequest::Chunk {
            offset: 0,
            data: &[9, 9, 9, 9],
        });
        let r = rx.handle(&BulkRequest::Commit);
        assert_eq!(
            r,
            BulkResponse::Nack {
                reason: NackReason::CrcMismatch,
                next_offset: 0
            }
        );
        assert_eq!(rx.current(), Some(&first[..]));
        // Truncated: commit before all bytes.
        let crc = CRC32.checksum(&[5, 5, 5, 5]);
        rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 4,
            crc32: crc,
        });
        rx.handle(&BulkRequest::Chunk {
            offset: 0,
            data: &[5, 5],
        });
        let r = rx.handle(&BulkRequest::Commit);
        assert_eq!(
            r,
            BulkResponse::Nack {
                reason: NackReason::Incomplete,
                next_offset: 2
            }
        );
        assert_eq!(rx.current(), Some(&first[..]));
        // Too large, wrong target, chunk past the end.
        let r = rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 65,
            crc32: 0,
        });
        assert!(matches!(
            r,
            BulkResponse::Nack {
                reason: NackReason::TooLarge,
                ..
            }
        ));
        let r = rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Firmware,
            total_len: 4,
            crc32: 0,
        });
        assert!(matches!(
            r,
            BulkResponse::Nack {
                reason: NackReason::BadTarget,
                ..
            }
        ));
        assert_eq!(rx.current(), Some(&first[..]));
    }

    /// The answers that are the RAM receiver's own: a chunk that neither continues
    /// the content nor fits it is `Overrun`, and a repeated commit is acked with
    /// offset 0.
    #[test]
    fn the_ram_receiver_checks_the_length_first_and_acks_a_repeated_commit_at_zero() {
        let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
        let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
        let content = [3u8; 10];
        rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 10,
            crc32: CRC32.checksum(&content),
        });
        rx.handle(&BulkRequest::Chunk {
            offset: 0,
            data: &content[..4],
        });
        let r = rx.handle(&BulkRequest::Chunk {
            offset: 6,
            data: &[3; 8],
        });
        assert_eq!(
            r,
            BulkResponse::Nack {
                reason: NackReason::Overrun,
                next_offset: 4
            }
        );
        let r = rx.handle(&BulkRequest::Chunk {
            offset: 6,
            data: &[3; 2],
        });
        assert_eq!(
            r,
            BulkResponse::Nack {
                reason: NackReason::BadOffset,
                next_offset: 4
            }
        );
        rx.handle(&BulkRequest::Chunk {
            offset: 4,
            data: &content[4..],
        });
        let committed = BulkResponse::Ack {
            stage: BulkStage::Committed,
            next_offset: 10,
        };
        assert_eq!(rx.handle(&BulkRequest::Commit), committed);
        let repeated = BulkResponse::Ack {
            stage: BulkStage::Committed,
            next_offset: 0,
        };
        assert_eq!(rx.handle(&BulkRequest::Commit), repeated);
        assert_eq!(rx.handle(&BulkRequest::Commit), repeated);
        // Any other request in between ends the repetition.
        rx.handle(&BulkRequest::Abort);
        assert!(matches!(
            rx.handle(&BulkRequest::Commit),
            BulkResponse::Nack {
                reason: NackReason::NoTransfer,
                ..
            }
        ));
    }

    #[test]
    fn validator_rejection_is_fatal_for_the_sender() {
        fn reject(_: &[u8]) -> Result<(), NackReason> {
            Err(NackReason::Invalid)
        }
        let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
        let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, reject);
        assert_eq!(
            run(&[1, 2, 3], &mut rx, 0),
            Err(BulkError::Rejected(NackReason::Invalid))
        );
        assert_eq!(rx.current(), None);
    }

    fn send_all(rx: &mut BulkReceiver<'_>, content: &[u8]) {
        let begin = BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: content.len() as u32,
            crc32: CRC32.checksum(content),
        };
        assert!(matches!(rx.handle(&begin), BulkResponse::Ack { .. }));
        let chunk = BulkRequest::Chunk {
            offset: 0,
            data: content,
        };
        assert!(matches!(rx.handle(&chunk), BulkResponse::Ack { .. }));
    }

    #[test]
    fn a_check_can_strip_a_trailer_and_refuse_without_touching_the_current() {
        let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
        let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
        send_all(&mut rx, b"payloadTRAILER");
        let r = rx.handle_with(&BulkRequest::Commit, |c| Ok(c.len() - 7));
        assert!(matches!(
            r,
            BulkResponse::Ack {
                stage: BulkStage::Committed,
                next_offset: 14
            }
        ));
        assert_eq!(rx.current(), Some(&b"payload"[..]));
        assert_eq!(rx.current_content(), Some(&b"payloadTRAILER"[..]));
        let committed = rx.committed().unwrap();
        assert_eq!((committed.len, committed.payload_len), (14, 7));
        assert_eq!(committed.crc32, crate::crc::crc32(b"payloadTRAILER"));
        // Refused by the check, or a payload length past the content: nothing changes.
        for refuse in [Err(NackReason::Replayed), Ok(99)] {
            send_all(&mut rx, b"second upload");
            let r = rx.handle_with(&BulkRequest::Commit, |_| refuse);
            let expected = refuse.err().unwrap_or(NackReason::Invalid);
            assert!(matches!(r, BulkResponse::Nack { reason, .. } if reason == expected));
            assert_eq!(rx.committed(), Some(committed));
            assert_eq!(rx.current_content(), Some(&b"payloadTRAILER"[..]));
            assert!(!rx.in_progress());
        }
    }
}
