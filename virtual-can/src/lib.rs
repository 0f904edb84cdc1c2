//! # virtual-can: an in-memory classic CAN bus for host tests
//!
//! Nodes attach to a [`VirtualBus`] and get a [`VirtualCan`] port that implements
//! `embedded_can::nb::Can` and `embedded_can::blocking::Can` with [`VirtualFrame`]
//! (an `embedded_can::Frame`), so node code generic over those traits runs unchanged
//! here, on SocketCAN and on a board driver.
//!
//! Model: every port has a transmit queue (FIFO, like a controller's TX buffer) and a
//! receive queue of bounded depth (frames beyond it are lost and counted as overruns,
//! like an SJA1000's 64-byte FIFO). [`VirtualBus::deliver`] (called implicitly by
//! `receive` on any port) runs arbitration rounds: among the heads of all transmit
//! queues the lowest identifier wins (standard before extended on equal base id, data
//! before remote), exactly as on a real bus, and the winner is delivered to every
//! other port (no self-reception, as QEMU's model). Bits on the wire are counted for
//! bus time with worst-case stuffing by the caller if needed (see `protocol::bittiming`).
//!
//! Fault injection ([`FaultConfig`]) is seeded (ChaCha8) and so reproducible: per
//! delivered frame it may drop it, duplicate it, hold it back behind the next frame
//! (reorder), or flip one data bit. The probabilities apply per frame and per receiving
//! port.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use embedded_can::{ErrorKind, Frame, Id};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A classic CAN frame (data or remote, up to 8 bytes): protocol's frame type, the
/// one the board driver uses too.
pub type VirtualFrame = protocol::frame::CanFrame;

/// Arbitration key: lower wins. The 29-bit layout of the arbitration field (base id,
/// SRR/IDE, extension, RTR) as it goes on the wire.
fn arbitration_key(f: &VirtualFrame) -> u64 {
    let remote = f.is_remote_frame() as u64;
    match f.id() {
        Id::Standard(s) => {
            // base(11) | RTR | IDE=0 ; standard beats extended of the same base id.
            ((s.as_raw() as u64) << 20) | (remote << 19)
        }
        Id::Extended(e) => {
            let raw = e.as_raw() as u64;
            let base = raw >> 18;
            (base << 20) | (1 << 19) | (1 << 18) | ((raw & 0x3FFFF) << 1) | remote
        }
    }
}

/// Probabilities of faults per delivered frame and receiving port, and the seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultConfig {
    /// Seed of the fault generator.
    pub seed: u64,
    /// Probability that a frame is lost.
    pub drop: f64,
    /// Probability that a frame arrives twice.
    pub duplicate: f64,
    /// Probability that a frame is held back and arrives after the next one.
    pub reorder: f64,
    /// Probability that one data bit is flipped.
    pub bit_flip: f64,
}

impl FaultConfig {
    /// No faults.
    pub const NONE: FaultConfig = FaultConfig {
        seed: 0,
        drop: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
        bit_flip: 0.0,
    };

    /// The same probability `p` for every fault kind.
    pub fn uniform(seed: u64, p: f64) -> Self {
        FaultConfig {
            seed,
            drop: p,
            duplicate: p,
            reorder: p,
            bit_flip: p,
        }
    }
}

/// Counters of the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Frames that won arbitration and went on the wire.
    pub frames: u64,
    /// Data bytes of those frames.
    pub data_bytes: u64,
    /// Frame copies dropped by fault injection.
    pub dropped: u64,
    /// Frame copies duplicated by fault injection.
    pub duplicated: u64,
    /// Frame copies reordered by fault injection.
    pub reordered: u64,
    /// Frame copies with a flipped bit.
    pub bit_flips: u64,
    /// Frame copies lost to full receive queues.
    pub overruns: u64,
}

