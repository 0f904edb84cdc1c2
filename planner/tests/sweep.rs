//! The dense check of the motion between a plan's steps: an obstacle that two steps
//! straddle is found between them, where checking the steps alone sees nothing, and the
//! checks it makes are spaced within the scene's bound.

use planner::geometry::{Shape, Vec3};
use planner::mechanics::collision::{Body, CollisionModel, HandConfig};
use planner::playback::Playback;
use planner::scene::{Obstacle, Scene};
use planner::sweep::Sweep;
use protocol::plan::Plan;
use robot_model::Pose;

/// The demo's first step, then the arm's joint 1 turned by 0.5 rad one second later:
/// the palm swings about 0.25 m sideways between two steps.
fn swing_plan() -> Plan {
    let first = Plan::decode(include_bytes!("../../examples/plans/sphere-rotate.plan"))
        .expect("demo plan")
        .steps[0];
    let mut second = first;
    second.t_s = 1.0;
    second.arm_joints_rad[0] += 0.5;
    Plan::new(vec![first, second])
}

/// A 2 mm plate where the palm passes half way.
fn plate_in_the_way(scene: &Scene, plan: &Plan) -> Obstacle {
    let mid = Playback::new(plan).at(0, 0.5);
    let palm = mid.palm_world(scene);
    let at = palm.transform_point(&Vec3::new(0.0, 0.0, -scene.palm_thickness_m / 2.0));
    Obstacle {
        name: "plate".into(),
        shape: Shape::RoundedBox {
            half_extents_m: [0.001, 0.01, 0.01],
            edge_radius_m: 0.0,
        },
        pose_world: Pose::translation(at),
    }
}

fn hand_at(scene: &Scene, arm: [f64; 6], fingers: [[f64; 3]; 3]) -> HandConfig {
    let mut finger_q_rad = [None; 3];
    for c in &scene.contacts {
        finger_q_rad[c.finger] = Some(fingers[c.finger]);
    }
    HandConfig {
        palm_world: scene.arm_base_world.compose(&scene.arm.fk(&arm)),
        finger_q_rad,
        arm_q_rad: Some(arm),
    }
}

#[test]
fn an_obstacle_between_two_steps_is_found_between_them() {
    let mut scene = Scene::demo();
    let plan = swing_plan();
    scene.obstacles.push(plate_in_the_way(&scene, &plan));
    let plate = Body::Obstacle(scene.obstacles.len() - 1);

    // Checking the two steps alone (with the same clearance) finds nothing.
    let model = CollisionModel::new(&scene);
    assert_eq!(
        model.obstacle_clearance_m,
        scene.check_spacing.distance_m / 2.0
    );
    let playback = Playback::new(&plan);
    for u in [0.0, 1.0] {
        let p = playback.at(0, u);
        let hits = model.check(
            &scene,
            &p.object_world,
            &hand_at(&scene, p.arm_q_rad, p.finger_q_rad),
        );
        assert!(
            hits.iter().all(|c| c.a != plate && c.b != plate),
            "step at u = {u}: {hits:?}"
        );
    }

    let found = Sweep::new(&scene)
        .check(&plan)
        .expect_err("the plate is in the way");
    println!("{found}");
    assert!(
        found.collision.a == plate || found.collision.b == plate,
        "{found}"
    );
    assert_eq!(found.step, 0);
    assert!(found.t_s > 0.1 && found.t_s < 0.9, "{found}");
    assert!(found.to_string().contains("Obstacle"), "{found}");
}

#[test]
fn checks_are_spaced_within_the_scene_bound() {
    let scene = Scene::demo();
    let plan = swing_plan();
    let report = Sweep::new(&scene).check(&plan).expect("nothing in the way");
    println!("{report:?}");
    let bound = scene.check_spacing;
    assert!(report.max_spacing_m <= bound.distance_m, "{report:?}");
    assert!(report.max_spacing_rad <= bound.angle_rad, "{report:?}");
    // The forearm's far end swings about 0.5 rad x 0.6 m: at 5 mm per check that is at
    // least 60 checks, and bisection at most doubles the count needed.
    assert!(
        report.checks >= 60 && report.checks <= 2 * 256,
        "{report:?}"
    );
    assert_eq!(report.clearance_m, bound.distance_m / 2.0);
}
