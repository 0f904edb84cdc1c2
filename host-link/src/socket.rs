//! SocketCAN for the host: the socket [`HostLink`](crate::HostLink) needs and the idle
//! step of a host on a real bus.

/// A non-blocking SocketCAN socket on `iface` (e.g. `can0`, `vcan0`).
pub fn open(iface: &str) -> std::io::Result<socketcan::CanSocket> {
    use socketcan::{CanSocket, Socket};
    let sock = CanSocket::open(iface)?;
    sock.set_nonblocking(true)?;
    Ok(sock)
}

/// The host's idle step on a real bus: a 100 us sleep.
pub fn nap(_now_us: u64) {
    std::thread::sleep(std::time::Duration::from_micros(100));
}
