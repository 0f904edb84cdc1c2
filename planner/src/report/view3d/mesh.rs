//! Triangle meshes of the drawn bodies. Every body of a scene is convex, so a mesh is
//! the convex hull of points on its true surface ([`Shape::outline_samples`]: the
//! sphere and ellipsoid on a 15 degree grid, the cylinder's rims, the rounded box's
//! corner balls, the polyhedron's vertices), its triangles facing outwards.

use parry3d::math::Vector as PVec;
use robot_model::Pose;

use crate::geometry::{Shape, Vec3};

/// Triangles over shared points.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Points, in the mesh's frame, m.
    pub pts: Vec<Vec3>,
    /// Triangles as point indices, counter-clockwise seen from outside.
    pub tris: Vec<[usize; 3]>,
    /// Per triangle: drawn in the surface's mark colour (empty: none is).
    pub marked: Vec<bool>,
}

impl Mesh {
    /// The convex hull of `pts`; `None` if they span no volume.
    pub fn convex_hull(pts: &[Vec3]) -> Option<Mesh> {
        let p: Vec<PVec> = pts
            .iter()
            .map(|v| PVec::new(v.x as f32, v.y as f32, v.z as f32))
            .collect();
        let (verts, tris) = parry3d::transformation::try_convex_hull(&p).ok()?;
        if tris.is_empty() {
            return None;
        }
        let mut mesh = Mesh {
            pts: verts
                .iter()
                .map(|v| Vec3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z)))
                .collect(),
            tris: tris.iter().map(|t| t.map(|i| i as usize)).collect(),
            marked: Vec::new(),
        };
        mesh.orient_outwards();
        Some(mesh)
    }

    /// The mesh of `shape` in its frame; `None` for the unbounded plane.
    pub fn of_shape(shape: &Shape) -> Option<Mesh> {
        let pts: Vec<Vec3> = shape
            .outline_samples()
            .iter()
            .map(|p| Vec3::from(*p))
            .collect();
        Mesh::convex_hull(&pts)
    }

    /// A box of half extents `half_m` centred on the origin, each face split into
    /// `cells` x `cells` squares (so that depth sorting works next to smaller bodies).
    pub fn cuboid(half_m: [f64; 3], cells: usize) -> Mesh {
        let n = cells.max(1);
        let mut mesh = Mesh::default();
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let base = mesh.pts.len();
                for i in 0..=n {
                    for j in 0..=n {
                        let mut p = Vec3::zeros();
                        p[axis] = sign * half_m[axis];
                        p[u] = half_m[u] * (2.0 * i as f64 / n as f64 - 1.0);
                        p[v] = half_m[v] * (2.0 * j as f64 / n as f64 - 1.0);
                        mesh.pts.push(p);
                    }
                }
                let at = |i: usize, j: usize| base + i * (n + 1) + j;
                for i in 0..n {
                    for j in 0..n {
                        mesh.tris.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                        mesh.tris.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
                    }
                }
            }
        }
        mesh.orient_outwards();
        mesh
    }

    /// A circular cylinder of `radius_m` along z from `z0_m` to `z1_m`, `sides` sides.
    pub fn cylinder(radius_m: f64, z0_m: f64, z1_m: f64, sides: usize) -> Option<Mesh> {
        let pts: Vec<Vec3> = (0..sides.max(3))
            .flat_map(|j| {
                let a = std::f64::consts::TAU * j as f64 / sides.max(3) as f64;
                [z0_m, z1_m].map(|z| Vec3::new(radius_m * a.cos(), radius_m * a.sin(), z))
            })
            .collect();
        Mesh::convex_hull(&pts)
    }

    /// The open cone of half angle `half_angle_rad` with its apex at `apex_m`, opening
    /// along the unit `axis` to a rim `height_m` away (a friction cone), `sides` sides.
    pub fn cone(
        apex_m: &Vec3,
        axis: &Vec3,
        half_angle_rad: f64,
        height_m: f64,
        sides: usize,
    ) -> Mesh {
        let a = axis.normalize();
        let helper = if a.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        };
        let e1 = a.cross(&helper).normalize();
        let e2 = a.cross(&e1);
        let r = height_m * half_angle_rad.tan();
        let n = sides.max(3);
        let mut pts = vec![*apex_m];
        pts.extend((0..n).map(|j| {
            let t = std::f64::consts::TAU * j as f64 / n as f64;
            apex_m + a * height_m + (e1 * t.cos() + e2 * t.sin()) * r
        }));
        let tris = (0..n).map(|j| [0, 1 + j, 1 + (j + 1) % n]).collect();
        Mesh {
            pts,
            tris,
            marked: Vec::new(),
        }
    }

    /// The mesh moved by `pose` (its frame in the target frame).
    pub fn transformed(&self, pose: &Pose) -> Mesh {
        Mesh {
            pts: self.pts.iter().map(|p| pose.transform_point(p)).collect(),
            tris: self.tris.clone(),
            marked: self.marked.clone(),
        }
    }

    /// This mesh with the triangles in every other octant of its frame marked (a beach
    /// ball's pattern): a body's turn shows even where its outline does not change.
    pub fn with_octant_marks(mut self) -> Mesh {
        self.marked = self
            .tris
            .iter()
            .map(|t| {
                let c = t.iter().fold(Vec3::zeros(), |s, &i| s + self.pts[i]);
                c.iter().filter(|x| **x < 0.0).count() % 2 == 1
            })
            .collect();
        self
    }

    /// Turns every triangle to face away from the centroid (right for convex meshes
    /// and for the faces of a box).
    fn orient_outwards(&mut self) {
        let c = self.pts.iter().fold(Vec3::zeros(), |s, p| s + p) / self.pts.len().max(1) as f64;
        for t in &mut self.tris {
            let [a, b, d] = t.map(|i| self.pts[i]);
            if (b - a).cross(&(d - a)).dot(&((a + b + d) / 3.0 - c)) < 0.0 {
                t.swap(1, 2);
            }
        }
    }

    /// The enclosed volume, m^3 (divergence theorem; outward triangles).
    pub fn volume_m3(&self) -> f64 {
        self.tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.pts[i]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The meshes enclose their shapes' volumes (a hull of surface samples is a little
    /// smaller than a curved body), with every triangle facing outwards.
    #[test]
    fn shape_meshes_enclose_the_shapes_volume() {
        let cases: Vec<(Shape, f64, f64)> = vec![
            (
                Shape::Sphere { radius_m: 0.03 },
                4.0 / 3.0 * PI * 0.03f64.powi(3),
                0.04,
            ),
            (
                Shape::Ellipsoid {
                    semi_axes_m: [0.04, 0.03, 0.02],
                },
                4.0 / 3.0 * PI * 0.04 * 0.03 * 0.02,
                0.04,
            ),
            (
                Shape::Cylinder {
                    radius_m: 0.02,
                    half_height_m: 0.05,
                },
                PI * 0.02 * 0.02 * 0.1,
                0.01,
            ),
            (
                Shape::RoundedBox {
                    half_extents_m: [0.03, 0.02, 0.01],
                    edge_radius_m: 0.0,
                },
                0.06 * 0.04 * 0.02,
                1e-4,
            ),
        ];
        for (shape, volume, tol) in cases {
            let mesh = Mesh::of_shape(&shape).expect("a mesh");
            let v = mesh.volume_m3();
            assert!(v <= volume * (1.0 + 1e-4), "{shape:?}: {v} > {volume}");
            assert!(v >= volume * (1.0 - tol), "{shape:?}: {v} < {volume}");
        }
        assert!(Mesh::of_shape(&Shape::Plane).is_none());
        let cube = Mesh::cuboid([0.5, 1.0, 1.5], 4);
        assert!((cube.volume_m3() - 6.0).abs() < 1e-9);
        assert_eq!(cube.tris.len(), 6 * 4 * 4 * 2);
    }
}
