//! Collision checks and the workspace condition on the demo scene.

use planner::geometry::Vec3;
use planner::mechanics::collision::{Body, CollisionModel, HandConfig, WorkspaceError};
use planner::mechanics::contact::RelativeMotion;
use planner::mechanics::interval::{IntervalOptions, Mechanics, PalmMotion};
use planner::scene::{DEMO_SCENE, Scene};
use robot_model::Pose;

fn hand_cfg(s: &Scene) -> HandConfig {
    let mut q = [None; 3];
    for (c, qf) in s.contacts.iter().zip(&s.finger_q_rad) {
        q[c.finger] = Some(*qf);
    }
    HandConfig {
        palm_world: s.palm_world,
        finger_q_rad: q,
    }
}

#[test]
fn initial_grasp_is_collision_free_and_moves_collide() {
    let s = Scene::demo();
    let m = CollisionModel::new(&s);
    let cfg = hand_cfg(&s);
    assert!(m.check(&s, &s.object.pose_world, &cfg).is_empty());
    // Object pushed up into the palm.
    let up = Pose::translation(s.object.pose_world.pos_m + Vec3::new(0.0, 0.0, 0.06));
    let c = m.check(&s, &up, &cfg);
    assert!(
        c.iter().any(|c| (c.a, c.b) == (Body::Object, Body::Palm)),
        "{c:?}"
    );
    // Object pushed into a fingertip.
    let side = Pose::translation(s.object.pose_world.pos_m + Vec3::new(0.004, 0.0, 0.0));
    let c = m.check(&s, &side, &cfg);
    assert!(
        c.iter()
            .any(|c| (c.a, c.b) == (Body::Object, Body::Tip { finger: 0 })),
        "{c:?}"
    );
    // Object sunk into the table (top at z = 0.2).
    let low = Pose::translation(Vec3::new(0.5, 0.1, 0.21));
    let c = m.check(&s, &low, &cfg);
    assert!(
        c.iter().any(|c| (c.a, c.b) == (Body::Object, Body::Table)),
        "{c:?}"
    );
}

#[test]
fn obstacle_through_a_finger_link() {
    // A post through link 2 of finger 0: find the link midpoint, put a ball there.
    let s = Scene::demo();
    let pts = s.hand.points_palm_m(0, &s.finger_q_rad[0]).unwrap();
    let mid = s.palm_world.transform_point(&((pts[2] + pts[3]) / 2.0));
    let text = DEMO_SCENE.replace(
        "[arm]",
        &format!(
            "[[world.obstacles]]\nname = \"ball\"\npose = {{ position_m = [{}, {}, {}] }}\nshape = {{ type = \"sphere\", radius_m = 0.004 }}\n\n[arm]",
            mid.x, mid.y, mid.z
        ),
    );
    let s = Scene::parse("t.toml", &text).unwrap();
    let m = CollisionModel::new(&s);
    let c = m.check(&s, &s.object.pose_world, &hand_cfg(&s));
    assert!(
        c.iter()
            .any(|c| c.a == Body::Link { finger: 0, link: 2 } && c.b == Body::Obstacle(0)),
        "{c:?}"
    );
    assert_eq!(c.len(), 1, "{c:?}");
}

#[test]
fn object_out_of_reach_is_a_workspace_error() {
    let s = Scene::demo();
    let mech = Mechanics::new(&s);
    let g = mech.initial_state();
    let far = Pose::translation(s.object.pose_world.pos_m + Vec3::new(0.0, 0.0, -0.1));
    let opts = IntervalOptions {
        palm: PalmMotion::Fixed,
        ..Default::default()
    };
    let r = mech.evaluate_interval(&g, &[RelativeMotion::None; 3], &far, &opts);
    assert!(!r.admissible());
    assert!(
        r.workspace
            .iter()
            .any(|(_, e)| matches!(e, WorkspaceError::Finger { .. })),
        "{:?}",
        r.workspace
    );
    // With the palm following the object the same move is fine for the fingers.
    let opts = IntervalOptions {
        palm: PalmMotion::FollowObject,
        ..Default::default()
    };
    let r = mech.evaluate_interval(&g, &[RelativeMotion::None; 3], &far, &opts);
    assert!(r.workspace.is_empty(), "{:?}", r.workspace);
    assert!(r.admissible(), "{:?} {:?}", r.collisions, r.forces);
}
