//! The boot stage's image loader: an ELF64 x86_64 executable (the slot body after
//! the image info) is checked, its `PT_LOAD` segments are copied from flash into RAM
//! at their physical addresses (the rest of each segment zeroed) and its 64-bit entry
//! is called with the [`Handoff`](crate::handoff::Handoff).
//!
//! Only program headers and segment contents are read: section headers may be absent
//! (the slot images drop them). Every segment must lie in
//! [`LOAD_START`]..[`LOAD_END`], above the boot stage itself, and the entry inside a
//! segment; anything else is refused before a byte of RAM is written. The headers are
//! parsed by the image format's ELF reader ([`bootloader::elf`]) as they are read
//! from flash.

use bootloader::elf::{EHDR_LEN, FileHeader, PHDR_LEN, ProgramHeader};
use embedded_storage::nor_flash::ReadNorFlash;
use heapless::Vec;

#[cfg(not(test))]
use crate::handoff::{HANDOFF_MAGIC, Handoff};

/// Lowest address an application segment may occupy (images link at 4 MiB).
pub const LOAD_START: u64 = 0x40_0000;
/// End of the load window (the QEMU boards have 32 MiB of RAM).
pub const LOAD_END: u64 = 0x100_0000;
/// Most `PT_LOAD` segments an image may have.
pub const MAX_SEGMENTS: usize = 8;

/// Why an image cannot be loaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadError {
    /// Reading the flash failed.
    Flash,
    /// Not an ELF64 little-endian x86_64 executable.
    NotElf,
    /// Program headers outside the image or of the wrong size.
    BadHeaders,
    /// No `PT_LOAD` segment, or more than [`MAX_SEGMENTS`].
    Segments,
    /// A segment's file bytes lie outside the image, or its file size exceeds its
    /// memory size.
    Truncated,
    /// A segment outside the load window.
    Outside {
        /// Its physical address.
        addr: u64,
        /// Its memory size.
        len: u64,
    },
    /// The entry point is not inside a loaded segment.
    Entry(u64),
}

/// One segment to copy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    /// Physical load address.
    pub addr: u64,
    /// Offset of its bytes in the image.
    pub offset: u32,
    /// Bytes copied from the image.
    pub file_len: u32,
    /// Bytes in memory (the rest is zeroed).
    pub mem_len: u64,
}

/// A checked image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadPlan {
    /// The 64-bit entry point.
    pub entry: u64,
    /// The segments.
    pub segments: Vec<Segment, MAX_SEGMENTS>,
}

/// Check the ELF image of `len` bytes at `base` in `flash`, refusing segments that
/// would start below `lowest` (the end of the running boot stage, or above).
pub fn plan<F: ReadNorFlash>(
    flash: &mut F,
    base: u32,
    len: u32,
    lowest: u64,
) -> Result<LoadPlan, LoadError> {
    let mut ehdr = [0u8; EHDR_LEN];
    if (len as usize) < EHDR_LEN {
        return Err(LoadError::NotElf);
    }
    flash.read(base, &mut ehdr).map_err(|_| LoadError::Flash)?;
    let header = FileHeader::parse(&ehdr).map_err(|_| LoadError::NotElf)?;
    if !header.is_x86_64_executable() {
        return Err(LoadError::NotElf);
    }
    let entry = header.entry;
    let file_len = u64::from(len);
    if usize::from(header.phentsize) != PHDR_LEN || header.program_headers_end(file_len).is_err() {
        return Err(LoadError::BadHeaders);
    }
    let low = lowest.max(LOAD_START);
    let mut segments = Vec::new();
    for i in 0..header.phnum {
        let mut raw = [0u8; PHDR_LEN];
        let at = header
            .program_header_offset(i, file_len)
            .map_err(|_| LoadError::BadHeaders)?;
        // Within the image (`at` + PHDR_LEN <= len), so within the flash.
        let at = base.checked_add(at as u32).ok_or(LoadError::BadHeaders)?;
        flash.read(at, &mut raw).map_err(|_| LoadError::Flash)?;
        let ph = ProgramHeader::parse(&raw).map_err(|_| LoadError::BadHeaders)?;
        if !ph.is_load() {
            continue;
        }
        let (offset, addr, file_len, mem_len) = (ph.offset, ph.paddr, ph.file_len, ph.mem_len);
        if file_len > mem_len || ph.file_end().is_none_or(|end| end > u64::from(len)) {
            return Err(LoadError::Truncated);
        }
        if mem_len == 0 {
            continue;
        }
        if addr < low || addr.checked_add(mem_len).is_none_or(|end| end > LOAD_END) {
            return Err(LoadError::Outside { addr, len: mem_len });
        }
        segments
            .push(Segment {
                addr,
                offset: offset as u32,
                file_len: file_len as u32,
                mem_len,
            })
            .map_err(|_| LoadError::Segments)?;
    }
    if segments.is_empty() {
        return Err(LoadError::Segments);
    }
    if !segments
        .iter()
        .any(|s| entry >= s.addr && entry < s.addr + s.mem_len)
    {
        return Err(LoadError::Entry(entry));
    }
    Ok(LoadPlan { entry, segments })
}

