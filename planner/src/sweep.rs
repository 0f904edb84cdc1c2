//! The plan's motion between its steps, checked for collisions densely enough that
//! nothing passes between two checks unnoticed.
//!
//! The motion is what the boards play ([`crate::playback`]: the arm on its spline, the
//! fingers linearly, the palm by forward kinematics). Each segment between two steps is
//! bisected until between any two neighbouring checks no point of any body (arm links,
//! palm, finger links, fingertips, object) moves farther than the scene's
//! [`CheckSpacing`] distance `d` (default 5 mm) and no body turns by more than its angle
//! (default 3 deg). A body point's displacement is bounded by the displacement of its
//! body's reference points plus the body's radius times its rotation (capsules and
//! balls are symmetric about their axes, so only the axis direction counts for them).
//!
//! The bound: every check also requires a clearance of `d / 2` from the obstacles.
//! Between two checks each body point moves at most `d` (to first order along the
//! chord), so at any instant it is within `d / 2` of where it was at one of the two
//! checks, where it was at least `d / 2` from every obstacle: nothing touches an
//! obstacle between checks. The table may be touched (an object rests on it); between
//! two checks that found no penetration a body can reach into it by at most `d / 2`.
//!
//! Pairs checked at every sample: every body against the table and the obstacles, the
//! arm's links against the hand, the object and each other ([`CollisionModel::check`]).
//! The fingertips' contacts with the object and the fingers among themselves are the
//! local planner's checks at the plan's steps.

use protocol::plan::Plan;
use robot_model::Pose;

use crate::geometry::Vec3;
use crate::geometry::pose::rotation_angle;
use crate::mechanics::collision::{Body, Collision, CollisionModel, HandConfig, parry_shape};
use crate::playback::{Playback, Played};
use crate::scene::{CheckSpacing, Scene};

/// Most bisections of one segment (2^16 checks).
const MAX_DEPTH: u32 = 16;

/// What the dense check did.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SweepReport {
    /// Configurations checked.
    pub checks: usize,
    /// Largest displacement of a body point between two neighbouring checks, m.
    pub max_spacing_m: f64,
    /// Largest rotation of a body between two neighbouring checks, rad.
    pub max_spacing_rad: f64,
    /// Clearance required from the obstacles, m (half the spacing bound).
    pub clearance_m: f64,
}

/// A collision found between (or at) the plan's steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepCollision {
    /// The step the segment starts at.
    pub step: usize,
    /// Plan time of the colliding check, s.
    pub t_s: f64,
    /// What collides.
    pub collision: Collision,
}

impl std::fmt::Display for SweepCollision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "at t = {:.3} s (after step {}): {}",
            self.t_s, self.step, self.collision
        )
    }
}

/// Reference points of the moving bodies of one configuration.
struct Markers {
    /// Points whose displacement bounds their bodies' (capsule ends, ball centres).
    points: Vec<Vec3>,
    /// Capsule axis directions with the capsules' radii.
    axes: Vec<(Vec3, f64)>,
    /// Rigid bodies that are not symmetric: object and palm, with bounding radii.
    rigid: [(Pose, f64); 2],
}

/// One check: where on its segment, the system there and its markers.
struct Sample {
    u: f64,
    played: Played,
    markers: Markers,
}

/// The dense check of a scene's plans.
pub struct Sweep<'a> {
    scene: &'a Scene,
    model: CollisionModel,
    spacing: CheckSpacing,
    fingers: Vec<usize>,
    object_radius_m: f64,
    palm_radius_m: f64,
}

impl<'a> Sweep<'a> {
    /// The check for plans of `scene`, at the scene's spacing.
    pub fn new(scene: &'a Scene) -> Self {
        let spacing = scene.check_spacing;
        Sweep {
            scene,
            // Its obstacle clearance is half the spacing.
            model: CollisionModel::new(scene),
            spacing,
            fingers: scene.contacts.iter().map(|c| c.finger).collect(),
            object_radius_m: parry_shape(&scene.object.shape).1,
            palm_radius_m: scene.hand.params().palm_radius_m + scene.link_radius_m,
        }
    }

    fn markers(&self, p: &Played) -> Markers {
        let scene = self.scene;
        let palm = p.palm_world(scene);
        let mut points = Vec::with_capacity(24);
        let mut axes = Vec::with_capacity(12);
        for c in scene.arm.link_capsules(&p.arm_q_rad) {
            let (a, b) = (
                scene.arm_base_world.transform_point(&c.a_m),
                scene.arm_base_world.transform_point(&c.b_m),
            );
            points.extend([a, b]);
            axes.push(((b - a).normalize(), c.radius_m));
        }
        for &f in &self.fingers {
            if let Some(chain) = scene.hand.points_palm_m(f, &p.finger_q_rad[f]) {
                let w: Vec<Vec3> = chain.iter().map(|x| palm.transform_point(x)).collect();
                for link in 1..=3 {
                    axes.push(((w[link + 1] - w[link]).normalize(), scene.link_radius_m));
                }
                points.extend(w);
            }
        }
        Markers {
            points,
            axes,
            rigid: [
                (p.object_world, self.object_radius_m),
                (palm, self.palm_radius_m),
            ],
        }
    }

