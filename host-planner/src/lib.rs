//! # host-planner: the host side of the hand/arm system
//!
//! Today: the scriptable kinematics interface ([`kin`]) and the end-to-end demo of the
//! communication path ([`demo`]) with simulated boards ([`sim`]). The planners, scene
//! model and upload to real buses arrive with later issues (see ARCHITECTURE.md).

pub mod demo;
pub mod kin;
pub mod sim;
