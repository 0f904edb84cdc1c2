//! SocketCAN for the host: the socket [`HostLink`] needs, and a host on a real bus
//! (wall-clock time, a short sleep as its idle step).

use crate::{HostLink, SystemClock};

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

/// Run `f` with a host on `can` in real time: wall-clock time from now, [`nap`] as the
/// idle step.
pub fn in_real_time<C: embedded_can::nb::Can, T>(
    can: C,
    f: impl FnOnce(&mut HostLink<C>, &mut SystemClock, &mut fn(u64)) -> T,
) -> T {
    let mut host = HostLink::new(can);
    let mut clock = SystemClock::default();
    let mut idle: fn(u64) = nap;
    f(&mut host, &mut clock, &mut idle)
}
