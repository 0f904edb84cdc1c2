#![doc = include_str!("../README.md")]
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]

pub mod adaptive;
pub mod app;
pub mod axis;
pub mod ctc;
pub mod drive;
pub mod force_sensor;
pub mod hw;
pub mod hybrid;
pub mod plant;
pub mod player;

pub use app::{ArcApp, ArcConfig, ControlMode};
pub use axis::{
    AntiWindup, Axis, AxisError, AxisInput, AxisLimits, AxisState, CascadeGains, HomingMethod,
};
pub use drive::AxisDrive;
pub use hw::{BoardIo, CurrentOutput, EncoderInput, ForceSensor, IndexSensor};
pub use plant::{PumaPlant, SimBoard};
