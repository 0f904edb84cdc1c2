//! The global planner: A* over the object's quantized configuration space among static
//! obstacles, producing the subgoals for the local planner (paper, section 3).
//!
//! ## Lattice
//! A configuration is the object pose in the world frame, on the grid
//! `p = p_start + step_m * (i, j, k)`, `R = R_start * Rz(c s) * Ry(b s) * Rx(a s)` with
//! `s = step_rad` and integers `i, j, k, a, b, c` (intrinsic z-y-x angles relative to the
//! start orientation, so the start is a lattice node); the angles wrap at a full turn,
//! so `step_rad` must divide 2 pi and the rotation lattice is finite.
//! A move changes one of the six integers by one: a translation of `step_m` along a
//! world axis or a rotation step about one of the three intrinsic axes.
//!
//! ## Metric and heuristic
//! `d(a, b) = |p_a - p_b| + rot_weight_m * angle(R_a^T R_b)`: a metric on SE(3) (the
//! geodesic angle is a metric on SO(3)). An edge costs exactly `d` of its endpoints, so
//! `h(x) = d(x, goal)` is admissible and consistent (triangle inequality) and A*
//! returns a shortest lattice path.
//!
//! ## Goal
//! The goal is reached at a lattice node within half a step of the goal pose in both
//! position and angle, if the motion from there to the goal is free; the exact goal
//! then takes that node's place.
//!
//! ## Shortcut and subgoals
//! A lattice path is a staircase of axis moves. It is shortcut greedily: from each
//! corner the object moves in a straight line (linear position, slerp) to the farthest
//! following node reachable free of collisions, checked at least as densely as a
//! lattice edge. By the triangle inequality the shortcut path is never longer in the
//! metric. Subgoals cut each straight leg every `max_subgoal_moves` lattice moves
//! (a straight lattice run keeps its nodes; a shortcut leg is cut into equal pieces),
//! so the local planner gets segments of bounded length.

//! ## Poses
//! Start, goal, the free-space queries ([`FreeSpace`]) and the plan are [`Pose`]s
//! (rotation matrices), as everywhere in the crate. Inside, a lattice node keeps its
//! orientation as a unit quaternion: the lattice orientations are quaternion products
//! (`R_start Rz Ry Rx` above), the edges quaternion slerps and the metric's angle the
//! quaternions' angle; a node becomes a `Pose` when the world is asked about it and when
//! the plan is returned. The plan's poses, and so the plans built on them, depend on
//! this order of evaluation.
//!
//! ## The scene's free space
//! [`SceneSpace`]: the palm pose is within the arm's reach and the object carried by
//! the hand (palm following the object, fingers at the initial grasp) and the arm's
//! links at that palm collide with nothing; [`global_plan`] plans a scene with it.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use nalgebra::UnitQuaternion;

use crate::geometry::pose::{from_quaternion, quaternion};
use crate::geometry::{Pose, Vec3};

mod scene_space;
pub use scene_space::{ArmStart, OBSTACLE_CLEARANCE_M, SceneSpace, global_options, global_plan};

/// A lattice node's pose: the object in the world frame with its orientation as a unit
/// quaternion. The lattice's orientations are quaternion products and its edges
/// quaternion slerps; a [`Pose`] (rotation matrix) is made of a node only where the
/// world is asked about it ([`FreeSpace::is_free`]) and for the plan's output.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LatticePose {
    /// Object origin in the world frame, metres.
    pos_m: Vec3,
    /// Object orientation in the world frame.
    rot: UnitQuaternion<f64>,
}

impl LatticePose {
    /// The quaternion form of an object pose.
    fn of(pose_world: &Pose) -> Self {
        Self {
            pos_m: pose_world.pos_m,
            rot: quaternion(pose_world),
        }
    }

    /// The rotation-matrix form.
    fn pose(&self) -> Pose {
        from_quaternion(&self.rot, self.pos_m)
    }

