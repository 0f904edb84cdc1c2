//! Rigid transforms (`Pose`) used for every frame in the crate.

use nalgebra::{Matrix3, Matrix4, Vector3};

/// 3-vector of `f64` (metres, radians per second, newtons... as the name says).
pub type Vec3 = Vector3<f64>;
/// 3x3 matrix of `f64` (rotation matrices, inertia tensors).
pub type Mat3 = Matrix3<f64>;

/// Tolerance used by [`Pose::from_homogeneous`] for orthonormality of the rotation.
pub const RIGID_TOL: f64 = 1e-6;

/// Pose of a frame `B` expressed in a frame `A`: `p_A = rot * p_B + pos_m`.
///
/// The docs of every function returning a `Pose` say which frames `A` and `B` are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation matrix: columns are the axes of `B` expressed in `A`.
    pub rot: Mat3,
    /// Origin of `B` expressed in `A`, metres.
    pub pos_m: Vec3,
}

/// Why a 4x4 matrix is not accepted as a rigid transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseError {
    /// An entry is NaN or infinite.
    NonFinite,
    /// Bottom row is not `[0 0 0 1]`.
    BadBottomRow,
    /// The 3x3 block is not a proper rotation (orthonormal, det = +1) within [`RIGID_TOL`].
    NotRotation,
}

impl core::fmt::Display for PoseError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PoseError::NonFinite => write!(f, "transform contains NaN or infinity"),
            PoseError::BadBottomRow => write!(f, "bottom row of transform is not [0 0 0 1]"),
            PoseError::NotRotation => write!(f, "rotation block is not orthonormal with det +1"),
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for PoseError {}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform (frame `B` coincides with `A`).
    pub const IDENTITY: Pose = Pose {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        pos_m: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a pose from a rotation and a translation (metres).
    pub const fn new(rot: Mat3, pos_m: Vec3) -> Self {
        Self { rot, pos_m }
    }

    /// Pure translation, metres.
    pub fn translation(pos_m: Vec3) -> Self {
        Self {
            rot: Mat3::identity(),
            pos_m,
        }
    }

    /// Rotation by `angle_rad` about the z axis.
    pub fn rot_z(angle_rad: f64) -> Self {
        let (s, c) = libm::sincos(angle_rad);
        Self {
            rot: Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
            pos_m: Vec3::zeros(),
        }
    }

    /// Rotation by `angle_rad` about the x axis.
    pub fn rot_x(angle_rad: f64) -> Self {
        let (s, c) = libm::sincos(angle_rad);
        Self {
            rot: Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
            pos_m: Vec3::zeros(),
        }
    }

    /// Composition: if `self` is `B` in `A` and `other` is `C` in `B`, returns `C` in `A`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rot: self.rot * other.rot,
            pos_m: self.rot * other.pos_m + self.pos_m,
        }
    }

    /// Inverse: if `self` is `B` in `A`, returns `A` in `B`.
    pub fn inverse(&self) -> Pose {
        let rt = self.rot.transpose();
        Pose {
            rot: rt,
            pos_m: -(rt * self.pos_m),
        }
    }

    /// Maps a point given in `B` to `A` (metres).
    pub fn transform_point(&self, p_b_m: &Vec3) -> Vec3 {
        self.rot * p_b_m + self.pos_m
    }

    /// 4x4 homogeneous matrix `[rot pos; 0 0 0 1]`.
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.pos_m);
        m
    }

    /// Homogeneous matrix as row-major nested arrays.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let m = self.to_homogeneous();
        let mut out = [[0.0; 4]; 4];
        for (r, row) in out.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = m[(r, c)];
            }
        }
        out
    }

    /// Parses row-major nested arrays, checking that they form a rigid transform.
    pub fn from_rows(rows: &[[f64; 4]; 4]) -> Result<Pose, PoseError> {
        Self::from_homogeneous(&Matrix4::from_fn(|r, c| rows[r][c]))
    }

    /// Parses a homogeneous matrix, checking finiteness, bottom row and orthonormality.
    pub fn from_homogeneous(m: &Matrix4<f64>) -> Result<Pose, PoseError> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite);
        }
        let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)] - 1.0];
        if bottom.iter().any(|v| libm::fabs(*v) > RIGID_TOL) {
            return Err(PoseError::BadBottomRow);
        }
        let rot: Mat3 = m.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (rot.transpose() * rot - Mat3::identity()).amax();
        if err > RIGID_TOL || rot.determinant() < 0.0 {
            return Err(PoseError::NotRotation);
        }
        Ok(Pose {
            rot,
            pos_m: m.fixed_view::<3, 1>(0, 3).into_owned(),
        })
    }

    /// Largest absolute entry-wise difference of the homogeneous matrices.
    pub fn max_abs_diff(&self, other: &Pose) -> f64 {
        (self.rot - other.rot)
            .amax()
            .max((self.pos_m - other.pos_m).amax())
    }
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_pi(angle_rad: f64) -> f64 {
    use core::f64::consts::PI;
    let mut a = libm::remainder(angle_rad, 2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    }
    a
}
