//! Contact slip of a plan, measured from its joint angles alone.
//!
//! Rolling without slip (the paper's section 2) means that at a contact the material
//! point of the fingertip has the velocity of the material point of the object it
//! touches. This module checks a plan against that from what the boards execute: the
//! arm and finger joint angles of every step, interpolated linearly between steps
//! ([`crate::playback::Playback::linear`]: the plan's own motion; the boards play the
//! arm on a spline, whose difference from the fingers' linear steps adds slip between
//! steps, see PLANNER.md), and the object poses of the plan. At every sample:
//!
//! - palm pose = arm base pose x PUMA forward kinematics; fingertip sphere centre `c`
//!   and orientation `R_tip` (the distal link's frame) from the finger's forward
//!   kinematics in its base frame on the palm;
//! - the contact `p` = the object surface point closest to `c` (object model of the
//!   scene), with outward normal `n`;
//! - slip velocity = the tangential part of `v_tip(p) - v_obj(p)`, where
//!   `v_tip(p) = c' + w_tip x (p - c)` and `v_obj(p) = o' + w_obj x (p - o)` (`o` the
//!   object origin; velocities by central differences over the sample step).
//!
//! A step's `sliding_finger` names the finger that slides in the interval ending at
//! that step; every other finger should roll (or rest), so its slip should vanish.
//! The figures per finger and motion kind: slip velocity RMS and max, slip distance
//! (the integral of the slip speed), the distance the contact point travelled on the
//! object surface, the fingertip's rotation relative to the object, and the largest
//! gap between the fingertip sphere and the surface (contact kept or not).

use robot_model::hand::FINGERS;

use crate::geometry::{Mat3, Pose, Vec3};
use crate::playback::Playback;
use crate::scene::Scene;
use protocol::plan::{NO_SLIDING_FINGER, Plan};

/// How densely a plan is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipOptions {
    /// Time between samples, s.
    pub dt_s: f64,
}

impl Default for SlipOptions {
    fn default() -> Self {
        SlipOptions { dt_s: 1e-3 }
    }
}

/// What the contact of one finger did over the samples of one motion kind.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SlipStats {
    /// Samples.
    pub samples: usize,
    /// RMS of the slip speed, m/s.
    pub slip_rms_m_s: f64,
    /// Largest slip speed, m/s.
    pub slip_max_m_s: f64,
    /// Integral of the slip speed, m.
    pub slip_m: f64,
    /// Distance the contact point travelled on the object surface, m.
    pub travel_m: f64,
    /// Integral of the fingertip's angular speed relative to the object, rad.
    pub tip_rotation_rad: f64,
    /// Largest distance between the fingertip sphere and the object surface (either
    /// side), m.
    pub gap_max_m: f64,
}

/// The slip of one finger over a plan.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FingerSlip {
    /// Finger index 0..3.
    pub finger: usize,
    /// While another finger slid, or none did: the finger should roll or rest.
    pub rolling: SlipStats,
    /// While it was the plan's sliding finger.
    pub sliding: SlipStats,
}

/// A slide the plan asks for: finger `finger` slides with `velocity_obj_m_s` (its
/// fingertip relative to the object, object frame) at plan time `t_end_s`, the end of
/// an interval `span_s` long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedSlide {
    /// Finger index 0..3.
    pub finger: usize,
    /// End of the interval, plan time, s.
    pub t_end_s: f64,
    /// Length of the interval, s.
    pub span_s: f64,
    /// Planned sliding velocity at the end, object frame, m/s.
    pub velocity_obj_m_s: Vec3,
}

/// How the measured slip of the sliding fingers agrees with the planned slides.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SlideAgreement {
    /// Samples compared.
    pub samples: usize,
    /// Largest angle between measured slip velocity and planned sliding velocity, deg.
    pub max_angle_deg: f64,
    /// Smallest measured / planned speed.
    pub speed_ratio_min: f64,
    /// Largest measured / planned speed.
    pub speed_ratio_max: f64,
}

/// Samples per planned slide in [`slide_agreement`].
const SLIDE_SAMPLES: usize = 10;

