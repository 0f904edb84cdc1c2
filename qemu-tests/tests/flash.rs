//! Flashing scenarios: the `boot-stage` image on a board with a file-backed flash
//! (ivshmem over `memory-backend-file`, reset for real), provisioned with the
//! factory image `flash-node` 0.1.0 in slot A, updated over SocketCAN by
//! `host_ops::flash` (the same code as `host-planner flash --iface`): a new image
//! flashed and booted, corrupted and wrongly signed images refused with the flash
//! unchanged, an image that never confirms rolled back after its trial deadline, and
//! a blank board whose boot stage takes its first image over CAN.
//! The board's flash file is read back after each step as the independent truth.
//!
//! `vm_suite` is the only non-ignored test: it boots one Linux VM (or uses the host's
//! `vcan0`) and runs the `#[ignore]`d scenarios inside it. The flash files live in
//! the VM's `/tmp` (tmpfs overlay), which persists for the whole scenario.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use bootloader::{RECORD_LEN, Slot};
use host_link::socket::nap;
use host_link::{HostLink, SystemClock};
use host_ops::flash::{FlashError, FlashJob, SealedImage, flash_sealed_to, flash_to};
use host_ops::sealer::Sealer;
use protocol::auth::{SigningKey, seal};
use protocol::messages::{BulkTarget, NackReason, ParamId, ParamRequest, ParamValue};
use protocol::{Message, MessageClass, NodeId};
use qemu_tests::firmware::{self, FLASH_SIZE};
use qemu_tests::node::{Cluster, NodeSpec};
use qemu_tests::suite::{self, VCAN};
use socketcan::{CanSocket, Socket};

const NODE: u8 = 0x11;
const FACTORY: [u8; 3] = [0, 1, 0];
/// Boot-to-`Boot`-message bound for a freshly started board QEMU, us.
const BOOT_TIMEOUT_US: u64 = 30_000_000;
/// Health window when a rollback is expected: the board's trial deadline
/// (`board_qemu::node_runtime::TRIAL_DEADLINE_US`, 3 s) plus a reset, the boot
/// stage's verification and the old image's boot, nested two TCG levels deep on a
/// shared host (the wait ends at the rollback's `Boot`).
const ROLLBACK_WINDOW_US: u64 = 40_000_000;
/// Health window for a good image: past the trial deadline (a trial image that did
/// not confirm would reset there); the flash file then shows the confirmation.
const HEALTH_WINDOW_US: u64 = 8_000_000;
/// `Activate` to the new image's `Boot` message: reset, SeaBIOS, the boot stage
/// verifying the slot (CRC-32, Ed25519) and loading it, the image's start, nested.
const ACTIVATE_BOOT_TIMEOUT_US: u64 = 40_000_000;
/// Erase sector of the flash (the boot state takes two).
const SECTOR: usize = 4096;

#[test]
fn vm_suite() {
    suite::outer_test(
        &["boot-stage", "flash-node", "flash-node-unhealthy"],
        Duration::from_secs(500),
    );
}

fn node() -> NodeId {
    NodeId::new(NODE).expect("7-bit node id")
}

struct Bench {
    cluster: Cluster,
    host: HostLink<CanSocket>,
    clock: SystemClock,
    flash: PathBuf,
}

/// Slot A's byte range and slot B's in the flash file.
fn slot_range(slot: Slot) -> std::ops::Range<usize> {
    let slot_len = (FLASH_SIZE - 2 * SECTOR) / 2 / SECTOR * SECTOR;
    let start = 2 * SECTOR + slot_len * slot.index();
    start..start + slot_len
}

/// A board provisioned with the factory image, booted, its factory `Boot` seen.
fn bench(name: &str) -> Bench {
    bench_with(name, Some(FACTORY))
}

