//! The example scenes with an obstacle on the straight path (`sphere-over-wall`,
//! `sphere-around-post`, `sphere-up-a-step`): the straight path is not in the scene free space, the
//! whole pipeline plans a detour of the stated size through it, and the plan passes
//! the joint-limit and dense collision checks.

use planner::geometry::pose::interpolate_pose;
use planner::global::SceneSpace;
use planner::pipeline::{PlanOptions, plan_scene};
use planner::scene::Scene;

fn scene(name: &str) -> Scene {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    Scene::load(std::path::Path::new(&format!("{dir}/{name}.toml"))).expect("scene loads")
}

/// The first pose on the straight line from start to goal (100 samples) that is not
/// free, with the reason.
fn straight_path_blocked(scene: &Scene) -> Option<String> {
    let space = SceneSpace::new(scene);
    (0..=100).find_map(|k| {
        let p = interpolate_pose(
            &scene.object.pose_world,
            &scene.object.goal_world,
            k as f64 / 100.0,
        );
        space.blocked(&p)
    })
}

/// Object positions of the plan (every step), m.
fn path(scene: &Scene) -> (Vec<[f64; 3]>, planner::pipeline::PlanOutput) {
    let out = plan_scene(scene, &PlanOptions::default(), &mut |_| {}).expect("the scene plans");
    let pts = out
        .plan
        .steps
        .iter()
        .map(|s| s.object_pose_world.pos_m.map(f64::from))
        .collect();
    (pts, out)
}

fn length(pts: &[[f64; 3]]) -> f64 {
    pts.windows(2)
        .map(|w| {
            (0..3)
                .map(|i| (w[1][i] - w[0][i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

#[test]
fn the_ball_is_lifted_over_the_wall() {
    let s = scene("sphere-over-wall");
    let why = straight_path_blocked(&s).expect("the wall blocks the straight path");
    assert!(why.contains("Obstacle(0)"), "{why}");
    let (pts, out) = path(&s);
    let z0 = s.object.pose_world.pos_m.z;
    let lift = pts.iter().map(|p| p[2] - z0).fold(0.0, f64::max);
    let len = length(&pts);
    println!("lift {:.3} m, path {:.3} m for 0.18 m", lift, len);
    // The wall's top is 10 mm above the ball's bottom, with 5 mm of clearance: the
    // ball rises at least 15 mm (more, since the fingertips hang below the equator;
    // measured 30 mm), so the path, up to the wall's middle and down again, is at
    // least 2 |(0.09, 0.015)| m. Measured 0.19 m (the lattice staircase: 0.24 m).
    assert!((0.015..=0.05).contains(&lift), "lift {lift}");
    let shortest = 2.0 * 0.09f64.hypot(0.015);
    assert!(
        len > shortest && len < 0.21,
        "path {len}, at least {shortest}"
    );
    let end = pts.last().unwrap();
    assert!(
        (end[1] - 0.18).abs() < 1e-4 && (end[2] - z0).abs() < 1e-4,
        "{end:?}"
    );
    assert_eq!(out.diagnostics.sweep.checks, out.plan.steps.len());
    assert_eq!(topology::limits::check_plan(&out.plan), Ok(()));
}

#[test]
fn the_ball_is_carried_around_the_post() {
    let s = scene("sphere-around-post");
    let why = straight_path_blocked(&s).expect("the post blocks the straight path");
    assert!(why.contains("Obstacle(0)"), "{why}");
    let (pts, out) = path(&s);
    let x0 = s.object.pose_world.pos_m.x;
    let aside = pts.iter().map(|p| (p[0] - x0).abs()).fold(0.0, f64::max);
    let rise = pts
        .iter()
        .map(|p| (p[2] - s.object.pose_world.pos_m.z).abs())
        .fold(0.0, f64::max);
    let len = length(&pts);
    println!(
        "aside {:.3} m, rise {:.3} m, path {:.3} m for 0.16 m",
        aside, rise, len
    );
    // Around, not over (the post reaches up to the palm): measured 60 mm aside, a
    // path of 0.26 m (the lattice staircase: 0.28 m).
    assert!((0.045..=0.09).contains(&aside), "aside {aside}");
    assert!(rise < 1e-6, "rise {rise}");
    assert!(len > 0.2 && len < 0.35, "path {len}");
    assert_eq!(out.diagnostics.sweep.checks, out.plan.steps.len());
    assert_eq!(topology::limits::check_plan(&out.plan), Ok(()));
}

#[test]
fn the_ball_is_lifted_before_it_passes_the_step() {
    let s = scene("sphere-up-a-step");
    let why = straight_path_blocked(&s).expect("the step's edge blocks the straight path");
    assert!(why.contains("Obstacle(0)"), "{why}");
    let (pts, out) = path(&s);
    let (a, b) = (s.object.pose_world.pos_m, s.object.goal_world.pos_m);
    // Where the straight line is at height z, the plan is higher: the ball rises
    // first, then moves up and across. Measured: 10 mm above the line at mid-way.
    let above = |p: &[f64; 3]| {
        let along = (p[1] - a.y) / (b.y - a.y);
        p[2] - (a.z + along * (b.z - a.z))
    };
    let mid = pts
        .iter()
        .find(|p| p[1] >= (a.y + b.y) / 2.0)
        .expect("the plan passes mid-way");
    println!("mid-way {:.4} m above the straight line", above(mid));
    assert!(above(mid) > 0.005, "{mid:?}");
    assert!(
        pts.iter().all(|p| above(p) > -1e-6),
        "below the straight line"
    );
    let end = pts.last().unwrap();
    assert!(
        (end[1] - b.y).abs() < 1e-4 && (end[2] - b.z).abs() < 1e-4,
        "{end:?}"
    );
    // Three segments of the scene's 1 s: the plan the QEMU run suite executes.
    assert_eq!(out.diagnostics.segments.len(), 3);
    assert!((f64::from(out.plan.header.duration_s) - 3.0).abs() < 1e-6);
    assert_eq!(out.diagnostics.sweep.checks, out.plan.steps.len());
    assert_eq!(topology::limits::check_plan(&out.plan), Ok(()));
}
