//! Object shapes and contact kinematics (Montana 1988) for a spherical fingertip.
//!
//! # Surfaces, charts, curvature forms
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
//! Shapes join patches: a sphere/ellipsoid uses two charts (poles on z and on x,
//! switched when |latitude| exceeds 1.1 rad), a rounded box has 6 face planes, 12
//! cylindrical edges and 8 spherical corners (curvature jumps between them: piecewise),
//! a cylinder has its side and two caps separated by a **sharp** rim, a convex polyhedron
//! has planar faces separated by sharp edges. A contact does not roll across a sharp
//! edge: the integrator stops at the edge and reports [`ContactEvent::SharpEdge`].
//!
//! # Contact equations
//!
//! Relative motion of the finger with respect to the object, expressed in the object's
//! contact frame: `v = (vx, vy, 0)` the velocity of the finger's material point at the
//! contact, `w = (wx, wy, wz)` its angular velocity. With `psi` the angle of the finger
//! frame (its x axis is `cos psi x_o - sin psi y_o`, its z axis `-n_o`), `R_psi =
//! [[c, -s], [-s, -c]]`, `Kf~ = R_psi K_f R_psi`:
//!
//! ```text
//! a      = (K_o + Kf~)^-1 ( (wy, -wx) + Kf~ (vx, vy) )   object contact velocity (frame)
//! b      = a - (vx, vy)                                   finger contact velocity (object frame)
//! du_o   = E_o^-1 a,   du_f = E_f^-1 R_psi b
//! dpsi   = T_o a - wz + T_f R_psi b
//! ```
//!
//! This is Montana's system (MLS 1994, eq. 5.23) with the twist taken as finger relative
//! to object (so the signs of `w` differ from MLS, which uses object relative to finger).
//! Integrated by fixed-step classical RK4 (`steps` per interval), re-charting after each
//! step. Rolling: `v = 0, wz = 0`; pure sliding: `w = 0`; spin: only `wz`.
//!
//! **Motion frame.** The chart frames rotate along a path (torsion) and jump when the
//! chart changes, so a twist held constant in them would depend on the chart. The twist
//! of an interval is therefore given in the object contact frame *at the start of the
//! interval* and carried along the contact path by parallel transport: the motion frame
//! is the chart frame rotated by an angle `phi` about `n`, `dphi = -T_o a`, `phi(0) = 0`.
//! A constant sliding velocity thus moves the contact along a geodesic of the object
//! (a great circle on a sphere), whatever the chart.

use nalgebra::{Matrix2, Matrix3, RowVector2, Vector2, Vector3};

/// 3-vector (object frame unless said otherwise), m.
pub type Vec3 = Vector3<f64>;
/// 3x3 matrix.
pub type Mat3 = Matrix3<f64>;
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

/// Chart axes with the pole on the object's x axis (local x -> y, y -> z, z -> x).
fn rot_pole_x() -> Mat3 {
    Mat3::from_columns(&[Vec3::y(), Vec3::z(), Vec3::x()])
}

/// A face of a convex polyhedron: `normal . p <= offset` inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// Outward unit normal.
    pub normal: Vec3,
    /// Plane offset, m.
    pub offset: f64,
    /// A point of the face (vertex mean), m.
    pub centre: Vec3,
}

/// A convex polyhedron given by its vertices (object frame), faces computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyhedron {
    /// Vertices, m.
    pub vertices: Vec<Vec3>,
    /// Faces (merged coplanar triangles of the hull).
    pub faces: Vec<Face>,
}

