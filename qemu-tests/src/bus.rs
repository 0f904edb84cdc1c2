//! Host side of the bus: a SocketCAN socket with bounded waits.

use crate::{Error, Result};
use embedded_can::{Frame as _, Id, StandardId};
use socketcan::{CanFrame, CanSocket, Socket};
use std::time::{Duration, Instant};

/// Identifiers of the node shell (see the `protocol` crate's id map) and of the
/// board-level echo diagnostic.
pub mod ids {
    /// Boot announcement (`protocol::Boot`): `0x700 + node`.
    pub const BOOT_BASE: u16 = 0x700;
    /// Heartbeat (`protocol::Heartbeat`): `0x180 + node`.
    pub const HEARTBEAT_BASE: u16 = 0x180;
    /// Echo request (board diagnostic, `protocol::id::DIAGNOSTIC_IDS`): `0x600 + node`.
    pub const REQUEST_BASE: u16 = 0x600;
    /// Echo reply: `0x680 + node`.
    pub const REPLY_BASE: u16 = 0x680;
}

/// Decode a single-frame protocol message of `class` from a frame's data and look at
/// it with `f`; `None` when the data is not a valid single-frame message of the class.
pub fn with_single_frame<R>(
    class: protocol::MessageClass,
    data: &[u8],
    f: impl FnOnce(&protocol::Message<'_>) -> R,
) -> Option<R> {
    let mut rx = protocol::transport::Reassembler::<16>::new();
    let len = rx.push(data, 0).ok()??;
    let message = protocol::Message::decode(class, &rx.message()[..len]).ok()?;
    Some(f(&message))
}

/// Whether `f` is a boot announcement of `node`.
pub fn is_boot(f: &CanFrame, node: u8) -> bool {
    std_id(f) == Some(ids::BOOT_BASE + u16::from(node))
        && with_single_frame(protocol::MessageClass::Boot, f.data(), |m| {
            matches!(m, protocol::Message::Boot(_))
        }) == Some(true)
}

/// The node of a heartbeat frame, if `f` is one.
pub fn heartbeat_node(f: &CanFrame) -> Option<u8> {
    let id = std_id(f)?;
    if !(ids::HEARTBEAT_BASE + 1..ids::HEARTBEAT_BASE + 0x80).contains(&id) {
        return None;
    }
    let is_heartbeat = with_single_frame(protocol::MessageClass::Heartbeat, f.data(), |m| {
        matches!(m, protocol::Message::Heartbeat(_))
    })?;
    is_heartbeat.then_some((id - ids::HEARTBEAT_BASE) as u8)
}

/// A received frame with its arrival time.
#[derive(Debug, Clone)]
pub struct Rx {
    /// The frame.
    pub frame: CanFrame,
    /// When it was read.
    pub at: Instant,
}

/// A SocketCAN socket on one interface.
pub struct HostBus {
    sock: CanSocket,
    /// Interface name.
    pub iface: String,
}

impl std::fmt::Debug for HostBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HostBus")
            .field("iface", &self.iface)
            .finish()
    }
}

/// The 11-bit id of a standard frame, `None` for extended ones.
pub fn std_id(f: &CanFrame) -> Option<u16> {
    match f.id() {
        Id::Standard(s) => Some(s.as_raw()),
        Id::Extended(_) => None,
    }
}

/// A standard data frame; `None` if `id > 0x7FF` or more than 8 bytes.
pub fn data_frame(id: u16, data: &[u8]) -> Option<CanFrame> {
    CanFrame::new(StandardId::new(id)?, data)
}

impl HostBus {
    /// Opens a raw socket on `iface`.
    pub fn open(iface: &str) -> Result<HostBus> {
        let sock =
            CanSocket::open(iface).map_err(Error::io(format!("open CAN socket on {iface}")))?;
        Ok(HostBus {
            sock,
            iface: iface.to_string(),
        })
    }

    /// The socket (e.g. for `embedded_can` trait use).
    pub fn socket(&self) -> &CanSocket {
        &self.sock
    }

    /// Sends a standard data frame.
    pub fn send(&self, id: u16, data: &[u8]) -> Result<()> {
        let f = data_frame(id, data)
            .ok_or_else(|| Error::Failed(format!("bad frame 0x{id:x} {data:?}")))?;
        self.send_frame(&f)
    }