    /// Pose at fraction `s` in [0, 1] from `self` to `other` (linear position, slerp).
    fn interpolate(&self, other: &LatticePose, s: f64) -> LatticePose {
        LatticePose {
            pos_m: self.pos_m.lerp(&other.pos_m, s),
            rot: self.rot.slerp(&other.rot, s),
        }
    }

    /// Rotation angle between the two orientations, radians.
    fn angle_to(&self, other: &LatticePose) -> f64 {
        self.rot.angle_to(&other.rot)
    }

    /// The planner metric (see the module docs).
    fn distance(&self, other: &LatticePose, rot_weight_m: f64) -> f64 {
        (self.pos_m - other.pos_m).norm() + rot_weight_m * self.angle_to(other)
    }
}

/// Which object poses are free of collisions.
pub trait FreeSpace {
    /// Whether the object at `object_world` collides with nothing.
    fn is_free(&self, object_world: &Pose) -> bool;
}

/// Whether the straight motion from `a` to `b` (linear position, slerp) is free: checked
/// at `samples` interpolated poses, both ends included.
fn motion_free(space: &impl FreeSpace, a: &LatticePose, b: &LatticePose, samples: usize) -> bool {
    let n = samples.max(2);
    (0..n).all(|i| space.is_free(&a.interpolate(b, i as f64 / (n - 1) as f64).pose()))
}

/// Whether the straight motion of the object from `a_world` to `b_world` is free, as the
/// planner checks its edges (`samples` poses, both ends included).
pub fn motion_is_free(
    space: &impl FreeSpace,
    a_world: &Pose,
    b_world: &Pose,
    samples: usize,
) -> bool {
    motion_free(
        space,
        &LatticePose::of(a_world),
        &LatticePose::of(b_world),
        samples,
    )
}

/// Lattice and search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlobalOptions {
    /// Translation step, metres.
    pub step_m: f64,
    /// Rotation step, radians.
    pub step_rad: f64,
    /// Weight of rotation in the metric, metres per radian.
    pub rot_weight_m: f64,
    /// Lower corner of the allowed region of object positions, world frame.
    pub bounds_min_m: Vec3,
    /// Upper corner of the allowed region of object positions, world frame.
    pub bounds_max_m: Vec3,
    /// Poses checked along every edge.
    pub edge_samples: usize,
    /// Search gives up after expanding this many nodes.
    pub max_expansions: usize,
    /// Longest run of equal moves merged into one subgoal.
    pub max_subgoal_moves: usize,
    /// Shortcut the lattice path where the free space allows (see [`GlobalPlan`]).
    pub shortcut: bool,
}

impl Default for GlobalOptions {
    fn default() -> Self {
        GlobalOptions {
            step_m: 0.01,
            step_rad: 15f64.to_radians(),
            rot_weight_m: 0.1,
            bounds_min_m: Vec3::new(-1.0, -1.0, 0.0),
            bounds_max_m: Vec3::new(1.0, 1.0, 1.5),
            edge_samples: 4,
            max_expansions: 200_000,
            max_subgoal_moves: 4,
            shortcut: true,
        }
    }
}

/// Why no path was found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GlobalError {
    /// Start collides.
    #[error("the start pose collides with an obstacle")]
    StartInCollision,
    /// Goal collides.
    #[error("the goal pose collides with an obstacle")]
    GoalInCollision,
    /// Start or goal outside the allowed region.
    #[error("{0} pose outside the planning bounds")]
    OutOfBounds(&'static str),
    /// The reachable lattice holds no path.
    #[error("no collision-free path exists on the lattice ({expanded} nodes explored)")]
    NoPath {
        /// Nodes expanded before the frontier ran empty.
        expanded: usize,
    },
    /// The search budget ran out.
    #[error("search budget of {0} expansions exhausted")]
    BudgetExhausted(usize),
    /// Bad options.
    #[error("invalid global planner options: {0}")]
    BadOptions(&'static str),
}

/// A global plan, object poses in the world frame: the lattice path found by the
/// search, shortcut where the free space allows ([`GlobalOptions::shortcut`]) and cut
/// into subgoals at most [`GlobalOptions::max_subgoal_moves`] lattice moves apart.
#[derive(Clone, Debug)]
pub struct GlobalPlan {
    /// The start followed by the subgoals: the straight legs the object moves along.
    pub path: Vec<Pose>,
    /// Subgoals for the local planner (start excluded, goal included).
    pub subgoals: Vec<Pose>,
    /// Path length in the planner's metric.
    pub cost: f64,
    /// Nodes expanded.
    pub expanded: usize,
}

/// Lattice indices: position steps and intrinsic z-y-x rotation steps.
type Key = ([i64; 3], [i64; 3]);

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    node: usize,
}

impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties broken towards larger g (deeper nodes).
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Planner metric between two object poses (see the module docs).
pub fn distance(a_world: &Pose, b_world: &Pose, rot_weight_m: f64) -> f64 {
    LatticePose::of(a_world).distance(&LatticePose::of(b_world), rot_weight_m)
}

/// Plans the object from `start_world` to `goal_world` on the lattice around the start.
pub fn plan(
    start_world: &Pose,
    goal_world: &Pose,
    space: &impl FreeSpace,
    options: &GlobalOptions,
) -> Result<GlobalPlan, GlobalError> {
    let (start, goal) = (&LatticePose::of(start_world), &LatticePose::of(goal_world));
    let lattice = Lattice::new(start, options)?;
    if !lattice.inside(&start.pos_m) {
        return Err(GlobalError::OutOfBounds("start"));
    }
    if !lattice.inside(&goal.pos_m) {
        return Err(GlobalError::OutOfBounds("goal"));
    }
    if !space.is_free(&start.pose()) {
        return Err(GlobalError::StartInCollision);
    }
    if !space.is_free(&goal.pose()) {
        return Err(GlobalError::GoalInCollision);
    }
    let w = options.rot_weight_m;
    let mut tree = Tree::new(start, start.distance(goal, w));
    let mut expanded = 0;
    while let Some(Open { g, node, .. }) = tree.open.pop() {
        let here = tree.poses[node];
        if tree
            .best_g
            .get(&tree.keys[node])
            .is_some_and(|&bg| bg < g - 1e-12)
        {
            continue; // stale entry
        }
        if lattice.reached(&here, goal) && motion_free(space, &here, goal, options.edge_samples) {
            return Ok(finish(node, goal, &tree, expanded, space, options));
        }
        expanded += 1;
        if expanded > options.max_expansions {
            return Err(GlobalError::BudgetExhausted(options.max_expansions));
        }
        for kind in 0..12 {
            let Some((k, next)) = lattice.neighbour(tree.keys[node], &here, kind) else {
                continue;
            };
            let ng = g + here.distance(&next, w);
            if tree.best_g.get(&k).is_some_and(|&bg| bg <= ng + 1e-12) {
                continue;
            }
            if !motion_free(space, &here, &next, options.edge_samples) {
                continue;
            }
            tree.add(next, k, (node, kind), ng, ng + next.distance(goal, w));
        }
    }
    Err(GlobalError::NoPath { expanded })
}

/// The lattice around the start pose (see the module docs).
struct Lattice<'a> {
    start: &'a LatticePose,
    options: &'a GlobalOptions,
    /// Rotation steps per full turn.
    steps_per_turn: i64,
}

impl<'a> Lattice<'a> {
    /// Checks the options: positive steps, a non-negative rotation weight, a rotation
    /// step dividing the full turn.
    fn new(start: &'a LatticePose, options: &'a GlobalOptions) -> Result<Self, GlobalError> {
        if !(options.step_m > 0.0 && options.step_rad > 0.0 && options.rot_weight_m >= 0.0) {
            return Err(GlobalError::BadOptions(
                "steps must be positive, rotation weight non-negative",
            ));
        }
        let turns = std::f64::consts::TAU / options.step_rad;
        let steps_per_turn = turns.round() as i64;
        if (turns - steps_per_turn as f64).abs() > 1e-6 || steps_per_turn < 2 {
            return Err(GlobalError::BadOptions(
                "the rotation step must divide a full turn",
            ));
        }
        Ok(Self {
            start,
            options,
            steps_per_turn,
        })
    }

