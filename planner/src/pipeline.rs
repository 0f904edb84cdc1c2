//! The planning pipeline: global planner (A* over the object pose lattice among the
//! scene's obstacles and table) -> subgoals -> local planner per segment -> a
//! [`protocol::plan::Plan`] plus [`Diagnostics`] for reports. See `PLANNER.md`.
//!
//! Palm/arm choice: the scene's [`crate::scene::PalmMode`] unless the options name one;
//! by default the arm moves the palm with the fingers so that the rolling fingertips
//! roll ([`crate::mechanics::interval::PalmMotion::Coordinated`], the paper's section 5).
//! Every step's arm joints are the PUMA IK of the palm pose (branch nearest to the
//! previous step). Each segment's chosen matrix is simulated again at the plan's density
//! ([`LocalOptions::plan_samples`]) and those samples are the plan's steps.

use std::time::Instant;

use protocol::plan::{NO_SLIDING_FINGER, Plan, PlanStep};

use crate::diagnostics::{
    self, Diagnostics, GlobalStats, IntervalRecord, PoseRecord, SegmentStats, StepInput,
    StepRecord, arr, interval_record, motion_name,
};
use crate::files::{self, with_suffix};
use crate::geometry::{Pose, Vec3};
use crate::global::{self, GlobalError, GlobalOptions};
use crate::local::{self, LocalError, LocalOptions};
use crate::mechanics::collision;
use crate::mechanics::contact::MotionKind;
use crate::mechanics::finger_load::FingerLoad;
use crate::mechanics::forces::{ForceLimit, ForceOutcome};
use crate::mechanics::interval::{
    FingerContact, GraspState, IntervalOptions, IntervalResult, Mechanics, Sample,
};
use crate::scene::Scene;
use crate::slip;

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
        "local planner failed on segment {segment}: best energy {best_energy:.3} ({inadmissible} of {intervals} intervals inadmissible); first at t = {t_s:.2} s (interval {interval}): {reason}"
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
        /// The first inadmissible interval of the best matrix.
        interval: usize,
        /// Plan time of its first violation, s.
        t_s: f64,
        /// What is violated there: the finger and the reason (no convergence of the
        /// hand-arm realisation, joint limits, reach, collision, no equilibrium).
        reason: String,
    },
    /// Bad options.
    #[error("{0}")]
    BadOptions(#[from] LocalError),
    /// The motion between the plan's steps, as the boards play it, collides
    /// ([`crate::sweep`]).
    #[error("the plan's motion between its steps collides {0}")]
    SweptCollision(crate::sweep::SweepCollision),
    /// The plan breaks a joint limit as a board would play it (position, velocity or
    /// acceleration; `topology::limits`). Time scales velocities by `1/k` and
    /// accelerations by `1/k^2`, so longer segments bring a plan within limits.
    #[error(
        "the plan is outside the joint limits: {error}; a longer segment duration (now {segment_duration_s} s) slows the motion"
    )]
    OutOfLimits {
        /// The first board part and step that breaks a limit.
        error: topology::limits::PlanLimitError,
        /// The segment duration the plan was made with, s.
        segment_duration_s: f64,
    },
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

/// A plan with its diagnostics.
#[derive(Debug, Clone)]
pub struct PlanOutput {
    /// The plan for the boards.
    pub plan: Plan,
    /// Diagnostics for reports.
    pub diagnostics: Diagnostics,
}

/// The plan's (`f32`) pose of `p`, through its diagnostics record.
fn proto_pose(p: &Pose) -> protocol::plan::Pose {
    protocol::plan::Pose::from(&PoseRecord::from(p))
}

