//! A user-space CAN bus for QEMU processes on a host without `AF_CAN`: every frame a
//! member sends reaches every other member, as a frame on a CAN bus reaches every other
//! node. A frame is a Linux `struct can_frame` ([`FRAME_LEN`] bytes).
//!
//! Two kinds of members:
//! - **datagram members**: QEMU's `can-host-socketcan` backends under the
//!   `can-preload` library, one frame per datagram on the hub's Unix socket; an empty
//!   datagram only makes its sender a member;
//! - **stream members**: TCP connections on the hub's loopback port, frames back to
//!   back: the test VM's [`crate::bridge`] to its `vcan0`, over QEMU's user-mode
//!   network. The hub's first [`FRAME_LEN`] bytes on a stream are [`GREETING`], sent
//!   once it is a member: from then on it misses no frame. A stream member's frames wait in its socket and in the hub (up to
//!   [`STREAM_BACKLOG`] bytes) until the VM reads them, so a guest that is descheduled
//!   for a while loses nothing.
//!
//! A datagram member's frames wait in the hub too (up to [`DATAGRAM_BACKLOG`] frames)
//! while its socket's receive queue is full: that queue holds a handful of datagrams
//! (`net.unix.max_dgram_qlen`, 10 by default), and a QEMU whose main loop is held up
//! for a moment would miss frames its emulated CAN controller had room for. Whether a
//! frame finds room is the controller's to decide (it counts an overrun), as on a real
//! bus. A member that has gone is forgotten.

use crate::service::{Service, loopback_listener};
use crate::{Error, Result};
use std::collections::{HashMap, VecDeque};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The environment variable that gives `can-preload` the hub's socket path.
pub const HUB_ENV: &str = "QEMU_CAN_HUB";

/// Bytes of one frame (`struct can_frame`, `CAN_MTU`).
pub const FRAME_LEN: usize = 16;

/// What the hub sends a stream member first: it is a member now (not a frame).
pub const GREETING: [u8; FRAME_LEN] = *b"qemu-tests hub\n\0";

/// The most a stream member may have waiting in the hub, bytes; past it frames to it
/// are dropped and counted.
pub const STREAM_BACKLOG: usize = 1 << 20;

/// The most frames a datagram member may have waiting in the hub; past it frames to it
/// are dropped and counted.
pub const DATAGRAM_BACKLOG: usize = 1 << 14;

/// The interface name a board's `can-host-socketcan` gets under `can-preload`: the
/// kernel looks it up (`SIOCGIFINDEX` works on any socket), so it must exist.
pub const PRELOAD_IFACE: &str = "lo";

/// The `can-preload` library (built by `cargo build -p can-preload`).
pub fn preload_library() -> PathBuf {
    crate::paths::target_dir().join("debug/libcan_preload.so")
}

/// Makes `cmd` (a QEMU) join the hub at `hub` with `can-preload`.
pub fn preload(cmd: &mut std::process::Command, hub: &Path) -> Result<()> {
    let lib = preload_library();
    if !lib.exists() {
        return Err(Error::Missing {
            what: lib.display().to_string(),
            hint: "cargo build -p can-preload".into(),
        });
    }
    cmd.env("LD_PRELOAD", lib).env(HUB_ENV, hub);
    Ok(())
}

/// A running hub; stops (and removes its socket) on drop.
#[derive(Debug)]
pub struct Hub {
    path: PathBuf,
    stream_port: u16,
    counters: Arc<HubCounters>,
    // Dropped after `Drop::drop` removed the socket file: the thread keeps its bound
    // socket until it stops.
    _forwarder: Service,
}

/// What the hub has carried.
#[derive(Debug, Default)]
pub struct HubCounters {
    /// Frames received from members.
    pub frames: AtomicU64,
    /// Deliveries dropped because a member's queue was full.
    pub dropped: AtomicU64,
}