    /// The position lies within the bounds.
    fn inside(&self, p: &Vec3) -> bool {
        let o = self.options;
        (0..3).all(|i| p[i] >= o.bounds_min_m[i] - 1e-12 && p[i] <= o.bounds_max_m[i] + 1e-12)
    }

    /// The orientation of the rotation indices `e`: `R_start Rz Ry Rx`.
    fn orientation(&self, e: &[i64; 3]) -> UnitQuaternion<f64> {
        let s = self.options.step_rad;
        self.start.rot
            * UnitQuaternion::from_axis_angle(&Vec3::z_axis(), e[2] as f64 * s)
            * UnitQuaternion::from_axis_angle(&Vec3::y_axis(), e[1] as f64 * s)
            * UnitQuaternion::from_axis_angle(&Vec3::x_axis(), e[0] as f64 * s)
    }

    /// The node reached from `key` (at pose `here`) by move `kind` (0..6: a translation
    /// step, -/+ along x, y, z; 6..12: a rotation step about the intrinsic x, y, z axis),
    /// if inside the bounds.
    fn neighbour(&self, key: Key, here: &LatticePose, kind: usize) -> Option<(Key, LatticePose)> {
        let (mut grid, mut euler) = key;
        let step = if kind.is_multiple_of(2) { 1 } else { -1 };
        let axis = (kind / 2) % 3;
        if kind < 6 {
            grid[axis] += step;
        } else {
            euler[axis] = (euler[axis] + step).rem_euclid(self.steps_per_turn);
        }
        let pos_m = self.start.pos_m
            + Vec3::new(grid[0] as f64, grid[1] as f64, grid[2] as f64) * self.options.step_m;
        if !self.inside(&pos_m) {
            return None;
        }
        let rot = if kind < 6 {
            here.rot
        } else {
            self.orientation(&euler)
        };
        Some(((grid, euler), LatticePose { pos_m, rot }))
    }

    /// The node is within half a step of the goal in position and angle.
    fn reached(&self, p: &LatticePose, goal: &LatticePose) -> bool {
        (p.pos_m - goal.pos_m).norm() <= self.options.step_m / 2.0 + 1e-12
            && p.angle_to(goal) <= self.options.step_rad / 2.0 + 1e-9
    }
}

/// The A* search tree: per node its pose, lattice indices, parent and the move that led
/// to it; the best cost of every key reached; the open list.
struct Tree {
    poses: Vec<LatticePose>,
    keys: Vec<Key>,
    parents: Vec<Option<(usize, usize)>>,
    best_g: HashMap<Key, f64>,
    open: BinaryHeap<Open>,
}

impl Tree {
    /// The start node at the lattice origin with heuristic `h0`.
    fn new(start: &LatticePose, h0: f64) -> Self {
        let mut tree = Self {
            poses: vec![*start],
            keys: vec![([0; 3], [0; 3])],
            parents: vec![None],
            best_g: HashMap::new(),
            open: BinaryHeap::new(),
        };
        tree.best_g.insert(tree.keys[0], 0.0);
        tree.open.push(Open {
            f: h0,
            g: 0.0,
            node: 0,
        });
        tree
    }

    /// A node reached with cost `g` (estimate `f`) from `parent` by a move.
    fn add(&mut self, pose: LatticePose, key: Key, parent: (usize, usize), g: f64, f: f64) {
        let id = self.poses.len();
        self.poses.push(pose);
        self.keys.push(key);
        self.parents.push(Some(parent));
        self.best_g.insert(key, g);
        self.open.push(Open { f, g, node: id });
    }
}

