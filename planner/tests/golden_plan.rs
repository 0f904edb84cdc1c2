//! The recorded plans, byte for byte: planning each scene of `examples/scenes/` that has
//! a recorded plan in `examples/plans/` with the default options gives exactly the
//! recorded file. The QEMU run suite executes these files: `sphere-rotate.plan` (the
//! demo scene, whose CRC-32 the README quotes) and `sphere-up-a-step.plan` (an
//! obstacle on the straight path).
//!
//! A deliberate planner change that changes a plan re-records it:
//! `cargo run --release -p host-planner -- plan examples/scenes/NAME.toml -o
//! examples/plans/NAME.plan` (then delete the `.json` files it writes beside it, and
//! update the CRC here, and for the demo in the README).

use planner::{PlanOptions, Scene, plan_scene};

/// Plans `scene` and compares the encoding with the recorded bytes and their CRC-32.
fn plans_the_recorded_bytes(scene: &Scene, recorded: &[u8], recorded_crc32: u32) {
    assert_eq!(
        protocol::crc::crc32(recorded),
        recorded_crc32,
        "the recorded file of {}",
        scene.name
    );
    let out = plan_scene(scene, &PlanOptions::default(), &mut |_| {}).expect("plans");
    let bytes = out.plan.encode().expect("encodes");
    assert_eq!(
        protocol::crc::crc32(&bytes),
        recorded_crc32,
        "the plan of {} changed: {} bytes, {} steps",
        scene.name,
        bytes.len(),
        out.plan.steps.len()
    );
    assert_eq!(bytes, recorded);
}

#[test]
fn demo_scene_plans_the_recorded_bytes() {
    plans_the_recorded_bytes(
        &Scene::demo(),
        include_bytes!("../../examples/plans/sphere-rotate.plan"),
        0x11e6_d53a,
    );
}

#[test]
fn step_scene_plans_the_recorded_bytes() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/sphere-up-a-step.toml"
    );
    plans_the_recorded_bytes(
        &Scene::load(std::path::Path::new(path)).expect("the scene loads"),
        include_bytes!("../../examples/plans/sphere-up-a-step.plan"),
        0x5de9_4b23,
    );
}
