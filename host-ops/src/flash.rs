//! `host-planner flash [--iface IFACE] --node N [--key FILE] IMAGE`: firmware update
//! over CAN (issue #9).
//!
//! The image is a firmware payload starting with a `bootloader::ImageInfo` (magic
//! `VFW1`, version, body length); `--wrap X.Y.Z` puts that info in front of a raw
//! binary. The host reads the board's last accepted firmware counter
//! (`ParamId::UploadCounter(Firmware)`), seals `image || trailer` for that board
//! with counter + 1 ([`protocol::auth`], target `Firmware`), uploads it (the board
//! streams it into its inactive slot and verifies length, CRC-32 and signature at
//! commit), sends `Activate`, and waits for the board's `Boot` message with the new
//! version (an `Activate` whose ack never came still counts when that `Boot` comes:
//! the ack was lost or late and the board reset). It then watches the bus for the health window: a board whose new image
//! does not confirm itself in time resets into the previous one, and the second
//! `Boot` (old version) is reported as [`FlashError::RolledBack`].
//!
//! Without `--iface` the board is simulated in process ([`SimFlashNode`]): a
//! node-shell node with a `bootloader::FirmwareReceiver` over a file-backed flash
//! (reopened from its file at every reset, like a QEMU restart), provisioned with a
//! factory image 0.1.0.

use std::path::Path;

use bootloader::{IMAGE_INFO_LEN, ImageInfo};
use host_link::{Clock, HostLink, LinkError, SimClock, SystemClock, Upload};
use protocol::auth::{SealError, SigningKey};
use protocol::bulk::BulkError;
use protocol::messages::{BulkResponse, BulkStage, BulkTarget, NackReason, ParamId};
use protocol::{BulkRequest, Message, MessageClass, NodeId};
use system_sim::SimFlashNode;
use virtual_can::VirtualCan;

use crate::upload::read_u32_param;

/// Chunk size of firmware uploads, bytes.
pub const CHUNK_LEN: usize = 1024;
/// Default wait for the `Boot` message after `Activate`, microseconds (a board on an
/// emulator nested in a VM needs longer: [`FlashJob::boot_timeout_us`]).
pub const BOOT_TIMEOUT_US: u64 = 5_000_000;
/// Default health window after the new image booted, microseconds: longer than the
/// boards' trial deadline ([`SIM_TRIAL_DEADLINE_US`] for the simulated one).
pub const HEALTH_WINDOW_US: u64 = 3_000_000;
pub use system_sim::flash_board::{
    SIM_CONFIRM_AFTER_US, SIM_FACTORY_VERSION, SIM_TRIAL_DEADLINE_US, SIM_UNHEALTHY_MARKER,
};

/// Errors of a firmware update.
#[derive(Debug, thiserror::Error)]
pub enum FlashError {
    /// The image file could not be read.
    #[error("cannot read image {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The image does not start with a valid image info.
    #[error("{path}: {reason}")]
    Image {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The interface could not be opened.
    #[error("cannot open CAN interface {iface}: {source}")]
    Open {
        /// Interface name.
        iface: String,
        /// Why.
        source: std::io::Error,
    },
    /// The board did not report its firmware upload counter.
    #[error("board {node:#04x} did not report its firmware upload counter")]
    NoCounter {
        /// Board node id.
        node: u8,
    },
    /// The counter is at its maximum.
    #[error("board {node:#04x}: firmware upload counter exhausted")]
    CounterExhausted {
        /// Board node id.
        node: u8,
    },
    /// The image could not be sealed.
    #[error("board {node:#04x}: cannot seal the image: {source}")]
    Seal {
        /// Board node id.
        node: u8,
        /// Why.
        source: SealError,
    },
    /// The board refused the image; its firmware is unchanged.
    #[error("board {node:#04x} refused the image: {reason:?}")]
    Rejected {
        /// Board node id.
        node: u8,
        /// The board's reason.
        reason: NackReason,
    },
    /// The transfer failed.
    #[error("board {node:#04x}: {source}")]
    Link {
        /// Board node id.
        node: u8,
        /// Why.
        source: LinkError,
    },
    /// `Activate` was not acknowledged.
    #[error("board {node:#04x} did not acknowledge Activate ({reason:?})")]
    Activate {
        /// Board node id.
        node: u8,
        /// The nack reason, `None` without an answer.
        reason: Option<NackReason>,
    },
    /// No `Boot` message after `Activate`.
    #[error("board {node:#04x} did not announce a boot after Activate")]
    NoBoot {
        /// Board node id.
        node: u8,
    },
    /// The board booted another version than the image's.
    #[error("board {node:#04x} booted version {reported:?}, the image is {expected:?}")]
    WrongVersion {
        /// Board node id.
        node: u8,
        /// Version of the image.
        expected: [u8; 3],
        /// Version the board announced.
        reported: [u8; 3],
    },
    /// The new image booted but did not stay: the board went back to `now`.
    #[error(
        "board {node:#04x} booted {booted:?} but rolled back to {now:?} (the image did not report healthy in time)"
    )]
    RolledBack {
        /// Board node id.
        node: u8,
        /// The new image's version.
        booted: [u8; 3],
        /// The version running now.
        now: [u8; 3],
    },
    /// The simulated board failed.
    #[error("simulated board: {0}")]
    Sim(#[from] system_sim::FlashBoardError),
}

