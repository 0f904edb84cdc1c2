//! Scene files: object, obstacles, table, hand, arm base, initial grasp, goal pose.
//!
//! TOML, every key carries its unit in the name (`_m`, `_kg`, `_deg`, `_m_s2`); angles
//! are in degrees only (`rpy_deg`). A key with the wrong unit (`radius_mm`) is an unknown
//! key and is reported with the expected name. Every error names the file, line, column
//! and field. See `planner/MECHANICS.md` for the format reference and
//! `examples/scenes/` for examples; [`DEMO_SCENE`] is built in.
//!
//! Frames: **world** (gravity given here; the arm base, table, obstacles, palm and the
//! object poses are world poses), **object** (origin at the shape centre; contact points,
//! centre of mass), **palm** (= PUMA tool frame, see robot-model).

pub mod model;
pub mod source;
pub mod spec;
pub mod validate;

use robot_model::Puma560;

use crate::geometry::Vec3;

pub use model::{
    CheckSpacing, FrictionPairs, GraspContact, ObjectModel, Obstacle, PalmMode, Scene, SceneSource,
    Table,
};
pub use source::SceneError;
pub use spec::{PoseSpec, ShapeSpec, VerticesSpec};
pub use validate::{ON_SURFACE_TOL_M, nearest_finger_solution};

/// The built-in demo scene (`examples/scenes/sphere-rotate.toml`).
pub const DEMO_SCENE: &str = include_str!("../../../examples/scenes/sphere-rotate.toml");
/// File name reported for errors in [`DEMO_SCENE`].
pub const DEMO_SCENE_NAME: &str = "examples/scenes/sphere-rotate.toml";

impl Scene {
    /// The built-in demo scene.
    pub fn demo() -> Scene {
        Scene::parse(DEMO_SCENE_NAME, DEMO_SCENE).expect("built-in demo scene is valid")
    }

    /// Reads and validates a scene file.
    pub fn load(path: &std::path::Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: file.clone(),
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("cannot read: {e}"),
        })?;
        Scene::parse(&file, &text)
    }

    /// Parses and validates a scene; `file` is used in error messages. The checks run in
    /// the order of [`validate`]; the first that fails is the error.
    pub fn parse(file: &str, text: &str) -> Result<Scene, SceneError> {
        let src = source::Src { file, text };
        let raw: spec::SceneToml = src.deserialize()?;
        let object = validate::object(&src, &raw.object)?;
        let friction = validate::friction(&src, &raw.friction)?;
        let (gravity_world_m_s2, table, obstacles) = validate::world(&src, &raw.world)?;
        let arm_base_world = validate::arm_base(&src, &raw.arm)?;
        let (hand, palm_world) = validate::hand(&src, &raw.hand)?;
        let arm = Puma560::standard();
        let arm_q_rad =
            validate::arm_reach(&src, &raw.hand, &arm, &arm_base_world, &palm_world, &object)?;
        let frame = validate::GraspFrame {
            object: &object,
            hand: &hand,
            palm_world: &palm_world,
            mu: friction.finger_object,
        };
        let grasp = validate::grasp(&src, &raw.grasp, &raw.object, &frame)?;
        Ok(Scene {
            source: SceneSource {
                file: file.to_string(),
                text: text.to_string(),
            },
            name: raw.name,
            description: raw.description,
            object,
            friction,
            gravity_world_m_s2,
            table,
            obstacles,
            arm,
            arm_base_world,
            hand,
            link_radius_m: raw.hand.link_radius_m,
            palm_thickness_m: raw.hand.palm_thickness_m,
            palm_world,
            contacts: grasp.contacts,
            arm_q_rad,
            finger_q_rad: grasp.finger_q_rad,
            palm_mode: raw.plan.palm.unwrap_or_default(),
            check_spacing: validate::check_spacing(&src, &raw.plan)?,
            segment_duration_s: validate::segment_duration(&src, &raw.plan)?,
        })
    }

    /// Fingertip radius, m.
    pub fn tip_radius_m(&self) -> f64 {
        self.hand.params().finger.tip_radius_m
    }

    /// The contact points of the initial grasp (object frame, m): the reference grasp the
    /// local planner's grasp term pulls the final contacts of every segment to.
    pub fn reference_points(&self) -> Vec<Vec3> {
        self.contacts.iter().map(|c| c.point_m).collect()
    }
}
