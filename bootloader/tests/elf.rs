//! The ELF reader against binutils' view of a real file: this test's own executable
//! (an ELF64 x86_64 file the build produced), read by `bootloader::elf` and described
//! by `readelf` (skipped, with a note, where binutils is not installed).

use bootloader::elf::{Elf, PT_LOAD};
use std::process::Command;

fn hex(s: &str) -> u64 {
    u64::from_str_radix(s.trim_start_matches("0x"), 16).unwrap()
}

fn readelf(args: &[&str], path: &std::path::Path) -> Option<String> {
    let out = Command::new("readelf").args(args).arg(path).output().ok()?;
    assert!(out.status.success(), "readelf {args:?} failed");
    Some(String::from_utf8(out.stdout).unwrap())
}

#[test]
fn a_built_executable_reads_as_readelf_describes_it() {
    let exe = std::env::current_exe().unwrap();
    let bytes = std::fs::read(&exe).unwrap();
    let elf = Elf::parse(&bytes).unwrap();
    let Some(program_headers) = readelf(&["-lhW"], &exe) else {
        eprintln!("readelf not found: the comparison with binutils is skipped");
        return;
    };
    let entry = program_headers
        .lines()
        .find_map(|l| l.trim().strip_prefix("Entry point address:"))
        .map(|v| hex(v.trim()))
        .unwrap();
    assert_eq!(elf.header().entry, entry);
    // `LOAD  offset vaddr paddr filesz memsz flags align`
    let loads: Vec<[u64; 5]> = program_headers
        .lines()
        .filter_map(|l| l.trim().strip_prefix("LOAD"))
        .map(|l| {
            let f: Vec<u64> = l.split_whitespace().take(5).map(hex).collect();
            [f[0], f[1], f[2], f[3], f[4]]
        })
        .collect();
    let ours: Vec<[u64; 5]> = elf
        .program_headers()
        .map(Result::unwrap)
        .filter(|p| p.kind == PT_LOAD)
        .map(|p| [p.offset, p.vaddr, p.paddr, p.file_len, p.mem_len])
        .collect();
    assert!(!loads.is_empty());
    assert_eq!(ours, loads);
    let count = |key: &str| {
        program_headers
            .lines()
            .find_map(|l| l.trim().strip_prefix(key))
            .map(|v| v.trim().parse::<usize>().unwrap())
            .unwrap()
    };
    assert_eq!(
        elf.program_headers().count(),
        count("Number of program headers:")
    );
    assert_eq!(
        elf.section_headers().count(),
        count("Number of section headers:")
    );
    assert!(elf.section_headers().all(|s| s.is_ok()));
    // The loaded bytes end within the file, at the end of its last PT_LOAD segment.
    let last = loads.iter().map(|l| l[0] + l[3]).max().unwrap();
    assert_eq!(elf.load_end(), Ok(last.max(64 + 56 * loads.len() as u64)));
}
