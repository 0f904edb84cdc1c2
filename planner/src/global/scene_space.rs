//! The scene's free space for the global planner ([`SceneSpace`]) and the scene's
//! global plan on the arm branch with the most room ([`global_plan`]).

use super::{
    FreeSpace, GlobalError, GlobalOptions, GlobalPlan, LatticePose, leg_samples, motion_free, plan,
};
use crate::geometry::{Pose, Vec3};
use crate::mechanics::arm_branch;
use crate::mechanics::collision::{
    Collision, CollisionModel, HandConfig, SINGULARITY_MARGIN_RAD, WorkspaceError,
    nearest_arm_solution,
};
use crate::scene::Scene;
use robot_model::puma560::{Branch, IkError};

/// The clearance the global path keeps from the obstacles, m: the local planner's hand
/// and arm move differently from the carried hand the global planner checks (the palm
/// solved with the fingers, the contacts re-placed), by a few millimetres.
pub const OBSTACLE_CLEARANCE_M: f64 = 0.005;

/// Free space of the object for the global planner: the object, carried with the hand
/// (palm following the object, fingers at the initial grasp joints), must not collide
/// with the table or come within [`OBSTACLE_CLEARANCE_M`] of an obstacle (nor may the
/// hand or the arm's links), and the palm pose must have a PUMA IK solution on the
/// branch the arm starts on (shoulder, elbow, wrist), at least
/// [`SINGULARITY_MARGIN_RAD`] from the singularities (the one nearest the
/// initial arm joints, whose links are checked): a global path never asks the arm to
/// change branch or pass through a singularity.
pub struct SceneSpace<'a> {
    scene: &'a Scene,
    model: CollisionModel,
    hand: HandConfig,
    /// The arm's joints at the start.
    arm_start_q_rad: [f64; 6],
    /// The IK branch of the initial arm joints, and whether the start keeps the
    /// singularity margin (if it does not, the margin is not asked for elsewhere).
    branch: Option<Branch>,
    keep_singularity_margin: bool,
}

impl<'a> SceneSpace<'a> {
    /// Free space of `scene` with the hand in the initial grasp and the arm starting at
    /// the scene's arm joints.
    pub fn new(scene: &'a Scene) -> Self {
        Self::with_arm_start(scene, scene.arm_q_rad)
    }

    /// Free space of `scene` with the hand in the initial grasp and the arm starting at
    /// `arm_start_q_rad` (an IK solution of the initial palm pose): its branch is the
    /// one the arm must keep.
    pub fn with_arm_start(scene: &'a Scene, arm_start_q_rad: [f64; 6]) -> Self {
        let mut fq = [None; robot_model::hand::FINGERS];
        for (c, q) in scene.contacts.iter().zip(&scene.finger_q_rad) {
            if c.finger < fq.len() {
                fq[c.finger] = Some(*q);
            }
        }
        let mut model = CollisionModel::new(scene);
        model.obstacle_clearance_m = OBSTACLE_CLEARANCE_M;
        let tool = scene.arm_base_world.inverse().compose(&scene.palm_world);
        let branch = scene
            .arm
            .ik(&tool, arm_start_q_rad[3])
            .ok()
            .and_then(|sols| nearest_arm_solution(sols.iter(), &arm_start_q_rad).map(|s| s.branch));
        Self {
            scene,
            model,
            hand: HandConfig {
                palm_world: scene.palm_world,
                finger_q_rad: fq,
                arm_q_rad: None,
            },
            arm_start_q_rad,
            branch,
            keep_singularity_margin: scene.arm.singularity_margin_rad(&arm_start_q_rad)
                >= SINGULARITY_MARGIN_RAD,
        }
    }

    /// The arm joints for the palm at `palm_world`: of the IK solutions on the start
    /// branch, the one nearest the initial arm joints; it must keep
    /// [`SINGULARITY_MARGIN_RAD`] from the singularities (if the start does).
    fn arm_on_branch(&self, palm_world: &Pose) -> Result<[f64; 6], WorkspaceError> {
        let scene = self.scene;
        let tool = scene.arm_base_world.inverse().compose(palm_world);
        let sols = scene
            .arm
            .ik(&tool, self.arm_start_q_rad[3])
            .map_err(WorkspaceError::Arm)?;
        let on_branch = |s: &&robot_model::puma560::IkSolution| {
            // At the wrist singularity the wrist flags are not defined.
            self.branch.is_none_or(|start| {
                s.branch.shoulder == start.shoulder
                    && s.branch.elbow == start.elbow
                    && (s.wrist_singular || s.branch.wrist == start.wrist)
            })
        };
        let q = match nearest_arm_solution(sols.iter().filter(on_branch), &self.arm_start_q_rad) {
            Some(s) => s.q_rad,
            // `ik` answers at least one solution, so only a start branch leaves none.
            None => {
                return Err(self.branch.map_or(
                    WorkspaceError::Arm(IkError::JointLimits { branches: 0 }),
                    WorkspaceError::OffBranch,
                ));
            }
        };
        let margin_rad = scene.arm.singularity_margin_rad(&q);
        if self.keep_singularity_margin && margin_rad < SINGULARITY_MARGIN_RAD {
            return Err(WorkspaceError::NearSingular { margin_rad });
        }
        Ok(q)
    }

    /// Palm pose carried with the object at `object_world`.
    pub fn palm_at(&self, object_world: &Pose) -> Pose {
        object_world
            .compose(&self.scene.object.pose_world.inverse())
            .compose(&self.scene.palm_world)
    }
}

