//! Firmware updates of a simulated bootloader board ([`system_sim::SimFlashNode`]) on
//! the in-process bus, with the same [`flash_to`](super::flash_to) as on a real bus.

use std::path::Path;

use host_link::{Clock, HostLink, SimClock};
use protocol::NodeId;
use protocol::auth::SigningKey;
use system_sim::SimFlashNode;

use crate::sealer::Sealer;
use virtual_can::VirtualCan;

use super::{
    BOOT_TIMEOUT_US, FlashError, FlashJob, FlashReport, HEALTH_WINDOW_US, SIM_FACTORY_VERSION,
    SealedImage, flash_sealed_to, flash_to,
};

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

    /// Update the board with `image` sealed by `sealer`.
    pub fn flash(
        &mut self,
        image: &[u8],
        sealer: &mut Sealer,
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
            health_window_us: *health_window_us,
            boot_timeout_us: BOOT_TIMEOUT_US,
        };
        let mut idle = |now: u64| board.poll(now);
        let result = flash_to(host, job, sealer, clock, &mut idle, progress);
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
    sealer: &mut Sealer,
    dir: &Path,
    progress: impl FnMut(usize, usize),
) -> Result<FlashReport, FlashError> {
    SimBench::new(node, dir, image.len().max(4096))?.flash(image, sealer, progress)
}

#[cfg(test)]
mod tests {
    use super::super::*;
    use super::*;
    use bootloader::BootMode;
    use bootloader::sim::SIM_ERASE_SIZE;
    use std::path::PathBuf;
    use system_sim::SimBoot;

    const N: u8 = 0x11;

    fn node() -> NodeId {
        NodeId::new(N).unwrap()
    }

    /// The development key, counters in memory.
    fn dev() -> Sealer {
        Sealer::new(SigningKey::dev())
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

    /// Upload `content` to the bench's board as a plan; the board's refusal, if any.
    fn upload_plan(b: &mut SimBench, content: &[u8]) -> Option<NackReason> {
        let SimBench {
            host, board, clock, ..
        } = b;
        let upload = host_link::Upload {
            node: node(),
            target: BulkTarget::Plan,
            content,
            chunk_len: 1024,
        };
        match host.upload(upload, clock, &mut |now| board.poll(now), |_| {}) {
            Ok(_) => None,
            Err(host_link::LinkError::Upload {
                error: protocol::bulk::BulkError::Rejected(reason),
                ..
            }) => Some(reason),
            Err(e) => panic!("upload: {e}"),
        }
    }

    #[test]
    fn the_plan_counter_survives_a_reset_so_a_recorded_upload_is_not_accepted_again() {
        let dir = temp_dir("plan-counter");
        let mut b = bench(&dir);
        let plan = test_fixtures::test_plan(4, 0.5).encode().unwrap();
        let recorded = test_fixtures::sealed(node(), 1, &plan);
        assert_eq!(upload_plan(&mut b, &recorded), None);
        assert_eq!(b.board.boot_state().unwrap().plan_counter, 1);
        // A power cycle (new process, same flash file): the board restores the
        // counter, and the recorded upload is a replay.
        drop(b);
        let mut b = bench(&dir);
        assert_eq!(b.board.boots.len(), 1, "booted once, from its flash");
        assert_eq!(upload_plan(&mut b, &recorded), Some(NackReason::Replayed));
        let next = test_fixtures::sealed(node(), 2, &plan);
        assert_eq!(upload_plan(&mut b, &next), None);
        // A firmware update keeps it too.
        b.flash(&image([1, 1, 0], true), &mut dev(), |_, _| {})
            .unwrap();
        assert_eq!(b.board.boot_state().unwrap().plan_counter, 2);
        assert_eq!(upload_plan(&mut b, &next), Some(NackReason::Replayed));
    }

    #[test]
    fn a_new_image_is_flashed_booted_confirmed_and_survives_a_restart() {
        let dir = temp_dir("new");
        let mut b = bench(&dir);
        assert_eq!(b.board.boots, [FACTORY]);
        let v = [1, 2, 0];
        let r = b.flash(&image(v, true), &mut dev(), |_, _| {}).unwrap();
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
            .flash(&image([1, 3, 0], true), &mut dev(), |_, _| {})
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
        // Answers to what the host sent before (the Abort after a refused upload)
        // are not this request's.
        b.run_for(10_000);
        let is_bulk =
            |m: &host_link::Received| m.node == node() && m.class == MessageClass::BulkFromNode;
        while b.host.take_matching(is_bulk).is_some() {}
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
        let r = b.flash(&image(v, true), &mut Sealer::new(other), |_, _| {});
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
        let e = b.flash(&bad_info, &mut dev(), |_, _| {}).unwrap_err();
        assert!(matches!(e, FlashError::Image { .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_image_that_never_reports_healthy_is_rolled_back_after_the_deadline() {
        let dir = temp_dir("rollback");
        let mut b = bench(&dir);
        let v = [3, 0, 0];
        let e = b
            .flash(&image(v, false), &mut dev(), |_, _| {})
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
            .flash(&image([3, 0, 1], true), &mut dev(), |_, _| {})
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
