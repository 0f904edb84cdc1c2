//! `LD_PRELOAD` library that lets QEMU's `can-host-socketcan` run on a host without
//! `AF_CAN`: its CAN_RAW socket becomes a Unix datagram socket connected to a CAN hub
//! (`qemu_tests::hub`), the path of which is in `QEMU_CAN_HUB`.
//!
//! QEMU's backend opens `socket(PF_CAN, SOCK_RAW, CAN_RAW)`, looks the interface up
//! with `SIOCGIFINDEX`, sets filters, `bind`s to the interface, then reads and writes
//! one `struct can_frame` per call. A connected datagram socket keeps exactly those
//! semantics: one frame per datagram, from and to the hub only. So only two calls are
//! replaced here:
//! - `socket(PF_CAN, ..)`: a Unix datagram socket, autobound, connected to the hub,
//!   which it greets with an empty datagram (the hub learns its members from what they
//!   send; QEMU never reads the greeting, it goes the other way);
//! - `bind` of an `AF_CAN` address: accepted (nothing to bind to);
//! - `setsockopt` at level `SOL_CAN_RAW` (filters, CAN FD): accepted. The hub sends
//!   every frame, which is what QEMU's filter asks for; QEMU's controllers here are
//!   classic CAN, so a frame is always `CAN_MTU` bytes.
//!
//! `SIOCGIFINDEX` works on any socket, so the interface QEMU is given must exist on the
//! host (`if=lo`). Load it only where the host has no `AF_CAN`: there no real CAN
//! socket can exist for `bind` and `setsockopt` to be mistaken about.

use libc::{c_char, c_int, c_void, sockaddr, socklen_t};
use std::sync::OnceLock;

type SocketFn = unsafe extern "C" fn(c_int, c_int, c_int) -> c_int;
type BindFn = unsafe extern "C" fn(c_int, *const sockaddr, socklen_t) -> c_int;
type SetsockoptFn = unsafe extern "C" fn(c_int, c_int, c_int, *const c_void, socklen_t) -> c_int;

/// `SOL_CAN_RAW` (`SOL_CAN_BASE + CAN_RAW`, linux/can/raw.h).
const SOL_CAN_RAW: c_int = 101;

/// The environment variable naming the hub's socket path.
const HUB_ENV: &std::ffi::CStr = c"QEMU_CAN_HUB";

/// The next definition of `name` after this library (libc's).
fn next<T: Copy>(name: &std::ffi::CStr) -> Option<T> {
    // SAFETY: dlsym with RTLD_NEXT and a NUL-terminated name; the caller names a
    // function of type T.
    let f = unsafe { libc::dlsym(libc::RTLD_NEXT, name.as_ptr()) };
    (!f.is_null()).then(|| {
        // SAFETY: a non-null symbol of the function type the caller names.
        unsafe { std::mem::transmute_copy::<*mut c_void, T>(&f) }
    })
}

fn real_socket() -> Option<SocketFn> {
    static F: OnceLock<Option<SocketFn>> = OnceLock::new();
    *F.get_or_init(|| next(c"socket"))
}

fn real_bind() -> Option<BindFn> {
    static F: OnceLock<Option<BindFn>> = OnceLock::new();
    *F.get_or_init(|| next(c"bind"))
}

fn real_setsockopt() -> Option<SetsockoptFn> {
    static F: OnceLock<Option<SetsockoptFn>> = OnceLock::new();
    *F.get_or_init(|| next(c"setsockopt"))
}

fn set_errno(e: c_int) -> c_int {
    // SAFETY: errno is thread-local and always writable.
    unsafe { *libc::__errno_location() = e };
    -1
}

