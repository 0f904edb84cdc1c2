//! The slot manager against independent truth: the raw flash bytes are compared
//! with the sealed content, every rejection names its reason and leaves the flash
//! regions of the confirmed image and the boot state byte for byte, and power cuts
//! at every erase and write never lose the bootable image.

use bootloader::sim::{FileFlash, PowerCutFlash, RamFlash, SimFlashError};
use bootloader::{
    BootDecision, BootMode, Config, Error, FirmwareReceiver, ImageInfo, Slot, SlotManager,
};
use embedded_storage::nor_flash::NorFlash;
use protocol::NodeId;
use protocol::auth::{DEV_PUBLIC_KEY, KeyRing, SigningKey, seal};
use protocol::bulk::{BulkError, BulkSender, run_in_process};
use protocol::crc::crc32;
use protocol::messages::{BulkRequest, BulkResponse, BulkStage, BulkTarget, NackReason};

const SECTORS: usize = 2 + 2 * 4;
const V1: [u8; 3] = [1, 0, 0];
const V2: [u8; 3] = [2, 0, 0];

fn node() -> NodeId {
    NodeId::new(0x21).unwrap()
}

fn config(max_trial_boots: u8) -> Config {
    Config {
        keys: KeyRing::one(DEV_PUBLIC_KEY),
        node: node(),
        max_trial_boots,
    }
}

fn image(version: [u8; 3], len: usize) -> Vec<u8> {
    let body: Vec<u8> = (0..len as u32)
        .map(|i| (i * 7 + version[0] as u32) as u8)
        .collect();
    ImageInfo::build(version, &body)
}

fn sealed(version: [u8; 3], counter: u32) -> Vec<u8> {
    seal(
        &SigningKey::dev(),
        BulkTarget::Firmware,
        node(),
        counter,
        &image(version, 9000),
    )
    .unwrap()
}

/// Stream `content` in `chunk`-byte pieces and commit with its CRC-32.
fn flash<F: NorFlash>(
    m: &mut SlotManager<F>,
    content: &[u8],
    chunk: usize,
) -> Result<Slot, Error<F::Error>> {
    let slot = m.begin_image(content.len() as u32)?;
    for (i, part) in content.chunks(chunk).enumerate() {
        m.write_chunk((i * chunk) as u32, part)?;
    }
    m.commit_image(crc32(content))?;
    Ok(slot)
}

fn booted<F: NorFlash>(m: &mut SlotManager<F>) -> (Slot, [u8; 3], BootMode) {
    match m.boot_decision() {
        Ok(BootDecision::Boot { slot, header, mode }) => (slot, header.version, mode),
        other => panic!("expected a bootable image, got {other:?}"),
    }
}

/// A flash holding v1 (counter 1) confirmed in slot A.
fn provisioned() -> RamFlash {
    let mut m = SlotManager::open(RamFlash::new(SECTORS), config(1)).unwrap();
    assert_eq!(m.boot_decision().unwrap(), BootDecision::NoImage);
    flash(&mut m, &sealed(V1, 1), 1000).unwrap();
    assert_eq!(
        booted(&mut m),
        (Slot::A, V1, BootMode::Trial { attempt: 1 })
    );
    m.confirm_healthy().unwrap();
    m.release()
}

fn content_bytes(flash: &RamFlash, m: &SlotManager<RamFlash>, slot: Slot, len: usize) -> Vec<u8> {
    let at = m.layout().content_offset(slot) as usize;
    flash.data()[at..at + len].to_vec()
}

