//! On-flash records (little endian, each closed by a CRC-32 over its first 28 bytes).

use protocol::crc::crc32;

/// Length of every record (boot state, slot header), bytes.
pub const RECORD_LEN: usize = 32;
/// Magic of a boot-state record.
pub const STATE_MAGIC: [u8; 4] = *b"VBS1";
/// Magic of a slot header.
pub const SLOT_MAGIC: [u8; 4] = *b"VSL1";
/// Magic of the image info at the start of a firmware payload.
pub const IMAGE_INFO_MAGIC: [u8; 4] = *b"VFW1";
/// Length of [`ImageInfo`], bytes.
pub const IMAGE_INFO_LEN: usize = 16;

const NO_SLOT: u8 = 0xFF;

/// One of the two image slots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Slot {
    /// The first slot.
    A,
    /// The second slot.
    B,
}

impl Slot {
    /// Index 0 or 1.
    pub const fn index(self) -> usize {
        match self {
            Slot::A => 0,
            Slot::B => 1,
        }
    }

    /// The other slot.
    pub const fn other(self) -> Slot {
        match self {
            Slot::A => Slot::B,
            Slot::B => Slot::A,
        }
    }

    fn code(slot: Option<Slot>) -> u8 {
        slot.map_or(NO_SLOT, |s| s.index() as u8)
    }

    fn from_code(code: u8) -> Option<Option<Slot>> {
        match code {
            0 => Some(Some(Slot::A)),
            1 => Some(Some(Slot::B)),
            NO_SLOT => Some(None),
            _ => None,
        }
    }
}

fn seal_record(mut r: [u8; RECORD_LEN]) -> [u8; RECORD_LEN] {
    let crc = crc32(&r[..28]);
    r[28..].copy_from_slice(&crc.to_le_bytes());
    r
}

fn record_ok(r: &[u8; RECORD_LEN], magic: [u8; 4]) -> bool {
    r[..4] == magic && crc32(&r[..28]).to_le_bytes() == r[28..]
}

fn u32_at(r: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([r[at], r[at + 1], r[at + 2], r[at + 3]])
}

/// The boot state (both record copies hold one; the higher valid sequence wins).
///
/// | offset | bytes | field                                               |
/// |--------|-------|-----------------------------------------------------|
/// | 0      | 4     | [`STATE_MAGIC`]                                     |
/// | 4      | 4     | sequence number                                     |
/// | 8      | 1     | confirmed slot (0, 1; 0xFF none)                    |
/// | 9      | 1     | pending slot (0, 1; 0xFF none)                      |
/// | 10     | 1     | trial boots of the pending slot so far              |
/// | 11     | 1     | flags: bit 0 = the last pending image was rolled back |
/// | 12     | 4     | last accepted firmware upload counter               |
/// | 16     | 4     | last accepted plan upload counter                   |
/// | 20     | 8     | zero                                                |
/// | 28     | 4     | CRC-32 of bytes 0..28                               |
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BootState {
    /// Sequence number; every write increments it.
    pub sequence: u32,
    /// The slot known good.
    pub confirmed: Option<Slot>,
    /// A verified image waiting to prove itself.
    pub pending: Option<Slot>,
    /// Trial boots of the pending image so far.
    pub trial_boots: u8,
    /// The last pending image was dropped without confirmation.
    pub rolled_back: bool,
    /// Last firmware upload counter accepted (signed uploads need a higher one).
    pub firmware_counter: u32,
    /// Last plan upload counter accepted, kept here so that a reset does not reopen
    /// the board to plans sealed before (0 in records written before it existed).
    pub plan_counter: u32,
}

impl BootState {
    /// The record bytes.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut r = [0u8; RECORD_LEN];
        r[..4].copy_from_slice(&STATE_MAGIC);
        r[4..8].copy_from_slice(&self.sequence.to_le_bytes());
        r[8] = Slot::code(self.confirmed);
        r[9] = Slot::code(self.pending);
        r[10] = self.trial_boots;
        r[11] = u8::from(self.rolled_back);
        r[12..16].copy_from_slice(&self.firmware_counter.to_le_bytes());
        r[16..20].copy_from_slice(&self.plan_counter.to_le_bytes());
        seal_record(r)
    }

    /// Parse a record; `None` when magic, CRC or a field is wrong (an erased or
    /// half-written copy).
    pub fn decode(r: &[u8; RECORD_LEN]) -> Option<Self> {
        if !record_ok(r, STATE_MAGIC) || r[11] > 1 {
            return None;
        }
        Some(BootState {
            sequence: u32_at(r, 4),
            confirmed: Slot::from_code(r[8])?,
            pending: Slot::from_code(r[9])?,
            trial_boots: r[10],
            rolled_back: r[11] == 1,
            firmware_counter: u32_at(r, 12),
            plan_counter: u32_at(r, 16),
        })
    }
}

