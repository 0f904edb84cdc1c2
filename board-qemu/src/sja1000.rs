//! NXP SJA1000 CAN controller in PeliCAN mode, as on the Kvaser PCIcan (`kvaser_pci`,
//! PCI 10e8:8406, BAR1 = SJA1000 registers in I/O space).
//!
//! Polled: the controller's interrupt enable register stays 0 (see the crate's
//! interrupt policy). Register access goes through [`Registers`], so the frame
//! encoding and status logic can be unit-tested with a mock register file.
//!
//! QEMU 7.2 model quirks handled here: single-filter mode builds the standard-id mask
//! wrongly, so the driver always uses dual-filter mode (MOD.AFM = 0); filters are written
//! in reset mode *before* leaving reset; BTR0/BTR1/OCR are not stored; there is no
//! self-reception, no ACK/error frames and no bus-off.

use embedded_can::{ErrorKind, ExtendedId, Frame, Id, StandardId};
use protocol::frame::CanFrame;

/// PCI vendor id of Kvaser.
pub const KVASER_VENDOR_ID: u16 = 0x10E8;
/// PCI device id of the Kvaser PCIcan (kvaser_pci).
pub const KVASER_PCICAN_DEVICE_ID: u16 = 0x8406;

/// Register offsets (PeliCAN mode).
pub mod reg {
    /// Mode.
    pub const MOD: u8 = 0;
    /// Command.
    pub const CMR: u8 = 1;
    /// Status.
    pub const SR: u8 = 2;
    /// Interrupt (read clears).
    pub const IR: u8 = 3;
    /// Interrupt enable.
    pub const IER: u8 = 4;
    /// Bus timing 0.
    pub const BTR0: u8 = 6;
    /// Bus timing 1.
    pub const BTR1: u8 = 7;
    /// Output control.
    pub const OCR: u8 = 8;
    /// RX error counter.
    pub const RXERR: u8 = 14;
    /// TX error counter.
    pub const TXERR: u8 = 15;
    /// Frame information (operating mode) / ACR0 (reset mode).
    pub const FRAME: u8 = 16;
    /// Acceptance code 0 (reset mode).
    pub const ACR0: u8 = 16;
    /// Acceptance mask 0 (reset mode).
    pub const AMR0: u8 = 20;
    /// RX message counter.
    pub const RMC: u8 = 29;
    /// Clock divider.
    pub const CDR: u8 = 31;
}

const MOD_RM: u8 = 0x01;
const CMR_TR: u8 = 0x01;
const CMR_RRB: u8 = 0x04;
const CMR_CDO: u8 = 0x08;
const SR_RBS: u8 = 0x01;
const SR_DOS: u8 = 0x02;
const SR_TBS: u8 = 0x04;
const SR_TCS: u8 = 0x08;
const SR_ES: u8 = 0x40;
const SR_BS: u8 = 0x80;
const CDR_PELICAN: u8 = 0x80;
const CDR_CBP: u8 = 0x40;
const FI_FF: u8 = 0x80;
const FI_RTR: u8 = 0x40;

/// Byte-wide access to the controller's 32 registers.
pub trait Registers {
    /// Reads register `offset` (0..32).
    fn read(&mut self, offset: u8) -> u8;
    /// Writes register `offset` (0..32).
    fn write(&mut self, offset: u8, value: u8);
}

/// Registers in x86 I/O space at `base` (BAR1 of the kvaser_pci).
#[derive(Debug, Clone, Copy)]
pub struct PortRegisters {
    /// I/O port of register 0.
    pub base: u16,
}

impl Registers for PortRegisters {
    fn read(&mut self, offset: u8) -> u8 {
        crate::port::inb(self.base + u16::from(offset))
    }
    fn write(&mut self, offset: u8, value: u8) {
        crate::port::outb(self.base + u16::from(offset), value)
    }
}