/// A board whose flash holds `factory` (`None`: erased), booted, its `Boot` seen
/// (0.0.0 from the boot stage itself on an erased flash).
fn bench_with(name: &str, factory: Option<[u8; 3]>) -> Bench {
    // Where the board's QEMU (on the host, under the VM's launcher) finds it too.
    let dir = qemu_tests::paths::scratch_dir(&format!("flash-{name}")).expect("flash dir");
    let flash = dir.join(format!("node-{NODE:02x}.flash"));
    match factory {
        Some(version) => {
            let image = firmware::slot_image("flash-node", version).expect("factory image");
            firmware::provision(&flash, node(), &image, &SigningKey::dev()).expect("provision");
        }
        None => std::fs::write(&flash, vec![0xFF; FLASH_SIZE]).expect("erased flash"),
    }
    let sock = CanSocket::open(VCAN).expect("open vcan0");
    sock.set_nonblocking(true).expect("non-blocking socket");
    let spec = NodeSpec::new("boot-stage", NODE).with_flash(&flash);
    let cluster = Cluster::start(&[spec], VCAN, name).expect("start board");
    let mut b = Bench {
        cluster,
        host: HostLink::new(sock),
        clock: SystemClock::default(),
        flash,
    };
    let t0 = Instant::now();
    let v = b.boot_version(BOOT_TIMEOUT_US);
    assert_eq!(v, Some(factory.unwrap_or([0, 0, 0])), "first boot");
    println!(
        "FIGURE|boot stage launch to the first Boot message|{:.2}|s",
        t0.elapsed().as_secs_f64()
    );
    b
}

impl Bench {
    fn boot_version(&mut self, timeout_us: u64) -> Option<[u8; 3]> {
        let r = self
            .host
            .wait_for(&mut self.clock, timeout_us, &mut nap, |m| {
                m.node == node() && m.class == MessageClass::Boot
            })?;
        match r.message() {
            Ok(Message::Boot(b)) => Some(b.version),
            _ => None,
        }
    }

    /// Upload `content` (sealed) to the board as a plan.
    fn upload_plan(&mut self, content: &[u8]) -> Result<(), host_link::LinkError> {
        let upload = host_link::Upload {
            node: node(),
            target: BulkTarget::Plan,
            content,
            chunk_len: 1024,
        };
        self.host
            .upload(upload, &mut self.clock, &mut nap, |_| {})
            .map(|_| ())
    }

    fn state(&self) -> (bootloader::BootState, Vec<u8>) {
        firmware::read_flash(&self.flash).expect("read flash file")
    }

    fn serial(&self) -> String {
        self.cluster.nodes[0].serial()
    }

    /// The running firmware's version, read as a parameter (retried: the emulated
    /// bus loses a frame now and then).
    fn firmware_version(&mut self) -> [u8; 3] {
        for _ in 0..4 {
            self.host
                .send(
                    node(),
                    &Message::ParamRequest(ParamRequest::Read(ParamId::FirmwareVersion)),
                )
                .expect("send param request");
            let answer = self
                .host
                .wait_for(&mut self.clock, 1_500_000, &mut nap, |m| {
                    m.node == node() && m.class == MessageClass::ParamResponse
                });
            if let Some(Ok(Message::ParamResponse(p))) = answer.as_ref().map(|r| r.message()) {
                let Ok(ParamValue::U32(v)) = p.result else {
                    panic!("firmware version: {:?}", p.result)
                };
                let [_, a, b, c] = v.to_be_bytes();
                return [a, b, c];
            }
        }
        self.cluster.dump_logs();
        panic!("no firmware version answer");
    }

    fn flash(
        &mut self,
        image: &[u8],
        health_window_us: u64,
    ) -> Result<host_ops::flash::FlashReport, FlashError> {
        let job = FlashJob {
            node: node(),
            image,
            health_window_us,
            boot_timeout_us: ACTIVATE_BOOT_TIMEOUT_US,
        };
        let mut sealer = Sealer::new(SigningKey::dev());
        flash_to(
            &mut self.host,
            job,
            &mut sealer,
            &mut self.clock,
            &mut nap,
            |_, _| {},
        )
    }

    fn flash_sealed(&mut self, content: &[u8], version: [u8; 3]) -> Result<(), FlashError> {
        let sealed = SealedImage {
            node: node(),
            content,
            version,
            counter: 2,
            health_window_us: HEALTH_WINDOW_US,
            boot_timeout_us: ACTIVATE_BOOT_TIMEOUT_US,
        };
        flash_sealed_to(&mut self.host, sealed, &mut self.clock, &mut nap, |_, _| {}).map(|_| ())
    }
}

