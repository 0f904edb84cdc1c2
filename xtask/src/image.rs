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

/// Builds what the test VM needs from the host side: qemu-tests' vcan bridge (run by
/// the VM's init) and the `can-preload` library (loaded by the boards' QEMUs on a host
/// without `AF_CAN`).
pub fn build_vm_tools() -> Result<()> {
    let status = cargo()
        .args([
            "build",
            "-p",
            "qemu-tests",
            "-p",
            "can-preload",
            "--lib",
            "--bins",
        ])
        .status()
        .context("run cargo build for the VM's tools")?;
    if !status.success() {
        bail!("cargo build -p qemu-tests -p can-preload failed ({status})");
    }
    Ok(())
}

/// Which keys the images trust for uploads (board-qemu `keys`): compiled-in public
/// keys, the development key, or neither (then only a key provisioned on the board,
/// fw_cfg `opt/upload_key`, lets anything be uploaded).
#[derive(Clone, Debug, Default)]
pub struct Trust {
    /// Up to two Ed25519 public keys, 64 hex digits each, comma separated
    /// (`BOARD_UPLOAD_KEYS` at build time).
    pub keys: Option<String>,
    /// Build with the `dev-key` feature: trust the public development key when no key
    /// is provisioned (announced by the boards; never for production).
    pub development: bool,
}

impl Trust {
    /// What the QEMU tests need: the development key, which they sign with.
    pub const DEVELOPMENT: Trust = Trust {
        keys: None,
        development: true,
    };
}

/// Builds `which` (an image name or `all`) trusting `trust`, and returns the ELF
/// paths.
pub fn build(which: &str, trust: &Trust) -> Result<Vec<PathBuf>> {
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
    if trust.development {
        cmd.args(["--features", "dev-key"]);
    }
    match &trust.keys {
        Some(keys) => {
            for (i, key) in keys.split(',').enumerate() {
                let ok = protocol::auth::PublicKey::from_hex(key.as_bytes())
                    .is_some_and(|k| k.is_valid());
                if !ok || i >= protocol::auth::KEY_SLOTS {
                    bail!(
                        "--key {keys:?}: expected up to {} Ed25519 public keys, 64 hex digits each, comma separated",
                        protocol::auth::KEY_SLOTS
                    );
                }
            }
            cmd.env("BOARD_UPLOAD_KEYS", keys);
        }
        None => {
            cmd.env_remove("BOARD_UPLOAD_KEYS");
        }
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
