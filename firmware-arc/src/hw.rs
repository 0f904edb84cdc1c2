//! Hardware abstraction: what an ARC board reads and drives, as traits.
//!
//! The real board has a tachio-processor that counts four quadrature encoders and four
//! DACs that set the references of the analog current (torque) loops. The controller
//! code only sees these traits; [`crate::plant`] implements them for the simulated
//! PUMA 560, a board driver implements them for hardware.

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

/// Absolute-position sensors used for homing (the PUMA's potentiometers and the
/// encoders' index channel).
pub trait IndexSensor {
    /// Level of the encoder index channel of `axis` (true once per motor revolution,
    /// over a window of a few counts).
    fn index_pulse(&self, axis: usize) -> bool;
    /// Coarse absolute joint angle from the potentiometer, radians (link side).
    fn potentiometer_rad(&self, axis: usize) -> f64;
}

/// Wrist force/torque sensor (for hybrid position/force control).
pub trait ForceSensor {
    /// Contact force on the tool, newtons, in the arm's base frame.
    fn force_base_n(&self) -> [f64; 3];
}

/// Everything an ARC board needs from its hardware.
pub trait BoardIo: EncoderInput + CurrentOutput + IndexSensor {}

impl<T: EncoderInput + CurrentOutput + IndexSensor> BoardIo for T {}
