//! [`BulkSender`]: the host's side of an upload, stop and wait per chunk, with retries
//! and restarts.

use crate::crc::CRC32;
use crate::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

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
