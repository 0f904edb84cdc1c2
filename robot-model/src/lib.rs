#![doc = include_str!("../README.md")]
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![warn(missing_docs)]
// Index loops mirror the joint/tendon indices of the equations.
#![allow(clippy::needless_range_loop)]

pub mod hand;
pub mod limits;
pub mod pose;
pub mod puma560;
pub mod tendon;

pub use hand::{Finger, FingerParams, Hand, HandParams};
pub use limits::{ARM_JOINT_LIMITS, FINGER_JOINT_LIMITS, JointLimit, TENDON_TENSION_RANGE_N};
pub use pose::{Mat3, Pose, Vec3};
pub use puma560::{DriveTerms, Puma560};
pub use tendon::{TendonParams, Tendons};