impl Hub {
    /// Binds the hub's datagram socket at `path` (replacing a stale socket) and its
    /// stream port on the loopback, and starts forwarding.
    pub fn start(path: &Path) -> Result<Hub> {
        let _ = std::fs::remove_file(path);
        let socket = UnixDatagram::bind(path)
            .map_err(Error::io(format!("bind CAN hub {}", path.display())))?;
        let (listener, stream_port) = loopback_listener("CAN hub stream port")?;
        // Non-blocking: a member that stops reading must not stall the bus.
        socket
            .set_nonblocking(true)
            .map_err(Error::io("CAN hub non-blocking"))?;
        let counters = Arc::new(HubCounters::default());
        let forwarder = {
            let counters = Arc::clone(&counters);
            Service::spawn(move |stop| {
                Forwarder {
                    socket,
                    listener,
                    datagram_members: HashMap::new(),
                    streams: Vec::new(),
                    counters: &counters,
                }
                .run(stop);
            })
        };
        Ok(Hub {
            path: path.to_path_buf(),
            stream_port,
            counters,
            _forwarder: forwarder,
        })
    }

    /// The hub's socket path (for [`HUB_ENV`]).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The loopback port stream members connect to.
    pub fn stream_port(&self) -> u16 {
        self.stream_port
    }

