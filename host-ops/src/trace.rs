//! Bus traffic in readable form: `host-planner decode LOG` (a `candump -L` log file)
//! and `host-planner monitor --iface IFACE` (live SocketCAN traffic).
//!
//! Every frame is attributed to its class and node by the protocol's id map; transport
//! frames are reassembled per (class, node) exactly as a node would, so multi-frame
//! messages appear once, complete and CRC-checked, and broken transfers are reported
//! as transport errors. Frames outside the id map are shown raw.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::{BufRead, Write};

use embedded_can::{ExtendedId, Id, StandardId};
use protocol::transport::{FrameKind, Reassembler, frame_kind};
use protocol::{FrameId, Message};

/// One frame as read from a log or a socket.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedFrame {
    /// Timestamp, seconds (log time or time since monitoring started).
    pub t_s: f64,
    /// Identifier.
    pub id: Id,
    /// Remote frame.
    pub remote: bool,
    /// Data bytes (empty for remote frames).
    pub data: Vec<u8>,
}

/// A line of a `candump -L` log that is not a classic CAN frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {what}")]
pub struct LogError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub what: String,
}

/// Parse one `candump -L` line: `(1700000000.123456) can0 123#DEADBEEF`, `...#R`,
/// `...#R4`, extended ids with 8 hex digits. CAN FD (`##`) is refused.
pub fn parse_candump_line(line: &str, number: usize) -> Result<LoggedFrame, LogError> {
    let err = |what: &str| LogError {
        line: number,
        what: what.to_string(),
    };
    let mut parts = line.split_whitespace();
    let stamp = parts.next().ok_or_else(|| err("empty line"))?;
    let t_s = stamp
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| err("timestamp is not of the form (seconds.micros)"))?;
    let _iface = parts.next().ok_or_else(|| err("missing interface"))?;
    let frame = parts.next().ok_or_else(|| err("missing frame"))?;
    let (id_hex, rest) = frame
        .split_once('#')
        .ok_or_else(|| err("frame has no '#' between id and data"))?;
    if rest.starts_with('#') {
        return Err(err("CAN FD frames are not part of this protocol"));
    }
    let raw = u32::from_str_radix(id_hex, 16).map_err(|_| err("identifier is not hexadecimal"))?;
    let id = if id_hex.len() == 3 {
        Id::Standard(StandardId::new(raw as u16).ok_or_else(|| err("standard id above 0x7FF"))?)
    } else if id_hex.len() == 8 {
        Id::Extended(ExtendedId::new(raw).ok_or_else(|| err("extended id above 0x1FFFFFFF"))?)
    } else {
        return Err(err(
            "identifier must have 3 (standard) or 8 (extended) hex digits",
        ));
    };
    if let Some(dlc) = rest.strip_prefix('R') {
        if !dlc.is_empty() && dlc.parse::<u8>().map_or(true, |d| d > 8) {
            return Err(err("remote frame DLC must be 0..8"));
        }
        return Ok(LoggedFrame {
            t_s,
            id,
            remote: true,
            data: Vec::new(),
        });
    }
    let hex: String = rest.chars().filter(|c| *c != '.').collect();
    if !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(err("data is not hexadecimal"));
    }
    if !hex.len().is_multiple_of(2) || hex.len() > 16 {
        return Err(err("data must be 0..8 bytes of two hex digits each"));
    }
    let data = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16))
        .collect::<Result<Vec<u8>, _>>()
        .map_err(|_| err("data is not hexadecimal"))?;
    Ok(LoggedFrame {
        t_s,
        id,
        remote: false,
        data,
    })
}

/// Turns frames into readable lines, reassembling multi-frame messages.
#[derive(Default)]
pub struct Decoder {
    reassemblers: HashMap<(u8, u8), Box<Reassembler<4096>>>,
}

fn id_text(id: Id) -> String {
    match id {
        Id::Standard(s) => format!("{:03X}", s.as_raw()),
        Id::Extended(e) => format!("{:08X}", e.as_raw()),
    }
}

