//! # planner: in-hand object reconfiguration after Vass, Payandeh and Lantos (2000)
//!
//! The offline planner of the system, as a library with no bus in sight: it reads a
//! scene, plans, and returns a [`protocol::plan::Plan`] (the format the boards'
//! parts are split from) with [`Diagnostics`] for reports.
//!
//! - [`geometry`]: shapes, their surface charts, poses;
//! - [`scene`]: scene files (the object, table, obstacles, the hand on the arm, the
//!   initial grasp, the goal) and their validation;
//! - [`mechanics`]: what the planners evaluate: contact kinematics, contact forces,
//!   collisions and the workspace, one interval of motion;
//! - the planners: [`global`] (A* over the object's pose lattice: the subgoals),
//!   [`local`] (the optimisers over the relative-velocity matrix V), [`pipeline`] (a
//!   whole plan: global, then local per segment);
//! - their products: [`diagnostics`] (`PLAN.diag.json`), [`report`] (SVG plots,
//!   summary), [`bench`] (the bench suite); [`files`] (output files).
//!
//! See `PLANNER.md` and `MECHANICS.md` in this crate.

pub mod bench;
pub mod diagnostics;
pub mod files;
pub mod geometry;
pub mod global;
pub mod local;
pub mod mechanics;
pub mod pipeline;
pub mod report;
pub mod scene;

pub use mechanics::forces;

// The API the command line and the tests outside this crate use.
pub use bench::{SuiteOptions, SuiteReport, run_suite};
pub use diagnostics::Diagnostics;
pub use local::{Algorithm, parse_algorithm};
pub use pipeline::{PlanError, PlanOptions, PlanOutput, Progress, plan_scene, write_outputs};
pub use report::{ReportError, ReportFiles, report_plan_file};
pub use scene::{Scene, SceneError};
