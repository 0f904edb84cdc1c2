//! The diagnostics of a planning run (`PLAN.diag.json`, the input of the report): global
//! planner figures, per-segment optimiser figures and per-interval mechanics records.

use std::path::{Path, PathBuf};

use nalgebra::{Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::files;
use crate::geometry::pose::quaternion;
use crate::geometry::{Pose, Vec3};
use crate::local::IntervalEval;
use crate::mechanics::contact::{MotionKind, RelativeMotion};
use crate::mechanics::forces::{self, ForceOutcome};
use crate::mechanics::interval::{FingerContact, IntervalOptions, Mechanics, RealisationStats};
use crate::slip::{FingerSlip, PlannedSlide, SlideAgreement};

/// A pose in the diagnostics (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Position, m.
    pub pos_m: [f64; 3],
    /// Quaternion (w, x, y, z).
    pub quat_wxyz: [f64; 4],
}

impl From<&Pose> for PoseRecord {
    fn from(p: &Pose) -> Self {
        let q = quaternion(p);
        PoseRecord {
            pos_m: [p.pos_m.x, p.pos_m.y, p.pos_m.z],
            quat_wxyz: [q.w, q.i, q.j, q.k],
        }
    }
}

impl From<&PoseRecord> for protocol::plan::Pose {
    /// The plan's pose: the record in `f32`.
    fn from(r: &PoseRecord) -> Self {
        protocol::plan::Pose {
            pos_m: r.pos_m.map(|x| x as f32),
            quat_wxyz: r.quat_wxyz.map(|x| x as f32),
        }
    }
}

impl PoseRecord {
    /// The orientation.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        let q = self.quat_wxyz;
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
    }
}

/// Global planner statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalStats {
    /// Poses of the path: the start and the subgoals.
    pub path_len: usize,
    /// Path cost in the planner metric.
    pub cost: f64,
    /// Nodes expanded by the search on the chosen arm branch.
    pub expanded: usize,
    /// Wall time, s (the searches on every candidate arm branch).
    pub time_s: f64,
    /// The arm's joints at the start, rad: the branch the path was planned on.
    #[serde(default)]
    pub arm_start_q_rad: [f64; 6],
    /// The room (joint-limit and singularity margin) the arm keeps along the path on
    /// that branch, rad.
    #[serde(default)]
    pub arm_room_rad: Option<f64>,
}

/// One segment's statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentStats {
    /// Index.
    pub index: usize,
    /// Best energy.
    pub energy: f64,
    /// Energy evaluations (all restarts).
    pub evaluations: usize,
    /// Intervals simulated by the best run (memo misses).
    pub simulated: usize,
    /// Wall time, s.
    pub time_s: f64,
    /// Reheats of the best run: local minimum, near memory.
    pub reheats: [usize; 2],
    /// Best energy per restart.
    pub restart_energies: Vec<f64>,
    /// Best run: `(evaluation, current energy, best energy)`.
    pub energy_trace: Vec<(usize, f64, f64)>,
    /// The best matrix V as motion names, `[interval][contact]`.
    pub v: Vec<Vec<String>>,
}

/// One interval of the final plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntervalRecord {
    /// Segment.
    pub segment: usize,
    /// Interval in the segment.
    pub interval: usize,
    /// Plan time at the interval end, s.
    pub t_end_s: f64,
    /// Finger index that slides.
    pub sliding_finger: Option<usize>,
    /// Finger per contact.
    pub fingers: Vec<usize>,
    /// Object pose at the end.
    pub object_world: PoseRecord,
    /// Contact points at the end, object frame, m.
    pub contact_points_obj_m: Vec<[f64; 3]>,
    /// Inward unit normals, object frame.
    pub normals_obj: Vec<[f64; 3]>,
    /// Contact points, world, m.
    pub contact_points_world_m: Vec<[f64; 3]>,
    /// Fingertip centres, world, m.
    pub tips_world_m: Vec<[f64; 3]>,
    /// Palm (tool) frame at the end, world.
    pub palm_world: PoseRecord,
    /// Fingertip frames of the contact kinematics (origin at the fingertip centre), world,
    /// per contact: the poses a rolling or resting finger realises.
    pub tip_frames_world: Vec<PoseRecord>,
    /// Contact points on the fingertips, each in its fingertip frame, m.
    pub contact_points_tip_m: Vec<[f64; 3]>,
    /// What each contact does in the interval.
    pub motions: Vec<MotionKind>,
    /// Per contact: the planned sliding velocity of the fingertip relative to the object
    /// at the end, object frame, m/s (`None` unless the contact slides).
    pub sliding_velocity_obj_m_s: Vec<Option<[f64; 3]>>,
    /// Largest residual of the hand-arm solve over the interval's samples, m (`None`
    /// unless the palm mode is coordinated).
    pub realisation_residual_m: Option<f64>,
    /// Levenberg-Marquardt iterations of the hand-arm solve per sample.
    pub realisation_iterations: Vec<usize>,
    /// Contact forces on the object, object frame, N (empty without equilibrium).
    pub forces_obj_n: Vec<[f64; 3]>,
    /// Contact forces on the object, world frame, N.
    pub forces_world_n: Vec<[f64; 3]>,
    /// External load (gravity) wrench, object frame, about the object origin.
    pub load_wrench_obj: [f64; 6],
    /// Sum of normal forces, N.
    pub sum_fn_n: f64,
    /// `|sum f + load|_inf`, N / N m.
    pub equilibrium_residual: f64,
    /// All constraints satisfied.
    pub admissible: bool,
}

