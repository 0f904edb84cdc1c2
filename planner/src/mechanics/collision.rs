//! Collision checks of the hand, the object, the table and the obstacles (parry3d, f32)
//! and the workspace condition (finger IK, PUMA IK).
//!
//! Bodies: finger links 1..3 as capsules of radius `link_radius_m` between the chain
//! points of robot-model's `points_palm_m` (segment 0, the slide, lies in the palm and is
//! covered by the palm), fingertips as balls, the palm as a cylinder of radius
//! `palm_radius + link_radius` and thickness `palm_thickness_m` behind the palm face
//! (z_P in [-thickness, 0]), the object (ellipsoids as a circumscribed convex hull of 16x8
//! samples, cylinders, rounded boxes, hulls), obstacles and the table slab, and, when
//! the arm's joints are given, the PUMA 560's column, upper arm and forearm as capsules
//! (robot-model's `link_capsules`; the wrist lies within the palm's body).
//!
//! Pairs checked: object vs table/obstacles/palm/links/other fingers' tips, every
//! finger body vs table/obstacles/palm (except its own links) and vs the bodies of the
//! other fingers, each fingertip vs the object (exactly, with the signed distance of the
//! object shape, not the parry approximation), every arm link vs table, obstacles,
//! object and finger bodies, and the column vs the forearm (neighbouring links meet at
//! their joints, the forearm carries the palm). A pair collides when the penetration
//! depth exceeds `tolerance_m` (default 0.5 mm): fingertips are meant to touch the
//! object and the object may rest on the table. A bounding-sphere test skips far pairs.

use parry3d::math::{Pose as PPose, Vector as PVec};
use parry3d::shape::SharedShape;
use robot_model::Pose;

use crate::geometry::{Shape, Vec3};
use crate::scene::{self, Scene};

/// A body of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Body {
    /// The manipulated object.
    Object,
    /// The table.
    Table,
    /// Obstacle by index in [`Scene::obstacles`].
    Obstacle(usize),
    /// The palm.
    Palm,
    /// Link `link` (1..=3) of finger `finger`.
    Link {
        /// Finger 0..3.
        finger: usize,
        /// Link 1..=3.
        link: usize,
    },
    /// Fingertip ball of finger `finger`.
    Tip {
        /// Finger 0..3.
        finger: usize,
    },
    /// PUMA 560 link `link` (1 column, 2 upper arm, 3 forearm:
    /// [`robot_model::puma560::Puma560::link_capsules`]).
    ArmLink {
        /// Link 1..=3.
        link: usize,
    },
}

/// A colliding pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// First body.
    pub a: Body,
    /// Second body.
    pub b: Body,
    /// Penetration depth, m (> tolerance; negative: closer to an obstacle than the
    /// model's `obstacle_clearance_m`).
    pub depth_m: f64,
}

impl std::fmt::Display for Collision {
    /// `A collides with B (d mm deep)`, or `A comes within d mm of B` inside the
    /// clearance, for refusals.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.depth_m < 0.0 {
            return write!(
                f,
                "{:?} comes within {:.1} mm of {:?}, inside the required clearance",
                self.a,
                -self.depth_m * 1e3,
                self.b
            );
        }
        write!(
            f,
            "{:?} collides with {:?} ({:.1} mm deep)",
            self.a,
            self.b,
            self.depth_m * 1e3
        )
    }
}

struct Placed {
    body: Body,
    shape: SharedShape,
    pose: PPose,
    /// Bounding sphere centre (world) and radius.
    centre: Vec3,
    radius: f64,
}

/// Static part of the collision model built from a scene.
pub struct CollisionModel {
    object: (SharedShape, f64),
    statics: Vec<Placed>,
    palm: (SharedShape, f64),
    link_radius_m: f64,
    tip_radius_m: f64,
    palm_thickness_m: f64,
    /// Allowed penetration, m.
    pub tolerance_m: f64,
    /// Clearance every body must keep from the obstacles, m (0: touching is allowed up
    /// to `tolerance_m`); a pair closer than this is reported with a negative depth.
    /// Default: half the scene's check spacing, the margin the dense check of a plan
    /// needs ([`crate::sweep`]), so the local planner's samples keep it too.
    pub obstacle_clearance_m: f64,
}

fn pv(v: &Vec3) -> PVec {
    PVec::new(v.x as f32, v.y as f32, v.z as f32)
}

