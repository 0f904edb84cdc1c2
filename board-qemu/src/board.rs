//! Board bring-up: serial, timers, PCI scan, the kvaser_pci CAN controller, node id.

use crate::sja1000::{self, PortRegisters, Sja1000};
use crate::{fw_cfg, pci, println, serial::Serial, time};

/// The CAN device of this board.
pub type BoardCan = Sja1000<PortRegisters>;

/// Static description of an image.
#[derive(Debug, Clone, Copy)]
pub struct ImageInfo {
    /// Image name printed in the banner (e.g. "arc-node").
    pub name: &'static str,
    /// Node id used when fw_cfg `opt/node_id` is absent.
    pub default_node_id: u8,
}

/// Board init errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardError {
    /// No kvaser_pci (10e8:8406) on the PCI bus.
    NoCanController,
    /// BAR1 of the kvaser_pci is not an I/O BAR.
    BadBar,
    /// The SJA1000 did not accept the configuration.
    Can(sja1000::Error),
}

/// Everything the application gets from the board.
pub struct Board {
    /// CAN controller (implements `embedded_can::nb::Can` and `blocking::Can`).
    pub can: BoardCan,
    /// Monotonic clock, microseconds since init.
    pub clock: time::Clock,
    /// COM1 console (`core::fmt::Write`).
    pub serial: Serial,
    /// Node id: fw_cfg `opt/node_id` if given, else the image default.
    pub node_id: u8,
    /// Image description.
    pub info: ImageInfo,
}

/// Masks both 8259 PICs (SeaBIOS leaves IRQ0 routed to vector 8).
fn mask_pics() {
    crate::port::outb(0x21, 0xFF);
    crate::port::outb(0xA1, 0xFF);
}

/// Serial + timers only (for images without CAN, e.g. `selftest`).
pub fn init_basic() -> (Serial, time::TimeSource) {
    mask_pics();
    let serial = Serial::com1();
    let source = time::init();
    (serial, source)
}

/// The node id: fw_cfg `opt/node_id` if given, else `default`.
pub fn node_id_or(default: u8) -> u8 {
    fw_cfg::read_u32("opt/node_id")
        .and_then(|v| u8::try_from(v).ok())
        .unwrap_or(default)
}

/// Finds the first kvaser_pci and returns the I/O base of its SJA1000 (BAR1).
pub fn find_kvaser(index: usize) -> Result<u16, BoardError> {
    let dev = pci::find(
        sja1000::KVASER_VENDOR_ID,
        sja1000::KVASER_PCICAN_DEVICE_ID,
        index,
    )
    .ok_or(BoardError::NoCanController)?;
    dev.enable(0x1); // I/O space
    match dev.bar(1) {
        pci::Bar::Io(port) => Ok(port),
        _ => Err(BoardError::BadBar),
    }
}

impl Board {
    /// Initialises the board: PICs masked, COM1, TSC calibration, PCI scan, SJA1000 in
    /// operating mode accepting all frames, node id from fw_cfg.
    pub fn init(info: ImageInfo) -> Result<Board, BoardError> {
        let (serial, source) = init_basic();
        let node_id = node_id_or(info.default_node_id);
        if let Some(scale) = fw_cfg::read_u32("opt/time_scale") {
            time::set_time_scale(u64::from(scale));
        }
        println!(
            "{} node_id=0x{:02x} tsc_hz={} time_source={:?} time_scale={}",
            info.name,
            node_id,
            time::tsc_hz(),
            source,
            time::time_scale()
        );
        let base = find_kvaser(0)?;
        println!("kvaser_pci sja1000 at io 0x{:04x}", base);
        let can = Sja1000::new(PortRegisters { base }, &sja1000::Config::default())
            .map_err(BoardError::Can)?;
        Ok(Board {
            can,
            clock: time::Clock,
            serial,
            node_id,
            info,
        })
    }

    /// Like [`Board::init`], but prints the error and exits QEMU with code 3 on failure.
    pub fn init_or_exit(info: ImageInfo) -> Board {
        match Board::init(info) {
            Ok(b) => b,
            Err(e) => {
                println!("board init failed: {:?}", e);
                crate::exit(3)
            }
        }
    }
}
