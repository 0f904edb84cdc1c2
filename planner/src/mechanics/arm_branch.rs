//! The arm's start branch: of the PUMA 560 IK solutions that place the palm at the
//! initial grasp, the one with the most room ([`Puma560::margin_rad`]: to the joint
//! limits and the singularities) while it follows the palm carried over the object's
//! path on one branch (no joint moving by more than [`ARM_BRANCH_JUMP_RAD`] between
//! poses [`PATH_STEP_M`] / [`PATH_STEP_RAD`] apart).
//!
//! The scene picks a first start along the straight path from start to goal
//! (`scene::validate`); the global planner picks again along the path it plans
//! ([`crate::global::global_plan`]).

use robot_model::Puma560;

use super::collision::ARM_BRANCH_JUMP_RAD;
use crate::geometry::Pose;
use crate::geometry::pose::{interpolate_pose, rotation_angle};

/// The carried palm path is followed at a pose every 5 mm of the object's motion ...
pub const PATH_STEP_M: f64 = 0.005;
/// ... and every 2 deg of its rotation.
pub const PATH_STEP_RAD: f64 = 2.0 * core::f64::consts::PI / 180.0;
/// Rooms closer than this count as equal, rad (often the same joint limits them all).
pub const ROOM_TIE_RAD: f64 = 1e-3;

/// The arm's tool poses (arm base frame) that carry the object along the polyline
/// `object_path_world` (object poses, world frame), the palm held on the object as at
/// `object_path_world[0]` with the palm at `palm_world`: a pose every [`PATH_STEP_M`]
/// and [`PATH_STEP_RAD`] of each leg, the first pose excluded.
pub fn carried_tool_path(
    arm_base_world: &Pose,
    palm_world: &Pose,
    object_path_world: &[Pose],
) -> Vec<Pose> {
    let Some(first) = object_path_world.first() else {
        return Vec::new();
    };
    let grasp = first.inverse().compose(palm_world);
    let base = arm_base_world.inverse();
    object_path_world
        .windows(2)
        .flat_map(|leg| {
            let (a, b) = (&leg[0], &leg[1]);
            let steps = ((b.pos_m - a.pos_m).norm() / PATH_STEP_M)
                .max(rotation_angle(a, b) / PATH_STEP_RAD)
                .ceil()
                .max(1.0) as usize;
            (1..=steps).map(move |k| interpolate_pose(a, b, k as f64 / steps as f64))
        })
        .map(|object| base.compose(&object.compose(&grasp)))
        .collect()
}

/// The room the arm keeps following `tool_path` from `q_start_rad` on one branch, rad
/// (the smallest [`Puma560::margin_rad`] along the way); `None` if it loses the branch.
pub fn room_along(arm: &Puma560, q_start_rad: &[f64; 6], tool_path: &[Pose]) -> Option<f64> {
    arm.follow(q_start_rad, tool_path, ARM_BRANCH_JUMP_RAD)
}

/// Of start joints with their room, the index of the one with the most room; rooms
/// within [`ROOM_TIE_RAD`] of the most are equal, and of those the joints nearest zero
/// (Euclidean norm) win. `None` if there is no candidate.
pub fn most_room(candidates: &[([f64; 6], f64)]) -> Option<usize> {
    let best = candidates
        .iter()
        .map(|c| c.1)
        .fold(f64::NEG_INFINITY, f64::max);
    nearest_zero(
        candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| c.1 >= best - ROOM_TIE_RAD)
            .map(|(i, c)| (i, &c.0)),
    )
}

/// Of indexed joints, the index of those nearest zero (Euclidean norm).
pub fn nearest_zero<'a>(joints: impl Iterator<Item = (usize, &'a [f64; 6])>) -> Option<usize> {
    let norm = |q: &[f64; 6]| q.iter().map(|x| x * x).sum::<f64>();
    joints
        .min_by(|x, y| norm(x.1).total_cmp(&norm(y.1)))
        .map(|(i, _)| i)
}