/// The header of a slot, programmed after its content verified.
///
/// | offset | bytes | field                                               |
/// |--------|-------|-----------------------------------------------------|
/// | 0      | 4     | [`SLOT_MAGIC`]                                      |
/// | 4      | 4     | content length (payload and trailer), bytes         |
/// | 8      | 4     | CRC-32 of the content (as announced in `Begin`)     |
/// | 12     | 3     | image version (major, minor, patch)                 |
/// | 15     | 1     | zero                                                |
/// | 16     | 4     | upload counter the content was signed with          |
/// | 20     | 8     | zero                                                |
/// | 28     | 4     | CRC-32 of bytes 0..28                               |
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotHeader {
    /// Content length, bytes.
    pub content_len: u32,
    /// CRC-32 of the content.
    pub content_crc32: u32,
    /// Image version.
    pub version: [u8; 3],
    /// Upload counter of the signature.
    pub counter: u32,
}

impl SlotHeader {
    /// The record bytes.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut r = [0u8; RECORD_LEN];
        r[..4].copy_from_slice(&SLOT_MAGIC);
        r[4..8].copy_from_slice(&self.content_len.to_le_bytes());
        r[8..12].copy_from_slice(&self.content_crc32.to_le_bytes());
        r[12..15].copy_from_slice(&self.version);
        r[16..20].copy_from_slice(&self.counter.to_le_bytes());
        seal_record(r)
    }

    /// Parse a header; `None` for an erased, half-written or foreign one.
    pub fn decode(r: &[u8; RECORD_LEN]) -> Option<Self> {
        if !record_ok(r, SLOT_MAGIC) {
            return None;
        }
        Some(SlotHeader {
            content_len: u32_at(r, 4),
            content_crc32: u32_at(r, 8),
            version: [r[12], r[13], r[14]],
            counter: u32_at(r, 16),
        })
    }
}

/// The first [`IMAGE_INFO_LEN`] bytes of a firmware payload, written by the image
/// builder: magic [`IMAGE_INFO_MAGIC`] (4), version (3), zero (1), body length
/// after the info (u32), zero (4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageInfo {
    /// Version the image announces in its `Boot` message.
    pub version: [u8; 3],
    /// Length of the image body after the info, bytes.
    pub body_len: u32,
}

impl ImageInfo {
    /// The info bytes.
    pub fn encode(&self) -> [u8; IMAGE_INFO_LEN] {
        let mut b = [0u8; IMAGE_INFO_LEN];
        b[..4].copy_from_slice(&IMAGE_INFO_MAGIC);
        b[4..7].copy_from_slice(&self.version);
        b[8..12].copy_from_slice(&self.body_len.to_le_bytes());
        b
    }

    /// Parse the start of a payload; `None` without the magic.
    pub fn decode(b: &[u8; IMAGE_INFO_LEN]) -> Option<Self> {
        if b[..4] != IMAGE_INFO_MAGIC {
            return None;
        }
        Some(ImageInfo {
            version: [b[4], b[5], b[6]],
            body_len: u32_at(b, 8),
        })
    }

    /// An image: info for `version` followed by `body` (host side).
    #[cfg(feature = "std")]
    pub fn build(version: [u8; 3], body: &[u8]) -> std::vec::Vec<u8> {
        let info = ImageInfo {
            version,
            body_len: body.len() as u32,
        };
        let mut image = info.encode().to_vec();
        image.extend_from_slice(body);
        image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_any_damage_is_detected() {
        let s = BootState {
            sequence: 7,
            confirmed: Some(Slot::B),
            pending: Some(Slot::A),
            trial_boots: 1,
            rolled_back: false,
            firmware_counter: 42,
            plan_counter: 0x0102_0304,
        };
        let bytes = s.encode();
        assert_eq!(BootState::decode(&bytes), Some(s));
        // Hand-checked layout: magic, sequence 7 LE, slots, trials, firmware counter
        // 42 LE, plan counter LE, zeros.
        assert_eq!(
            &bytes[..28],
            b"VBS1\x07\0\0\0\x01\x00\x01\x00\x2a\0\0\0\x04\x03\x02\x01\0\0\0\0\0\0\0\0"
        );
        for i in 0..RECORD_LEN {
            let mut d = bytes;
            d[i] ^= 0x10;
            assert_eq!(BootState::decode(&d), None, "byte {i}");
        }
        assert_eq!(BootState::decode(&[0xFF; RECORD_LEN]), None);
        let h = SlotHeader {
            content_len: 1000,
            content_crc32: 0xdead_beef,
            version: [1, 2, 3],
            counter: 9,
        };
        assert_eq!(SlotHeader::decode(&h.encode()), Some(h));
        assert_eq!(SlotHeader::decode(&[0xFF; RECORD_LEN]), None);
    }
}
