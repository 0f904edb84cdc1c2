//! Rigid poses: robot-model's [`Pose`] (`p_A = rot * p_B + pos_m`, the rotation as a
//! matrix), the one pose type of the planner. Built from the scene files' roll-pitch-yaw
//! angles, converted to and from unit quaternions (the global planner's lattice, the
//! diagnostics' records) and interpolated on SE(3).

use nalgebra::{Rotation3, UnitQuaternion};
use robot_model::{Mat3, Pose, Vec3};

/// `Rz(yaw) Ry(pitch) Rx(roll)` from degrees.
pub fn rpy_rot(rpy_deg: &[f64; 3]) -> Mat3 {
    let r = rpy_deg.map(f64::to_radians);
    *nalgebra::Rotation3::from_euler_angles(r[0], r[1], r[2]).matrix()
}

/// The orientation of `pose` as a unit quaternion.
pub fn quaternion(pose: &Pose) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(pose.rot))
}

/// The pose with orientation `q` at `pos_m`.
pub fn from_quaternion(q: &UnitQuaternion<f64>, pos_m: Vec3) -> Pose {
    Pose::new(*q.to_rotation_matrix().matrix(), pos_m)
}

/// The angle of the rotation from `a`'s orientation to `b`'s, radians.
pub fn rotation_angle(a: &Pose, b: &Pose) -> f64 {
    quaternion(a).angle_to(&quaternion(b))
}

/// SE(3) interpolation: position linear, rotation slerp, `s` in [0, 1].
pub fn interpolate_pose(a: &Pose, b: &Pose, s: f64) -> Pose {
    let qa = quaternion(a);
    let qb = quaternion(b);
    let q = qa
        .try_slerp(&qb, s, 1e-12)
        .unwrap_or(if s < 0.5 { qa } else { qb });
    from_quaternion(&q, a.pos_m + (b.pos_m - a.pos_m) * s)
}
