//! The planning pipeline: global planner (A* over the object pose lattice among the
//! scene's obstacles and table) -> subgoals -> local planner per segment -> a
//! [`protocol::plan::Plan`] plus [`Diagnostics`] for reports. See `PLANNER.md`.
//!
//! Palm/arm choice: the palm follows the object rigidly ([`PalmMotion::FollowObject`]):
//! `palm(t) = object(t) object(0)^-1 palm(0)`, so the arm carries the object along the
//! global path and the fingers only realise the relative motions chosen by the local
//! planner; every step's arm joints are the PUMA IK of that palm pose (branch nearest to
//! the previous step).

use std::time::Instant;

use nalgebra::{Rotation3, UnitQuaternion};
use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanStep};
use robot_model::Pose;
use serde::{Deserialize, Serialize};

use crate::collision::{self, CollisionModel, HandConfig};
use crate::contact::Vec3;
use crate::forces::{self, ForceOutcome, Friction, Solver};
use crate::global::{self, FreeSpace, GlobalError, GlobalOptions, ObjectPose};
use crate::local::{self, Algorithm, LocalError, LocalOptions};
use crate::scene::Scene;
use crate::scene::interval::{GraspState, Mechanics, PalmMotion};

/// Options of [`plan_scene`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanOptions {
    /// Global planner settings; `None`: defaults with bounds of 0.15 m around start and
    /// goal and 20 000 expansions.
    pub global: Option<GlobalOptions>,
    /// Local planner settings.
    pub local: LocalOptions,
}

/// Why planning failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The task cannot be done at all (start or goal in collision or out of reach,
    /// initial grasp without equilibrium).
    #[error("infeasible task: {0}")]
    InfeasibleTask(String),
    /// The global planner found no path.
    #[error("no global path: {0}")]
    NoGlobalPath(GlobalError),
    /// The local planner found no admissible motion for a segment.
    #[error(
        "local planner failed on segment {segment}: best energy {best_energy:.3} ({inadmissible} of {intervals} intervals inadmissible)"
    )]
    LocalFailure {
        /// Segment index.
        segment: usize,
        /// Best energy found.
        best_energy: f64,
        /// Inadmissible intervals of the best matrix.
        inadmissible: usize,
        /// Intervals per segment.
        intervals: usize,
    },
    /// Bad options.
    #[error("{0}")]
    BadOptions(#[from] LocalError),
}

/// Progress events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// Global plan found.
    Global {
        /// Subgoals (= segments).
        subgoals: usize,
        /// Nodes expanded.
        expanded: usize,
    },
    /// A segment was planned.
    Segment {
        /// Index.
        index: usize,
        /// Of.
        of: usize,
        /// Best energy.
        energy: f64,
    },
}

/// A pose in the diagnostics (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Position, m.
    pub pos_m: [f64; 3],
    /// Quaternion (w, x, y, z).
    pub quat_wxyz: [f64; 4],
}

/// Global planner statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalStats {
    /// Lattice path length (poses).
    pub path_len: usize,
    /// Path cost in the planner metric.
    pub cost: f64,
    /// Nodes expanded.
    pub expanded: usize,
    /// Wall time, s.
    pub time_s: f64,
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
    /// Object surface samples, object frame, m ([`crate::report::outline_samples`]; the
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
}

/// A plan with its diagnostics.
#[derive(Debug, Clone)]
pub struct PlanOutput {
    /// The plan for the boards.
    pub plan: Plan,
    /// Diagnostics for reports.
    pub diagnostics: Diagnostics,
}

/// robot-model pose -> global planner pose.
pub fn object_pose(p: &Pose) -> ObjectPose {
    ObjectPose::new(
        p.pos_m,
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(p.rot)),
    )
}

/// Global planner pose -> robot-model pose.
pub fn model_pose(p: &ObjectPose) -> Pose {
    Pose::new(*p.rot.to_rotation_matrix().matrix(), p.pos_m)
}

/// Pose record of a robot-model pose.
pub fn pose_record(p: &Pose) -> PoseRecord {
    let q = object_pose(p).rot;
    PoseRecord {
        pos_m: [p.pos_m.x, p.pos_m.y, p.pos_m.z],
        quat_wxyz: [q.w, q.i, q.j, q.k],
    }
}

