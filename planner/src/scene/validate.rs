//! The checks of a scene file, in the order they run (the first failing one is the
//! error): object, friction, world (gravity, table, obstacles), arm base, hand, the
//! arm's reach of the palm pose, the grasp contacts. Each names its field and span.
//! Every number is finite and within the scene's bounds ([`SCENE_EXTENT_M`] and the
//! constants next to it) before anything computes with it.

use robot_model::hand::{FINGERS, FingerIkSolution, HandError};
use robot_model::{Hand, HandParams, Puma560};

use super::model::{CheckSpacing, FrictionPairs, GraspContact, ObjectModel, Obstacle, Table};
use super::source::{SceneError, Src};
use super::spec::{
    ArmToml, ContactToml, FrictionToml, GraspToml, HandToml, ObjectToml, PoseSpec, ShapeSpec,
    VerticesSpec, WorldToml,
};
use crate::geometry::{Polyhedron, Pose, Shape, Vec3};
use crate::mechanics::arm_branch;

/// Tolerance for "contact point on the surface", m.
pub const ON_SURFACE_TOL_M: f64 = 1e-4;

/// The scene's extent: every coordinate and size is within this, m. The PUMA 560
/// reaches under 1 m from its base; 10 m leaves room for any cell while keeping the
/// arithmetic (path lengths, sampling counts) finite and meaningful.
pub const SCENE_EXTENT_M: f64 = 10.0;
/// Largest angle of an `rpy_deg` entry, deg (two turns; beyond that a typo).
pub const ANGLE_MAX_DEG: f64 = 720.0;
/// Heaviest object, kg (the PUMA 560's payload is 2.5 kg; the hand holds less).
pub const MASS_MAX_KG: f64 = 2.5;
/// Largest friction coefficient, far above any real pair (rubber on rough surfaces
/// reaches about 1 to 2).
pub const FRICTION_MAX: f64 = 10.0;
/// Largest gravity vector, m/s^2 (ten times the Earth's).
pub const GRAVITY_MAX_M_S2: f64 = 100.0;

/// What the bounds say, for messages.
fn bounds_text() -> String {
    format!("|coordinate| <= {SCENE_EXTENT_M} m, |angle| <= {ANGLE_MAX_DEG} deg")
}

/// The message of a value that is not finite or out of the scene's bounds.
fn out_of_bounds() -> String {
    format!("not finite or out of bounds ({})", bounds_text())
}

fn within(x: f64, bound: f64) -> bool {
    x.is_finite() && x.abs() <= bound
}

/// A size: positive and within [`SCENE_EXTENT_M`].
fn size_ok(x: f64) -> bool {
    within(x, SCENE_EXTENT_M) && x > 0.0
}

/// Every coordinate finite and within [`SCENE_EXTENT_M`].
fn bounded3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| within(*x, SCENE_EXTENT_M))
}

fn pose_ok(p: &PoseSpec) -> bool {
    bounded3(&p.position_m) && p.rpy_deg.iter().all(|a| within(*a, ANGLE_MAX_DEG))
}

/// The message of a pose that is not finite or out of the scene's bounds.
fn pose_err() -> String {
    format!("pose {}", out_of_bounds())
}

fn mu_ok(m: f64) -> bool {
    m.is_finite() && (0.0..=FRICTION_MAX).contains(&m)
}

