//! The A/B slot manager.

use embedded_storage::nor_flash::NorFlash;
use protocol::NodeId;
use protocol::auth::{KeyRing, StreamVerifier, TRAILER_LEN};
use protocol::crc::CRC32;
use protocol::messages::{BulkTarget, NackReason};

use crate::format::{BootState, IMAGE_INFO_LEN, ImageInfo, RECORD_LEN, Slot, SlotHeader};

/// Bytes read from flash at a time while verifying.
const READ_BLOCK: usize = 256;
/// Largest write granularity supported (the records are 32 bytes).
const MAX_WRITE: usize = RECORD_LEN;

/// Whether sequence `a` is after `b` (serial number arithmetic: survives the wrap).
fn newer(a: u32, b: u32) -> bool {
    (a.wrapping_sub(b) as i32) > 0
}

/// What the manager checks images against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    /// The keys firmware may be signed with (a trailer names its key by id; an empty
    /// ring accepts no image: `NackReason::NoKey`).
    pub keys: KeyRing,
    /// This board's node id (the signature names it).
    pub node: NodeId,
    /// Trial boots a pending image gets before it is rolled back (at least 1).
    pub max_trial_boots: u8,
}

/// Why an operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error<E> {
    /// The flash reported an error (or lost power).
    Flash(E),
    /// The flash geometry is unusable: write or read size not dividing 32 bytes,
    /// erase size not a multiple of 32, or fewer than two erase sectors per slot.
    Geometry,
    /// The upload was refused; the confirmed slot and the boot state are unchanged.
    Refused(NackReason),
    /// `confirm_healthy` while not running a trial (nothing to confirm).
    NotInTrial,
    /// `resume` of a slot the boot state names neither confirmed nor pending, or
    /// without a header.
    NotBooted,
}

impl<E> From<NackReason> for Error<E> {
    fn from(r: NackReason) -> Self {
        Error::Refused(r)
    }
}

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Flash(e) => write!(f, "flash error: {e:?}"),
            Error::Geometry => f.write_str("unsupported flash geometry"),
            Error::Refused(r) => write!(f, "image refused: {r:?}"),
            Error::NotInTrial => f.write_str("not running a trial image"),
            Error::NotBooted => f.write_str("the slot is not a booted image"),
        }
    }
}

#[cfg(feature = "std")]
impl<E: core::fmt::Debug> std::error::Error for Error<E> {}

/// Where things are in the flash (see the crate docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Erase sector length, bytes.
    pub sector_len: u32,
    /// Length of each slot, bytes.
    pub slot_len: u32,
}

impl Layout {
    /// Offset of boot-state copy `copy` (0 or 1).
    pub const fn state_offset(&self, copy: usize) -> u32 {
        self.sector_len * copy as u32
    }

    /// Offset of a slot.
    pub const fn slot_offset(&self, slot: Slot) -> u32 {
        2 * self.sector_len + self.slot_len * slot.index() as u32
    }

    /// Offset of a slot's content (after its header).
    pub const fn content_offset(&self, slot: Slot) -> u32 {
        self.slot_offset(slot) + RECORD_LEN as u32
    }

    /// Largest content (payload and trailer) a slot holds, bytes.
    pub const fn content_capacity(&self) -> u32 {
        self.slot_len - RECORD_LEN as u32
    }
}

/// How the chosen image boots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BootMode {
    /// The confirmed image.
    Confirmed,
    /// A pending image on trial; `attempt` counts from 1. It must call
    /// [`SlotManager::confirm_healthy`] before its deadline.
    Trial {
        /// Trial boot number.
        attempt: u8,
    },
    /// The confirmed image, after the pending one in `from` was dropped because it
    /// did not confirm within its trial boots (or no longer verified).
    RolledBack {
        /// The slot of the dropped image.
        from: Slot,
    },
}