impl Polyhedron {
    /// Convex hull of `vertices` by brute force over vertex triples (fine for the few
    /// dozen vertices of a scene object). `None` if fewer than 4 non-coplanar vertices.
    pub fn from_vertices(vertices: Vec<Vec3>) -> Option<Self> {
        let n = vertices.len();
        if !(4..=200).contains(&n) {
            return None;
        }
        let scale = vertices
            .iter()
            .fold(0.0f64, |s, v| s.max(v.norm()))
            .max(1e-9);
        let tol = 1e-9 * scale;
        let mut faces: Vec<Face> = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let nrm = (vertices[j] - vertices[i]).cross(&(vertices[k] - vertices[i]));
                    if nrm.norm() < 1e-12 * scale * scale {
                        continue;
                    }
                    let mut nrm = nrm.normalize();
                    let mut d = nrm.dot(&vertices[i]);
                    let (mut pos, mut neg) = (false, false);
                    for v in &vertices {
                        let s = nrm.dot(v) - d;
                        pos |= s > tol;
                        neg |= s < -tol;
                    }
                    if pos && neg {
                        continue;
                    }
                    if pos {
                        nrm = -nrm;
                        d = -d;
                    }
                    if faces.iter().any(|f| (f.normal - nrm).norm() < 1e-9) {
                        continue;
                    }
                    let on: Vec<&Vec3> = vertices
                        .iter()
                        .filter(|v| (nrm.dot(v) - d).abs() <= tol)
                        .collect();
                    let centre = on.iter().fold(Vec3::zeros(), |s, v| s + **v) / on.len() as f64;
                    faces.push(Face {
                        normal: nrm,
                        offset: d,
                        centre,
                    });
                }
            }
        }
        if faces.len() < 4 {
            return None;
        }
        Some(Self { vertices, faces })
    }

    /// Index of the face whose plane is farthest out (signed distance max).
    fn max_face(&self, p: &Vec3) -> (usize, f64) {
        let mut best = (0, f64::NEG_INFINITY);
        for (i, f) in self.faces.iter().enumerate() {
            let s = f.normal.dot(p) - f.offset;
            if s > best.1 {
                best = (i, s);
            }
        }
        best
    }
}

/// Object (or fingertip) shape, in its own frame (origin at the shape's centre).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Sphere of radius `r`.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// Axis-aligned ellipsoid.
    Ellipsoid {
        /// Semi-axes along x, y, z, m.
        semi_axes_m: [f64; 3],
    },
    /// Circular cylinder along z with flat caps (sharp rims).
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Half height, m.
        half_height_m: f64,
    },
    /// Box with rounded edges and corners: the inner box `half_extents - edge_radius`
    /// swept by a ball of radius `edge_radius`.
    RoundedBox {
        /// Outer half extents, m.
        half_extents_m: [f64; 3],
        /// Edge (and corner) radius, m (0 < r <= min half extent).
        edge_radius_m: f64,
    },
    /// Convex polyhedron (sharp edges).
    Polyhedron(Polyhedron),
    /// The plane z = 0 with outward normal +z (a table top in its own frame).
    Plane,
}

/// Region of a shape in which one chart is used. Regions of smooth shapes join
/// smoothly; a change of region on a cylinder or polyhedron crosses a sharp edge.
pub type Region = u32;

/// A point on a shape: region and chart coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceCoord {
    /// Region (chart) id, see [`Shape::patch`].
    pub region: Region,
    /// Chart coordinates (u, v).
    pub uv: Vec2,
}

impl Shape {
    fn ell_semi(&self) -> Option<Vec3> {
        match self {
            Shape::Sphere { radius_m } => Some(Vec3::repeat(*radius_m)),
            Shape::Ellipsoid { semi_axes_m } => Some(Vec3::from(*semi_axes_m)),
            _ => None,
        }
    }

    /// True if crossing between different regions is smooth (no sharp edge).
    pub fn regions_join_smoothly(&self) -> bool {
        !matches!(self, Shape::Cylinder { .. } | Shape::Polyhedron(_))
    }

    /// The chart of a region.
    pub fn patch(&self, region: Region) -> Patch {
        if let Some(semi) = self.ell_semi() {
            let rot = if region == 0 {
                Mat3::identity()
            } else {
                rot_pole_x()
            };
            let semi = if region == 0 {
                semi
            } else {
                Vec3::new(semi.y, semi.z, semi.x)
            };
            return Patch::Ellipsoid {
                centre: Vec3::zeros(),
                rot,
                semi,
            };
        }
        match self {
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => match region {
                0 => Patch::Cylinder {
                    centre: Vec3::zeros(),
                    rot: Mat3::identity(),
                    radius: *radius_m,
                },
                1 => Patch::Plane {
                    origin: Vec3::new(0.0, 0.0, *half_height_m),
                    e1: Vec3::x(),
                    e2: Vec3::y(),
                },
                _ => Patch::Plane {
                    origin: Vec3::new(0.0, 0.0, -*half_height_m),
                    e1: Vec3::y(),
                    e2: Vec3::x(),
                },
            },
            Shape::RoundedBox {
                half_extents_m,
                edge_radius_m,
            } => rounded_box_patch(half_extents_m, *edge_radius_m, region),
            Shape::Polyhedron(poly) => {
                let f = &poly.faces[(region as usize).min(poly.faces.len() - 1)];
                let e1 = crate::forces::any_perpendicular(&f.normal);
                Patch::Plane {
                    origin: f.centre,
                    e1,
                    e2: f.normal.cross(&e1),
                }
            }
            _ => Patch::Plane {
                origin: Vec3::zeros(),
                e1: Vec3::x(),
                e2: Vec3::y(),
            },
        }
    }