/// The shape of a spec: sizes positive and within [`SCENE_EXTENT_M`]; a box's edge radius in `(0, min half
/// extent]` for the object (its contact charts need round edges), `[0, ..]` for
/// obstacles. The message is the error's text.
pub fn shape_from_spec(spec: &ShapeSpec, object: bool) -> Result<Shape, String> {
    let max = SCENE_EXTENT_M;
    Ok(match spec {
        ShapeSpec::Sphere { radius_m } => {
            if !size_ok(*radius_m) {
                return Err(format!("radius_m must be > 0 and <= {max} m"));
            }
            Shape::Sphere {
                radius_m: *radius_m,
            }
        }
        ShapeSpec::Ellipsoid { semi_axes_m } => {
            if !semi_axes_m.iter().all(|x| size_ok(*x)) {
                return Err(format!("semi_axes_m must all be > 0 and <= {max} m"));
            }
            Shape::Ellipsoid {
                semi_axes_m: *semi_axes_m,
            }
        }
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        } => {
            if !size_ok(*radius_m) || !size_ok(*half_height_m) {
                return Err(format!(
                    "radius_m and half_height_m must be > 0 and <= {max} m"
                ));
            }
            Shape::Cylinder {
                radius_m: *radius_m,
                half_height_m: *half_height_m,
            }
        }
        ShapeSpec::RoundedBox {
            half_extents_m,
            edge_radius_m,
        } => {
            if !half_extents_m.iter().all(|x| size_ok(*x)) {
                return Err(format!("half_extents_m must all be > 0 and <= {max} m"));
            }
            let min = half_extents_m.iter().cloned().fold(f64::INFINITY, f64::min);
            let r_ok = if object {
                size_ok(*edge_radius_m)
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
        ShapeSpec::Polyhedron(VerticesSpec { vertices_m }) => {
            if !vertices_m.iter().all(bounded3) {
                return Err(format!(
                    "vertices_m must be finite, |coordinate| <= {max} m"
                ));
            }
            let p = Polyhedron::from_vertices(vertices_m.iter().map(|v| Vec3::from(*v)).collect())
                .ok_or("vertices_m must hold 4..200 points spanning a volume")?;
            Shape::Polyhedron(p)
        }
        ShapeSpec::Plane => Shape::Plane,
    })
}

/// The object: shape, mass, centre of mass inside the shape, start and goal poses.
pub(super) fn object(src: &Src, o: &ObjectToml) -> Result<ObjectModel, SceneError> {
    let shape = shape_from_spec(o.shape.get_ref(), true)
        .map_err(|m| src.err(Some(o.shape.span()), "object.shape", m))?;
    let mass = *o.mass_kg.get_ref();
    if !(mass.is_finite() && mass > 0.0 && mass <= MASS_MAX_KG) {
        return Err(src.err(
            Some(o.mass_kg.span()),
            "object.mass_kg",
            format!("mass must be > 0 and <= {MASS_MAX_KG} kg (the arm's payload)"),
        ));
    }
    if !bounded3(&o.com_m) {
        return Err(src.err(None, "object.com_m", out_of_bounds()));
    }
    for (p, name) in [(&o.pose, "object.pose"), (&o.goal, "object.goal")] {
        if !pose_ok(p.get_ref()) {
            return Err(src.err(Some(p.span()), name, pose_err()));
        }
    }
    let object = ObjectModel {
        shape,
        mass_kg: mass,
        com_m: Vec3::from(o.com_m),
        pose_world: Pose::from(o.pose.get_ref()),
        goal_world: Pose::from(o.goal.get_ref()),
    };
    if object.shape.signed_distance(&object.com_m) > 0.0 {
        return Err(src.err(None, "object.com_m", "centre of mass outside the object"));
    }
    Ok(object)
}

/// The friction coefficients, all finite and `>= 0`.
pub(super) fn friction(src: &Src, f: &FrictionToml) -> Result<FrictionPairs, SceneError> {
    let mu = *f.finger_object.get_ref();
    if !mu_ok(mu) || !mu_ok(f.object_table) || !mu_ok(f.object_obstacle) {
        return Err(src.err(
            Some(f.finger_object.span()),
            "friction",
            format!("friction coefficients must be in [0, {FRICTION_MAX}]"),
        ));
    }
    Ok(FrictionPairs {
        finger_object: mu,
        object_table: f.object_table,
        object_obstacle: f.object_obstacle,
    })
}

/// Gravity, the table and the obstacles.
pub(super) fn world(
    src: &Src,
    w: &WorldToml,
) -> Result<(Vec3, Option<Table>, Vec<Obstacle>), SceneError> {
    if !w.gravity_m_s2.iter().all(|g| within(*g, GRAVITY_MAX_M_S2)) {
        return Err(src.err(
            None,
            "world.gravity_m_s2",
            format!("not finite or beyond {GRAVITY_MAX_M_S2} m/s^2"),
        ));
    }
    let table = match &w.table {
        None => None,
        Some(t) => {
            let he = t.half_extents_m.get_ref();
            if !he.iter().all(|x| size_ok(*x)) || !size_ok(t.thickness_m) || !pose_ok(&t.pose) {
                return Err(src.err(
                    Some(t.half_extents_m.span()),
                    "world.table",
                    format!(
                        "half_extents_m and thickness_m must be > 0, pose finite ({})",
                        bounds_text()
                    ),
                ));
            }
            Some(Table {
                pose_world: Pose::from(&t.pose),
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
                pose_err(),
            ));
        }
        obstacles.push(Obstacle {
            name: if ob.name.is_empty() {
                format!("obstacle {i}")
            } else {
                ob.name.clone()
            },
            shape,
            pose_world: Pose::from(&ob.pose),
        });
    }
    Ok((Vec3::from(w.gravity_m_s2), table, obstacles))
}

/// The arm base pose in world.
pub(super) fn arm_base(src: &Src, arm: &ArmToml) -> Result<Pose, SceneError> {
    if !pose_ok(&arm.base) {
        return Err(src.err(None, "arm.base", pose_err()));
    }
    Ok(Pose::from(&arm.base))
}

/// The hand model (robot-model's defaults with the file's sizes), its collision sizes
/// checked, and the palm pose in world.
pub(super) fn hand(src: &Src, h: &HandToml) -> Result<(Hand, Pose), SceneError> {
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
            (HandError::SlideOutOfRange { .. }, Some(s)) => Some(s.span()),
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
        return Err(src.err(Some(h.palm.span()), "hand.palm", pose_err()));
    }
    Ok((hand, Pose::from(h.palm.get_ref())))
}