fn ppose(p: &Pose) -> PPose {
    let r = &p.rot;
    let m = parry3d::math::Mat3::from_cols(
        pv(&r.column(0).into_owned()),
        pv(&r.column(1).into_owned()),
        pv(&r.column(2).into_owned()),
    );
    PPose::from_parts(pv(&p.pos_m), parry3d::math::Rotation::from_mat3(&m))
}

/// parry shape of a scene shape (in the shape's frame) and its bounding radius.
pub fn parry_shape(shape: &Shape) -> (SharedShape, f64) {
    match shape {
        Shape::Sphere { radius_m } => (SharedShape::ball(*radius_m as f32), *radius_m),
        Shape::Ellipsoid { semi_axes_m: a } => ellipsoid_hull(a),
        Shape::Cylinder {
            radius_m,
            half_height_m,
        } => cylinder_hull(*radius_m, *half_height_m),
        Shape::RoundedBox {
            half_extents_m: h,
            edge_radius_m: r,
        } => {
            let b = Vec3::from(*h).norm();
            let shape = if *r > 0.0 {
                SharedShape::round_cuboid(
                    (h[0] - r) as f32,
                    (h[1] - r) as f32,
                    (h[2] - r) as f32,
                    *r as f32,
                )
            } else {
                SharedShape::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
            };
            (shape, b)
        }
        Shape::Polyhedron(p) => {
            let pts: Vec<PVec> = p.vertices.iter().map(pv).collect();
            let r = p.vertices.iter().fold(0.0f64, |s, v| s.max(v.norm()));
            hull_or_ball(&pts, r)
        }
        Shape::Plane => (SharedShape::cuboid(1e3, 1e3, 1e-3), 2e3),
    }
}

/// The convex hull of `pts` (a ball of radius `r` if they span no volume) and `r`.
fn hull_or_ball(pts: &[PVec], r: f64) -> (SharedShape, f64) {
    (
        SharedShape::convex_hull(pts).unwrap_or_else(|| SharedShape::ball(r as f32)),
        r,
    )
}

/// A convex hull circumscribing the ellipsoid of semi-axes `a`: 16 x 8 samples scaled
/// by `1/(cos(pi/nv) cos(pi/(2 nu)))`.
fn ellipsoid_hull(a: &[f64; 3]) -> (SharedShape, f64) {
    let (nu, nv) = (8usize, 16usize);
    let s = 1.0
        / ((std::f64::consts::PI / nv as f64).cos()
            * (std::f64::consts::PI / (2 * nu) as f64).cos());
    let mut pts = Vec::new();
    for i in 0..=nu {
        let u = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = std::f64::consts::TAU * j as f64 / nv as f64;
            pts.push(pv(&Vec3::new(
                a[0] * u.cos() * v.cos(),
                a[1] * u.cos() * v.sin(),
                a[2] * u.sin(),
            )
            .scale(s)));
        }
    }
    let r = a.iter().cloned().fold(0.0, f64::max) * s;
    hull_or_ball(&pts, r)
}

/// A convex hull circumscribing the cylinder along z: its two rims of 32 points (parry's
/// own cylinder has its axis along y).
fn cylinder_hull(radius_m: f64, half_height_m: f64) -> (SharedShape, f64) {
    let mut pts = Vec::new();
    let n = 32;
    let s = 1.0 / (std::f64::consts::PI / n as f64).cos();
    for j in 0..n {
        let v = std::f64::consts::TAU * j as f64 / n as f64;
        for z in [-half_height_m, half_height_m] {
            pts.push(pv(&Vec3::new(
                radius_m * s * v.cos(),
                radius_m * s * v.sin(),
                z,
            )));
        }
    }
    let r = (radius_m * radius_m * s * s + half_height_m * half_height_m).sqrt();
    hull_or_ball(&pts, r)
}

/// Hand configuration for a collision check: palm pose in world and the joint angles of
/// each finger (`None`: finger not used, left out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandConfig {
    /// Palm frame in world.
    pub palm_world: Pose,
    /// Joint angles per finger, rad.
    pub finger_q_rad: [Option<[f64; 3]>; robot_model::hand::FINGERS],
    /// Arm joint angles, rad (`None`: the arm's links are left out).
    pub arm_q_rad: Option<[f64; 6]>,
}

