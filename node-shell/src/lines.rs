//! A board's digital safety lines as embedded-hal 1.0 pins, read and driven fail safe
//! the same way on every board: outputs are active high for power (a board that is
//! off or in reset leaves its amplifiers disabled and its brakes engaged), inputs are
//! active high for "safe to run" (normally closed switches and emergency-stop chains,
//! so a broken wire, or a pin that cannot be read, counts as tripped). [`SimLine`] is
//! the simulated pin the plant models use.

use embedded_hal::digital::{InputPin, OutputPin, PinState};
use protocol::messages::{EmergencyStop, Faults, StopReason};

/// What a board sends, once, when its hardware emergency-stop chain opens: the other
/// boards latch it and go safe too.
pub const CHAIN_OPEN: EmergencyStop = EmergencyStop {
    reason: StopReason::NodeFault(Faults::EMERGENCY_STOP),
};

/// Whether the normally closed input `pin` reports "safe" (high); a read error is
/// not safe.
pub fn closed(pin: &mut impl InputPin) -> bool {
    pin.is_high().unwrap_or(false)
}

/// Drive the active-high power output `pin` (an amplifier enable, a brake release).
/// A pin error leaves the line as it was: the other lines (brake, chain) still hold
/// the machine.
pub fn set_power(pin: &mut impl OutputPin, on: bool) {
    let _ = pin.set_state(PinState::from(on));
}

/// A simulated digital line: an output the firmware drives and a plant model reads,
/// or an input the model (or a test) drives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SimLine {
    /// The level.
    pub high: bool,
}

impl SimLine {
    /// A line at `high`.
    pub const fn at(high: bool) -> Self {
        SimLine { high }
    }
}

impl embedded_hal::digital::ErrorType for SimLine {
    type Error = core::convert::Infallible;
}

impl OutputPin for SimLine {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.high = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.high = true;
        Ok(())
    }
}

impl InputPin for SimLine {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(self.high)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.high)
    }
}