/// Compares every planned slide with the slip measured from the plan's joints
/// ([`slip_velocity_obj`]) at [`SLIDE_SAMPLES`] instants over the last quarter of its
/// interval (near the end, where the planned velocity is given); `None` without slides.
pub fn slide_agreement(
    scene: &Scene,
    plan: &Plan,
    slides: &[PlannedSlide],
) -> Option<SlideAgreement> {
    let mut a = SlideAgreement {
        samples: 0,
        max_angle_deg: 0.0,
        speed_ratio_min: f64::INFINITY,
        speed_ratio_max: 0.0,
    };
    for sl in slides {
        let planned = sl.velocity_obj_m_s;
        if planned.norm() <= 0.0 {
            continue;
        }
        for k in 0..SLIDE_SAMPLES {
            let t = sl.t_end_s - sl.span_s * 0.25 * (k as f64 + 0.5) / SLIDE_SAMPLES as f64;
            let Some(u) = slip_velocity_obj(scene, plan, sl.finger, t, 1e-4) else {
                continue;
            };
            let cos = u.dot(&planned) / (u.norm() * planned.norm()).max(1e-300);
            let ratio = u.norm() / planned.norm();
            a.samples += 1;
            a.max_angle_deg = a
                .max_angle_deg
                .max(cos.clamp(-1.0, 1.0).acos().to_degrees());
            a.speed_ratio_min = a.speed_ratio_min.min(ratio);
            a.speed_ratio_max = a.speed_ratio_max.max(ratio);
        }
    }
    (a.samples > 0).then_some(a)
}

/// Why a plan cannot be measured.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SlipError {
    /// Fewer than two steps: no motion.
    #[error("the plan has fewer than two steps")]
    TooShort,
    /// The sample step is not a positive number.
    #[error("the sample step must be positive, got {0} s")]
    BadStep(f64),
}

/// The world-frame kinematics of the object and one fingertip at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Object frame in world.
    pub object_world: Pose,
    /// Fingertip sphere centre, world, m.
    pub tip_centre_world_m: Vec3,
    /// Fingertip (distal link) orientation in world.
    pub tip_rot_world: Mat3,
}

/// Slip at the middle of three snapshots `h` apart (`before`, `now`, `after`) of a
/// fingertip of radius `tip_radius_m` on the surface `project` (closest point and
/// outward normal, object frame): slip speed (m/s), speed of the contact point over
/// the object surface (m/s), relative angular speed (rad/s) and gap (m).
pub fn slip_at(
    before: &Snapshot,
    now: &Snapshot,
    after: &Snapshot,
    h: f64,
    tip_radius_m: f64,
    project: &dyn Fn(&Vec3) -> (Vec3, Vec3),
) -> (f64, f64, f64, f64) {
    let m = contact_motion(before, now, after, h, tip_radius_m, project);
    (
        m.slip_world_m_s.norm(),
        m.travel_m_s,
        m.rotation_rad_s,
        m.gap_m,
    )
}

/// What the contact does at the middle of three snapshots (see [`slip_at`]).
struct ContactMotion {
    /// Slip velocity of the fingertip's material point relative to the object's, world.
    slip_world_m_s: Vec3,
    travel_m_s: f64,
    rotation_rad_s: f64,
    gap_m: f64,
}

fn contact_motion(
    before: &Snapshot,
    now: &Snapshot,
    after: &Snapshot,
    h: f64,
    tip_radius_m: f64,
    project: &dyn Fn(&Vec3) -> (Vec3, Vec3),
) -> ContactMotion {
    let contact = |s: &Snapshot| {
        let c_obj = s
            .object_world
            .inverse()
            .transform_point(&s.tip_centre_world_m);
        let (p_obj, n_obj) = project(&c_obj);
        let gap = (c_obj - p_obj).dot(&n_obj) - tip_radius_m;
        (p_obj, n_obj, gap)
    };
    let (p_obj, n_obj, gap) = contact(now);
    let p = now.object_world.transform_point(&p_obj);
    let n = now.object_world.rot * n_obj;
    let c_dot = (after.tip_centre_world_m - before.tip_centre_world_m) / (2.0 * h);
    let w_tip = angular_velocity(&before.tip_rot_world, &after.tip_rot_world, 2.0 * h);
    let o_dot = (after.object_world.pos_m - before.object_world.pos_m) / (2.0 * h);
    let w_obj = angular_velocity(&before.object_world.rot, &after.object_world.rot, 2.0 * h);
    let v_tip = c_dot + w_tip.cross(&(p - now.tip_centre_world_m));
    let v_obj = o_dot + w_obj.cross(&(p - now.object_world.pos_m));
    let rel = v_tip - v_obj;
    ContactMotion {
        slip_world_m_s: rel - n * rel.dot(&n),
        travel_m_s: (contact(after).0 - contact(before).0).norm() / (2.0 * h),
        rotation_rad_s: (w_tip - w_obj).norm(),
        gap_m: gap.abs(),
    }
}

