//! Bulk upload adapter: `BulkRequest`s with target `Firmware` into the slot manager.

use embedded_storage::nor_flash::NorFlash;
use protocol::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

use crate::manager::{Error, SlotManager};

#[derive(Clone, Copy, Debug)]
struct Session {
    crc32: u32,
}

/// Answers firmware upload requests like `protocol::bulk::BulkReceiver` does for
/// plans (same acks, same idempotent retransmissions), but streams the image into
/// the staging slot of a [`SlotManager`] instead of RAM:
///
/// - `Begin { target: Firmware }`: [`SlotManager::begin_image`] (`TooLarge`, or
///   `WrongState` while a trial image runs);
/// - `Chunk`: [`SlotManager::write_chunk`]; a chunk already received is acked again;
/// - `Commit`: [`SlotManager::commit_image`] (`Incomplete`, `CrcMismatch`,
///   `Unsigned`, `BadSignature`, `Replayed`, `Invalid`); a repeated commit after
///   success is acked again;
/// - `Activate`: acked when a verified image is pending; the board then resets
///   ([`take_activation`](Self::take_activation)) and the boot decision boots it;
/// - `Abort`: drops the transfer.
///
/// A flash error while programming is answered `Invalid` (fatal for the sender)
/// and counted in [`flash_errors`](Self::flash_errors).
#[derive(Debug)]
pub struct FirmwareReceiver<F: NorFlash> {
    manager: SlotManager<F>,
    session: Option<Session>,
    just_committed: Option<u32>,
    activation: bool,
    flash_errors: u32,
}

impl<F: NorFlash> FirmwareReceiver<F> {
    /// A receiver writing through `manager`.
    pub fn new(manager: SlotManager<F>) -> Self {
        FirmwareReceiver {
            manager,
            session: None,
            just_committed: None,
            activation: false,
            flash_errors: 0,
        }
    }

    /// The slot manager.
    pub fn manager(&self) -> &SlotManager<F> {
        &self.manager
    }

    /// The slot manager, mutably (for `confirm_healthy`).
    pub fn manager_mut(&mut self) -> &mut SlotManager<F> {
        &mut self.manager
    }

    /// Give the slot manager back.
    pub fn into_manager(self) -> SlotManager<F> {
        self.manager
    }

    /// Flash errors seen while receiving.
    pub fn flash_errors(&self) -> u32 {
        self.flash_errors
    }

    /// Whether an `Activate` was acknowledged since the last call: reset now.
    pub fn take_activation(&mut self) -> bool {
        core::mem::take(&mut self.activation)
    }

    fn next_offset(&self) -> u32 {
        self.manager.received().unwrap_or(0)
    }

    fn ack(&self, stage: BulkStage) -> BulkResponse {
        BulkResponse::Ack {
            stage,
            next_offset: self.next_offset(),
        }
    }

    fn nack(&mut self, error: Error<F::Error>) -> BulkResponse {
        let reason = match error {
            Error::Refused(r) => r,
            Error::Flash(_) | Error::Geometry => {
                self.flash_errors += 1;
                NackReason::Invalid
            }
            Error::NotInTrial | Error::NotBooted => NackReason::WrongState,
        };
        if self.manager.received().is_none() {
            self.session = None;
        }
        BulkResponse::Nack {
            reason,
            next_offset: self.next_offset(),
        }
    }

    /// Handle one request and return the response to send.
    pub fn handle(&mut self, request: &BulkRequest<'_>) -> BulkResponse {
        let committed = self.just_committed.take();
        match *request {
            BulkRequest::Begin {
                target,
                total_len,
                crc32,
            } => {
                if target != BulkTarget::Firmware {
                    return self.nack(Error::Refused(NackReason::BadTarget));
                }
                self.session = None;
                match self.manager.begin_image(total_len) {
                    Ok(_) => {
                        self.session = Some(Session { crc32 });
                        self.ack(BulkStage::Begun)
                    }
                    Err(e) => self.nack(e),
                }
            }
            BulkRequest::Chunk { offset, data } => {
                let Some(received) = self.manager.received() else {
                    return self.nack(Error::Refused(NackReason::NoTransfer));
                };
                let end = offset as u64 + data.len() as u64;
                if end <= received as u64 && offset < received {
                    // A retransmission of bytes already programmed: its ack was lost.
                    return self.ack(BulkStage::Receiving);
                }
                match self.manager.write_chunk(offset, data) {
                    Ok(()) => self.ack(BulkStage::Receiving),
                    Err(e) => self.nack(e),
                }
            }
            BulkRequest::Commit => {
                let Some(session) = self.session else {
                    if let Some(len) = committed {
                        self.just_committed = Some(len);
                        return BulkResponse::Ack {
                            stage: BulkStage::Committed,
                            next_offset: len,
                        };
                    }
                    return self.nack(Error::Refused(NackReason::NoTransfer));
                };
                let received = self.next_offset();
                match self.manager.commit_image(session.crc32) {
                    Ok(header) => {
                        self.session = None;
                        self.just_committed = Some(header.content_len);
                        BulkResponse::Ack {
                            stage: BulkStage::Committed,
                            next_offset: header.content_len,
                        }
                    }
                    Err(Error::Refused(NackReason::Incomplete)) => BulkResponse::Nack {
                        reason: NackReason::Incomplete,
                        next_offset: received,
                    },
                    Err(e) => {
                        // Verification failed: the transfer is over (the sender
                        // restarts from Begin after a CRC mismatch).
                        self.session = None;
                        self.manager.abort_image();
                        let r = self.nack(e);
                        if let BulkResponse::Nack { reason, .. } = r {
                            return BulkResponse::Nack {
                                reason,
                                next_offset: 0,
                            };
                        }
                        r
                    }
                }
            }
            BulkRequest::Activate => {
                if self.manager.activation_ready() {
                    self.activation = true;
                    self.ack(BulkStage::Activating)
                } else {
                    self.nack(Error::Refused(NackReason::NoTransfer))
                }
            }
            BulkRequest::Abort => {
                self.session = None;
                self.manager.abort_image();
                self.ack(BulkStage::Aborted)
            }
        }
    }
}

/// The health deadline of a trial image, run by the image (or the board runtime)
/// from its boot: when it expires before [`SlotManager::confirm_healthy`] the board
/// resets, and the next [`SlotManager::boot_decision`] rolls back (the trial boot
/// was already counted).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrialDeadline {
    deadline_us: u64,
}

impl TrialDeadline {
    /// A deadline `within_us` after `boot_us`.
    pub const fn new(boot_us: u64, within_us: u64) -> Self {
        TrialDeadline {
            deadline_us: boot_us.saturating_add(within_us),
        }
    }

    /// Whether the deadline has passed at `now_us`.
    pub const fn expired(&self, now_us: u64) -> bool {
        now_us >= self.deadline_us
    }
}
