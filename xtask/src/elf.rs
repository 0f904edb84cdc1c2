//! Section sizes of an ELF64 little-endian image (text/data/bss like `size -A` totals).

use anyhow::{Result, bail};

/// Sizes in bytes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sizes {
    /// Executable + read-only allocated sections.
    pub text: u64,
    /// Writable allocated sections with contents.
    pub data: u64,
    /// Writable allocated NOBITS sections.
    pub bss: u64,
}

fn u16_at(b: &[u8], o: usize) -> Result<u16> {
    Ok(u16::from_le_bytes(
        b.get(o..o + 2)
            .ok_or_else(|| anyhow::anyhow!("truncated ELF"))?
            .try_into()?,
    ))
}
fn u32_at(b: &[u8], o: usize) -> Result<u32> {
    Ok(u32::from_le_bytes(
        b.get(o..o + 4)
            .ok_or_else(|| anyhow::anyhow!("truncated ELF"))?
            .try_into()?,
    ))
}
fn u64_at(b: &[u8], o: usize) -> Result<u64> {
    Ok(u64::from_le_bytes(
        b.get(o..o + 8)
            .ok_or_else(|| anyhow::anyhow!("truncated ELF"))?
            .try_into()?,
    ))
}

/// Parses the section headers.
pub fn sizes(bytes: &[u8]) -> Result<Sizes> {
    if bytes.get(0..4) != Some(b"\x7fELF") || bytes.get(4) != Some(&2) || bytes.get(5) != Some(&1) {
        bail!("not an ELF64 little-endian file");
    }
    let shoff = usize::try_from(u64_at(bytes, 0x28)?)?;
    let shentsize = usize::from(u16_at(bytes, 0x3A)?);
    let shnum = usize::from(u16_at(bytes, 0x3C)?);
    let mut s = Sizes::default();
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let sh_type = u32_at(bytes, h + 4)?;
        let flags = u64_at(bytes, h + 8)?;
        let size = u64_at(bytes, h + 0x20)?;
        const ALLOC: u64 = 0x2;
        const WRITE: u64 = 0x1;
        const NOBITS: u32 = 8;
        if flags & ALLOC == 0 {
            continue;
        }
        if sh_type == NOBITS {
            s.bss += size;
        } else if flags & WRITE != 0 {
            s.data += size;
        } else {
            s.text += size;
        }
    }
    Ok(s)
}
