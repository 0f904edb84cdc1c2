//! The board's emergency-stop button: the ACPI power button of the machine's PIIX4
//! power management function (PCI 8086:7113), read as the embedded-hal input pin of
//! the emergency-stop chain ([`EstopButton`], high = chain closed).
//!
//! Outside the board the button is pressed through QEMU's QMP `system_powerdown` (or
//! the monitor's `system_powerdown`); QEMU then sets `PWRBTN_STS` in `PM1_STS` when
//! `PWRBTN_EN` is set in `PM1_EN`. The button latches like a twist-to-release
//! mushroom button: a press opens the chain, the next press closes it again. The board
//! clears the status bit (write 1) at each press it takes and logs the chain's new
//! level on serial (board time), so a test sees when the board took the press.
//!
//! The status bit also raises the SCI (ISA IRQ 9); the board never takes it: both
//! 8259s are masked and the I/O APIC's redirection entries stay masked as at reset
//! (the crate's interrupt policy).

use crate::pci::{self, PciAddress};
use crate::port::{inw, outw};
use core::convert::Infallible;
use embedded_hal::digital::{ErrorType, InputPin};

/// PIIX4 power management function (PCI vendor, device).
pub const PIIX4_PM: (u16, u16) = (0x8086, 0x7113);
/// Configuration register PMBA: the power management I/O base (bits 15:6).
const PMBA: u8 = 0x40;
/// Configuration register PMREGMISC: bit 0 enables the power management I/O space.
const PMREGMISC: u8 = 0x80;
/// Where the board puts the I/O base when firmware left it unset.
pub const DEFAULT_PM_BASE: u16 = 0xB000;
/// `PM1_STS` (offset 0) and `PM1_EN` (offset 2): bit 8 is the power button.
const PM1_STS: u16 = 0x00;
const PM1_EN: u16 = 0x02;
const PWRBTN: u16 = 1 << 8;

/// The I/O base in a PMBA value, if the I/O space is enabled in PMREGMISC.
pub fn pm_base(pmba: u32, pmregmisc: u32) -> Option<u16> {
    let base = (pmba & 0xFFC0) as u16;
    (pmregmisc & 1 != 0 && base != 0).then_some(base)
}

/// The emergency-stop chain's input pin on the power button.
#[derive(Debug)]
pub struct EstopButton {
    base: u16,
    open: bool,
}

impl EstopButton {
    /// The button on this machine's PIIX4, its I/O space enabled (at
    /// [`DEFAULT_PM_BASE`] when firmware left it off) and the button's event enabled;
    /// `None` on a machine without one (the chain then reads as the image's own
    /// simulated line).
    pub fn init() -> Option<Self> {
        let f: PciAddress = pci::find(PIIX4_PM.0, PIIX4_PM.1, 0)?;
        let base = match pm_base(f.read_u32(PMBA), f.read_u32(PMREGMISC)) {
            Some(b) => b,
            None => {
                f.write_u32(PMBA, u32::from(DEFAULT_PM_BASE) | 1);
                f.write_u32(PMREGMISC, f.read_u32(PMREGMISC) | 1);
                pm_base(f.read_u32(PMBA), f.read_u32(PMREGMISC))?
            }
        };
        // A press before the board was up does not count.
        outw(base + PM1_STS, PWRBTN);
        outw(base + PM1_EN, inw(base + PM1_EN) | PWRBTN);
        Some(EstopButton { base, open: false })
    }

    /// Take a press, if there was one: it toggles the chain.
    fn poll(&mut self) {
        if inw(self.base + PM1_STS) & PWRBTN != 0 {
            outw(self.base + PM1_STS, PWRBTN);
            self.open = !self.open;
            crate::println!(
                "estop: chain {} at {} us (power button)",
                if self.open { "open" } else { "closed" },
                crate::time::now_us()
            );
        }
    }
}

impl ErrorType for EstopButton {
    type Error = Infallible;
}

impl InputPin for EstopButton {
    /// High: the chain is closed.
    fn is_high(&mut self) -> Result<bool, Infallible> {
        self.poll();
        Ok(!self.open)
    }

    fn is_low(&mut self) -> Result<bool, Infallible> {
        self.is_high().map(|closed| !closed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_io_base_is_used_only_when_enabled() {
        assert_eq!(pm_base(0x0000_b001, 1), Some(0xB000));
        assert_eq!(pm_base(0x0000_0601, 0x0000_0001), Some(0x0600));
        // Bits 5:1 are not part of the base; bit 0 is the I/O indicator.
        assert_eq!(pm_base(0x0000_b03f, 1), Some(0xB000));
        assert_eq!(pm_base(0x0000_b001, 0), None);
        assert_eq!(pm_base(0x0000_0001, 1), None);
    }
}
