//! Emulated NOR flash: QEMU's `ivshmem-plain` PCI device (1af4:1110), whose BAR2 is a
//! memory region backed by a host file (`-object memory-backend-file,id=flash,
//! share=on,mem-path=FILE,size=1M -device ivshmem-plain,memdev=flash`), so its contents
//! survive a reset and a restart of QEMU.
//!
//! [`MemFlash`] gives any such region NOR semantics for `embedded-storage`: erase sets
//! whole 4 KiB sectors to 0xFF, a write (4-byte aligned) can only clear bits (the new
//! cell is `old & data`, as on real NOR), reads are byte-granular; misaligned or
//! out-of-range operations return an error and change nothing.

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};

use crate::pci;

/// ivshmem's PCI vendor id (Red Hat / virtio range).
pub const IVSHMEM_VENDOR_ID: u16 = 0x1af4;
/// ivshmem's PCI device id.
pub const IVSHMEM_DEVICE_ID: u16 = 0x1110;
/// Erase sector, bytes (the same as `bootloader::sim::SIM_ERASE_SIZE`, so a host can
/// provision the flash file with `bootloader::sim::FileFlash`).
pub const ERASE_SIZE: usize = 4096;
/// Program granularity, bytes.
pub const WRITE_SIZE: usize = 4;
/// Highest address the boot stub maps (identity, 4 GiB).
const MAPPED_END: u64 = 1 << 32;

/// Flash operation errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlashError {
    /// Offset or length not a multiple of the operation's granularity.
    NotAligned,
    /// Outside the flash (or `to < from`).
    OutOfBounds,
}

impl NorFlashError for FlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            FlashError::NotAligned => NorFlashErrorKind::NotAligned,
            FlashError::OutOfBounds => NorFlashErrorKind::OutOfBounds,
        }
    }
}

/// Why the flash device could not be opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenError {
    /// No ivshmem-plain on the PCI bus.
    NoDevice,
    /// BAR2 is not an assigned memory BAR.
    BadBar,
    /// BAR2 lies above the identity-mapped 4 GiB, or its size is not a usable
    /// multiple of the erase size.
    Unusable {
        /// BAR2 address.
        address: u64,
        /// BAR2 size, bytes.
        size: u64,
    },
}

/// NOR semantics over a memory region (the ivshmem BAR, or any buffer in tests).
#[derive(Debug)]
pub struct MemFlash {
    base: *mut u8,
    len: usize,
}

impl MemFlash {
    /// A flash over `len` bytes at `base`.
    ///
    /// # Safety
    /// `base..base + len` must be valid, mapped memory that nothing else accesses
    /// while this value lives; `len` must be a multiple of [`ERASE_SIZE`].
    pub const unsafe fn new(base: *mut u8, len: usize) -> Self {
        MemFlash { base, len }
    }

    /// Size in bytes.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// Whether the flash has no bytes.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn check(&self, offset: u32, len: usize, align: usize) -> Result<usize, FlashError> {
        let at = offset as usize;
        if at.checked_add(len).is_none_or(|end| end > self.len) {
            return Err(FlashError::OutOfBounds);
        }
        if !at.is_multiple_of(align) || !len.is_multiple_of(align) {
            return Err(FlashError::NotAligned);
        }
        Ok(at)
    }

    fn get(&self, i: usize) -> u8 {
        // SAFETY: callers pass i < len (checked); the region is valid (contract of new).
        unsafe { core::ptr::read_volatile(self.base.add(i)) }
    }

    fn set(&mut self, i: usize, v: u8) {
        // SAFETY: as in `get`.
        unsafe { core::ptr::write_volatile(self.base.add(i), v) }
    }
}

impl ErrorType for MemFlash {
    type Error = FlashError;
}

impl ReadNorFlash for MemFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        let at = self.check(offset, bytes.len(), 1)?;
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = self.get(at + i);
        }
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.len
    }
}

impl NorFlash for MemFlash {
    const WRITE_SIZE: usize = WRITE_SIZE;
    const ERASE_SIZE: usize = ERASE_SIZE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        let len = to.checked_sub(from).ok_or(FlashError::OutOfBounds)? as usize;
        let at = self.check(from, len, ERASE_SIZE)?;
        for i in at..at + len {
            self.set(i, 0xFF);
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        let at = self.check(offset, bytes.len(), WRITE_SIZE)?;
        for (i, &b) in bytes.iter().enumerate() {
            // NOR programming only clears bits.
            let old = self.get(at + i);
            self.set(at + i, old & b);
        }
        Ok(())
    }
}

