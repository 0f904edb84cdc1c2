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

use std::ops::Range;

use robot_model::hand::FingerIkSolution;
use robot_model::{Hand, HandParams, Puma560};
use serde::Deserialize;
use toml::Spanned;

use crate::geometry::pose::rpy_rot;
use crate::geometry::{Polyhedron, Pose, Shape, Vec3};

/// The built-in demo scene (`examples/scenes/sphere-rotate.toml`).
pub const DEMO_SCENE: &str = include_str!("../../../examples/scenes/sphere-rotate.toml");
/// File name reported for errors in [`DEMO_SCENE`].
pub const DEMO_SCENE_NAME: &str = "examples/scenes/sphere-rotate.toml";

/// Tolerance for "contact point on the surface", m.
pub const ON_SURFACE_TOL_M: f64 = 1e-4;

/// A scene error with its location.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{column}: {field}: {message}")]
pub struct SceneError {
    /// File name as given to [`Scene::parse`].
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Dotted field path (e.g. `grasp.contacts[1].point_m`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

// ------------------------------------------------------------------------------------
// Raw TOML structures.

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

impl PoseSpec {
    /// The rigid transform.
    pub fn pose(&self) -> Pose {
        Pose::new(rpy_rot(&self.rpy_deg), Vec3::from(self.position_m))
    }
}

/// Shape description, `type = "sphere" | "ellipsoid" | "cylinder" | "box" | "polyhedron"`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// Ellipsoid with semi-axes along the object frame axes.
    Ellipsoid {
        /// Semi-axes, m.
        semi_axes_m: [f64; 3],
    },
    /// Cylinder along the object z axis.
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Half height, m.
        half_height_m: f64,
    },
    /// Box with rounded edges (edge radius > 0 for the object; obstacles may use 0).
    Box {
        /// Outer half extents, m.
        half_extents_m: [f64; 3],
        /// Edge radius, m.
        #[serde(default)]
        edge_radius_m: f64,
    },
    /// Convex polyhedron (hull of the vertices).
    Polyhedron {
        /// Vertices, m.
        vertices_m: Vec<[f64; 3]>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectToml {
    shape: Spanned<ShapeSpec>,
    mass_kg: Spanned<f64>,
    #[serde(default)]
    com_m: [f64; 3],
    pose: Spanned<PoseSpec>,
    goal: Spanned<PoseSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FrictionToml {
    finger_object: Spanned<f64>,
    #[serde(default = "default_mu_table")]
    object_table: f64,
    #[serde(default = "default_mu_table")]
    object_obstacle: f64,
}

fn default_mu_table() -> f64 {
    0.4
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TableToml {
    #[serde(default)]
    pose: PoseSpec,
    half_extents_m: Spanned<[f64; 2]>,
    #[serde(default = "default_table_thickness")]
    thickness_m: f64,
}

fn default_table_thickness() -> f64 {
    0.02
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleToml {
    #[serde(default)]
    name: String,
    #[serde(default)]
    pose: PoseSpec,
    shape: Spanned<ShapeSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldToml {
    #[serde(default = "default_gravity")]
    gravity_m_s2: [f64; 3],
    #[serde(default)]
    table: Option<TableToml>,
    #[serde(default)]
    obstacles: Vec<ObstacleToml>,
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

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ArmToml {
    #[serde(default)]
    base: PoseSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HandToml {
    palm: Spanned<PoseSpec>,
    #[serde(default)]
    palm_radius_m: Option<f64>,
    #[serde(default)]
    slide_m: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    link_m: Option<[f64; 3]>,
    #[serde(default)]
    tip_radius_m: Option<f64>,
    #[serde(default = "default_link_radius")]
    link_radius_m: f64,
    #[serde(default = "default_palm_thickness")]
    palm_thickness_m: f64,
}

fn default_link_radius() -> f64 {
    0.006
}
fn default_palm_thickness() -> f64 {
    0.01
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactToml {
    finger: Spanned<usize>,
    point_m: Spanned<[f64; 3]>,
    #[serde(default)]
    mu: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraspToml {
    contacts: Spanned<Vec<Spanned<ContactToml>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneToml {
    #[serde(default)]
    name: String,
    #[serde(default)]
    description: String,
    object: ObjectToml,
    friction: FrictionToml,
    #[serde(default)]
    world: WorldToml,
    #[serde(default)]
    arm: ArmToml,
    hand: HandToml,
    grasp: GraspToml,
}

// ------------------------------------------------------------------------------------
// Validated scene.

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

/// A validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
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
}

struct Src<'a> {
    file: &'a str,
    text: &'a str,
}

impl Src<'_> {
    fn err(
        &self,
        span: Option<Range<usize>>,
        field: &str,
        message: impl Into<String>,
    ) -> SceneError {
        let off = span.map(|r| r.start).unwrap_or(0).min(self.text.len());
        let before = &self.text[..off];
        let line = before.matches('\n').count() + 1;
        let column = off - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
        let field = if field.is_empty() {
            self.field_at(off)
        } else {
            field.to_string()
        };
        SceneError {
            file: self.file.to_string(),
            line,
            column,
            field,
            message: message.into(),
        }
    }

    /// Offset of the first line at or after `from` whose key is `key`.
    fn find_key(&self, from: usize, key: &str) -> Option<usize> {
        let mut off = self.text[..from.min(self.text.len())]
            .rfind('\n')
            .map(|i| i + 1)
            .unwrap_or(0);
        for line in self.text[off..].split_inclusive('\n') {
            let t = line.trim_start();
            if let Some((k, _)) = t.split_once('=')
                && k.trim() == key
            {
                return Some(off + (line.len() - t.len()));
            }
            off += line.len();
        }
        None
    }

    /// Dotted key at a byte offset: the last table header above plus the key of the line.
    fn field_at(&self, off: usize) -> String {
        let start = self.text[..off].rfind('\n').map(|i| i + 1).unwrap_or(0);
        let end = self.text[off..]
            .find('\n')
            .map(|i| off + i)
            .unwrap_or(self.text.len());
        let line = &self.text[start..end];
        let key = line
            .split_once('=')
            .map(|(k, _)| k.trim().to_string())
            .unwrap_or_default();
        let header = self.text[..end]
            .lines()
            .rev()
            .find_map(|l| {
                let t = l.trim();
                t.starts_with('[')
                    .then(|| t.trim_matches(|c| c == '[' || c == ']').to_string())
            })
            .unwrap_or_default();
        match (header.is_empty(), key.is_empty()) {
            (true, _) => key,
            (false, true) => header,
            (false, false) => format!("{header}.{key}"),
        }
    }
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn shape_from_spec(spec: &ShapeSpec, object: bool) -> Result<Shape, String> {
    let pos = |x: f64| x.is_finite() && x > 0.0;
    Ok(match spec {
        ShapeSpec::Sphere { radius_m } => {
            if !pos(*radius_m) {
                return Err("radius_m must be > 0".into());
            }
            Shape::Sphere {
                radius_m: *radius_m,
            }
        }
        ShapeSpec::Ellipsoid { semi_axes_m } => {
            if !semi_axes_m.iter().all(|x| pos(*x)) {
                return Err("semi_axes_m must all be > 0".into());
            }
            Shape::Ellipsoid {
                semi_axes_m: *semi_axes_m,
            }
        }
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        } => {
            if !pos(*radius_m) || !pos(*half_height_m) {
                return Err("radius_m and half_height_m must be > 0".into());
            }
            Shape::Cylinder {
                radius_m: *radius_m,
                half_height_m: *half_height_m,
            }
        }
        ShapeSpec::Box {
            half_extents_m,
            edge_radius_m,
        } => {
            if !half_extents_m.iter().all(|x| pos(*x)) {
                return Err("half_extents_m must all be > 0".into());
            }
            let min = half_extents_m.iter().cloned().fold(f64::INFINITY, f64::min);
            let r_ok = if object {
                pos(*edge_radius_m)
            } else {
                edge_radius_m.is_finite() && *edge_radius_m >= 0.0
            };
            if !r_ok || *edge_radius_m > min {
                return Err(format!(
                    "edge_radius_m must be in {} .. {min} (smallest half extent){}",
                    if object { "(0" } else { "[0" },
                    if object {
                        "; use a polyhedron for sharp edges"
                    } else {
                        ""
                    }
                ));
            }
            Shape::RoundedBox {
                half_extents_m: *half_extents_m,
                edge_radius_m: *edge_radius_m,
            }
        }
        ShapeSpec::Polyhedron { vertices_m } => {
            if !vertices_m.iter().all(finite3) {
                return Err("vertices_m must be finite".into());
            }
            let p = Polyhedron::from_vertices(vertices_m.iter().map(|v| Vec3::from(*v)).collect())
                .ok_or("vertices_m must hold 4..200 points spanning a volume")?;
            Shape::Polyhedron(p)
        }
    })
}

fn pose_ok(p: &PoseSpec) -> bool {
    finite3(&p.position_m) && finite3(&p.rpy_deg)
}

/// Nearest (max-norm) IK solution to `q_ref`.
pub fn nearest_finger_solution(sols: &[FingerIkSolution], q_ref: &[f64; 3]) -> Option<[f64; 3]> {
    sols.iter()
        .map(|s| s.q_rad)
        .min_by(|a, b| dist3(a, q_ref).total_cmp(&dist3(b, q_ref)))
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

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

    /// Parses and validates a scene; `file` is used in error messages.
    pub fn parse(file: &str, text: &str) -> Result<Scene, SceneError> {
        let src = Src { file, text };
        let raw: SceneToml = toml::from_str(text).map_err(|e| {
            let msg = e.message().trim().to_string();
            let mut span = e.span();
            // Errors inside tagged tables (shapes) carry the table's span: find the key.
            if let (Some(key), Some(sp)) = (
                msg.strip_prefix("unknown field `")
                    .and_then(|k| k.split('`').next()),
                &span,
            ) && let Some(off) = src.find_key(sp.start, key)
            {
                span = Some(off..off + key.len());
            }
            let msg = unit_hint(&msg)
                .map(|h| format!("{msg} ({h})"))
                .unwrap_or(msg);
            src.err(span, "", msg)
        })?;

        // Object.
        let o = &raw.object;
        let shape = shape_from_spec(o.shape.get_ref(), true)
            .map_err(|m| src.err(Some(o.shape.span()), "object.shape", m))?;
        let mass = *o.mass_kg.get_ref();
        if !(mass.is_finite() && mass > 0.0) {
            return Err(src.err(Some(o.mass_kg.span()), "object.mass_kg", "mass must be > 0"));
        }
        if !finite3(&o.com_m) {
            return Err(src.err(None, "object.com_m", "not finite"));
        }
        for (p, name) in [(&o.pose, "object.pose"), (&o.goal, "object.goal")] {
            if !pose_ok(p.get_ref()) {
                return Err(src.err(Some(p.span()), name, "pose not finite"));
            }
        }
        let object = ObjectModel {
            shape,
            mass_kg: mass,
            com_m: Vec3::from(o.com_m),
            pose_world: o.pose.get_ref().pose(),
            goal_world: o.goal.get_ref().pose(),
        };
        if object.shape.signed_distance(&object.com_m) > 0.0 {
            return Err(src.err(None, "object.com_m", "centre of mass outside the object"));
        }

        // Friction.
        let mu = *raw.friction.finger_object.get_ref();
        let mu_ok = |m: f64| m.is_finite() && m >= 0.0;
        if !mu_ok(mu) || !mu_ok(raw.friction.object_table) || !mu_ok(raw.friction.object_obstacle) {
            return Err(src.err(
                Some(raw.friction.finger_object.span()),
                "friction",
                "friction coefficients must be finite and >= 0",
            ));
        }
        let friction = FrictionPairs {
            finger_object: mu,
            object_table: raw.friction.object_table,
            object_obstacle: raw.friction.object_obstacle,
        };

        // World.
        let w = &raw.world;
        if !finite3(&w.gravity_m_s2) {
            return Err(src.err(None, "world.gravity_m_s2", "not finite"));
        }
        let table = match &w.table {
            None => None,
            Some(t) => {
                let he = t.half_extents_m.get_ref();
                if !he.iter().all(|x| x.is_finite() && *x > 0.0)
                    || !t.thickness_m.is_finite()
                    || t.thickness_m <= 0.0
                    || !pose_ok(&t.pose)
                {
                    return Err(src.err(
                        Some(t.half_extents_m.span()),
                        "world.table",
                        "half_extents_m and thickness_m must be > 0, pose finite",
                    ));
                }
                Some(Table {
                    pose_world: t.pose.pose(),
                    half_extents_m: *he,
                    thickness_m: t.thickness_m,
                })
            }
        };
        let mut obstacles = Vec::new();
        for (i, ob) in w.obstacles.iter().enumerate() {
            let field = format!("world.obstacles[{i}].shape");
            let shape = shape_from_spec(ob.shape.get_ref(), false)
                .map_err(|m| src.err(Some(ob.shape.span()), &field, m))?;
            if !pose_ok(&ob.pose) {
                return Err(src.err(
                    Some(ob.shape.span()),
                    &format!("world.obstacles[{i}].pose"),
                    "pose not finite",
                ));
            }
            obstacles.push(Obstacle {
                name: if ob.name.is_empty() {
                    format!("obstacle {i}")
                } else {
                    ob.name.clone()
                },
                shape,
                pose_world: ob.pose.pose(),
            });
        }
        if !pose_ok(&raw.arm.base) {
            return Err(src.err(None, "arm.base", "pose not finite"));
        }
        let arm_base_world = raw.arm.base.pose();

        // Hand.
        let h = &raw.hand;
        let mut params = HandParams::default();
        if let Some(r) = h.palm_radius_m {
            params.palm_radius_m = r;
        }
        if let Some(s) = &h.slide_m {
            params.slide_m = *s.get_ref();
        }
        if let Some(l) = h.link_m {
            params.finger.link_m = l;
        }
        if let Some(r) = h.tip_radius_m {
            params.finger.tip_radius_m = r;
        }
        let hand = Hand::new(params).map_err(|e| {
            let span = match (&e, &h.slide_m) {
                (robot_model::hand::HandError::SlideOutOfRange { .. }, Some(s)) => Some(s.span()),
                _ => Some(h.palm.span()),
            };
            src.err(
                span,
                "hand",
                format!(
                    "{e} (slide range {} .. {} m)",
                    params.finger.slide_min_m, params.finger.slide_max_m
                ),
            )
        })?;
        let tip_r = params.finger.tip_radius_m;
        if !(h.link_radius_m.is_finite() && h.link_radius_m > 0.0 && h.link_radius_m < tip_r) {
            return Err(src.err(
                None,
                "hand.link_radius_m",
                format!("must be in (0, tip radius {tip_r})"),
            ));
        }
        if !(h.palm_thickness_m.is_finite() && h.palm_thickness_m > 0.0) {
            return Err(src.err(None, "hand.palm_thickness_m", "must be > 0"));
        }
        if !pose_ok(h.palm.get_ref()) {
            return Err(src.err(Some(h.palm.span()), "hand.palm", "pose not finite"));
        }
        let palm_world = h.palm.get_ref().pose();

        // Arm reachability of the palm pose.
        let arm = Puma560::standard();
        let tool_base = arm_base_world.inverse().compose(&palm_world);
        let arm_q_rad = match arm.ik(&tool_base, 0.0) {
            Ok(sols) => sols
                .iter()
                .map(|s| s.q_rad)
                .min_by(|a, b| {
                    let n = |q: &[f64; 6]| q.iter().map(|x| x * x).sum::<f64>();
                    n(a).total_cmp(&n(b))
                })
                .ok_or_else(|| src.err(Some(h.palm.span()), "hand.palm", "no arm IK solution"))?,
            Err(e) => {
                return Err(src.err(
                    Some(h.palm.span()),
                    "hand.palm",
                    format!("palm pose not reachable by the PUMA 560: {e}"),
                ));
            }
        };

        // Grasp.
        let cs = raw.grasp.contacts.get_ref();
        if cs.is_empty() {
            return Err(src.err(
                Some(raw.grasp.contacts.span()),
                "grasp.contacts",
                "no contacts",
            ));
        }
        let mut contacts = Vec::new();
        let mut finger_q_rad = Vec::new();
        let mut used = [false; robot_model::hand::FINGERS];
        let mut unreachable = 0;
        let mut first_unreach: Option<SceneError> = None;
        for (i, c) in cs.iter().enumerate() {
            let c_ref = c.get_ref();
            let f = *c_ref.finger.get_ref();
            let field = |k: &str| format!("grasp.contacts[{i}].{k}");
            if f >= robot_model::hand::FINGERS {
                return Err(src.err(
                    Some(c_ref.finger.span()),
                    &field("finger"),
                    "finger must be 0, 1 or 2",
                ));
            }
            if used[f] {
                return Err(src.err(
                    Some(c_ref.finger.span()),
                    &field("finger"),
                    format!("finger {f} used twice"),
                ));
            }
            used[f] = true;
            let p = *c_ref.point_m.get_ref();
            if !finite3(&p) {
                return Err(src.err(Some(c_ref.point_m.span()), &field("point_m"), "not finite"));
            }
            let p = Vec3::from(p);
            let d = object.shape.signed_distance(&p);
            if d.abs() > ON_SURFACE_TOL_M {
                let (q, _) = object.shape.project(&p);
                return Err(src.err(
                    Some(c_ref.point_m.span()),
                    &field("point_m"),
                    format!(
                        "contact point not on the object surface (distance {:.4} m; nearest surface point [{:.5}, {:.5}, {:.5}])",
                        d, q.x, q.y, q.z
                    ),
                ));
            }
            let mu_c = c_ref.mu.unwrap_or(mu);
            if !mu_ok(mu_c) {
                return Err(src.err(Some(c.span()), &field("mu"), "must be finite and >= 0"));
            }
            let (q, n) = object.shape.project(&p);
            let tip_world = object.pose_world.transform_point(&(q + n * tip_r));
            let tip_palm = palm_world.inverse().transform_point(&tip_world);
            match hand.ik_palm(f, &tip_palm) {
                Ok(sols) => {
                    finger_q_rad.push(
                        nearest_finger_solution(sols.as_slice(), &[0.0; 3]).unwrap_or([0.0; 3]),
                    );
                }
                Err(e) => {
                    unreachable += 1;
                    if first_unreach.is_none() {
                        first_unreach = Some(src.err(
                            Some(c_ref.point_m.span()),
                            &field("point_m"),
                            format!(
                                "contact not reachable by finger {f}: {e} (fingertip centre in the palm frame [{:.4}, {:.4}, {:.4}] m)",
                                tip_palm.x, tip_palm.y, tip_palm.z
                            ),
                        ));
                    }
                    finger_q_rad.push([0.0; 3]);
                }
            }
            contacts.push(GraspContact {
                finger: f,
                point_m: q,
                mu: mu_c,
            });
        }
        if unreachable == contacts.len() {
            let e = first_unreach.expect("set");
            return Err(src.err(
                Some(o.pose.span()),
                "object.pose",
                format!(
                    "object not in the hand workspace: no contact is reachable ({})",
                    e.message
                ),
            ));
        }
        if let Some(e) = first_unreach {
            return Err(e);
        }
        Ok(Scene {
            name: raw.name,
            description: raw.description,
            object,
            friction,
            gravity_world_m_s2: Vec3::from(w.gravity_m_s2),
            table,
            obstacles,
            arm,
            arm_base_world,
            hand,
            link_radius_m: h.link_radius_m,
            palm_thickness_m: h.palm_thickness_m,
            palm_world,
            contacts,
            arm_q_rad,
            finger_q_rad,
        })
    }

    /// Fingertip radius, m.
    pub fn tip_radius_m(&self) -> f64 {
        self.hand.params().finger.tip_radius_m
    }
}

/// A hint for keys with a unit suffix the format does not use.
fn unit_hint(msg: &str) -> Option<&'static str> {
    let key = msg.strip_prefix("unknown field `")?.split('`').next()?;
    for (suffix, hint) in [
        ("_mm", "lengths are in metres: use the `_m` key"),
        ("_cm", "lengths are in metres: use the `_m` key"),
        ("_rad", "angles are in degrees: use the `_deg` key"),
        ("_g", "masses are in kilograms: use the `_kg` key"),
    ] {
        if key.ends_with(suffix) {
            return Some(hint);
        }
    }
    if !key.contains('_') {
        return Some("every quantity carries its unit in the key name, e.g. `radius_m`");
    }
    None
}