/// Plans the scene end to end (see the module docs).
pub fn plan_scene(
    scene: &Scene,
    options: &PlanOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<PlanOutput, PlanError> {
    let t0 = Instant::now();
    {
        let mech = Mechanics::new(scene);
        check_initial_grasp(
            &mech,
            &mech.initial_state(),
            &options.local.finger_load,
            &options.local.interval_options(scene),
        )?;
    }
    let tg = Instant::now();
    let (gplan, arm_start) =
        global::global_plan(scene, options.global).map_err(|e| global_failure(scene, e))?;
    let global_stats = GlobalStats {
        path_len: gplan.path.len(),
        cost: gplan.cost,
        expanded: gplan.expanded,
        time_s: tg.elapsed().as_secs_f64(),
        arm_start_q_rad: arm_start.q_rad,
        arm_room_rad: arm_start.room_rad,
    };
    // The arm starts on the branch the global path was planned on.
    let on_branch;
    let scene = if arm_start.q_rad == scene.arm_q_rad {
        scene
    } else {
        on_branch = Scene {
            arm_q_rad: arm_start.q_rad,
            ..scene.clone()
        };
        &on_branch
    };
    let mech = Mechanics::new(scene);
    let start_state = mech.initial_state();
    progress(Progress::Global {
        subgoals: gplan.subgoals.len(),
        expanded: gplan.expanded,
    });
    let lopts = options.local.clone();
    let initial_tips_world_m: Vec<[f64; 3]> = start_state
        .contacts
        .iter()
        .map(|c| arr(&tip_world(&mech, &start_state, c)))
        .collect();
    let mut record = Record {
        steps: vec![initial_step(scene, &mech, &start_state)],
        step_records: vec![initial_record(&mech, &lopts, &start_state)],
        segments: Vec::new(),
        intervals: Vec::new(),
        energy_total: 0.0,
    };
    let mut state = start_state;
    let nseg = gplan.subgoals.len();
    for (si, sub) in gplan.subgoals.iter().enumerate() {
        let segment = plan_segment(&mech, &lopts, si, sub, &state)?;
        progress(Progress::Segment {
            index: si,
            of: nseg,
            energy: segment.result.best.best.energy,
        });
        state = record.add_segment(&mech, &lopts, si, &segment)?;
    }
    let plan = Plan::new(record.steps);
    topology::limits::check_plan(&plan).map_err(|error| PlanError::OutOfLimits {
        error,
        segment_duration_s: lopts.segment_duration_s(scene),
    })?;
    let sweep = crate::sweep::Sweep::new(scene)
        .check(&plan)
        .map_err(PlanError::SweptCollision)?;
    // A plan of one step (nothing to do) has no slip to measure.
    let slip = slip::measure(scene, &plan, &slip::SlipOptions::default()).unwrap_or_default();
    let sliding = slip::slide_agreement(
        scene,
        &plan,
        &crate::diagnostics::planned_slides(&record.intervals),
    );
    let diagnostics = Diagnostics {
        scene: scene.name.clone(),
        seed: lopts.seed,
        algorithm: lopts.algorithm.to_string(),
        intervals_per_segment: lopts.intervals,
        object_radius_m: collision::parry_shape(&scene.object.shape).1,
        tip_radius_m: scene.tip_radius_m(),
        object_outline_obj_m: scene.object.shape.outline_samples(),
        global: global_stats,
        subgoals: gplan.subgoals.iter().map(PoseRecord::from).collect(),
        initial_tips_world_m,
        segments: record.segments,
        intervals: record.intervals,
        energy_total: record.energy_total,
        time_s: t0.elapsed().as_secs_f64(),
        slip,
        sliding,
        steps: record.step_records,
        sweep,
        scene_source: Some(scene.source.clone()),
    };
    Ok(PlanOutput { plan, diagnostics })
}

/// The initial grasp must hold the object: the LP of the start state (the intervals'
/// problem `opts`), with the fingers' load limits `load`, has a solution.
fn check_initial_grasp(
    mech: &Mechanics,
    start: &GraspState,
    load: &FingerLoad,
    opts: &IntervalOptions,
) -> Result<(), PlanError> {
    let none = vec![None; start.contacts.len()];
    let limits = mech.force_limits(
        load,
        &start.contacts,
        &none,
        &start.finger_q_rad,
        &start.palm_world,
        &start.object_world,
    );
    let held = |limits: &[ForceLimit]| {
        mech.solve_forces(&start.contacts, &none, limits, &start.object_world, opts)
            .map(|o| matches!(o, ForceOutcome::Optimal(_)))
            .map_err(|e| PlanError::InfeasibleTask(format!("initial grasp: {e}")))
    };
    if !held(&[])? {
        return Err(PlanError::InfeasibleTask(
            "the initial grasp cannot hold the object (no equilibrium within the friction cones)"
                .into(),
        ));
    }
    if !held(&limits)? {
        return Err(PlanError::InfeasibleTask(format!(
            "the initial grasp cannot hold the object within the fingers' joint torque and \
             tendon limits ({} N m per joint, tensions {} to {} N)",
            load.tau_max_nm,
            mech.scene.hand.tendons().params().t_min_n,
            mech.scene.hand.tendons().params().t_max_n
        )));
    }
    Ok(())
}

/// A global planner failure as a planning error: start or goal unusable make the task
/// infeasible, anything else means no global path.
fn global_failure(scene: &Scene, e: GlobalError) -> PlanError {
    let blocked = |which: &str, pose: &Pose| {
        let why = global::SceneSpace::new(scene)
            .blocked(pose)
            .unwrap_or_else(|| "not free".into());
        PlanError::InfeasibleTask(format!("the {which} pose is not free: {why}"))
    };
    match e {
        GlobalError::StartInCollision => blocked("start", &scene.object.pose_world),
        GlobalError::GoalInCollision => blocked("goal", &scene.object.goal_world),
        GlobalError::OutOfBounds(w) => {
            PlanError::InfeasibleTask(format!("{w} pose outside the planning bounds"))
        }
        e => PlanError::NoGlobalPath(e),
    }
}

/// A planned segment with the problem it was planned on.
struct Segment<'a> {
    problem: local::SegmentProblem<'a>,
    result: local::SegmentResult,
}

