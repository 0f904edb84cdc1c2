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

/// The host's idle step on a real bus, us: short against the boards' 10 ms sync
/// period and their answers.
pub const NAP_US: u64 = 100;
/// The longest idle step, us, for boards whose clocks run slow.
pub const NAP_MAX_US: u64 = 2_000;

/// The host's idle step on a real bus: a [`NAP_US`] sleep.
pub fn nap(_now_us: u64) {
    std::thread::sleep(nap_for(1));
}

/// The idle step for boards whose clocks run `time_scale` times slow: [`NAP_US`]
/// stretched by the same factor, at most [`NAP_MAX_US`]. The host's timing needs
/// scale with the boards' clocks, and on a machine that emulates the boards a host
/// waking every 100 us takes CPU time they need.
pub fn nap_for(time_scale: u64) -> std::time::Duration {
    std::time::Duration::from_micros(NAP_US.saturating_mul(time_scale.max(1)).min(NAP_MAX_US))
}

/// Run `f` with a host on `can` in real time: wall-clock time from now, [`nap`] as the
/// idle step.
pub fn in_real_time<C: embedded_can::nb::Can, T>(
    can: C,
    f: impl FnOnce(&mut HostLink<C>, &mut SystemClock, &mut dyn FnMut(u64)) -> T,
) -> T {
    in_scaled_time(can, 1, f)
}

/// Like [`in_real_time`], for boards whose clocks run `time_scale` times slow: the
/// idle step is [`nap_for`] `time_scale`.
pub fn in_scaled_time<C: embedded_can::nb::Can, T>(
    can: C,
    time_scale: u64,
    f: impl FnOnce(&mut HostLink<C>, &mut SystemClock, &mut dyn FnMut(u64)) -> T,
) -> T {
    let mut host = HostLink::new(can);
    let mut clock = SystemClock::default();
    let nap = nap_for(time_scale);
    let mut idle = move |_now_us: u64| std::thread::sleep(nap);
    f(&mut host, &mut clock, &mut idle)
}