/// What to run after reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BootDecision {
    /// Jump into the image in `slot`.
    Boot {
        /// The slot.
        slot: Slot,
        /// Its header.
        header: SlotHeader,
        /// Confirmed, trial or after a rollback.
        mode: BootMode,
    },
    /// No valid image: stay in the bootloader and wait for one.
    NoImage,
}

#[derive(Clone, Copy, Debug)]
struct Staging {
    slot: Slot,
    total_len: u32,
    received: u32,
    /// Slot-relative end of the erased region.
    erased_to: u32,
    /// Bytes not yet programmed (less than the write size).
    tail: [u8; MAX_WRITE],
    tail_len: usize,
}

/// A/B slot manager over a NOR flash.
#[derive(Debug)]
pub struct SlotManager<F: NorFlash> {
    flash: F,
    config: Config,
    layout: Layout,
    state: BootState,
    /// The copy holding `state`; `None` when neither copy is valid yet.
    state_copy: Option<usize>,
    running: Option<Slot>,
    staging: Option<Staging>,
}

impl<F: NorFlash> SlotManager<F> {
    /// Open the flash and read the boot state (the newest valid copy; a blank
    /// flash is an empty state).
    pub fn open(flash: F, config: Config) -> Result<Self, Error<F::Error>> {
        let record = RECORD_LEN;
        if !record.is_multiple_of(F::WRITE_SIZE)
            || !record.is_multiple_of(F::READ_SIZE)
            || !F::ERASE_SIZE.is_multiple_of(record)
            || !READ_BLOCK.is_multiple_of(F::READ_SIZE)
        {
            return Err(Error::Geometry);
        }
        let sector_len = F::ERASE_SIZE as u32;
        let slot_sectors =
            (flash.capacity() as u32).saturating_sub(2 * sector_len) / 2 / sector_len;
        if slot_sectors < 2 {
            return Err(Error::Geometry);
        }
        let layout = Layout {
            sector_len,
            slot_len: slot_sectors * sector_len,
        };
        let mut manager = SlotManager {
            flash,
            config: Config {
                max_trial_boots: config.max_trial_boots.max(1),
                ..config
            },
            layout,
            state: BootState::default(),
            state_copy: None,
            running: None,
            staging: None,
        };
        for copy in 0..2 {
            let mut r = [0u8; RECORD_LEN];
            manager.read(layout.state_offset(copy), &mut r)?;
            if let Some(s) = BootState::decode(&r)
                && (manager.state_copy.is_none() || newer(s.sequence, manager.state.sequence))
            {
                manager.state = s;
                manager.state_copy = Some(copy);
            }
        }
        Ok(manager)
    }

    /// The boot state as last read or written.
    pub fn state(&self) -> BootState {
        self.state
    }

    /// The flash layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The slot chosen by the last [`boot_decision`](Self::boot_decision).
    pub fn running(&self) -> Option<Slot> {
        self.running
    }

    /// Whether the running image is on trial (pending, not yet confirmed).
    pub fn in_trial(&self) -> bool {
        self.running.is_some() && self.running == self.state.pending
    }

    /// Last accepted firmware upload counter.
    pub fn firmware_counter(&self) -> u32 {
        self.state.firmware_counter
    }

    /// Last accepted plan upload counter, as recorded with [`Self::record_plan_counter`].
    pub fn plan_counter(&self) -> u32 {
        self.state.plan_counter
    }

    /// Record `counter` as the last accepted plan upload counter (one boot-state write;
    /// a counter not above the recorded one changes nothing). The node records it
    /// before it makes the plan current, so no reset reopens the board to a plan
    /// sealed before.
    pub fn record_plan_counter(&mut self, counter: u32) -> Result<(), Error<F::Error>> {
        if counter <= self.state.plan_counter {
            return Ok(());
        }
        self.write_state(BootState {
            plan_counter: counter,
            ..self.state
        })
    }

    /// The flash (for tests and for a board that shares it).
    pub fn flash_mut(&mut self) -> &mut F {
        &mut self.flash
    }

    /// Give the flash back.
    pub fn release(self) -> F {
        self.flash
    }