/// Plans segment `si` from `state` to the subgoal `goal_world`, with the segment's seed
/// (the plan's seed plus `si` times a golden-ratio step).
fn plan_segment<'a>(
    mech: &'a Mechanics<'a>,
    lopts: &LocalOptions,
    si: usize,
    goal_world: &Pose,
    state: &GraspState,
) -> Result<Segment<'a>, PlanError> {
    let mut seg_opts = lopts.clone();
    seg_opts.seed = lopts.seed.wrapping_add(si as u64 * 0x9E37_79B9);
    let reference = mech.scene.reference_points();
    let planner = seg_opts.algorithm.planner();
    let mut result = local::plan_segment(planner, mech, state, goal_world, &reference, &seg_opts)?;
    let mut problem =
        local::SegmentProblem::new(mech, state.clone(), goal_world, reference, &seg_opts)?;
    // The plan's steps: the chosen matrix at the plan's density, checked again there.
    if lopts.plan_samples > lopts.samples && result.best.best.admissible() {
        let v = result.best.best.v.clone();
        result.best.best = problem.evaluate_resampled(&v, lopts.plan_samples);
    }
    Ok(Segment { problem, result })
}

/// The plan as it grows segment by segment: its steps and the diagnostics records.
struct Record {
    steps: Vec<PlanStep>,
    step_records: Vec<StepRecord>,
    segments: Vec<SegmentStats>,
    intervals: Vec<IntervalRecord>,
    energy_total: f64,
}