/// The slip velocity of finger `finger`'s fingertip material point at the contact
/// relative to the object's, in the object frame, at plan time `t_s` (central
/// differences `h_s` either side; the joints interpolated as in [`measure`]), m/s.
/// `None` for a finger index out of range.
pub fn slip_velocity_obj(
    scene: &Scene,
    plan: &Plan,
    finger: usize,
    t_s: f64,
    h_s: f64,
) -> Option<Vec3> {
    if finger >= FINGERS || plan.steps.len() < 2 {
        return None;
    }
    let shape = &scene.object.shape;
    let project = |p: &Vec3| shape.project(p);
    let at = |t: f64| snapshots(scene, plan, t)[finger];
    let now = at(t_s);
    let m = contact_motion(
        &at(t_s - h_s),
        &now,
        &at(t_s + h_s),
        h_s,
        scene.tip_radius_m(),
        &project,
    );
    Some(now.object_world.rot.transpose() * m.slip_world_m_s)
}

/// World angular velocity taking `a` to `b` in `dt` s (`b = exp(w dt) a`).
fn angular_velocity(a: &Mat3, b: &Mat3, dt: f64) -> Vec3 {
    let r = b * a.transpose();
    let cos = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let axis = Vec3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let s = axis.norm();
    if s < 1e-15 {
        // No rotation (or a half turn, which a sample step never makes).
        return Vec3::zeros();
    }
    axis / s * angle / dt
}

/// The object and every fingertip at plan time `t_s` (clamped to the plan).
fn snapshots(scene: &Scene, plan: &Plan, t_s: f64) -> [Snapshot; FINGERS] {
    let played = Playback::linear(plan).at_time(t_s);
    let (fingers, object_world) = (played.finger_q_rad, played.object_world);
    let palm_world = played.palm_world(scene);
    core::array::from_fn(|f| {
        let distal = scene
            .hand
            .distal_pose(f, &palm_world, &fingers[f])
            .expect("three fingers");
        Snapshot {
            object_world,
            tip_centre_world_m: distal.pos_m,
            tip_rot_world: distal.rot,
        }
    })
}

/// Accumulates the samples of one motion kind.
#[derive(Default)]
struct Acc {
    stats: SlipStats,
    sum_sq: f64,
}

impl Acc {
    fn add(&mut self, (slip, travel, rotation, gap): (f64, f64, f64, f64), dt: f64) {
        let s = &mut self.stats;
        s.samples += 1;
        self.sum_sq += slip * slip;
        s.slip_max_m_s = s.slip_max_m_s.max(slip);
        s.slip_m += slip * dt;
        s.travel_m += travel * dt;
        s.tip_rotation_rad += rotation * dt;
        s.gap_max_m = s.gap_max_m.max(gap);
    }

    fn finish(mut self) -> SlipStats {
        if self.stats.samples > 0 {
            self.stats.slip_rms_m_s = (self.sum_sq / self.stats.samples as f64).sqrt();
        }
        self.stats
    }
}

/// Measure the slip of every finger of `plan` on `scene`'s object (module docs).
pub fn measure(
    scene: &Scene,
    plan: &Plan,
    opts: &SlipOptions,
) -> Result<Vec<FingerSlip>, SlipError> {
    if plan.steps.len() < 2 {
        return Err(SlipError::TooShort);
    }
    if !(opts.dt_s > 0.0 && opts.dt_s.is_finite()) {
        return Err(SlipError::BadStep(opts.dt_s));
    }
    let h = opts.dt_s / 2.0;
    let r = scene.tip_radius_m();
    let shape = &scene.object.shape;
    let project = |p: &Vec3| shape.project(p);
    let mut acc: Vec<[Acc; 2]> = (0..FINGERS).map(|_| Default::default()).collect();
    for pair in plan.steps.windows(2) {
        let (a, b) = (f64::from(pair[0].t_s), f64::from(pair[1].t_s));
        let n = ((b - a) / opts.dt_s).round().max(1.0) as usize;
        let dt = (b - a) / n as f64;
        for i in 0..n {
            // Sample midpoints, so no difference straddles a step.
            let t = a + (i as f64 + 0.5) * dt;
            let h = h.min(dt / 2.0);
            let (before, now, after) = (
                snapshots(scene, plan, t - h),
                snapshots(scene, plan, t),
                snapshots(scene, plan, t + h),
            );
            for f in 0..FINGERS {
                let kind = usize::from(
                    pair[1].sliding_finger != NO_SLIDING_FINGER
                        && usize::from(pair[1].sliding_finger) == f,
                );
                let s = slip_at(&before[f], &now[f], &after[f], h, r, &project);
                acc[f][kind].add(s, dt);
            }
        }
    }
    Ok(acc
        .into_iter()
        .enumerate()
        .map(|(finger, [rolling, sliding])| FingerSlip {
            finger,
            rolling: rolling.finish(),
            sliding: sliding.finish(),
        })
        .collect())
}
