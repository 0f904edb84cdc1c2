//! Hardware seen by the controller: analog inputs (position pots), analog outputs
//! (servo amplifier references), a clock, and the digital safety lines. embedded-hal
//! 1.0 has no ADC/DAC trait, so the analog ones are small traits of their own; the
//! digital lines are embedded-hal pins ([`HandLines`], read fail safe by
//! [`node_shell::lines`]). The QEMU board and the [`crate::plant`] simulation
//! implement them.

use embedded_hal::digital::{InputPin, OutputPin};
use node_shell::lines;

use crate::FINGERS;

/// Analog input channels of the hand controller (PCI-818 in the paper: 16 inputs).
pub const ADC_CHANNELS: usize = 16;
/// Analog output channels (PCI-727 in the paper: 12 outputs to the servo amplifiers).
pub const DAC_CHANNELS: usize = 12;
/// Motors of the hand: 3 fingers x 4 tendons. Motor `m` is tendon `m % 4` of finger `m / 4`;
/// its position pot is ADC channel `m`, its amplifier DAC channel `m`.
pub const MOTORS: usize = 12;
/// Full-scale count of the 12-bit converters.
pub const COUNTS_MAX: u16 = 4095;
/// DAC count of a zero current reference (mid scale).
pub const DAC_ZERO: u16 = 2048;

/// 16-channel, 12-bit analog input. Channels 0..12 are the motor position pots;
/// 12..16 are spare.
pub trait AnalogInput {
    /// Sample all channels; counts in `0..=4095`.
    fn read_all(&mut self, counts: &mut [u16; ADC_CHANNELS]);
}

/// 12-channel, 12-bit analog output to the motor servo amplifiers (current mode).
pub trait AnalogOutput {
    /// Write the references of all channels; counts in `0..=4095`, [`DAC_ZERO`] = 0 A.
    fn write_all(&mut self, counts: &[u16; DAC_CHANNELS]);
}

/// The hand's safety lines. No defaults: a board driver states what its lines are
/// (through [`HandLines`]), so none is left "not fitted" by omission.
pub trait SafetyLines {
    /// Switch the amplifiers of finger `finger`'s motor group on (they may carry
    /// current) or off.
    fn set_amplifier_enable(&mut self, finger: usize, on: bool);
    /// Whether the hardware emergency-stop chain is open (the amplifiers have lost
    /// their supply).
    fn estop_open(&mut self) -> bool;
}

/// The hand controller's digital lines as embedded-hal 1.0 pins, wired fail safe
/// ([`node_shell::lines`]): an amplifier enable per finger's motor group (high: on)
/// and the hardware emergency-stop chain (high: closed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HandLines<O, I> {
    /// Amplifier enable of each finger's four motors.
    pub amplifier_enable: [O; FINGERS],
    /// The hardware emergency-stop chain.
    pub estop_chain_closed: I,
}

impl<O: OutputPin, I: InputPin> HandLines<O, I> {
    /// Drive finger `finger`'s amplifier enable.
    pub fn set_amplifier_enable(&mut self, finger: usize, on: bool) {
        if let Some(pin) = self.amplifier_enable.get_mut(finger) {
            lines::set_power(pin, on);
        }
    }

    /// Whether the emergency-stop chain is open (or cannot be read).
    pub fn estop_open(&mut self) -> bool {
        !lines::closed(&mut self.estop_chain_closed)
    }
}

/// Monotonic time source for execution-time measurement.
pub trait Clock {
    /// Current time, nanoseconds (monotonic).
    fn now_ns(&mut self) -> u64;
}

/// Linear calibration of a motor position pot: counts <-> tendon excursion.
///
/// The pot sits on the drum (gearbox output); count 0 corresponds to excursion
/// `x_min_m`, count 4095 to `x_max_m` (tendon length taken up by the drum, metres,
/// relative to the tendon being just taut at q = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PotCalibration {
    /// Excursion at count 0, m.
    pub x_min_m: f64,
    /// Excursion at count 4095, m.
    pub x_max_m: f64,
}

impl PotCalibration {
    /// Default range -15 .. +30 mm (11 um per count): covers every joint configuration
    /// plus the stretch at T_max.
    pub const DEFAULT: PotCalibration = PotCalibration {
        x_min_m: -0.015,
        x_max_m: 0.030,
    };

    /// Excursion per count, m.
    pub fn m_per_count(&self) -> f64 {
        (self.x_max_m - self.x_min_m) / COUNTS_MAX as f64
    }

    /// Counts -> excursion, m.
    pub fn to_m(&self, counts: u16) -> f64 {
        self.x_min_m + counts as f64 * self.m_per_count()
    }

    /// Excursion (m) -> counts (real valued, unclamped, unrounded).
    pub fn to_counts_f(&self, x_m: f64) -> f64 {
        (x_m - self.x_min_m) / self.m_per_count()
    }
}

/// Linear scaling of the amplifier references: DAC counts <-> motor current.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DacScaling {
    /// Current at full scale (count 4095 ~ +i_max, count 0 ~ -i_max), A.
    pub i_max_a: f64,
}

impl DacScaling {
    /// +-2 A full scale (about 0.98 mA per count).
    pub const DEFAULT: DacScaling = DacScaling { i_max_a: 2.0 };

    /// Current (A) -> counts, saturated to the converter range.
    pub fn to_counts(&self, i_a: f64) -> u16 {
        let c = DAC_ZERO as f64 + i_a / self.i_max_a * DAC_ZERO as f64;
        let c = if c.is_finite() { c } else { DAC_ZERO as f64 };
        libm::round(c).clamp(0.0, COUNTS_MAX as f64) as u16
    }

    /// Counts -> current, A.
    pub fn to_a(&self, counts: u16) -> f64 {
        (counts as f64 - DAC_ZERO as f64) / DAC_ZERO as f64 * self.i_max_a
    }
}

/// Converters with fixed inputs: the ADC returns `counts`, the DAC writes land in
/// `dac`. For benchmarks, instruction counting and bring-up without hardware.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FixedIo {
    /// What every ADC read returns.
    pub counts: [u16; ADC_CHANNELS],
    /// The last DAC write.
    pub dac: [u16; DAC_CHANNELS],
}

impl FixedIo {
    /// Inputs `counts`, DAC at zero current.
    pub const fn new(counts: [u16; ADC_CHANNELS]) -> Self {
        FixedIo {
            counts,
            dac: [DAC_ZERO; DAC_CHANNELS],
        }
    }
}

impl AnalogInput for FixedIo {
    fn read_all(&mut self, counts: &mut [u16; ADC_CHANNELS]) {
        *counts = self.counts;
    }
}

impl AnalogOutput for FixedIo {
    fn write_all(&mut self, counts: &[u16; DAC_CHANNELS]) {
        self.dac = *counts;
    }
}

/// Fixed converters have no lines: the chain always closed.
impl SafetyLines for FixedIo {
    fn set_amplifier_enable(&mut self, _: usize, _: bool) {}
    fn estop_open(&mut self) -> bool {
        false
    }
}