    /// What the hub has carried so far.
    pub fn counters(&self) -> &HubCounters {
        &self.counters
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// How long the hub waits for traffic before it looks at its stop flag, ms.
const POLL_MS: i32 = 100;

/// How long the hub waits before it tries a full datagram member again, ms.
const RETRY_MS: i32 = 1;

/// A datagram member: its address and the frames waiting for room in its socket.
struct DatagramMember {
    addr: SocketAddr,
    backlog: VecDeque<Vec<u8>>,
    alive: bool,
}

impl DatagramMember {
    /// Sends what the member's socket takes now, oldest first.
    fn flush(&mut self, socket: &UnixDatagram) {
        while let Some(frame) = self.backlog.front() {
            match socket.send_to_addr(frame, &self.addr) {
                Ok(_) => {
                    self.backlog.pop_front();
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // Gone (connection refused, no such socket).
                Err(_) => {
                    self.alive = false;
                    break;
                }
            }
        }
    }
}

/// A stream member: its socket, the bytes of a frame not complete yet, and what
/// waits to be written to it.
struct StreamMember {
    stream: TcpStream,
    rx: Vec<u8>,
    tx: Vec<u8>,
    alive: bool,
}

/// Who sent a frame (so it does not come back).
enum Sender {
    Datagram(Vec<u8>),
    Stream(usize),
}

struct Forwarder<'a> {
    socket: UnixDatagram,
    listener: TcpListener,
    datagram_members: HashMap<Vec<u8>, DatagramMember>,
    streams: Vec<StreamMember>,
    counters: &'a HubCounters,
}

/// A datagram member's key: its abstract (autobound) name, or its path.
fn key(addr: &SocketAddr) -> Option<Vec<u8>> {
    addr.as_abstract_name()
        .map(|n| [b"@".as_slice(), n].concat())
        .or_else(|| {
            addr.as_pathname()
                .map(|p| p.as_os_str().as_encoded_bytes().to_vec())
        })
}

impl Forwarder<'_> {
    fn run(mut self, stop: &AtomicBool) {
        while !stop.load(Ordering::Relaxed) {
            self.wait();
            self.accept();
            self.read_datagrams();
            self.read_streams();
            for s in &mut self.streams {
                flush(s);
            }
            self.streams.retain(|s| s.alive);
            for m in self.datagram_members.values_mut() {
                m.flush(&self.socket);
            }
            self.datagram_members.retain(|_, m| m.alive);
        }
    }

    /// Waits until a socket has something to read (or a backlog can be written).
    fn wait(&self) {
        let mut fds = vec![
            poll_fd(self.socket.as_raw_fd(), libc::POLLIN),
            poll_fd(self.listener.as_raw_fd(), libc::POLLIN),
        ];
        for s in &self.streams {
            let out = if s.tx.is_empty() { 0 } else { libc::POLLOUT };
            fds.push(poll_fd(s.stream.as_raw_fd(), libc::POLLIN | out));
        }
        // A datagram member's room cannot be polled for: a backlog is retried soon.
        let backlog = self
            .datagram_members
            .values()
            .any(|m| !m.backlog.is_empty());
        let timeout_ms = if backlog { RETRY_MS } else { POLL_MS };
        // SAFETY: `fds` is a valid array of pollfd for the duration of the call.
        unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, timeout_ms) };
    }

    fn accept(&mut self) {
        while let Ok((stream, _)) = self.listener.accept() {
            if stream.set_nonblocking(true).is_ok() {
                let _ = stream.set_nodelay(true);
                let mut member = StreamMember {
                    stream,
                    rx: Vec::new(),
                    tx: GREETING.to_vec(),
                    alive: true,
                };
                flush(&mut member);
                self.streams.push(member);
            }
        }
    }

    fn read_datagrams(&mut self) {
        let mut buf = [0u8; 128];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            let Some(from_key) = key(&from) else { continue };
            self.datagram_members
                .entry(from_key.clone())
                .or_insert(DatagramMember {
                    addr: from,
                    backlog: VecDeque::new(),
                    alive: true,
                });
            if n > 0 {
                self.deliver(&buf[..n], &Sender::Datagram(from_key));
            }
        }
    }

    fn read_streams(&mut self) {
        let mut buf = [0u8; 4096];
        for i in 0..self.streams.len() {
            loop {
                match self.streams[i].stream.read(&mut buf) {
                    Ok(0) => {
                        self.streams[i].alive = false;
                        break;
                    }
                    Ok(n) => {
                        quick_ack(&self.streams[i].stream);
                        self.streams[i].rx.extend_from_slice(&buf[..n]);
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(_) => {
                        self.streams[i].alive = false;
                        break;
                    }
                }
            }
            let rx = std::mem::take(&mut self.streams[i].rx);
            let mut frames = rx.chunks_exact(FRAME_LEN);
            for frame in frames.by_ref() {
                self.deliver(frame, &Sender::Stream(i));
            }
            self.streams[i].rx = frames.remainder().to_vec();
        }
    }

    /// `frame` to every member but its sender.
    fn deliver(&mut self, frame: &[u8], from: &Sender) {
        self.counters.frames.fetch_add(1, Ordering::Relaxed);
        for (k, m) in &mut self.datagram_members {
            if matches!(from, Sender::Datagram(f) if f == k) {
                continue;
            }
            if m.backlog.len() >= DATAGRAM_BACKLOG {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            m.backlog.push_back(frame.to_vec());
            m.flush(&self.socket);
        }
        self.datagram_members.retain(|_, m| m.alive);
        if frame.len() != FRAME_LEN {
            return;
        }
        for (i, s) in self.streams.iter_mut().enumerate() {
            if matches!(from, Sender::Stream(f) if *f == i) || !s.alive {
                continue;
            }
            if s.tx.len() + FRAME_LEN > STREAM_BACKLOG {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            s.tx.extend_from_slice(frame);
            flush(s);
        }
    }
}

/// Writes what the stream member's socket takes now.
fn flush(s: &mut StreamMember) {
    while !s.tx.is_empty() && s.alive {
        match s.stream.write(&s.tx) {
            Ok(0) => s.alive = false,
            Ok(n) => {
                s.tx.drain(..n);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
            Err(_) => s.alive = false,
        }
    }
}

/// Acknowledges what `stream` received at once (`TCP_QUICKACK`, which the kernel
/// clears again after a while, so it is set after every read). The VM's side of the
/// connection (QEMU's user-mode network) sends with Nagle's algorithm: without prompt
/// acknowledgements the frames of an upload window would wait up to 40 ms each.
pub fn quick_ack(stream: &TcpStream) {
    let on: libc::c_int = 1;
    // SAFETY: setsockopt on an open socket with a c_int option value.
    unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::IPPROTO_TCP,
            libc::TCP_QUICKACK,
            (&raw const on).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
}

fn poll_fd(fd: i32, events: libc::c_short) -> libc::pollfd {
    libc::pollfd {
        fd,
        events,
        revents: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A member as `can-preload` makes one: autobound, connected, greeted.
    fn member(hub: &Path) -> UnixDatagram {
        let name = format!("qemu-tests-hub-test-{}", unique());
        let m = UnixDatagram::bind_addr(&SocketAddr::from_abstract_name(name).expect("name"))
            .expect("bind");
        m.connect(hub).expect("connect");
        m.send(&[]).expect("greet");
        m.set_read_timeout(Some(Duration::from_secs(2)))
            .expect("timeout");
        m
    }

    fn unique() -> String {
        use std::sync::atomic::AtomicU32;
        static N: AtomicU32 = AtomicU32::new(0);
        format!(
            "{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        )
    }

    fn frame(id: u8) -> [u8; FRAME_LEN] {
        let mut f = *b"\x11\x06\0\0\x03\0\0\0\xAA\xBB\xCC\0\0\0\0\0";
        f[0] = id;
        f
    }

    /// Every frame reaches every other member, datagram or stream, once, unchanged, and
    /// never its sender; a member that has gone is forgotten without disturbing the
    /// others; frames sent back to back on a stream arrive as separate frames.
    #[test]
    fn a_frame_reaches_every_other_member_and_not_its_sender() {
        let path = std::env::temp_dir().join(format!("qemu-tests-hub-test-{}.sock", unique()));
        let hub = Hub::start(&path).expect("hub");
        let (a, b) = (member(&path), member(&path));
        let gone = member(&path);
        let mut vm = TcpStream::connect(("127.0.0.1", hub.stream_port())).expect("stream");
        vm.set_read_timeout(Some(Duration::from_secs(2)))
            .expect("timeout");
        let mut got = [0u8; FRAME_LEN];
        vm.read_exact(&mut got).expect("the greeting");
        assert_eq!(got, GREETING);
        // The datagram members' greetings are in before the first frame (one socket,
        // in order), and so is `gone`'s.
        std::thread::sleep(Duration::from_millis(100));
        drop(gone);
        a.send(&frame(1)).expect("send");
        let mut buf = [0u8; 64];
        let n = b.recv(&mut buf).expect("the frame");
        assert_eq!(&buf[..n], &frame(1));
        vm.read_exact(&mut got).expect("the frame on the stream");
        assert_eq!(got, frame(1));
        a.set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        assert!(a.recv(&mut buf).is_err(), "the sender got its own frame");
        // Two frames in one write from the stream: two datagrams.
        vm.write_all(&[frame(2), frame(3)].concat()).expect("write");
        for m in [&a, &b] {
            for id in [2, 3] {
                let n = m.recv(&mut buf).expect("a frame from the stream");
                assert_eq!(&buf[..n], &frame(id));
            }
        }
        vm.set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        assert!(
            vm.read_exact(&mut got).is_err(),
            "the stream got its own frames"
        );
        assert_eq!(hub.counters().frames.load(Ordering::Relaxed), 3);
        assert_eq!(hub.counters().dropped.load(Ordering::Relaxed), 0);
    }

    /// A datagram member that does not read for a while (its socket queue holds only
    /// `max_dgram_qlen` datagrams) gets every frame sent meanwhile, in order.
    #[test]
    fn a_member_that_reads_late_misses_nothing() {
        let path = std::env::temp_dir().join(format!("qemu-tests-hub-test-{}.sock", unique()));
        let hub = Hub::start(&path).expect("hub");
        let (a, late) = (member(&path), member(&path));
        std::thread::sleep(Duration::from_millis(100));
        let count = 200u16;
        for i in 0..count {
            let mut f = frame(1);
            f[8..10].copy_from_slice(&i.to_le_bytes());
            a.send(&f).expect("send");
        }
        std::thread::sleep(Duration::from_millis(300));
        let mut buf = [0u8; 64];
        for i in 0..count {
            let n = late.recv(&mut buf).expect("a frame");
            assert_eq!(n, FRAME_LEN);
            assert_eq!(u16::from_le_bytes([buf[8], buf[9]]), i);
        }
        assert_eq!(
            hub.counters().frames.load(Ordering::Relaxed),
            u64::from(count)
        );
        assert_eq!(hub.counters().dropped.load(Ordering::Relaxed), 0);
    }
}