/// One contact at one plan step ([`StepRecord`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepContact {
    /// Finger index 0..3.
    pub finger: usize,
    /// What the contact does in the step's interval (resting at plan start).
    pub motion: MotionKind,
    /// Contact point, object frame, m.
    pub point_obj_m: [f64; 3],
    /// Inward unit normal of the object surface at the point, object frame.
    pub normal_obj: [f64; 3],
    /// Contact point, world, m.
    pub point_world_m: [f64; 3],
    /// Contact point on the fingertip, fingertip frame, m.
    pub point_tip_m: [f64; 3],
    /// Fingertip frame of the contact kinematics (origin at the fingertip centre),
    /// world: the pose a rolling or resting finger realises with the palm; a sliding
    /// finger realises only its position (paper, section 5).
    pub tip_frame_world: PoseRecord,
    /// Planned sliding velocity of the fingertip relative to the object, object frame,
    /// m/s (`None` unless the contact slides).
    pub sliding_velocity_obj_m_s: Option<[f64; 3]>,
    /// Contact force on the object, object frame, N (`None` without equilibrium).
    pub force_obj_n: Option<[f64; 3]>,
    /// Contact force on the object, world frame, N.
    pub force_world_n: Option<[f64; 3]>,
}

impl StepContact {
    /// Contact `c` with the object at `object_world`, doing `motion`, sliding with
    /// `sliding_obj` (object frame), pushing on the object with `force_obj`.
    fn new(
        mech: &Mechanics,
        object_world: &Pose,
        c: &FingerContact,
        motion: MotionKind,
        sliding_obj: Option<&Vec3>,
        force_obj: Option<&Vec3>,
    ) -> Self {
        let g = mech.kin.frame(&c.state);
        let tip = mech.kin.tip_centre(&c.state);
        let tip_rot = mech.kin.tip_rotation(&c.state);
        StepContact {
            finger: c.finger,
            motion,
            point_obj_m: arr(&g.p),
            normal_obj: arr(&-g.n),
            point_world_m: arr(&object_world.transform_point(&g.p)),
            point_tip_m: arr(&(tip_rot.transpose() * (g.p - tip))),
            tip_frame_world: PoseRecord::from(&Pose {
                rot: object_world.rot * tip_rot,
                pos_m: object_world.transform_point(&tip),
            }),
            sliding_velocity_obj_m_s: sliding_obj.map(arr),
            force_obj_n: force_obj.map(arr),
            force_world_n: force_obj.map(|f| arr(&(object_world.rot * f))),
        }
    }
}

/// One plan step as a validator needs it, index-aligned with the plan's steps: the
/// poses, every contact's geometry and force, the hand-arm solve's residual.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Plan time, s.
    pub t_s: f64,
    /// Object frame, world.
    pub object_world: PoseRecord,
    /// Palm (tool) frame, world.
    pub palm_world: PoseRecord,
    /// Per contact.
    pub contacts: Vec<StepContact>,
    /// Largest residual row of the hand-arm solve, m (`None` unless the palm mode is
    /// coordinated, and at plan start).
    pub realisation_residual_m: Option<f64>,
    /// Levenberg-Marquardt iterations of the hand-arm solve.
    pub realisation_iterations: Option<usize>,
    /// Sum of the normal forces, N (`None` without equilibrium).
    pub sum_fn_n: Option<f64>,
    /// `|sum f + load|_inf` of the forces, N / N m (`None` without equilibrium).
    pub equilibrium_residual: Option<f64>,
}

/// What a plan step is: the contacts with their motions and planned sliding
/// velocities, the poses and joints, the hand-arm solve's figures.
pub struct StepInput<'a> {
    /// Plan time, s.
    pub t_s: f64,
    /// Object frame, world.
    pub object_world: &'a Pose,
    /// Palm frame, world.
    pub palm_world: &'a Pose,
    /// The contacts.
    pub contacts: &'a [FingerContact],
    /// Per contact: its motion.
    pub motions: &'a [MotionKind],
    /// Per contact: planned sliding velocity, object frame (`None` unless sliding).
    pub sliding_obj: &'a [Option<Vec3>],
    /// Per contact: finger joint angles, rad.
    pub finger_q_rad: &'a [[f64; 3]],
    /// The hand-arm solve at this step.
    pub realisation: Option<RealisationStats>,
}