    /// Read at any offset (the flash's read alignment is handled here).
    fn read(&mut self, offset: u32, out: &mut [u8]) -> Result<(), Error<F::Error>> {
        let r = F::READ_SIZE as u32;
        if r == 1 {
            return self.flash.read(offset, out).map_err(Error::Flash);
        }
        let mut done = 0usize;
        let mut scratch = [0u8; READ_BLOCK];
        while done < out.len() {
            let at = offset + done as u32;
            let start = at - at % r;
            let skip = (at - start) as usize;
            let n = (READ_BLOCK - skip).min(out.len() - done);
            let window = (skip + n).div_ceil(F::READ_SIZE) * F::READ_SIZE;
            self.flash
                .read(start, &mut scratch[..window])
                .map_err(Error::Flash)?;
            out[done..done + n].copy_from_slice(&scratch[skip..skip + n]);
            done += n;
        }
        Ok(())
    }

    /// Write the next boot state into the copy not holding the current one.
    fn write_state(&mut self, mut next: BootState) -> Result<(), Error<F::Error>> {
        next.sequence = self.state.sequence.wrapping_add(1);
        let copy = self.state_copy.map_or(0, |c| 1 - c);
        let at = self.layout.state_offset(copy);
        self.flash
            .erase(at, at + self.layout.sector_len)
            .map_err(Error::Flash)?;
        self.flash.write(at, &next.encode()).map_err(Error::Flash)?;
        self.state = next;
        self.state_copy = Some(copy);
        Ok(())
    }

    /// The header of `slot`, when one was programmed (its content is not checked).
    pub fn header(&mut self, slot: Slot) -> Result<Option<SlotHeader>, Error<F::Error>> {
        let mut r = [0u8; RECORD_LEN];
        self.read(self.layout.slot_offset(slot), &mut r)?;
        Ok(SlotHeader::decode(&r))
    }

    /// Read `len` bytes of content at `base` and check them: CRC-32 against
    /// `crc32`, then the signature trailer (key, target `Firmware`, this node,
    /// counter above `last_counter`), then the image info's length. Returns the
    /// accepted counter and the image info.
    fn verify_content(
        &mut self,
        base: u32,
        len: u32,
        crc32: u32,
        last_counter: u32,
    ) -> Result<(u32, ImageInfo), Error<F::Error>> {
        let len = len as usize;
        let payload_len = len.checked_sub(TRAILER_LEN);
        let mut verifier = Err(if self.config.keys.is_empty() {
            NackReason::NoKey
        } else {
            NackReason::Unsigned
        });
        if let Some(payload_len) = payload_len {
            let mut t = [0u8; TRAILER_LEN];
            self.read(base + payload_len as u32, &mut t)?;
            if let Some(trailer) = protocol::auth::parse_trailer(&t) {
                verifier = self
                    .config
                    .keys
                    .verifier_key(&trailer)
                    .and_then(|key| StreamVerifier::new(key, trailer));
            }
        }
        let mut info = [0u8; IMAGE_INFO_LEN];
        let mut digest = CRC32.digest();
        let mut block = [0u8; READ_BLOCK];
        let mut at = 0usize;
        while at < len {
            let n = READ_BLOCK.min(len - at);
            self.read(base + at as u32, &mut block[..n])?;
            digest.update(&block[..n]);
            if let (Ok(v), Some(pl)) = (verifier.as_mut(), payload_len) {
                let end = (at + n).min(pl);
                if at < end {
                    v.absorb(&block[..end - at]);
                }
            }
            if at < IMAGE_INFO_LEN {
                let end = (at + n).min(IMAGE_INFO_LEN);
                info[at..end].copy_from_slice(&block[..end - at]);
            }
            at += n;
        }
        if digest.finalize() != crc32 {
            return Err(NackReason::CrcMismatch.into());
        }
        let counter = verifier?.finish(BulkTarget::Firmware, self.config.node, last_counter)?;
        let payload_len = payload_len.unwrap_or(0);
        let info = ImageInfo::decode(&info)
            .filter(|i| {
                payload_len >= IMAGE_INFO_LEN && i.body_len as usize == payload_len - IMAGE_INFO_LEN
            })
            .ok_or(NackReason::Invalid)?;
        Ok((counter, info))
    }

