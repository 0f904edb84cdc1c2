//! Board support for the QEMU x86_64 stand-in board.
//!
//! See `README.md` for the boot path, the memory map, the interrupt policy and how the
//! images are built and run.
//!
//! # Interrupt policy
//! Interrupts are **never enabled** except inside the idle halt ([`idle`]): the boot
//! stub runs `cli`, both 8259 PICs are masked, the UART and the SJA1000 have their
//! interrupt enables cleared, and all devices are polled. This is deliberate: the host
//! target's precompiled `core` and `libm` use the red zone, which an interrupt on the
//! same stack would corrupt. The idle halt keeps that rule (it is a leaf entered through
//! a call, so no red zone is live), and its IDT holds only the local APIC's timer and
//! spurious vectors. A CPU exception therefore triple-faults and QEMU (`-no-reboot`)
//! exits with status 0, which the harness treats as "no result".
//!
//! # Exit codes
//! [`exit`]`(code)` writes to isa-debug-exit (port 0xf4); QEMU exits with `2 * code + 1`.
//! `0` = success (status 1), [`rt::EXIT_CODE_PANIC`] = panic (status 5), `3` = board init
//! failed (status 7).
#![cfg_attr(not(test), no_std)]
#![warn(missing_docs)]

#[cfg(not(test))]
mod boot;

pub mod board;
pub mod estop;
pub mod flash;
pub mod fw_cfg;
pub mod handoff;
pub mod idle;
pub mod keys;
pub mod loader;
pub mod node_runtime;
pub mod pci;
pub mod port;
pub mod rt;
pub mod serial;
pub mod sja1000;
pub mod time;

pub use board::{Board, BoardCan, BoardError, ImageInfo};
pub use protocol::frame::CanFrame;
pub use rt::{exit, reset};
pub use serial::Serial;
pub use time::{Clock, now_us};

/// Defines the image entry point: `board_qemu::entry!(main);` with `fn main() -> !`.
/// The PVH boot stub calls it in 64-bit mode with a 64 KiB stack and interrupts off.
#[macro_export]
macro_rules! entry {
    ($main:path) => {
        #[unsafe(no_mangle)]
        pub extern "C" fn board_qemu_main() -> ! {
            let f: fn() -> ! = $main;
            f()
        }
    };
}