/// Dual-filter acceptance configuration: raw ACR0..3 / AMR0..3 (a mask bit of 1 means
/// "don't care"). See the SJA1000 data sheet, "dual filter mode".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AcceptanceFilter {
    /// Acceptance code registers ACR0..ACR3.
    pub code: [u8; 4],
    /// Acceptance mask registers AMR0..AMR3 (1 = don't care).
    pub mask: [u8; 4],
}

impl AcceptanceFilter {
    /// Accept every frame (ACR = 0, AMR = 0xFF, as Linux does).
    pub const ACCEPT_ALL: AcceptanceFilter = AcceptanceFilter {
        code: [0; 4],
        mask: [0xFF; 4],
    };

    /// Two standard-id filters (`id & !dont_care` must match; RTR and data bytes are
    /// don't care). Filter 1 uses ACR0 and ACR1 bits 7..4, filter 2 ACR2 and ACR3 bits 7..4.
    pub fn dual_standard(
        id1: StandardId,
        dont_care1: u16,
        id2: StandardId,
        dont_care2: u16,
    ) -> Self {
        let enc = |id: u16, dc: u16| -> (u8, u8, u8, u8) {
            let dc = dc & 0x7FF;
            (
                (id >> 3) as u8,
                ((id & 7) << 5) as u8,
                (dc >> 3) as u8,
                // ID2..0 mask in bits 7..5, RTR bit 4 and low nibble don't care.
                (((dc & 7) << 5) as u8) | 0x1F,
            )
        };
        let (c0, c1, m0, m1) = enc(id1.as_raw(), dont_care1);
        let (c2, c3, m2, m3) = enc(id2.as_raw(), dont_care2);
        AcceptanceFilter {
            code: [c0, c1, c2, c3],
            mask: [m0, m1, m2, m3],
        }
    }
}

/// Controller configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Acceptance filters (dual-filter mode).
    pub filter: AcceptanceFilter,
    /// BTR0 (1 Mbit/s at 16 MHz: 0x00; QEMU ignores it).
    pub btr0: u8,
    /// BTR1 (1 Mbit/s at 16 MHz: 0x14; QEMU ignores it).
    pub btr1: u8,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            filter: AcceptanceFilter::ACCEPT_ALL,
            btr0: 0x00,
            btr1: 0x14,
        }
    }
}

/// Driver errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// The controller did not enter or leave reset mode.
    ModeTimeout,
    /// A received frame was lost (data overrun); reported once per overrun event.
    Overrun,
    /// The controller is bus-off.
    BusOff,
    /// A received frame had an impossible DLC or id (reported, frame dropped).
    InvalidFrame,
}

impl embedded_can::Error for Error {
    fn kind(&self) -> ErrorKind {
        match self {
            Error::Overrun => ErrorKind::Overrun,
            Error::BusOff | Error::ModeTimeout | Error::InvalidFrame => ErrorKind::Other,
        }
    }
}

/// Driver status and counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Status {
    /// Frames handed to the controller for transmission.
    pub tx_frames: u32,
    /// Frames read from the controller.
    pub rx_frames: u32,
    /// Data overrun events seen (each may have lost one or more frames).
    pub rx_overruns: u32,
    /// Received frames dropped as invalid.
    pub rx_invalid: u32,
    /// Transmit attempts refused because the TX buffer was busy.
    pub tx_busy: u32,
    /// RX error counter (RXERR register) at the last [`Sja1000::status`] call.
    pub rx_error_counter: u8,
    /// TX error counter (TXERR register) at the last [`Sja1000::status`] call.
    pub tx_error_counter: u8,
    /// Raw status register at the last [`Sja1000::status`] call.
    pub status_register: u8,
    /// Error status bit (an error counter reached the warning limit).
    pub error_warning: bool,
    /// Bus-off.
    pub bus_off: bool,
    /// Bus-off events: times a `status()` or `transmit` found the controller
    /// bus-off and still in reset mode, and started its recovery.
    pub bus_off_recoveries: u32,
}