#[test]
fn a_new_image_is_stored_verbatim_boots_on_trial_and_stays_once_confirmed() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    assert_eq!(booted(&mut m), (Slot::A, V1, BootMode::Confirmed));
    let v2 = sealed(V2, 2);
    // Odd chunk lengths exercise the write-size tail.
    assert_eq!(flash(&mut m, &v2, 333).unwrap(), Slot::B);
    let state = m.state();
    assert_eq!(
        (state.confirmed, state.pending, state.firmware_counter),
        (Some(Slot::A), Some(Slot::B), 2)
    );
    let raw = m.release();
    let m = SlotManager::open(raw.clone(), config(1)).unwrap();
    assert_eq!(content_bytes(&raw, &m, Slot::B, v2.len()), v2);
    let mut m = m;
    assert_eq!(
        booted(&mut m),
        (Slot::B, V2, BootMode::Trial { attempt: 1 })
    );
    m.confirm_healthy().unwrap();
    let mut m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!(booted(&mut m), (Slot::B, V2, BootMode::Confirmed));
    // The next image goes to A again: the confirmed slot is never the staging one.
    assert_eq!(flash(&mut m, &sealed([3, 0, 0], 3), 1000).unwrap(), Slot::A);
}

#[test]
fn a_begin_never_drops_a_verified_image_waiting_for_activation() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    flash(&mut m, &sealed(V2, 2), 1000).unwrap();
    let before = m.state();
    let raw = m.release();
    let mut m = SlotManager::open(raw.clone(), config(1)).unwrap();
    // Anyone on the bus can send a Begin: it must not cancel the update.
    assert_eq!(m.begin_image(9000), Err(Error::Refused(NackReason::Busy)));
    assert_eq!(m.state(), before);
    assert_eq!(m.release().data(), raw.data(), "flash untouched");
    let mut m = SlotManager::open(raw, config(1)).unwrap();
    assert_eq!(
        booted(&mut m),
        (Slot::B, V2, BootMode::Trial { attempt: 1 })
    );
}

#[test]
fn a_board_without_a_key_refuses_an_image_before_erasing_anything() {
    let raw = provisioned();
    let empty = Config {
        keys: KeyRing::EMPTY,
        ..config(1)
    };
    let mut m = SlotManager::open(raw.clone(), empty).unwrap();
    assert_eq!(m.begin_image(9000), Err(Error::Refused(NackReason::NoKey)));
    assert_eq!(m.release().data(), raw.data(), "flash untouched");
}

#[test]
fn the_plan_counter_survives_reopening_and_every_firmware_update() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    assert_eq!(m.plan_counter(), 0, "a board that never took a plan");
    m.record_plan_counter(5).unwrap();
    // Never lowered: a stale or replayed counter changes nothing in flash.
    let before = m.state();
    m.record_plan_counter(5).unwrap();
    m.record_plan_counter(2).unwrap();
    assert_eq!(m.state(), before);
    // Reopened (a reset), updated, booted, confirmed: the counter stays.
    let mut m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!(m.plan_counter(), 5);
    flash(&mut m, &sealed(V2, 2), 1000).unwrap();
    let mut m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!(booted(&mut m).1, V2);
    m.confirm_healthy().unwrap();
    let m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!((m.plan_counter(), m.firmware_counter()), (5, 2));
}