/// What a successful update did.
#[derive(Clone, Debug, PartialEq)]
pub struct FlashReport {
    /// Board node id.
    pub node: u8,
    /// Version running now.
    pub version: [u8; 3],
    /// Bytes uploaded (image and trailer).
    pub bytes: usize,
    /// Upload counter the image was sealed with.
    pub counter: u32,
    /// Retransmitted requests.
    pub retries: u32,
    /// Seconds from the counter read to the end of the health window.
    pub seconds: f64,
}

/// Check that `image` starts with a valid image info; returns its version.
pub fn image_version(image: &[u8]) -> Result<[u8; 3], String> {
    let info = image
        .first_chunk::<IMAGE_INFO_LEN>()
        .and_then(ImageInfo::decode)
        .ok_or("not a firmware image (no VFW1 image info; use --wrap X.Y.Z for a raw binary)")?;
    let body = image.len() - IMAGE_INFO_LEN;
    if info.body_len as usize != body {
        return Err(format!(
            "image info announces {} body bytes, the file has {body}",
            info.body_len
        ));
    }
    Ok(info.version)
}

/// Read an image file; with `wrap`, the file is a raw binary and gets an image info
/// for that version.
pub fn read_image(path: &Path, wrap: Option<[u8; 3]>) -> Result<Vec<u8>, FlashError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| FlashError::Read {
        path: shown.clone(),
        source,
    })?;
    let image = match wrap {
        Some(version) => ImageInfo::build(version, &bytes),
        None => bytes,
    };
    image_version(&image).map_err(|reason| FlashError::Image {
        path: shown,
        reason,
    })?;
    Ok(image)
}

/// Parse `X.Y.Z` (each 0..=255).
pub fn parse_version(text: &str) -> Option<[u8; 3]> {
    let mut parts = text.split('.').map(|p| p.parse::<u8>().ok());
    let v = [parts.next()??, parts.next()??, parts.next()??];
    parts.next().is_none().then_some(v)
}

/// One firmware update: what goes where.
#[derive(Clone, Copy, Debug)]
pub struct FlashJob<'a> {
    /// The board.
    pub node: NodeId,
    /// The image (starting with its image info).
    pub image: &'a [u8],
    /// The signing key.
    pub key: &'a SigningKey,
    /// How long to watch for a rollback after the new image booted, microseconds.
    pub health_window_us: u64,
    /// How long to wait for the `Boot` message after `Activate`, microseconds.
    pub boot_timeout_us: u64,
}

