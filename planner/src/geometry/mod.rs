//! Geometry of the bodies: shapes, their surface charts, and rigid poses.
//!
//! - [`shape`]: the shapes of the object, the obstacles and the fingertips (sphere,
//!   ellipsoid, cylinder, rounded box, convex polyhedron, plane) in their own frame:
//!   closest surface point, signed distance, chart regions, support points, outline
//!   samples;
//! - [`chart`]: the smooth charts covering every shape, with the contact frame and
//!   Montana's curvature forms at a point;
//! - [`pose`]: the rigid transform every frame is given as ([`Pose`], robot-model's:
//!   rotation matrix and position) and the SE(3) interpolation between two poses.
//!
//! Vectors and matrices are robot-model's [`Vec3`] and [`Mat3`] (`f64`); a name says its
//! frame where it is not the shape's own (`*_world`, `*_palm`, `*_object`).

pub mod chart;
pub mod pose;
pub mod shape;

pub use chart::{Geom, Mat2, Patch, Vec2};
pub use robot_model::{Mat3, Pose, Vec3};
pub use shape::{Face, Polyhedron, Region, Shape, ShapeOf, SurfaceCoord};