    /// Check a slot completely (header, CRC, signature, image info).
    pub fn verify_slot(&mut self, slot: Slot) -> Result<SlotHeader, Error<F::Error>> {
        let header = self
            .header(slot)?
            .ok_or(Error::Refused(NackReason::NoTransfer))?;
        if header.content_len > self.layout.content_capacity() {
            return Err(NackReason::TooLarge.into());
        }
        let base = self.layout.content_offset(slot);
        let (counter, info) = self.verify_content(
            base,
            header.content_len,
            header.content_crc32,
            header.counter.saturating_sub(1),
        )?;
        if counter != header.counter || info.version != header.version {
            return Err(NackReason::Invalid.into());
        }
        Ok(header)
    }

    fn verified(&mut self, slot: Slot) -> Result<Option<SlotHeader>, Error<F::Error>> {
        match self.verify_slot(slot) {
            Ok(h) => Ok(Some(h)),
            Err(Error::Flash(e)) => Err(Error::Flash(e)),
            Err(_) => Ok(None),
        }
    }

    /// Decide what to boot after a reset (see the crate docs); records a trial
    /// boot or a rollback in the boot state before returning.
    pub fn boot_decision(&mut self) -> Result<BootDecision, Error<F::Error>> {
        self.staging = None;
        self.running = None;
        let mut rolled_back = None;
        if let Some(pending) = self.state.pending {
            let header = if self.state.trial_boots < self.config.max_trial_boots {
                self.verified(pending)?
            } else {
                None
            };
            match header {
                Some(header) => {
                    let attempt = self.state.trial_boots + 1;
                    self.write_state(BootState {
                        trial_boots: attempt,
                        ..self.state
                    })?;
                    self.running = Some(pending);
                    return Ok(BootDecision::Boot {
                        slot: pending,
                        header,
                        mode: BootMode::Trial { attempt },
                    });
                }
                None => {
                    self.write_state(BootState {
                        pending: None,
                        trial_boots: 0,
                        rolled_back: true,
                        ..self.state
                    })?;
                    rolled_back = Some(pending);
                }
            }
        }
        if let Some(confirmed) = self.state.confirmed
            && let Some(header) = self.verified(confirmed)?
        {
            self.running = Some(confirmed);
            let mode = match rolled_back {
                Some(from) => BootMode::RolledBack { from },
                None => BootMode::Confirmed,
            };
            return Ok(BootDecision::Boot {
                slot: confirmed,
                header,
                mode,
            });
        }
        Ok(BootDecision::NoImage)
    }

    /// The image in `slot` runs: a boot stage took [`boot_decision`](Self::boot_decision)
    /// (which recorded the trial boot) and started it, and the image reopened the
    /// flash. Marks it running without counting another trial boot and returns its
    /// header (not verified again: the decision did that). [`Error::NotBooted`]
    /// unless the boot state names `slot` confirmed or pending.
    pub fn resume(&mut self, slot: Slot) -> Result<SlotHeader, Error<F::Error>> {
        self.staging = None;
        if self.state.confirmed != Some(slot) && self.state.pending != Some(slot) {
            return Err(Error::NotBooted);
        }
        let header = self.header(slot)?.ok_or(Error::NotBooted)?;
        self.running = Some(slot);
        Ok(header)
    }

    /// The running trial image is healthy: make it the confirmed slot. A no-op
    /// for a confirmed image; [`Error::NotInTrial`] when nothing runs.
    pub fn confirm_healthy(&mut self) -> Result<(), Error<F::Error>> {
        let Some(running) = self.running else {
            return Err(Error::NotInTrial);
        };
        if self.state.confirmed == Some(running) && self.state.pending != Some(running) {
            return Ok(());
        }
        if self.state.pending != Some(running) {
            return Err(Error::NotInTrial);
        }
        self.write_state(BootState {
            confirmed: Some(running),
            pending: None,
            trial_boots: 0,
            rolled_back: false,
            ..self.state
        })
    }

