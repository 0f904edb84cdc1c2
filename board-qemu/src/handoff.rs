//! What the boot stage tells the image it starts from a flash slot.
//!
//! The boot stage jumps to the image's 64-bit entry (`slot_start`, see `boot.rs`) with
//! `rdi` = [`HANDOFF_MAGIC`] and `rsi` = [`Handoff::encode`]; the entry stores both. An
//! image booted directly by QEMU (`-kernel image.elf`, PVH) has no handoff.

use bootloader::Slot;

/// Marks a valid handoff in `rdi` ("VBOOTSTG").
pub const HANDOFF_MAGIC: u64 = 0x4754_5354_4f4f_4256;

/// The slot the boot stage started and how.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Handoff {
    /// The slot the image was loaded from.
    pub slot: Slot,
    /// Booted on trial: the image must confirm itself before its deadline.
    pub trial: bool,
}

impl Handoff {
    /// The handoff word: bit 0 the slot (0 = A, 1 = B), bit 8 trial.
    pub const fn encode(self) -> u64 {
        (self.slot.index() as u64) | ((self.trial as u64) << 8)
    }

    /// Decode `(magic, word)`; `None` without the magic or with unknown bits.
    pub const fn decode(magic: u64, word: u64) -> Option<Handoff> {
        if magic != HANDOFF_MAGIC || word & !0x101 != 0 {
            return None;
        }
        let slot = if word & 1 == 0 { Slot::A } else { Slot::B };
        Some(Handoff {
            slot,
            trial: word & 0x100 != 0,
        })
    }
}

#[cfg(not(test))]
unsafe extern "C" {
    /// Written by `slot_start` (zero after a PVH boot).
    static board_qemu_handoff: [u64; 2];
}

/// The handoff of this boot, if the boot stage started the image.
#[cfg(not(test))]
pub fn handoff() -> Option<Handoff> {
    // SAFETY: written once by the boot stub before Rust runs; read-only afterwards.
    let [magic, word] = unsafe { core::ptr::read_volatile(&raw const board_qemu_handoff) };
    Handoff::decode(magic, word)
}

/// Host tests: never started by a boot stage.
#[cfg(test)]
pub fn handoff() -> Option<Handoff> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn handoff_round_trips_and_rejects_foreign_words() {
        for slot in [Slot::A, Slot::B] {
            for trial in [false, true] {
                let h = Handoff { slot, trial };
                assert_eq!(Handoff::decode(HANDOFF_MAGIC, h.encode()), Some(h));
            }
        }
        assert_eq!(
            Handoff::encode(Handoff {
                slot: Slot::B,
                trial: true
            }),
            0x101
        );
        assert_eq!(Handoff::decode(0, 0), None);
        assert_eq!(Handoff::decode(HANDOFF_MAGIC, 0x2), None);
    }
}
