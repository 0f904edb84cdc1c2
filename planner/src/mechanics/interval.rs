//! Evaluation of one planner interval: the quasi-static coupling of object motion,
//! contact kinematics, finger/arm IK, collisions and contact forces.
//!
//! Given the grasp at the start of an interval, the relative motion of every contact
//! (one entry of each row of the paper's velocity matrix V) and the object pose at the
//! end of the interval:
//!
//! 1. each contact's relative motion is integrated on the object surface (object frame;
//!    independent of how the object moves in the world);
//! 2. the object pose is interpolated on SE(3) (position linear, rotation slerp) between
//!    the start and end poses;
//! 3. the palm follows the object rigidly ([`PalmMotion::FollowObject`], the options'
//!    default), is moved with the fingers so that the rolling fingertips roll
//!    ([`PalmMotion::Coordinated`], the planner's default), stays ([`PalmMotion::Fixed`])
//!    or is interpolated to a given pose ([`PalmMotion::To`]);
//! 4. at each sample time, fingertip centre = object pose * (contact point + outward
//!    normal * tip radius); finger IK in the palm frame and PUMA IK for the palm pose give
//!    the joint angles (nearest branch to the previous sample) or a workspace error; an
//!    arm joint that would move by more than [`collision::ARM_BRANCH_JUMP_RAD`] between
//!    two samples (a branch change, or a 2 pi turn at a joint limit) is one too;
//!    collisions are checked;
//! 5. at the end pose the paper's LP (or the SOCP) gives the contact forces balancing
//!    gravity (and an optional external wrench); sliding contacts are on the cone
//!    boundary along the sliding direction; every finger's force (or only the sliding
//!    finger's) within what its joints and tendons can exert at the end configuration
//!    ([`super::finger_load`], the paper's step 3).

use super::collision::{self, Collision, CollisionModel, HandConfig, WorkspaceError};
use super::contact::{ContactEvent, ContactKinematics, ContactState, RelativeMotion, Trace};
use super::coordinated;
use super::finger_load::{self, FingerLoad};
use super::forces::{self, ForceContact, ForceError, ForceLimit, ForceOutcome, Friction, Solver};
use crate::geometry::pose::interpolate_pose;
use crate::geometry::{Mat3, Pose, Vec3};
use crate::scene::{PalmMode, Scene};

/// One finger contact of a grasp state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerContact {
    /// Finger index 0..3.
    pub finger: usize,
    /// Friction coefficient of this pair.
    pub mu: f64,
    /// Contact coordinates on object and fingertip.
    pub state: ContactState,
}

/// The configuration at a subgoal or interval boundary.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspState {
    /// Object frame in world.
    pub object_world: Pose,
    /// Palm frame in world.
    pub palm_world: Pose,
    /// Finger contacts.
    pub contacts: Vec<FingerContact>,
    /// Finger joint angles per contact (same order), rad.
    pub finger_q_rad: Vec<[f64; 3]>,
    /// Arm joint angles, rad.
    pub arm_q_rad: [f64; 6],
}

/// How the palm moves during an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PalmMotion {
    /// Rigidly with the object: `palm(t) = object(t) object(0)^-1 palm(0)`.
    FollowObject,
    /// The palm stays where it is.
    Fixed,
    /// Interpolated on SE(3) to this pose (world).
    To(Pose),
    /// Moved by the arm with the fingers so that the rolling and resting fingertips
    /// have the poses the contacts ask for and the sliding one its position (the
    /// paper's section 5; [`super::coordinated`]).
    Coordinated,
}

impl From<PalmMode> for PalmMotion {
    fn from(mode: PalmMode) -> Self {
        match mode {
            PalmMode::FollowObject => PalmMotion::FollowObject,
            PalmMode::Coordinated => PalmMotion::Coordinated,
            PalmMode::Fixed => PalmMotion::Fixed,
        }
    }
}

impl PalmMotion {
    /// The palm pose at the end of an interval from `start` that ends with the object at
    /// `object_end_world` (for [`PalmMotion::Coordinated`] the start's: the solve of
    /// each sample moves it).
    pub fn end_pose(&self, start: &GraspState, object_end_world: &Pose) -> Pose {
        match *self {
            PalmMotion::FollowObject => object_end_world
                .compose(&start.object_world.inverse())
                .compose(&start.palm_world),
            PalmMotion::Fixed | PalmMotion::Coordinated => start.palm_world,
            PalmMotion::To(p) => p,
        }
    }
}

