//! ELF64 little-endian reader: the file header, program headers (the `PT_LOAD`
//! segments a loader copies) and section headers, bounds-checked, without
//! allocation; malformed input is a typed [`ElfError`], never a panic.
//!
//! A slot image's body is the firmware's ELF executable (see the crate docs), so the
//! reader lives with the image format: the boot stage (`board-qemu`'s loader) parses
//! the headers it reads from flash with [`FileHeader::parse`] and
//! [`ProgramHeader::parse`]; the host tools parse whole files with [`Elf`] (the slot
//! body cut after the loaded bytes, [`Elf::load_end`]; image section sizes).
//!
//! Only what those need is read: the identification (magic, class, data encoding),
//! type, machine, entry and the header tables; no relocation, symbols or notes.

/// Length of the ELF64 file header.
pub const EHDR_LEN: usize = 64;
/// Length of an ELF64 program header.
pub const PHDR_LEN: usize = 56;
/// Length of an ELF64 section header.
pub const SHDR_LEN: usize = 64;
/// Program header type of a loadable segment.
pub const PT_LOAD: u32 = 1;
/// File type of an executable.
pub const ET_EXEC: u16 = 2;
/// Machine x86_64.
pub const EM_X86_64: u16 = 62;
/// Section type without file contents (`.bss`).
pub const SHT_NOBITS: u32 = 8;
/// Section flag: writable.
pub const SHF_WRITE: u64 = 0x1;
/// Section flag: occupies memory at run time.
pub const SHF_ALLOC: u64 = 0x2;

/// Why bytes are not a readable ELF64 file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElfError {
    /// Not an ELF64 little-endian file (magic, class or data encoding), or shorter
    /// than its file header.
    NotElf,
    /// A header table's entry size is not the ELF64 one.
    EntrySize,
    /// A header table, or the bytes a segment names, lie beyond the file.
    Truncated,
}

impl core::fmt::Display for ElfError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ElfError::NotElf => "not an ELF64 little-endian file",
            ElfError::EntrySize => "header table entry size is not ELF64's",
            ElfError::Truncated => "truncated ELF",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ElfError {}

fn bytes_at<const N: usize>(b: &[u8], at: usize) -> Result<[u8; N], ElfError> {
    b.get(at..at.checked_add(N).ok_or(ElfError::Truncated)?)
        .and_then(|s| s.try_into().ok())
        .ok_or(ElfError::Truncated)
}