/// The path to the lattice node `last` (reached within half a step of `goal`) made into
/// the plan: the exact goal takes the last node's place, the path is shortcut
/// ([`shortcut`]) and cut into subgoals ([`cut`]).
fn finish(
    last: usize,
    goal: &LatticePose,
    tree: &Tree,
    expanded: usize,
    space: &impl FreeSpace,
    options: &GlobalOptions,
) -> GlobalPlan {
    // Node chain from the start to the last lattice node, with the kind of move that
    // led to each node (`None` for the start).
    let mut chain = vec![last];
    while let Some((parent, _)) = tree.parents[*chain.last().expect("non-empty")] {
        chain.push(parent);
    }
    chain.reverse();
    let mut kinds: Vec<Option<usize>> = chain
        .iter()
        .map(|&id| tree.parents[id].map(|(_, k)| k))
        .collect();
    let mut nodes: Vec<LatticePose> = chain.iter().map(|&id| tree.poses[id]).collect();
    // The last lattice node lies within half a step of the goal and the motion between
    // both is free: the exact goal takes its place, or follows the start if that is
    // the last node.
    if nodes.len() > 1 {
        *nodes.last_mut().expect("non-empty") = *goal;
    } else {
        nodes.push(*goal);
        kinds.push(None);
    }
    let corners = if options.shortcut {
        shortcut(&nodes, &kinds, space, options)
    } else {
        run_ends(&kinds)
    };
    let mut path = vec![nodes[0]];
    let mut from = 0;
    for &to in &corners {
        path.extend(cut(&nodes, &kinds, from, to, options));
        from = to;
    }
    let w = options.rot_weight_m;
    let cost = path.windows(2).map(|p| p[0].distance(&p[1], w)).sum();
    let subgoals = path[1..].iter().map(LatticePose::pose).collect();
    GlobalPlan {
        path: path.iter().map(LatticePose::pose).collect(),
        subgoals,
        cost,
        expanded,
    }
}

/// Whether the path's nodes `from..=to` are one straight lattice run (every move of the
/// same kind).
fn one_run(kinds: &[Option<usize>], from: usize, to: usize) -> bool {
    kinds[from + 1..=to].windows(2).all(|k| k[0] == k[1])
}

/// The ends of the path's straight lattice runs, indices into the nodes (the start
/// excluded, the last node included).
fn run_ends(kinds: &[Option<usize>]) -> Vec<usize> {
    (1..kinds.len())
        .filter(|&i| kinds.get(i + 1).is_none_or(|next| *next != kinds[i]))
        .collect()
}

/// The corners of the shortcut path, indices into `nodes` (the start excluded, the last
/// node included): from each corner, the object moves in a straight line (linear
/// position, slerp) to the farthest following node it can reach free of collisions,
/// checked at least as densely as the lattice edges. A lattice path is a staircase of
/// axis moves; the shortcut path cuts its corners where the free space allows, so it is
/// never longer in the planner's metric (triangle inequality) and has fewer, straighter
/// segments.
fn shortcut(
    nodes: &[LatticePose],
    kinds: &[Option<usize>],
    space: &impl FreeSpace,
    options: &GlobalOptions,
) -> Vec<usize> {
    let mut corners = Vec::new();
    let mut from = 0;
    while from + 1 < nodes.len() {
        let mut to = from + 1;
        // A straight lattice run was checked edge by edge by the search.
        while to + 1 < nodes.len()
            && (one_run(kinds, from, to + 1)
                || motion_free(
                    space,
                    &nodes[from],
                    &nodes[to + 1],
                    leg_samples(&nodes[from], &nodes[to + 1], options),
                ))
        {
            to += 1;
        }
        corners.push(to);
        from = to;
    }
    corners
}

/// Lattice moves the straight motion from `a` to `b` spans: its translation in
/// position steps plus its rotation in rotation steps.
fn leg_moves(a: &LatticePose, b: &LatticePose, options: &GlobalOptions) -> f64 {
    (a.pos_m - b.pos_m).norm() / options.step_m + a.angle_to(b) / options.step_rad
}

/// Poses checked along the straight motion from `a` to `b`: as many per lattice move as
/// on an edge.
fn leg_samples(a: &LatticePose, b: &LatticePose, options: &GlobalOptions) -> usize {
    let per_move = options.edge_samples.max(2) - 1;
    (leg_moves(a, b, options).ceil() as usize).max(1) * per_move + 1
}

