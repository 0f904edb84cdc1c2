//! # planner: in-hand object reconfiguration after Vass, Payandeh and Lantos (2000)
//!
//! The offline planner of the system, as a library with no bus in sight: it reads a
//! scene, plans, and returns a [`protocol::plan::Plan`] (the format the boards'
//! parts are split from) with [`Diagnostics`] for reports.
//!
//! - the mechanics the planners evaluate: [`scene`] (scene files, the object, table,
//!   obstacles, the hand on the arm; [`scene::interval`], one interval of rolling and
//!   sliding), [`contact`] (Montana's contact kinematics), [`forces`] (the minimal
//!   contact forces, LP/SOCP), [`collision`] (parry3d, workspace);
//! - the planners: [`global`] (A* over the object's pose lattice: the subgoals),
//!   [`local`] (simulated annealing over the relative-velocity matrix V;
//!   [`block_space`], the accelerated SA's coarse phase), [`pipeline`] (a whole plan:
//!   global, then local per segment);
//! - their products: [`report`] (SVG plots, summary), [`suite`] (the bench suite).
//!
//! See `PLANNER.md` and `MECHANICS.md` in this crate.

pub mod block_space;
pub mod collision;
pub mod contact;
pub mod forces;
pub mod global;
pub mod local;
pub mod pipeline;
pub mod report;
pub mod scene;
pub mod suite;

// The API the command line and the tests outside this crate use.
pub use local::Algorithm;
pub use pipeline::{
    Diagnostics, PlanError, PlanOptions, PlanOutput, Progress, parse_algorithm, plan_scene,
    write_outputs,
};
pub use report::{ReportError, ReportFiles, report_plan_file};
pub use scene::{Scene, SceneError};
pub use suite::{SuiteOptions, SuiteReport, run_suite};
