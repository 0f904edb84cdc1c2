//! PCI configuration space through mechanism 1 (ports 0xCF8/0xCFC).

use crate::port::{inl, outl};

/// A PCI function address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PciAddress {
    /// Bus number.
    pub bus: u8,
    /// Device number (0..32).
    pub device: u8,
    /// Function number (0..8).
    pub function: u8,
}

/// A decoded base address register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bar {
    /// I/O space BAR: port base.
    Io(u16),
    /// Memory BAR: physical address.
    Memory(u64),
    /// Unassigned.
    None,
}

impl PciAddress {
    fn cf8(self, offset: u8) -> u32 {
        0x8000_0000
            | (u32::from(self.bus) << 16)
            | (u32::from(self.device & 0x1F) << 11)
            | (u32::from(self.function & 0x07) << 8)
            | u32::from(offset & 0xFC)
    }

    /// Reads a dword of configuration space (`offset` is rounded down to 4).
    pub fn read_u32(self, offset: u8) -> u32 {
        outl(0xCF8, self.cf8(offset));
        inl(0xCFC)
    }

    /// Writes a dword of configuration space.
    pub fn write_u32(self, offset: u8, value: u32) {
        outl(0xCF8, self.cf8(offset));
        outl(0xCFC, value);
    }

    /// Vendor id (0xFFFF when absent).
    pub fn vendor_id(self) -> u16 {
        (self.read_u32(0) & 0xFFFF) as u16
    }

    /// Device id.
    pub fn device_id(self) -> u16 {
        (self.read_u32(0) >> 16) as u16
    }

    /// Base address register `index` (0..6), decoded.
    pub fn bar(self, index: u8) -> Bar {
        if index > 5 {
            return Bar::None;
        }
        let raw = self.read_u32(0x10 + 4 * index);
        if raw & 1 == 1 {
            let port = raw & 0xFFFC;
            if port == 0 {
                Bar::None
            } else {
                Bar::Io(port as u16)
            }
        } else {
            let mut addr = u64::from(raw & 0xFFFF_FFF0);
            if (raw >> 1) & 0x3 == 0x2 && index < 5 {
                addr |= u64::from(self.read_u32(0x14 + 4 * index)) << 32;
            }
            if addr == 0 {
                Bar::None
            } else {
                Bar::Memory(addr)
            }
        }
    }

    /// Sets command-register bits (bit 0 I/O space, bit 1 memory, bit 2 bus master).
    pub fn enable(self, command_bits: u16) {
        let v = self.read_u32(0x04);
        self.write_u32(0x04, (v & 0xFFFF) | u32::from(command_bits));
    }
}

/// Calls `f` for every present PCI function (all buses, brute force).
pub fn for_each_function(mut f: impl FnMut(PciAddress, u16, u16)) {
    for bus in 0..=255u8 {
        for device in 0..32u8 {
            let a = PciAddress {
                bus,
                device,
                function: 0,
            };
            if a.vendor_id() == 0xFFFF {
                continue;
            }
            let multi = (a.read_u32(0x0C) >> 16) & 0x80 != 0;
            let functions = if multi { 8 } else { 1 };
            for function in 0..functions {
                let a = PciAddress {
                    bus,
                    device,
                    function,
                };
                let vendor = a.vendor_id();
                if vendor != 0xFFFF {
                    f(a, vendor, a.device_id());
                }
            }
        }
    }
}

/// Finds the `n`-th (0-based) function with this vendor and device id.
pub fn find(vendor: u16, device: u16, n: usize) -> Option<PciAddress> {
    let mut found = None;
    let mut seen = 0;
    for_each_function(|a, v, d| {
        if found.is_none() && v == vendor && d == device {
            if seen == n {
                found = Some(a);
            }
            seen += 1;
        }
    });
    found
}
