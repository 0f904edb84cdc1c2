//! Time: the TSC, calibrated once against the ACPI PM timer (PIT channel 2 as fallback).
//!
//! Under `-icount shift=0,sleep=off` the TSC runs at 1 GHz of virtual time and the PM
//! timer follows virtual time too, so calibration and every reading are deterministic.

use crate::port::{inb, inl, outb};
use core::sync::atomic::{AtomicU64, Ordering};

/// ACPI PM timer port on QEMU's PIIX4/ICH9 (PM base 0x600 as set by SeaBIOS), 24 bit.
pub const PM_TIMER_PORT: u16 = 0x608;
/// ACPI PM timer frequency.
pub const PM_TIMER_HZ: u64 = 3_579_545;
const PIT_HZ: u64 = 1_193_182;

static TSC_HZ: AtomicU64 = AtomicU64::new(0);
static TSC_ZERO: AtomicU64 = AtomicU64::new(0);

/// Which reference calibrated the TSC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeSource {
    /// ACPI PM timer at [`PM_TIMER_PORT`].
    PmTimer,
    /// PIT channel 2 one-shot.
    Pit,
    /// No reference worked: 1 GHz assumed.
    Assumed,
}

/// Reads the time-stamp counter.
#[inline(always)]
pub fn rdtsc() -> u64 {
    // SAFETY: rdtsc has no side effects.
    unsafe { core::arch::x86_64::_rdtsc() }
}

fn pm_timer() -> u32 {
    inl(PM_TIMER_PORT) & 0x00FF_FFFF
}

fn calibrate_pm() -> Option<u64> {
    // Is it ticking at all? (reads 0xFFFFFFFF or a constant when absent)
    let a = pm_timer();
    let mut changed = false;
    for _ in 0..100_000 {
        if pm_timer() != a {
            changed = true;
            break;
        }
    }
    if !changed || inl(PM_TIMER_PORT) == 0xFFFF_FFFF {
        return None;
    }
    // Several 10 ms windows; each edge of a window is bracketed by two TSC reads. A wide
    // bracket means the emulator was descheduled while reading the timer (a stall in
    // the middle of a window does not matter: both clocks run on). The result is the
    // median of the windows with the narrowest brackets; under heavy load every bracket
    // may be wide, and the least disturbed windows are still far better than the
    // PIT's single unbracketed one.
    const ATTEMPTS: usize = 20;
    const KEPT: usize = 5;
    let mut windows = [(u64::MAX, 0u64); ATTEMPTS];
    let mut n = 0;
    for _ in 0..ATTEMPTS {
        if let Some(w) = pm_window() {
            windows[n] = w;
            n += 1;
            // Enough undisturbed windows: done early.
            if windows[..n]
                .iter()
                .filter(|w| w.0 <= UNDISTURBED_PPM)
                .count()
                == KEPT
            {
                break;
            }
        }
    }
    if n == 0 {
        return None;
    }
    let windows = &mut windows[..n];
    windows.sort_unstable_by_key(|w| w.0);
    let best = &mut windows[..n.min(KEPT)];
    best.sort_unstable_by_key(|w| w.1);
    Some(best[best.len() / 2].1)
}

/// A window whose wider edge bracket is at most this many millionths of its span
/// counts as undisturbed.
const UNDISTURBED_PPM: u64 = 500;

/// One bracketed 10 ms measurement of the TSC rate against the PM timer: (wider edge
/// bracket in millionths of the span, TSC Hz); `None` when the timer never advances.
fn pm_window() -> Option<(u64, u64)> {
    let ticks_window: u32 = (PM_TIMER_HZ / 100) as u32;
    let a0 = rdtsc();
    let start = pm_timer();
    let a1 = rdtsc();
    let mut spins = 0u64;
    let (b0, elapsed, b1) = loop {
        let b0 = rdtsc();
        let elapsed = pm_timer().wrapping_sub(start) & 0x00FF_FFFF;
        let b1 = rdtsc();
        if elapsed >= ticks_window {
            break (b0, elapsed, b1);
        }
        spins += 1;
        if spins > 100_000_000 {
            return None;
        }
    };
    let t0 = a0 / 2 + a1 / 2;
    let t1 = b0 / 2 + b1 / 2;
    let span = t1.checked_sub(t0).filter(|&s| s > 0)?;
    let bracket_ppm = ((a1 - a0).max(b1 - b0) as u128 * 1_000_000 / span as u128) as u64;
    let hz = (span as u128 * PM_TIMER_HZ as u128 / elapsed as u128) as u64;
    Some((bracket_ppm, hz))
}