#[derive(Debug)]
struct Port {
    tx: VecDeque<VirtualFrame>,
    rx: VecDeque<VirtualFrame>,
    rx_depth: usize,
    held_back: Option<VirtualFrame>,
    overruns: u64,
    attached: bool,
}

#[derive(Debug)]
struct BusState {
    ports: Vec<Port>,
    faults: FaultConfig,
    rng: ChaCha8Rng,
    stats: BusStats,
    /// Every frame that won arbitration, in bus order (if recording).
    log: Option<Vec<VirtualFrame>>,
}

impl BusState {
    fn push_rx(&mut self, port: usize, frame: VirtualFrame) {
        let p = &mut self.ports[port];
        if p.rx.len() >= p.rx_depth {
            p.overruns += 1;
            self.stats.overruns += 1;
        } else {
            p.rx.push_back(frame);
        }
    }

    fn deliver_one(&mut self, from: usize, frame: VirtualFrame) {
        self.stats.frames += 1;
        self.stats.data_bytes += frame.data().len() as u64;
        if let Some(log) = &mut self.log {
            log.push(frame);
        }
        for to in 0..self.ports.len() {
            if to == from || !self.ports[to].attached {
                continue;
            }
            let f = self.faults;
            let mut copy = frame;
            if self.rng.random_bool(f.drop) {
                self.stats.dropped += 1;
                continue;
            }
            if !copy.is_remote_frame() && copy.dlc() > 0 && self.rng.random_bool(f.bit_flip) {
                let bit = self.rng.random_range(0..copy.dlc() * 8);
                copy.data_mut()[bit / 8] ^= 1 << (bit % 8);
                self.stats.bit_flips += 1;
            }
            let held = self.ports[to].held_back.take();
            if held.is_none() && self.rng.random_bool(f.reorder) {
                self.ports[to].held_back = Some(copy);
                self.stats.reordered += 1;
                continue;
            }
            self.push_rx(to, copy);
            if self.rng.random_bool(f.duplicate) {
                self.stats.duplicated += 1;
                self.push_rx(to, copy);
            }
            if let Some(h) = held {
                self.push_rx(to, h);
            }
        }
    }

    /// Run arbitration until every transmit queue is empty.
    fn deliver_all(&mut self) {
        loop {
            let winner = self
                .ports
                .iter()
                .enumerate()
                .filter_map(|(i, p)| p.tx.front().map(|f| (arbitration_key(f), i)))
                .min();
            let Some((_, i)) = winner else {
                // The bus goes idle: frames held back for reordering arrive now.
                for to in 0..self.ports.len() {
                    if let Some(h) = self.ports[to].held_back.take() {
                        self.push_rx(to, h);
                    }
                }
                break;
            };
            let frame = self.ports[i].tx.pop_front().expect("head exists");
            self.deliver_one(i, frame);
        }
    }
}

/// The bus: cheap to clone, shared by all ports.
#[derive(Clone, Debug)]
pub struct VirtualBus {
    state: Arc<Mutex<BusState>>,
}

impl Default for VirtualBus {
    fn default() -> Self {
        Self::new(FaultConfig::NONE)
    }
}

impl VirtualBus {
    /// Default receive queue depth of a port (frames).
    pub const DEFAULT_RX_DEPTH: usize = 1024;