    /// Largest point displacement (m) and rotation (rad) from `a` to `b`.
    fn spacing(a: &Markers, b: &Markers) -> (f64, f64) {
        let mut dist = 0.0f64;
        let mut angle = 0.0f64;
        for (pa, pb) in a.points.iter().zip(&b.points) {
            dist = dist.max((pb - pa).norm());
        }
        let axis_turn = a
            .axes
            .iter()
            .zip(&b.axes)
            .map(|((da, r), (db, _))| (da.dot(db).clamp(-1.0, 1.0).acos(), *r))
            .fold((0.0f64, 0.0f64), |(t, rt), (th, r)| {
                (t.max(th), rt.max(th * r))
            });
        angle = angle.max(axis_turn.0);
        // Capsule surface points: their axis points' move plus the radius swung.
        dist += axis_turn.1;
        for ((pa, ra), (pb, _)) in a.rigid.iter().zip(&b.rigid) {
            let th = rotation_angle(pa, pb);
            angle = angle.max(th);
            dist = dist.max((pb.pos_m - pa.pos_m).norm() + ra * th);
        }
        (dist, angle)
    }

    fn collisions(&self, p: &Played) -> Vec<Collision> {
        let mut hand = HandConfig {
            palm_world: p.palm_world(self.scene),
            finger_q_rad: [None; robot_model::hand::FINGERS],
            arm_q_rad: Some(p.arm_q_rad),
        };
        for &f in &self.fingers {
            hand.finger_q_rad[f] = Some(p.finger_q_rad[f]);
        }
        let environment =
            |b: &Body| matches!(b, Body::Table | Body::Obstacle(_) | Body::ArmLink { .. });
        self.model
            .check(self.scene, &p.object_world, &hand)
            .into_iter()
            .filter(|c| environment(&c.a) || environment(&c.b))
            .collect()
    }

    /// The system at `u` on segment `k`, with its markers.
    fn sample(&self, playback: &Playback, k: usize, u: f64) -> Sample {
        let played = playback.at(k, u);
        let markers = self.markers(&played);
        Sample { u, played, markers }
    }

    /// Check `plan` (of this scene): the first collision in time, or what was checked.
    pub fn check(&self, plan: &Plan) -> Result<SweepReport, SweepCollision> {
        let playback = Playback::new(plan);
        let mut report = SweepReport {
            clearance_m: self.model.obstacle_clearance_m,
            ..SweepReport::default()
        };
        if plan.steps.is_empty() {
            return Ok(report);
        }
        let mut start = self.sample(&playback, 0, 0.0);
        report.checks += 1;
        if let Some(&collision) = self.collisions(&start.played).first() {
            return Err(SweepCollision {
                step: 0,
                t_s: playback.t_s(0),
                collision,
            });
        }
        for k in 0..playback.segments() {
            let (t0, t1) = (playback.t_s(k), playback.t_s(k + 1));
            // Bisect until neighbouring checks are within the spacing, then check
            // every sample after the segment's start (checked as the previous end).
            let end = self.sample(&playback, k, 1.0);
            let mut samples = vec![start];
            self.refine(&playback, k, end, 0, &mut samples, &mut report);
            for s in samples.iter().skip(1) {
                report.checks += 1;
                if let Some(&collision) = self.collisions(&s.played).first() {
                    return Err(SweepCollision {
                        step: k,
                        t_s: t0 + s.u * (t1 - t0),
                        collision,
                    });
                }
            }
            // The segment's end starts the next one.
            start = samples.pop().expect("the segment's end");
            start.u = 0.0;
        }
        Ok(report)
    }

    /// Append the samples up to `b` (after the last of `samples`), bisected until
    /// neighbours are within the spacing.
    fn refine(
        &self,
        playback: &Playback,
        k: usize,
        b: Sample,
        depth: u32,
        samples: &mut Vec<Sample>,
        report: &mut SweepReport,
    ) {
        let a = samples.last().expect("segment start");
        let (dist, angle) = Self::spacing(&a.markers, &b.markers);
        if depth < MAX_DEPTH && (dist > self.spacing.distance_m || angle > self.spacing.angle_rad) {
            let mid = self.sample(playback, k, 0.5 * (a.u + b.u));
            self.refine(playback, k, mid, depth + 1, samples, report);
            self.refine(playback, k, b, depth + 1, samples, report);
            return;
        }
        report.max_spacing_m = report.max_spacing_m.max(dist);
        report.max_spacing_rad = report.max_spacing_rad.max(angle);
        samples.push(b);
    }
}