    /// Closest point on the surface to `p` and the outward normal there (exact for all
    /// shapes; for the polyhedron the face-plane projection of the farthest face plane,
    /// exact where that projection lies on the face).
    pub fn project(&self, p: &Vec3) -> (Vec3, Vec3) {
        match self {
            Shape::Sphere { radius_m } => {
                let n = if p.norm() > 1e-300 {
                    p.normalize()
                } else {
                    Vec3::z()
                };
                (n * *radius_m, n)
            }
            Shape::Ellipsoid { semi_axes_m } => ellipsoid_project(semi_axes_m, p),
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let radial = if rho > 1e-300 {
                    Vec3::new(p.x / rho, p.y / rho, 0.0)
                } else {
                    Vec3::x()
                };
                let dz = p.z.abs() - half_height_m;
                let dr = rho - radius_m;
                let sz = if p.z >= 0.0 { 1.0 } else { -1.0 };
                if dz <= 0.0 && dr <= 0.0 {
                    // Inside: nearest of side and cap.
                    if dr > dz {
                        (radial * *radius_m + Vec3::z() * p.z, radial)
                    } else {
                        (Vec3::new(p.x, p.y, sz * half_height_m), Vec3::z() * sz)
                    }
                } else if dz <= 0.0 {
                    (radial * *radius_m + Vec3::z() * p.z, radial)
                } else if dr <= 0.0 {
                    (Vec3::new(p.x, p.y, sz * half_height_m), Vec3::z() * sz)
                } else {
                    let q = radial * *radius_m + Vec3::z() * (sz * half_height_m);
                    (q, (p - q).normalize())
                }
            }
            Shape::RoundedBox {
                half_extents_m,
                edge_radius_m,
            } => {
                let r = *edge_radius_m;
                let h = Vec3::from(*half_extents_m) - Vec3::repeat(r);
                let q = Vec3::new(
                    p.x.clamp(-h.x, h.x),
                    p.y.clamp(-h.y, h.y),
                    p.z.clamp(-h.z, h.z),
                );
                let d = p - q;
                if d.norm() > 1e-12 {
                    let n = d.normalize();
                    (q + n * r, n)
                } else {
                    // Inside the inner box: nearest face.
                    let gaps = [h.x - p.x.abs(), h.y - p.y.abs(), h.z - p.z.abs()];
                    let i = (0..3)
                        .min_by(|a, b| gaps[*a].total_cmp(&gaps[*b]))
                        .unwrap_or(0);
                    let mut n = Vec3::zeros();
                    n[i] = if p[i] >= 0.0 { 1.0 } else { -1.0 };
                    let mut s = *p;
                    s[i] = n[i] * (h[i] + r);
                    (s, n)
                }
            }
            Shape::Polyhedron(poly) => {
                let (i, s) = poly.max_face(p);
                let f = &poly.faces[i];
                (p - f.normal * s, f.normal)
            }
            Shape::Plane => (Vec3::new(p.x, p.y, 0.0), Vec3::z()),
        }
    }

    /// Signed distance of `p` from the surface (negative inside), m.
    pub fn signed_distance(&self, p: &Vec3) -> f64 {
        let (q, n) = self.project(p);
        (p - q).dot(&n)
    }

    /// Region whose chart should be used at the surface point `p`; `current` gives
    /// hysteresis for the two charts of spheres and ellipsoids.
    pub fn region_of(&self, p: &Vec3, current: Option<Region>) -> Region {
        if self.ell_semi().is_some() {
            let lat = |r: Region| self.patch(r).coords(p).x.abs();
            return match current {
                Some(r) if lat(r) <= 1.1 => r,
                _ => {
                    if lat(0) <= lat(1) {
                        0
                    } else {
                        1
                    }
                }
            };
        }
        match self {
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let tol = 1e-9;
                let side = p.z.abs() < half_height_m - tol
                    || (rho - radius_m).abs() < (p.z.abs() - half_height_m).abs();
                if side {
                    0
                } else if p.z > 0.0 {
                    1
                } else {
                    2
                }
            }
            Shape::RoundedBox {
                half_extents_m,
                edge_radius_m,
            } => rounded_box_region(half_extents_m, *edge_radius_m, p),
            Shape::Polyhedron(poly) => poly.max_face(p).0 as Region,
            _ => 0,
        }
    }

    /// Surface coordinates of a surface point `p`.
    pub fn locate(&self, p: &Vec3) -> SurfaceCoord {
        let (q, _) = self.project(p);
        let region = self.region_of(&q, None);
        SurfaceCoord {
            region,
            uv: self.patch(region).coords(&q),
        }
    }

    /// Contact frame and curvature forms at a surface coordinate.
    pub fn geom(&self, c: &SurfaceCoord) -> Geom {
        self.patch(c.region).geom(&c.uv)
    }

    /// True if the surface point `p` (on the current region's patch) has left the
    /// region's face across a sharp edge (cylinder rim, polyhedron edge).
    fn left_sharp_region(&self, region: Region, p: &Vec3) -> bool {
        match self {
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => {
                let tol = 1e-12;
                if region == 0 {
                    p.z.abs() > half_height_m + tol
                } else {
                    (p.x * p.x + p.y * p.y).sqrt() > radius_m + tol
                }
            }
            Shape::Polyhedron(poly) => {
                let f = &poly.faces[region as usize];
                poly.faces
                    .iter()
                    .any(|g| g != f && g.normal.dot(p) - g.offset > 1e-12)
            }
            _ => false,
        }
    }
}