fn u16_at(b: &[u8], at: usize) -> Result<u16, ElfError> {
    bytes_at(b, at).map(u16::from_le_bytes)
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, ElfError> {
    bytes_at(b, at).map(u32::from_le_bytes)
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, ElfError> {
    bytes_at(b, at).map(u64::from_le_bytes)
}

/// The ELF64 file header (the fields this reader uses).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileHeader {
    /// `e_type` ([`ET_EXEC`] for an executable).
    pub kind: u16,
    /// `e_machine` ([`EM_X86_64`]).
    pub machine: u16,
    /// `e_entry`: the entry point.
    pub entry: u64,
    /// `e_phoff`: file offset of the program headers.
    pub phoff: u64,
    /// `e_shoff`: file offset of the section headers.
    pub shoff: u64,
    /// `e_phentsize`.
    pub phentsize: u16,
    /// `e_phnum`.
    pub phnum: u16,
    /// `e_shentsize`.
    pub shentsize: u16,
    /// `e_shnum`.
    pub shnum: u16,
}

/// Byte ranges of the file header fields that locate the section headers
/// (`e_shoff`; `e_shnum` with `e_shstrndx`): zero them to drop the sections.
pub const SECTION_FIELDS: [core::ops::Range<usize>; 2] = [0x28..0x30, 0x3C..0x40];

impl FileHeader {
    /// Parse the first [`EHDR_LEN`] bytes of `bytes`.
    pub fn parse(bytes: &[u8]) -> Result<Self, ElfError> {
        if bytes.len() < EHDR_LEN || bytes[..4] != *b"\x7fELF" || bytes[4] != 2 || bytes[5] != 1 {
            return Err(ElfError::NotElf);
        }
        Ok(FileHeader {
            kind: u16_at(bytes, 16)?,
            machine: u16_at(bytes, 18)?,
            entry: u64_at(bytes, 24)?,
            phoff: u64_at(bytes, 32)?,
            shoff: u64_at(bytes, 40)?,
            phentsize: u16_at(bytes, 54)?,
            phnum: u16_at(bytes, 56)?,
            shentsize: u16_at(bytes, 58)?,
            shnum: u16_at(bytes, 60)?,
        })
    }

    /// Whether this is an x86_64 executable.
    pub fn is_x86_64_executable(&self) -> bool {
        self.kind == ET_EXEC && self.machine == EM_X86_64
    }

    /// File offset of program header `index`, checking the entry size and that the
    /// whole table ends within `file_len` bytes.
    pub fn program_header_offset(&self, index: u16, file_len: u64) -> Result<u64, ElfError> {
        table_entry(
            self.phoff,
            self.phentsize,
            self.phnum,
            PHDR_LEN,
            index,
            file_len,
        )
    }

    /// End of the program header table (offset + its length), checked against
    /// `file_len`.
    pub fn program_headers_end(&self, file_len: u64) -> Result<u64, ElfError> {
        table_entry(
            self.phoff,
            self.phentsize,
            self.phnum,
            PHDR_LEN,
            self.phnum,
            file_len,
        )
    }
}

/// Offset of entry `index` (at most `count`: the end) of a table of `count` entries
/// of `entry_len` bytes at `offset`, the table within `file_len`.
fn table_entry(
    offset: u64,
    entry_size: u16,
    count: u16,
    entry_len: usize,
    index: u16,
    file_len: u64,
) -> Result<u64, ElfError> {
    if count > 0 && usize::from(entry_size) != entry_len {
        return Err(ElfError::EntrySize);
    }
    let entry = entry_len as u64;
    let end = offset
        .checked_add(u64::from(count) * entry)
        .ok_or(ElfError::Truncated)?;
    if end > file_len || index > count {
        return Err(ElfError::Truncated);
    }
    Ok(offset + u64::from(index) * entry)
}

/// An ELF64 program header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProgramHeader {
    /// `p_type` ([`PT_LOAD`] for a loadable segment).
    pub kind: u32,
    /// `p_offset`: file offset of the segment's bytes.
    pub offset: u64,
    /// `p_vaddr`.
    pub vaddr: u64,
    /// `p_paddr`: the physical load address.
    pub paddr: u64,
    /// `p_filesz`: bytes in the file.
    pub file_len: u64,
    /// `p_memsz`: bytes in memory (past `file_len` zeroed).
    pub mem_len: u64,
}

impl ProgramHeader {
    /// Parse the first [`PHDR_LEN`] bytes of `bytes`.
    pub fn parse(bytes: &[u8]) -> Result<Self, ElfError> {
        if bytes.len() < PHDR_LEN {
            return Err(ElfError::Truncated);
        }
        Ok(ProgramHeader {
            kind: u32_at(bytes, 0)?,
            offset: u64_at(bytes, 8)?,
            vaddr: u64_at(bytes, 16)?,
            paddr: u64_at(bytes, 24)?,
            file_len: u64_at(bytes, 32)?,
            mem_len: u64_at(bytes, 40)?,
        })
    }

    /// Whether this is a loadable segment.
    pub fn is_load(&self) -> bool {
        self.kind == PT_LOAD
    }

    /// End of the segment's file bytes (`None` past `u64::MAX`).
    pub fn file_end(&self) -> Option<u64> {
        self.offset.checked_add(self.file_len)
    }
}

/// An ELF64 section header (the fields this reader uses).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SectionHeader {
    /// `sh_type` ([`SHT_NOBITS`] for `.bss`).
    pub kind: u32,
    /// `sh_flags` ([`SHF_ALLOC`], [`SHF_WRITE`], ...).
    pub flags: u64,
    /// `sh_size`.
    pub size: u64,
}

impl SectionHeader {
    /// Parse the first [`SHDR_LEN`] bytes of `bytes`.
    pub fn parse(bytes: &[u8]) -> Result<Self, ElfError> {
        if bytes.len() < SHDR_LEN {
            return Err(ElfError::Truncated);
        }
        Ok(SectionHeader {
            kind: u32_at(bytes, 4)?,
            flags: u64_at(bytes, 8)?,
            size: u64_at(bytes, 32)?,
        })
    }
}

/// An ELF64 file in memory.
#[derive(Clone, Copy, Debug)]
pub struct Elf<'a> {
    bytes: &'a [u8],
    header: FileHeader,
}

