//! QEMU fw_cfg (I/O ports 0x510 selector, 0x511 data): named files such as
//! `-fw_cfg name=opt/node_id,string=17`.

use crate::port::{inb, outw};

const SELECTOR_PORT: u16 = 0x510;
const DATA_PORT: u16 = 0x511;
const KEY_SIGNATURE: u16 = 0x0000;
const KEY_FILE_DIR: u16 = 0x0019;

/// fw_cfg errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FwCfgError {
    /// No fw_cfg device (signature is not "QEMU").
    NotPresent,
    /// No file of that name.
    NotFound,
}

fn select(key: u16) {
    outw(SELECTOR_PORT, key);
}

fn read_bytes(buf: &mut [u8]) {
    for b in buf {
        *b = inb(DATA_PORT);
    }
}

fn read_be_u32() -> u32 {
    let mut b = [0u8; 4];
    read_bytes(&mut b);
    u32::from_be_bytes(b)
}

/// True when QEMU's fw_cfg device answers with its signature.
pub fn present() -> bool {
    select(KEY_SIGNATURE);
    let mut sig = [0u8; 4];
    read_bytes(&mut sig);
    &sig == b"QEMU"
}

/// Reads the named fw_cfg file into `buf`; returns the file's full size (bytes beyond
/// `buf.len()` are not read).
pub fn read_file(name: &str, buf: &mut [u8]) -> Result<usize, FwCfgError> {
    if !present() {
        return Err(FwCfgError::NotPresent);
    }
    select(KEY_FILE_DIR);
    let count = read_be_u32();
    for _ in 0..count.min(4096) {
        let size = read_be_u32() as usize;
        let mut sel = [0u8; 2];
        read_bytes(&mut sel);
        let mut reserved = [0u8; 2];
        read_bytes(&mut reserved);
        let mut fname = [0u8; 56];
        read_bytes(&mut fname);
        let len = fname.iter().position(|&b| b == 0).unwrap_or(fname.len());
        if &fname[..len] == name.as_bytes() {
            select(u16::from_be_bytes(sel));
            let n = size.min(buf.len());
            read_bytes(&mut buf[..n]);
            return Ok(size);
        }
    }
    Err(FwCfgError::NotFound)
}

/// Parses a small unsigned integer: decimal, or hex with a `0x` prefix; surrounding
/// whitespace and NULs are ignored. `None` when empty, malformed or out of range.
pub fn parse_u32(text: &[u8]) -> Option<u32> {
    let t = trim(text);
    let (digits, radix) = match t {
        [b'0', b'x' | b'X', rest @ ..] => (rest, 16),
        _ => (t, 10),
    };
    if digits.is_empty() {
        return None;
    }
    let mut v: u32 = 0;
    for &c in digits {
        let d = (c as char).to_digit(radix)?;
        v = v.checked_mul(radix)?.checked_add(d)?;
    }
    Some(v)
}

fn trim(mut t: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = t {
        if first.is_ascii_whitespace() || *first == 0 {
            t = rest
        } else {
            break;
        }
    }
    while let [rest @ .., last] = t {
        if last.is_ascii_whitespace() || *last == 0 {
            t = rest
        } else {
            break;
        }
    }
    t
}

/// Reads an integer option file such as `opt/node_id`.
pub fn read_u32(name: &str) -> Option<u32> {
    let mut buf = [0u8; 32];
    let size = read_file(name, &mut buf).ok()?;
    parse_u32(&buf[..size.min(buf.len())])
}

/// Parses a comma-separated list of signed decimal integers into `out`; `None` unless
/// it holds exactly `out.len()` well-formed values (surrounding whitespace is ignored).
pub fn parse_i32_list(text: &[u8], out: &mut [i32]) -> Option<()> {
    let mut n = 0;
    for item in trim(text).split(|&c| c == b',') {
        let t = trim(item);
        let (negative, digits) = match t {
            [b'-', rest @ ..] => (true, rest),
            _ => (false, t),
        };
        if digits.is_empty() || n >= out.len() {
            return None;
        }
        let mut v: i64 = 0;
        for &c in digits {
            v = v * 10 + i64::from((c as char).to_digit(10)?);
            if v > i64::from(i32::MAX) + 1 {
                return None;
            }
        }
        out[n] = i32::try_from(if negative { -v } else { v }).ok()?;
        n += 1;
    }
    (n == out.len()).then_some(())
}

/// The simulated robot's start pose (fw_cfg `opt/start_pose`): 15 comma-separated
/// angles in micro-radians, the six PUMA joints then the three fingers' three joints.
/// `None` when absent or malformed (the images then use their built-in rest pose).
pub fn read_start_pose() -> Option<([f64; 6], [[f64; 3]; 3])> {
    let mut buf = [0u8; 256];
    let size = read_file("opt/start_pose", &mut buf).ok()?;
    let mut v = [0i32; 15];
    parse_i32_list(&buf[..size.min(buf.len())], &mut v)?;
    let rad = |i: usize| f64::from(v[i]) * 1e-6;
    Some((
        core::array::from_fn(rad),
        core::array::from_fn(|f| core::array::from_fn(|j| rad(6 + 3 * f + j))),
    ))
}

#[cfg(test)]
mod tests {
    use super::{parse_i32_list, parse_u32};

    #[test]
    fn parses_integer_lists_of_the_exact_length() {
        let mut v = [0i32; 3];
        assert_eq!(parse_i32_list(b" 1,-20, 300 \0", &mut v), Some(()));
        assert_eq!(v, [1, -20, 300]);
        assert_eq!(parse_i32_list(b"1,2", &mut v), None);
        assert_eq!(parse_i32_list(b"1,2,3,4", &mut v), None);
        assert_eq!(parse_i32_list(b"1,,3", &mut v), None);
        assert_eq!(parse_i32_list(b"1,x,3", &mut v), None);
        assert_eq!(parse_i32_list(b"1,2,2147483648", &mut v), None);
        assert_eq!(parse_i32_list(b"1,2,-2147483648", &mut v), Some(()));
        assert_eq!(v[2], i32::MIN);
    }

    #[test]
    fn parses_decimal_and_hex() {
        assert_eq!(parse_u32(b"17"), Some(17));
        assert_eq!(parse_u32(b" 0x12\n"), Some(0x12));
        assert_eq!(parse_u32(b"18\0"), Some(18));
        assert_eq!(parse_u32(b""), None);
        assert_eq!(parse_u32(b"0x"), None);
        assert_eq!(parse_u32(b"1z"), None);
        assert_eq!(parse_u32(b"99999999999"), None);
    }
}