#[test]
fn every_bad_image_is_refused_with_its_reason_and_changes_nothing() {
    let base = provisioned();
    let other_key = SigningKey::from_seed([0x42; 32]).unwrap();
    let v2 = image(V2, 9000);
    let good = sealed(V2, 2);
    let mut flipped = good.clone();
    flipped[100] ^= 0x01;
    let other_node = seal(
        &SigningKey::dev(),
        BulkTarget::Firmware,
        NodeId::new(0x22).unwrap(),
        2,
        &v2,
    )
    .unwrap();
    let plan_target = seal(&SigningKey::dev(), BulkTarget::Plan, node(), 2, &v2).unwrap();
    let no_info = seal(
        &SigningKey::dev(),
        BulkTarget::Firmware,
        node(),
        2,
        &[0xAB; 5000],
    )
    .unwrap();
    let mut short_info = image(V2, 9000);
    short_info.truncate(8000); // the info still claims 9000 body bytes
    let short_info = seal(
        &SigningKey::dev(),
        BulkTarget::Firmware,
        node(),
        2,
        &short_info,
    )
    .unwrap();
    let cases: Vec<(&str, Vec<u8>, NackReason)> = vec![
        ("unsigned", v2.clone(), NackReason::Unsigned),
        (
            "other key",
            seal(&other_key, BulkTarget::Firmware, node(), 2, &v2).unwrap(),
            NackReason::BadSignature,
        ),
        ("flipped byte", flipped, NackReason::BadSignature),
        ("replayed counter", sealed(V2, 1), NackReason::Replayed),
        ("other node", other_node, NackReason::Replayed),
        ("plan target", plan_target, NackReason::Replayed),
        ("no image info", no_info, NackReason::Invalid),
        ("length mismatch", short_info, NackReason::Invalid),
    ];
    let check_unchanged = |after: &RamFlash, what: &str| {
        let m = SlotManager::open(base.clone(), config(1)).unwrap();
        let l = m.layout();
        let a = l.slot_offset(Slot::A) as usize..l.slot_offset(Slot::B) as usize;
        assert_eq!(
            after.data()[a.clone()],
            base.data()[a],
            "{what}: slot A changed"
        );
        assert_eq!(
            after.data()[..2 * l.sector_len as usize],
            base.data()[..2 * l.sector_len as usize],
            "{what}: boot state changed"
        );
        let mut m = SlotManager::open(after.clone(), config(1)).unwrap();
        assert_eq!(booted(&mut m), (Slot::A, V1, BootMode::Confirmed), "{what}");
        assert_eq!(m.firmware_counter(), 1, "{what}");
    };
    for (what, content, reason) in cases {
        let mut m = SlotManager::open(base.clone(), config(1)).unwrap();
        assert_eq!(
            flash(&mut m, &content, 1000),
            Err(Error::Refused(reason)),
            "{what}"
        );
        check_unchanged(&m.release(), what);
    }
    // A CRC that does not match what was stored: announced wrongly, or a flash
    // cell that did not program right.
    let mut m = SlotManager::open(base.clone(), config(1)).unwrap();
    m.begin_image(good.len() as u32).unwrap();
    m.write_chunk(0, &good).unwrap();
    assert_eq!(
        m.commit_image(crc32(&good) ^ 1),
        Err(Error::Refused(NackReason::CrcMismatch))
    );
    check_unchanged(&m.release(), "wrong crc");
    let mut m = SlotManager::open(base.clone(), config(1)).unwrap();
    let slot = m.begin_image(good.len() as u32).unwrap();
    m.write_chunk(0, &good).unwrap();
    let cell = m.layout().content_offset(slot) as usize + 4321;
    m.flash_mut().data_mut()[cell] &= 0xFE;
    assert_eq!(
        m.commit_image(crc32(&good)),
        Err(Error::Refused(NackReason::CrcMismatch))
    );
    check_unchanged(&m.release(), "bad cell");
    // Incomplete and too large.
    let mut m = SlotManager::open(base.clone(), config(1)).unwrap();
    m.begin_image(good.len() as u32).unwrap();
    m.write_chunk(0, &good[..5000]).unwrap();
    assert_eq!(
        m.commit_image(crc32(&good)),
        Err(Error::Refused(NackReason::Incomplete))
    );
    let capacity = m.layout().content_capacity();
    assert_eq!(
        m.begin_image(capacity + 1),
        Err(Error::Refused(NackReason::TooLarge))
    );
    assert_eq!(
        m.write_chunk(0, &[1]),
        Err(Error::Refused(NackReason::NoTransfer))
    );
    check_unchanged(&m.release(), "incomplete");
}

