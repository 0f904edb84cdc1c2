//! The demo scene's plan, byte for byte: planning `examples/scenes/sphere-rotate.toml`
//! with the default options gives exactly the recorded `examples/plans/sphere-rotate.plan`
//! (the plan the QEMU run suite executes), whose CRC-32 the README quotes.
//!
//! A deliberate planner change that changes the plan re-records it:
//! `cargo run --release -p host-planner -- plan examples/scenes/sphere-rotate.toml -o
//! examples/plans/sphere-rotate.plan` (then delete the `.json` files it writes beside it,
//! and update the CRC here and in the README).

use planner::{PlanOptions, Scene, plan_scene};

const RECORDED: &[u8] = include_bytes!("../../examples/plans/sphere-rotate.plan");
const RECORDED_CRC32: u32 = 0x11e6_d53a;

#[test]
fn demo_scene_plans_the_recorded_bytes() {
    assert_eq!(
        protocol::crc::crc32(RECORDED),
        RECORDED_CRC32,
        "the recorded file"
    );
    let out = plan_scene(&Scene::demo(), &PlanOptions::default(), &mut |_| {}).expect("plans");
    let bytes = out.plan.encode().expect("encodes");
    assert_eq!(
        protocol::crc::crc32(&bytes),
        RECORDED_CRC32,
        "the demo plan changed: {} bytes, {} steps",
        bytes.len(),
        out.plan.steps.len()
    );
    assert_eq!(bytes, RECORDED);
}