/// Options of [`Mechanics::evaluate_interval`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalOptions {
    /// Interval duration, s (the relative velocities are per second).
    pub duration_s: f64,
    /// RK4 steps for the contact equations over the interval.
    pub rk4_steps: usize,
    /// Sample times for IK and collision checks (end included, start excluded).
    pub samples: usize,
    /// Friction model for fixed contacts.
    pub friction: Friction,
    /// Force solver.
    pub solver: Solver,
    /// Palm motion.
    pub palm: PalmMotion,
    /// Additional external wrench on the object, object frame, about its origin.
    pub external_wrench: [f64; 6],
    /// What the fingers can exert, as limits in the force LP (`None`: unlimited).
    pub finger_load: Option<FingerLoad>,
}

impl Default for IntervalOptions {
    /// 1 s, 20 RK4 steps, 4 samples, inscribed 8-sided pyramid (conservative) with the
    /// simplex, palm following the object, no external wrench, the default finger load
    /// limits.
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            rk4_steps: 20,
            samples: 4,
            friction: Friction::Inscribed(8),
            solver: Solver::Simplex,
            palm: PalmMotion::FollowObject,
            external_wrench: [0.0; 6],
            finger_load: Some(FingerLoad::default()),
        }
    }
}

/// The configuration at one sample time.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Time from the interval start, s.
    pub t_s: f64,
    /// Object frame in world.
    pub object_world: Pose,
    /// Palm frame in world.
    pub palm_world: Pose,
    /// Fingertip centres in world, per contact, m.
    pub tip_centres_world: Vec<Vec3>,
    /// Fingertip orientations in world, per contact (what rolling asks of the finger;
    /// the 3-DOF fingers only place the centre).
    pub tip_rotations_world: Vec<Mat3>,
    /// Finger joint angles per contact (`None`: unreachable).
    pub finger_q_rad: Vec<Option<[f64; 3]>>,
    /// Arm joint angles (`None`: palm pose unreachable).
    pub arm_q_rad: Option<[f64; 6]>,
    /// How the hand-arm solve ended at this sample (`None` unless the palm is
    /// [`PalmMotion::Coordinated`]).
    pub realisation: Option<RealisationStats>,
    /// Per contact: the contact kinematics' state (object- and fingertip-side
    /// coordinates, psi).
    pub contact_states: Vec<ContactState>,
    /// Per contact: the planned sliding velocity of the fingertip's material point
    /// relative to the object, object frame, m/s (`None` unless it slides).
    pub sliding_velocity_obj_m_s: Vec<Option<Vec3>>,
}

/// How the hand-arm solve ([`super::coordinated::solve`]) of one sample ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealisationStats {
    /// Largest residual row (fingertip position, or orientation times the fingertip
    /// radius), m.
    pub residual_m: f64,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
}

/// Everything the planner needs to score an interval.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalResult {
    /// The grasp at the end of the interval (joint angles of the last sample; the
    /// previous ones where unreachable).
    pub end: GraspState,
    /// Samples along the interval.
    pub samples: Vec<Sample>,
    /// Contact forces at the end pose.
    pub forces: Result<ForceOutcome, ForceError>,
    /// Colliding pairs with the sample time, s.
    pub collisions: Vec<(f64, Collision)>,
    /// Workspace violations with the sample time, s.
    pub workspace: Vec<(f64, WorkspaceError)>,
    /// Contacts stopped at sharp edges: (contact index, event).
    pub edge_events: Vec<(usize, ContactEvent)>,
}

impl IntervalResult {
    /// True if the interval satisfies every constraint: equilibrium with the friction
    /// model, no collision, every sample in the workspace, no contact stopped at an edge.
    pub fn admissible(&self) -> bool {
        matches!(self.forces, Ok(ForceOutcome::Optimal(_)))
            && self.collisions.is_empty()
            && self.workspace.is_empty()
            && self.edge_events.is_empty()
    }