/// Rounded box regions: 0..6 faces (axis i, sign), 6..18 edges, 18..26 corners.
fn rounded_box_region(half: &[f64; 3], r: f64, p: &Vec3) -> Region {
    let h = Vec3::from(*half) - Vec3::repeat(r);
    let tol = 1e-12;
    let out: Vec<usize> = (0..3).filter(|&i| p[i].abs() > h[i] + tol).collect();
    let sign = |i: usize| u32::from(p[i] < 0.0);
    match out.len() {
        0 => {
            // On a face but numerically inside: the axis with the largest ratio.
            let i = (0..3)
                .max_by(|a, b| (p[*a].abs() - h[*a]).total_cmp(&(p[*b].abs() - h[*b])))
                .unwrap_or(0);
            (2 * i as u32) + sign(i)
        }
        1 => 2 * out[0] as u32 + sign(out[0]),
        2 => {
            // Edge along the remaining axis a; signs of the two others.
            let a = 3 - out[0] - out[1];
            6 + 4 * a as u32 + 2 * sign(out[0]) + sign(out[1])
        }
        _ => 18 + 4 * sign(0) + 2 * sign(1) + sign(2),
    }
}

fn rounded_box_patch(half: &[f64; 3], r: f64, region: Region) -> Patch {
    let h = Vec3::from(*half) - Vec3::repeat(r);
    let axes = [Vec3::x(), Vec3::y(), Vec3::z()];
    let sgn = |b: u32| if b == 1 { -1.0 } else { 1.0 };
    if region < 6 {
        let i = (region / 2) as usize;
        let s = sgn(region % 2);
        let nrm = axes[i] * s;
        let e1 = axes[(i + 1) % 3];
        let e2 = nrm.cross(&e1);
        return Patch::Plane {
            origin: nrm * (h[i] + r),
            e1,
            e2,
        };
    }
    if region < 18 {
        let k = region - 6;
        let a = (k / 4) as usize;
        let (o0, o1) = match a {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let s0 = sgn((k / 2) % 2);
        let s1 = sgn(k % 2);
        let mut centre = Vec3::zeros();
        centre[o0] = s0 * h[o0];
        centre[o1] = s1 * h[o1];
        // Chart axes: x = o0 direction, y = o1 direction, z = axis a (right-handed fix).
        let cx = axes[o0];
        let cz = axes[a];
        let cy = cz.cross(&cx);
        return Patch::Cylinder {
            centre,
            rot: Mat3::from_columns(&[cx, cy, cz]),
            radius: r,
        };
    }
    let k = region - 18;
    let s = Vec3::new(sgn((k / 4) % 2), sgn((k / 2) % 2), sgn(k % 2));
    let centre = Vec3::new(s.x * h.x, s.y * h.y, s.z * h.z);
    // Pole axis perpendicular to the corner diagonal, so the octant stays far from it.
    let diag = s.normalize();
    let pole = Vec3::new(s.y, -s.x, 0.0).normalize();
    let cx = diag;
    let cy = pole.cross(&cx);
    Patch::Ellipsoid {
        centre,
        rot: Mat3::from_columns(&[cx, cy, pole]),
        semi: Vec3::repeat(r),
    }
}

/// Closest point on an axis-aligned ellipsoid and its outward normal (Newton on the
/// Lagrange parameter, bisection safeguarded).
fn ellipsoid_project(semi: &[f64; 3], p: &Vec3) -> (Vec3, Vec3) {
    let a = Vec3::from(*semi);
    let f = |t: f64| {
        (0..3)
            .map(|i| (a[i] * p[i] / (a[i] * a[i] + t)).powi(2))
            .sum::<f64>()
            - 1.0
    };
    let amin2 = a.min() * a.min();
    let mut lo = -amin2 + 1e-15 * amin2;
    let mut hi = a.max() * p.norm() + 1e-12;
    if f(lo) < 0.0 {
        // Degenerate (p on a principal plane inside): fall back to radial scaling.
        let q = Vec3::new(p.x / a.x, p.y / a.y, p.z / a.z);
        let q = if q.norm() > 1e-300 {
            q.normalize()
        } else {
            Vec3::z()
        };
        let s = a.component_mul(&q);
        let n = Vec3::new(s.x / (a.x * a.x), s.y / (a.y * a.y), s.z / (a.z * a.z)).normalize();
        return (s, n);
    }
    while f(hi) > 0.0 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-18 {
            break;
        }
    }
    let t = 0.5 * (lo + hi);
    let s = Vec3::new(
        a.x * a.x * p.x / (a.x * a.x + t),
        a.y * a.y * p.y / (a.y * a.y + t),
        a.z * a.z * p.z / (a.z * a.z + t),
    );
    let n = Vec3::new(s.x / (a.x * a.x), s.y / (a.y * a.y), s.z / (a.z * a.z)).normalize();
    (s, n)
}

