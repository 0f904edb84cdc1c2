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
        arm_q_rad: Some(s.arm_q_rad),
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

/// The demo scene with a ball obstacle of radius `r` at `at` (world).
fn demo_with_ball(at: &Vec3, r: f64) -> Scene {
    let text = DEMO_SCENE.replace(
        "[arm]",
        &format!(
            "[[world.obstacles]]\nname = \"ball\"\npose = {{ position_m = [{}, {}, {}] }}\nshape = {{ type = \"sphere\", radius_m = {r} }}\n\n[arm]",
            at.x, at.y, at.z
        ),
    );
    Scene::parse("t.toml", &text).unwrap()
}

#[test]
fn an_obstacle_through_the_forearm_is_caught_only_with_the_arm() {
    // A 2 cm ball on the forearm's axis halfway along it, far from hand and object.
    let s = Scene::demo();
    let [_, _, fore] = s.arm.link_capsules(&s.arm_q_rad);
    let mid = s
        .arm_base_world
        .transform_point(&((fore.a_m + fore.b_m) / 2.0));
    assert!((mid - s.palm_world.pos_m).norm() > 0.15, "{mid:?}");
    let s = demo_with_ball(&mid, 0.02);
    let m = CollisionModel::new(&s);
    let c = m.check(&s, &s.object.pose_world, &hand_cfg(&s));
    assert_eq!(c.len(), 1, "{c:?}");
    assert_eq!(
        (c[0].a, c[0].b),
        (Body::ArmLink { link: 3 }, Body::Obstacle(0))
    );
    // Capsule radius plus ball radius deep, to parry's f32.
    let depth = planner_arm_radius(3) + 0.02;
    assert!((c[0].depth_m - depth).abs() < 1e-5, "{c:?}");
    let no_arm = HandConfig {
        arm_q_rad: None,
        ..hand_cfg(&s)
    };
    assert!(m.check(&s, &s.object.pose_world, &no_arm).is_empty());
    // Moved off the axis by the sum of the radii, the default clearance (half the
    // check spacing) and 1 mm: free.
    let [_, upper, _] = s.arm.link_capsules(&s.arm_q_rad);
    let axis = (fore.b_m - fore.a_m).normalize();
    let side = axis.cross(&(upper.b_m - upper.a_m)).normalize();
    let off = depth + m.obstacle_clearance_m + 1e-3;
    let s = demo_with_ball(&(mid + s.arm_base_world.rot * side * off), 0.02);
    let m = CollisionModel::new(&s);
    assert!(m.check(&s, &s.object.pose_world, &hand_cfg(&s)).is_empty());
}

fn planner_arm_radius(link: usize) -> f64 {
    robot_model::puma560::LINK_CAPSULE_RADII_M[link - 1]
}

#[test]
fn an_obstacle_clearance_keeps_bodies_that_far_away() {
    // A 2 cm ball 3 mm off the forearm's surface: free at the default clearance (half
    // the 5 mm check spacing), reported 3 mm away inside a 5 mm clearance (the global
    // planner's).
    let s = Scene::demo();
    let [_, upper, fore] = s.arm.link_capsules(&s.arm_q_rad);
    let mid = (fore.a_m + fore.b_m) / 2.0;
    let side = (fore.b_m - fore.a_m)
        .cross(&(upper.b_m - upper.a_m))
        .normalize();
    let gap = 0.003;
    let at = s
        .arm_base_world
        .transform_point(&(mid + side * (planner_arm_radius(3) + 0.02 + gap)));
    let s = demo_with_ball(&at, 0.02);
    let mut m = CollisionModel::new(&s);
    assert_eq!(m.obstacle_clearance_m, 0.0025);
    assert!(m.check(&s, &s.object.pose_world, &hand_cfg(&s)).is_empty());
    m.obstacle_clearance_m = planner::global::OBSTACLE_CLEARANCE_M;
    assert_eq!(m.obstacle_clearance_m, 0.005);
    let c = m.check(&s, &s.object.pose_world, &hand_cfg(&s));
    assert_eq!(c.len(), 1, "{c:?}");
    assert_eq!(
        (c[0].a, c[0].b),
        (Body::ArmLink { link: 3 }, Body::Obstacle(0))
    );
    assert!((c[0].depth_m + gap).abs() < 1e-5, "{c:?}");
}
