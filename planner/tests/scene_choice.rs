//! The scenes where the palm mode matters (`examples/scenes/sphere-turn-120`,
//! `sphere-tilt`, `cylinder-tilt`): the coordinated realisation plans them and its rolling
//! contacts roll, while each shortcut (the palm carrying the object rigidly, or the palm
//! fixed) is refused or gives a plan whose rolling contacts slip more than they travel.
//! The slip is measured from the plans' joint angles alone (`planner::slip`), not from the
//! planner's own bookkeeping.

use planner::mechanics::collision::ARM_BRANCH_JUMP_RAD;
use planner::mechanics::interval::PalmMotion;
use planner::slip::{FingerSlip, SlipOptions, measure};
use planner::{PlanError, PlanOptions, Scene, plan_scene};
use protocol::plan::Plan;

fn scene(name: &str) -> Scene {
    let path = format!(
        "{}/../examples/scenes/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    Scene::load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{e}"))
}

fn plan(scene: &Scene, palm: PalmMotion) -> Result<(Plan, Vec<FingerSlip>), PlanError> {
    let mut options = PlanOptions::default();
    options.local.palm = Some(palm);
    let out = plan_scene(scene, &options, &mut |_| {})?;
    assert_continuous_arm(&scene.name, &out.plan);
    let slips = measure(scene, &out.plan, &SlipOptions::default()).expect("measured");
    Ok((out.plan, slips))
}

/// Every step's arm joints within the branch-jump bound of the previous step's: what
/// the planner accepts is a motion the arm can follow.
fn assert_continuous_arm(name: &str, plan: &Plan) {
    for (i, pair) in plan.steps.windows(2).enumerate() {
        for j in 0..6 {
            let d = f64::from(pair[1].arm_joints_rad[j] - pair[0].arm_joints_rad[j]).abs();
            assert!(
                d <= ARM_BRANCH_JUMP_RAD,
                "{name}: arm joint {} moves {d:.3} rad from step {i} to {}",
                j + 1,
                i + 1
            );
        }
    }
}

/// The coordinated plan rolls: every finger's rolling contact slips at most 10 % of its
/// travel, or 0.2 mm where it hardly travels (the joints' linear interpolation between
/// plan steps lets a resting contact drift by about 0.15 mm and come back).
fn assert_rolls(name: &str, slips: &[FingerSlip]) {
    for s in slips {
        let r = &s.rolling;
        println!(
            "{name} coordinated finger {}: rolling slip {:.3} mm over {:.3} mm",
            s.finger,
            r.slip_m * 1e3,
            r.travel_m * 1e3
        );
        assert!(r.slip_m <= (0.1 * r.travel_m).max(2e-4), "{name}: {s:?}");
    }
}

/// A shortcut fails the task: refused, or some finger's "rolling" contact slips more
/// than it travels. Returns the refusal, if any.
fn shortcut_fails(
    name: &str,
    palm: PalmMotion,
    r: Result<(Plan, Vec<FingerSlip>), PlanError>,
) -> Option<String> {
    match r {
        Err(e) => {
            println!("{name} {palm:?}: refused: {e}");
            assert!(matches!(e, PlanError::LocalFailure { .. }), "{name}: {e}");
            Some(e.to_string())
        }
        Ok((_, slips)) => {
            let worst = slips
                .iter()
                .map(|s| s.rolling.slip_m / s.rolling.travel_m.max(1e-9))
                .fold(0.0, f64::max);
            println!("{name} {palm:?}: plans; worst rolling slip / travel {worst:.2}");
            assert!(
                worst > 1.0,
                "{name} {palm:?}: rolls within its travel ({worst:.2})"
            );
            None
        }
    }
}

#[test]
fn a_120_degree_turn_needs_the_coordinated_realisation() {
    let s = scene("sphere-turn-120");
    let (plan_c, slips) = plan(&s, PalmMotion::Coordinated).unwrap_or_else(|e| panic!("{e}"));
    assert_rolls(&s.name, &slips);
    // The sliding role passes between the fingers more than once.
    let sliders: Vec<u8> = plan_c.steps.iter().map(|st| st.sliding_finger).collect();
    let switches = sliders.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(switches >= 3, "{sliders:?}");
    // Carrying the ball rigidly: the arm's start branch leaves joint 6 room for the
    // whole turn, and the plan's rolling contacts slip more than they travel.
    assert!(
        shortcut_fails(
            &s.name,
            PalmMotion::FollowObject,
            plan(&s, PalmMotion::FollowObject),
        )
        .is_none()
    );
    shortcut_fails(&s.name, PalmMotion::Fixed, plan(&s, PalmMotion::Fixed)).expect("refused");
}

#[test]
fn a_tilted_ball_rolls_only_with_the_coordinated_realisation() {
    let s = scene("sphere-tilt");
    let (_, slips) = plan(&s, PalmMotion::Coordinated).unwrap_or_else(|e| panic!("{e}"));
    assert_rolls(&s.name, &slips);
    assert!(
        shortcut_fails(
            &s.name,
            PalmMotion::FollowObject,
            plan(&s, PalmMotion::FollowObject)
        )
        .is_none()
    );
    let fixed =
        shortcut_fails(&s.name, PalmMotion::Fixed, plan(&s, PalmMotion::Fixed)).expect("refused");
    assert!(fixed.contains("out of reach"), "{fixed}");
}

#[test]
fn a_tilted_cylinder_rolls_only_with_the_coordinated_realisation() {
    let s = scene("cylinder-tilt");
    let (_, slips) = plan(&s, PalmMotion::Coordinated).unwrap_or_else(|e| panic!("{e}"));
    assert_rolls(&s.name, &slips);
    for palm in [PalmMotion::FollowObject, PalmMotion::Fixed] {
        shortcut_fails(&s.name, palm, plan(&s, palm));
    }
}
