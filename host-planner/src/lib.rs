//! # host-planner: the host side of the hand/arm system
//!
//! Today: the scriptable kinematics interface ([`kin`]), the mechanics the planner
//! evaluates ([`scene`], [`contact`], [`forces`], [`collision`]), and the end-to-end
//! demo of the communication path ([`demo`]) with simulated boards ([`sim`]). The
//! planners and the upload to real buses arrive with later issues (see
//! ARCHITECTURE.md).

pub mod collision;
pub mod contact;
pub mod demo;
pub mod forces;
pub mod global;
pub mod kin;
pub mod local;
pub mod mechanics_cli;
pub mod planner;
pub mod report;
pub mod scene;
pub mod sim;
pub mod suite;
pub mod trace;
pub mod upload;