impl SceneSpace<'_> {
    /// Why the object at `object_world` is not free, for a person (`None` if free): out
    /// of the arm's reach, or the first colliding pair.
    pub fn blocked(&self, object_world: &Pose) -> Option<String> {
        match self.collisions(object_world) {
            Ok(c) => c.first().map(ToString::to_string),
            Err(e) => Some(e.to_string()),
        }
    }

    /// The colliding pairs with the object at `object_world`, carried hand and arm on
    /// the IK solution nearest the initial arm joints; the reach failure if none.
    fn collisions(&self, object_world: &Pose) -> Result<Vec<Collision>, WorkspaceError> {
        let palm = self.palm_at(object_world);
        let arm_q_rad = self.arm_on_branch(&palm)?;
        let hand = HandConfig {
            palm_world: palm,
            arm_q_rad: Some(arm_q_rad),
            ..self.hand
        };
        Ok(self.model.check(self.scene, object_world, &hand))
    }
}

impl FreeSpace for SceneSpace<'_> {
    fn is_free(&self, object_world: &Pose) -> bool {
        self.collisions(object_world).is_ok_and(|c| c.is_empty())
    }
}

/// Where the arm starts for a scene's global plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmStart {
    /// The arm's joints at the start, rad: an IK solution of the initial palm pose,
    /// whose branch the path was planned on.
    pub q_rad: [f64; 6],
    /// The room the arm keeps following the path on that branch, rad
    /// ([`arm_branch::room_along`]; `None` if it loses the branch between two checks of
    /// the free space, which the local planner then refuses).
    pub room_rad: Option<f64>,
}

/// The scene's global plan: A* from the object's start to its goal pose in the scene's
/// free space ([`SceneSpace`]), with `options` or else [`global_options`], on the arm
/// branch with the most room along its path.
///
/// Every IK solution of the initial palm pose is a candidate start; each gets its own
/// search on its branch, and the room it keeps along its path decides
/// ([`arm_branch::most_room`]). A candidate whose room at the start is already below
/// the best found is skipped: the room along a path is never more than at its start.
/// If no candidate has a path, the error is that of the scene's own start.
pub fn global_plan(
    scene: &Scene,
    options: Option<GlobalOptions>,
) -> Result<(GlobalPlan, ArmStart), GlobalError> {
    let options = options.unwrap_or_else(|| global_options(scene));
    let search = |q: [f64; 6]| {
        plan(
            &scene.object.pose_world,
            &scene.object.goal_world,
            &SceneSpace::with_arm_start(scene, q),
            &options,
        )
    };
    let room = |q: &[f64; 6], p: &GlobalPlan| {
        let tools =
            arm_branch::carried_tool_path(&scene.arm_base_world, &scene.palm_world, &p.path);
        arm_branch::room_along(&scene.arm, q, &tools)
    };
    let mut found = Vec::new();
    let own_error = match search(scene.arm_q_rad) {
        Ok(p) => {
            let r = room(&scene.arm_q_rad, &p);
            found.push((p, scene.arm_q_rad, r));
            None
        }
        Err(e) => Some(e),
    };
    let tool = scene.arm_base_world.inverse().compose(&scene.palm_world);
    let mut others: Vec<[f64; 6]> = scene
        .arm
        .ik(&tool, scene.arm_q_rad[3])
        .map(|sols| sols.iter().map(|s| s.q_rad).collect())
        .unwrap_or_default();
    others.retain(|q| q != &scene.arm_q_rad);
    others.sort_by(|a, b| scene.arm.margin_rad(b).total_cmp(&scene.arm.margin_rad(a)));
    for q in others {
        let best = found
            .iter()
            .filter_map(|f| f.2)
            .fold(f64::NEG_INFINITY, f64::max);
        if scene.arm.margin_rad(&q) < best - arm_branch::ROOM_TIE_RAD {
            break;
        }
        // A path already found that is free on this branch too (the wrist-flipped
        // twin of a branch usually shares its free space) is a path on it: no new
        // search.
        let space = SceneSpace::with_arm_start(scene, q);
        let shared = found
            .iter()
            .find(|f| path_is_free(&space, &f.0.path, &options))
            .map(|f| f.0.clone());
        if let Some(p) = shared.or_else(|| search(q).ok()) {
            let r = room(&q, &p);
            found.push((p, q, r));
        }
    }
    let rooms: Vec<([f64; 6], f64)> = found.iter().filter_map(|f| Some((f.1, f.2?))).collect();
    let chosen = arm_branch::most_room(&rooms)
        .and_then(|i| found.iter().position(|f| f.1 == rooms[i].0))
        .unwrap_or(0);
    if found.is_empty() {
        return Err(own_error.unwrap_or(GlobalError::NoPath { expanded: 0 }));
    }
    let (plan, q_rad, room_rad) = found.swap_remove(chosen);
    Ok((plan, ArmStart { q_rad, room_rad }))
}

/// Whether the object can move along the polyline `path` in `space`, every leg
/// checked as densely as the planner checks a shortcut.
fn path_is_free(space: &impl FreeSpace, path: &[Pose], options: &GlobalOptions) -> bool {
    path.windows(2).all(|leg| {
        let (a, b) = (LatticePose::of(&leg[0]), LatticePose::of(&leg[1]));
        motion_free(space, &a, &b, leg_samples(&a, &b, options))
    })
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
