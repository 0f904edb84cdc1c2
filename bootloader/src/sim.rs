//! Simulated NOR flashes for host tests and the in-process boards (`std`).
//!
//! All enforce NOR rules strictly: erase sets 0xFF in whole sectors; a write must
//! be aligned and may only program erased bytes (writing a word twice without an
//! erase is an error, which catches a manager that relies on overwriting).

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::vec::Vec;

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};

/// Write granularity of the simulated flashes, bytes.
pub const SIM_WRITE_SIZE: usize = 4;
/// Erase sector of the simulated flashes, bytes.
pub const SIM_ERASE_SIZE: usize = 4096;

/// Errors of the simulated flashes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimFlashError {
    /// Misaligned offset or length.
    NotAligned,
    /// Outside the flash.
    OutOfBounds,
    /// A write to bytes that are not erased.
    NotErased,
    /// The backing file failed.
    Io(std::io::ErrorKind),
    /// Power was cut ([`PowerCutFlash`]): this and every later operation fail.
    PowerCut,
}

impl NorFlashError for SimFlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            SimFlashError::NotAligned => NorFlashErrorKind::NotAligned,
            SimFlashError::OutOfBounds => NorFlashErrorKind::OutOfBounds,
            _ => NorFlashErrorKind::Other,
        }
    }
}

/// A NOR flash in RAM.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RamFlash {
    data: Vec<u8>,
}

impl RamFlash {
    /// An erased flash of `sectors` erase sectors.
    pub fn new(sectors: usize) -> Self {
        RamFlash {
            data: vec![0xFF; sectors * SIM_ERASE_SIZE],
        }
    }

    /// The raw contents.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The raw contents, mutably (tests corrupt cells with it).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    fn check(&self, offset: u32, len: usize, align: usize) -> Result<usize, SimFlashError> {
        let offset = offset as usize;
        if offset
            .checked_add(len)
            .is_none_or(|end| end > self.data.len())
        {
            return Err(SimFlashError::OutOfBounds);
        }
        if !offset.is_multiple_of(align) || !len.is_multiple_of(align) {
            return Err(SimFlashError::NotAligned);
        }
        Ok(offset)
    }
}

impl ErrorType for RamFlash {
    type Error = SimFlashError;
}

impl ReadNorFlash for RamFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        let at = self.check(offset, bytes.len(), 1)?;
        bytes.copy_from_slice(&self.data[at..at + bytes.len()]);
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.data.len()
    }
}

impl NorFlash for RamFlash {
    const WRITE_SIZE: usize = SIM_WRITE_SIZE;
    const ERASE_SIZE: usize = SIM_ERASE_SIZE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        let len = (to as usize)
            .checked_sub(from as usize)
            .ok_or(SimFlashError::OutOfBounds)?;
        let at = self.check(from, len, SIM_ERASE_SIZE)?;
        self.data[at..at + len].fill(0xFF);
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        let at = self.check(offset, bytes.len(), SIM_WRITE_SIZE)?;
        let cells = &mut self.data[at..at + bytes.len()];
        if cells.iter().any(|&b| b != 0xFF) {
            return Err(SimFlashError::NotErased);
        }
        cells.copy_from_slice(bytes);
        Ok(())
    }
}

/// A NOR flash backed by a file (like a QEMU `memory-backend-file`): every erase
/// and write goes through to the file, so the contents survive dropping the flash
/// and opening the file again (a board restart).
#[derive(Debug)]
pub struct FileFlash {
    ram: RamFlash,
    file: File,
}

impl FileFlash {
    /// Open `path`, or create it erased with `sectors` erase sectors. An existing
    /// file must have exactly that size.
    pub fn open(path: &Path, sectors: usize) -> std::io::Result<Self> {
        let len = sectors * SIM_ERASE_SIZE;
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)?;
        let mut ram = RamFlash::new(sectors);
        let existing = file.metadata()?.len();
        if existing == 0 {
            file.write_all_at(&ram.data, 0)?;
        } else if existing == len as u64 {
            file.read_exact_at(&mut ram.data, 0)?;
        } else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("flash file has {existing} bytes, expected {len}"),
            ));
        }
        Ok(FileFlash { ram, file })
    }

    /// The contents.
    pub fn data(&self) -> &[u8] {
        self.ram.data()
    }

    fn sync_range(&self, from: usize, len: usize) -> Result<(), SimFlashError> {
        self.file
            .write_all_at(&self.ram.data[from..from + len], from as u64)
            .map_err(|e| SimFlashError::Io(e.kind()))
    }
}

impl ErrorType for FileFlash {
    type Error = SimFlashError;
}

impl ReadNorFlash for FileFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        self.ram.read(offset, bytes)
    }

    fn capacity(&self) -> usize {
        self.ram.capacity()
    }
}

impl NorFlash for FileFlash {
    const WRITE_SIZE: usize = SIM_WRITE_SIZE;
    const ERASE_SIZE: usize = SIM_ERASE_SIZE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        self.ram.erase(from, to)?;
        self.sync_range(from as usize, (to - from) as usize)
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        self.ram.write(offset, bytes)?;
        self.sync_range(offset as usize, bytes.len())
    }
}