fn rejected(r: Result<(), FlashError>) -> NackReason {
    match r {
        Err(FlashError::Rejected { node: n, reason }) if n == NODE => reason,
        other => panic!("expected a rejection, got {other:?}"),
    }
}

#[test]
#[ignore = "run inside the VM by vm_suite"]
fn a_new_image_flashed_over_can_boots_on_trial_and_is_confirmed() {
    let mut b = bench("new");
    // A plan upload before the update: its counter goes to the flash, so the same
    // sealed upload is a replay after the reset (below).
    let plan = qemu_tests::plans::test_plan(4, 0.5)
        .encode()
        .expect("encode");
    let recorded = qemu_tests::plans::sealed(node(), 1, &plan);
    b.upload_plan(&recorded).expect("plan upload");
    let image = firmware::slot_image("flash-node", [0, 2, 0]).expect("image");
    let t0 = Instant::now();
    let report = b.flash(&image, HEALTH_WINDOW_US).unwrap_or_else(|e| {
        b.cluster.dump_logs();
        panic!("flash failed: {e}")
    });
    let wall = t0.elapsed().as_secs_f64();
    assert_eq!(report.version, [0, 2, 0]);
    assert_eq!(report.counter, 2);
    println!(
        "flashed {} bytes (counter {}, {} retries) in {wall:.1} s incl. {:.0} s health window",
        report.bytes,
        report.counter,
        report.retries,
        HEALTH_WINDOW_US as f64 * 1e-6
    );
    println!(
        "FIGURE|firmware upload + activate + boot over vcan ({} B)|{:.1}|s",
        report.bytes,
        wall - HEALTH_WINDOW_US as f64 * 1e-6
    );
    // The flash file: slot B confirmed with the sealed image verbatim, no trial left.
    let (state, bytes) = b.state();
    assert_eq!(state.confirmed, Some(Slot::B), "{state:?}");
    assert_eq!(state.pending, None);
    assert!(!state.rolled_back);
    assert_eq!(state.firmware_counter, 2);
    let sealed = seal(&SigningKey::dev(), BulkTarget::Firmware, node(), 2, &image).unwrap();
    let b_slot = slot_range(Slot::B);
    let content = &bytes[b_slot.start + RECORD_LEN..b_slot.start + RECORD_LEN + sealed.len()];
    assert!(
        content == sealed.as_slice(),
        "slot B holds the sealed image"
    );
    let serial = b.serial();
    assert!(
        serial.contains("boot-stage: slot B v0.2.0 Trial"),
        "{serial}"
    );
    assert_eq!(b.firmware_version(), [0, 2, 0]);
    let serial = b.serial();
    assert!(
        serial.contains("boot-stage: slot B v0.2.0 Trial"),
        "{serial}"
    );
    assert!(serial.contains("trial image confirmed healthy"), "{serial}");
    // The plan counter came back from the flash: the recorded upload is refused.
    assert_eq!(state.plan_counter, 1);
    assert!(
        serial.contains("plan upload counter 1 (from flash)"),
        "{serial}"
    );
    let replay = b.upload_plan(&recorded);
    assert!(
        matches!(
            replay,
            Err(host_link::LinkError::Upload {
                error: protocol::bulk::BulkError::Rejected(NackReason::Replayed),
                ..
            })
        ),
        "{replay:?}"
    );
}

