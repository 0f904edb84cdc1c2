//! Classic CAN 2.0 frame implementing [`embedded_can::Frame`]: the frame type of the
//! QEMU board's SJA1000 driver (`board-qemu`) and of the in-memory bus
//! (`virtual-can`, as `VirtualFrame`). Node code stays generic over
//! `embedded_can::Frame`; this is the one concrete frame the workspace's own buses use.

use embedded_can::{ExtendedId, Id, StandardId};

/// A classic CAN frame: standard or extended id, data or remote, DLC 0..=8.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    id: Id,
    remote: bool,
    dlc: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A data frame with a standard id; `None` if `id > 0x7FF` or `data.len() > 8`.
    pub fn new_standard(id: u16, data: &[u8]) -> Option<Self> {
        embedded_can::Frame::new(StandardId::new(id)?, data)
    }

    /// A data frame with an extended id; `None` if `id > 0x1FFF_FFFF` or `data.len() > 8`.
    pub fn new_extended(id: u32, data: &[u8]) -> Option<Self> {
        embedded_can::Frame::new(ExtendedId::new(id)?, data)
    }

    /// The data bytes, mutably (empty for a remote frame): a fault injector flips
    /// bits here.
    pub fn data_mut(&mut self) -> &mut [u8] {
        if self.remote {
            &mut []
        } else {
            &mut self.data[..usize::from(self.dlc)]
        }
    }

    /// The raw identifier (11 or 29 bit).
    pub fn raw_id(&self) -> u32 {
        match self.id {
            Id::Standard(s) => u32::from(s.as_raw()),
            Id::Extended(e) => e.as_raw(),
        }
    }
}

impl embedded_can::Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        if data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(CanFrame {
            id: id.into(),
            remote: false,
            dlc: data.len() as u8,
            data: d,
        })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        if dlc > 8 {
            return None;
        }
        Some(CanFrame {
            id: id.into(),
            remote: true,
            dlc: dlc as u8,
            data: [0; 8],
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.dlc)]
        }
    }
}