    /// The slot a new image goes to: never the confirmed one, never the running one.
    fn staging_slot(&self) -> Result<Slot, NackReason> {
        if self.in_trial() {
            // Confirm (or roll back) first: while on trial, the other slot is the
            // fallback (or, for a first image, the trial would lose its pending mark).
            return Err(NackReason::WrongState);
        }
        let slot = match (self.state.confirmed, self.running) {
            (Some(c), _) => c.other(),
            (None, Some(r)) => r.other(),
            (None, None) => Slot::A,
        };
        if Some(slot) == self.running {
            return Err(NackReason::WrongState);
        }
        Ok(slot)
    }

    /// Start receiving an image of `total_len` bytes (payload and trailer): picks
    /// the staging slot and erases its first sector (its header). A verified image
    /// waiting for `Activate` there is never dropped ([`NackReason::Busy`]): a `Begin`
    /// is not authenticated, so dropping it would let anyone on the bus cancel an
    /// update (and wear a sector each time). Activate it first: it boots on trial
    /// and is rolled back if it does not confirm itself.
    pub fn begin_image(&mut self, total_len: u32) -> Result<Slot, Error<F::Error>> {
        self.staging = None;
        // Without a key nothing could ever commit: refuse before erasing anything.
        if self.config.keys.is_empty() {
            return Err(NackReason::NoKey.into());
        }
        let slot = self.staging_slot()?;
        if total_len == 0 || total_len > self.layout.content_capacity() {
            return Err(NackReason::TooLarge.into());
        }
        if self.state.pending == Some(slot) {
            return Err(NackReason::Busy.into());
        }
        let base = self.layout.slot_offset(slot);
        self.flash
            .erase(base, base + self.layout.sector_len)
            .map_err(Error::Flash)?;
        self.staging = Some(Staging {
            slot,
            total_len,
            received: 0,
            erased_to: self.layout.sector_len,
            tail: [0xFF; MAX_WRITE],
            tail_len: 0,
        });
        Ok(slot)
    }

    /// Bytes of the image received so far (`None` without a transfer).
    pub fn received(&self) -> Option<u32> {
        self.staging.map(|s| s.received)
    }

    /// Program `len` bytes at slot-relative `offset`, erasing sectors ahead first.
    fn program(
        &mut self,
        s: &mut Staging,
        offset: u32,
        bytes: &[u8],
    ) -> Result<(), Error<F::Error>> {
        let base = self.layout.slot_offset(s.slot);
        let end = offset + bytes.len() as u32;
        while s.erased_to < end {
            self.flash
                .erase(
                    base + s.erased_to,
                    base + s.erased_to + self.layout.sector_len,
                )
                .map_err(Error::Flash)?;
            s.erased_to += self.layout.sector_len;
        }
        self.flash.write(base + offset, bytes).map_err(Error::Flash)
    }

