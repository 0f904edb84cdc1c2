//! # bootloader: A/B firmware slots in NOR flash with trial boot and rollback
//!
//! `#![no_std]`, no allocation, generic over `embedded-storage`'s
//! [`NorFlash`](embedded_storage::nor_flash::NorFlash). See ARCHITECTURE.md,
//! "Firmware updates", for how the host flashes a board.
//!
//! ## Flash layout
//!
//! With `E` the flash's erase size and `S = ((capacity - 2E) / 2)` rounded down to a
//! multiple of `E`:
//!
//! | offset     | length | content                                              |
//! |------------|--------|------------------------------------------------------|
//! | 0          | E      | boot-state record, copy 0 ([`BootState`])            |
//! | E          | E      | boot-state record, copy 1                            |
//! | 2E         | S      | slot A: [`SlotHeader`] (32 bytes), then the content  |
//! | 2E + S     | S      | slot B                                               |
//!
//! The content of a slot is the upload as received: `payload || auth trailer`
//! ([`protocol::auth`], target `Firmware`), and the payload starts with an
//! [`ImageInfo`] (magic, version, body length).
//!
//! ## Power-cut safety
//! The boot state is written alternately into its two copies with a sequence
//! number and a CRC-32: an update erases and programs the copy *not* holding the
//! current state, so a cut at any point leaves the previous record intact and it is
//! read back at the next boot. A slot's header is programmed only after the whole
//! content verified, and before the state that names the slot pending, so a cut
//! while receiving, verifying or marking leaves the confirmed slot and the state as
//! they were. The staging slot is never the confirmed one.
//!
//! ## State machine
//! - [`SlotManager::begin_image`] / [`write_chunk`](SlotManager::write_chunk) /
//!   [`commit_image`](SlotManager::commit_image): stream an image into the staging
//!   slot (erase and program as the bytes come, no copy in RAM), verify length, CRC
//!   and signature from flash, program the header, mark the slot **pending**.
//! - [`SlotManager::boot_decision`] at reset: a pending slot that has trial boots
//!   left boots in **trial** (the attempt is recorded first); a pending slot without
//!   attempts left was not confirmed in time and is dropped (**rollback**): the
//!   confirmed slot boots. No valid image: stay in the bootloader.
//! - [`SlotManager::confirm_healthy`]: the trial image declares itself good; it
//!   becomes the confirmed slot. The image must do so within its deadline
//!   ([`TrialDeadline`]), else the board resets and the next decision rolls back.
//!
//! ## Image bodies
//! The payload after the [`ImageInfo`] is the firmware's ELF64 executable; [`elf`]
//! reads it (the boot stage's loader, the host tools that cut slot bodies and report
//! image sizes).
//!
//! [`FirmwareReceiver`] answers `BulkRequest`s with target `Firmware` (Begin, Chunk,
//! Commit, Activate, Abort) with protocol's upload session
//! (`protocol::bulk::BulkSession`), the slot manager's staging slot as its sink.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

pub mod elf;
mod format;
mod manager;
mod receiver;
#[cfg(any(test, feature = "std"))]
pub mod sim;

pub use format::{
    BootState, IMAGE_INFO_LEN, IMAGE_INFO_MAGIC, ImageInfo, RECORD_LEN, SLOT_MAGIC, STATE_MAGIC,
    Slot, SlotHeader,
};
pub use manager::{BootDecision, BootMode, Config, Error, Layout, SlotManager};
pub use receiver::{FirmwareReceiver, TrialDeadline};
