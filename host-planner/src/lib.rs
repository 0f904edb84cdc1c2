//! # host-planner: the host side of the hand/arm system
//!
//! The mechanics the planners evaluate ([`scene`], [`contact`], [`forces`],
//! [`collision`]), the planners ([`global`], [`local`], [`planner`]), reports and the
//! bench suite ([`report`], [`suite`]), the bus tools ([`upload`], [`trace`]), the
//! end-to-end demo ([`demo`]) with simulated boards ([`sim`]), and the JSON-lines
//! interfaces ([`kin`], [`mechanics_cli`]). See ARCHITECTURE.md.

pub mod block_space;
pub mod collision;
pub mod contact;
pub mod demo;
pub mod flash;
pub mod forces;
pub mod global;
pub mod kin;
pub mod local;
pub mod mechanics_cli;
pub mod planner;
pub mod report;
pub mod run;
pub mod scene;
pub mod sim;
pub mod suite;
pub mod trace;
pub mod upload;
