//! host-planner: placeholder.
fn main() {}