/// SJA1000 PeliCAN driver, polled.
#[derive(Debug)]
pub struct Sja1000<R: Registers> {
    regs: R,
    status: Status,
    config: Config,
}

impl<R: Registers> Sja1000<R> {
    /// Resets and configures the controller, then leaves reset mode (filters first: QEMU
    /// refreshes them only then).
    pub fn new(mut regs: R, config: &Config) -> Result<Self, Error> {
        configure(&mut regs, config)?;
        Ok(Sja1000 {
            regs,
            status: Status::default(),
            config: *config,
        })
    }

    /// Resets and reconfigures the controller (counters are kept). Also the way out of
    /// QEMU 7.2's RX FIFO corruption after RTR frames with DLC > 0 (see the README).
    pub fn reset(&mut self) -> Result<(), Error> {
        configure(&mut self.regs, &self.config)
    }

    /// Reads the error counters and status register, returns a snapshot of the counters.
    /// A bus-off found here starts the recovery ([`Self::recover_from_bus_off`]).
    pub fn status(&mut self) -> Status {
        let sr = self.regs.read(reg::SR);
        self.status.status_register = sr;
        self.status.error_warning = sr & SR_ES != 0;
        self.status.bus_off = sr & SR_BS != 0;
        self.status.rx_error_counter = self.regs.read(reg::RXERR);
        self.status.tx_error_counter = self.regs.read(reg::TXERR);
        if self.status.bus_off {
            self.recover_from_bus_off();
        }
        self.status
    }

    /// Bus-off puts the controller in reset mode; leaving it starts the recovery the
    /// CAN standard prescribes (128 times 11 recessive bits, then the error counters
    /// restart at 0 and the controller sends again). The node above has latched the
    /// bus fault; a recovered bus carries its heartbeat again. Acts (and counts) only
    /// while the controller is still in reset mode: once the recovery runs, polls
    /// until it ends leave it alone.
    pub fn recover_from_bus_off(&mut self) {
        if self.regs.read(reg::MOD) & MOD_RM == 0 {
            return;
        }
        self.status.bus_off_recoveries = self.status.bus_off_recoveries.wrapping_add(1);
        self.regs.write(reg::MOD, 0x00);
    }

    /// Counters without touching the hardware.
    pub fn counters(&self) -> Status {
        self.status
    }

    /// Whether no transmission is pending (the last one completed): a reset now loses
    /// no outgoing frame.
    pub fn tx_idle(&mut self) -> bool {
        self.regs.read(reg::SR) & SR_TCS != 0
    }

    /// Gives the register access back.
    pub fn free(self) -> R {
        self.regs
    }

    fn write_frame(&mut self, frame: &CanFrame) {
        let dlc = (frame.dlc() as u8) & 0x0F;
        let mut fi = dlc;
        if frame.is_remote_frame() {
            fi |= FI_RTR;
        }
        let data_at = match frame.id() {
            Id::Standard(id) => {
                let raw = id.as_raw();
                self.regs.write(reg::FRAME, fi);
                self.regs.write(17, (raw >> 3) as u8);
                self.regs.write(18, ((raw & 7) << 5) as u8);
                19
            }
            Id::Extended(id) => {
                let raw = id.as_raw() << 3;
                self.regs.write(reg::FRAME, fi | FI_FF);
                self.regs.write(17, (raw >> 24) as u8);
                self.regs.write(18, (raw >> 16) as u8);
                self.regs.write(19, (raw >> 8) as u8);
                self.regs.write(20, raw as u8);
                21
            }
        };
        for (i, b) in frame.data().iter().enumerate() {
            self.regs.write(data_at + i as u8, *b);
        }
    }