/// Relative motion of a fingertip over the object during one interval: the quantized
/// values of the paper's velocity matrix V (object contact frame; m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RelativeMotion {
    /// No relative motion (stationary contact).
    None,
    /// Rolling about the contact-frame x axis, rad/s.
    RollX(f64),
    /// Rolling about the contact-frame y axis, rad/s.
    RollY(f64),
    /// Pure sliding along the contact-frame x axis, m/s.
    SlideX(f64),
    /// Pure sliding along the contact-frame y axis, m/s.
    SlideY(f64),
    /// Spin about the normal, rad/s.
    Spin(f64),
    /// General twist: `v = (vx, vy)` m/s, `w = (wx, wy, wz)` rad/s.
    Twist {
        /// Tangential velocity of the finger point at the contact, m/s.
        v: [f64; 2],
        /// Angular velocity, rad/s.
        w: [f64; 3],
    },
}

impl RelativeMotion {
    /// The paper's quantized set `{0, +-vx, +-vy, +-wx, +-wy}` by index 0..9 (and spin
    /// `+-wz` as 9, 10); `None` for other indices.
    pub fn quantized(index: usize, v_max_m_s: f64, w_max_rad_s: f64) -> Option<Self> {
        Some(match index {
            0 => Self::None,
            1 => Self::SlideX(v_max_m_s),
            2 => Self::SlideX(-v_max_m_s),
            3 => Self::SlideY(v_max_m_s),
            4 => Self::SlideY(-v_max_m_s),
            5 => Self::RollX(w_max_rad_s),
            6 => Self::RollX(-w_max_rad_s),
            7 => Self::RollY(w_max_rad_s),
            8 => Self::RollY(-w_max_rad_s),
            9 => Self::Spin(w_max_rad_s),
            10 => Self::Spin(-w_max_rad_s),
            _ => return None,
        })
    }

