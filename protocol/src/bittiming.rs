//! Classic CAN frame lengths in bits, for bus time and bus load figures.
//!
//! Two counts: the exact length of a concrete frame (its real bit stream from start of
//! frame to the end of the CRC, with the CRC-15 computed and stuff bits inserted after
//! every five equal bits), and the worst case for a frame of that ID length and DLC
//! (Davis, Burns, Bril, Lukkien 2007: `floor((g + 8 s - 1) / 4)` stuff bits with g = 34
//! for 11-bit and g = 54 for 29-bit identifiers). Both include the 3-bit interframe
//! space.

use embedded_can::Id;

/// Bits after the CRC that are never stuffed: CRC delimiter, ACK slot and delimiter,
/// end of frame (7), interframe space (3).
const UNSTUFFED_TAIL_BITS: u32 = 1 + 2 + 7 + 3;

/// Worst-case length in bits of a data frame with `dlc` data bytes.
pub const fn frame_bits_worst_case(extended: bool, dlc: usize) -> u32 {
    let n = if dlc > 8 { 8 } else { dlc } as u32;
    let (g, fixed) = if extended { (54, 67) } else { (34, 47) };
    fixed + 8 * n + (g + 8 * n - 1) / 4
}

/// Length in bits of a frame before stuffing (including interframe space).
pub const fn frame_bits_unstuffed(extended: bool, dlc: usize) -> u32 {
    let n = if dlc > 8 { 8 } else { dlc } as u32;
    (if extended { 67 } else { 47 }) + 8 * n
}

/// Bit writer for the stuffed part of a frame (SOF .. CRC).
struct Bits {
    bits: [bool; 160],
    len: usize,
}

impl Bits {
    fn push(&mut self, value: u32, width: u32) {
        for i in (0..width).rev() {
            self.bits[self.len] = (value >> i) & 1 == 1;
            self.len += 1;
        }
    }
}

fn crc15(bits: &[bool]) -> u16 {
    let mut crc: u16 = 0;
    for &b in bits {
        let next = b ^ ((crc >> 14) & 1 == 1);
        crc = (crc << 1) & 0x7FFF;
        if next {
            crc ^= 0x4599;
        }
    }
    crc
}

/// Exact length in bits of a data frame with identifier `id` and `data` (at most 8
/// bytes; longer data is cut at 8), as it appears on the bus.
pub fn frame_bits_exact(id: Id, data: &[u8]) -> u32 {
    let data = &data[..data.len().min(8)];
    let mut b = Bits {
        bits: [false; 160],
        len: 0,
    };
    b.push(0, 1); // SOF
    match id {
        Id::Standard(sid) => {
            b.push(sid.as_raw() as u32, 11);
            b.push(0, 1); // RTR (data frame)
            b.push(0, 1); // IDE
            b.push(0, 1); // r0
        }
        Id::Extended(eid) => {
            let raw = eid.as_raw();
            b.push(raw >> 18, 11);
            b.push(1, 1); // SRR
            b.push(1, 1); // IDE
            b.push(raw & 0x3FFFF, 18);
            b.push(0, 1); // RTR
            b.push(0, 2); // r1, r0
        }
    }
    b.push(data.len() as u32, 4);
    for &byte in data {
        b.push(byte as u32, 8);
    }
    let crc = crc15(&b.bits[..b.len]);
    b.push(crc as u32, 15);

    let mut stuff = 0;
    let mut run = 0;
    let mut last = None;
    for &bit in &b.bits[..b.len] {
        if Some(bit) == last {
            run += 1;
        } else {
            run = 1;
            last = Some(bit);
        }
        if run == 5 {
            // The stuff bit has the opposite value and starts a new run.
            stuff += 1;
            last = Some(!bit);
            run = 1;
        }
    }
    b.len as u32 + stuff + UNSTUFFED_TAIL_BITS
}

/// Seconds on the bus for `bits` at `bitrate_bps`.
pub fn bus_time_s(bits: u64, bitrate_bps: u32) -> f64 {
    bits as f64 / bitrate_bps as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{ExtendedId, StandardId};

    #[test]
    fn textbook_worst_cases() {
        // Davis et al. 2007: 8-byte standard frame 135 bits, extended 160 bits.
        assert_eq!(frame_bits_worst_case(false, 8), 135);
        assert_eq!(frame_bits_worst_case(true, 8), 160);
        assert_eq!(frame_bits_worst_case(false, 0), 55);
        assert_eq!(frame_bits_unstuffed(false, 0), 47);
    }

    #[test]
    fn exact_is_between_unstuffed_and_worst_case() {
        let mut x: u32 = 12345;
        for _ in 0..2000 {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let dlc = (x >> 8) as usize % 9;
            let data: Vec<u8> = (0..dlc).map(|i| (x >> (i % 4 * 8)) as u8).collect();
            let ext = x & 1 == 1;
            let id = if ext {
                Id::Extended(ExtendedId::new(x >> 3 & 0x1FFF_FFFF).unwrap())
            } else {
                Id::Standard(StandardId::new((x >> 5) as u16 & 0x7FF).unwrap())
            };
            let bits = frame_bits_exact(id, &data);
            assert!(bits >= frame_bits_unstuffed(ext, dlc), "{bits}");
            assert!(bits <= frame_bits_worst_case(ext, dlc), "{bits}");
        }
    }

    #[test]
    fn all_zero_frame_is_heavily_stuffed() {
        // ID 0, DLC 0: SOF + 11 + RTR + IDE + r0 + DLC = 19 zero bits, and the CRC-15
        // of all zeros is 0: 34 zeros. A stuff bit (a one) follows every fifth zero.
        let bits = frame_bits_exact(Id::Standard(StandardId::ZERO), &[]);
        let stuff = 34 / 5;
        assert_eq!(bits, 34 + stuff + UNSTUFFED_TAIL_BITS);
    }
}
