//! [`BulkReceiver`]: the RAM double buffer of plan uploads, a [`BulkSink`] with two
//! slots, one current and one staging.

use crate::crc::CRC32;
use crate::messages::{BulkRequest, BulkResponse, BulkTarget, NackReason};

use super::session::{BulkSession, BulkSink};

/// A content check run at commit (e.g. plan header and schema validation).
pub type Validator = fn(&[u8]) -> Result<(), NackReason>;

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