impl Record {
    /// Adds segment `si` (its best matrix must be admissible): statistics, one plan step
    /// per sample of every interval, one record per interval. Returns the segment's end
    /// state, the next segment's start.
    fn add_segment(
        &mut self,
        mech: &Mechanics,
        lopts: &LocalOptions,
        si: usize,
        segment: &Segment,
    ) -> Result<GraspState, PlanError> {
        let (problem, res) = (&segment.problem, &segment.result);
        let best = &res.best.best;
        let n = lopts.intervals;
        let duration_s = lopts.segment_duration_s(mech.scene);
        let dt = duration_s / n.max(1) as f64;
        let t_seg = si as f64 * duration_s;
        if !best.admissible() {
            let (interval, (t, reason)) = best
                .intervals
                .iter()
                .enumerate()
                .find_map(|(j, i)| {
                    mech.explain_violation(&i.result, problem.interval_options())
                        .map(|v| (j, v))
                })
                .unwrap_or((0, (0.0, "the energy's admissibility terms".into())));
            return Err(PlanError::LocalFailure {
                segment: si,
                best_energy: best.energy,
                inadmissible: best
                    .intervals
                    .iter()
                    .filter(|i| !i.cost.admissible())
                    .count(),
                intervals: n,
                interval,
                t_s: t_seg + interval as f64 * dt + t,
                reason,
            });
        }
        self.segments.push(segment_stats(si, n, problem, res));
        self.energy_total += best.energy;
        for (j, iv) in best.intervals.iter().enumerate() {
            let r = &iv.result;
            let slider = problem.sliding_contact(&best.v, j);
            let sliding_finger = slider.map(|i| r.end.contacts[i].finger);
            let motions: Vec<MotionKind> = (0..problem.k())
                .map(|i| problem.motion(&best.v, j, i).kind())
                .collect();
            for s in &r.samples {
                let t_s = t_seg + j as f64 * dt + s.t_s;
                let finger_q_rad = sample_finger_q(r, s);
                self.steps.push(sample_step(
                    mech.scene,
                    t_s as f32,
                    r,
                    s,
                    &finger_q_rad,
                    sliding_finger,
                ));
                let contacts: Vec<FingerContact> = r
                    .end
                    .contacts
                    .iter()
                    .zip(&s.contact_states)
                    .map(|(c, st)| FingerContact { state: *st, ..*c })
                    .collect();
                self.step_records.push(diagnostics::step_record(
                    mech,
                    problem.interval_options(),
                    &StepInput {
                        t_s,
                        object_world: &s.object_world,
                        palm_world: &s.palm_world,
                        contacts: &contacts,
                        motions: &motions,
                        sliding_obj: &s.sliding_velocity_obj_m_s,
                        finger_q_rad: &finger_q_rad,
                        realisation: s.realisation,
                    },
                ));
            }
            self.intervals.push(interval_record(
                mech,
                si,
                j,
                t_seg + (j + 1) as f64 * dt,
                sliding_finger,
                &(0..problem.k())
                    .map(|i| problem.motion(&best.v, j, i))
                    .collect::<Vec<_>>(),
                iv,
            ));
        }
        Ok(best.intervals.last().expect("n > 0").result.end.clone())
    }
}

/// The statistics of segment `si` (`n` intervals), with its best matrix as motion names.
fn segment_stats(
    si: usize,
    n: usize,
    problem: &local::SegmentProblem,
    res: &local::SegmentResult,
) -> SegmentStats {
    let best = &res.best.best;
    let k = problem.k();
    SegmentStats {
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
    }
}

/// The finger joint angles of sample `s` of interval result `r`, per contact: the
/// interval end's where the sample was unreachable.
fn sample_finger_q(r: &IntervalResult, s: &Sample) -> Vec<[f64; 3]> {
    (0..r.end.contacts.len())
        .map(|i| {
            s.finger_q_rad
                .get(i)
                .copied()
                .flatten()
                .unwrap_or(r.end.finger_q_rad[i])
        })
        .collect()
}

