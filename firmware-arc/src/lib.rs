#![doc = include_str!("../README.md")]
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

pub mod axis;
pub mod ctc;
pub mod drive;
pub mod hw;
pub mod plant;

pub use axis::{
    AntiWindup, Axis, AxisError, AxisInput, AxisLimits, AxisState, CascadeGains, HomingMethod,
};
pub use drive::AxisDrive;
pub use hw::{BoardIo, CurrentOutput, EncoderInput, ForceSensor, IndexSensor};