    /// Sends a frame, retrying briefly on ENOBUFS.
    pub fn send_frame(&self, f: &CanFrame) -> Result<()> {
        let start = Instant::now();
        loop {
            match self.sock.write_frame(f) {
                Ok(()) => return Ok(()),
                Err(e)
                    if e.raw_os_error() == Some(libc::ENOBUFS)
                        && start.elapsed() < Duration::from_secs(1) =>
                {
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) => {
                    return Err(Error::Io {
                        context: format!("write on {}", self.iface),
                        source: e,
                    });
                }
            }
        }
    }

    /// Reads one frame, waiting at most `timeout` (`None` on timeout).
    pub fn recv(&self, timeout: Duration) -> Result<Option<Rx>> {
        match self
            .sock
            .read_frame_timeout(timeout.max(Duration::from_micros(1)))
        {
            Ok(frame) => Ok(Some(Rx {
                frame,
                at: Instant::now(),
            })),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(Error::Io {
                context: format!("read on {}", self.iface),
                source: e,
            }),
        }
    }

    /// Waits until a frame satisfying `pred` arrives; other frames are dropped.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        mut pred: impl FnMut(&CanFrame) -> bool,
    ) -> Result<Rx> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Error::Timeout(
                    timeout,
                    format!("waiting for {what} on {}", self.iface),
                ));
            }
            if let Some(rx) = self.recv(left)?
                && pred(&rx.frame)
            {
                return Ok(rx);
            }
        }
    }

    /// Collects every frame for `duration`.
    pub fn collect(&self, duration: Duration) -> Result<Vec<Rx>> {
        let deadline = Instant::now() + duration;
        let mut out = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(out);
            }
            if let Some(rx) = self.recv(left)? {
                out.push(rx);
            }
        }
    }

    /// Waits for the boot announcement (`0x700 + node`) of `node`.
    pub fn wait_boot(&self, node: u8, timeout: Duration) -> Result<Rx> {
        let id = ids::BOOT_BASE + u16::from(node);
        self.wait_for(&format!("boot frame 0x{id:03x}"), timeout, |f| {
            is_boot(f, node)
        })
    }

    /// Waits for the boot frames of all `nodes` (in any order); returns them by node.
    pub fn wait_boots(
        &self,
        nodes: &[u8],
        timeout: Duration,
    ) -> Result<std::collections::BTreeMap<u8, Rx>> {
        let deadline = Instant::now() + timeout;
        let mut got = std::collections::BTreeMap::new();
        while got.len() < nodes.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let missing: Vec<String> = nodes
                    .iter()
                    .filter(|n| !got.contains_key(*n))
                    .map(|n| format!("0x{:03x}", ids::BOOT_BASE + u16::from(*n)))
                    .collect();
                return Err(Error::Timeout(
                    timeout,
                    format!("boot frames {} on {}", missing.join(","), self.iface),
                ));
            }
            if let Some(rx) = self.recv(left)? {
                for n in nodes {
                    if is_boot(&rx.frame, *n) {
                        got.entry(*n).or_insert_with(|| rx.clone());
                    }
                }
            }
        }
        Ok(got)
    }

    /// Waits for a heartbeat (`0x180 + node`) of `node`.
    pub fn wait_heartbeat(&self, node: u8, timeout: Duration) -> Result<Rx> {
        let id = ids::HEARTBEAT_BASE + u16::from(node);
        self.wait_for(&format!("heartbeat 0x{id:03x}"), timeout, |f| {
            heartbeat_node(f) == Some(node)
        })
    }

    /// Sends an echo request to `node` and waits for the reply with the same data;
    /// returns the round-trip time.
    pub fn echo(&self, node: u8, data: &[u8], timeout: Duration) -> Result<Duration> {
        let req = ids::REQUEST_BASE + u16::from(node);
        let rep = ids::REPLY_BASE + u16::from(node);
        let t0 = Instant::now();
        self.send(req, data)?;
        let rx = self.wait_for(
            &format!("echo reply 0x{rep:03x} {data:02x?}"),
            timeout,
            |f| std_id(f) == Some(rep) && f.data() == data,
        )?;
        Ok(rx.at - t0)
    }
}
