//! What a finger can push with: the paper's step 3 ("the contact forces at the sliding
//! finger must be realisable by its three joints") as linear limits on the contact
//! force, for the force LP ([`super::forces::solve_limited`]).
//!
//! A finger applying force `f` (object frame) to the object at its tip needs the joint
//! torques `tau = J^T R_palm^T R_obj f` (`J` the positional Jacobian of the tip centre
//! in the palm frame, [`robot_model::hand::Hand::jacobian_palm`]), linear in `f`. The
//! limits are rows on `tau` mapped to rows on `f`:
//!
//! - the joint torque limit `|tau_k| <= tau_max` (6 rows);
//! - the tendons' tensions within `[t_min, t_max]`, which for the N+1 routing are
//!   exactly 12 linear rows on `tau` ([`robot_model::tendon::Tendons::torque_rows`]).

use super::forces::ForceLimit;
use crate::geometry::{Mat3, Pose, Vec3};
use crate::scene::Scene;

/// Which limits the force LP applies, and to which fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerLoad {
    /// Joint torque limit of every finger joint, N m.
    pub tau_max_nm: f64,
    /// Also require tendon tensions within the routing's bounds.
    pub tendons: bool,
    /// Limit every finger's force (`true`), or only the sliding finger's, as the paper
    /// states step 3 (`false`).
    pub all_fingers: bool,
}

impl Default for FingerLoad {
    /// 0.5 N m per joint, tendon bounds, every finger: a rolling finger's force comes
    /// from its joints as much as the sliding one's.
    fn default() -> Self {
        Self {
            tau_max_nm: 0.5,
            tendons: true,
            all_fingers: true,
        }
    }
}

/// The limits on the force of contact `contact` (object frame) exerted by finger
/// `finger` at joints `q_rad`, with the palm at `palm_world` and the object at
/// `object_world`. `None` for a finger index the hand does not have.
pub fn force_limit(
    scene: &Scene,
    load: &FingerLoad,
    contact: usize,
    finger: usize,
    q_rad: &[f64; 3],
    palm_world: &Pose,
    object_world: &Pose,
) -> Option<ForceLimit> {
    // tau = G f; a row u . tau <= b is (G^T u) . f <= b.
    let g = torque_map(scene, finger, q_rad, palm_world, object_world)?;
    let mut limit = ForceLimit::new(contact);
    let mut row = |u: Vec3, b: f64| limit.row(g.transpose() * u, b);
    for k in 0..3 {
        let e = Vec3::ith(k, 1.0);
        row(e, load.tau_max_nm);
        row(-e, load.tau_max_nm);
    }
    if load.tendons {
        for (u, b) in scene.hand.tendons().torque_rows() {
            row(Vec3::from(u), b);
        }
    }
    Some(limit)
}

/// The joint torques finger `finger` needs to apply `f_object` (object frame) at its
/// tip, N m: `J^T R_palm^T R_obj f`.
pub fn joint_torques(
    scene: &Scene,
    finger: usize,
    q_rad: &[f64; 3],
    palm_world: &Pose,
    object_world: &Pose,
    f_object: &Vec3,
) -> Option<Vec3> {
    Some(torque_map(scene, finger, q_rad, palm_world, object_world)? * f_object)
}

/// `G = J^T R_palm^T R_obj`: the joint torques of finger `finger` per newton of contact
/// force in the object frame, `tau = G f`.
fn torque_map(
    scene: &Scene,
    finger: usize,
    q_rad: &[f64; 3],
    palm_world: &Pose,
    object_world: &Pose,
) -> Option<Mat3> {
    let j = scene.hand.jacobian_palm(finger, q_rad)?;
    Some(j.transpose() * palm_world.rot.transpose() * object_world.rot)
}