/// An image sealed for one board, ready to upload.
#[derive(Clone, Copy, Debug)]
pub struct SealedImage<'a> {
    /// The board.
    pub node: NodeId,
    /// `image || trailer`.
    pub content: &'a [u8],
    /// The version the board must boot.
    pub version: [u8; 3],
    /// The counter it was sealed with.
    pub counter: u32,
    /// Health window, microseconds.
    pub health_window_us: u64,
    /// Wait for the `Boot` message after `Activate`, microseconds.
    pub boot_timeout_us: u64,
}

/// Update a board over `host` (see the module docs): read its counter, seal, then
/// [`flash_sealed_to`].
pub fn flash_to<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    job: FlashJob<'_>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    let FlashJob {
        node,
        image,
        key,
        health_window_us,
        boot_timeout_us,
    } = job;
    let raw = node.raw();
    let version = image_version(image).map_err(|reason| FlashError::Image {
        path: "image".into(),
        reason,
    })?;
    let t0 = clock.now_us();
    let last = read_u32_param(
        host,
        node,
        ParamId::UploadCounter(BulkTarget::Firmware),
        clock,
        idle,
    )
    .map_err(|_| FlashError::NoCounter { node: raw })?;
    let counter = last
        .checked_add(1)
        .ok_or(FlashError::CounterExhausted { node: raw })?;
    let sealed = protocol::auth::seal(key, BulkTarget::Firmware, node, counter, image)
        .map_err(|source| FlashError::Seal { node: raw, source })?;
    let sealed = SealedImage {
        node,
        content: &sealed,
        version,
        counter,
        health_window_us,
        boot_timeout_us,
    };
    let mut report = flash_sealed_to(host, sealed, clock, idle, progress)?;
    report.seconds = (clock.now_us() - t0) as f64 * 1e-6;
    Ok(report)
}

/// Upload a sealed image, activate it, wait for the board's `Boot` with its
/// version and watch the health window.
pub fn flash_sealed_to<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    sealed: SealedImage<'_>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    let SealedImage {
        node,
        content: sealed,
        version,
        counter,
        health_window_us,
        boot_timeout_us,
    } = sealed;
    let raw = node.raw();
    let link = |source| FlashError::Link { node: raw, source };
    let t0 = clock.now_us();
    let upload = Upload {
        node,
        target: BulkTarget::Firmware,
        content: sealed,
        chunk_len: CHUNK_LEN,
    };
    let mut progress = progress;
    let total = sealed.len();
    let report = match host.upload(upload, clock, idle, |done| progress(done, total)) {
        Ok(r) => r,
        Err(LinkError::Upload {
            error: BulkError::Rejected(reason),
            ..
        }) => return Err(FlashError::Rejected { node: raw, reason }),
        Err(e) => {
            let _ = host.send(node, &Message::BulkRequest(BulkRequest::Abort));
            return Err(link(e));
        }
    };
    // Boot messages from before the activation are not the answer.
    while host
        .take_matching(|m| m.node == node && m.class == MessageClass::Boot)
        .is_some()
    {}
    let mut activated = None;
    for _ in 0..3 {
        host.send(node, &Message::BulkRequest(BulkRequest::Activate))
            .map_err(link)?;
        let answer = host.wait_for(clock, 500_000, idle, |m| {
            m.node == node && matches!(m.message(), Ok(Message::BulkResponse(_)))
        });
        match answer.as_ref().map(|r| r.message()) {
            Some(Ok(Message::BulkResponse(BulkResponse::Ack {
                stage: BulkStage::Activating,
                ..
            }))) => {
                activated = Some(Ok(()));
                break;
            }
            Some(Ok(Message::BulkResponse(BulkResponse::Nack { reason, .. }))) => {
                activated = Some(Err(reason));
                break;
            }
            _ => {}
        }
    }
    if let Some(Err(reason)) = activated {
        return Err(FlashError::Activate {
            node: raw,
            reason: Some(reason),
        });
    }
    let is_boot = |m: &host_link::Received| m.node == node && m.class == MessageClass::Boot;
    let boot_version = |m: Option<host_link::Received>| match m.as_ref().map(|r| r.message()) {
        Some(Ok(Message::Boot(b))) => Some(b.version),
        _ => None,
    };
    // Without an ack the board may still have activated (the ack lost, or late from
    // a stalled emulator, and the board reset): its `Boot` decides.
    let booted = boot_version(host.wait_for(clock, boot_timeout_us, idle, is_boot));
    let booted = match (booted, activated) {
        (Some(v), _) => v,
        (None, Some(_)) => return Err(FlashError::NoBoot { node: raw }),
        (None, None) => {
            return Err(FlashError::Activate {
                node: raw,
                reason: None,
            });
        }
    };
    if booted != version {
        return Err(FlashError::WrongVersion {
            node: raw,
            expected: version,
            reported: booted,
        });
    }
    if let Some(now) = boot_version(host.wait_for(clock, health_window_us, idle, is_boot)) {
        return Err(FlashError::RolledBack {
            node: raw,
            booted,
            now,
        });
    }
    Ok(FlashReport {
        node: raw,
        version,
        bytes: sealed.len(),
        counter,
        retries: report.bulk.retries,
        seconds: (clock.now_us() - t0) as f64 * 1e-6,
    })
}