#[test]
fn an_image_that_never_confirms_is_rolled_back_after_its_trial_boots() {
    for trials in [1u8, 3] {
        let mut m = SlotManager::open(provisioned(), config(trials)).unwrap();
        flash(&mut m, &sealed(V2, 2), 1000).unwrap();
        for attempt in 1..=trials {
            // Each reset without confirmation spends one trial boot.
            m = SlotManager::open(m.release(), config(trials)).unwrap();
            assert_eq!(booted(&mut m), (Slot::B, V2, BootMode::Trial { attempt }));
            // While on trial no new image may overwrite the fallback.
            assert_eq!(
                m.begin_image(100),
                Err(Error::Refused(NackReason::WrongState))
            );
        }
        m = SlotManager::open(m.release(), config(trials)).unwrap();
        assert_eq!(
            booted(&mut m),
            (Slot::A, V1, BootMode::RolledBack { from: Slot::B })
        );
        assert!(m.state().rolled_back);
        assert_eq!(
            m.confirm_healthy(),
            Ok(()),
            "confirming the confirmed image is a no-op"
        );
        m = SlotManager::open(m.release(), config(trials)).unwrap();
        assert_eq!(booted(&mut m), (Slot::A, V1, BootMode::Confirmed));
        // The counter stays raised: the rolled-back upload cannot be replayed.
        assert_eq!(
            flash(&mut m, &sealed(V2, 2), 1000),
            Err(Error::Refused(NackReason::Replayed))
        );
        assert!(flash(&mut m, &sealed(V2, 3), 1000).is_ok());
    }
}

#[test]
fn an_image_started_by_a_boot_stage_resumes_without_another_trial_boot() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    flash(&mut m, &sealed(V2, 2), 1000).unwrap();
    // The boot stage decides (trial 1 of 1 recorded) and starts slot B.
    m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!(
        booted(&mut m),
        (Slot::B, V2, BootMode::Trial { attempt: 1 })
    );
    let after_decision = m.state();
    // The image reopens the flash: nothing runs until it resumes its slot.
    m = SlotManager::open(m.release(), config(1)).unwrap();
    assert!(!m.in_trial());
    assert_eq!(m.confirm_healthy(), Err(Error::NotInTrial));
    assert_eq!(m.resume(Slot::B).unwrap().version, V2);
    assert_eq!(m.state(), after_decision, "resume writes nothing");
    assert!(m.in_trial());
    m.confirm_healthy().unwrap();
    assert_eq!(m.state().confirmed, Some(Slot::B));
    assert_eq!(m.state().pending, None);
    // A slot the boot state does not name cannot be resumed.
    let mut blank = SlotManager::open(RamFlash::new(SECTORS), config(1)).unwrap();
    assert_eq!(blank.resume(Slot::A), Err(Error::NotBooted));
    m = SlotManager::open(m.release(), config(1)).unwrap();
    assert_eq!(m.resume(Slot::A), Err(Error::NotBooted));
    assert_eq!(booted(&mut m), (Slot::B, V2, BootMode::Confirmed));
}

/// One full update under a power cut at operation `cut`: stream, commit, trial
/// boot, then (if `confirm`) confirm, else a reset without confirmation.
fn update_with_cut(base: &RamFlash, cut: Option<usize>, confirm: bool) -> (RamFlash, bool) {
    let f = PowerCutFlash::new(base.clone(), cut);
    let Ok(mut m) = SlotManager::open(f, config(1)) else {
        panic!("open only reads");
    };
    let run = |m: &mut SlotManager<PowerCutFlash<RamFlash>>| -> Result<(), Error<SimFlashError>> {
        booted_or_err(m)?;
        flash(m, &sealed(V2, 2), 2000)?;
        booted_or_err(m)?;
        if confirm {
            m.confirm_healthy()?;
        }
        booted_or_err(m)?;
        Ok(())
    };
    let result = run(&mut m);
    let f = m.release();
    let was_cut = f.cut();
    assert_eq!(result.is_err(), was_cut, "only the cut fails: {result:?}");
    (f.into_inner(), was_cut)
}

fn booted_or_err<F: NorFlash>(m: &mut SlotManager<F>) -> Result<(), Error<F::Error>> {
    match m.boot_decision()? {
        BootDecision::Boot { .. } => Ok(()),
        BootDecision::NoImage => panic!("no bootable image"),
    }
}