/// The PUMA joint angles placing the palm at `palm_world`: the arm must reach the
/// initial grasp. Of its IK solutions, the one with the most room along the palm
/// carried with the object straight from its start to its goal pose (`object`), on one
/// branch ([`arm_branch`]; the global planner picks again along its path); if none
/// keeps its branch, the one nearest zero (the planner then refuses the jump, naming
/// the joint and the time).
pub(super) fn arm_reach(
    src: &Src,
    h: &HandToml,
    arm: &Puma560,
    arm_base_world: &Pose,
    palm_world: &Pose,
    object: &ObjectModel,
) -> Result<[f64; 6], SceneError> {
    let tool_base = arm_base_world.inverse().compose(palm_world);
    let sols = arm.ik(&tool_base, 0.0).map_err(|e| {
        src.err(
            Some(h.palm.span()),
            "hand.palm",
            format!("palm pose not reachable by the PUMA 560: {e}"),
        )
    })?;
    let path = arm_branch::carried_tool_path(
        arm_base_world,
        palm_world,
        &[object.pose_world, object.goal_world],
    );
    let followed: Vec<([f64; 6], f64)> = sols
        .iter()
        .filter_map(|s| Some((s.q_rad, arm_branch::room_along(arm, &s.q_rad, &path)?)))
        .collect();
    arm_branch::most_room(&followed)
        .map(|i| followed[i].0)
        .or_else(|| {
            let all: Vec<[f64; 6]> = sols.iter().map(|s| s.q_rad).collect();
            arm_branch::nearest_zero(all.iter().enumerate()).map(|i| all[i])
        })
        .ok_or_else(|| src.err(Some(h.palm.span()), "hand.palm", "no arm IK solution"))
}

/// The grasp: contacts and the finger joint angles reaching them.
pub(super) struct Grasp {
    /// Contacts, on the object surface.
    pub contacts: Vec<GraspContact>,
    /// Finger joint angles per contact, rad (zero where unreachable).
    pub finger_q_rad: Vec<[f64; 3]>,
}

/// What the grasp contacts are checked against.
pub(super) struct GraspFrame<'a> {
    /// The object (shape, start pose).
    pub object: &'a ObjectModel,
    /// The hand.
    pub hand: &'a Hand,
    /// The palm in world.
    pub palm_world: &'a Pose,
    /// Default friction coefficient of a contact.
    pub mu: f64,
}

