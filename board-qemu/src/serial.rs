//! COM1 (16550 UART at I/O port 0x3F8) console, polled.

use crate::port::{inb, outb};
use core::fmt;

/// I/O base of COM1.
pub const COM1_PORT: u16 = 0x3F8;

/// A polled 16550 UART. Writing never fails; bytes are sent in order.
#[derive(Debug)]
pub struct Serial {
    base: u16,
}

impl Serial {
    /// Initialises COM1 at 115200 8N1, FIFOs on, interrupts off.
    pub fn com1() -> Self {
        let base = COM1_PORT;
        outb(base + 1, 0x00); // IER: no interrupts
        outb(base + 3, 0x80); // LCR: DLAB
        outb(base, 0x01); // DLL: 115200 baud
        outb(base + 1, 0x00); // DLM
        outb(base + 3, 0x03); // LCR: 8N1
        outb(base + 2, 0xC7); // FCR: enable + clear FIFOs
        outb(base + 4, 0x03); // MCR: DTR | RTS, no OUT2 (no IRQ)
        Serial { base }
    }

    /// A handle to an already initialised COM1 (used by the panic handler and macros).
    pub const fn com1_uninit() -> Self {
        Serial { base: COM1_PORT }
    }

    /// Sends one byte, waiting (bounded) for the transmit holding register.
    pub fn write_byte(&mut self, byte: u8) {
        // LSR bit 5: THR empty. Bounded so a missing UART cannot hang the board.
        let mut spins = 0u32;
        while inb(self.base + 5) & 0x20 == 0 && spins < 100_000 {
            spins += 1;
            core::hint::spin_loop();
        }
        outb(self.base, byte);
    }
}

impl fmt::Write for Serial {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for b in s.bytes() {
            if b == b'\n' {
                self.write_byte(b'\r');
            }
            self.write_byte(b);
        }
        Ok(())
    }
}

#[doc(hidden)]
pub fn _print(args: fmt::Arguments<'_>) {
    use fmt::Write;
    let _ = Serial::com1_uninit().write_fmt(args);
}

/// Prints to COM1 (no newline).
#[macro_export]
macro_rules! print {
    ($($arg:tt)*) => { $crate::serial::_print(format_args!($($arg)*)) };
}

/// Prints to COM1 with a trailing newline.
#[macro_export]
macro_rules! println {
    () => { $crate::print!("\n") };
    ($($arg:tt)*) => { $crate::serial::_print(format_args!("{}\n", format_args!($($arg)*))) };
}