/// The plan step of sample `s` of interval result `r` at plan time `t_s`: fingertip
/// targets in the palm frame, the joint angles `finger_q_rad` (per contact), the
/// sliding finger.
fn sample_step(
    scene: &Scene,
    t_s: f32,
    r: &IntervalResult,
    s: &Sample,
    finger_q_rad: &[[f64; 3]],
    sliding_finger: Option<usize>,
) -> PlanStep {
    let mut step = PlanStep {
        t_s,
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
        step.finger_joints_rad[c.finger] = finger_q_rad[i].map(|x| x as f32);
    }
    step
}

/// The fingertip centre of contact `c` of `s` in world.
fn tip_world(mech: &Mechanics, s: &GraspState, c: &FingerContact) -> Vec3 {
    s.object_world
        .transform_point(&mech.kin.tip_centre(&c.state))
}

fn fill_idle_fingers(scene: &Scene, step: &mut PlanStep) {
    for f in 0..3 {
        if let Some(t) = scene.hand.tip_palm_m(f, &[0.0; 3]) {
            step.fingertip_palm_m[f] = arr(&t).map(|x| x as f32);
        }
    }
}

/// The record of the plan's first step: the initial grasp at rest.
fn initial_record(mech: &Mechanics, lopts: &LocalOptions, s: &GraspState) -> StepRecord {
    let k = s.contacts.len();
    diagnostics::step_record(
        mech,
        &lopts.interval_options(mech.scene),
        &StepInput {
            t_s: 0.0,
            object_world: &s.object_world,
            palm_world: &s.palm_world,
            contacts: &s.contacts,
            motions: &vec![MotionKind::Resting; k],
            sliding_obj: &vec![None; k],
            finger_q_rad: &s.finger_q_rad,
            realisation: None,
        },
    )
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
        let tip = s
            .palm_world
            .inverse()
            .transform_point(&tip_world(mech, s, c));
        step.fingertip_palm_m[c.finger] = arr(&tip).map(|x| x as f32);
        step.finger_joints_rad[c.finger] = s.finger_q_rad[i].map(|x| x as f32);
    }
    step
}

/// Writes the plan as postcard (`path`) and JSON (`path.json`) without leaving a partial
/// file on error (everything is written to temporary files first, then renamed).
pub fn write_plan(plan: &Plan, path: &std::path::Path) -> std::io::Result<()> {
    files::write_files(&plan_files(plan, &[], path)?)
}

/// Writes `path` (postcard plan), `path.json` (plan as JSON) and `path.diag.json`
/// ([`Diagnostics`] as JSON, the input of `report::report_plan_file`), all or nothing as
/// far as the file system allows (temporary files, then renames).
pub fn write_outputs(out: &PlanOutput, path: &std::path::Path) -> std::io::Result<()> {
    let mut files = plan_files(&out.plan, &out.diagnostics.steps, path)?;
    files.push((
        crate::diagnostics::diagnostics_path(path),
        serde_json::to_vec_pretty(&out.diagnostics).map_err(std::io::Error::other)?,
    ));
    files::write_files(&files)
}

/// The plan's JSON form: the boards' plan (`header`, `steps`) and, index-aligned with
/// its steps, what a validator needs of each (`step_records`, when known).
#[derive(serde::Serialize)]
struct PlanJson<'a> {
    #[serde(flatten)]
    plan: &'a Plan,
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    step_records: &'a [StepRecord],
}

fn plan_files(
    plan: &Plan,
    step_records: &[StepRecord],
    path: &std::path::Path,
) -> std::io::Result<Vec<(std::path::PathBuf, Vec<u8>)>> {
    let bytes = plan
        .encode()
        .map_err(|e| std::io::Error::other(format!("plan encoding: {e:?}")))?;
    let json = serde_json::to_vec_pretty(&PlanJson { plan, step_records })
        .map_err(std::io::Error::other)?;
    Ok(vec![
        (path.to_path_buf(), bytes),
        (with_suffix(path, ".json"), json),
    ])
}
