//! `cargo xtask test` and `cargo xtask figures`.

use anyhow::Result;

pub fn run(_bless: bool, _qemu_only: bool) -> Result<()> {
    anyhow::bail!("not yet")
}

pub fn figures() -> Result<()> {
    anyhow::bail!("not yet")
}
