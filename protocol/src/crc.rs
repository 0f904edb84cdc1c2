//! Check sequences: CRC-32/ISO-HDLC for transfers and uploads, CRC-8/AUTOSAR for
//! single frames. Both come from the `crc` crate (table-driven, no_std).

use crc::{CRC_8_AUTOSAR, CRC_32_ISO_HDLC, Crc};

/// CRC-32/ISO-HDLC (the zlib/Ethernet CRC), as used by `BulkRequest::Begin`.
pub const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);
/// CRC-8/AUTOSAR (polynomial 0x2F), protecting single frames.
pub const CRC8: Crc<u8> = Crc::<u8>::new(&CRC_8_AUTOSAR);

/// CRC-32/ISO-HDLC of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// CRC-8/AUTOSAR of `bytes`.
pub fn crc8(bytes: &[u8]) -> u8 {
    CRC8.checksum(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_check_values() {
        // The "check" values of the CRC catalogue for the ASCII string "123456789".
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc8(b"123456789"), 0xDF);
    }
}