impl CollisionModel {
    /// Builds the static bodies (table, obstacles) and the shapes of object and palm;
    /// the obstacle clearance is half the scene's check spacing.
    pub fn new(scene: &Scene) -> Self {
        let mut statics = Vec::new();
        if let Some(t) = &scene.table {
            let half = Vec3::new(
                t.half_extents_m[0],
                t.half_extents_m[1],
                t.thickness_m / 2.0,
            );
            let pose = t.pose_world.compose(&Pose::translation(Vec3::new(
                0.0,
                0.0,
                -t.thickness_m / 2.0,
            )));
            statics.push(Placed {
                body: Body::Table,
                shape: SharedShape::cuboid(half.x as f32, half.y as f32, half.z as f32),
                pose: ppose(&pose),
                centre: pose.pos_m,
                radius: half.norm(),
            });
        }
        for (i, o) in scene.obstacles.iter().enumerate() {
            let (shape, r) = parry_shape(&o.shape);
            statics.push(Placed {
                body: Body::Obstacle(i),
                shape,
                pose: ppose(&o.pose_world),
                centre: o.pose_world.pos_m,
                radius: r,
            });
        }
        let pr = scene.hand.params().palm_radius_m + scene.link_radius_m;
        let palm = (
            SharedShape::convex_hull(
                &(0..24)
                    .flat_map(|j| {
                        let v = std::f64::consts::TAU * j as f64 / 24.0;
                        [0.0, -scene.palm_thickness_m]
                            .map(|z| pv(&Vec3::new(pr * v.cos(), pr * v.sin(), z)))
                    })
                    .collect::<Vec<_>>(),
            )
            .unwrap_or_else(|| SharedShape::ball(pr as f32)),
            (pr * pr + scene.palm_thickness_m * scene.palm_thickness_m).sqrt(),
        );
        Self {
            object: parry_shape(&scene.object.shape),
            statics,
            palm,
            link_radius_m: scene.link_radius_m,
            tip_radius_m: scene.tip_radius_m(),
            palm_thickness_m: scene.palm_thickness_m,
            tolerance_m: 5e-4,
            obstacle_clearance_m: scene.check_spacing.distance_m / 2.0,
        }
    }

    /// All colliding pairs for the object at `object_world` and the hand at `hand`.
    pub fn check(&self, scene: &Scene, object_world: &Pose, hand: &HandConfig) -> Vec<Collision> {
        let moving = self.moving_bodies(scene, object_world, hand);
        let mut out = Vec::new();
        let finger_of = |b: &Body| match b {
            Body::Link { finger, .. } | Body::Tip { finger } => Some(*finger),
            _ => None,
        };
        for i in 0..moving.len() {
            let a = &moving[i];
            for s in &self.statics {
                self.test(a, s, &mut out);
            }
            for b in &moving[i + 1..] {
                let skip = match (a.body, b.body) {
                    // Links are mounted on the palm, the palm on the forearm's wrist.
                    (Body::Palm, Body::Link { .. }) => true,
                    (Body::Palm, Body::ArmLink { .. }) | (Body::ArmLink { .. }, Body::Palm) => true,
                    // Neighbouring arm links meet at their joint.
                    (Body::ArmLink { link: i }, Body::ArmLink { link: j }) => i.abs_diff(j) == 1,
                    _ => {
                        let (fa, fb) = (finger_of(&a.body), finger_of(&b.body));
                        fa.is_some() && fa == fb
                    }
                };
                if let (Body::Object, Body::Tip { .. }) = (a.body, b.body) {
                    // Exact: the fingertip is meant to touch the object.
                    let c = object_world.inverse().transform_point(&b.centre);
                    let depth = self.tip_radius_m - scene.object.shape.signed_distance(&c);
                    if depth > self.tolerance_m {
                        out.push(Collision {
                            a: a.body,
                            b: b.body,
                            depth_m: depth,
                        });
                    }
                } else if !skip {
                    self.test(a, b, &mut out);
                }
            }
        }
        out
    }

