//! # planner: in-hand object reconfiguration after Vass, Payandeh and Lantos (2000)
//!
//! The offline planner of the system, as a library with no bus in sight: it reads a
//! scene, plans, and returns a [`protocol::plan::Plan`] (the format the boards'
//! parts are split from) with [`Diagnostics`] for reports.
//!
//! ## Modules
//!
//! - [`geometry`]: shapes ([`geometry::shape`]), their surface charts and contact frames
//!   ([`geometry::chart`]), poses ([`geometry::pose`]: robot-model's [`geometry::Pose`],
//!   the one pose type of the crate);
//! - [`scene`]: scene files (the object, table, obstacles, the hand on the arm, the
//!   initial grasp, the goal): their TOML structures, their checks, the validated model;
//! - [`mechanics`]: what the planners evaluate: contact kinematics, contact forces,
//!   collisions and the workspace, one interval of motion;
//! - the planners: [`global`] (A* over the object's pose lattice: the subgoals),
//!   [`local`] (the optimisers over the relative-velocity matrix V), [`pipeline`] (a
//!   whole plan: global, then local per segment);
//! - their products: [`diagnostics`] (`PLAN.diag.json`), [`report`] (SVG plots,
//!   summary), [`bench`](mod@bench) (the bench suite, planners compared); [`files`]
//!   (output files written all or nothing); [`slip`] (a plan's contact slip measured
//!   from its joint angles alone).
//!
//! Dependencies point one way, each module using only those before it:
//! `geometry <- scene <- mechanics <- {global, local} <- diagnostics <- pipeline <-
//! {report, bench}` (`report` needs only `diagnostics`; `files` is used by the products
//! and needs nothing). Within a module the parts do the same (e.g. `local`: options <-
//! problem <- {coarse, planner} <- annealing <- segment).
//!
//! ## Paper concept -> module
//!
//! | paper | where |
//! |---|---|
//! | relative-velocity matrix V (`n` intervals x `k` contacts, quantized values) | [`local::problem::SegmentProblem`], values [`mechanics::contact::RelativeMotion::quantized`] |
//! | energy E(V) (`Kc`, `Ke`, `Kf` and the change, workspace and grasp terms) | [`local::problem::energy_from_parts`], weights [`local::options::Weights`] |
//! | subgoals (graph search in the object's quantized configuration space) | [`global::plan`], [`global::GlobalPlan::subgoals`] |
//! | contact frame, Montana's equations of contact motion | [`geometry::chart`] (frame, curvature forms), [`mechanics::contact`] (the equations, RK4) |
//! | structure matrix (wrench columns `[f; p x f]` of the equilibrium rows) | [`mechanics::forces::wrench_column`], used by the simplex's edge LP ([`mechanics::forces::edge_generators`]), the conic program ([`mechanics::forces::conic`]) and [`mechanics::forces::equilibrium_residual`] |
//! | contact-force LP (eq. 1: min sum of normal forces; pyramid of friction; sliding on the cone boundary) | [`mechanics::forces`] ([`mechanics::forces::solve`]) |
//! | accelerated SA (freeze/heat cycles, memory of minima, the 90%-equal test) | [`local::annealing::AcceleratedSa`], [`local::annealing::AsaController`], [`local::annealing::MinimaMemory`] |
//! | collision model (object, table, obstacles, finger segments; workspace condition) | [`mechanics::collision`] |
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
pub mod playback;
pub mod report;
pub mod scene;
pub mod slip;
pub mod sweep;

pub use mechanics::forces;

// The API the command line and the tests outside this crate use.
pub use bench::{SuiteOptions, SuiteReport, run_suite};
pub use diagnostics::Diagnostics;
pub use local::{Algorithm, parse_algorithm};
pub use pipeline::{PlanError, PlanOptions, PlanOutput, Progress, plan_scene, write_outputs};
pub use report::{ReportError, ReportFiles, report_plan_file};
pub use scene::{PalmMode, Scene, SceneError};
