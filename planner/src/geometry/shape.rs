//! Shapes in their own frame (origin at the shape's centre): the object, the obstacles,
//! the fingertips and the table top.
//!
//! Every shape is covered by the charts of [`super::chart`], one per region: a
//! sphere/ellipsoid uses two charts (poles on z and on x, switched when |latitude|
//! exceeds 1.1 rad), a rounded box has 6 face planes, 12 cylindrical edges and 8
//! spherical corners (curvature jumps between them: piecewise), a cylinder has its side
//! and two caps separated by a **sharp** rim, a convex polyhedron has planar faces
//! separated by sharp edges.

use robot_model::{Mat3, Vec3};
use serde::Deserialize;

use super::chart::{Geom, Patch, Vec2, any_perpendicular};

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

/// A shape in its own frame (origin at the shape's centre), generic in how a convex
/// polyhedron is given: [`Shape`] (with its hull) in the model, its vertices in a scene
/// file (`scene::ShapeSpec`). The variants and field names are the scene format's
/// (`type = "sphere" | "ellipsoid" | "cylinder" | "box" | "polyhedron"`, every size with
/// its unit); the plane is not a scene shape.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(
    tag = "type",
    rename_all = "lowercase",
    deny_unknown_fields,
    expecting = "internally tagged enum ShapeSpec"
)]
pub enum ShapeOf<P> {
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// Ellipsoid with semi-axes along the frame axes.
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
    /// Box with rounded edges and corners (`type = "box"`): the inner box
    /// `half_extents - edge_radius` swept by a ball of radius `edge_radius`.
    #[serde(rename = "box")]
    RoundedBox {
        /// Outer half extents, m.
        half_extents_m: [f64; 3],
        /// Edge (and corner) radius, m (the object's in `(0, min half extent]`, an
        /// obstacle's may be 0; default 0).
        #[serde(default)]
        edge_radius_m: f64,
    },
    /// Convex polyhedron (sharp edges).
    Polyhedron(P),
    /// The plane z = 0 with outward normal +z (a table top in its own frame).
    #[serde(skip)]
    Plane,
}

/// Object (or fingertip) shape, in its own frame (origin at the shape's centre).
pub type Shape = ShapeOf<Polyhedron>;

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
                let e1 = any_perpendicular(&f.normal);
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
    pub fn left_sharp_region(&self, region: Region, p: &Vec3) -> bool {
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

impl Shape {
    /// Extreme points of the shape (its frame) in the direction `d` (unit), those within
    /// `tol_m` of the extreme support value.
    pub fn support_points(&self, d: &Vec3, tol_m: f64) -> Vec<Vec3> {
        let pick = |cands: Vec<Vec3>, offset: f64| -> Vec<Vec3> {
            let best = cands
                .iter()
                .map(|p| p.dot(d))
                .fold(f64::NEG_INFINITY, f64::max);
            cands
                .into_iter()
                .filter(|p| p.dot(d) >= best - tol_m)
                .map(|p| p + d * offset)
                .collect()
        };
        match self {
            Shape::Sphere { radius_m } => vec![d * *radius_m],
            Shape::Ellipsoid { semi_axes_m: a } => {
                let a2 = Vec3::new(a[0] * a[0], a[1] * a[1], a[2] * a[2]);
                let q = a2.component_mul(d);
                vec![q / d.dot(&q).sqrt()]
            }
            Shape::RoundedBox {
                half_extents_m: h,
                edge_radius_m: r,
            } => {
                let hi = Vec3::from(*h) - Vec3::repeat(*r);
                let corners = (0..8)
                    .map(|i| {
                        Vec3::new(
                            if i & 1 == 0 { -hi.x } else { hi.x },
                            if i & 2 == 0 { -hi.y } else { hi.y },
                            if i & 4 == 0 { -hi.z } else { hi.z },
                        )
                    })
                    .collect();
                let mut v = pick(corners, *r);
                v.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
                v
            }
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => {
                let rim = (0..64)
                    .map(|j| {
                        let a = std::f64::consts::TAU * (j % 32) as f64 / 32.0;
                        let z = if j < 32 {
                            *half_height_m
                        } else {
                            -half_height_m
                        };
                        Vec3::new(radius_m * a.cos(), radius_m * a.sin(), z)
                    })
                    .collect();
                pick(rim, 0.0)
            }
            Shape::Polyhedron(p) => pick(p.vertices.clone(), 0.0),
            Shape::Plane => Vec::new(),
        }
    }

    /// Surface points of the shape (its frame, m) whose convex hull is the shape (exactly for
    /// polyhedra and up to the 15 degree sampling of curved parts otherwise), so that the hull
    /// of their projection is the projected outline. Empty for the plane.
    pub fn outline_samples(&self) -> Vec<[f64; 3]> {
        match self {
            Shape::Sphere { radius_m } => sphere_directions()
                .into_iter()
                .map(|d| d.map(|x| x * radius_m))
                .collect(),
            Shape::Ellipsoid { semi_axes_m: a } => sphere_directions()
                .into_iter()
                .map(|d| [d[0] * a[0], d[1] * a[1], d[2] * a[2]])
                .collect(),
            Shape::Cylinder {
                radius_m,
                half_height_m,
            } => (0..48)
                .flat_map(|j| {
                    let a = std::f64::consts::TAU * j as f64 / 48.0;
                    let (x, y) = (radius_m * a.cos(), radius_m * a.sin());
                    [[x, y, *half_height_m], [x, y, -half_height_m]]
                })
                .collect(),
            Shape::RoundedBox {
                half_extents_m: h,
                edge_radius_m: r,
            } => {
                // Every inner corner swept by the ball; only the directions of its octant can
                // lie on the hull.
                let dirs = sphere_directions();
                let mut pts = Vec::new();
                for corner in 0..8 {
                    let s = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { 1.0 } else { -1.0 });
                    for d in &dirs {
                        if (0..3).all(|k| d[k] * s[k] >= -1e-12) {
                            pts.push([0, 1, 2].map(|k| s[k] * (h[k] - r) + r * d[k]));
                        }
                    }
                }
                pts
            }
            Shape::Polyhedron(p) => p.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
            Shape::Plane => Vec::new(),
        }
    }
}

/// Unit directions every 15 degrees of latitude and longitude (poles once).
fn sphere_directions() -> Vec<[f64; 3]> {
    let mut d = vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
    for lat in -5..=5 {
        let b = (lat as f64 * 15.0).to_radians();
        for lon in 0..24 {
            let a = (lon as f64 * 15.0).to_radians();
            d.push([b.cos() * a.cos(), b.cos() * a.sin(), b.sin()]);
        }
    }
    d
}
