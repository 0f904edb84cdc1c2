//! Surface charts and the contact frame.
//!
//! Every shape is covered by smooth [`Patch`]es (plane, ellipsoid, cylinder side), each
//! a chart `c(u, v)` with analytic first and second derivatives. At a point the chart
//! gives the **contact frame** `(x, y, n)`: `n` the outward unit normal, `x = c_u/|c_u|`,
//! `y = n x x`, and the curvature forms of Montana, written in that orthonormal frame:
//!
//! * metric `E = [x y]^T [c_u c_v]` (Montana's `M = diag(|c_u|, |c_v|)` for orthogonal
//!   charts; the general 2x2 form makes the ellipsoid chart usable), so the tangent
//!   velocity in frame coordinates is `w = E (du, dv)`;
//! * curvature `K = -E^-T II E^-1` with `II_ij = c_ij . n` (positive for convex shapes;
//!   a sphere of radius R has `K = I/R`);
//! * torsion `T = [y.c_uu, y.c_uv]/|c_u| E^-1`, the rate at which the frame rotates about
//!   `n` per unit tangent velocity (sphere, latitude u: `T w = -sin u * w_y/(R cos u)`).
//!
//! Shapes join patches ([`super::shape`]); the contact kinematics
//! ([`crate::mechanics::contact`]) integrates Montana's equations in these charts.

use nalgebra::{Matrix2, RowVector2, Vector2};
use robot_model::{Mat3, Vec3};

/// 2-vector (surface coordinates or tangent frame coordinates).
pub type Vec2 = Vector2<f64>;
/// 2x2 matrix.
pub type Mat2 = Matrix2<f64>;

/// A smooth chart `c(u, v)`, placed in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Patch {
    /// `c = origin + u e1 + v e2` (e1, e2 orthonormal), outward normal `e1 x e2`.
    Plane {
        /// A point of the plane.
        origin: Vec3,
        /// First axis.
        e1: Vec3,
        /// Second axis.
        e2: Vec3,
    },
    /// `c = centre + rot (a cos u cos v, b cos u sin v, c sin u)`.
    Ellipsoid {
        /// Centre.
        centre: Vec3,
        /// Chart axes (columns) in the object frame.
        rot: Mat3,
        /// Semi-axes along the chart axes.
        semi: Vec3,
    },
    /// `c = centre + rot (r cos u, r sin u, v)`: side of a circular cylinder.
    Cylinder {
        /// A point of the axis.
        centre: Vec3,
        /// Chart axes (columns), third = cylinder axis.
        rot: Mat3,
        /// Radius.
        radius: f64,
    },
}

/// Local geometry of a chart at a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geom {
    /// Point, object frame.
    pub p: Vec3,
    /// Contact frame x axis.
    pub x: Vec3,
    /// Contact frame y axis.
    pub y: Vec3,
    /// Outward unit normal (contact frame z).
    pub n: Vec3,
    /// Metric `E = [x y]^T [c_u c_v]`.
    pub e: Mat2,
    /// Curvature form in the contact frame.
    pub k: Mat2,
    /// Torsion form in the contact frame.
    pub t: RowVector2<f64>,
}

impl Patch {
    /// Point and derivatives `(c, c_u, c_v, c_uu, c_uv, c_vv, n_outward)`.
    #[allow(clippy::type_complexity)]
    fn derivs(&self, uv: &Vec2) -> (Vec3, Vec3, Vec3, Vec3, Vec3, Vec3, Vec3) {
        let (u, v) = (uv.x, uv.y);
        match *self {
            Patch::Plane { origin, e1, e2 } => {
                let z = Vec3::zeros();
                (origin + e1 * u + e2 * v, e1, e2, z, z, z, e1.cross(&e2))
            }
            Patch::Ellipsoid { centre, rot, semi } => {
                let (su, cu) = u.sin_cos();
                let (sv, cv) = v.sin_cos();
                let (a, b, c) = (semi.x, semi.y, semi.z);
                let p = Vec3::new(a * cu * cv, b * cu * sv, c * su);
                let pu = Vec3::new(-a * su * cv, -b * su * sv, c * cu);
                let pv = Vec3::new(-a * cu * sv, b * cu * cv, 0.0);
                let puu = -p;
                let puv = Vec3::new(a * su * sv, -b * su * cv, 0.0);
                let pvv = Vec3::new(-a * cu * cv, -b * cu * sv, 0.0);
                let n = Vec3::new(p.x / (a * a), p.y / (b * b), p.z / (c * c)).normalize();
                (
                    centre + rot * p,
                    rot * pu,
                    rot * pv,
                    rot * puu,
                    rot * puv,
                    rot * pvv,
                    rot * n,
                )
            }
            Patch::Cylinder {
                centre,
                rot,
                radius,
            } => {
                let (su, cu) = u.sin_cos();
                let p = Vec3::new(radius * cu, radius * su, v);
                let pu = Vec3::new(-radius * su, radius * cu, 0.0);
                let pv = Vec3::z();
                let puu = Vec3::new(-radius * cu, -radius * su, 0.0);
                let z = Vec3::zeros();
                let n = Vec3::new(cu, su, 0.0);
                (
                    centre + rot * p,
                    rot * pu,
                    rot * pv,
                    rot * puu,
                    z,
                    z,
                    rot * n,
                )
            }
        }
    }

    /// Point of the chart.
    pub fn point(&self, uv: &Vec2) -> Vec3 {
        self.derivs(uv).0
    }

    /// Contact frame and curvature forms at `uv`.
    pub fn geom(&self, uv: &Vec2) -> Geom {
        let (p, pu, pv, puu, puv, pvv, n) = self.derivs(uv);
        let x = (pu - n * n.dot(&pu)).normalize();
        let y = n.cross(&x);
        let e = Mat2::new(x.dot(&pu), x.dot(&pv), y.dot(&pu), y.dot(&pv));
        let einv = e.try_inverse().unwrap_or_else(Mat2::identity);
        let ii = Mat2::new(puu.dot(&n), puv.dot(&n), puv.dot(&n), pvv.dot(&n));
        let k = -(einv.transpose() * ii * einv);
        let k = (k + k.transpose()) * 0.5;
        let lu = pu.norm();
        let t = RowVector2::new(y.dot(&puu) / lu, y.dot(&puv) / lu) * einv;
        Geom {
            p,
            x,
            y,
            n,
            e,
            k,
            t,
        }
    }

    /// Chart coordinates of a point on (or near) the patch.
    pub fn coords(&self, p: &Vec3) -> Vec2 {
        match *self {
            Patch::Plane { origin, e1, e2 } => {
                Vec2::new((p - origin).dot(&e1), (p - origin).dot(&e2))
            }
            Patch::Ellipsoid { centre, rot, semi } => {
                let q = rot.transpose() * (p - centre);
                let q = Vec3::new(q.x / semi.x, q.y / semi.y, q.z / semi.z);
                let q = q / q.norm().max(1e-300);
                Vec2::new(q.z.clamp(-1.0, 1.0).asin(), q.y.atan2(q.x))
            }
            Patch::Cylinder { centre, rot, .. } => {
                let q = rot.transpose() * (p - centre);
                Vec2::new(q.y.atan2(q.x), q.z)
            }
        }
    }
}

/// A unit vector perpendicular to `n` (unit), deterministic.
pub fn any_perpendicular(n: &Vec3) -> Vec3 {
    let a = if n.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    (a - n * n.dot(&a)).normalize()
}
