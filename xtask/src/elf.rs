//! Section sizes of an ELF64 little-endian image (text/data/bss like `size -A` totals),
//! read with the image format's ELF reader (`bootloader::elf`).

use anyhow::Result;
use bootloader::elf::{Elf, SHF_ALLOC, SHF_WRITE, SHT_NOBITS};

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

/// Adds up the allocated sections by kind.
pub fn sizes(bytes: &[u8]) -> Result<Sizes> {
    let elf = Elf::parse(bytes)?;
    let mut s = Sizes::default();
    for section in elf.section_headers() {
        let section = section?;
        if section.flags & SHF_ALLOC == 0 {
            continue;
        }
        if section.kind == SHT_NOBITS {
            s.bss += section.size;
        } else if section.flags & SHF_WRITE != 0 {
            s.data += section.size;
        } else {
            s.text += section.size;
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This test's own executable against `readelf -SW` (binutils): the allocated
    /// sections (flag `A`) added up as `NOBITS`, writable and the rest.
    #[test]
    fn the_sizes_of_a_built_executable_match_readelf_sections() {
        let exe = std::env::current_exe().unwrap();
        let ours = sizes(&std::fs::read(&exe).unwrap()).unwrap();
        let Ok(out) = std::process::Command::new("readelf")
            .arg("-SW")
            .arg(&exe)
            .output()
        else {
            eprintln!("readelf not found: the comparison with binutils is skipped");
            return;
        };
        let mut theirs = Sizes::default();
        for line in String::from_utf8(out.stdout).unwrap().lines() {
            // `[Nr] Name Type Address Off Size ES Flg Lk Inf Al`; Flg is absent when
            // a section has no flags.
            let Some((_, rest)) = line.split_once(']') else {
                continue;
            };
            let t: Vec<&str> = rest.split_whitespace().collect();
            if t.len() != 10 || !t[6].contains('A') {
                continue;
            }
            let size = u64::from_str_radix(t[4], 16).unwrap();
            if t[1] == "NOBITS" {
                theirs.bss += size;
            } else if t[6].contains('W') {
                theirs.data += size;
            } else {
                theirs.text += size;
            }
        }
        assert_eq!(
            (ours.text, ours.data, ours.bss),
            (theirs.text, theirs.data, theirs.bss)
        );
        assert!(ours.text > 0 && ours.data > 0 && ours.bss > 0);
        assert!(sizes(b"not an elf").is_err());
    }
}
