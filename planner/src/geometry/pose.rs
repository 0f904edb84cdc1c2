//! Rigid poses: robot-model's [`Pose`] (`p_A = rot * p_B + pos_m`), built from the scene
//! files' roll-pitch-yaw angles and interpolated on SE(3).

use robot_model::{Mat3, Pose};

/// `Rz(yaw) Ry(pitch) Rx(roll)` from degrees.
pub fn rpy_rot(rpy_deg: &[f64; 3]) -> Mat3 {
    let r = rpy_deg.map(f64::to_radians);
    *nalgebra::Rotation3::from_euler_angles(r[0], r[1], r[2]).matrix()
}

/// SE(3) interpolation: position linear, rotation slerp, `s` in [0, 1].
pub fn interpolate_pose(a: &Pose, b: &Pose, s: f64) -> Pose {
    use nalgebra::{Rotation3, UnitQuaternion};
    let qa = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(a.rot));
    let qb = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(b.rot));
    let q = qa
        .try_slerp(&qb, s, 1e-12)
        .unwrap_or(if s < 0.5 { qa } else { qb });
    Pose::new(
        *q.to_rotation_matrix().matrix(),
        a.pos_m + (b.pos_m - a.pos_m) * s,
    )
}