#[test]
fn a_power_cut_at_any_erase_or_write_never_loses_the_bootable_image() {
    let base = provisioned();
    for confirm in [true, false] {
        let mut cut = 0;
        loop {
            let (after, was_cut) = update_with_cut(&base, Some(cut), confirm);
            if !was_cut {
                break;
            }
            let mut m = SlotManager::open(after, config(1)).unwrap();
            let (slot, version, mode) = booted(&mut m);
            match (version, mode) {
                (V1, BootMode::Confirmed | BootMode::RolledBack { .. }) => {
                    assert_eq!(slot, Slot::A)
                }
                (V2, BootMode::Trial { .. }) => {
                    // Not confirmed: the next reset goes back to v1.
                    let mut m = SlotManager::open(m.release(), config(1)).unwrap();
                    assert_eq!(
                        booted(&mut m),
                        (Slot::A, V1, BootMode::RolledBack { from: Slot::B })
                    );
                }
                (V2, BootMode::Confirmed) => {
                    assert!(confirm, "cut {cut}: confirmed without confirm")
                }
                other => panic!("cut {cut}: unexpected {other:?}"),
            }
            cut += 1;
        }
        assert!(cut > 10, "the update has {cut} flash operations");
    }
}

#[test]
fn the_file_backed_flash_keeps_the_state_across_restarts() {
    let dir = std::env::temp_dir().join(format!("bootloader-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flash.bin");
    let _ = std::fs::remove_file(&path);
    let open = || SlotManager::open(FileFlash::open(&path, SECTORS).unwrap(), config(1)).unwrap();
    let mut m = open();
    assert_eq!(m.boot_decision().unwrap(), BootDecision::NoImage);
    flash(&mut m, &sealed(V1, 1), 1500).unwrap();
    drop(m); // the reset after Activate
    let mut m = open();
    assert_eq!(
        booted(&mut m),
        (Slot::A, V1, BootMode::Trial { attempt: 1 })
    );
    // A first image on trial is not displaced by another upload either.
    assert_eq!(
        m.begin_image(100),
        Err(Error::Refused(NackReason::WrongState))
    );
    m.confirm_healthy().unwrap();
    drop(m);
    let mut m = open();
    assert_eq!(booted(&mut m), (Slot::A, V1, BootMode::Confirmed));
    flash(&mut m, &sealed(V2, 2), 1500).unwrap();
    drop(m);
    let mut m = open();
    assert_eq!(
        booted(&mut m),
        (Slot::B, V2, BootMode::Trial { attempt: 1 })
    );
    drop(m); // never confirmed
    let mut m = open();
    assert_eq!(
        booted(&mut m),
        (Slot::A, V1, BootMode::RolledBack { from: Slot::B })
    );
    assert_eq!(m.firmware_counter(), 2);
    // The file is the flash: a RAM copy of its bytes decides the same.
    let bytes = std::fs::read(&path).unwrap();
    let mut ram = RamFlash::new(SECTORS);
    ram.data_mut().copy_from_slice(&bytes);
    let mut m = SlotManager::open(ram, config(1)).unwrap();
    assert_eq!(booted(&mut m), (Slot::A, V1, BootMode::Confirmed));
    assert!(
        FileFlash::open(&path, SECTORS + 1).is_err(),
        "a file of another size is refused"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Drive a `BulkSender` against the receiver, losing every `lose_every`-th response.
fn upload(
    rx: &mut FirmwareReceiver<RamFlash>,
    content: &[u8],
    lose_every: usize,
) -> Result<(), BulkError> {
    let mut tx = BulkSender::new(BulkTarget::Firmware, content, 700)?.with_retry(10, 5);
    run_in_process(&mut tx, |req| rx.handle(req), lose_every, 1_000_000).map(|_| ())
}

/// The answers that are the flash receiver's own: a chunk that neither continues the
/// image nor fits it is `BadOffset`, and a repeated commit is acked with the
/// committed length.
#[test]
fn the_bulk_adapter_checks_the_offset_first_and_acks_a_repeated_commit_with_the_length() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    booted(&mut m);
    let mut rx = FirmwareReceiver::new(m);
    let v2 = sealed(V2, 2);
    let begin = BulkRequest::Begin {
        target: BulkTarget::Firmware,
        total_len: v2.len() as u32,
        crc32: crc32(&v2),
    };
    assert!(matches!(rx.handle(&begin), BulkResponse::Ack { .. }));
    assert!(matches!(
        rx.handle(&BulkRequest::Chunk {
            offset: 0,
            data: &v2[..100]
        }),
        BulkResponse::Ack { .. }
    ));
    let past_the_end = vec![0u8; v2.len()];
    assert_eq!(
        rx.handle(&BulkRequest::Chunk {
            offset: 200,
            data: &past_the_end,
        }),
        BulkResponse::Nack {
            reason: NackReason::BadOffset,
            next_offset: 100
        }
    );
    assert_eq!(
        rx.handle(&BulkRequest::Chunk {
            offset: 100,
            data: &past_the_end,
        }),
        BulkResponse::Nack {
            reason: NackReason::Overrun,
            next_offset: 100
        }
    );
    assert!(matches!(
        rx.handle(&BulkRequest::Chunk {
            offset: 100,
            data: &v2[100..]
        }),
        BulkResponse::Ack { .. }
    ));
    for _ in 0..2 {
        assert_eq!(
            rx.handle(&BulkRequest::Commit),
            BulkResponse::Ack {
                stage: BulkStage::Committed,
                next_offset: v2.len() as u32
            }
        );
    }
}

#[test]
fn the_bulk_adapter_uploads_through_lost_acks_activates_and_refuses_with_nacks() {
    let mut m = SlotManager::open(provisioned(), config(1)).unwrap();
    booted(&mut m);
    let mut rx = FirmwareReceiver::new(m);
    assert!(matches!(
        rx.handle(&BulkRequest::Activate),
        BulkResponse::Nack {
            reason: NackReason::NoTransfer,
            ..
        }
    ));
    let other = SigningKey::from_seed([0x42; 32]).unwrap();
    let wrong = seal(&other, BulkTarget::Firmware, node(), 2, &image(V2, 9000)).unwrap();
    assert_eq!(
        upload(&mut rx, &wrong, 0),
        Err(BulkError::Rejected(NackReason::BadSignature))
    );
    let v2 = sealed(V2, 2);
    upload(&mut rx, &v2, 4).unwrap();
    // A repeated commit (its ack lost) is acknowledged again.
    assert!(matches!(
        rx.handle(&BulkRequest::Commit),
        BulkResponse::Ack {
            stage: BulkStage::Committed,
            ..
        }
    ));
    assert!(!rx.take_activation());
    assert!(matches!(
        rx.handle(&BulkRequest::Activate),
        BulkResponse::Ack {
            stage: BulkStage::Activating,
            ..
        }
    ));
    assert!(rx.take_activation());
    let mut m = SlotManager::open(rx.into_manager().release(), config(1)).unwrap();
    assert_eq!(
        booted(&mut m),
        (Slot::B, V2, BootMode::Trial { attempt: 1 })
    );
    // A Begin for plans is not ours; a wrong CRC is refused at commit.
    let mut rx = FirmwareReceiver::new(m);
    assert!(matches!(
        rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Plan,
            total_len: 10,
            crc32: 0
        }),
        BulkResponse::Nack {
            reason: NackReason::BadTarget,
            ..
        }
    ));
    // On trial: the fallback slot is protected.
    assert!(matches!(
        rx.handle(&BulkRequest::Begin {
            target: BulkTarget::Firmware,
            total_len: 10,
            crc32: 0
        }),
        BulkResponse::Nack {
            reason: NackReason::WrongState,
            ..
        }
    ));
    rx.manager_mut().confirm_healthy().unwrap();
    let v3 = sealed([3, 0, 0], 3);
    rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Firmware,
        total_len: v3.len() as u32,
        crc32: 0,
    });
    rx.handle(&BulkRequest::Chunk {
        offset: 0,
        data: &v3,
    });
    assert_eq!(
        rx.handle(&BulkRequest::Commit),
        BulkResponse::Nack {
            reason: NackReason::CrcMismatch,
            next_offset: 0
        }
    );
    assert_eq!(rx.manager().state().pending, None);
}