fn hex(data: &[u8]) -> String {
    data.iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl Decoder {
    /// Describe one frame; `None` while a multi-frame message is still incomplete.
    pub fn decode(&mut self, f: &LoggedFrame) -> Option<String> {
        let mut line = format!("{:>14.6} {:>8} ", f.t_s, id_text(f.id));
        let Some(fid) = FrameId::parse(f.id).filter(|_| !f.remote) else {
            let _ = write!(
                line,
                "{} [{}] {}",
                if f.remote { "remote" } else { "raw" },
                f.data.len(),
                hex(&f.data)
            );
            return Some(line);
        };
        let _ = write!(line, "node {:#04x} {:?}: ", fid.node.raw(), fid.class);
        if frame_kind(&f.data) == FrameKind::FlowControl {
            let status = protocol::transport::FlowStatus::from_frame_data(&f.data);
            let _ = write!(line, "flow control {status:?}");
            return Some(line);
        }
        let rx = self
            .reassemblers
            .entry((fid.class.code(), fid.node.raw()))
            .or_insert_with(|| Box::new(Reassembler::new()));
        let micros = (f.t_s * 1e6) as u64;
        match rx.push(&f.data, micros) {
            Ok(Some(len)) => {
                match Message::decode(fid.class, &rx.message()[..len]) {
                    Ok(m) => {
                        let _ = write!(line, "{}", describe(&m));
                    }
                    Err(e) => {
                        let _ = write!(line, "undecodable {} byte payload ({e})", len);
                    }
                }
                Some(line)
            }
            Ok(None) => None,
            Err(e) => {
                let _ = write!(line, "transport error: {e} [{}]", hex(&f.data));
                Some(line)
            }
        }
    }
}

/// A message in words.
pub fn describe(m: &Message<'_>) -> String {
    match m {
        Message::Heartbeat(h) => {
            let faults: Vec<&str> = h.faults.names().collect();
            format!(
                "{:?}, drives {:?}, up {} s, faults {}, uploads {}",
                h.state,
                h.drive,
                h.uptime_s,
                if faults.is_empty() {
                    "none".to_string()
                } else {
                    faults.join(",")
                },
                h.trust.name()
            )
        }
        Message::Boot(b) => format!(
            "{:?} firmware {}.{}.{}, uploads {}",
            b.kind,
            b.version[0],
            b.version[1],
            b.version[2],
            b.trust.name()
        ),
        Message::BulkRequest(protocol::BulkRequest::Chunk { offset, data }) => {
            format!("chunk at {offset}, {} bytes", data.len())
        }
        Message::Telemetry(protocol::Telemetry::Axis {
            axis,
            position_urad,
            velocity_urad_s,
            current_ma,
        }) => format!(
            "axis {axis}: {:.6} rad, {:.6} rad/s, {:.3} A",
            *position_urad as f64 * 1e-6,
            *velocity_urad_s as f64 * 1e-6,
            *current_ma as f64 * 1e-3
        ),
        Message::Telemetry(protocol::Telemetry::Tendons { finger, tension_cn }) => format!(
            "finger {finger} tensions {:?} N",
            tension_cn.map(|t| t as f64 / 100.0)
        ),
        other => format!("{other:?}"),
    }
}

/// Decode a `candump -L` log into `out`; bad lines are reported in place and
/// counted. Returns (frames, bad lines).
pub fn decode_log(input: impl BufRead, mut out: impl Write) -> std::io::Result<(usize, usize)> {
    let mut decoder = Decoder::default();
    let (mut frames, mut bad) = (0, 0);
    for (i, bytes) in input.split(b'\n').enumerate() {
        let bytes = bytes?;
        // A line that is not text is skipped like any other malformed line.
        let Ok(line) = std::str::from_utf8(&bytes) else {
            bad += 1;
            writeln!(out, "# skipped line {}: not UTF-8 text", i + 1)?;
            continue;
        };
        let line = line.strip_suffix('\r').unwrap_or(line);
        if line.trim().is_empty() {
            continue;
        }
        match parse_candump_line(line, i + 1) {
            Ok(f) => {
                frames += 1;
                if let Some(text) = decoder.decode(&f) {
                    writeln!(out, "{text}")?;
                }
            }
            Err(e) => {
                bad += 1;
                writeln!(out, "# skipped {e}")?;
            }
        }
    }
    Ok((frames, bad))
}

/// Print live traffic of `iface` until `max_frames` frames (or forever with `None`);
/// fails with [`MonitorError::Silent`] when the bus stays quiet for `silence_limit`
/// (`None`: wait forever).
pub fn monitor(
    iface: &str,
    max_frames: Option<usize>,
    silence_limit: Option<std::time::Duration>,
    mut out: impl Write,
) -> Result<(), MonitorError> {
    use embedded_can::Frame as _;
    use socketcan::{CanSocket, Socket};
    let sock = CanSocket::open(iface).map_err(|e| MonitorError::Open(iface.to_string(), e))?;
    if let Some(limit) = silence_limit {
        sock.set_read_timeout(limit).map_err(MonitorError::Read)?;
    }
    let start = std::time::Instant::now();
    let mut decoder = Decoder::default();
    let mut n = 0;
    while max_frames.is_none_or(|m| n < m) {
        let frame = match sock.read_frame() {
            Ok(f) => f,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Err(MonitorError::Silent {
                    iface: iface.to_string(),
                    seconds: silence_limit.map_or(0.0, |d| d.as_secs_f64()),
                    frames: n,
                });
            }
            Err(e) => return Err(MonitorError::Read(e)),
        };
        n += 1;
        let f = LoggedFrame {
            t_s: start.elapsed().as_secs_f64(),
            id: frame.id(),
            remote: frame.is_remote_frame(),
            data: frame.data().to_vec(),
        };
        if let Some(text) = decoder.decode(&f) {
            writeln!(out, "{text}").map_err(MonitorError::Write)?;
        }
    }
    Ok(())
}