    fn read_frame(&mut self) -> Option<CanFrame> {
        let fi = self.regs.read(reg::FRAME);
        let dlc = usize::from(fi & 0x0F).min(8); // DLC 9..15 means 8 bytes
        let remote = fi & FI_RTR != 0;
        let (id, data_at): (Id, u8) = if fi & FI_FF != 0 {
            let raw = (u32::from(self.regs.read(17)) << 24)
                | (u32::from(self.regs.read(18)) << 16)
                | (u32::from(self.regs.read(19)) << 8)
                | u32::from(self.regs.read(20));
            (ExtendedId::new(raw >> 3)?.into(), 21)
        } else {
            let raw = (u16::from(self.regs.read(17)) << 3) | (u16::from(self.regs.read(18)) >> 5);
            (StandardId::new(raw)?.into(), 19)
        };
        if remote {
            return CanFrame::new_remote(id, dlc);
        }
        let mut data = [0u8; 8];
        for (i, b) in data.iter_mut().enumerate().take(dlc) {
            *b = self.regs.read(data_at + i as u8);
        }
        CanFrame::new(id, &data[..dlc])
    }
}

/// Reset mode, configuration, filters, then operating mode (MOD = 0, dual filter).
fn configure<R: Registers>(regs: &mut R, config: &Config) -> Result<(), Error> {
    enter_reset(regs)?;
    regs.write(reg::CDR, CDR_PELICAN | CDR_CBP);
    regs.write(reg::IER, 0x00);
    regs.write(reg::BTR0, config.btr0);
    regs.write(reg::BTR1, config.btr1);
    regs.write(reg::OCR, 0xDA);
    for i in 0..4 {
        regs.write(reg::ACR0 + i, config.filter.code[usize::from(i)]);
        regs.write(reg::AMR0 + i, config.filter.mask[usize::from(i)]);
    }
    // Discard anything stale.
    let _ = regs.read(reg::IR);
    regs.write(reg::CMR, CMR_CDO);
    // MOD = 0: operating mode, dual filter, no listen-only/self-test.
    let mut left = false;
    for _ in 0..1000 {
        regs.write(reg::MOD, 0x00);
        if regs.read(reg::MOD) & MOD_RM == 0 {
            left = true;
            break;
        }
    }
    if !left {
        return Err(Error::ModeTimeout);
    }
    Ok(())
}

fn enter_reset<R: Registers>(regs: &mut R) -> Result<(), Error> {
    for _ in 0..1000 {
        regs.write(reg::MOD, MOD_RM);
        if regs.read(reg::MOD) & MOD_RM != 0 {
            return Ok(());
        }
    }
    Err(Error::ModeTimeout)
}

impl<R: Registers> embedded_can::nb::Can for Sja1000<R> {
    type Frame = CanFrame;
    type Error = Error;

    /// Queues `frame` if the single TX buffer is free. Never replaces a pending frame
    /// (always returns `Ok(None)` on success).
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Error> {
        let sr = self.regs.read(reg::SR);
        if sr & SR_BS != 0 {
            self.recover_from_bus_off();
            return Err(nb::Error::Other(Error::BusOff));
        }
        if sr & SR_TBS == 0 {
            self.status.tx_busy = self.status.tx_busy.wrapping_add(1);
            return Err(nb::Error::WouldBlock);
        }
        self.write_frame(frame);
        self.regs.write(reg::CMR, CMR_TR);
        self.status.tx_frames = self.status.tx_frames.wrapping_add(1);
        Ok(None)
    }

    /// Returns the next received frame. A data overrun is reported once as
    /// `Err(Other(Error::Overrun))` (and counted); frames still in the FIFO follow.
    fn receive(&mut self) -> nb::Result<CanFrame, Error> {
        let sr = self.regs.read(reg::SR);
        if sr & SR_DOS != 0 {
            self.regs.write(reg::CMR, CMR_CDO);
            self.status.rx_overruns = self.status.rx_overruns.wrapping_add(1);
            return Err(nb::Error::Other(Error::Overrun));
        }
        if sr & SR_RBS == 0 {
            return Err(nb::Error::WouldBlock);
        }
        let frame = self.read_frame();
        self.regs.write(reg::CMR, CMR_RRB);
        match frame {
            Some(f) => {
                self.status.rx_frames = self.status.rx_frames.wrapping_add(1);
                Ok(f)
            }
            None => {
                self.status.rx_invalid = self.status.rx_invalid.wrapping_add(1);
                Err(nb::Error::Other(Error::InvalidFrame))
            }
        }
    }
}

