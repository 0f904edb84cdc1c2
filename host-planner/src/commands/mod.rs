//! One module per subcommand: its arguments (clap) and the function that runs it.
//! Every function returns the exit status of a success or a [`crate::error::CliError`].

pub mod demo;
pub mod flash;
pub mod forces;
pub mod kin;
pub mod plan;
pub mod run;
pub mod trace;
pub mod upload;