/// Errors of [`monitor`].
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    /// The interface could not be opened.
    #[error(
        "cannot open CAN interface {0}: {1} (this host's kernel may lack SocketCAN; see qemu-tests/README.md)"
    )]
    Open(String, std::io::Error),
    /// Reading failed.
    #[error("reading from the bus failed: {0}")]
    Read(std::io::Error),
    /// No frame arrived within the silence limit.
    #[error(
        "no frame on {iface} for {seconds} s (after {frames} frames): are the nodes powered and the bus terminated?"
    )]
    Silent {
        /// The interface.
        iface: String,
        /// The silence limit.
        seconds: f64,
        /// Frames seen before the silence.
        frames: usize,
    },
    /// Writing the output failed.
    #[error("writing the output failed: {0}")]
    Write(std::io::Error),
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::transport::{Mode, Segmenter};
    use protocol::{MessageClass, NodeId};

    #[test]
    fn candump_lines_parse_and_bad_ones_are_named() {
        let f = parse_candump_line("(1700000000.250000) vcan0 191#0201", 1).unwrap();
        assert_eq!(f.t_s, 1_700_000_000.25);
        assert_eq!(f.id, Id::Standard(StandardId::new(0x191).unwrap()));
        assert_eq!(f.data, vec![2, 1]);
        let r = parse_candump_line("(1.0) can0 00000123#R", 2).unwrap();
        assert!(r.remote && matches!(r.id, Id::Extended(_)));
        assert_eq!(
            parse_candump_line("(1.0) can0 123#", 3).unwrap().data,
            Vec::<u8>::new()
        );
        for (bad, why) in [
            ("1.0 can0 123#00", "timestamp"),
            ("(1.0) can0 12#00", "3 (standard)"),
            ("(1.0) can0 123#0", "two hex digits"),
            ("(1.0) can0 123##100", "CAN FD"),
            ("(1.0) can0 800#00", "above 0x7FF"),
            ("(1.0) can0 123#R9", "DLC"),
            ("(1.0) can0 123#DEéF", "not hexadecimal"),
            ("(1.0) can0 123#éé", "not hexadecimal"),
        ] {
            let e = parse_candump_line(bad, 7).unwrap_err();
            assert_eq!(e.line, 7);
            assert!(e.what.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn a_log_of_real_frames_decodes_to_messages() {
        // Build the log from frames the transport really produces.
        let node = NodeId::new(0x11).unwrap();
        let mut log = String::new();
        let mut add = |class: MessageClass, m: Message<'_>, t: f64| {
            let mut buf = [0u8; 64];
            let bytes = m.encode(&mut buf).unwrap().to_vec();
            let mut seg = Segmenter::new(&bytes, Mode::Stream).unwrap();
            let id = class.id(node).as_raw();
            while let Some(f) = seg.poll_frame(0).unwrap() {
                log.push_str(&format!(
                    "({t:.6}) vcan0 {id:03X}#{}\n",
                    hex(f.as_slice()).replace(' ', "")
                ));
            }
        };
        add(
            MessageClass::Heartbeat,
            Message::Heartbeat(protocol::Heartbeat {
                state: protocol::messages::NodeState::Operational,
                drive: protocol::messages::DriveState::Fault,
                uptime_s: 12,
                faults: protocol::messages::Faults::HEARTBEAT_LOSS,
                trust: protocol::messages::UploadTrust::Development,
            }),
            1.0,
        );
        add(
            MessageClass::Telemetry,
            Message::Telemetry(protocol::Telemetry::Axis {
                axis: 2,
                position_urad: 1_500_000,
                velocity_urad_s: -250_000,
                current_ma: 1200,
            }),
            1.1,
        );
        log.push_str("garbage line\n(1.2) vcan0 611#DEADBEEF\n");
        let mut bytes = log.into_bytes();
        // A line that is not UTF-8 is skipped, and the lines after it are decoded.
        bytes.extend_from_slice(b"(1.3) vcan0 \xff\xfe#00\r\n(1.4) vcan0 612#BEEF\r\n");
        let mut out = Vec::new();
        let (frames, bad) = decode_log(bytes.as_slice(), &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(bad, 2, "{text}");
        assert!(text.contains("# skipped line 7: not UTF-8 text"), "{text}");
        assert!(text.contains("raw [2] BE EF"), "{text}");
        assert!(frames >= 4, "{frames}");
        assert!(
            text.contains(
                "Heartbeat: Operational, drives Fault, up 12 s, faults heartbeat-loss, \
                 uploads signed with the DEVELOPMENT KEY (anyone can sign)"
            ),
            "{text}"
        );
        assert!(
            text.contains("axis 2: 1.500000 rad, -0.250000 rad/s, 1.200 A"),
            "{text}"
        );
        assert!(text.contains("raw [4] DE AD BE EF"), "{text}");
        // One heartbeat frame and three telemetry frames precede the garbage line.
        assert!(text.contains("# skipped line 5"), "{text}");
    }
}