fn calibrate_pit() -> Option<u64> {
    let count: u16 = (PIT_HZ / 100) as u16; // 10 ms
    let gate = inb(0x61) & !0x03;
    outb(0x61, gate); // gate low, speaker off
    outb(0x43, 0xB0); // channel 2, lo/hi, mode 0, binary
    outb(0x42, (count & 0xFF) as u8);
    outb(0x42, (count >> 8) as u8);
    outb(0x61, gate | 0x01); // gate high: start counting
    let t0 = rdtsc();
    let mut spins = 0u64;
    while inb(0x61) & 0x20 == 0 {
        spins += 1;
        if spins > 100_000_000 {
            return None;
        }
    }
    let t1 = rdtsc();
    outb(0x61, gate);
    Some(((t1 - t0) as u128 * PIT_HZ as u128 / count as u128) as u64)
}

/// Calibrates the TSC and sets time zero (`now_us() == 0`). Called by [`crate::Board::init`].
pub fn init() -> TimeSource {
    let (hz, source) = match calibrate_pm() {
        Some(hz) if hz > 1_000_000 => (hz, TimeSource::PmTimer),
        _ => match calibrate_pit() {
            Some(hz) if hz > 1_000_000 => (hz, TimeSource::Pit),
            _ => (1_000_000_000, TimeSource::Assumed),
        },
    };
    TSC_HZ.store(hz, Ordering::Relaxed);
    TSC_ZERO.store(rdtsc(), Ordering::Relaxed);
    source
}

/// Calibrated TSC frequency in Hz (0 before [`init`]).
pub fn tsc_hz() -> u64 {
    TSC_HZ.load(Ordering::Relaxed)
}

static TIME_SCALE: AtomicU64 = AtomicU64::new(1);

/// Run the board clock `scale` times slower than real time (1 = real time). A board
/// whose emulation cannot keep its control rate in real time (two levels of TCG in the
/// test VM) runs in consistent slow motion instead; the host scales its own timing
/// by the same factor. Set once at boot (fw_cfg `opt/time_scale`), before time is read.
pub fn set_time_scale(scale: u64) {
    TIME_SCALE.store(scale.max(1), Ordering::Relaxed);
}

/// The board clock's slow-down factor (see [`set_time_scale`]).
pub fn time_scale() -> u64 {
    TIME_SCALE.load(Ordering::Relaxed)
}

/// Board microseconds since [`init`]: real time divided by [`time_scale`] (monotonic,
/// wraps after ~584,000 years).
pub fn now_us() -> u64 {
    let hz = TSC_HZ.load(Ordering::Relaxed);
    if hz == 0 {
        return 0;
    }
    let ticks = rdtsc().wrapping_sub(TSC_ZERO.load(Ordering::Relaxed));
    (ticks as u128 * 1_000_000 / (hz as u128 * TIME_SCALE.load(Ordering::Relaxed) as u128)) as u64
}

/// Busy-waits for `ns` nanoseconds of board time: on the TSC, slowed by the time
/// scale like [`now_us`]; at least `ns`, never less.
fn delay_ns(ns: u64) {
    let hz = TSC_HZ.load(Ordering::Relaxed);
    let scale = TIME_SCALE.load(Ordering::Relaxed).max(1);
    // Before calibration there is no time base: the wait is empty.
    let ticks = (u128::from(ns) * u128::from(hz) * u128::from(scale)).div_ceil(1_000_000_000);
    let start = rdtsc();
    while u128::from(rdtsc().wrapping_sub(start)) < ticks {
        core::hint::spin_loop();
    }
}

/// The board clock: a copyable handle on [`now_us`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Clock;

impl Clock {
    /// Microseconds since board init.
    pub fn now_us(&self) -> u64 {
        now_us()
    }
}

/// The board's waits go through embedded-hal's delay trait (a busy wait: the crate
/// never sleeps outside the idle halt, see [`crate::idle`]).
impl embedded_hal::delay::DelayNs for Clock {
    fn delay_ns(&mut self, ns: u32) {
        delay_ns(u64::from(ns));
    }
}
