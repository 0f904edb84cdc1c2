//! # host-planner: the host side of the hand/arm system
//!
//! The bus tools ([`upload`], [`trace`], [`flash`], [`run`]), the end-to-end demo
//! ([`demo`]) with simulated boards ([`sim`]), and the JSON-lines interfaces
//! ([`kin`], [`mechanics_cli`]). The planner itself is the `planner` crate. See
//! ARCHITECTURE.md.

pub mod demo;
pub mod flash;
pub mod kin;
pub mod mechanics_cli;
pub mod run;
pub mod sim;
pub mod trace;
pub mod upload;