/// Update a board over a SocketCAN interface.
pub fn flash_socketcan(
    iface: &str,
    job: FlashJob<'_>,
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    let sock = host_link::socket::open(iface).map_err(|source| FlashError::Open {
        iface: iface.to_string(),
        source,
    })?;
    let mut host = HostLink::new(sock);
    let mut clock = SystemClock::default();
    let mut idle = host_link::socket::nap;
    flash_to(&mut host, job, &mut clock, &mut idle, progress)
}

/// A host and one simulated bootloader board on an in-process bus, in simulated
/// time; several updates can run one after the other on the same board.
pub struct SimBench {
    /// The host side.
    pub host: HostLink<VirtualCan>,
    /// The board.
    pub board: SimFlashNode,
    /// Simulated time.
    pub clock: SimClock,
    /// Health window of [`flash`](Self::flash), microseconds.
    pub health_window_us: u64,
}

impl SimBench {
    /// A board `node` whose flash file lives in `dir` (provisioned with the factory
    /// image [`SIM_FACTORY_VERSION`] when the file is new), with slots for images
    /// of up to `image_capacity` bytes; it trusts the development key.
    pub fn new(node: NodeId, dir: &Path, image_capacity: usize) -> Result<Self, FlashError> {
        let bus = virtual_can::VirtualBus::default();
        let host = HostLink::new(bus.attach());
        let path = dir.join(format!("node-{:02x}.flash", node.raw()));
        let fresh = !path.exists();
        let mut board = SimFlashNode::new(
            node,
            bus.attach(),
            &path,
            image_capacity + protocol::auth::TRAILER_LEN,
            protocol::auth::DEV_PUBLIC_KEY,
        );
        if fresh {
            board.provision(SIM_FACTORY_VERSION, &SigningKey::dev())?;
        }
        Ok(SimBench {
            host,
            board,
            clock: SimClock {
                now_us: 0,
                step_us: 20,
            },
            health_window_us: HEALTH_WINDOW_US,
        })
    }

    /// Update the board with `image` sealed with `key`.
    pub fn flash(
        &mut self,
        image: &[u8],
        key: &SigningKey,
        progress: impl FnMut(usize, usize),
    ) -> Result<FlashReport, FlashError> {
        let SimBench {
            host,
            board,
            clock,
            health_window_us,
        } = self;
        let job = FlashJob {
            node: board.node_id(),
            image,
            key,
            health_window_us: *health_window_us,
            boot_timeout_us: BOOT_TIMEOUT_US,
        };
        let mut idle = |now: u64| board.poll(now);
        let result = flash_to(host, job, clock, &mut idle, progress);
        match board.error.take() {
            Some(e) => Err(FlashError::Sim(e)),
            None => result,
        }
    }

    /// Upload an already sealed image (e.g. one damaged after sealing).
    pub fn flash_sealed(&mut self, sealed: SealedImage<'_>) -> Result<FlashReport, FlashError> {
        let SimBench {
            host, board, clock, ..
        } = self;
        let mut idle = |now: u64| board.poll(now);
        let result = flash_sealed_to(host, sealed, clock, &mut idle, |_, _| {});
        match board.error.take() {
            Some(e) => Err(FlashError::Sim(e)),
            None => result,
        }
    }