/// `socket(2)`: a hub member for `PF_CAN`, libc's socket otherwise.
///
/// # Safety
/// The C contract of `socket(2)`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn socket(domain: c_int, ty: c_int, protocol: c_int) -> c_int {
    let Some(real) = real_socket() else {
        return set_errno(libc::ENOSYS);
    };
    if domain != libc::PF_CAN {
        // SAFETY: forwarded unchanged.
        return unsafe { real(domain, ty, protocol) };
    }
    // SAFETY: getenv with a NUL-terminated name; the result is read at once.
    let hub = unsafe { libc::getenv(HUB_ENV.as_ptr()) };
    if hub.is_null() {
        return set_errno(libc::EAFNOSUPPORT);
    }
    // SAFETY: a NUL-terminated C string from the environment.
    let path = unsafe { std::ffi::CStr::from_ptr(hub) }.to_bytes();
    // SAFETY: the socket calls below get valid, initialised arguments.
    unsafe { hub_member(real, ty, path) }
}

/// A Unix datagram socket connected to the hub at `path`, greeted.
unsafe fn hub_member(real: SocketFn, ty: c_int, path: &[u8]) -> c_int {
    let Some(bind) = real_bind() else {
        return set_errno(libc::ENOSYS);
    };
    let flags = ty & (libc::SOCK_CLOEXEC | libc::SOCK_NONBLOCK);
    // SAFETY: plain socket creation.
    let fd = unsafe { real(libc::AF_UNIX, libc::SOCK_DGRAM | flags, 0) };
    if fd < 0 {
        return fd;
    }
    // SAFETY: zeroed sockaddr_un is valid; the path fits (checked).
    let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
    if path.len() >= addr.sun_path.len() {
        // SAFETY: our own fd.
        unsafe { libc::close(fd) };
        return set_errno(libc::ENAMETOOLONG);
    }
    let family_len = std::mem::size_of::<libc::sa_family_t>() as socklen_t;
    // Autobind (an abstract name the hub answers to), then connect and greet.
    // SAFETY: addr is a valid sockaddr_un of at least family_len bytes.
    let bound = unsafe { bind(fd, (&raw const addr).cast(), family_len) };
    for (dst, src) in addr.sun_path.iter_mut().zip(path) {
        *dst = *src as c_char;
    }
    let len = (family_len as usize + path.len() + 1) as socklen_t;
    // SAFETY: addr holds the NUL-terminated path, len covers it.
    let connected = bound == 0 && unsafe { libc::connect(fd, (&raw const addr).cast(), len) } == 0;
    // SAFETY: a zero-length send on the connected socket.
    if !connected || unsafe { libc::send(fd, std::ptr::null(), 0, 0) } < 0 {
        // SAFETY: errno read, our own fd closed.
        let e = unsafe { *libc::__errno_location() };
        unsafe { libc::close(fd) };
        return set_errno(e);
    }
    fd
}

/// `bind(2)`: an `AF_CAN` address is accepted as is (the socket is a hub member
/// already); every other address goes to libc.
///
/// # Safety
/// The C contract of `bind(2)`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn bind(fd: c_int, addr: *const sockaddr, len: socklen_t) -> c_int {
    // SAFETY: the caller passes a readable address of `len` bytes.
    if !addr.is_null()
        && len as usize >= std::mem::size_of::<libc::sa_family_t>()
        && c_int::from(unsafe { (*addr).sa_family }) == libc::AF_CAN
    {
        return 0;
    }
    match real_bind() {
        // SAFETY: forwarded unchanged.
        Some(real) => unsafe { real(fd, addr, len) },
        None => set_errno(libc::ENOSYS),
    }
}

/// `setsockopt(2)`: options at level `SOL_CAN_RAW` are accepted (a hub member gets
/// every frame); every other option goes to libc.
///
/// # Safety
/// The C contract of `setsockopt(2)`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn setsockopt(
    fd: c_int,
    level: c_int,
    name: c_int,
    value: *const c_void,
    len: socklen_t,
) -> c_int {
    if level == SOL_CAN_RAW {
        return 0;
    }
    match real_setsockopt() {
        // SAFETY: forwarded unchanged.
        Some(real) => unsafe { real(fd, level, name, value, len) },
        None => set_errno(libc::ENOSYS),
    }
}