    /// `(v, w)` in the object contact frame.
    pub fn twist(&self) -> ([f64; 2], [f64; 3]) {
        match *self {
            Self::None => ([0.0; 2], [0.0; 3]),
            Self::RollX(w) => ([0.0; 2], [w, 0.0, 0.0]),
            Self::RollY(w) => ([0.0; 2], [0.0, w, 0.0]),
            Self::SlideX(v) => ([v, 0.0], [0.0; 3]),
            Self::SlideY(v) => ([0.0, v], [0.0; 3]),
            Self::Spin(w) => ([0.0; 2], [0.0, 0.0, w]),
            Self::Twist { v, w } => (v, w),
        }
    }

    /// True if the finger slides (nonzero tangential velocity).
    pub fn is_sliding(&self) -> bool {
        let (v, _) = self.twist();
        v[0] != 0.0 || v[1] != 0.0
    }
}

/// State of one contact: coordinates on the object and on the fingertip, and the angle
/// psi between the contact frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// Contact point on the object.
    pub obj: SurfaceCoord,
    /// Contact point on the fingertip sphere (fingertip frame, origin at its centre).
    pub tip: SurfaceCoord,
    /// Angle psi, rad: finger frame x axis = `cos psi x_o - sin psi y_o`.
    pub psi_rad: f64,
}

/// Something that happened during an integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactEvent {
    /// The contact reached a sharp edge at time `t_s` (from the interval start) and was
    /// stopped there; the rest of the interval was not integrated.
    SharpEdge {
        /// Time at which the edge was reached, s.
        t_s: f64,
    },
}

/// Contact kinematics of a spherical fingertip of radius `tip_radius_m` on `object`.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactKinematics {
    /// Object shape (object frame).
    pub object: Shape,
    /// Fingertip sphere.
    pub tip: Shape,
    /// Fingertip radius, m.
    pub tip_radius_m: f64,
}

/// Result of one integrated interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integration {
    /// Final contact state.
    pub state: ContactState,
    /// Event that stopped the integration early, if any.
    pub event: Option<ContactEvent>,
}

impl ContactKinematics {
    /// Kinematics of a fingertip of radius `tip_radius_m` on `object`.
    pub fn new(object: Shape, tip_radius_m: f64) -> Self {
        Self {
            object,
            tip: Shape::Sphere {
                radius_m: tip_radius_m,
            },
            tip_radius_m,
        }
    }

    /// Initial contact at the object surface point `p_m` (object frame; projected onto
    /// the surface). The fingertip touches with its point opposite the object normal in
    /// a fingertip frame aligned with the object frame, so psi follows from the frames.
    pub fn initial_state(&self, p_m: &Vec3) -> ContactState {
        let obj = self.object.locate(p_m);
        let g = self.object.geom(&obj);
        let tip = self.tip.locate(&(-g.n * self.tip_radius_m));
        let gf = self.tip.geom(&tip);
        // Finger frame = object frame orientation: x_f in object coords is gf.x.
        let psi = (-(gf.x.dot(&g.y))).atan2(gf.x.dot(&g.x));
        ContactState {
            obj,
            tip,
            psi_rad: psi,
        }
    }

    /// Contact frame on the object (point, x, y, outward normal; object frame).
    pub fn frame(&self, s: &ContactState) -> Geom {
        self.object.geom(&s.obj)
    }

    /// Fingertip centre in the object frame: contact point + outward normal * radius.
    pub fn tip_centre(&self, s: &ContactState) -> Vec3 {
        let g = self.frame(s);
        g.p + g.n * self.tip_radius_m
    }

    /// Orientation of the fingertip frame in the object frame (the fingertip frame is
    /// the one whose surface coordinates are `s.tip`).
    pub fn tip_rotation(&self, s: &ContactState) -> Mat3 {
        let go = self.frame(s);
        let gf = self.tip.geom(&s.tip);
        let (sp, cp) = s.psi_rad.sin_cos();
        let xf_o = go.x * cp - go.y * sp;
        let yf_o = -go.x * sp - go.y * cp;
        let a = Mat3::from_columns(&[xf_o, yf_o, -go.n]);
        let b = Mat3::from_columns(&[gf.x, gf.y, gf.n]);
        a * b.transpose()
    }