    /// Let simulated time pass with the board running, microseconds.
    pub fn run_for(&mut self, duration_us: u64) {
        let end = self.clock.now_us + duration_us;
        while self.clock.now_us < end {
            let now = self.clock.now_us();
            self.board.poll(now);
            self.host.pump(now);
        }
    }
}

/// Update a simulated board (see [`SimBench`]) whose flash file lives in `dir`.
pub fn flash_in_process(
    node: NodeId,
    image: &[u8],
    key: &SigningKey,
    dir: &Path,
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    SimBench::new(node, dir, image.len().max(4096))?.flash(image, key, progress)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bootloader::BootMode;
    use bootloader::sim::SIM_ERASE_SIZE;
    use std::path::PathBuf;
    use system_sim::SimBoot;

    const N: u8 = 0x11;

    fn node() -> NodeId {
        NodeId::new(N).unwrap()
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("flash-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn image(version: [u8; 3], healthy: bool) -> Vec<u8> {
        let mut body = if healthy {
            b"sim:healthy ".to_vec()
        } else {
            SIM_UNHEALTHY_MARKER.to_vec()
        };
        body.extend((0..6000u32).map(|i| (i * 13) as u8));
        ImageInfo::build(version, &body)
    }

    fn bench(dir: &Path) -> SimBench {
        let mut b = SimBench::new(node(), dir, 8192).unwrap();
        b.run_for(10_000);
        b
    }

    const FACTORY: SimBoot = SimBoot {
        version: SIM_FACTORY_VERSION,
        mode: Some(BootMode::Confirmed),
    };

    #[test]
    fn a_new_image_is_flashed_booted_confirmed_and_survives_a_restart() {
        let dir = temp_dir("new");
        let mut b = bench(&dir);
        assert_eq!(b.board.boots, [FACTORY]);
        let v = [1, 2, 0];
        let r = b
            .flash(&image(v, true), &SigningKey::dev(), |_, _| {})
            .unwrap();
        assert_eq!((r.node, r.version, r.counter), (N, v, 2));
        assert_eq!(r.bytes, image(v, true).len() + protocol::auth::TRAILER_LEN);
        assert_eq!(
            b.board.boots[1],
            SimBoot {
                version: v,
                mode: Some(BootMode::Trial { attempt: 1 })
            }
        );
        assert_eq!(b.board.boots.len(), 2, "no rollback in the health window");
        let state = b.board.boot_state().unwrap();
        assert_eq!((state.pending, state.firmware_counter), (None, 2));
        assert_eq!(state.confirmed, Some(bootloader::Slot::B));
        // A restart (new process, same flash file) boots the new image as confirmed,
        // and the next update is sealed with counter 3.
        drop(b);
        let mut b = bench(&dir);
        assert_eq!(
            b.board.boots,
            [SimBoot {
                version: v,
                mode: Some(BootMode::Confirmed)
            }]
        );
        let r = b
            .flash(&image([1, 3, 0], true), &SigningKey::dev(), |_, _| {})
            .unwrap();
        assert_eq!((r.version, r.counter), ([1, 3, 0], 3));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Refusals leave the flash file byte for byte and the board running its image.
    fn assert_refused(
        b: &mut SimBench,
        result: Result<FlashReport, FlashError>,
        reason: NackReason,
    ) {
        let e = result.unwrap_err();
        assert!(
            matches!(e, FlashError::Rejected { node: N, reason: r } if r == reason),
            "{e}"
        );
        assert_eq!(b.board.boots, [FACTORY], "the board did not reset");
        let state = b.board.boot_state().unwrap();
        assert_eq!(
            (state.confirmed, state.pending, state.firmware_counter),
            (Some(bootloader::Slot::A), None, 1)
        );
    }

    fn sealed_ok(image: &[u8]) -> Vec<u8> {
        protocol::auth::seal(&SigningKey::dev(), BulkTarget::Firmware, node(), 2, image).unwrap()
    }

    /// Send one bulk request over the bus and return the board's answer.
    fn raw_request(b: &mut SimBench, request: &BulkRequest<'_>) -> BulkResponse {
        let mut buf = vec![0u8; 4096];
        let bytes = Message::BulkRequest(*request)
            .encode(&mut buf)
            .unwrap()
            .to_vec();
        let SimBench {
            host, board, clock, ..
        } = b;
        let mut idle = |now: u64| board.poll(now);
        host.transfer(node(), MessageClass::BulkToNode, &bytes, clock, &mut idle)
            .unwrap();
        let answer = host
            .wait_for(clock, 500_000, &mut idle, |m| {
                m.node == node() && m.class == MessageClass::BulkFromNode
            })
            .unwrap();
        match answer.message() {
            Ok(Message::BulkResponse(r)) => r,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn corrupted_and_wrongly_signed_images_are_refused_and_change_nothing() {
        let dir = temp_dir("refused");
        let mut b = bench(&dir);
        let path = dir.join(format!("node-{N:02x}.flash"));
        let before = std::fs::read(&path).unwrap();
        let state_sectors = 2 * SIM_ERASE_SIZE;
        let slot_len = (before.len() - state_sectors) / 2;
        let v = [2, 0, 0];
        // Signed with a key the board does not trust.
        let other = SigningKey::from_seed([0x77; 32]).unwrap();
        let r = b.flash(&image(v, true), &other, |_, _| {});
        assert_refused(&mut b, r, NackReason::BadSignature);
        // Correctly sealed, then damaged (one bit) before the upload.
        let good = image(v, true);
        let mut sealed =
            protocol::auth::seal(&SigningKey::dev(), BulkTarget::Firmware, node(), 2, &good)
                .unwrap();
        sealed[1000] ^= 0x08;
        let job = |content| SealedImage {
            node: node(),
            content,
            version: v,
            counter: 2,
            health_window_us: HEALTH_WINDOW_US,
            boot_timeout_us: BOOT_TIMEOUT_US,
        };
        let r = b.flash_sealed(job(&sealed));
        assert_refused(&mut b, r, NackReason::BadSignature);
        // Truncated: the trailer is gone.
        let r = b.flash_sealed(job(&sealed[..good.len()]));
        assert_refused(&mut b, r, NackReason::Unsigned);
        // An old counter (the factory image's).
        let replay =
            protocol::auth::seal(&SigningKey::dev(), BulkTarget::Firmware, node(), 1, &good)
                .unwrap();
        let r = b.flash_sealed(job(&replay));
        assert_refused(&mut b, r, NackReason::Replayed);
        // A CRC announced in Begin that the stored bytes do not have (sent request
        // by request over the bus: the host's BulkSender always announces the right one).
        let begin = BulkRequest::Begin {
            target: BulkTarget::Firmware,
            total_len: replay.len() as u32,
            crc32: protocol::crc::crc32(&sealed_ok(&good)) ^ 1,
        };
        assert!(matches!(
            raw_request(&mut b, &begin),
            BulkResponse::Ack { .. }
        ));
        let content = sealed_ok(&good);
        for (i, part) in content.chunks(CHUNK_LEN).enumerate() {
            let chunk = BulkRequest::Chunk {
                offset: (i * CHUNK_LEN) as u32,
                data: part,
            };
            assert!(matches!(
                raw_request(&mut b, &chunk),
                BulkResponse::Ack { .. }
            ));
        }
        assert_eq!(
            raw_request(&mut b, &BulkRequest::Commit),
            BulkResponse::Nack {
                reason: NackReason::CrcMismatch,
                next_offset: 0
            }
        );
        assert_eq!(b.board.boots, [FACTORY]);
        // The confirmed slot and the boot state are untouched in the file itself.
        let after = std::fs::read(&path).unwrap();
        let confirmed = state_sectors..state_sectors + slot_len;
        assert_eq!(after[..state_sectors], before[..state_sectors]);
        assert_eq!(after[confirmed.clone()], before[confirmed]);
        // A damaged image file is refused by the host before anything is sent.
        let mut bad_info = good.clone();
        bad_info.pop();
        let e = b
            .flash(&bad_info, &SigningKey::dev(), |_, _| {})
            .unwrap_err();
        assert!(matches!(e, FlashError::Image { .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_image_that_never_reports_healthy_is_rolled_back_after_the_deadline() {
        let dir = temp_dir("rollback");
        let mut b = bench(&dir);
        let v = [3, 0, 0];
        let e = b
            .flash(&image(v, false), &SigningKey::dev(), |_, _| {})
            .unwrap_err();
        assert!(
            matches!(e, FlashError::RolledBack { node: N, booted, now } if booted == v && now == SIM_FACTORY_VERSION),
            "{e}"
        );
        assert_eq!(
            b.board.boots,
            [
                FACTORY,
                SimBoot {
                    version: v,
                    mode: Some(BootMode::Trial { attempt: 1 })
                },
                SimBoot {
                    version: SIM_FACTORY_VERSION,
                    mode: Some(BootMode::RolledBack {
                        from: bootloader::Slot::B
                    })
                },
            ]
        );
        let state = b.board.boot_state().unwrap();
        assert_eq!(
            (state.confirmed, state.pending, state.rolled_back),
            (Some(bootloader::Slot::A), None, true)
        );
        // The board stays on the factory image, and a healthy image still goes in.
        b.run_for(2 * SIM_TRIAL_DEADLINE_US);
        assert_eq!(b.board.boots.len(), 3);
        let r = b
            .flash(&image([3, 0, 1], true), &SigningKey::dev(), |_, _| {})
            .unwrap();
        assert_eq!((r.version, r.counter), ([3, 0, 1], 3));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_nmt_reset_also_boots_the_pending_image() {
        let dir = temp_dir("nmt");
        let mut b = bench(&dir);
        let v = [5, 0, 0];
        let content = sealed_ok(&image(v, true));
        let SimBench {
            host, board, clock, ..
        } = &mut b;
        let mut idle = |now: u64| board.poll(now);
        let upload = Upload {
            node: node(),
            target: BulkTarget::Firmware,
            content: &content,
            chunk_len: CHUNK_LEN,
        };
        host.upload(upload, clock, &mut idle, |_| {}).unwrap();
        // The factory image's Boot is still in the inbox.
        while host
            .take_matching(|m| m.class == MessageClass::Boot)
            .is_some()
        {}
        host.send(node(), &Message::Nmt(protocol::messages::NmtCommand::Reset))
            .unwrap();
        let boot = host.wait_for(clock, BOOT_TIMEOUT_US, &mut idle, |m| {
            m.node == node() && m.class == MessageClass::Boot
        });
        let boot = boot.map(|r| r.message().map(|m| format!("{m:?}")));
        assert!(
            matches!(&boot, Some(Ok(m)) if m.contains("version: [5, 0, 0]")),
            "{boot:?}"
        );
        assert_eq!(
            b.board.boots.last(),
            Some(&SimBoot {
                version: v,
                mode: Some(BootMode::Trial { attempt: 1 })
            })
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn versions_parse_and_raw_binaries_are_wrapped() {
        assert_eq!(parse_version("1.2.3"), Some([1, 2, 3]));
        for bad in ["1.2", "1.2.3.4", "1.256.0", "a.b.c", ""] {
            assert_eq!(parse_version(bad), None, "{bad}");
        }
        let dir = temp_dir("wrap");
        let raw = dir.join("raw.bin");
        std::fs::write(&raw, b"just code").unwrap();
        assert!(matches!(
            read_image(&raw, None),
            Err(FlashError::Image { .. })
        ));
        let wrapped = read_image(&raw, Some([4, 5, 6])).unwrap();
        assert_eq!(image_version(&wrapped), Ok([4, 5, 6]));
        assert_eq!(&wrapped[IMAGE_INFO_LEN..], b"just code");
        let e = read_image(&dir.join("missing.bin"), None).unwrap_err();
        assert!(e.to_string().contains("missing.bin"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
