#![doc = include_str!("../README.md")]
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

pub mod app;
pub mod control;
pub mod hw;
pub mod plant;
pub mod player;
pub mod prng;
pub mod sched;

pub use app::{AppConfig, TendonApp};
pub use control::{ControlParams, DriveMode, HandController};
pub use hw::{AnalogInput, AnalogOutput, Clock};
pub use plant::{HandPlant, MotorFault, PlantParams};
pub use player::PlanPlayer;
pub use sched::{Executive, TaskId};

/// Fingers of the hand.
pub const FINGERS: usize = robot_model::hand::FINGERS;

/// Why a firmware component could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FirmwareError {
    /// The hand parameters are invalid.
    Hand(robot_model::hand::HandError),
    /// A controller/plant/scheduler parameter is out of range.
    InvalidParameter,
}

impl core::fmt::Display for FirmwareError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FirmwareError::Hand(e) => write!(f, "invalid hand parameters: {e}"),
            FirmwareError::InvalidParameter => f.write_str("parameter out of range"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FirmwareError {}