/// The record of one plan step: the contact forces are the LP's of `opts` at this
/// step (the same problem the interval ends are held to).
pub fn step_record(mech: &Mechanics, opts: &IntervalOptions, step: &StepInput) -> StepRecord {
    let forces = mech.contact_forces(
        step.contacts,
        step.sliding_obj,
        step.finger_q_rad,
        step.palm_world,
        step.object_world,
        opts,
    );
    let solution = match &forces {
        Ok(ForceOutcome::Optimal(sol)) => Some(sol),
        _ => None,
    };
    let residual = solution.map(|sol| {
        let fc = mech
            .force_contacts(step.contacts, step.sliding_obj)
            .unwrap_or_default();
        let load = mech.load_wrench(step.object_world, &opts.external_wrench);
        forces::equilibrium_residual(&fc, &sol.f_n, &load)
    });
    StepRecord {
        t_s: step.t_s,
        object_world: PoseRecord::from(step.object_world),
        palm_world: PoseRecord::from(step.palm_world),
        contacts: step
            .contacts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                StepContact::new(
                    mech,
                    step.object_world,
                    c,
                    step.motions.get(i).copied().unwrap_or(MotionKind::Resting),
                    step.sliding_obj.get(i).and_then(Option::as_ref),
                    solution.and_then(|sol| sol.f_n.get(i)),
                )
            })
            .collect(),
        realisation_residual_m: step.realisation.map(|r| r.residual_m),
        realisation_iterations: step.realisation.map(|r| r.iterations),
        sum_fn_n: solution.map(|sol| sol.sum_fn),
        equilibrium_residual: residual,
    }
}

/// Diagnostics of a planning run (serde; input of the report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Scene name.
    pub scene: String,
    /// Seed.
    pub seed: u64,
    /// Local optimiser.
    pub algorithm: String,
    /// Intervals per segment.
    pub intervals_per_segment: usize,
    /// Bounding radius of the object, m (report drawings).
    pub object_radius_m: f64,
    /// Fingertip radius, m.
    pub tip_radius_m: f64,
    /// Object surface samples, object frame, m ([`crate::geometry::Shape::outline_samples`]; the
    /// report draws the hull of their projection).
    #[serde(default)]
    pub object_outline_obj_m: Vec<[f64; 3]>,
    /// Global planner figures.
    pub global: GlobalStats,
    /// Subgoal poses (goal included).
    pub subgoals: Vec<PoseRecord>,
    /// Fingertip centres of the initial grasp in the world frame, m (plan time 0).
    #[serde(default)]
    pub initial_tips_world_m: Vec<[f64; 3]>,
    /// Per segment.
    pub segments: Vec<SegmentStats>,
    /// Per interval of the plan.
    pub intervals: Vec<IntervalRecord>,
    /// Total energy (sum of segment energies).
    pub energy_total: f64,
    /// Total wall time, s.
    pub time_s: f64,
    /// Every finger's contact slip measured from the plan's joint angles alone
    /// ([`crate::slip::measure`]: forward kinematics, the boards' linear interpolation,
    /// 1 ms samples).
    #[serde(default)]
    pub slip: Vec<FingerSlip>,
    /// The sliding fingers' measured slip against the planned sliding velocities
    /// ([`crate::slip::slide_agreement`]; `None` without sliding contacts).
    #[serde(default)]
    pub sliding: Option<SlideAgreement>,
    /// Per plan step (index-aligned with the plan's steps): what a validator needs.
    #[serde(default)]
    pub steps: Vec<StepRecord>,
    /// The dense collision check of the motion between the steps.
    #[serde(default)]
    pub sweep: crate::sweep::SweepReport,
    /// The scene file the plan was made for (the report's 3-D views draw it).
    #[serde(default)]
    pub scene_source: Option<crate::scene::SceneSource>,
}

/// The slides the intervals plan: per interval with a sliding contact, its finger, the
/// interval's end and length, and the planned sliding velocity at the end.
pub fn planned_slides(intervals: &[IntervalRecord]) -> Vec<PlannedSlide> {
    let mut previous_end_s = 0.0;
    let mut slides = Vec::new();
    for iv in intervals {
        let span_s = iv.t_end_s - previous_end_s;
        previous_end_s = iv.t_end_s;
        for (i, v) in iv.sliding_velocity_obj_m_s.iter().enumerate() {
            if let (Some(v), Some(&finger)) = (v, iv.fingers.get(i)) {
                slides.push(PlannedSlide {
                    finger,
                    t_end_s: iv.t_end_s,
                    span_s,
                    velocity_obj_m_s: Vec3::from(*v),
                });
            }
        }
    }
    slides
}