impl<'a> Elf<'a> {
    /// Parse the file header of `bytes` (the tables are checked as they are read).
    pub fn parse(bytes: &'a [u8]) -> Result<Self, ElfError> {
        Ok(Elf {
            bytes,
            header: FileHeader::parse(bytes)?,
        })
    }

    /// The file header.
    pub fn header(&self) -> &FileHeader {
        &self.header
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The program headers, in file order.
    pub fn program_headers(
        &self,
    ) -> impl Iterator<Item = Result<ProgramHeader, ElfError>> + use<'a> {
        let (bytes, header) = (self.bytes, self.header);
        (0..header.phnum).map(move |i| {
            let at = header.program_header_offset(i, bytes.len() as u64)?;
            ProgramHeader::parse(bytes.get(at as usize..).ok_or(ElfError::Truncated)?)
        })
    }

    /// The section headers, in file order.
    pub fn section_headers(
        &self,
    ) -> impl Iterator<Item = Result<SectionHeader, ElfError>> + use<'a> {
        let (bytes, header) = (self.bytes, self.header);
        (0..header.shnum).map(move |i| {
            let at = table_entry(
                header.shoff,
                header.shentsize,
                header.shnum,
                SHDR_LEN,
                i,
                bytes.len() as u64,
            )?;
            SectionHeader::parse(bytes.get(at as usize..).ok_or(ElfError::Truncated)?)
        })
    }

    /// The end of what a loader reads: the file header, the program headers and every
    /// `PT_LOAD` segment's file bytes, all within the file.
    pub fn load_end(&self) -> Result<u64, ElfError> {
        let file_len = self.bytes.len() as u64;
        let mut end = (EHDR_LEN as u64).max(self.header.program_headers_end(file_len)?);
        for ph in self.program_headers() {
            let ph = ph?;
            if ph.is_load() {
                end = end.max(ph.file_end().ok_or(ElfError::Truncated)?);
            }
        }
        if end > file_len {
            return Err(ElfError::Truncated);
        }
        Ok(end)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal ELF64 x86_64 executable: header, program headers at 64, two
    /// sections at 0x200, segment bytes at 0x100.. (`(type, paddr, filesz, memsz)`).
    fn elf(entry: u64, segments: &[(u32, u64, u64, u64)]) -> std::vec::Vec<u8> {
        let mut b = std::vec![0u8; 0x300];
        b[..7].copy_from_slice(b"\x7fELF\x02\x01\x01");
        b[16..18].copy_from_slice(&ET_EXEC.to_le_bytes());
        b[18..20].copy_from_slice(&EM_X86_64.to_le_bytes());
        b[24..32].copy_from_slice(&entry.to_le_bytes());
        b[32..40].copy_from_slice(&64u64.to_le_bytes());
        b[40..48].copy_from_slice(&0x200u64.to_le_bytes());
        b[54..56].copy_from_slice(&56u16.to_le_bytes());
        b[56..58].copy_from_slice(&(segments.len() as u16).to_le_bytes());
        b[58..60].copy_from_slice(&64u16.to_le_bytes());
        b[60..62].copy_from_slice(&2u16.to_le_bytes());
        for (i, &(kind, addr, file_len, mem_len)) in segments.iter().enumerate() {
            let p = 64 + 56 * i;
            b[p..p + 4].copy_from_slice(&kind.to_le_bytes());
            b[p + 8..p + 16].copy_from_slice(&(0x100 + 0x10 * i as u64).to_le_bytes());
            b[p + 16..p + 24].copy_from_slice(&(addr + 0x1000).to_le_bytes());
            b[p + 24..p + 32].copy_from_slice(&addr.to_le_bytes());
            b[p + 32..p + 40].copy_from_slice(&file_len.to_le_bytes());
            b[p + 40..p + 48].copy_from_slice(&mem_len.to_le_bytes());
        }
        // .text (PROGBITS, ALLOC) of 0x40, .bss (NOBITS, ALLOC | WRITE) of 0x80.
        for (i, (kind, flags, size)) in [(1u32, 0x6u64, 0x40u64), (8, 0x3, 0x80)]
            .into_iter()
            .enumerate()
        {
            let s = 0x200 + 64 * i;
            b[s + 4..s + 8].copy_from_slice(&kind.to_le_bytes());
            b[s + 8..s + 16].copy_from_slice(&flags.to_le_bytes());
            b[s + 32..s + 40].copy_from_slice(&size.to_le_bytes());
        }
        b
    }

    #[test]
    fn a_hand_built_file_reads_back_its_headers_segments_and_sections() {
        let bytes = elf(0x40_0010, &[(1, 0x40_0000, 0x10, 0x1000), (4, 0, 0, 0)]);
        let e = Elf::parse(&bytes).unwrap();
        let h = e.header();
        assert!(h.is_x86_64_executable());
        assert_eq!(
            (h.entry, h.phoff, h.phnum, h.shoff, h.shnum),
            (0x40_0010, 64, 2, 0x200, 2)
        );
        let ph: std::vec::Vec<_> = e.program_headers().collect::<Result<_, _>>().unwrap();
        assert_eq!(
            ph,
            [
                ProgramHeader {
                    kind: PT_LOAD,
                    offset: 0x100,
                    vaddr: 0x40_1000,
                    paddr: 0x40_0000,
                    file_len: 0x10,
                    mem_len: 0x1000
                },
                ProgramHeader {
                    kind: 4,
                    offset: 0x110,
                    vaddr: 0x1000,
                    paddr: 0,
                    file_len: 0,
                    mem_len: 0
                },
            ]
        );
        let sh: std::vec::Vec<_> = e.section_headers().collect::<Result<_, _>>().unwrap();
        assert_eq!(
            sh,
            [
                SectionHeader {
                    kind: 1,
                    flags: 0x6,
                    size: 0x40
                },
                SectionHeader {
                    kind: SHT_NOBITS,
                    flags: 0x3,
                    size: 0x80
                },
            ]
        );
        // Header, program headers (64 + 2 * 56 = 176) and the one PT_LOAD's bytes
        // (0x100 + 0x10): the note's bytes do not count.
        assert_eq!(e.load_end(), Ok(0x110));
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error_not_a_panic() {
        let good = elf(
            0x40_0010,
            &[(1, 0x40_0000, 0x10, 0x1000), (1, 0x50_0000, 0x20, 0x20)],
        );
        for len in 0..good.len() {
            let cut = &good[..len];
            let Ok(e) = Elf::parse(cut) else {
                assert!(len < EHDR_LEN);
                continue;
            };
            let phs: Result<std::vec::Vec<_>, _> = e.program_headers().collect();
            let shs: Result<std::vec::Vec<_>, _> = e.section_headers().collect();
            // The program headers end at 176, the segments at 0x130, the sections at
            // 0x280: shorter files fail exactly there.
            assert_eq!(phs.is_ok(), len >= 176, "program headers at {len}");
            assert_eq!(shs.is_ok(), len >= 0x280, "section headers at {len}");
            assert_eq!(e.load_end().is_ok(), len >= 0x130, "load end at {len}");
        }
        assert_eq!(Elf::parse(b"\x7fELF").err(), Some(ElfError::NotElf));
        let mut class32 = good.clone();
        class32[4] = 1;
        assert_eq!(Elf::parse(&class32).err(), Some(ElfError::NotElf));
        let mut big_endian = good.clone();
        big_endian[5] = 2;
        assert_eq!(Elf::parse(&big_endian).err(), Some(ElfError::NotElf));
        let mut entry_size = good.clone();
        entry_size[54] = 32;
        let e = Elf::parse(&entry_size).unwrap();
        assert_eq!(e.program_headers().next(), Some(Err(ElfError::EntrySize)));
        // Offsets and counts near u64::MAX overflow nothing.
        let mut far = good.clone();
        far[32..40].copy_from_slice(&u64::MAX.to_le_bytes());
        far[40..48].copy_from_slice(&(u64::MAX - 10).to_le_bytes());
        let e = Elf::parse(&far).unwrap();
        assert_eq!(e.program_headers().next(), Some(Err(ElfError::Truncated)));
        assert_eq!(e.section_headers().next(), Some(Err(ElfError::Truncated)));
        assert_eq!(e.load_end(), Err(ElfError::Truncated));
        let mut huge_segment = good.clone();
        huge_segment[64 + 8..64 + 16].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = Elf::parse(&huge_segment).unwrap();
        assert_eq!(e.load_end(), Err(ElfError::Truncated));
        assert_eq!(ProgramHeader::parse(&[0; 55]), Err(ElfError::Truncated));
        assert_eq!(SectionHeader::parse(&[0; 63]), Err(ElfError::Truncated));
    }
}