#[test]
#[ignore = "run inside the VM by vm_suite"]
fn corrupted_and_wrongly_signed_images_are_refused_and_change_nothing() {
    let mut b = bench("refused");
    let (state0, before) = b.state();
    let kept = |bytes: &[u8]| {
        bytes[..2 * SECTOR] == before[..2 * SECTOR]
            && bytes[slot_range(Slot::A)] == before[slot_range(Slot::A)]
    };
    let image = firmware::slot_image("flash-node", [0, 2, 0]).expect("image");
    let good = seal(&SigningKey::dev(), BulkTarget::Firmware, node(), 2, &image).unwrap();
    // Corrupted after sealing: one bit of the ELF body flipped.
    let mut corrupted = good.clone();
    corrupted[image.len() / 2] ^= 0x04;
    let reason = rejected(b.flash_sealed(&corrupted, [0, 2, 0]));
    println!("corrupted image: nack {reason:?}");
    assert_eq!(reason, NackReason::BadSignature);
    assert!(kept(&b.state().1), "boot state and slot A unchanged");
    // Signed with a key the board does not trust.
    let other = SigningKey::from_seed([0x5a; 32]).expect("key");
    let foreign = seal(&other, BulkTarget::Firmware, node(), 2, &image).unwrap();
    let reason = rejected(b.flash_sealed(&foreign, [0, 2, 0]));
    println!("wrongly signed image: nack {reason:?}");
    assert_eq!(reason, NackReason::BadSignature);
    // Truncated: the trailer is missing.
    let reason = rejected(b.flash_sealed(&good[..4096], [0, 2, 0]));
    println!("truncated image: nack {reason:?}");
    assert_eq!(reason, NackReason::Unsigned);
    let (state, after) = b.state();
    assert_eq!(state, state0, "boot state unchanged");
    assert!(
        kept(&after),
        "boot state and slot A unchanged byte for byte"
    );
    // Still the factory image, never reset.
    assert_eq!(b.firmware_version(), FACTORY);
    assert_eq!(b.boot_version(500_000), None, "no reset");
    let serial = b.serial();
    assert_eq!(serial.matches("boot-stage: slot").count(), 1, "{serial}");
}

#[test]
#[ignore = "run inside the VM by vm_suite"]
fn an_image_that_never_confirms_is_rolled_back_after_its_deadline() {
    let mut b = bench("rollback");
    let (_, before) = b.state();
    let image = firmware::slot_image("flash-node-unhealthy", [0, 3, 0]).expect("image");
    let t0 = Instant::now();
    match b.flash(&image, ROLLBACK_WINDOW_US) {
        Err(FlashError::RolledBack {
            node: n,
            booted,
            now,
        }) => {
            assert_eq!((n, booted, now), (NODE, [0, 3, 0], FACTORY));
        }
        other => {
            b.cluster.dump_logs();
            panic!("expected a rollback, got {other:?}")
        }
    }
    println!(
        "rolled back after {:.1} s (upload, trial boot, deadline, reset, rollback)",
        t0.elapsed().as_secs_f64()
    );
    let (state, after) = b.state();
    assert_eq!(state.confirmed, Some(Slot::A), "{state:?}");
    assert_eq!(state.pending, None);
    assert!(state.rolled_back);
    assert_eq!(state.firmware_counter, 2, "the counter stays raised");
    assert!(
        after[slot_range(Slot::A)] == before[slot_range(Slot::A)],
        "slot A unchanged"
    );
    assert_eq!(b.firmware_version(), FACTORY);
    let serial = b.serial();
    assert!(
        serial.contains("trial deadline passed without confirmation"),
        "{serial}"
    );
    assert!(
        serial.contains("RolledBack { from: B }"),
        "boot stage rolled back: {serial}"
    );
}

#[test]
#[ignore = "run inside the VM by vm_suite"]
fn a_blank_board_takes_its_first_image_in_the_boot_stage() {
    let mut b = bench_with("blank", None);
    // The boot stage itself answers: a Bootloader node, version 0.0.0, counter 0.
    assert_eq!(b.firmware_version(), [0, 0, 0]);
    let image = firmware::slot_image("flash-node", [0, 1, 0]).expect("image");
    let report = b.flash(&image, HEALTH_WINDOW_US).unwrap_or_else(|e| {
        b.cluster.dump_logs();
        panic!("flash failed: {e}")
    });
    assert_eq!((report.version, report.counter), ([0, 1, 0], 1));
    let (state, _) = b.state();
    assert_eq!(state.confirmed, Some(Slot::A), "{state:?}");
    assert_eq!(state.pending, None);
    assert_eq!(state.firmware_counter, 1);
    let serial = b.serial();
    assert!(serial.contains("boot-stage: no bootable image"), "{serial}");
    assert!(
        serial.contains("boot-stage: slot A v0.1.0 Trial"),
        "{serial}"
    );
    assert!(serial.contains("trial image confirmed healthy"), "{serial}");
}
