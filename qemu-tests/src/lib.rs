//! Test harness: firmware images under QEMU on a virtual CAN bus, driven from real
//! SocketCAN.
//!
//! See `README.md` for the topology. In short: on a host without `AF_CAN` (detected with
//! [`af_can_available`]) each integration-test binary boots one throw-away Linux VM
//! ([`vm`]) that sees the host filesystem over 9p, and re-runs its own `#[ignore]`d
//! scenario tests inside it ([`suite::run_suite`]). The scenarios start firmware images in
//! QEMUs on the host through the VM's board launcher ([`launcher`]), on a CAN hub
//! ([`hub`]) that the VM's [`bridge`] joins to its `vcan0` ([`node`]), and drive them
//! with the `socketcan` crate ([`bus`]). On a host that has `vcan0` the scenarios run
//! directly, the boards on `vcan0` itself.
#![warn(missing_docs)]

pub mod assets;
pub mod bridge;
pub mod bus;
pub mod cpio;
pub mod firmware;
pub mod hub;
pub mod launcher;
pub mod node;
pub mod paths;
pub mod plans;
pub mod proc;
pub mod service;
pub mod suite;
pub mod vm;

use std::time::Duration;

/// Harness errors.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O error with context.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A required file or tool is missing.
    #[error("missing {what}: {hint}")]
    Missing {
        /// What is missing.
        what: String,
        /// How to get it.
        hint: String,
    },
    /// A step did not finish in time.
    #[error("timeout after {0:?}: {1}")]
    Timeout(Duration, String),
    /// A child process failed.
    #[error("{0}")]
    Failed(String),
}

impl Error {
    /// Wraps an I/O error with context.
    pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> Error {
        let context = context.into();
        move |source| Error::Io { context, source }
    }
}

/// Result alias of the harness.
pub type Result<T> = std::result::Result<T, Error>;

/// True when this kernel supports `AF_CAN` sockets (socket(2) does not fail with
/// `EAFNOSUPPORT`).
pub fn af_can_available() -> bool {
    // SAFETY: plain socket(2)/close(2) calls on an fd we own.
    unsafe {
        let fd = libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW);
        if fd < 0 {
            return false;
        }
        libc::close(fd);
        true
    }
}

/// True when a network interface of this name exists.
pub fn interface_exists(name: &str) -> bool {
    std::path::Path::new("/sys/class/net").join(name).exists()
}
