//! Bare-metal runtime pieces the host target's `core` does not provide: `mem*` symbols,
//! the panic handler, `rust_eh_personality`, and the isa-debug-exit helper.
//!
//! Compiled only for the images (`not(test)`): host unit tests use `std`'s.

use crate::port::outl;

/// I/O port of QEMU's `isa-debug-exit` device (`-device isa-debug-exit,iobase=0xf4,iosize=0x04`).
pub const DEBUG_EXIT_PORT: u16 = 0xf4;

/// Exit code written by the panic handler; QEMU then exits with status `2 * 2 + 1 = 5`.
pub const EXIT_CODE_PANIC: u32 = 2;

/// Ends the run: writes `code` to isa-debug-exit, so QEMU exits with status `2 * code + 1`.
///
/// Without that device (real hardware, other machines) the CPU halts forever with
/// interrupts disabled.
pub fn exit(code: u32) -> ! {
    outl(DEBUG_EXIT_PORT, code);
    loop {
        // SAFETY: interrupts are off; `hlt` only stops the CPU.
        unsafe { core::arch::asm!("cli", "hlt", options(nomem, nostack)) };
    }
}

/// Resets the board: a hard reset through the PIIX reset control register (port
/// 0xCF9), the keyboard controller's reset line as fallback. QEMU without
/// `-no-reboot` restarts the machine from its firmware (RAM images reload, the flash
/// file keeps its contents); with `-no-reboot` QEMU exits with status 0.
pub fn reset() -> ! {
    crate::port::outb(0xCF9, 0x02);
    crate::port::outb(0xCF9, 0x06);
    crate::port::outb(0x64, 0xFE);
    loop {
        // SAFETY: interrupts are off; `hlt` only stops the CPU.
        unsafe { core::arch::asm!("cli", "hlt", options(nomem, nostack)) };
    }
}

#[cfg(not(test))]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    crate::println!("\nPANIC: {}", info);
    exit(EXIT_CODE_PANIC)
}

/// Needed at opt-level 0: the host target's precompiled `core` was built with unwinding.
/// Images use `panic = "abort"`, so this is never called.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub extern "C" fn rust_eh_personality() {}

// The host target's compiler_builtins does not export the mem* symbols, so the images
// provide them. `rep movsb`/`rep stosb` keep LLVM from turning the bodies back into calls.

/// C `memcpy`.
///
/// # Safety
/// `dst` and `src` must be valid for `n` bytes and must not overlap.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn memcpy(dst: *mut u8, src: *const u8, n: usize) -> *mut u8 {
    // SAFETY: caller contract; DF is clear (boot stub `cld`, never set elsewhere).
    unsafe {
        core::arch::asm!("rep movsb", inout("rcx") n => _, inout("rdi") dst => _,
            inout("rsi") src => _, options(nostack, preserves_flags));
    }
    dst
}

/// C `memmove`.
///
/// # Safety
/// `dst` and `src` must be valid for `n` bytes.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn memmove(dst: *mut u8, src: *const u8, n: usize) -> *mut u8 {
    if (dst as usize) <= (src as usize) || (dst as usize) >= (src as usize).wrapping_add(n) {
        // SAFETY: forward copy is correct when dst is below src or the ranges are disjoint.
        unsafe { memcpy(dst, src, n) }
    } else {
        // SAFETY: backward copy for an overlapping dst above src; DF restored to clear.
        unsafe {
            core::arch::asm!("std", "rep movsb", "cld",
                inout("rcx") n => _,
                inout("rdi") dst.add(n - 1) => _,
                inout("rsi") src.add(n - 1) => _,
                options(nostack));
        }
        dst
    }
}

/// C `memset`.
///
/// # Safety
/// `dst` must be valid for `n` bytes.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn memset(dst: *mut u8, c: i32, n: usize) -> *mut u8 {
    // SAFETY: caller contract.
    unsafe {
        core::arch::asm!("rep stosb", inout("rcx") n => _, inout("rdi") dst => _,
            in("al") c as u8, options(nostack, preserves_flags));
    }
    dst
}

/// C `memcmp`.
///
/// # Safety
/// `a` and `b` must be valid for `n` bytes.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn memcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
    let mut i = 0;
    while i < n {
        // SAFETY: caller contract, i < n.
        let (x, y) = unsafe {
            (
                core::ptr::read_volatile(a.add(i)),
                core::ptr::read_volatile(b.add(i)),
            )
        };
        if x != y {
            return i32::from(x) - i32::from(y);
        }
        i += 1;
    }
    0
}

/// C `bcmp` (equality only).
///
/// # Safety
/// `a` and `b` must be valid for `n` bytes.
#[cfg(not(test))]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn bcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
    // SAFETY: same contract.
    unsafe { memcmp(a, b, n) }
}
