//! Plans for upload tests: smooth, valid, and distinct per `seed` (the workspace's
//! test fixtures, [`test_fixtures`]). The tests upload each board its part
//! (`Plan::split` with the board's part from host-planner's roster), never the whole
//! plan to a board with a control application.

pub use test_fixtures::{arm_plan, arm_plan_q, finger_plan, sealed, test_plan};