    /// Why the interval is not admissible, for a person: the first violation in the
    /// order workspace (finger, arm, realisation), collision, contact stopped at an
    /// edge, forces, with its time from the interval start, s. `None` if admissible.
    pub fn first_violation(&self) -> Option<(f64, String)> {
        if let Some((t, e)) = self.workspace.first() {
            return Some((*t, e.to_string()));
        }
        if let Some((t, c)) = self.collisions.first() {
            return Some((*t, c.to_string()));
        }
        if let Some((i, ContactEvent::SharpEdge { t_s })) = self.edge_events.first() {
            let finger = self.end.contacts.get(*i).map_or(*i, |c| c.finger);
            return Some((
                *t_s,
                format!("finger {finger}: contact stopped at a sharp edge"),
            ));
        }
        let t_end = self.samples.last().map_or(0.0, |s| s.t_s);
        match &self.forces {
            Ok(ForceOutcome::Optimal(_)) => None,
            Ok(ForceOutcome::Infeasible) => Some((
                t_end,
                "no contact forces balance the load within the friction cones and the \
                 fingers' joint torque and tendon limits"
                    .into(),
            )),
            Err(e) => Some((t_end, format!("contact forces: {e}"))),
        }
    }

    /// Per contact, at the end: the planned sliding velocity of the fingertip's material
    /// point relative to the object, object frame, m/s (`None` unless it slides).
    pub fn sliding_velocity_end_obj_m_s(&self) -> &[Option<Vec3>] {
        self.samples
            .last()
            .map_or(&[], |s| s.sliding_velocity_obj_m_s.as_slice())
    }

    /// Sum of the normal forces at the end pose, if in equilibrium.
    pub fn sum_fn(&self) -> Option<f64> {
        match &self.forces {
            Ok(ForceOutcome::Optimal(s)) => Some(s.sum_fn),
            _ => None,
        }
    }
}

/// Mechanics of a scene: contact kinematics, collision model, force LP.
pub struct Mechanics<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// Contact kinematics (object shape, fingertip radius).
    pub kin: ContactKinematics,
    /// Collision model.
    pub collision: CollisionModel,
}

impl<'a> Mechanics<'a> {
    /// Builds the models of a validated scene.
    pub fn new(scene: &'a Scene) -> Self {
        Self {
            scene,
            kin: ContactKinematics::new(scene.object.shape.clone(), scene.tip_radius_m()),
            collision: CollisionModel::new(scene),
        }
    }

    /// The initial grasp of the scene.
    pub fn initial_state(&self) -> GraspState {
        GraspState {
            object_world: self.scene.object.pose_world,
            palm_world: self.scene.palm_world,
            contacts: self
                .scene
                .contacts
                .iter()
                .map(|c| FingerContact {
                    finger: c.finger,
                    mu: c.mu,
                    state: self.kin.initial_state(&c.point_m),
                })
                .collect(),
            finger_q_rad: self.scene.finger_q_rad.clone(),
            arm_q_rad: self.scene.arm_q_rad,
        }
    }

