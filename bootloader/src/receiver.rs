//! Bulk upload adapter: `BulkRequest`s with target `Firmware` into the slot manager.

use embedded_storage::nor_flash::NorFlash;
use protocol::bulk::{BulkSession, BulkSink};
use protocol::messages::{BulkRequest, BulkResponse, BulkTarget, NackReason};

use crate::manager::{Error, SlotManager};

/// Answers firmware upload requests with the same session as
/// `protocol::bulk::BulkReceiver` answers plans ([`BulkSession`]: same acks, same
/// idempotent retransmissions), but streams the image into the staging slot of a
/// [`SlotManager`] instead of RAM:
///
/// - `Begin { target: Firmware }`: [`SlotManager::begin_image`] (`TooLarge`, or
///   `WrongState` while a trial image runs);
/// - `Chunk`: [`SlotManager::write_chunk`]; a chunk already received is acked again;
/// - `Commit`: [`SlotManager::commit_image`] (`CrcMismatch`, `Unsigned`,
///   `BadSignature`, `Replayed`, `Invalid`; `Incomplete` from the session); a
///   repeated commit after success is acked again, with the committed length;
/// - `Activate`: acked when a verified image is pending; the board then resets
///   ([`take_activation`](Self::take_activation)) and the boot decision boots it;
/// - `Abort`: drops the transfer.
///
/// A flash error while programming is answered `Invalid` (fatal for the sender)
/// and counted in [`flash_errors`](Self::flash_errors).
#[derive(Debug)]
pub struct FirmwareReceiver<F: NorFlash> {
    slot: FlashSlot<F>,
    session: BulkSession,
}

/// The [`BulkSink`] of firmware uploads: the slot manager's staging slot.
#[derive(Debug)]
struct FlashSlot<F: NorFlash> {
    manager: SlotManager<F>,
    activation: bool,
    flash_errors: u32,
}

impl<F: NorFlash> FlashSlot<F> {
    fn refusal(&mut self, error: Error<F::Error>) -> NackReason {
        match error {
            Error::Refused(r) => r,
            Error::Flash(_) | Error::Geometry => {
                self.flash_errors += 1;
                NackReason::Invalid
            }
            Error::NotInTrial | Error::NotBooted => NackReason::WrongState,
        }
    }
}

impl<F: NorFlash> BulkSink for FlashSlot<F> {
    const REPEATED_COMMIT_ACKS_LEN: bool = true;
    const OFFSET_CHECKED_FIRST: bool = true;

    fn begin(&mut self, total_len: u32) -> Result<(), NackReason> {
        self.manager
            .begin_image(total_len)
            .map(|_| ())
            .map_err(|e| self.refusal(e))
    }

    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), NackReason> {
        self.manager
            .write_chunk(offset, data)
            .map_err(|e| self.refusal(e))
    }

    fn commit(&mut self, _total_len: u32, crc32: u32) -> Result<(), NackReason> {
        match self.manager.commit_image(crc32) {
            Ok(_) => Ok(()),
            Err(e) => {
                // Verification failed: the transfer is over (the sender restarts
                // from Begin after a CRC mismatch).
                self.manager.abort_image();
                Err(self.refusal(e))
            }
        }
    }

    fn abort(&mut self) {
        self.manager.abort_image();
    }

    fn activate(&mut self) -> Result<(), NackReason> {
        if !self.manager.activation_ready() {
            return Err(NackReason::NoTransfer);
        }
        self.activation = true;
        Ok(())
    }
}

impl<F: NorFlash> FirmwareReceiver<F> {
    /// A receiver writing through `manager`.
    pub fn new(manager: SlotManager<F>) -> Self {
        FirmwareReceiver {
            slot: FlashSlot {
                manager,
                activation: false,
                flash_errors: 0,
            },
            session: BulkSession::new(BulkTarget::Firmware),
        }
    }

    /// Whether an image upload is open (begun, neither committed nor aborted).
    pub fn in_progress(&self) -> bool {
        self.session.in_progress()
    }

    /// The slot manager.
    pub fn manager(&self) -> &SlotManager<F> {
        &self.slot.manager
    }

    /// The slot manager, mutably (for `confirm_healthy`).
    pub fn manager_mut(&mut self) -> &mut SlotManager<F> {
        &mut self.slot.manager
    }

    /// Give the slot manager back.
    pub fn into_manager(self) -> SlotManager<F> {
        self.slot.manager
    }

    /// Flash errors seen while receiving.
    pub fn flash_errors(&self) -> u32 {
        self.slot.flash_errors
    }

    /// Whether an `Activate` was acknowledged since the last call: reset now.
    pub fn take_activation(&mut self) -> bool {
        core::mem::take(&mut self.slot.activation)
    }

    /// Handle one request and return the response to send.
    pub fn handle(&mut self, request: &BulkRequest<'_>) -> BulkResponse {
        self.session.handle(&mut self.slot, request)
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