/// Motion name of value `x` for reports.
pub fn motion_name(m: &RelativeMotion) -> String {
    use RelativeMotion as R;
    let s = |v: f64| if v >= 0.0 { "+" } else { "-" };
    match *m {
        R::None => "0".into(),
        R::SlideX(v) => format!("{}vx", s(v)),
        R::SlideY(v) => format!("{}vy", s(v)),
        R::RollX(w) => format!("{}wx", s(w)),
        R::RollY(w) => format!("{}wy", s(w)),
        R::Spin(w) => format!("{}wz", s(w)),
        R::Twist { .. } => "twist".into(),
    }
}

/// The record of interval `interval` of segment `segment` (ending at plan time
/// `t_end_s`): its end pose, contact points and normals, fingertip centres, the LP's
/// forces and their equilibrium residual under the load.
pub fn interval_record(
    mech: &Mechanics,
    segment: usize,
    interval: usize,
    t_end_s: f64,
    sliding_finger: Option<usize>,
    motions: &[RelativeMotion],
    iv: &IntervalEval,
) -> IntervalRecord {
    let r = &iv.result;
    let end = &r.end;
    let obj = &end.object_world;
    let load = mech.load_wrench(obj, &[0.0; 6]);
    let (f_obj, sum_fn, resid) = match &r.forces {
        Ok(ForceOutcome::Optimal(sol)) => {
            let fc = mech.force_contacts(&end.contacts, &[]).unwrap_or_default();
            let resid = forces::equilibrium_residual(&fc, &sol.f_n, &load);
            (sol.f_n.clone(), sol.sum_fn, resid)
        }
        _ => (Vec::new(), 0.0, f64::INFINITY),
    };
    let sliding = r.sliding_velocity_end_obj_m_s();
    let contacts: Vec<StepContact> = end
        .contacts
        .iter()
        .enumerate()
        .map(|(i, c)| {
            StepContact::new(
                mech,
                obj,
                c,
                motions.get(i).map_or(MotionKind::Resting, |m| m.kind()),
                sliding.get(i).and_then(Option::as_ref),
                f_obj.get(i),
            )
        })
        .collect();
    let tips_world_m = contacts.iter().map(|c| c.tip_frame_world.pos_m).collect();
    IntervalRecord {
        segment,
        interval,
        t_end_s,
        sliding_finger,
        fingers: contacts.iter().map(|c| c.finger).collect(),
        object_world: PoseRecord::from(obj),
        contact_points_obj_m: contacts.iter().map(|c| c.point_obj_m).collect(),
        normals_obj: contacts.iter().map(|c| c.normal_obj).collect(),
        contact_points_world_m: contacts.iter().map(|c| c.point_world_m).collect(),
        tips_world_m,
        palm_world: PoseRecord::from(&end.palm_world),
        tip_frames_world: contacts.iter().map(|c| c.tip_frame_world).collect(),
        contact_points_tip_m: contacts.iter().map(|c| c.point_tip_m).collect(),
        motions: contacts.iter().map(|c| c.motion).collect(),
        sliding_velocity_obj_m_s: contacts
            .iter()
            .map(|c| c.sliding_velocity_obj_m_s)
            .collect(),
        realisation_residual_m: r
            .samples
            .iter()
            .filter_map(|s| s.realisation.map(|x| x.residual_m))
            .reduce(f64::max),
        realisation_iterations: r
            .samples
            .iter()
            .filter_map(|s| s.realisation.map(|x| x.iterations))
            .collect(),
        forces_world_n: f_obj.iter().map(|f| arr(&(obj.rot * f))).collect(),
        forces_obj_n: f_obj.iter().map(arr).collect(),
        load_wrench_obj: load,
        sum_fn_n: sum_fn,
        equilibrium_residual: resid,
        admissible: iv.cost.admissible(),
    }
}

/// A vector as the records store it.
pub fn arr(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Where [`crate::pipeline::write_outputs`] puts the diagnostics of the plan at `plan_path`.
pub fn diagnostics_path(plan_path: &Path) -> PathBuf {
    files::with_suffix(plan_path, ".diag.json")
}

/// Writes the diagnostics as JSON (for `host-planner report PLAN`: the planner writes
/// `PLAN.diag.json` next to the plan).
pub fn write_diagnostics(diagnostics: &Diagnostics, path: &Path) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(diagnostics).map_err(std::io::Error::other)?;
    files::write_atomic(path, &json)
}

/// Reads diagnostics JSON.
pub fn read_diagnostics(path: &Path) -> std::io::Result<Diagnostics> {
    let bytes = std::fs::read(path)?;
    serde_json::from_slice(&bytes).map_err(std::io::Error::other)
}