    /// Force contacts (object frame) of the given contact states; `sliding_object[i]` is
    /// the sliding direction of contact i or `None`.
    pub fn force_contacts(
        &self,
        contacts: &[FingerContact],
        sliding_object: &[Option<Vec3>],
    ) -> Result<Vec<ForceContact>, ForceError> {
        contacts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let g = self.kin.frame(&c.state);
                let fc = ForceContact::checked(i, g.p, -g.n, Some(g.x), c.mu)?;
                match sliding_object.get(i).copied().flatten() {
                    Some(d) => fc.sliding(d).map_err(|_| ForceError::BadSlide(i)),
                    None => Ok(fc),
                }
            })
            .collect()
    }

    /// Support contacts of the table (the additional contact surface) on the object at
    /// `object_world`, object frame, friction `friction.object_table`: the object's
    /// lowest points towards the table top (within `tol_m` of the lowest; vertices of a
    /// polyhedron, corners of a rounded box's inner box, 32 rim points per cylinder cap,
    /// the single support point of spheres and ellipsoids) if that lowest point lies
    /// within `tol_m` of the table plane and inside the top's extent. Empty without a
    /// table or when the object is lifted. Append them to [`Mechanics::force_contacts`]
    /// to let the table carry load in the LP.
    pub fn table_support_contacts(&self, object_world: &Pose, tol_m: f64) -> Vec<ForceContact> {
        let Some(t) = &self.scene.table else {
            return Vec::new();
        };
        // Table normal (up) and top point in the object frame.
        let inv = object_world.inverse();
        let up = inv.rot * t.pose_world.rot.column(2).into_owned();
        let top = inv.transform_point(&t.pose_world.pos_m);
        let d = -up; // direction of the table from the object
        let pts = self.scene.object.shape.support_points(&d, tol_m);
        let mut out = Vec::new();
        for p in pts {
            let gap = (p - top).dot(&up);
            let in_table = t
                .pose_world
                .inverse()
                .transform_point(&object_world.transform_point(&p));
            if gap.abs() <= tol_m
                && in_table.x.abs() <= t.half_extents_m[0]
                && in_table.y.abs() <= t.half_extents_m[1]
                && let Ok(c) =
                    ForceContact::checked(out.len(), p, up, None, self.scene.friction.object_table)
            {
                out.push(c);
            }
        }
        out
    }

    /// External wrench on the object at pose `object_world`: gravity (world) plus
    /// `extra` (object frame), about the object origin, object frame.
    pub fn load_wrench(&self, object_world: &Pose, extra: &[f64; 6]) -> [f64; 6] {
        let g_obj = object_world.rot.transpose() * self.scene.gravity_world_m_s2;
        let mut w =
            forces::gravity_wrench(self.scene.object.mass_kg, &self.scene.object.com_m, &g_obj);
        for k in 0..6 {
            w[k] += extra[k];
        }
        w
    }

    /// Evaluates one interval (see the module docs). `motions[i]` is the relative motion
    /// of `start.contacts[i]`; missing entries mean no relative motion.
    pub fn evaluate_interval(
        &self,
        start: &GraspState,
        motions: &[RelativeMotion],
        object_end_world: &Pose,
        opts: &IntervalOptions,
    ) -> IntervalResult {
        let n = start.contacts.len();
        let samples = opts.samples.max(1);
        let motion = |i: usize| motions.get(i).copied().unwrap_or(RelativeMotion::None);
        let traces: Vec<Trace> = (0..n)
            .map(|i| {
                self.kin.integrate_trace(
                    &start.contacts[i].state,
                    motion(i),
                    opts.duration_s,
                    opts.rk4_steps,
                    samples,
                )
            })
            .collect();
        let edge_events = traces
            .iter()
            .enumerate()
            .filter_map(|(i, t)| t.event.map(|e| (i, e)))
            .collect();
        let mut walk = Walk::new(start);
        let (out_samples, palm_end) =
            self.walk_samples(start, &traces, &motion, object_end_world, opts, &mut walk);
        let end_contacts: Vec<FingerContact> = (0..n)
            .map(|i| FingerContact {
                state: *traces[i].states.last().expect("samples"),
                ..start.contacts[i]
            })
            .collect();
        let sliding = out_samples
            .last()
            .map_or_else(Vec::new, |s| s.sliding_velocity_obj_m_s.clone());
        let forces = self.contact_forces(
            &end_contacts,
            &sliding,
            &walk.finger_q_rad,
            &palm_end,
            object_end_world,
            opts,
        );
        IntervalResult {
            end: GraspState {
                object_world: *object_end_world,
                palm_world: palm_end,
                contacts: end_contacts,
                finger_q_rad: walk.finger_q_rad,
                arm_q_rad: walk.arm_q_rad,
            },
            samples: out_samples,
            forces,
            collisions: walk.collisions,
            workspace: walk.workspace,
            edge_events,
        }
    }

    /// [`IntervalResult::first_violation`] of `r` (an interval evaluated with `opts`),
    /// with a missing equilibrium explained: the friction cones alone, or which fingers'
    /// joint torque and tendon limits (each alone) leave no balancing forces.
    pub fn explain_violation(
        &self,
        r: &IntervalResult,
        opts: &IntervalOptions,
    ) -> Option<(f64, String)> {
        let (t, reason) = r.first_violation()?;
        let only_forces = r.workspace.is_empty()
            && r.collisions.is_empty()
            && r.edge_events.is_empty()
            && matches!(r.forces, Ok(ForceOutcome::Infeasible));
        let (Some(load), true) = (opts.finger_load, only_forces) else {
            return Some((t, reason));
        };
        let end = &r.end;
        let sliding = r.sliding_velocity_end_obj_m_s();
        let held = |limits: &[ForceLimit]| {
            self.solve_forces(&end.contacts, sliding, limits, &end.object_world, opts)
                .is_ok_and(|o| matches!(o, ForceOutcome::Optimal(_)))
        };
        if !held(&[]) {
            return Some((
                t,
                "no contact forces balance the load within the friction cones".into(),
            ));
        }
        let limits = self.force_limits(
            &load,
            &end.contacts,
            sliding,
            &end.finger_q_rad,
            &end.palm_world,
            &end.object_world,
        );
        let binding: Vec<String> = limits
            .iter()
            .filter(|l| !held(std::slice::from_ref(*l)))
            .filter_map(|l| end.contacts.get(l.contact).map(|c| c.finger.to_string()))
            .collect();
        let who = match binding.as_slice() {
            [] => "the fingers' joint torque and tendon limits together".to_string(),
            [f] => format!("finger {f}: its joint torque and tendon limits"),
            fs => format!(
                "fingers {}: their joint torque and tendon limits",
                fs.join(", ")
            ),
        };
        Some((
            t,
            format!(
                "{who} ({} N m per joint, tensions {} to {} N) leave no contact forces that \
                 balance the load",
                load.tau_max_nm,
                self.scene.hand.tendons().params().t_min_n,
                self.scene.hand.tendons().params().t_max_n
            ),
        ))
    }

    /// The minimal contact forces (object frame) that hold the object at `object_world`
    /// under gravity and `opts.external_wrench`: the LP with `opts.friction` and the
    /// limits `opts.finger_load` puts on the fingers at `finger_q_rad` (per contact) on
    /// the palm at `palm_world`; `sliding[i]` is contact i's sliding velocity or `None`.
    pub fn contact_forces(
        &self,
        contacts: &[FingerContact],
        sliding: &[Option<Vec3>],
        finger_q_rad: &[[f64; 3]],
        palm_world: &Pose,
        object_world: &Pose,
        opts: &IntervalOptions,
    ) -> Result<ForceOutcome, ForceError> {
        let limits = opts.finger_load.map_or_else(Vec::new, |load| {
            self.force_limits(
                &load,
                contacts,
                sliding,
                finger_q_rad,
                palm_world,
                object_world,
            )
        });
        self.solve_forces(contacts, sliding, &limits, object_world, opts)
    }

    /// The force LP of [`Mechanics::contact_forces`] with the given limit rows `limits`.
    pub fn solve_forces(
        &self,
        contacts: &[FingerContact],
        sliding: &[Option<Vec3>],
        limits: &[ForceLimit],
        object_world: &Pose,
        opts: &IntervalOptions,
    ) -> Result<ForceOutcome, ForceError> {
        self.force_contacts(contacts, sliding).and_then(|fc| {
            forces::solve_limited(
                &fc,
                limits,
                &self.load_wrench(object_world, &opts.external_wrench),
                opts.friction,
                opts.solver,
            )
        })
    }

    /// The limits `load` puts on the contacts' forces with the fingers at `finger_q_rad`
    /// (per contact), the palm at `palm_world` and the object at `object_world`: every
    /// contact's, or only the sliding ones' (`sliding[i]` is `Some`).
    pub fn force_limits(
        &self,
        load: &FingerLoad,
        contacts: &[FingerContact],
        sliding: &[Option<Vec3>],
        finger_q_rad: &[[f64; 3]],
        palm_world: &Pose,
        object_world: &Pose,
    ) -> Vec<ForceLimit> {
        contacts
            .iter()
            .enumerate()
            .filter(|(i, _)| load.all_fingers || sliding.get(*i).is_some_and(|s| s.is_some()))
            .filter_map(|(i, c)| {
                let q = finger_q_rad.get(i)?;
                finger_load::force_limit(self.scene, load, i, c.finger, q, palm_world, object_world)
            })
            .collect()
    }

    /// The samples of an interval (object interpolated on SE(3), the palm as
    /// `opts.palm` moves it) and the palm at the end.
    fn walk_samples(
        &self,
        start: &GraspState,
        traces: &[Trace],
        motion: &dyn Fn(usize) -> RelativeMotion,
        object_end_world: &Pose,
        opts: &IntervalOptions,
        walk: &mut Walk,
    ) -> (Vec<Sample>, Pose) {
        let samples = opts.samples.max(1);
        let palm_end = opts.palm.end_pose(start, object_end_world);
        let coordinated = (opts.palm == PalmMotion::Coordinated)
            .then(|| Coordination::new(self, start, traces, motion));
        let out: Vec<Sample> = (1..=samples)
            .map(|k| {
                let s = k as f64 / samples as f64;
                let t_s = s * opts.duration_s;
                let obj = interpolate_pose(&start.object_world, object_end_world, s);
                let (palm, realisation) = match &coordinated {
                    Some(c) => {
                        let (palm, stats) = c.palm(self, start, traces, k, &obj, walk, t_s);
                        (palm, Some(stats))
                    }
                    None => (interpolate_pose(&start.palm_world, &palm_end, s), None),
                };
                Sample {
                    realisation,
                    ..self.sample(start, traces, motion, k, t_s, obj, palm, walk)
                }
            })
            .collect();
        let palm_end = match coordinated {
            Some(_) => out.last().map_or(palm_end, |s| s.palm_world),
            None => palm_end,
        };
        (out, palm_end)
    }

    /// Sample `k` at time `t_s` with the object at `obj` and the palm at `palm`:
    /// fingertip centres and orientations from the contact states, finger and arm IK
    /// (from the joint angles of the previous sample), collisions.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        start: &GraspState,
        traces: &[Trace],
        motion: &dyn Fn(usize) -> RelativeMotion,
        k: usize,
        t_s: f64,
        obj: Pose,
        palm: Pose,
        walk: &mut Walk,
    ) -> Sample {
        let n = start.contacts.len();
        let mut tips = Vec::with_capacity(n);
        let mut rots = Vec::with_capacity(n);
        let mut states = Vec::with_capacity(n);
        let mut fq = Vec::with_capacity(n);
        let mut cfg = HandConfig {
            palm_world: palm,
            finger_q_rad: [None; robot_model::hand::FINGERS],
            arm_q_rad: None,
        };
        for (i, trace) in traces.iter().enumerate() {
            let st = &trace.states[k];
            states.push(*st);
            let tip = obj.transform_point(&self.kin.tip_centre(st));
            tips.push(tip);
            rots.push(obj.rot * self.kin.tip_rotation(st));
            let f = start.contacts[i].finger;
            match collision::finger_ik(self.scene, &palm, f, &tip, &walk.finger_q_rad[i]) {
                Ok(q) => {
                    walk.finger_q_rad[i] = q;
                    fq.push(Some(q));
                    if f < cfg.finger_q_rad.len() {
                        cfg.finger_q_rad[f] = Some(q);
                    }
                }
                Err(e) => {
                    walk.workspace.push((t_s, e));
                    fq.push(None);
                }
            }
        }
        let arm = match collision::arm_ik(self.scene, &palm, &walk.arm_q_rad) {
            Ok(q) => {
                if let Some(e) = collision::arm_branch_jump(&walk.arm_q_rad, &q) {
                    walk.workspace.push((t_s, e));
                }
                walk.arm_q_rad = q;
                Some(q)
            }
            Err(e) => {
                walk.workspace.push((t_s, e));
                None
            }
        };
        cfg.arm_q_rad = arm;
        for c in self.collision.check(self.scene, &obj, &cfg) {
            walk.collisions.push((t_s, c));
        }
        Sample {
            t_s,
            object_world: obj,
            palm_world: palm,
            tip_centres_world: tips,
            tip_rotations_world: rots,
            finger_q_rad: fq,
            arm_q_rad: arm,
            realisation: None,
            contact_states: states,
            sliding_velocity_obj_m_s: traces
                .iter()
                .enumerate()
                .map(|(i, t)| sliding_velocity(motion(i), t, k))
                .collect(),
        }
    }
}