    /// The bodies that move with the object and the hand, placed in world: the object,
    /// the palm, and per used finger its links 1..=3 and its tip.
    fn moving_bodies(&self, scene: &Scene, object_world: &Pose, hand: &HandConfig) -> Vec<Placed> {
        let mut moving: Vec<Placed> = Vec::with_capacity(14);
        moving.push(Placed {
            body: Body::Object,
            shape: self.object.0.clone(),
            pose: ppose(object_world),
            centre: object_world.pos_m,
            radius: self.object.1,
        });
        let palm_c =
            hand.palm_world
                .transform_point(&Vec3::new(0.0, 0.0, -self.palm_thickness_m / 2.0));
        moving.push(Placed {
            body: Body::Palm,
            shape: self.palm.0.clone(),
            pose: ppose(&hand.palm_world),
            centre: palm_c,
            radius: self.palm.1,
        });
        for (f, q) in hand.finger_q_rad.iter().enumerate() {
            let Some(q) = q else { continue };
            let Some(pts) = scene.hand.points_palm_m(f, q) else {
                continue;
            };
            let w: Vec<Vec3> = pts
                .iter()
                .map(|p| hand.palm_world.transform_point(p))
                .collect();
            for link in 1..=3 {
                let (a, b) = (w[link], w[link + 1]);
                moving.push(Placed {
                    body: Body::Link { finger: f, link },
                    shape: SharedShape::capsule(pv(&a), pv(&b), self.link_radius_m as f32),
                    pose: PPose::IDENTITY,
                    centre: (a + b) / 2.0,
                    radius: (b - a).norm() / 2.0 + self.link_radius_m,
                });
            }
            moving.push(Placed {
                body: Body::Tip { finger: f },
                shape: SharedShape::ball(self.tip_radius_m as f32),
                pose: ppose(&Pose::translation(w[4])),
                centre: w[4],
                radius: self.tip_radius_m,
            });
        }
        if let Some(q) = &hand.arm_q_rad {
            for (i, c) in scene.arm.link_capsules(q).iter().enumerate() {
                let (a, b) = (
                    scene.arm_base_world.transform_point(&c.a_m),
                    scene.arm_base_world.transform_point(&c.b_m),
                );
                moving.push(Placed {
                    body: Body::ArmLink { link: i + 1 },
                    shape: SharedShape::capsule(pv(&a), pv(&b), c.radius_m as f32),
                    pose: PPose::IDENTITY,
                    centre: (a + b) / 2.0,
                    radius: (b - a).norm() / 2.0 + c.radius_m,
                });
            }
        }
        moving
    }

    fn test(&self, a: &Placed, b: &Placed, out: &mut Vec<Collision>) {
        let clearance = match b.body {
            Body::Obstacle(_) => self.obstacle_clearance_m,
            _ => 0.0,
        };
        if (a.centre - b.centre).norm() > a.radius + b.radius + clearance + 1e-3 {
            return;
        }
        let threshold = if clearance > 0.0 {
            -clearance
        } else {
            self.tolerance_m
        };
        if let Ok(Some(c)) = parry3d::query::contact(
            &a.pose,
            a.shape.as_ref(),
            &b.pose,
            b.shape.as_ref(),
            clearance as f32,
        ) {
            let depth = -(c.dist as f64);
            if depth > threshold {
                out.push(Collision {
                    a: a.body,
                    b: b.body,
                    depth_m: depth,
                });
            }
        }
    }
}

/// Why a hand/arm configuration is outside the workspace.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkspaceError {
    /// A fingertip position has no finger IK solution.
    #[error("finger {finger}: {reason}")]
    Finger {
        /// Finger 0..3.
        finger: usize,
        /// robot-model's reason.
        reason: robot_model::hand::FingerIkError,
    },
    /// The palm pose has no PUMA IK solution.
    #[error("arm: {0}")]
    Arm(robot_model::puma560::IkError),
    /// The palm and the fingers cannot give the fingertips the poses the contacts ask
    /// for (the hand-arm realisation did not converge).
    #[error("hand-arm realisation: residual {residual_m:.2e} m after {iterations} iterations")]
    Realisation {
        /// Largest residual row, m.
        residual_m: f64,
        /// Iterations taken.
        iterations: usize,
    },
    /// The realisation needs finger `finger` outside its joint limits.
    #[error("finger {finger}: joint limits")]
    FingerLimits {
        /// Finger 0..3.
        finger: usize,
    },
    /// The palm pose has PUMA IK solutions, but none on the branch the arm starts on
    /// (shoulder, elbow and wrist configuration).
    #[error("arm: not reachable on its start branch ({0:?})")]
    OffBranch(robot_model::puma560::Branch),
    /// The arm would come within [`SINGULARITY_MARGIN_RAD`] of a singular
    /// configuration.
    #[error(
        "arm: {:.1} deg from a singular configuration (wrist or elbow; at least {:.0} deg kept)",
        margin_rad.to_degrees(),
        SINGULARITY_MARGIN_RAD.to_degrees()
    )]
    NearSingular {
        /// Distance from the singularity, rad.
        margin_rad: f64,
    },
    /// The arm's nearest IK solution leaves the previous sample's branch: joint `joint`
    /// would move by more than [`ARM_BRANCH_JUMP_RAD`] between two samples (a change of
    /// IK branch, or a turn by 2 pi where the joint reaches its limit).
    #[error(
        "arm: joint {} would jump from {from_rad:.3} to {to_rad:.3} rad between two samples (branch change or joint limit)",
        joint + 1
    )]
    ArmBranchJump {
        /// Joint 0..6.
        joint: usize,
        /// Angle at the previous sample, rad.
        from_rad: f64,
        /// Nearest angle within the limits at this sample, rad.
        to_rad: f64,
    },
}

