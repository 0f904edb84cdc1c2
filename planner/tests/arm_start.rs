//! The arm's start branch along the global path: of every IK solution of the initial
//! palm pose, the global planner starts the arm on the one with the most room (margin to
//! the joint limits and singularities) along the path planned on its own branch, and
//! the plan's steps stay on that branch.

use planner::geometry::Pose;
use planner::geometry::pose::interpolate_pose;
use planner::global::{self, SceneSpace};
use planner::mechanics::collision::ARM_BRANCH_JUMP_RAD;
use planner::pipeline::{PlanOptions, plan_scene};
use planner::scene::Scene;

fn scene(name: &str) -> Scene {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    Scene::load(std::path::Path::new(&format!("{dir}/{name}.toml"))).expect("scene loads")
}

/// The room along the palm carried over the object path `path`, followed from `q` at
/// a pose every millimetre and half degree (four times finer than the planner).
fn room_along(scene: &Scene, q: &[f64; 6], path: &[Pose]) -> Option<f64> {
    let grasp = scene.object.pose_world.inverse().compose(&scene.palm_world);
    let base = scene.arm_base_world.inverse();
    let mut tools = Vec::new();
    for leg in path.windows(2) {
        let angle = planner::geometry::pose::rotation_angle(&leg[0], &leg[1]);
        let n = ((leg[1].pos_m - leg[0].pos_m).norm() / 1e-3)
            .max(angle / 0.5f64.to_radians())
            .ceil()
            .max(1.0) as usize;
        for k in 1..=n {
            let object = interpolate_pose(&leg[0], &leg[1], k as f64 / n as f64);
            tools.push(base.compose(&object.compose(&grasp)));
        }
    }
    scene.arm.follow(q, &tools, ARM_BRANCH_JUMP_RAD)
}

/// The post scene with the arm's base turned 240 deg about z: the object's path lies
/// behind the arm's shoulder, where the straight path and the detour favour different
/// branches.
fn post_behind_the_shoulder() -> Scene {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/sphere-around-post.toml"
    );
    let text = std::fs::read_to_string(path).expect("the scene file");
    let turned = text.replace(
        "base = { position_m = [0.0, 0.0, 0.0], rpy_deg = [0.0, 0.0, 0.0] }",
        "base = { position_m = [0.0, 0.0, 0.0], rpy_deg = [0.0, 0.0, 240.0] }",
    );
    assert_ne!(turned, text, "the base line is in the scene");
    Scene::parse("post-behind-the-shoulder.toml", &turned).expect("the turned scene")
}

/// The start with the most room along the path planned on its branch, of every IK
/// solution of the initial palm pose, for the example scenes and a turned one where
/// it is not the start chosen along the straight path.
#[test]
fn the_arm_starts_on_the_branch_with_the_most_room_along_its_own_path() {
    let cases = [
        "sphere-rotate",
        "sphere-over-wall",
        "sphere-around-post",
        "sphere-up-a-step",
        "sphere-turn-120",
    ]
    .map(|name| (name, scene(name)))
    .into_iter()
    .chain([("post behind the shoulder", post_behind_the_shoulder())]);
    for (name, s) in cases {
        let (chosen_plan, chosen) = global::global_plan(&s, None).expect("a global path");
        let chosen_room = room_along(&s, &chosen.q_rad, &chosen_plan.path).expect("on branch");
        let tool = s.arm_base_world.inverse().compose(&s.palm_world);
        let sols = s.arm.ik(&tool, 0.0).expect("the start is reachable");
        let mut rooms = Vec::new();
        for sol in sols.iter() {
            let Ok(p) = global::plan(
                &s.object.pose_world,
                &s.object.goal_world,
                &SceneSpace::with_arm_start(&s, sol.q_rad),
                &global::global_options(&s),
            ) else {
                continue;
            };
            if let Some(r) = room_along(&s, &sol.q_rad, &p.path) {
                rooms.push(r);
                // The planner follows at 5 mm / 2 deg: its rooms and these finer ones
                // differ by what the margins change between its poses.
                assert!(
                    chosen_room >= r - 2e-3,
                    "{name}: chosen start has {chosen_room:.4} rad of room, {:?} has {r:.4}",
                    sol.q_rad
                );
            }
        }
        println!(
            "{name}: {} branches with a path, rooms {rooms:.3?}, chosen {chosen_room:.3} rad (planner {:.3?}), {} the scene's straight-path choice",
            rooms.len(),
            chosen.room_rad,
            if chosen.q_rad == s.arm_q_rad {
                "same as"
            } else {
                "not"
            }
        );
        assert!(chosen_room > 0.0, "{name}");
        assert!(chosen_room <= s.arm.margin_rad(&chosen.q_rad) + 1e-12);
        if name == "post behind the shoulder" {
            // Along the straight path another branch has more room; along the paths
            // the planner can take, this one.
            assert_ne!(chosen.q_rad, s.arm_q_rad, "{name}");
            let straight = [s.object.pose_world, s.object.goal_world];
            let along_straight = |q: &[f64; 6]| room_along(&s, q, &straight).unwrap_or(-1.0);
            assert!(
                along_straight(&s.arm_q_rad) > along_straight(&chosen.q_rad) + 1e-3,
                "{name}"
            );
        }
    }
}

/// The plan starts the arm at the chosen joints (here not the scene's first choice)
/// and keeps its branch: no arm joint moves by more than a tenth of the branch-jump
/// threshold between two steps.
#[test]
fn the_plan_starts_on_the_chosen_branch_and_keeps_it() {
    let s = post_behind_the_shoulder();
    let (_, chosen) = global::global_plan(&s, None).expect("a global path");
    assert_ne!(chosen.q_rad, s.arm_q_rad);
    let out = plan_scene(&s, &PlanOptions::default(), &mut |_| {}).expect("plans");
    assert_eq!(out.diagnostics.global.arm_start_q_rad, chosen.q_rad);
    let first = out.plan.steps[0].arm_joints_rad.map(f64::from);
    for j in 0..6 {
        assert!(
            (first[j] - chosen.q_rad[j]).abs() < 1e-5,
            "joint {j}: {first:?}"
        );
    }
    for w in out.plan.steps.windows(2) {
        for j in 0..6 {
            let dq = f64::from(w[1].arm_joints_rad[j] - w[0].arm_joints_rad[j]);
            assert!(
                dq.abs() < ARM_BRANCH_JUMP_RAD / 10.0,
                "joint {j} jumps {dq}"
            );
        }
    }
}