/// What the samples of an interval carry from one to the next: the joint angles of the
/// last reachable configuration (IK picks the branch nearest to them) and the
/// violations found so far.
struct Walk {
    finger_q_rad: Vec<[f64; 3]>,
    arm_q_rad: [f64; 6],
    palm_world: Pose,
    collisions: Vec<(f64, Collision)>,
    workspace: Vec<(f64, WorkspaceError)>,
}

impl Walk {
    fn new(start: &GraspState) -> Self {
        let mut finger_q_rad = start.finger_q_rad.clone();
        finger_q_rad.resize(start.contacts.len(), [0.0; 3]);
        Self {
            finger_q_rad,
            arm_q_rad: start.arm_q_rad,
            palm_world: start.palm_world,
            collisions: Vec::new(),
            workspace: Vec::new(),
        }
    }
}

/// The sliding velocity (object frame) at sample `k` of a contact's trace: the twist's
/// tangential velocity in the transported motion frame; `None` unless the motion slides
/// and the contact was not stopped at an edge.
fn sliding_velocity(m: RelativeMotion, trace: &Trace, k: usize) -> Option<Vec3> {
    let stopped = trace.event.is_some();
    let &(x, y) = trace.motion_frames.get(k)?;
    (m.is_sliding() && !stopped).then(|| {
        let (v, _) = m.twist();
        x * v[0] + y * v[1]
    })
}