fn proto_pose(p: &Pose) -> protocol::plan::Pose {
    let r = pose_record(p);
    protocol::plan::Pose {
        pos_m: r.pos_m.map(|x| x as f32),
        quat_wxyz: r.quat_wxyz.map(|x| x as f32),
    }
}

fn arr(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Free space of the object for the global planner: the object, carried with the hand
/// (palm following the object, fingers at the initial grasp joints), must not collide
/// with the table or the obstacles (or the hand with them), and the palm pose must have
/// a PUMA IK solution.
pub struct SceneSpace<'a> {
    scene: &'a Scene,
    model: CollisionModel,
    hand: HandConfig,
}

impl<'a> SceneSpace<'a> {
    /// Free space of `scene` with the hand in the initial grasp.
    pub fn new(scene: &'a Scene) -> Self {
        let mut fq = [None; robot_model::hand::FINGERS];
        for (c, q) in scene.contacts.iter().zip(&scene.finger_q_rad) {
            if c.finger < fq.len() {
                fq[c.finger] = Some(*q);
            }
        }
        Self {
            scene,
            model: CollisionModel::new(scene),
            hand: HandConfig {
                palm_world: scene.palm_world,
                finger_q_rad: fq,
            },
        }
    }

    /// Palm pose carried with the object at `object_world`.
    pub fn palm_at(&self, object_world: &Pose) -> Pose {
        object_world
            .compose(&self.scene.object.pose_world.inverse())
            .compose(&self.scene.palm_world)
    }
}

impl FreeSpace for SceneSpace<'_> {
    fn is_free(&self, pose: &ObjectPose) -> bool {
        let obj = model_pose(pose);
        let palm = self.palm_at(&obj);
        let hand = HandConfig {
            palm_world: palm,
            ..self.hand
        };
        self.model.check(self.scene, &obj, &hand).is_empty()
            && collision::arm_ik(self.scene, &palm, &self.scene.arm_q_rad).is_ok()
    }
}

/// The scene's global plan: A* from the object's start to its goal pose in the scene's
/// free space ([`SceneSpace`]), with `options` or else [`global_options`].
pub fn global_plan(
    scene: &Scene,
    options: Option<GlobalOptions>,
) -> Result<global::GlobalPlan, GlobalError> {
    global::plan(
        &object_pose(&scene.object.pose_world),
        &object_pose(&scene.object.goal_world),
        &SceneSpace::new(scene),
        &options.unwrap_or_else(|| global_options(scene)),
    )
}

/// Default global options for a scene: bounds 0.15 m around start and goal.
pub fn global_options(scene: &Scene) -> GlobalOptions {
    let a = scene.object.pose_world.pos_m;
    let b = scene.object.goal_world.pos_m;
    let m = Vec3::repeat(0.15);
    GlobalOptions {
        bounds_min_m: a.inf(&b) - m,
        bounds_max_m: a.sup(&b) + m,
        max_expansions: 20_000,
        ..GlobalOptions::default()
    }
}