impl<R: Registers> embedded_can::blocking::Can for Sja1000<R> {
    type Frame = CanFrame;
    type Error = Error;

    fn transmit(&mut self, frame: &CanFrame) -> Result<(), Error> {
        nb::block!(embedded_can::nb::Can::transmit(self, frame)).map(|_| ())
    }

    fn receive(&mut self) -> Result<CanFrame, Error> {
        nb::block!(embedded_can::nb::Can::receive(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::nb::Can;

    /// A register file that records writes and serves a queued RX frame.
    #[derive(Default)]
    struct Mock {
        regs: [u8; 32],
        writes: std::vec::Vec<(u8, u8)>,
        rx: Option<[u8; 13]>,
    }

    impl Registers for Mock {
        fn read(&mut self, offset: u8) -> u8 {
            match offset {
                reg::SR => {
                    let mut sr = self.regs[2] | SR_TBS;
                    if self.rx.is_some() {
                        sr |= SR_RBS;
                    }
                    sr
                }
                16..=28 => self.rx.map_or(0, |f| f[usize::from(offset - 16)]),
                _ => self.regs[usize::from(offset)],
            }
        }
        fn write(&mut self, offset: u8, value: u8) {
            self.writes.push((offset, value));
            match offset {
                reg::CMR if value & CMR_RRB != 0 => self.rx = None,
                reg::CMR if value & CMR_CDO != 0 => self.regs[2] &= !SR_DOS,
                reg::CMR => {}
                _ => self.regs[usize::from(offset)] = value,
            }
        }
    }

    fn driver() -> Sja1000<Mock> {
        Sja1000::new(Mock::default(), &Config::default()).expect("init")
    }

    #[test]
    fn init_writes_filters_before_leaving_reset() {
        let d = driver();
        let w = d.free().writes;
        let last_mod = w
            .iter()
            .rposition(|&(o, v)| o == reg::MOD && v == 0)
            .expect("MOD=0");
        let amr3 = w
            .iter()
            .position(|&(o, v)| o == reg::AMR0 + 3 && v == 0xFF)
            .expect("AMR3");
        assert!(amr3 < last_mod);
        assert!(w.contains(&(reg::CDR, CDR_PELICAN | CDR_CBP)));
    }

    #[test]
    fn bus_off_is_reported_and_the_recovery_started() {
        let mut d = driver();
        // The controller went bus-off: status bit, reset mode, TX error counter 255.
        d.regs.regs[usize::from(reg::SR)] |= SR_BS | SR_ES;
        d.regs.regs[usize::from(reg::MOD)] = MOD_RM;
        d.regs.regs[usize::from(reg::TXERR)] = 255;
        d.regs.writes.clear();
        let f = CanFrame::new_standard(0x191, &[0]).unwrap();
        assert!(matches!(
            d.transmit(&f),
            Err(nb::Error::Other(Error::BusOff))
        ));
        assert_eq!(
            d.regs.writes,
            [(reg::MOD, 0x00)],
            "recovery: leave reset mode"
        );
        // Polled while the recovery runs (still bus-off, out of reset mode): one
        // event, no second write.
        let s = d.status();
        assert!(s.bus_off && s.error_warning);
        assert_eq!(s.tx_error_counter, 255);
        assert_eq!(s.bus_off_recoveries, 1);
        assert_eq!(d.regs.writes, [(reg::MOD, 0x00)]);
        // A second bus-off is a second event.
        d.regs.regs[usize::from(reg::MOD)] = MOD_RM;
        assert_eq!(d.status().bus_off_recoveries, 2);
        // Recovered: the controller sends again.
        d.regs.regs[usize::from(reg::SR)] &= !(SR_BS | SR_ES);
        d.regs.regs[usize::from(reg::TXERR)] = 0;
        assert!(d.transmit(&f).is_ok());
        assert!(!d.status().bus_off);
    }

    #[test]
    fn standard_frame_encoding() {
        let mut d = driver();
        let f = CanFrame::new_standard(0x711, &[0x05]).unwrap();
        d.transmit(&f).unwrap();
        let r = &d.regs.regs;
        assert_eq!(r[16], 0x01);
        assert_eq!(r[17], (0x711u16 >> 3) as u8);
        assert_eq!(r[18], ((0x711u16 & 7) << 5) as u8);
        assert_eq!(r[19], 0x05);
    }

    #[test]
    fn extended_frame_round_trip() {
        let mut d = driver();
        let f = CanFrame::new_extended(0x1ABC_DEF1, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        d.transmit(&f).unwrap();
        let mut rx = [0u8; 13];
        rx.copy_from_slice(&d.regs.regs[16..29]);
        d.regs.rx = Some(rx);
        assert_eq!(d.receive().unwrap(), f);
        assert!(matches!(d.receive(), Err(nb::Error::WouldBlock)));
    }

    #[test]
    fn remote_and_long_dlc() {
        let mut d = driver();
        // Standard RTR, DLC 3.
        d.regs.rx = Some([FI_RTR | 3, 0x20, 0x20, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        let f = d.receive().unwrap();
        assert!(f.is_remote_frame());
        assert_eq!(f.dlc(), 3);
        assert_eq!(f.raw_id(), 0x101);
        // DLC 15 on the wire means 8 bytes.
        d.regs.rx = Some([0x0F, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 0, 0]);
        assert_eq!(d.receive().unwrap().data(), &[1, 2, 3, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn overrun_reported_once_and_counted() {
        let mut d = driver();
        d.regs.regs[2] |= SR_DOS;
        assert!(matches!(d.receive(), Err(nb::Error::Other(Error::Overrun))));
        assert!(matches!(d.receive(), Err(nb::Error::WouldBlock)));
        assert_eq!(d.counters().rx_overruns, 1);
    }

    #[test]
    fn stuck_reset_mode_is_a_typed_error() {
        /// A controller whose MOD register always reads 0: it never enters reset mode.
        struct Stuck;
        impl Registers for Stuck {
            fn read(&mut self, _: u8) -> u8 {
                0
            }
            fn write(&mut self, _: u8, _: u8) {}
        }
        // Init must fail with a typed error, not hang.
        assert_eq!(
            Sja1000::new(Stuck, &Config::default()).err(),
            Some(Error::ModeTimeout)
        );
    }

    #[test]
    fn busy_tx_would_block_and_is_counted() {
        let mut d = driver();
        d.regs.regs[2] = 0;
        struct NoTbs(Mock);
        impl Registers for NoTbs {
            fn read(&mut self, o: u8) -> u8 {
                if o == reg::SR { 0 } else { self.0.read(o) }
            }
            fn write(&mut self, o: u8, v: u8) {
                self.0.write(o, v)
            }
        }
        let mut d = Sja1000::new(NoTbs(d.free()), &Config::default()).expect("init");
        let f = CanFrame::new_standard(0x100, &[1]).unwrap();
        assert!(matches!(d.transmit(&f), Err(nb::Error::WouldBlock)));
        assert_eq!(d.counters().tx_busy, 1);
        assert_eq!(d.counters().tx_frames, 0);
    }

    #[test]
    fn dual_standard_filter_layout() {
        let f = AcceptanceFilter::dual_standard(
            StandardId::new(0x611).unwrap(),
            0,
            StandardId::new(0x700).unwrap(),
            0x7F,
        );
        assert_eq!(f.code[0], (0x611u16 >> 3) as u8);
        assert_eq!(f.mask[0], 0);
        assert_eq!(f.mask[1], 0x1F);
        assert_eq!(f.mask[2], 0x0F);
    }
}
