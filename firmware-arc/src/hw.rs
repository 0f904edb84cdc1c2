//! Hardware abstraction: what an ARC board reads and drives, as traits.
//!
//! The real board has a tachio-processor that counts four quadrature encoders and four
//! DACs that set the references of the analog current (torque) loops. The controller
//! code only sees these traits; [`crate::plant`] implements them for the simulated
//! PUMA 560, a board driver implements them for hardware.
//!
//! The digital lines (amplifier enables, brakes, limit switches, the hardware
//! emergency-stop chain) are embedded-hal 1.0 pins gathered in [`DigitalLines`], which
//! keeps the fail-safe rules in one place: a board driver hands its pins to it and
//! implements [`SafetyLines`] and the brake through it.

use embedded_hal::digital::{InputPin, OutputPin};
use node_shell::lines;

/// Number of axis channels on one ARC board.
pub const CHANNELS: usize = 4;

/// Quadrature encoder counters, motor side, one per axis channel.
pub trait EncoderInput {
    /// Latch all counters at local time `now_us` (microseconds). Real hardware latches
    /// the counters simultaneously; a simulation integrates its plant up to `now_us`.
    fn latch(&mut self, now_us: u64);
    /// Latched count of channel `axis` (wrapping 32-bit counter, counts since power-up).
    fn counts(&self, axis: usize) -> i32;
}

/// DAC references of the analog current loops, one per axis channel.
pub trait CurrentOutput {
    /// Set the motor current reference of channel `axis`, amperes (motor side; the
    /// drive turns it into motor torque `kt * current_a`).
    fn set_current_a(&mut self, axis: usize, current_a: f64);
    /// Engage (true) or release the holding brake of channel `axis`. The board
    /// engages it whenever the axis carries no current (disabled, after a fault
    /// reaction). Default: no brake.
    fn set_brake(&mut self, axis: usize, engaged: bool) {
        let _ = (axis, engaged);
    }
}

/// Absolute-position sensors used for homing (the PUMA's potentiometers, the
/// encoders' index channel, the home switches).
pub trait IndexSensor {
    /// Level of the encoder index channel of `axis` (true once per motor revolution,
    /// over a window of a few counts).
    fn index_pulse(&self, axis: usize) -> bool;
    /// Coarse absolute joint angle from the potentiometer, radians (link side).
    fn potentiometer_rad(&self, axis: usize) -> f64;
    /// Whether `axis` is on its home switch (at or above the switch's edge,
    /// [`crate::drive::AxisDrive::home_switch_rad`]); a board with its switches as
    /// pins reads them through [`DigitalLines::home_switch`].
    fn home_switch(&mut self, axis: usize) -> bool;
}

/// Wrist force sensor (for hybrid position/force control). No default: a board
/// driver states whether one is fitted.
pub trait ForceSensor {
    /// Contact force on the tool, newtons, in the arm's base frame, as the sensor
    /// reads it now; `None`: no sensor on this board (force control unavailable).
    fn force_base_n(&mut self) -> Option<[f64; 3]>;
}

/// The board's safety lines. No defaults: a board driver states what its lines
/// are (through [`DigitalLines`]), so none is left "not fitted" by omission.
pub trait SafetyLines {
    /// Switch the power stage of channel `axis` on (it may carry current) or off.
    fn set_amplifier_enable(&mut self, axis: usize, on: bool);
    /// Whether a limit switch of channel `axis` (either end) is tripped.
    fn limit_tripped(&mut self, axis: usize) -> bool;
    /// Whether the hardware emergency-stop chain is open (the power stages have lost
    /// their supply).
    fn estop_open(&mut self) -> bool;
}

/// Everything an ARC board needs from its hardware.
pub trait BoardIo: EncoderInput + CurrentOutput + IndexSensor + SafetyLines + ForceSensor {}

impl<T: EncoderInput + CurrentOutput + IndexSensor + SafetyLines + ForceSensor> BoardIo for T {}

/// An ARC board's digital lines as embedded-hal 1.0 pins, wired fail safe
/// ([`node_shell::lines`]: outputs active high for power, normally closed inputs, an
/// unreadable pin trips).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DigitalLines<O, I> {
    /// Amplifier enable per channel (high: the power stage may carry current).
    pub amplifier_enable: [O; CHANNELS],
    /// Brake release per channel (high: released).
    pub brake_release: [O; CHANNELS],
    /// Limit switches per channel, negative and positive end (high: not tripped).
    pub limit_ok: [[I; 2]; CHANNELS],
    /// Home switches per channel (high: on the switch, at or above its edge).
    pub home: [I; CHANNELS],
    /// The hardware emergency-stop chain (high: closed, the drives may run).
    pub estop_chain_closed: I,
}

impl<O: OutputPin, I: InputPin> DigitalLines<O, I> {
    /// Drive the amplifier enable of `axis`.
    pub fn set_amplifier_enable(&mut self, axis: usize, on: bool) {
        if let Some(pin) = self.amplifier_enable.get_mut(axis) {
            lines::set_power(pin, on);
        }
    }

    /// Engage or release the brake of `axis`.
    pub fn set_brake(&mut self, axis: usize, engaged: bool) {
        if let Some(pin) = self.brake_release.get_mut(axis) {
            lines::set_power(pin, !engaged);
        }
    }

    /// Whether a limit switch of `axis` is tripped (or cannot be read).
    pub fn limit_tripped(&mut self, axis: usize) -> bool {
        self.limit_ok
            .get_mut(axis)
            .is_some_and(|pins| pins.iter_mut().any(|p| !lines::closed(p)))
    }

    /// Whether `axis` is on its home switch (an unreadable pin reads off: the
    /// homing then finds no edge and faults `NOT_HOMED`).
    pub fn home_switch(&mut self, axis: usize) -> bool {
        self.home
            .get_mut(axis)
            .is_some_and(|p| p.is_high().unwrap_or(false))
    }

    /// Whether the emergency-stop chain is open (or cannot be read).
    pub fn estop_open(&mut self) -> bool {
        !lines::closed(&mut self.estop_chain_closed)
    }
}