/// Copy the planned segments from the image at `base` into RAM.
///
/// # Safety
/// The segments' memory must be free RAM that nothing in use lives in (the plan
/// keeps them in the load window above the boot stage).
pub unsafe fn load<F: ReadNorFlash>(
    flash: &mut F,
    base: u32,
    plan: &LoadPlan,
) -> Result<(), LoadError> {
    for s in &plan.segments {
        // SAFETY: caller contract; the plan bounds each segment to the load window.
        let mem = unsafe { core::slice::from_raw_parts_mut(s.addr as *mut u8, s.mem_len as usize) };
        let (file, zero) = mem.split_at_mut(s.file_len as usize);
        flash
            .read(base + s.offset, file)
            .map_err(|_| LoadError::Flash)?;
        zero.fill(0);
    }
    Ok(())
}

/// Jump to a loaded image's 64-bit entry with the handoff in `rdi`/`rsi`.
///
/// # Safety
/// `entry` must be the entry of an image just loaded with [`load`].
#[cfg(not(test))]
pub unsafe fn jump(entry: u64, handoff: Handoff) -> ! {
    // SAFETY: caller contract; the image sets up its own stack, paging and GDT.
    unsafe {
        core::arch::asm!(
            "cli",
            "jmp {entry}",
            entry = in(reg) entry,
            in("rdi") HANDOFF_MAGIC,
            in("rsi") handoff.encode(),
            options(noreturn)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flash::MemFlash;
    use bootloader::elf::{EM_X86_64, ET_EXEC};

    /// A minimal ELF64 executable: header, `phnum` program headers, segment bytes.
    fn elf(entry: u64, segments: &[(u32, u64, u64, u64)]) -> std::vec::Vec<u8> {
        let mut b = vec![0u8; 4096];
        b[..4].copy_from_slice(b"\x7fELF");
        b[4] = 2;
        b[5] = 1;
        b[6] = 1;
        b[16..18].copy_from_slice(&ET_EXEC.to_le_bytes());
        b[18..20].copy_from_slice(&EM_X86_64.to_le_bytes());
        b[24..32].copy_from_slice(&entry.to_le_bytes());
        b[32..40].copy_from_slice(&64u64.to_le_bytes());
        b[54..56].copy_from_slice(&56u16.to_le_bytes());
        b[56..58].copy_from_slice(&(segments.len() as u16).to_le_bytes());
        for (i, &(kind, addr, file_len, mem_len)) in segments.iter().enumerate() {
            let p = 64 + 56 * i;
            b[p..p + 4].copy_from_slice(&kind.to_le_bytes());
            b[p + 8..p + 16].copy_from_slice(&1024u64.to_le_bytes());
            b[p + 16..p + 24].copy_from_slice(&addr.to_le_bytes());
            b[p + 24..p + 32].copy_from_slice(&addr.to_le_bytes());
            b[p + 32..p + 40].copy_from_slice(&file_len.to_le_bytes());
            b[p + 40..p + 48].copy_from_slice(&mem_len.to_le_bytes());
        }
        b
    }

    fn plan_of(image: &mut [u8], lowest: u64) -> Result<LoadPlan, LoadError> {
        let len = image.len() as u32;
        // SAFETY: the buffer outlives the flash, which is used only here.
        let mut flash = unsafe { MemFlash::new(image.as_mut_ptr(), image.len()) };
        plan(&mut flash, 0, len, lowest)
    }

    #[test]
    fn a_well_formed_image_is_planned_segment_by_segment() {
        let mut img = elf(
            0x40_0010,
            &[
                (1, 0x40_0000, 2048, 8192),
                (4, 0, 0, 0),
                (1, 0x50_0000, 0, 4096),
            ],
        );
        let p = plan_of(&mut img, 0x20_0000).unwrap();
        assert_eq!(p.entry, 0x40_0010);
        assert_eq!(
            p.segments.as_slice(),
            &[
                Segment {
                    addr: 0x40_0000,
                    offset: 1024,
                    file_len: 2048,
                    mem_len: 8192
                },
                Segment {
                    addr: 0x50_0000,
                    offset: 1024,
                    file_len: 0,
                    mem_len: 4096
                },
            ]
        );
    }

    #[test]
    fn bad_images_are_refused_before_loading() {
        let mut not_elf = vec![0u8; 4096];
        assert_eq!(plan_of(&mut not_elf, 0), Err(LoadError::NotElf));
        let mut short = vec![0x7f; 10];
        assert_eq!(plan_of(&mut short, 0), Err(LoadError::NotElf));
        // Below the load window, over the boot stage, past its end, beyond the file.
        let mut low = elf(0x10_0000, &[(1, 0x10_0000, 16, 16)]);
        assert_eq!(
            plan_of(&mut low, 0),
            Err(LoadError::Outside {
                addr: 0x10_0000,
                len: 16
            })
        );
        let mut over_stage = elf(0x40_0000, &[(1, 0x40_0000, 16, 16)]);
        assert!(matches!(
            plan_of(&mut over_stage, 0x40_1000),
            Err(LoadError::Outside { .. })
        ));
        let mut high = elf(0xFF_F000, &[(1, 0xFF_F000, 16, 0x2000)]);
        assert!(matches!(
            plan_of(&mut high, 0),
            Err(LoadError::Outside { .. })
        ));
        let mut cut = elf(0x40_0000, &[(1, 0x40_0000, 4000, 4000)]);
        assert_eq!(plan_of(&mut cut, 0), Err(LoadError::Truncated));
        let mut grow = elf(0x40_0000, &[(1, 0x40_0000, 32, 16)]);
        assert_eq!(plan_of(&mut grow, 0), Err(LoadError::Truncated));
        let mut entry = elf(0x60_0000, &[(1, 0x40_0000, 16, 16)]);
        assert_eq!(plan_of(&mut entry, 0), Err(LoadError::Entry(0x60_0000)));
        let mut none = elf(0x40_0000, &[(4, 0, 0, 0)]);
        assert_eq!(plan_of(&mut none, 0), Err(LoadError::Segments));
        let mut many = elf(0x40_0000, &[(1, 0x40_0000, 16, 16); 9]);
        assert_eq!(plan_of(&mut many, 0), Err(LoadError::Segments));
        let mut headers = elf(0x40_0000, &[(1, 0x40_0000, 16, 16)]);
        headers[56..58].copy_from_slice(&200u16.to_le_bytes());
        assert_eq!(plan_of(&mut headers, 0), Err(LoadError::BadHeaders));
    }
}
