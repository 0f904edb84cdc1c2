//! `host-planner flash [--iface IFACE] --node N [--key FILE] IMAGE`: firmware update
//! over CAN.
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
//! Without `--iface` the board is simulated in process ([`system_sim::SimFlashNode`], through [`SimBench`]): a
//! node-shell node with a `bootloader::FirmwareReceiver` over a file-backed flash
//! (reopened from its file at every reset, like a QEMU restart), provisioned with a
//! factory image 0.1.0.

use std::path::Path;

use bootloader::{IMAGE_INFO_LEN, ImageInfo};
use host_link::{Clock, HostLink, LinkError, Upload};
use protocol::auth::SealError;
use protocol::messages::{BulkResponse, BulkStage, BulkTarget, NackReason, ParamId};
use protocol::{BulkRequest, Message, MessageClass, NodeId};

use crate::sealer::{SealFailure, Sealer};
use crate::upload::read_u32_param;

/// Chunk size of firmware uploads, bytes.
pub const CHUNK_LEN: usize = 1024;
/// Default wait for the `Boot` message after `Activate`, microseconds (a board on an
/// emulator nested in a VM needs longer: [`FlashJob::boot_timeout_us`]).
pub const BOOT_TIMEOUT_US: u64 = 5_000_000;
/// Default health window after the new image booted, microseconds: longer than the
/// boards' trial deadline ([`SIM_TRIAL_DEADLINE_US`] for the simulated one).
pub const HEALTH_WINDOW_US: u64 = 3_000_000;
mod sim;

pub use sim::{SimBench, flash_in_process};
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
        reason: ImageError,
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
    /// The host will not seal with the firmware counter the board reports, or could
    /// not record the one it sealed with ([`crate::sealer`]).
    #[error("board {node:#04x}: firmware {source}")]
    Counter {
        /// Board node id.
        node: u8,
        /// Why.
        source: crate::sealer::CounterError,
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
    #[error("board {node:#04x} refused the image: {}", refusal_text(*reason))]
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

/// Why bytes are not a firmware image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// No image info at the start.
    #[error("not a firmware image (no VFW1 image info; use --wrap X.Y.Z for a raw binary)")]
    NoImageInfo,
    /// The image info's body length is not the body's.
    #[error("image info announces {announced} body bytes, the file has {actual}")]
    BodyLength {
        /// What the image info says.
        announced: u32,
        /// What follows it.
        actual: usize,
    },
}

