//! The validated scene: the object, friction, the table and obstacles, the arm and the
//! hand, the initial grasp with its joint angles.

use robot_model::{Hand, Puma560};

use crate::geometry::{Pose, Shape, Vec3};

/// How the palm moves while the fingers manipulate: the scene file's `[plan] palm` and
/// `host-planner plan --palm`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PalmMode {
    /// The arm moves the palm with the fingers so that the rolling fingertips roll and
    /// the sliding one slides (the paper's section 5,
    /// [`crate::mechanics::coordinated`]).
    #[default]
    #[cfg_attr(feature = "clap", value(name = "coordinated"))]
    Coordinated,
    /// The palm follows the object rigidly and the fingers alone re-place the contacts
    /// (the object never moves relative to the palm; a baseline: rolling contacts slip).
    #[cfg_attr(feature = "clap", value(name = "follow-object"))]
    FollowObject,
    /// The palm stays; the fingers alone move the object (fingertip positions only).
    #[cfg_attr(feature = "clap", value(name = "fixed"))]
    Fixed,
}

impl PalmMode {
    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PalmMode::Coordinated => "coordinated",
            PalmMode::FollowObject => "follow-object",
            PalmMode::Fixed => "fixed",
        }
    }
}

/// The object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectModel {
    /// Shape in the object frame.
    pub shape: Shape,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, object frame, m.
    pub com_m: Vec3,
    /// Initial pose (object frame in world).
    pub pose_world: Pose,
    /// Desired pose (object frame in world).
    pub goal_world: Pose,
}

/// Friction coefficients per contact pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionPairs {
    /// Fingertip on object (default of every grasp contact).
    pub finger_object: f64,
    /// Object on table.
    pub object_table: f64,
    /// Object on obstacles.
    pub object_obstacle: f64,
}

/// The table (additional contact surface): a slab whose top face is the plane z = 0 of
/// its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// Table-top frame in world (z up out of the top).
    pub pose_world: Pose,
    /// Half extents of the top, m.
    pub half_extents_m: [f64; 2],
    /// Slab thickness below the top, m.
    pub thickness_m: f64,
}

/// A static obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Name (for reports).
    pub name: String,
    /// Shape in its frame.
    pub shape: Shape,
    /// Its frame in world.
    pub pose_world: Pose,
}

/// One finger contact of the grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspContact {
    /// Finger index 0..3.
    pub finger: usize,
    /// Contact point on the object surface, object frame, m.
    pub point_m: Vec3,
    /// Friction coefficient fingertip/object.
    pub mu: f64,
}

/// A scene file's text as it was read.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneSource {
    /// The file name its errors name.
    pub file: String,
    /// The TOML text.
    pub text: String,
}

/// A validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The text it was parsed from ([`Scene::parse`]): the plan's diagnostics carry it,
    /// so a report draws the scene the plan was made for.
    pub source: SceneSource,
    /// Name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The object.
    pub object: ObjectModel,
    /// Friction coefficients.
    pub friction: FrictionPairs,
    /// Gravity in world, m/s^2.
    pub gravity_world_m_s2: Vec3,
    /// Table, if any.
    pub table: Option<Table>,
    /// Static obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Arm model (its base pose is [`Scene::arm_base_world`]).
    pub arm: Puma560,
    /// Arm base frame in world.
    pub arm_base_world: Pose,
    /// Hand model.
    pub hand: Hand,
    /// Finger link capsule radius, m (collision model).
    pub link_radius_m: f64,
    /// Palm slab thickness, m (collision model: a cylinder of radius palm radius +
    /// link radius behind the palm face z_P <= 0).
    pub palm_thickness_m: f64,
    /// Palm (tool) frame in world at the initial grasp.
    pub palm_world: Pose,
    /// Initial grasp contacts.
    pub contacts: Vec<GraspContact>,
    /// Arm joint angles of the initial grasp (IK solution nearest to zero), rad.
    pub arm_q_rad: [f64; 6],
    /// Finger joint angles of the initial grasp per contact, rad.
    pub finger_q_rad: Vec<[f64; 3]>,
    /// How the palm moves while planning this scene (`[plan] palm`; coordinated when
    /// absent).
    pub palm_mode: PalmMode,
    /// How far apart the plan's motion is checked for collisions (`[plan]
    /// check_spacing_m`, `check_spacing_deg`; [`crate::sweep`]).
    pub check_spacing: CheckSpacing,
    /// Duration of each segment between two subgoals, s (`[plan] segment_duration_s`;
    /// [`crate::local::LocalOptions::segment_duration_s`] when absent).
    pub segment_duration_s: Option<f64>,
}

/// The largest motion between two collision checks of a plan: no point of any body
/// moves farther than `distance_m`, no body turns by more than `angle_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckSpacing {
    /// Distance, m (default 5 mm).
    pub distance_m: f64,
    /// Angle, rad (default 3 deg).
    pub angle_rad: f64,
}

impl Default for CheckSpacing {
    fn default() -> Self {
        CheckSpacing {
            distance_m: 0.005,
            angle_rad: 3f64.to_radians(),
        }
    }
}
