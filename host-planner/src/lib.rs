//! # host-planner: the command line of the hand/arm system
//!
//! The end-to-end demo ([`demo`]) and the JSON-lines interfaces ([`kin`],
//! [`mechanics_cli`]). The planner is the `planner` crate, the operations on a
//! running system `host-ops`, the simulated boards `system-sim`. See ARCHITECTURE.md.

pub mod demo;
pub mod kin;
pub mod mechanics_cli;
