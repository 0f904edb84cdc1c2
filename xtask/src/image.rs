//! `cargo xtask image`: build the firmware images and report their sizes.

use crate::elf;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::process::Command;

/// Image binaries of board-qemu.
pub const IMAGES: [&str; 6] = qemu_tests::paths::IMAGES;

/// `cargo` from the environment (as cargo sets it for xtask), else `cargo`.
pub fn cargo() -> Command {
    let mut c = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    c.current_dir(qemu_tests::paths::workspace_root());
    c.env("CARGO_TARGET_DIR", qemu_tests::paths::target_dir());
    c
}

/// Builds `which` (an image name or `all`) and returns the ELF paths.
pub fn build(which: &str) -> Result<Vec<PathBuf>> {
    let names: Vec<&str> = if which == "all" {
        IMAGES.to_vec()
    } else if IMAGES.contains(&which) {
        vec![which]
    } else {
        bail!("unknown image {which:?}: expected one of {IMAGES:?} or all");
    };
    let mut cmd = cargo();
    cmd.args(["build", "-p", "board-qemu", "--profile", "firmware"]);
    if which == "all" {
        cmd.arg("--bins");
    } else {
        cmd.args(["--bin", which]);
    }
    let st = cmd.status().context("run cargo build")?;
    if !st.success() {
        bail!("image build failed ({st})");
    }
    Ok(names.iter().map(|n| qemu_tests::paths::image(n)).collect())
}

/// Prints path and text/data/bss of each image; returns (name, file size, sizes).
pub fn print_sizes(images: &[PathBuf]) -> Result<Vec<(String, u64, elf::Sizes)>> {
    let mut out = Vec::new();
    println!(
        "{:<20} {:>9} {:>9} {:>9} {:>10}  path",
        "image", "text", "data", "bss", "file"
    );
    for p in images {
        let bytes = std::fs::read(p).with_context(|| format!("read {}", p.display()))?;
        let s = elf::sizes(&bytes)?;
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        println!(
            "{:<20} {:>9} {:>9} {:>9} {:>10}  {}",
            name,
            s.text,
            s.data,
            s.bss,
            bytes.len(),
            p.display()
        );
        out.push((name, bytes.len() as u64, s));
    }
    Ok(out)
}
