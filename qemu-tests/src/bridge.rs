//! The test VM's side of the boards' bus: joins its `vcan0` to the host's
//! [`crate::hub`] as a stream member, over QEMU's user-mode network. Every frame on
//! `vcan0` goes to the hub, every frame from the hub is sent on `vcan0`, so the tests
//! and tools in the VM reach the boards on the host through real SocketCAN (a frame the
//! bridge sends is not read back by it: a CAN_RAW socket does not receive its own
//! frames).
//!
//! Run by the VM's init (`qemu-tests-bridge IFACE HOST:PORT`, [`crate::assets`]) for
//! the VM's whole life.

use crate::hub::FRAME_LEN;
use crate::{Error, Result};
use socketcan::Socket;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::os::fd::AsRawFd;

/// Bridges `iface` to the hub at `hub` (`host:port`) until either side fails.
pub fn run(iface: &str, hub: &str) -> Result<()> {
    let can = socketcan::CanSocket::open(iface).map_err(Error::io(format!("open {iface}")))?;
    let to_hub =
        TcpStream::connect(hub).map_err(Error::io(format!("connect to the CAN hub {hub}")))?;
    let _ = to_hub.set_nodelay(true);
    let mut from_hub = to_hub.try_clone().map_err(Error::io("CAN hub stream"))?;
    // Only once the hub has greeted it does the bridge miss no frame.
    let mut greeting = [0u8; FRAME_LEN];
    from_hub
        .read_exact(&mut greeting)
        .map_err(Error::io("the CAN hub's greeting"))?;
    if greeting != crate::hub::GREETING {
        return Err(Error::Failed(format!(
            "{hub} is not a CAN hub (it sent {greeting:02x?})"
        )));
    }
    println!("qemu-tests-bridge: {iface} on the CAN hub {hub}");
    let fd = can.as_raw_fd();
    // Either direction failing ends the bridge (and with it the VM's reach of the
    // boards): a bridge that carried one direction only would look like a silent bus.
    std::thread::spawn(move || {
        let mut to_hub = to_hub;
        let mut frame = [0u8; FRAME_LEN];
        let error = loop {
            // SAFETY: reads at most FRAME_LEN bytes into `frame` from the CAN socket,
            // which `can` keeps open for the bridge's life.
            let n = unsafe { libc::read(fd, frame.as_mut_ptr().cast(), FRAME_LEN) };
            if n < 0 {
                break Error::io("read vcan")(std::io::Error::last_os_error());
            }
            if n as usize == FRAME_LEN
                && let Err(e) = to_hub.write_all(&frame)
            {
                break Error::io("write to the CAN hub")(e);
            }
        };
        eprintln!("qemu-tests-bridge: {error}");
        std::process::exit(1);
    });
    let mut frame = [0u8; FRAME_LEN];
    let downlink = loop {
        if let Err(e) = from_hub.read_exact(&mut frame) {
            break Error::io("read from the CAN hub")(e);
        }
        crate::hub::quick_ack(&from_hub);
        // SAFETY: writes the FRAME_LEN bytes of `frame` to the open CAN socket.
        let n = unsafe { libc::write(fd, frame.as_ptr().cast(), FRAME_LEN) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            // A full queue drops the frame, as a controller without room would.
            if e.raw_os_error() != Some(libc::ENOBUFS) {
                break Error::io("write vcan")(e);
            }
        }
    };
    drop(can);
    Err(downlink)
}