/// Size of a memory BAR by the standard probe (all ones written, mask read back,
/// original restored); memory decoding is off meanwhile.
fn bar_size(dev: pci::PciAddress, index: u8) -> u64 {
    let off = 0x10 + 4 * index;
    let command = dev.read_u32(0x04);
    dev.write_u32(0x04, command & !0x3);
    let low = dev.read_u32(off);
    let is64 = (low >> 1) & 0x3 == 0x2;
    dev.write_u32(off, 0xFFFF_FFFF);
    let mut mask = u64::from(dev.read_u32(off) & 0xFFFF_FFF0);
    dev.write_u32(off, low);
    if is64 {
        let high = dev.read_u32(off + 4);
        dev.write_u32(off + 4, 0xFFFF_FFFF);
        mask |= u64::from(dev.read_u32(off + 4)) << 32;
        dev.write_u32(off + 4, high);
    } else {
        mask |= 0xFFFF_FFFF_0000_0000;
    }
    dev.write_u32(0x04, command);
    (!mask).wrapping_add(1)
}

/// Opens the board's flash: the first ivshmem-plain device, memory decoding on.
pub fn open() -> Result<MemFlash, OpenError> {
    let dev = pci::find(IVSHMEM_VENDOR_ID, IVSHMEM_DEVICE_ID, 0).ok_or(OpenError::NoDevice)?;
    let size = bar_size(dev, 2);
    dev.enable(0x2);
    let pci::Bar::Memory(address) = dev.bar(2) else {
        return Err(OpenError::BadBar);
    };
    let usable = size >= 4 * ERASE_SIZE as u64
        && size.is_multiple_of(ERASE_SIZE as u64)
        && size <= u64::from(u32::MAX)
        && address
            .checked_add(size)
            .is_some_and(|end| end <= MAPPED_END);
    if !usable {
        return Err(OpenError::Unusable { address, size });
    }
    // SAFETY: the BAR is identity-mapped by the boot stub (below 4 GiB, checked), it is
    // `size` bytes of RAM-like memory, and only this value accesses it.
    Ok(unsafe { MemFlash::new(address as *mut u8, size as usize) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flash(buf: &mut [u8]) -> MemFlash {
        // SAFETY: the buffer outlives the flash in each test and is used only through it.
        unsafe { MemFlash::new(buf.as_mut_ptr(), buf.len()) }
    }

    #[test]
    fn nor_rules_erase_sets_ones_write_clears_bits_only() {
        let mut buf = vec![0u8; 4 * ERASE_SIZE];
        {
            let mut f = flash(&mut buf);
            f.erase(4096, 8192).unwrap();
            let mut b = [0u8; 8];
            f.read(4096, &mut b).unwrap();
            assert_eq!(b, [0xFF; 8]);
            f.write(4096, &[0xF0, 0x0F, 0xAA, 0x55]).unwrap();
            // A second write over programmed cells can only clear more bits.
            f.write(4096, &[0xFF, 0xFF, 0x0F, 0xFF]).unwrap();
            f.read(4096, &mut b[..4]).unwrap();
            assert_eq!(&b[..4], &[0xF0, 0x0F, 0x0A, 0x55]);
        }
        // Sector 0 was never erased (zeros), and nothing outside 4096..8192 changed.
        assert!(buf[..4096].iter().all(|&x| x == 0));
        assert!(buf[8192..].iter().all(|&x| x == 0));
        assert!(buf[4100..8192].iter().all(|&x| x == 0xFF));
    }

    #[test]
    fn misaligned_and_out_of_range_operations_fail_and_change_nothing() {
        let mut buf = vec![0x5Au8; 4 * ERASE_SIZE];
        {
            let mut f = flash(&mut buf);
            assert_eq!(f.erase(100, 4096), Err(FlashError::NotAligned));
            assert_eq!(f.erase(0, 4000), Err(FlashError::NotAligned));
            assert_eq!(f.erase(8192, 4096), Err(FlashError::OutOfBounds));
            assert_eq!(f.erase(0, 5 * 4096), Err(FlashError::OutOfBounds));
            assert_eq!(f.write(2, &[0; 4]), Err(FlashError::NotAligned));
            assert_eq!(f.write(0, &[0; 3]), Err(FlashError::NotAligned));
            assert_eq!(f.write(4 * 4096 - 4, &[0; 8]), Err(FlashError::OutOfBounds));
            assert_eq!(f.write(u32::MAX - 3, &[0; 4]), Err(FlashError::OutOfBounds));
            let mut b = [0u8; 2];
            assert_eq!(f.read(4 * 4096 - 1, &mut b), Err(FlashError::OutOfBounds));
            f.read(4 * 4096 - 2, &mut b).unwrap();
            assert_eq!(f.capacity(), 4 * 4096);
        }
        assert!(buf.iter().all(|&x| x == 0x5A));
    }
}