/// Check that `image` starts with a valid image info; returns its version.
pub fn image_version(image: &[u8]) -> Result<[u8; 3], ImageError> {
    let info = image
        .first_chunk::<IMAGE_INFO_LEN>()
        .and_then(ImageInfo::decode)
        .ok_or(ImageError::NoImageInfo)?;
    let body = image.len() - IMAGE_INFO_LEN;
    if info.body_len as usize != body {
        return Err(ImageError::BodyLength {
            announced: info.body_len,
            actual: body,
        });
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

/// A firmware refusal in words, with what to do where that is not obvious.
fn refusal_text(reason: NackReason) -> String {
    match reason {
        NackReason::Busy => "Busy: another upload is open (another host?), or a verified image \
             waits for Activate; activate that image, or wait for the other upload"
            .into(),
        NackReason::NoKey => "NoKey: the board has no upload key provisioned".into(),
        other => format!("{other:?}"),
    }
}

/// One firmware update: what goes where.
#[derive(Clone, Copy, Debug)]
pub struct FlashJob<'a> {
    /// The board.
    pub node: NodeId,
    /// The image (starting with its image info).
    pub image: &'a [u8],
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

/// Update a board over `host` (see the module docs): read its counter, seal with
/// `sealer`, then [`flash_sealed_to`].
pub fn flash_to<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    job: FlashJob<'_>,
    sealer: &mut Sealer,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    let FlashJob {
        node,
        image,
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
    let (counter, sealed) = sealer
        .seal(BulkTarget::Firmware, node, last, image)
        .map_err(|e| match e {
            SealFailure::Counter(source) => FlashError::Counter { node: raw, source },
            SealFailure::Sign(source) => FlashError::Seal { node: raw, source },
        })?;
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
    let t0 = clock.now_us();
    let report = upload_image(host, &sealed, clock, idle, progress)?;
    let node = sealed.node;
    // Boot messages from before the activation are not the answer.
    while host
        .take_matching(|m| m.node == node && m.class == MessageClass::Boot)
        .is_some()
    {}
    let activated = activate(host, node, clock, idle)?;
    if let Some(Err(reason)) = activated {
        return Err(FlashError::Activate {
            node: node.raw(),
            reason: Some(reason),
        });
    }
    await_healthy_boot(host, &sealed, activated.is_some(), clock, idle)?;
    Ok(FlashReport {
        node: node.raw(),
        version: sealed.version,
        bytes: sealed.content.len(),
        counter: sealed.counter,
        retries: report.bulk.retries,
        seconds: (clock.now_us() - t0) as f64 * 1e-6,
    })
}

/// The sealed image into the board's inactive slot (verified there at commit); a
/// failed transfer is aborted on the board.
fn upload_image<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    sealed: &SealedImage<'_>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    mut progress: impl FnMut(usize, usize),
) -> Result<host_link::UploadReport, FlashError> {
    let node = sealed.node;
    let upload = Upload {
        node,
        target: BulkTarget::Firmware,
        content: sealed.content,
        chunk_len: CHUNK_LEN,
    };
    let total = sealed.content.len();
    match host.upload(upload, clock, idle, |done| progress(done, total)) {
        Ok(r) => Ok(r),
        Err(e) => {
            crate::upload::leave_clean(host, node, &e);
            Err(match e.refusal() {
                Some(reason) => FlashError::Rejected {
                    node: node.raw(),
                    reason,
                },
                None => FlashError::Link {
                    node: node.raw(),
                    source: e,
                },
            })
        }
    }
}

/// Activations are resent when no answer comes within 500 ms, 3 tries.
const ACTIVATE_TRIES: u32 = 3;
const ACTIVATE_TIMEOUT_US: u64 = 500_000;

/// `Activate` until the board acks (`Some(Ok)`) or refuses it (`Some(Err)`); `None`
/// when no answer came (the board may have reset before answering).
fn activate<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    node: NodeId,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
) -> Result<Option<Result<(), NackReason>>, FlashError> {
    for _ in 0..ACTIVATE_TRIES {
        host.send(node, &Message::BulkRequest(BulkRequest::Activate))
            .map_err(|source| FlashError::Link {
                node: node.raw(),
                source,
            })?;
        let answer = host.wait_for(clock, ACTIVATE_TIMEOUT_US, idle, |m| {
            m.node == node && matches!(m.message(), Ok(Message::BulkResponse(_)))
        });
        match answer.as_ref().map(|r| r.message()) {
            Some(Ok(Message::BulkResponse(BulkResponse::Ack {
                stage: BulkStage::Activating,
                ..
            }))) => return Ok(Some(Ok(()))),
            Some(Ok(Message::BulkResponse(BulkResponse::Nack { reason, .. }))) => {
                return Ok(Some(Err(reason)));
            }
            _ => {}
        }
    }
    Ok(None)
}

/// The board's `Boot` with the new version, then no second `Boot` (a rollback) within
/// the health window. Without an ack of the activation (`acked` false) the board may
/// still have activated (the ack lost, or late from a stalled emulator, and the board
/// reset): its `Boot` decides.
fn await_healthy_boot<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    sealed: &SealedImage<'_>,
    acked: bool,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
) -> Result<(), FlashError> {
    let (node, raw) = (sealed.node, sealed.node.raw());
    let is_boot = |m: &host_link::Received| m.node == node && m.class == MessageClass::Boot;
    let boot_version = |m: Option<host_link::Received>| match m.as_ref().map(|r| r.message()) {
        Some(Ok(Message::Boot(b))) => Some(b.version),
        _ => None,
    };
    let booted = match boot_version(host.wait_for(clock, sealed.boot_timeout_us, idle, is_boot)) {
        Some(v) => v,
        None if acked => return Err(FlashError::NoBoot { node: raw }),
        None => {
            return Err(FlashError::Activate {
                node: raw,
                reason: None,
            });
        }
    };
    if booted != sealed.version {
        return Err(FlashError::WrongVersion {
            node: raw,
            expected: sealed.version,
            reported: booted,
        });
    }
    match boot_version(host.wait_for(clock, sealed.health_window_us, idle, is_boot)) {
        Some(now) => Err(FlashError::RolledBack {
            node: raw,
            booted,
            now,
        }),
        None => Ok(()),
    }
}

/// Update a board over a SocketCAN interface.
pub fn flash_socketcan(
    iface: &str,
    job: FlashJob<'_>,
    sealer: &mut Sealer,
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    let sock = host_link::socket::open(iface).map_err(|source| FlashError::Open {
        iface: iface.to_string(),
        source,
    })?;
    host_link::socket::in_real_time(sock, |host, clock, mut idle| {
        flash_to(host, job, sealer, clock, &mut idle, progress)
    })
}
