//! Link flags for the bare-metal images, scoped to this crate's binaries only.
//!
//! The firmware "triple" is the host triple (x86_64-unknown-linux-gnu, linked against its
//! precompiled `core`), so these flags must never go to `.cargo/config.toml`: they would
//! hit host tests and proc-macros too.
use std::env;
use std::path::PathBuf;

fn main() {
    let dir = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let script = dir.join("link.ld");
    println!("cargo:rerun-if-changed={}", script.display());
    println!("cargo:rerun-if-changed=build.rs");
    for arg in [
        "-nostartfiles",
        "-nostdlib",
        "-static",
        "-no-pie",
        "-Wl,--build-id=none",
        "-Wl,-z,max-page-size=4096",
        "-Wl,-z,norelro",
        "-Wl,--no-dynamic-linker",
    ] {
        println!("cargo:rustc-link-arg-bins={arg}");
    }
    println!("cargo:rustc-link-arg-bins=-Wl,-T,{}", script.display());
    // The boot stage runs at 1 MiB and loads applications (linked at 4 MiB) above it.
    println!("cargo:rustc-link-arg-bin=boot-stage=-Wl,--defsym=IMAGE_BASE=0x100000");
}
