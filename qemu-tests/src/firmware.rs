//! Firmware for flash slots and the boards' flash files (host side).
//!
//! A slot image is `bootloader::ImageInfo` (version, body length) followed by the
//! body: the image's ELF executable with its section headers dropped and the file
//! cut after the last byte a `PT_LOAD` segment needs (the symbol tables go, the boot
//! stage reads only the program headers and segments). The host seals it per board
//! (`protocol::auth`, target `Firmware`) when it uploads it (`host_ops::flash`).
//!
//! The board's flash is a 1 MiB file mapped into QEMU as ivshmem memory
//! ([`FLASH_SIZE`]); it has the geometry of `bootloader::sim::FileFlash` (4 KiB
//! sectors), so [`provision`] writes the factory image with the same slot manager the
//! board runs.

use bootloader::elf::{Elf, ElfError, SECTION_FIELDS};
use bootloader::sim::{FileFlash, SIM_ERASE_SIZE};
use bootloader::{Config, ImageInfo, SlotManager};
use protocol::NodeId;
use protocol::auth::SigningKey;
use protocol::messages::BulkTarget;
use std::path::Path;

/// Size of a board's flash file (a power of two: it is a PCI BAR).
pub const FLASH_SIZE: usize = 1 << 20;
/// The flash in erase sectors.
pub const FLASH_SECTORS: usize = FLASH_SIZE / SIM_ERASE_SIZE;

/// The slot body of an ELF executable: section headers dropped, file cut after the
/// ELF header, program headers and loaded segment bytes ([`Elf::load_end`]).
pub fn slot_body(elf: &[u8]) -> Result<Vec<u8>, String> {
    let parsed = Elf::parse(elf).map_err(|e| e.to_string())?;
    let end = parsed.load_end().map_err(|e| match e {
        ElfError::Truncated => "segments beyond the end of the file".to_string(),
        e => e.to_string(),
    })?;
    let end = usize::try_from(end).map_err(|e| e.to_string())?;
    let mut body = elf[..end].to_vec();
    // e_shoff, e_shnum, e_shstrndx: no section headers.
    for field in SECTION_FIELDS {
        body[field].fill(0);
    }
    Ok(body)
}

/// The slot image of the built image `name` (see [`crate::paths::image`]) as `version`.
pub fn slot_image(name: &str, version: [u8; 3]) -> crate::Result<Vec<u8>> {
    let path = crate::paths::image(name);
    let elf = std::fs::read(&path).map_err(crate::Error::io(format!("read {}", path.display())))?;
    let body =
        slot_body(&elf).map_err(|e| crate::Error::Failed(format!("{}: {e}", path.display())))?;
    Ok(ImageInfo::build(version, &body))
}

/// Create the flash file `path` (erased, [`FLASH_SIZE`]) holding `image` as the
/// confirmed factory image of board `node`, sealed with `key` and counter 1, as a
/// production line would.
pub fn provision(path: &Path, node: NodeId, image: &[u8], key: &SigningKey) -> crate::Result<()> {
    let _ = std::fs::remove_file(path);
    let fail = |e: String| crate::Error::Failed(format!("provision {}: {e}", path.display()));
    let flash = FileFlash::open(path, FLASH_SECTORS)
        .map_err(crate::Error::io(format!("create {}", path.display())))?;
    let config = Config {
        keys: protocol::auth::KeyRing::one(key.public_key()),
        node,
        max_trial_boots: 1,
    };
    let mut m = SlotManager::open(flash, config).map_err(|e| fail(e.to_string()))?;
    let sealed = protocol::auth::seal(key, BulkTarget::Firmware, node, 1, image)
        .map_err(|e| fail(e.to_string()))?;
    let e = |e: bootloader::Error<_>| fail(e.to_string());
    m.begin_image(sealed.len() as u32).map_err(e)?;
    m.write_chunk(0, &sealed).map_err(e)?;
    m.commit_image(protocol::crc::crc32(&sealed)).map_err(e)?;
    m.boot_decision().map_err(e)?;
    m.confirm_healthy().map_err(e)
}

/// The boot state and raw bytes of a flash file (read while QEMU may map it).
pub fn read_flash(path: &Path) -> crate::Result<(bootloader::BootState, Vec<u8>)> {
    let bytes =
        std::fs::read(path).map_err(crate::Error::io(format!("read {}", path.display())))?;
    let flash = FileFlash::open(path, FLASH_SECTORS)
        .map_err(crate::Error::io(format!("open {}", path.display())))?;
    let config = Config {
        keys: protocol::auth::KeyRing::EMPTY,
        node: NodeId::new(1).ok_or_else(|| crate::Error::Failed("node id".into()))?,
        max_trial_boots: 1,
    };
    let m = SlotManager::open(flash, config).map_err(|e| crate::Error::Failed(e.to_string()))?;
    Ok((m.state(), bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_body_keeps_headers_and_segments_and_drops_the_rest() {
        // ELF header + one program header (PT_LOAD, file bytes 0x100..0x180), then
        // 0x80 bytes of "section data" that must go.
        let mut elf = vec![0u8; 0x200];
        elf[..6].copy_from_slice(b"\x7fELF\x02\x01");
        elf[0x20] = 0x40; // e_phoff
        elf[0x28] = 0x80; // e_shoff (dropped)
        elf[0x36] = 56; // e_phentsize
        elf[0x38] = 1; // e_phnum
        elf[0x3C] = 3; // e_shnum (dropped)
        elf[0x40] = 1; // p_type PT_LOAD
        elf[0x48] = 0x00;
        elf[0x49] = 0x01; // p_offset 0x100
        elf[0x60] = 0x80; // p_filesz
        let body = slot_body(&elf).unwrap();
        assert_eq!(body.len(), 0x180);
        assert_eq!(body[0x28], 0);
        assert_eq!(body[0x3C], 0);
        assert_eq!(body[0x40..0x100], elf[0x40..0x100]);
        assert!(slot_body(b"not an elf").is_err());
        let mut cut = elf.clone();
        cut.truncate(0x150);
        assert!(slot_body(&cut).is_err());
    }
}