/// The subgoals of the leg from node `from` to node `to` (`from` excluded, `to`
/// included), each at most `max_subgoal_moves` lattice moves from the previous: a
/// straight lattice run keeps its nodes (runs of `max_subgoal_moves`, the rest last), a
/// shortcut leg is cut into equal pieces.
fn cut(
    nodes: &[LatticePose],
    kinds: &[Option<usize>],
    from: usize,
    to: usize,
    options: &GlobalOptions,
) -> Vec<LatticePose> {
    let max_moves = options.max_subgoal_moves.max(1);
    if one_run(kinds, from, to) {
        let mut out: Vec<LatticePose> = (from + max_moves..to)
            .step_by(max_moves)
            .map(|i| nodes[i])
            .collect();
        out.push(nodes[to]);
        return out;
    }
    let (a, b) = (&nodes[from], &nodes[to]);
    let pieces = (leg_moves(a, b, options) / max_moves as f64 - 1e-9)
        .ceil()
        .max(1.0) as usize;
    (1..pieces)
        .map(|k| a.interpolate(b, k as f64 / pieces as f64))
        .chain(std::iter::once(*b))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose::rotation_angle;

    /// Free space made of spheres: the object is a sphere of `object_radius_m` around its
    /// origin; obstacles are spheres and the table a half space `z <= table_z_m`.
    #[derive(Clone, Debug)]
    pub struct SphereWorld {
        /// Object bounding radius, metres.
        pub object_radius_m: f64,
        /// Obstacle centres and radii, world frame, metres.
        pub obstacles: Vec<(Vec3, f64)>,
        /// Table surface height, metres (`None`: no table).
        pub table_z_m: Option<f64>,
    }

    impl FreeSpace for SphereWorld {
        fn is_free(&self, pose: &Pose) -> bool {
            let r = self.object_radius_m;
            self.table_z_m.is_none_or(|z| pose.pos_m.z - r >= z)
                && self
                    .obstacles
                    .iter()
                    .all(|(c, rc)| (pose.pos_m - c).norm() >= r + rc)
        }
    }

    fn at(x: f64, y: f64, z: f64) -> Pose {
        Pose::translation(Vec3::new(x, y, z))
    }

    fn open_world() -> SphereWorld {
        SphereWorld {
            object_radius_m: 0.03,
            obstacles: vec![],
            table_z_m: Some(0.0),
        }
    }

    #[test]
    fn straight_line_in_free_space_is_optimal() {
        let o = GlobalOptions::default();
        let p = plan(&at(0.0, 0.0, 0.3), &at(0.1, 0.0, 0.3), &open_world(), &o).unwrap();
        assert!((p.cost - 0.1).abs() < 1e-9, "{}", p.cost);
        // Ten equal moves, merged in runs of four: 4 + 4 + 2, on the lattice nodes.
        assert_eq!(
            p.subgoals,
            [at(0.04, 0.0, 0.3), at(0.08, 0.0, 0.3), at(0.1, 0.0, 0.3)]
        );
        assert_eq!(p.path.len(), 4);
    }

    #[test]
    fn lattice_path_has_the_manhattan_length_the_shortcut_the_straight_one() {
        // Lattice moves are axis aligned: the shortest lattice path has the L1 length.
        let lattice = GlobalOptions {
            shortcut: false,
            ..GlobalOptions::default()
        };
        let (start, goal) = (at(0.0, 0.0, 0.3), at(0.05, 0.03, 0.32));
        let p = plan(&start, &goal, &open_world(), &lattice).unwrap();
        assert!((p.cost - 0.10).abs() < 1e-9, "{}", p.cost);
        for w in p.path.windows(2) {
            let d = w[1].pos_m - w[0].pos_m;
            assert_eq!(d.iter().filter(|x| x.abs() > 1e-12).count(), 1, "{d:?}");
        }
        // In free space the shortcut is the straight line, cut into equal pieces of at
        // most four moves: |(5, 3, 2)| = 6.2 moves, two pieces.
        let p = plan(&start, &goal, &open_world(), &GlobalOptions::default()).unwrap();
        let straight = (goal.pos_m - start.pos_m).norm();
        assert!((p.cost - straight).abs() < 1e-12, "{}", p.cost);
        assert_eq!(p.subgoals.len(), 2);
        assert!((p.subgoals[0].pos_m - (start.pos_m + goal.pos_m) / 2.0).norm() < 1e-12);
        assert_eq!(p.subgoals[1], goal);
    }

    #[test]
    fn rotation_goal_uses_rotation_moves() {
        let o = GlobalOptions::default();
        let goal = from_quaternion(
            &UnitQuaternion::from_axis_angle(&Vec3::z_axis(), 90f64.to_radians()),
            Vec3::new(0.0, 0.0, 0.3),
        );
        let p = plan(&at(0.0, 0.0, 0.3), &goal, &open_world(), &o).unwrap();
        // Six 15-degree steps about z, merged 4 + 2.
        assert_eq!(p.subgoals.len(), 2);
        let first = rotation_angle(&at(0.0, 0.0, 0.3), &p.subgoals[0]);
        assert!((first - 60f64.to_radians()).abs() < 1e-9, "{first}");
        assert!((p.cost - o.rot_weight_m * std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(rotation_angle(p.path.last().unwrap(), &goal) < 1e-9);
    }

    #[test]
    fn path_goes_around_an_obstacle_and_stays_free() {
        let mut world = open_world();
        world.obstacles.push((Vec3::new(0.1, 0.0, 0.3), 0.04));
        let start = at(0.0, 0.0, 0.3);
        let goal = at(0.2, 0.0, 0.3);
        let lattice = GlobalOptions {
            shortcut: false,
            ..GlobalOptions::default()
        };
        let stairs = plan(&start, &goal, &world, &lattice).unwrap();
        let p = plan(&start, &goal, &world, &GlobalOptions::default()).unwrap();
        // The sphere of 0.03 m must pass the obstacle of 0.04 m at 0.07 m from its
        // centre: the shortest way in the plane is two tangents and an arc, at least
        // the two straight lines to (0.1, 0.07), 2 * |(0.1, 0.07)| = 0.244 m.
        let bound = 2.0 * (0.1f64.hypot(0.07));
        assert!(p.cost >= bound, "{} < {bound}", p.cost);
        assert!(p.cost < stairs.cost - 0.05, "{} vs {}", p.cost, stairs.cost);
        for w in p.path.windows(2) {
            assert!(motion_is_free(&world, &w[0], &w[1], 100));
        }
    }

    #[test]
    fn blocked_goal_and_walled_in_start_are_reported() {
        let mut world = open_world();
        world.obstacles.push((Vec3::new(0.2, 0.0, 0.3), 0.05));
        let o = GlobalOptions::default();
        assert_eq!(
            plan(&at(0.0, 0.0, 0.3), &at(0.2, 0.0, 0.3), &world, &o).unwrap_err(),
            GlobalError::GoalInCollision
        );
        // A goal above the bounds.
        assert_eq!(
            plan(&at(0.0, 0.0, 0.3), &at(0.0, 0.0, 2.0), &world, &o).unwrap_err(),
            GlobalError::OutOfBounds("goal")
        );
        // Start inside a closed shell of overlapping spheres: no path out.
        let centre = Vec3::new(0.0, 0.0, 0.3);
        let mut shell = open_world();
        shell.object_radius_m = 0.005;
        for dx in -2i32..=2 {
            for dy in -2i32..=2 {
                for dz in -2i32..=2 {
                    if dx.abs().max(dy.abs()).max(dz.abs()) == 2 {
                        let offset = Vec3::new(dx as f64, dy as f64, dz as f64) * 0.02;
                        shell.obstacles.push((centre + offset, 0.012));
                    }
                }
            }
        }
        let coarse = GlobalOptions {
            step_rad: std::f64::consts::PI,
            ..o
        };
        let err = plan(&at(0.0, 0.0, 0.3), &at(0.0, 0.0, 0.6), &shell, &coarse).unwrap_err();
        assert!(matches!(err, GlobalError::NoPath { .. }), "{err:?}");
    }
}
