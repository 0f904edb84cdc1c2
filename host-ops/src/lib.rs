//! # host-ops: what the host does with a running system
//!
//! Each operation works over any `embedded_can::nb::Can` through `host-link`, so the
//! same code drives SocketCAN (real boards, the QEMU boards on vcan) and the
//! simulated system of `system-sim` on the in-memory bus:
//!
//! - [`upload`]: split a plan into the boards' parts (from the roster, `topology`),
//!   seal each for its board and upload it, then verify what each board stored;
//! - [`run`]: execute a plan on every board from one sync schedule, stop everything on
//!   the first fault, and report planned against achieved motion;
//! - [`flash`]: firmware updates with trial boot and rollback detection;
//! - [`sealer`]: the signing key and the record of the counters sealed with it;
//! - [`trace`]: decode `candump` logs and live traffic into protocol messages.
//!
//! The command line (`host-planner`) is a thin layer over these.

pub mod flash;
pub mod run;
pub mod sealer;
pub mod trace;
pub mod upload;