    /// Append the next bytes of the image (`offset` must be what was received so far).
    pub fn write_chunk(&mut self, offset: u32, data: &[u8]) -> Result<(), Error<F::Error>> {
        let Some(mut s) = self.staging else {
            return Err(NackReason::NoTransfer.into());
        };
        if offset != s.received {
            return Err(NackReason::BadOffset.into());
        }
        if offset as u64 + data.len() as u64 > s.total_len as u64 {
            return Err(NackReason::Overrun.into());
        }
        // Drop the session while programming: a flash error leaves no half state.
        self.staging = None;
        let w = F::WRITE_SIZE;
        let mut data = data;
        // Program position (slot relative) of the tail's first byte.
        let tail_at = |s: &Staging| RECORD_LEN as u32 + s.received - s.tail_len as u32;
        if s.tail_len > 0 {
            let n = (w - s.tail_len).min(data.len());
            s.tail[s.tail_len..s.tail_len + n].copy_from_slice(&data[..n]);
            s.tail_len += n;
            s.received += n as u32;
            data = &data[n..];
            if s.tail_len == w {
                let at = tail_at(&s);
                let tail = s.tail;
                self.program(&mut s, at, &tail[..w])?;
                s.tail_len = 0;
            }
        }
        let whole = data.len() / w * w;
        if whole > 0 {
            let at = RECORD_LEN as u32 + s.received;
            self.program(&mut s, at, &data[..whole])?;
            s.received += whole as u32;
        }
        let rest = &data[whole..];
        s.tail[s.tail_len..s.tail_len + rest.len()].copy_from_slice(rest);
        s.tail_len += rest.len();
        s.received += rest.len() as u32;
        self.staging = Some(s);
        Ok(())
    }

    /// Finish the image: program what is left, verify it from flash against
    /// `crc32` (the CRC-32 announced in `Begin`), the signature and the image info,
    /// program the slot header and mark the slot pending. Any refusal leaves the
    /// confirmed slot and the boot state as they were.
    pub fn commit_image(&mut self, crc32: u32) -> Result<SlotHeader, Error<F::Error>> {
        let Some(mut s) = self.staging else {
            return Err(NackReason::NoTransfer.into());
        };
        if s.received != s.total_len {
            return Err(NackReason::Incomplete.into());
        }
        self.staging = None;
        if s.tail_len > 0 {
            let at = RECORD_LEN as u32 + s.received - s.tail_len as u32;
            let mut tail = s.tail;
            tail[s.tail_len..].fill(0xFF);
            self.program(&mut s, at, &tail[..F::WRITE_SIZE])?;
            s.tail_len = 0;
        }
        let base = self.layout.content_offset(s.slot);
        let (counter, info) =
            self.verify_content(base, s.total_len, crc32, self.state.firmware_counter)?;
        let header = SlotHeader {
            content_len: s.total_len,
            content_crc32: crc32,
            version: info.version,
            counter,
        };
        let at = self.layout.slot_offset(s.slot);
        self.flash
            .write(at, &header.encode())
            .map_err(Error::Flash)?;
        self.write_state(BootState {
            pending: Some(s.slot),
            trial_boots: 0,
            rolled_back: false,
            firmware_counter: counter,
            ..self.state
        })?;
        Ok(header)
    }

    /// Drop the transfer in progress (the staging slot stays invalid).
    pub fn abort_image(&mut self) {
        self.staging = None;
    }

    /// Whether a verified image waits to be booted (pending and not running).
    pub fn activation_ready(&self) -> bool {
        self.state.pending.is_some() && self.state.pending != self.running
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::RamFlash;

    #[test]
    fn the_newer_copy_wins_even_across_the_sequence_wrap() {
        assert!(newer(1, 0) && newer(0, u32::MAX) && !newer(u32::MAX, 0) && !newer(5, 5));
        for (first, second) in [(7u32, 8u32), (u32::MAX, 0)] {
            let mut flash = RamFlash::new(6);
            let old = BootState {
                sequence: first,
                confirmed: Some(Slot::A),
                ..BootState::default()
            };
            let new = BootState {
                sequence: second,
                confirmed: Some(Slot::B),
                ..BootState::default()
            };
            // Newer copy in either position.
            for (a, b) in [(old, new), (new, old)] {
                flash.erase(0, 2 * 4096).unwrap();
                flash.write(0, &a.encode()).unwrap();
                flash.write(4096, &b.encode()).unwrap();
                let config = Config {
                    keys: protocol::auth::KeyRing::one(protocol::auth::DEV_PUBLIC_KEY),
                    node: NodeId::new(1).unwrap(),
                    max_trial_boots: 1,
                };
                let m = SlotManager::open(flash.clone(), config).unwrap();
                assert_eq!(m.state(), new);
            }
        }
    }
}
