//! # system-sim: the system's boards in one process
//!
//! What host tests and the host's commands without `--iface` talk to: the boards of
//! the roster (`topology`) on the in-memory CAN bus (`virtual-can`), in simulated
//! time, running the same node shell and firmware applications as the images.
//!
//! - [`shell`]: [`SimBoard`], the node shell alone (uploads, parameters, NMT), with
//!   its board's content check;
//! - [`system`]: [`SystemSim`], the two ARC applications on one simulated PUMA 560
//!   and the tendon application on the simulated hand;
//! - [`world`]: [`SimWorld`], that system on its bus with the host's simulated clock
//!   and fault injection ([`Injection`]: a board killed, a host stall, bus faults);
//! - [`flash_board`]: [`SimFlashNode`], a bootloader board on a file-backed flash
//!   (updates, trial boots, rollback).
//!
//! Every board requires uploads signed with the development key
//! ([`protocol::auth::DEV_PUBLIC_KEY`]), as the QEMU images do by default.

pub mod flash_board;
pub mod shell;
pub mod system;
pub mod world;

pub use flash_board::{FlashBoardError, SimBoot, SimFlashNode};
pub use shell::{SimBoard, SimShell};
pub use system::{SimError, SimNanos, SystemSim};
pub use world::{Injection, SIM_STEP_US, SharedClock, SimWorld};

/// Two plan slots of `capacity` bytes that live as long as the process: a simulated
/// board borrows its slots for `'static`, and boards live for the whole run.
fn leaked_slots(capacity: usize) -> (&'static mut [u8], &'static mut [u8]) {
    (
        Box::leak(vec![0u8; capacity].into_boxed_slice()),
        Box::leak(vec![0u8; capacity].into_boxed_slice()),
    )
}