/// Wraps a flash and cuts the power at the `n`-th erase or write (counting from
/// 0): that operation is applied only halfway (the first half of the sectors, or
/// of the words), then it and everything after fail with
/// [`SimFlashError::PowerCut`]. Reads keep working (the test then "reboots" on the
/// inner flash).
#[derive(Debug)]
pub struct PowerCutFlash<F> {
    inner: F,
    cut_at: Option<usize>,
    ops: usize,
}

impl<F> PowerCutFlash<F> {
    /// Cut at operation `cut_at` (0 = the first erase or write); `None` never cuts
    /// (counts operations only).
    pub fn new(inner: F, cut_at: Option<usize>) -> Self {
        PowerCutFlash {
            inner,
            cut_at,
            ops: 0,
        }
    }

    /// Erases and writes attempted so far.
    pub fn ops(&self) -> usize {
        self.ops
    }

    /// Whether the power was cut.
    pub fn cut(&self) -> bool {
        self.cut_at.is_some_and(|n| self.ops > n)
    }

    /// The flash as the cut left it.
    pub fn into_inner(self) -> F {
        self.inner
    }

    /// Count one operation: `Ok` to apply it, `Err(true)` for the one cut halfway,
    /// `Err(false)` after the cut.
    fn tick(&mut self) -> Result<(), bool> {
        let index = self.ops;
        self.ops += 1;
        match self.cut_at {
            Some(n) if index == n => Err(true),
            Some(n) if index > n => Err(false),
            _ => Ok(()),
        }
    }
}

impl<F: ErrorType<Error = SimFlashError>> ErrorType for PowerCutFlash<F> {
    type Error = SimFlashError;
}

impl<F: ReadNorFlash<Error = SimFlashError>> ReadNorFlash for PowerCutFlash<F> {
    const READ_SIZE: usize = F::READ_SIZE;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        self.inner.read(offset, bytes)
    }

    fn capacity(&self) -> usize {
        self.inner.capacity()
    }
}

impl<F: NorFlash<Error = SimFlashError>> NorFlash for PowerCutFlash<F> {
    const WRITE_SIZE: usize = F::WRITE_SIZE;
    const ERASE_SIZE: usize = F::ERASE_SIZE;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        match self.tick() {
            Ok(()) => self.inner.erase(from, to),
            Err(now) => {
                if now {
                    let sectors = (to - from) as usize / F::ERASE_SIZE;
                    let half = (sectors / 2 * F::ERASE_SIZE) as u32;
                    if half > 0 {
                        let _ = self.inner.erase(from, from + half);
                    } else {
                        // One sector: left half erased, half garbage (zeros).
                        let half = F::ERASE_SIZE / 2;
                        let _ = self.inner.erase(from, to);
                        let _ = self.inner.write(from + half as u32, &vec![0u8; half]);
                    }
                }
                Err(SimFlashError::PowerCut)
            }
        }
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        match self.tick() {
            Ok(()) => self.inner.write(offset, bytes),
            Err(now) => {
                if now {
                    let words = bytes.len() / F::WRITE_SIZE;
                    let half = words / 2 * F::WRITE_SIZE;
                    let _ = self.inner.write(offset, &bytes[..half]);
                }
                Err(SimFlashError::PowerCut)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_applies_half_of_its_operation_and_nothing_after() {
        let mut f = PowerCutFlash::new(RamFlash::new(4), Some(1));
        f.write(0, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        assert!(!f.cut());
        // Operation 1: only the first of its two words lands.
        assert_eq!(f.write(8, &[9; 8]), Err(SimFlashError::PowerCut));
        assert_eq!(f.erase(0, 4096), Err(SimFlashError::PowerCut));
        assert!(f.cut());
        let raw = f.into_inner();
        assert_eq!(
            raw.data()[..16],
            [1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 9, 0xFF, 0xFF, 0xFF, 0xFF]
        );
        // A two-sector erase cut halfway erases the first sector only.
        let mut full = RamFlash::new(4);
        full.data_mut().fill(0);
        let mut f = PowerCutFlash::new(full, Some(0));
        assert_eq!(f.erase(0, 8192), Err(SimFlashError::PowerCut));
        let raw = f.into_inner();
        assert!(raw.data()[..4096].iter().all(|&b| b == 0xFF));
        assert!(raw.data()[4096..].iter().all(|&b| b == 0));
        // NOR rules: no write over programmed bytes, alignment enforced.
        let mut r = RamFlash::new(2);
        r.write(0, &[0; 4]).unwrap();
        assert_eq!(r.write(0, &[0; 4]), Err(SimFlashError::NotErased));
        assert_eq!(r.write(2, &[0; 4]), Err(SimFlashError::NotAligned));
        assert_eq!(r.erase(0, 100), Err(SimFlashError::NotAligned));
        assert_eq!(r.write(8192, &[0; 4]), Err(SimFlashError::OutOfBounds));
    }
}