/// Smallest distance from an arm singularity ([`robot_model::Puma560::singularity_margin_rad`])
/// the global planner's free space keeps, rad (5 deg): near a singularity small palm
/// motions need large joint motions, and the IK branches meet there.
pub const SINGULARITY_MARGIN_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// Largest change of an arm joint between two samples of an interval that is still a
/// motion on one IK branch, rad. The plans' samples are a few hundredths of a second
/// apart and their arm joints move by at most a few hundredths of a radian between
/// them; a change ten times larger than that is a different branch or a 2 pi alias of a
/// joint at its limit, which the arm cannot follow between two samples.
pub const ARM_BRANCH_JUMP_RAD: f64 = 0.5;

/// The first arm joint that moves by more than [`ARM_BRANCH_JUMP_RAD`] from `q_prev` to
/// `q`, as a workspace error.
pub fn arm_branch_jump(q_prev: &[f64; 6], q: &[f64; 6]) -> Option<WorkspaceError> {
    (0..6)
        .find(|&i| (q[i] - q_prev[i]).abs() > ARM_BRANCH_JUMP_RAD)
        .map(|joint| WorkspaceError::ArmBranchJump {
            joint,
            from_rad: q_prev[joint],
            to_rad: q[joint],
        })
}

/// Workspace condition: joint angles of finger `finger` placing its tip centre at
/// `tip_world` with the palm at `palm_world` (solution nearest to `q_prev`).
pub fn finger_ik(
    scene: &Scene,
    palm_world: &Pose,
    finger: usize,
    tip_world: &Vec3,
    q_prev: &[f64; 3],
) -> Result<[f64; 3], WorkspaceError> {
    let tip_palm = palm_world.inverse().transform_point(tip_world);
    let sols = scene
        .hand
        .ik_palm(finger, &tip_palm)
        .map_err(|reason| WorkspaceError::Finger { finger, reason })?;
    Ok(scene::nearest_finger_solution(sols.as_slice(), q_prev).unwrap_or(*q_prev))
}

/// Workspace condition for the arm: PUMA joint angles for the palm (tool) pose in world,
/// nearest to `q_prev` (max-norm), q4 hint `q_prev[3]`.
pub fn arm_ik(
    scene: &Scene,
    palm_world: &Pose,
    q_prev: &[f64; 6],
) -> Result<[f64; 6], WorkspaceError> {
    let tool = scene.arm_base_world.inverse().compose(palm_world);
    let sols = scene
        .arm
        .ik(&tool, q_prev[3])
        .map_err(WorkspaceError::Arm)?;
    Ok(nearest_arm_solution(sols.iter(), q_prev).map_or(*q_prev, |s| s.q_rad))
}

/// Of the PUMA IK solutions `sols`, the one nearest `q_ref` (max-norm over the joints).
pub fn nearest_arm_solution<'s>(
    sols: impl IntoIterator<Item = &'s robot_model::puma560::IkSolution>,
    q_ref: &[f64; 6],
) -> Option<&'s robot_model::puma560::IkSolution> {
    let d = |q: &[f64; 6]| (0..6).map(|i| (q[i] - q_ref[i]).abs()).fold(0.0, f64::max);
    sols.into_iter()
        .min_by(|a, b| d(&a.q_rad).total_cmp(&d(&b.q_rad)))
}
