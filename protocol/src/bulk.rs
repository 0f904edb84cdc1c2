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
//! The content check can also strip a suffix: [`BulkReceiver::handle_with`] takes a
//! check that returns the payload length, so a signed upload (`payload || trailer`,
//! see [`crate::auth`]) is verified whole and [`BulkReceiver::current`] then gives
//! the payload alone, while [`Committed`] keeps the length and CRC-32 of the content
//! as uploaded (what the host reads back to verify its upload).

use crate::crc::CRC32;
use crate::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

/// A content check run at commit (e.g. plan header and schema validation).
pub type Validator = fn(&[u8]) -> Result<(), NackReason>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Session {
    total_len: usize,
    crc32: u32,
    received: usize,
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

/// Node side: receives one kind of content into two slots (current and staging).
#[derive(Debug)]
pub struct BulkReceiver<'s> {
    target: BulkTarget,
    slots: [&'s mut [u8]; 2],
    current: Option<Committed>,
    session: Option<Session>,
    /// The last request was a successful commit (answer a repeated Commit with Ack).
    just_committed: bool,
    validator: Validator,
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
            target,
            slots: [slot_a, slot_b],
            current: None,
            session: None,
            just_committed: false,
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
        self.session.is_some()
    }

    fn staging_slot(&self) -> usize {
        match self.current {
            Some(c) => 1 - c.slot,
            None => 0,
        }
    }

    fn next_offset(&self) -> u32 {
        self.session.map_or(0, |s| s.received as u32)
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
        let was_committed = core::mem::replace(&mut self.just_committed, false);
        match *request {
            BulkRequest::Begin {
                target,
                total_len,
                crc32,
            } => {
                if target != self.target {
                    return self.nack(NackReason::BadTarget);
                }
                if total_len as usize > self.capacity() || total_len == 0 {
                    self.session = None;
                    return self.nack(NackReason::TooLarge);
                }
                self.session = Some(Session {
                    total_len: total_len as usize,
                    crc32,
                    received: 0,
                });
                self.ack(BulkStage::Begun)
            }
            BulkRequest::Chunk { offset, data } => {
                let Some(mut s) = self.session else {
                    return self.nack(NackReason::NoTransfer);
                };
                let offset = offset as usize;
                let end = offset.saturating_add(data.len());
                if end > s.total_len {
                    return self.nack(NackReason::Overrun);
                }
                if end <= s.received && offset < s.received {
                    // A retransmission of a chunk we already have: its ack was lost.
                    return self.ack(BulkStage::Receiving);
                }
                if offset != s.received {
                    return self.nack(NackReason::BadOffset);
                }
                let slot = self.staging_slot();
                self.slots[slot][offset..end].copy_from_slice(data);
                s.received = end;
                self.session = Some(s);
                self.ack(BulkStage::Receiving)
            }
            BulkRequest::Commit => {
                let Some(s) = self.session else {
                    if was_committed {
                        self.just_committed = true;
                        return self.ack(BulkStage::Committed);
                    }
                    return self.nack(NackReason::NoTransfer);
                };
                if s.received != s.total_len {
                    return self.nack(NackReason::Incomplete);
                }
                let slot = self.staging_slot();
                let content = &self.slots[slot][..s.total_len];
                if CRC32.checksum(content) != s.crc32 {
                    self.session = None;
                    return self.nack(NackReason::CrcMismatch);
                }
                let payload_len = match check(content) {
                    Ok(n) if n <= s.total_len => n,
                    Ok(_) => {
                        self.session = None;
                        return self.nack(NackReason::Invalid);
                    }
                    Err(reason) => {
                        self.session = None;
                        return self.nack(reason);
                    }
                };
                self.current = Some(Committed {
                    slot,
                    len: s.total_len,
                    crc32: s.crc32,
                    payload_len,
                });
                self.session = None;
                self.just_committed = true;
                BulkResponse::Ack {
                    stage: BulkStage::Committed,
                    next_offset: s.total_len as u32,
                }
            }
            BulkRequest::Activate => {
                if self.target != BulkTarget::Firmware {
                    return self.nack(NackReason::BadTarget);
                }
                if self.current.is_none() {
                    return self.nack(NackReason::NoTransfer);
                }
                self.ack(BulkStage::Activating)
            }
            BulkRequest::Abort => {
                self.session = None;
                self.ack(BulkStage::Aborted)
            }
        }
    }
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
        let mut t = 0;
        let mut n = 0;
        while !tx.is_done() {
            t += 1;
            if let Some(req) = tx.poll_request(t)? {
                n += 1;
                let resp = rx.handle(&req);
                if lose_every == 0 || n % lose_every != 0 {
                    tx.on_response(resp)?;
                }
            }
            assert!(t < 100_000);
        }
        Ok(tx.stats())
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