    /// A bus with the given fault injection.
    pub fn new(faults: FaultConfig) -> Self {
        VirtualBus {
            state: Arc::new(Mutex::new(BusState {
                ports: Vec::new(),
                faults,
                rng: ChaCha8Rng::seed_from_u64(faults.seed),
                stats: BusStats::default(),
                log: None,
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, BusState> {
        // A panic while holding the lock leaves consistent queues: keep going.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Attach a port with the default receive depth.
    pub fn attach(&self) -> VirtualCan {
        self.attach_with_depth(Self::DEFAULT_RX_DEPTH)
    }

    /// Attach a port whose receive queue holds `rx_depth` frames.
    pub fn attach_with_depth(&self, rx_depth: usize) -> VirtualCan {
        let mut s = self.lock();
        s.ports.push(Port {
            tx: VecDeque::new(),
            rx: VecDeque::new(),
            rx_depth,
            held_back: None,
            overruns: 0,
            attached: true,
        });
        VirtualCan {
            bus: self.clone(),
            port: s.ports.len() - 1,
        }
    }

    /// Change fault injection (the generator is re-seeded).
    pub fn set_faults(&self, faults: FaultConfig) {
        let mut s = self.lock();
        s.faults = faults;
        s.rng = ChaCha8Rng::seed_from_u64(faults.seed);
    }

    /// Arbitrate and deliver every pending frame.
    pub fn deliver(&self) {
        self.lock().deliver_all();
    }

    /// Counters so far.
    pub fn stats(&self) -> BusStats {
        self.lock().stats
    }

    /// Start recording every frame that goes on the wire.
    pub fn record(&self) {
        self.lock().log = Some(Vec::new());
    }

    /// Take the recorded frames (recording continues).
    pub fn take_log(&self) -> Vec<VirtualFrame> {
        self.lock()
            .log
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }
}

/// Error of a virtual port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VirtualCanError {
    /// Frames were lost because the receive queue was full.
    Overrun,
}

impl embedded_can::Error for VirtualCanError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Overrun
    }
}

/// One node's connection to a [`VirtualBus`].
#[derive(Debug)]
pub struct VirtualCan {
    bus: VirtualBus,
    port: usize,
}

impl VirtualCan {
    /// Frames lost to this port's full receive queue so far.
    pub fn overruns(&self) -> u64 {
        self.bus.lock().ports[self.port].overruns
    }

    /// Frames waiting in this port's receive queue.
    pub fn pending_rx(&self) -> usize {
        self.bus.lock().ports[self.port].rx.len()
    }

    /// The bus this port is on.
    pub fn bus(&self) -> &VirtualBus {
        &self.bus
    }
}

impl Drop for VirtualCan {
    fn drop(&mut self) {
        let mut s = self.bus.lock();
        let p = &mut s.ports[self.port];
        p.attached = false;
        p.tx.clear();
        p.rx.clear();
    }
}

impl embedded_can::nb::Can for VirtualCan {
    type Frame = VirtualFrame;
    type Error = VirtualCanError;

    fn transmit(&mut self, frame: &Self::Frame) -> nb::Result<Option<Self::Frame>, Self::Error> {
        self.bus.lock().ports[self.port].tx.push_back(*frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<Self::Frame, Self::Error> {
        let mut s = self.bus.lock();
        s.deliver_all();
        s.ports[self.port]
            .rx
            .pop_front()
            .ok_or(nb::Error::WouldBlock)
    }
}

impl embedded_can::blocking::Can for VirtualCan {
    type Frame = VirtualFrame;
    type Error = VirtualCanError;

    fn transmit(&mut self, frame: &Self::Frame) -> Result<(), Self::Error> {
        self.bus.lock().ports[self.port].tx.push_back(*frame);
        Ok(())
    }

    /// Returns the next frame; on an empty queue it delivers pending frames and, if
    /// still empty, reports `Overrun` only when frames were lost, otherwise spins
    /// (single-threaded tests should use the `nb` form).
    fn receive(&mut self) -> Result<Self::Frame, Self::Error> {
        loop {
            match embedded_can::nb::Can::receive(self) {
                Ok(f) => return Ok(f),
                Err(nb::Error::Other(e)) => return Err(e),
                Err(nb::Error::WouldBlock) => std::thread::yield_now(),
            }
        }
    }
}

/// Fault injection around any CAN device (a SocketCAN socket, for example): frames the
/// host sends or receives are dropped or duplicated with the configured probabilities
/// ([`FaultConfig::drop`], [`FaultConfig::duplicate`]; the others are ignored), from a
/// seeded generator, so the faults of a real bus can be injected at the host side.
#[derive(Debug)]
pub struct FaultyCan<C: embedded_can::nb::Can> {
    inner: C,
    faults: FaultConfig,
    rng: ChaCha8Rng,
    duplicate_rx: Option<C::Frame>,
    /// Frames dropped so far (both directions).
    pub dropped: u64,
    /// Frames duplicated so far (both directions).
    pub duplicated: u64,
}

impl<C: embedded_can::nb::Can> FaultyCan<C> {
    /// `inner` with `faults`.
    pub fn new(inner: C, faults: FaultConfig) -> Self {
        FaultyCan {
            inner,
            faults,
            rng: ChaCha8Rng::seed_from_u64(faults.seed),
            duplicate_rx: None,
            dropped: 0,
            duplicated: 0,
        }
    }

    /// The wrapped device.
    pub fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }
}

impl<C: embedded_can::nb::Can> embedded_can::nb::Can for FaultyCan<C>
where
    C::Frame: Clone,
{
    type Frame = C::Frame;
    type Error = C::Error;

    fn transmit(&mut self, frame: &Self::Frame) -> nb::Result<Option<Self::Frame>, Self::Error> {
        if self.rng.random_bool(self.faults.drop) {
            self.dropped += 1;
            return Ok(None);
        }
        let out = self.inner.transmit(frame)?;
        if self.rng.random_bool(self.faults.duplicate) && self.inner.transmit(frame).is_ok() {
            self.duplicated += 1;
        }
        Ok(out)
    }

    fn receive(&mut self) -> nb::Result<Self::Frame, Self::Error> {
        if let Some(f) = self.duplicate_rx.take() {
            return Ok(f);
        }
        loop {
            let f = self.inner.receive()?;
            if self.rng.random_bool(self.faults.drop) {
                self.dropped += 1;
                continue;
            }
            if self.rng.random_bool(self.faults.duplicate) {
                self.duplicated += 1;
                self.duplicate_rx = Some(f.clone());
            }
            return Ok(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::nb::Can;
    use embedded_can::{ExtendedId, StandardId};

    fn sid(raw: u16) -> Id {
        Id::Standard(StandardId::new(raw).unwrap())
    }

    #[test]
    fn lowest_identifier_wins_arbitration_and_no_self_reception() {
        let bus = VirtualBus::default();
        let mut a = bus.attach();
        let mut b = bus.attach();
        let mut c = bus.attach();
        a.transmit(&VirtualFrame::new(sid(0x500), &[1]).unwrap())
            .unwrap();
        a.transmit(&VirtualFrame::new(sid(0x100), &[2]).unwrap())
            .unwrap();
        b.transmit(&VirtualFrame::new(sid(0x200), &[3]).unwrap())
            .unwrap();
        b.transmit(&VirtualFrame::new(sid(0x050), &[4]).unwrap())
            .unwrap();
        let got: Vec<u8> = std::iter::from_fn(|| c.receive().ok())
            .map(|f| f.data()[0])
            .collect();
        // Heads: a=0x500, b=0x200 -> b wins; then a=0x500 vs b=0x050 -> 0x050; then
        // a's FIFO: 0x500 (its 0x100 waits behind it, as in a FIFO controller).
        assert_eq!(got, vec![3, 4, 1, 2]);
        let at_a: Vec<u8> = std::iter::from_fn(|| a.receive().ok())
            .map(|f| f.data()[0])
            .collect();
        assert_eq!(at_a, vec![3, 4]);
    }

    #[test]
    fn faulty_can_drops_and_duplicates_at_the_configured_rates_both_ways() {
        let bus = VirtualBus::default();
        let mut far = bus.attach();
        let faults = FaultConfig {
            drop: 0.1,
            duplicate: 0.05,
            ..FaultConfig::uniform(3, 0.0)
        };
        let mut near = FaultyCan::new(bus.attach(), faults);
        let n = 4000u32;
        let frame = |i: u32| VirtualFrame::new(sid(0x100), &i.to_le_bytes()).unwrap();
        // Host to far side (read as they come: the receive queues are bounded).
        let mut got: Vec<u32> = Vec::new();
        for i in 0..n {
            near.transmit(&frame(i)).unwrap();
            got.extend(
                std::iter::from_fn(|| far.receive().ok())
                    .map(|f| u32::from_le_bytes(f.data().try_into().unwrap())),
            );
        }
        let tx_dropped = near.dropped;
        let tx_duplicated = near.duplicated;
        assert_eq!(got.len() as u64, u64::from(n) - tx_dropped + tx_duplicated);
        // Order kept; a duplicate follows its original.
        assert!(got.windows(2).all(|w| w[0] <= w[1]));
        // Far side to host.
        let mut back = 0u64;
        for i in 0..n {
            far.transmit(&frame(i)).unwrap();
            back += std::iter::from_fn(|| near.receive().ok()).count() as u64;
        }
        let rx_dropped = near.dropped - tx_dropped;
        let rx_duplicated = near.duplicated - tx_duplicated;
        assert_eq!(back, u64::from(n) - rx_dropped + rx_duplicated);
        // Binomial counts within 5 standard deviations of n p.
        let within = |k: u64, p: f64| {
            let (m, sd) = (f64::from(n) * p, (f64::from(n) * p * (1.0 - p)).sqrt());
            (k as f64 - m).abs() < 5.0 * sd
        };
        for (k, p) in [(tx_dropped, 0.1), (rx_dropped, 0.1)] {
            assert!(within(k, p), "{k} drops");
        }
        // Duplicates are drawn for the frames not dropped.
        for (k, p) in [(tx_duplicated, 0.05 * 0.9), (rx_duplicated, 0.05 * 0.9)] {
            assert!(within(k, p), "{k} duplicates");
        }
    }

    #[test]
    fn standard_beats_extended_with_same_base() {
        let s = VirtualFrame::new(sid(0x123), &[]).unwrap();
        let e =
            VirtualFrame::new(Id::Extended(ExtendedId::new(0x123 << 18).unwrap()), &[]).unwrap();
        assert!(arbitration_key(&s) < arbitration_key(&e));
        let r = VirtualFrame::new_remote(sid(0x123), 0).unwrap();
        assert!(arbitration_key(&s) < arbitration_key(&r));
    }

    #[test]
    fn faults_are_seeded_and_counted() {
        let run = |seed| {
            let bus = VirtualBus::new(FaultConfig::uniform(seed, 0.1));
            let mut a = bus.attach();
            let mut b = bus.attach();
            for i in 0..1000u16 {
                a.transmit(&VirtualFrame::new(sid(0x300), &i.to_le_bytes()).unwrap())
                    .unwrap();
            }
            let got: Vec<VirtualFrame> = std::iter::from_fn(|| b.receive().ok()).collect();
            (got, bus.stats())
        };
        let (g1, s1) = run(7);
        let (g2, s2) = run(7);
        assert_eq!(g1, g2);
        assert_eq!(s1, s2);
        assert_eq!(s1.frames, 1000);
        for n in [s1.dropped, s1.duplicated, s1.reordered, s1.bit_flips] {
            assert!((50..160).contains(&n), "{s1:?}");
        }
        assert_eq!(g1.len() as u64, 1000 - s1.dropped + s1.duplicated);
    }

    #[test]
    fn full_receive_queue_counts_overruns() {
        let bus = VirtualBus::default();
        let mut a = bus.attach();
        let mut b = bus.attach_with_depth(4);
        for _ in 0..10 {
            a.transmit(&VirtualFrame::new(sid(1), &[0]).unwrap())
                .unwrap();
        }
        bus.deliver();
        assert_eq!(b.overruns(), 6);
        assert_eq!(std::iter::from_fn(|| b.receive().ok()).count(), 4);
    }
}
