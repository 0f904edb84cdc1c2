//! Where things are: workspace root, target dir, images, VM assets.

use std::path::{Path, PathBuf};

/// Image names built by `cargo xtask image all`.
pub const IMAGES: [&str; 6] = [
    "arc-node",
    "tendon-node",
    "selftest",
    "boot-stage",
    "flash-node",
    "flash-node-unhealthy",
];

/// The workspace root (parent of this crate).
pub fn workspace_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent()
        .map_or_else(|| here.to_path_buf(), Path::to_path_buf)
}

/// The cargo target dir: `QEMU_TESTS_TARGET_DIR`, else `CARGO_TARGET_DIR` (relative to
/// the workspace root if relative), else `<root>/target`.
pub fn target_dir() -> PathBuf {
    let root = workspace_root();
    for var in ["QEMU_TESTS_TARGET_DIR", "CARGO_TARGET_DIR"] {
        if let Some(v) = std::env::var_os(var).filter(|v| !v.is_empty()) {
            let p = PathBuf::from(v);
            return if p.is_absolute() { p } else { root.join(p) };
        }
    }
    root.join("target")
}

/// Directory of the firmware images (`cargo build --profile firmware` output), or
/// `QEMU_TESTS_IMAGE_DIR` if set.
pub fn image_dir() -> PathBuf {
    match std::env::var_os("QEMU_TESTS_IMAGE_DIR").filter(|v| !v.is_empty()) {
        Some(v) => PathBuf::from(v),
        None => target_dir().join("firmware"),
    }
}

/// Path of one image.
pub fn image(name: &str) -> PathBuf {
    image_dir().join(name)
}

/// Directory of the VM assets (`cargo xtask vm-assets`).
pub fn vm_dir() -> PathBuf {
    target_dir().join("vm")
}

/// A fresh, empty directory `name` for one test's files (serial logs, flash files):
/// under the target dir, which the test VM shares with the host at the same path, so
/// a board started on the host by the VM's launcher and the test in the VM see the
/// same files, and they stay there after the VM is gone.
pub fn scratch_dir(name: &str) -> crate::Result<PathBuf> {
    let dir = target_dir()
        .join("qemu-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(crate::Error::io(format!("create {}", dir.display())))?;
    Ok(dir)
}

/// Golden files of the deterministic runs.
pub fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("golden")
}