    /// Time derivative of `(uv_o, uv_f, psi, phi)` for a fixed pair of charts; `phi` is
    /// the angle of the motion frame from the chart's contact frame.
    fn deriv(&self, po: &Patch, pf: &Patch, x: &[f64; 6], v: &[f64; 2], w: &[f64; 3]) -> [f64; 6] {
        let go = po.geom(&Vec2::new(x[0], x[1]));
        let gf = pf.geom(&Vec2::new(x[2], x[3]));
        let (s, c) = x[4].sin_cos();
        let (sm, cm) = x[5].sin_cos();
        let rm = Mat2::new(cm, -sm, sm, cm);
        let vt = rm * Vec2::new(v[0], v[1]);
        let wt = rm * Vec2::new(w[0], w[1]);
        let rpsi = Mat2::new(c, -s, -s, -c);
        let kf = rpsi * gf.k * rpsi;
        let rhs = Vec2::new(wt.y, -wt.x) + kf * vt;
        let kinv = (go.k + kf).try_inverse().unwrap_or_else(Mat2::zeros);
        let a = kinv * rhs;
        let b = a - vt;
        let bf = rpsi * b;
        let duo = go.e.try_inverse().unwrap_or_else(Mat2::zeros) * a;
        let duf = gf.e.try_inverse().unwrap_or_else(Mat2::zeros) * bf;
        let to = (go.t * a)[0];
        let dpsi = to - w[2] + (gf.t * bf)[0];
        [duo.x, duo.y, duf.x, duf.y, dpsi, -to]
    }

