//! Deterministic self-test image (no CAN). Run under `-icount shift=0,sleep=off`; its
//! serial output is compared with `qemu-tests/golden/selftest.txt`.
//!
//! Only values that are exact functions of the code's inputs (or rounded virtual-time
//! measurements) are printed, so the golden file survives unrelated code changes.
#![no_std]
#![no_main]

use board_qemu::{exit, println, time};

board_qemu::entry!(main);

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}

fn main() -> ! {
    let (_serial, source) = board_qemu::board::init_basic();
    println!("selftest: board-qemu deterministic self-test v1");
    println!("time source: {:?}", source);
    println!("tsc: {} MHz", (time::tsc_hz() + 500_000) / 1_000_000);

    // CRC-32 (IEEE) of a 4 KiB LCG buffer; check value of "123456789" first.
    println!("crc32(\"123456789\") = 0x{:08x}", crc32(b"123456789"));
    let mut buf = [0u8; 4096];
    let mut x: u32 = 12345;
    for b in buf.iter_mut() {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        *b = (x >> 16) as u8;
    }
    println!("crc32(lcg 4096) = 0x{:08x}", crc32(&buf));
    // memmove/memset paths.
    buf.copy_within(0..2048, 1);
    buf[4000..].fill(0xA5);
    println!("crc32(after copy_within+fill) = 0x{:08x}", crc32(&buf));

    // Float math through libm (softfloat-free code paths on x86_64 SSE2).
    let mut s = 0.0f64;
    for i in 0..1000 {
        let t = f64::from(i) * 0.01;
        s += libm::sin(t) * libm::exp(-t * 0.1) + libm::sqrt(t);
    }
    println!("float sum = {:.9} (bits 0x{:016x})", s, s.to_bits());
    let a = libm::atan2f(1.0, 2.0);
    println!("atan2f(1,2) = {:.7} (bits 0x{:08x})", a, a.to_bits());

    // Virtual-time measurement: a 10 ms busy wait measured with the PM timer.
    let pm0 = board_qemu::port::inl(time::PM_TIMER_PORT) & 0x00FF_FFFF;
    let t0 = time::now_us();
    embedded_hal::delay::DelayNs::delay_ms(&mut time::Clock, 10);
    let dt_us = time::now_us() - t0;
    let pm1 = board_qemu::port::inl(time::PM_TIMER_PORT) & 0x00FF_FFFF;
    let pm_us = u64::from(pm1.wrapping_sub(pm0) & 0x00FF_FFFF) * 1_000_000 / time::PM_TIMER_HZ;
    println!(
        "delay 10 ms: tsc {} ms, pm timer {} ms",
        (dt_us + 500) / 1000,
        (pm_us + 500) / 1000
    );
    println!("selftest: done");
    exit(0)
}