/// The hand-arm realisation of one interval: the mounting of each fingertip on its
/// distal link (from the interval's start, where the contact states and the joints
/// are both known) and which contacts slide.
struct Coordination {
    /// Per contact: fingertip frame in the distal link's frame.
    mounting: Vec<Mat3>,
    /// Per contact: whether it slides (its orientation is free).
    sliding: Vec<bool>,
}

impl Coordination {
    fn new(
        mech: &Mechanics,
        start: &GraspState,
        traces: &[Trace],
        motion: &dyn Fn(usize) -> RelativeMotion,
    ) -> Self {
        let mounting = start
            .contacts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let tip0 = start.object_world.rot * mech.kin.tip_rotation(&traces[i].states[0]);
                let q0 = start.finger_q_rad.get(i).copied().unwrap_or([0.0; 3]);
                coordinated::mounting(mech.scene, &start.palm_world, c.finger, &q0, &tip0)
            })
            .collect();
        let sliding = (0..start.contacts.len())
            .map(|i| motion(i).is_sliding())
            .collect();
        Coordination { mounting, sliding }
    }

    /// The palm of sample `k` with the object at `obj`, and how its solve ended: the
    /// solve from the previous sample's palm and joints, which it updates. A solve that
    /// does not converge, or needs a finger outside its limits, is a workspace
    /// violation at `t_s` (the palm and joints stay where they were).
    #[allow(clippy::too_many_arguments)]
    fn palm(
        &self,
        mech: &Mechanics,
        start: &GraspState,
        traces: &[Trace],
        k: usize,
        obj: &Pose,
        walk: &mut Walk,
        t_s: f64,
    ) -> (Pose, RealisationStats) {
        let mut targets = [None; robot_model::hand::FINGERS];
        let mut q = [[0.0; 3]; robot_model::hand::FINGERS];
        for (i, c) in start.contacts.iter().enumerate() {
            let st = &traces[i].states[k];
            let rot = (!self.sliding[i])
                .then(|| obj.rot * mech.kin.tip_rotation(st) * self.mounting[i].transpose());
            targets[c.finger] = Some(coordinated::TipTarget {
                centre_world_m: obj.transform_point(&mech.kin.tip_centre(st)),
                rot_world: rot,
            });
            q[c.finger] = walk.finger_q_rad[i];
        }
        let opts = coordinated::SolveOptions::default();
        let r = coordinated::solve(mech.scene, &targets, &walk.palm_world, &q, &opts);
        let stats = RealisationStats {
            residual_m: r.residual_m,
            iterations: r.iterations,
        };
        if !r.converged(coordinated::ACCEPT_M) {
            walk.workspace.push((
                t_s,
                WorkspaceError::Realisation {
                    residual_m: r.residual_m,
                    iterations: r.iterations,
                },
            ));
            return (walk.palm_world, stats);
        }
        for c in &start.contacts {
            let finger = mech.scene.hand.finger(c.finger).expect("three fingers");
            if !finger.within_limits(&r.finger_q_rad[c.finger]) {
                walk.workspace
                    .push((t_s, WorkspaceError::FingerLimits { finger: c.finger }));
            }
        }
        walk.palm_world = r.palm_world;
        (r.palm_world, stats)
    }
}