    /// One RK4 step of length `h` in fixed charts.
    fn rk4(&self, s: &ContactState, phi: f64, v: &[f64; 2], w: &[f64; 3], h: f64) -> [f64; 6] {
        let po = self.object.patch(s.obj.region);
        let pf = self.tip.patch(s.tip.region);
        let x0 = [
            s.obj.uv.x, s.obj.uv.y, s.tip.uv.x, s.tip.uv.y, s.psi_rad, phi,
        ];
        let add = |x: &[f64; 6], k: &[f64; 6], f: f64| -> [f64; 6] {
            core::array::from_fn(|i| x[i] + f * k[i])
        };
        let k1 = self.deriv(&po, &pf, &x0, v, w);
        let k2 = self.deriv(&po, &pf, &add(&x0, &k1, h / 2.0), v, w);
        let k3 = self.deriv(&po, &pf, &add(&x0, &k2, h / 2.0), v, w);
        let k4 = self.deriv(&po, &pf, &add(&x0, &k3, h), v, w);
        core::array::from_fn(|i| x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// Re-charts after a step: projects onto the surface, picks the region's chart and
    /// carries psi and phi over through the 3D frame axes. `None` if a sharp edge was
    /// crossed.
    fn rechart(&self, s: &ContactState, x: &[f64; 6]) -> Option<(ContactState, f64)> {
        let po = self.object.patch(s.obj.region);
        let pf = self.tip.patch(s.tip.region);
        let go_old = po.geom(&Vec2::new(x[0], x[1]));
        if self.object.left_sharp_region(s.obj.region, &go_old.p) {
            return None;
        }
        let mut psi = x[4];
        let mut phi = x[5];
        // Object side.
        let (q, _) = self.object.project(&go_old.p);
        let region = self.object.region_of(&q, Some(s.obj.region));
        let obj = if region != s.obj.region {
            if !self.object.regions_join_smoothly() {
                return None;
            }
            let c = SurfaceCoord {
                region,
                uv: self.object.patch(region).coords(&q),
            };
            let gn = self.object.geom(&c);
            let (sp, cp) = psi.sin_cos();
            let xf = go_old.x * cp - go_old.y * sp;
            let xf = xf - gn.n * gn.n.dot(&xf);
            psi = (-(xf.dot(&gn.y))).atan2(xf.dot(&gn.x));
            let (sm, cm) = phi.sin_cos();
            let xm = go_old.x * cm + go_old.y * sm;
            let xm = xm - gn.n * gn.n.dot(&xm);
            phi = xm.dot(&gn.y).atan2(xm.dot(&gn.x));
            c
        } else {
            SurfaceCoord {
                region,
                uv: Vec2::new(x[0], x[1]),
            }
        };
        // Finger side.
        let gf_old = pf.geom(&Vec2::new(x[2], x[3]));
        let fregion = self.tip.region_of(&gf_old.p, Some(s.tip.region));
        let tip = if fregion != s.tip.region {
            let c = SurfaceCoord {
                region: fregion,
                uv: self.tip.patch(fregion).coords(&gf_old.p),
            };
            let gn = self.tip.geom(&c);
            let delta = gn.x.dot(&gf_old.y).atan2(gn.x.dot(&gf_old.x));
            psi += delta;
            c
        } else {
            SurfaceCoord {
                region: fregion,
                uv: Vec2::new(x[2], x[3]),
            }
        };
        Some((
            ContactState {
                obj,
                tip,
                psi_rad: wrap(psi),
            },
            wrap(phi),
        ))
    }

    /// Integrates the contact equations over `duration_s` with `steps` fixed RK4 steps
    /// for a constant relative motion. Stops at a sharp edge (bisecting the last step to
    /// 1e-6 of the step) and reports it.
    pub fn integrate(
        &self,
        start: &ContactState,
        motion: RelativeMotion,
        duration_s: f64,
        steps: usize,
    ) -> Integration {
        let tr = self.integrate_trace(start, motion, duration_s, steps, 1);
        Integration {
            state: *tr.states.last().unwrap_or(start),
            event: tr.event,
        }
    }

    /// As [`ContactKinematics::integrate`], recording the state at `samples` equally
    /// spaced times (`states[0]` = start, `states[samples]` = end; `steps` is rounded up
    /// to a multiple of `samples`). After a sharp-edge event the contact stays at the
    /// edge, so the remaining samples repeat the stopped state.
    pub fn integrate_trace(
        &self,
        start: &ContactState,
        motion: RelativeMotion,
        duration_s: f64,
        steps: usize,
        samples: usize,
    ) -> Trace {
        let (v, w) = motion.twist();
        let samples = samples.max(1);
        let per = steps.max(1).div_ceil(samples);
        let steps = per * samples;
        let h = duration_s / steps as f64;
        let mut s = *start;
        let mut phi = 0.0;
        let mut states = Vec::with_capacity(samples + 1);
        states.push(s);
        let mut event = None;
        let still = matches!(motion, RelativeMotion::None) || duration_s == 0.0;
        'outer: for k in 0..steps {
            if !still {
                let x = self.rk4(&s, phi, &v, &w, h);
                match self.rechart(&s, &x) {
                    Some((n, p)) => {
                        s = n;
                        phi = p;
                    }
                    None => {
                        // Bisect the step for the edge.
                        let (mut lo, mut hi) = (0.0, h);
                        let mut best = (s, phi);
                        while hi - lo > 1e-6 * h {
                            let mid = 0.5 * (lo + hi);
                            let x = self.rk4(&s, phi, &v, &w, mid);
                            match self.rechart(&s, &x) {
                                Some(n) => {
                                    lo = mid;
                                    best = n;
                                }
                                None => hi = mid,
                            }
                        }
                        (s, phi) = best;
                        event = Some(ContactEvent::SharpEdge {
                            t_s: k as f64 * h + lo,
                        });
                        break 'outer;
                    }
                }
            }
            if (k + 1) % per == 0 {
                states.push(s);
            }
        }
        while states.len() < samples + 1 {
            states.push(s);
        }
        let g = self.object.geom(&s.obj);
        let (sm, cm) = phi.sin_cos();
        Trace {
            states,
            event,
            motion_x: g.x * cm + g.y * sm,
            motion_y: -g.x * sm + g.y * cm,
        }
    }
}

/// Sampled result of an integration, see [`ContactKinematics::integrate_trace`].
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// States at the sample times (start included).
    pub states: Vec<ContactState>,
    /// Event that stopped the contact, if any.
    pub event: Option<ContactEvent>,
    /// Motion frame x axis at the end (object frame): the transported contact-frame x
    /// axis of the interval start, the axis the twist components refer to.
    pub motion_x: Vec3,
    /// Motion frame y axis at the end (object frame).
    pub motion_y: Vec3,
}

fn wrap(a: f64) -> f64 {
    let t = core::f64::consts::TAU;
    let r = (a + core::f64::consts::PI).rem_euclid(t) - core::f64::consts::PI;
    if r.is_finite() { r } else { a }
}
