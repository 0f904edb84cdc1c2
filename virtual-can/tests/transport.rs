//! The protocol's transport over this faulty bus: lost, duplicated and reordered
//! frames never deliver a wrong payload, and corrupted frames are caught by the CRCs
//! (within the limits of an 8-bit CRC on single frames).

use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};
use proptest::prelude::*;
use protocol::transport::{FrameKind, Mode, Reassembler, Segmenter, frame_kind};
use virtual_can::{FaultConfig, VirtualBus};

/// Send `messages` one after another from one port to another over a faulty bus.
/// Returns what the receiver delivered.
fn transfer_over(bus: &VirtualBus, messages: &[Vec<u8>], mode: Mode) -> Vec<Vec<u8>> {
    let mut tx_port = bus.attach();
    let mut rx_port = bus.attach();
    let id = Id::Standard(StandardId::new(0x505).unwrap());
    let fc_id = Id::Standard(StandardId::new(0x585).unwrap());
    let mut rx = Reassembler::<2100>::new();
    rx.set_window(4);
    let mut delivered = Vec::new();
    let mut t = 0u64;
    for m in messages {
        let Ok(mut seg) = Segmenter::new(m, mode) else {
            continue;
        };
        seg = seg.with_timeout_us(2_000);
        loop {
            t += 10;
            // Receiver side.
            while let Ok(f) = rx_port.receive() {
                if let Ok(Some(len)) = rx.push(f.data(), t) {
                    delivered.push(rx.message()[..len].to_vec());
                }
                if let Some(fc) = rx.poll_transmit() {
                    rx_port.transmit(&fc.to_frame(fc_id).unwrap()).unwrap();
                }
            }
            let _ = rx.poll_timeout(t);
            // Sender side.
            while let Ok(f) = tx_port.receive() {
                if frame_kind(f.data()) == FrameKind::FlowControl {
                    let _ = seg.on_flow_control(f.data(), t);
                }
            }
            match seg.poll_frame(t) {
                Ok(Some(f)) => {
                    tx_port.transmit(&f.to_frame(id).unwrap()).unwrap();
                }
                Ok(None) if seg.is_done() => break,
                Ok(None) => {}
                Err(_) => break,
            }
        }
        // Let the tail drain.
        for _ in 0..3 {
            t += 10;
            while let Ok(f) = rx_port.receive() {
                if let Ok(Some(len)) = rx.push(f.data(), t) {
                    delivered.push(rx.message()[..len].to_vec());
                }
                rx.poll_transmit();
            }
        }
    }
    delivered
}

/// Corrupted frames (a bit flip the CAN controller's own CRC missed, plus drops,
/// duplicates and reordering): a multi-frame message (CRC-32) is never delivered
/// wrong, in thousands of corrupted frames; a single frame is protected by its
/// CRC-8 only, so a corrupted frame that still reads as a single frame (a consecutive
/// frame whose sequence bit 7 flipped, say) passes with probability 1/256: the
/// measured rate of wrong single-frame payloads per corrupted frame stays below that
/// bound. Fixed seeds: the figures are reproducible.
#[test]
fn corruption_is_caught_by_the_crcs() {
    let mut corrupted = 0u64;
    let mut wrong_single = 0u64;
    let mut delivered_multi = 0u64;
    for seed in 0..3000u64 {
        // Messages of every size class, some multi-frame.
        let messages: Vec<Vec<u8>> = (0..6)
            .map(|k| {
                let len = [3usize, 6, 20, 90, 250, 700][k];
                (0..len)
                    .map(|i| (i as u64 * 31 + seed * 7 + k as u64) as u8)
                    .collect()
            })
            .collect();
        let bus = VirtualBus::new(FaultConfig::uniform(seed, 0.03));
        let mode = if seed % 2 == 0 {
            Mode::Stream
        } else {
            Mode::FlowControlled
        };
        let delivered = transfer_over(&bus, &messages, mode);
        corrupted += bus.stats().bit_flips;
        for d in &delivered {
            if messages.contains(d) {
                delivered_multi += u64::from(d.len() > protocol::transport::SF_MAX);
                continue;
            }
            assert!(
                d.len() <= protocol::transport::SF_MAX,
                "seed {seed}: a wrong multi-frame payload was delivered: {d:?}"
            );
            wrong_single += 1;
        }
    }
    println!(
        "{corrupted} corrupted frames, {wrong_single} wrong single-frame payloads, {delivered_multi} multi-frame messages delivered"
    );
    assert!(corrupted > 8_000, "{corrupted}");
    assert!(delivered_multi > 3_000, "{delivered_multi}");
    assert!(
        (wrong_single as f64) < corrupted as f64 / 256.0,
        "{wrong_single} of {corrupted}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    /// Lost, duplicated and reordered frames never make a wrong payload: every
    /// delivered message is one of those sent, in order. A duplicated single frame is
    /// delivered twice (it carries no sequence number; the messages that travel in
    /// single frames are idempotent), a multi-frame message at most once. (Corrupted
    /// frames: see `corruption_is_caught_by_the_crcs` below.)
    #[test]
    fn faulty_bus_delivers_exact_payloads_or_nothing(
        seed in any::<u64>(),
        p in 0.0f64..0.05,
        flow in any::<bool>(),
        messages in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 1..300), 1..8),
    ) {
        let bus = VirtualBus::new(FaultConfig {
            bit_flip: 0.0,
            ..FaultConfig::uniform(seed, p)
        });
        let mode = if flow { Mode::FlowControlled } else { Mode::Stream };
        let delivered = transfer_over(&bus, &messages, mode);
        let mut i = 0;
        let mut previous: Option<usize> = None;
        for d in &delivered {
            while i < messages.len() && &messages[i] != d {
                i += 1;
            }
            prop_assert!(i < messages.len(), "delivered a payload that was never sent: {:?}", d);
            if previous == Some(i) {
                prop_assert!(d.len() <= protocol::transport::SF_MAX, "multi-frame message delivered twice");
            }
            previous = Some(i);
        }
        if p == 0.0 {
            prop_assert_eq!(delivered, messages);
        }
    }
}