/// The grasp contacts: fingers 0..3 each used once, points on the object surface,
/// friction coefficients, and every fingertip reachable (if none is, the object is not
/// in the hand's workspace: reported at the object pose).
pub(super) fn grasp(
    src: &Src,
    g: &GraspToml,
    o: &ObjectToml,
    frame: &GraspFrame,
) -> Result<Grasp, SceneError> {
    let cs = g.contacts.get_ref();
    if cs.is_empty() {
        return Err(src.err(Some(g.contacts.span()), "grasp.contacts", "no contacts"));
    }
    let mut grasp = Grasp {
        contacts: Vec::new(),
        finger_q_rad: Vec::new(),
    };
    let mut used = [false; FINGERS];
    let mut unreachable = 0;
    let mut first_unreach: Option<SceneError> = None;
    for (i, c) in cs.iter().enumerate() {
        let (contact, reach) = grasp_contact(src, i, c, &mut used, frame)?;
        match reach {
            Ok(q) => grasp.finger_q_rad.push(q),
            Err(e) => {
                unreachable += 1;
                if first_unreach.is_none() {
                    first_unreach = Some(e);
                }
                grasp.finger_q_rad.push([0.0; 3]);
            }
        }
        grasp.contacts.push(contact);
    }
    if unreachable == grasp.contacts.len() {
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
    Ok(grasp)
}

/// Contact `i`: the contact (its point projected onto the surface) and its finger's joint
/// angles, or the error that the finger cannot reach it.
#[allow(clippy::type_complexity)]
fn grasp_contact(
    src: &Src,
    i: usize,
    c: &toml::Spanned<ContactToml>,
    used: &mut [bool; FINGERS],
    frame: &GraspFrame,
) -> Result<(GraspContact, Result<[f64; 3], SceneError>), SceneError> {
    let object = frame.object;
    let c_ref = c.get_ref();
    let f = *c_ref.finger.get_ref();
    let field = |k: &str| format!("grasp.contacts[{i}].{k}");
    if f >= FINGERS {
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
    if !bounded3(&p) {
        return Err(src.err(
            Some(c_ref.point_m.span()),
            &field("point_m"),
            out_of_bounds(),
        ));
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
    let mu_c = c_ref.mu.unwrap_or(frame.mu);
    if !mu_ok(mu_c) {
        return Err(src.err(
            Some(c.span()),
            &field("mu"),
            format!("must be in [0, {FRICTION_MAX}]"),
        ));
    }
    let (q, n) = object.shape.project(&p);
    let tip_r = frame.hand.params().finger.tip_radius_m;
    let tip_world = object.pose_world.transform_point(&(q + n * tip_r));
    let tip_palm = frame.palm_world.inverse().transform_point(&tip_world);
    let reach = match frame.hand.ik_palm(f, &tip_palm) {
        Ok(sols) => Ok(nearest_finger_solution(sols.as_slice(), &[0.0; 3]).unwrap_or([0.0; 3])),
        Err(e) => Err(src.err(
            Some(c_ref.point_m.span()),
            &field("point_m"),
            format!(
                "contact not reachable by finger {f}: {e} (fingertip centre in the palm frame [{:.4}, {:.4}, {:.4}] m)",
                tip_palm.x, tip_palm.y, tip_palm.z
            ),
        )),
    };
    let contact = GraspContact {
        finger: f,
        point_m: q,
        mu: mu_c,
    };
    Ok((contact, reach))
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

/// `[plan] segment_duration_s` (0.1 to 60 s), if given.
pub(super) fn segment_duration(
    src: &Src,
    p: &super::spec::PlanToml,
) -> Result<Option<f64>, SceneError> {
    p.segment_duration_s
        .as_ref()
        .map(|d| {
            let v = *d.get_ref();
            if (0.1..=60.0).contains(&v) {
                Ok(v)
            } else {
                Err(src.err(
                    Some(d.span()),
                    "plan.segment_duration_s",
                    "must be in 0.1 .. 60 s",
                ))
            }
        })
        .transpose()
}

/// `[plan] check_spacing_m` (0.1 mm to 5 cm) and `check_spacing_deg` (0.1 to 10 deg),
/// defaults 5 mm and 3 deg.
pub(super) fn check_spacing(
    src: &Src,
    p: &super::spec::PlanToml,
) -> Result<CheckSpacing, SceneError> {
    let mut out = CheckSpacing::default();
    if let Some(d) = &p.check_spacing_m {
        let v = *d.get_ref();
        if !(1e-4..=0.05).contains(&v) {
            return Err(src.err(
                Some(d.span()),
                "plan.check_spacing_m",
                "must be in 0.0001 .. 0.05 m",
            ));
        }
        out.distance_m = v;
    }
    if let Some(a) = &p.check_spacing_deg {
        let v = *a.get_ref();
        if !(0.1..=10.0).contains(&v) {
            return Err(src.err(
                Some(a.span()),
                "plan.check_spacing_deg",
                "must be in 0.1 .. 10 deg",
            ));
        }
        out.angle_rad = v.to_radians();
    }
    Ok(out)
}