/// Motion name of value `x` for reports.
fn motion_name(m: &crate::contact::RelativeMotion) -> String {
    use crate::contact::RelativeMotion as R;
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

/// Plans the scene end to end (see the module docs).
pub fn plan_scene(
    scene: &Scene,
    options: &PlanOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<PlanOutput, PlanError> {
    let t0 = Instant::now();
    let mech = Mechanics::new(scene);
    let start_state = mech.initial_state();
    // The initial grasp must hold the object.
    let fc = mech
        .force_contacts(&start_state.contacts, &[])
        .map_err(|e| PlanError::InfeasibleTask(format!("initial grasp: {e}")))?;
    let held = forces::solve(
        &fc,
        &mech.load_wrench(&start_state.object_world, &[0.0; 6]),
        Friction::Inscribed(8),
        Solver::Simplex,
    )
    .map_err(|e| PlanError::InfeasibleTask(format!("initial grasp: {e}")))?;
    if !matches!(held, ForceOutcome::Optimal(_)) {
        return Err(PlanError::InfeasibleTask(
            "the initial grasp cannot hold the object (no equilibrium)".into(),
        ));
    }
    // Global plan.
    let tg = Instant::now();
    let gplan = global_plan(scene, options.global).map_err(|e| match e {
        GlobalError::StartInCollision => {
            PlanError::InfeasibleTask("the start pose collides or is out of the arm's reach".into())
        }
        GlobalError::GoalInCollision => {
            PlanError::InfeasibleTask("the goal pose collides or is out of the arm's reach".into())
        }
        GlobalError::OutOfBounds(w) => {
            PlanError::InfeasibleTask(format!("{w} pose outside the planning bounds"))
        }
        e => PlanError::NoGlobalPath(e),
    })?;
    let global_stats = GlobalStats {
        path_len: gplan.path.len(),
        cost: gplan.cost,
        expanded: gplan.expanded,
        time_s: tg.elapsed().as_secs_f64(),
    };
    progress(Progress::Global {
        subgoals: gplan.subgoals.len(),
        expanded: gplan.expanded,
    });
    let mut lopts = options.local.clone();
    lopts.palm = PalmMotion::FollowObject;
    let reference: Vec<Vec3> = scene.contacts.iter().map(|c| c.point_m).collect();
    let n = lopts.intervals;
    let dt = lopts.segment_duration_s / n.max(1) as f64;
    let mut steps = vec![initial_step(scene, &mech, &start_state)];
    let mut segments = Vec::new();
    let mut intervals = Vec::new();
    let initial_tips_world_m: Vec<[f64; 3]> = start_state
        .contacts
        .iter()
        .map(|c| {
            let t = start_state
                .object_world
                .transform_point(&mech.kin.tip_centre(&c.state));
            [t.x, t.y, t.z]
        })
        .collect();
    let mut state = start_state;
    let mut energy_total = 0.0;
    let nseg = gplan.subgoals.len();
    for (si, sub) in gplan.subgoals.iter().enumerate() {
        let mut seg_opts = lopts.clone();
        seg_opts.seed = lopts.seed.wrapping_add(si as u64 * 0x9E37_79B9);
        let goal_pose = model_pose(sub);
        let res = local::plan_segment(&mech, &state, &goal_pose, &reference, &seg_opts)?;
        let best = &res.best.best;
        let problem = local::SegmentProblem::new(
            &mech,
            state.clone(),
            &goal_pose,
            reference.clone(),
            &seg_opts,
        )?;
        let k = problem.k();
        progress(Progress::Segment {
            index: si,
            of: nseg,
            energy: best.energy,
        });
        if !best.admissible() {
            return Err(PlanError::LocalFailure {
                segment: si,
                best_energy: best.energy,
                inadmissible: best
                    .intervals
                    .iter()
                    .filter(|i| !i.cost.admissible())
                    .count(),
                intervals: n,
            });
        }
        segments.push(SegmentStats {
            index: si,
            energy: best.energy,
            evaluations: res.evaluations,
            simulated: res.best.simulated,
            time_s: res.time_s,
            reheats: [res.best.reheats.0, res.best.reheats.1],
            restart_energies: res.restart_energies.clone(),
            energy_trace: res.best.trace.clone(),
            v: (0..n)
                .map(|j| {
                    (0..k)
                        .map(|i| motion_name(&problem.motions()[best.v[j * k + i] as usize]))
                        .collect()
                })
                .collect(),
        });
        energy_total += best.energy;
        let t_seg = si as f64 * lopts.segment_duration_s;
        for (j, iv) in best.intervals.iter().enumerate() {
            let r = &iv.result;
            let slider = problem.sliding_contact(&best.v, j);
            let sliding_finger = slider.map(|i| r.end.contacts[i].finger);
            for s in &r.samples {
                let mut step = PlanStep {
                    t_s: (t_seg + j as f64 * dt + s.t_s) as f32,
                    object_pose_world: proto_pose(&s.object_world),
                    sliding_finger: sliding_finger.map_or(NO_SLIDING_FINGER, |f| f as u8),
                    fingertip_palm_m: [[0.0; 3]; 3],
                    finger_joints_rad: [[0.0; 3]; 3],
                    arm_joints_rad: s.arm_q_rad.unwrap_or(r.end.arm_q_rad).map(|x| x as f32),
                };
                fill_idle_fingers(scene, &mut step);
                for (i, c) in r.end.contacts.iter().enumerate() {
                    if c.finger >= 3 {
                        continue;
                    }
                    let tip = s
                        .palm_world
                        .inverse()
                        .transform_point(&s.tip_centres_world[i]);
                    step.fingertip_palm_m[c.finger] = arr(&tip).map(|x| x as f32);
                    let q = s.finger_q_rad[i].unwrap_or(r.end.finger_q_rad[i]);
                    step.finger_joints_rad[c.finger] = q.map(|x| x as f32);
                }
                steps.push(step);
            }
            intervals.push(interval_record(
                &mech,
                si,
                j,
                t_seg + (j + 1) as f64 * dt,
                sliding_finger,
                iv,
            ));
        }
        state = best.intervals.last().expect("n > 0").result.end.clone();
    }
    let diagnostics = Diagnostics {
        scene: scene.name.clone(),
        seed: lopts.seed,
        algorithm: lopts.algorithm.to_string(),
        intervals_per_segment: n,
        object_radius_m: collision::parry_shape(&scene.object.shape).1,
        tip_radius_m: scene.tip_radius_m(),
        object_outline_obj_m: crate::report::outline_samples(&scene.object.shape),
        global: global_stats,
        subgoals: gplan
            .subgoals
            .iter()
            .map(|p| pose_record(&model_pose(p)))
            .collect(),
        initial_tips_world_m,
        segments,
        intervals,
        energy_total,
        time_s: t0.elapsed().as_secs_f64(),
    };
    Ok(PlanOutput {
        plan: Plan::new(steps),
        diagnostics,
    })
}

fn fill_idle_fingers(scene: &Scene, step: &mut PlanStep) {
    for f in 0..3 {
        if let Some(t) = scene.hand.tip_palm_m(f, &[0.0; 3]) {
            step.fingertip_palm_m[f] = arr(&t).map(|x| x as f32);
        }
    }
}

fn initial_step(scene: &Scene, mech: &Mechanics, s: &GraspState) -> PlanStep {
    let mut step = PlanStep {
        t_s: 0.0,
        object_pose_world: proto_pose(&s.object_world),
        sliding_finger: NO_SLIDING_FINGER,
        fingertip_palm_m: [[0.0; 3]; 3],
        finger_joints_rad: [[0.0; 3]; 3],
        arm_joints_rad: s.arm_q_rad.map(|x| x as f32),
    };
    fill_idle_fingers(scene, &mut step);
    for (i, c) in s.contacts.iter().enumerate() {
        if c.finger >= 3 {
            continue;
        }
        let tip_w = s
            .object_world
            .transform_point(&mech.kin.tip_centre(&c.state));
        let tip = s.palm_world.inverse().transform_point(&tip_w);
        step.fingertip_palm_m[c.finger] = arr(&tip).map(|x| x as f32);
        step.finger_joints_rad[c.finger] = s.finger_q_rad[i].map(|x| x as f32);
    }
    step
}

fn interval_record(
    mech: &Mechanics,
    segment: usize,
    interval: usize,
    t_end_s: f64,
    sliding_finger: Option<usize>,
    iv: &local::IntervalEval,
) -> IntervalRecord {
    let r = &iv.result;
    let end = &r.end;
    let obj = &end.object_world;
    let geoms: Vec<_> = end
        .contacts
        .iter()
        .map(|c| mech.kin.frame(&c.state))
        .collect();
    let load = mech.load_wrench(obj, &[0.0; 6]);
    let (f_obj, sum_fn, resid) = match &r.forces {
        Ok(ForceOutcome::Optimal(sol)) => {
            let fc = mech.force_contacts(&end.contacts, &[]).unwrap_or_default();
            let resid = forces::equilibrium_residual(&fc, &sol.f_n, &load);
            (sol.f_n.clone(), sol.sum_fn, resid)
        }
        _ => (Vec::new(), 0.0, f64::INFINITY),
    };
    IntervalRecord {
        segment,
        interval,
        t_end_s,
        sliding_finger,
        fingers: end.contacts.iter().map(|c| c.finger).collect(),
        object_world: pose_record(obj),
        contact_points_obj_m: geoms.iter().map(|g| arr(&g.p)).collect(),
        normals_obj: geoms.iter().map(|g| arr(&-g.n)).collect(),
        contact_points_world_m: geoms
            .iter()
            .map(|g| arr(&obj.transform_point(&g.p)))
            .collect(),
        tips_world_m: end
            .contacts
            .iter()
            .map(|c| arr(&obj.transform_point(&mech.kin.tip_centre(&c.state))))
            .collect(),
        forces_world_n: f_obj.iter().map(|f| arr(&(obj.rot * f))).collect(),
        forces_obj_n: f_obj.iter().map(arr).collect(),
        load_wrench_obj: load,
        sum_fn_n: sum_fn,
        equilibrium_residual: resid,
        admissible: iv.cost.admissible(),
    }
}

/// The algorithm name for options from a string (`accelerated-sa`, `plain-sa`, `greedy`).
pub fn parse_algorithm(s: &str) -> Option<Algorithm> {
    match s {
        "accelerated-sa" | "asa" | "accelerated" => Some(Algorithm::Accelerated),
        "plain-sa" | "sa" | "plain" => Some(Algorithm::Plain),
        "greedy" => Some(Algorithm::Greedy),
        _ => None,
    }
}

/// `path` with `suffix` appended (`plan.bin` -> `plan.bin.json`).
pub fn with_suffix(path: &std::path::Path, suffix: &str) -> std::path::PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(suffix);
    std::path::PathBuf::from(p)
}

/// Where [`write_outputs`] puts the diagnostics of the plan at `plan_path`.
pub fn diagnostics_path(plan_path: &std::path::Path) -> std::path::PathBuf {
    with_suffix(plan_path, ".diag.json")
}

/// Writes the plan as postcard (`path`) and JSON (`path.json`) without leaving a partial
/// file on error (everything is written to temporary files first, then renamed).
pub fn write_plan(plan: &Plan, path: &std::path::Path) -> std::io::Result<()> {
    write_files(&plan_files(plan, path)?)
}

/// Writes `path` (postcard plan), `path.json` (plan as JSON) and `path.diag.json`
/// ([`Diagnostics`] as JSON, the input of `report::report_plan_file`), all or nothing as
/// far as the file system allows (temporary files, then renames).
pub fn write_outputs(out: &PlanOutput, path: &std::path::Path) -> std::io::Result<()> {
    let mut files = plan_files(&out.plan, path)?;
    files.push((
        diagnostics_path(path),
        serde_json::to_vec_pretty(&out.diagnostics).map_err(std::io::Error::other)?,
    ));
    write_files(&files)
}

fn plan_files(
    plan: &Plan,
    path: &std::path::Path,
) -> std::io::Result<Vec<(std::path::PathBuf, Vec<u8>)>> {
    let bytes = plan
        .encode()
        .map_err(|e| std::io::Error::other(format!("plan encoding: {e:?}")))?;
    let json = serde_json::to_vec_pretty(plan).map_err(std::io::Error::other)?;
    Ok(vec![
        (path.to_path_buf(), bytes),
        (with_suffix(path, ".json"), json),
    ])
}

fn write_files(files: &[(std::path::PathBuf, Vec<u8>)]) -> std::io::Result<()> {
    let tmps: Vec<_> = files.iter().map(|(p, _)| with_suffix(p, ".tmp")).collect();
    let cleanup = |tmps: &[std::path::PathBuf]| {
        for t in tmps {
            let _ = std::fs::remove_file(t);
        }
    };
    for ((_, bytes), tmp) in files.iter().zip(&tmps) {
        if let Err(e) = std::fs::write(tmp, bytes) {
            cleanup(&tmps);
            return Err(e);
        }
    }
    for ((path, _), tmp) in files.iter().zip(&tmps) {
        if let Err(e) = std::fs::rename(tmp, path) {
            cleanup(&tmps);
            return Err(e);
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}
