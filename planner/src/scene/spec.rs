//! The scene file's TOML structures as serde reads them, before validation; every key
//! carries its unit in the name. Poses convert to [`Pose`] here; shapes are checked by
//! [`super::validate`].

use serde::Deserialize;
use toml::Spanned;

use crate::geometry::pose::rpy_rot;
use crate::geometry::{Pose, ShapeOf, Vec3};

/// A pose in the TOML file: position and roll-pitch-yaw (`R = Rz(yaw) Ry(pitch) Rx(roll)`).
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Position, m.
    #[serde(default)]
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw, degrees.
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl From<&PoseSpec> for Pose {
    /// The rigid transform.
    fn from(spec: &PoseSpec) -> Pose {
        Pose::new(rpy_rot(&spec.rpy_deg), Vec3::from(spec.position_m))
    }
}

/// Shape description, `type = "sphere" | "ellipsoid" | "cylinder" | "box" | "polyhedron"`:
/// a [`ShapeOf`] whose polyhedron is given by its vertices.
pub type ShapeSpec = ShapeOf<VerticesSpec>;

/// A convex polyhedron as a scene file gives it: the points whose hull it is.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VerticesSpec {
    /// Vertices, m.
    pub vertices_m: Vec<[f64; 3]>,
}

/// `[object]`: shape, mass, centre of mass, start pose, goal pose.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObjectToml {
    pub(super) shape: Spanned<ShapeSpec>,
    pub(super) mass_kg: Spanned<f64>,
    #[serde(default)]
    pub(super) com_m: [f64; 3],
    pub(super) pose: Spanned<PoseSpec>,
    pub(super) goal: Spanned<PoseSpec>,
}

/// `[friction]`: coefficients per contact pair.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FrictionToml {
    pub(super) finger_object: Spanned<f64>,
    #[serde(default = "default_mu_table")]
    pub(super) object_table: f64,
    #[serde(default = "default_mu_table")]
    pub(super) object_obstacle: f64,
}

fn default_mu_table() -> f64 {
    0.4
}

/// `[world.table]`: the table-top frame, extent, slab thickness.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TableToml {
    #[serde(default)]
    pub(super) pose: PoseSpec,
    pub(super) half_extents_m: Spanned<[f64; 2]>,
    #[serde(default = "default_table_thickness")]
    pub(super) thickness_m: f64,
}

fn default_table_thickness() -> f64 {
    0.02
}

/// `[[world.obstacles]]`: name, pose, shape.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObstacleToml {
    #[serde(default)]
    pub(super) name: String,
    #[serde(default)]
    pub(super) pose: PoseSpec,
    pub(super) shape: Spanned<ShapeSpec>,
}

/// `[world]`: gravity, table, obstacles.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WorldToml {
    #[serde(default = "default_gravity")]
    pub(super) gravity_m_s2: [f64; 3],
    #[serde(default)]
    pub(super) table: Option<TableToml>,
    #[serde(default)]
    pub(super) obstacles: Vec<ObstacleToml>,
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

impl Default for WorldToml {
    fn default() -> Self {
        Self {
            gravity_m_s2: default_gravity(),
            table: None,
            obstacles: Vec::new(),
        }
    }
}

/// `[arm]`: the base pose.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct ArmToml {
    #[serde(default)]
    pub(super) base: PoseSpec,
}

/// `[hand]`: the palm pose and the hand's sizes (robot-model's defaults where absent).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct HandToml {
    pub(super) palm: Spanned<PoseSpec>,
    #[serde(default)]
    pub(super) palm_radius_m: Option<f64>,
    #[serde(default)]
    pub(super) slide_m: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) link_m: Option<[f64; 3]>,
    #[serde(default)]
    pub(super) tip_radius_m: Option<f64>,
    #[serde(default = "default_link_radius")]
    pub(super) link_radius_m: f64,
    #[serde(default = "default_palm_thickness")]
    pub(super) palm_thickness_m: f64,
}

fn default_link_radius() -> f64 {
    0.006
}
fn default_palm_thickness() -> f64 {
    0.01
}

/// One `[[grasp.contacts]]`: finger, point on the object, friction coefficient.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ContactToml {
    pub(super) finger: Spanned<usize>,
    pub(super) point_m: Spanned<[f64; 3]>,
    #[serde(default)]
    pub(super) mu: Option<f64>,
}

/// `[grasp]`: the initial contacts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GraspToml {
    pub(super) contacts: Spanned<Vec<Spanned<ContactToml>>>,
}

/// `[plan]`: how the scene is to be planned.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct PlanToml {
    #[serde(default)]
    pub(super) palm: Option<super::PalmMode>,
    /// Largest distance any body point moves between two collision checks, m.
    #[serde(default)]
    pub(super) check_spacing_m: Option<Spanned<f64>>,
    /// Largest rotation of any body between two collision checks, deg.
    #[serde(default)]
    pub(super) check_spacing_deg: Option<Spanned<f64>>,
    /// Duration of each segment between two subgoals, s.
    #[serde(default)]
    pub(super) segment_duration_s: Option<Spanned<f64>>,
}

/// A whole scene file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneToml {
    #[serde(default)]
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    pub(super) object: ObjectToml,
    pub(super) friction: FrictionToml,
    #[serde(default)]
    pub(super) world: WorldToml,
    #[serde(default)]
    pub(super) arm: ArmToml,
    pub(super) hand: HandToml,
    pub(super) grasp: GraspToml,
    #[serde(default)]
    pub(super) plan: PlanToml,
}
