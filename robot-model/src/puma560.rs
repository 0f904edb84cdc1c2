//! PUMA 560 arm: standard-DH kinematics, analytic inverse kinematics and
//! recursive Newton-Euler dynamics with optional drive (motor inertia, friction) terms.
//!
//! Frames: the **base frame** is the frame the arm is mounted in (gravity is given in it);
//! [`Puma560::base`] is the pose of DH frame 0 in the base frame, DH frame `i` is attached
//! to link `i` (standard DH), the **flange** is DH frame 6, and [`Puma560::tool`] is the
//! pose of the tool frame in the flange frame. All results are in the base frame unless
//! the name says otherwise. Joint vectors are `[f64; 6]` in radians (`q_rad`), rad/s,
//! rad/s^2; torques in N m.

use crate::limits::ARM_JOINT_LIMITS;
use crate::pose::{Mat3, Pose, Vec3, wrap_pi};
use core::f64::consts::PI;
use nalgebra::{SMatrix, SVector};

/// Number of joints.
pub const N: usize = 6;
/// A joint-space vector (angles rad, rates rad/s, accelerations rad/s^2 or torques N m).
pub type Joints = [f64; N];
/// 6x6 matrix (Jacobian, mass matrix).
pub type Mat6 = SMatrix<f64, 6, 6>;
/// Maximum number of IK solutions returned: 8 geometric branches, each possibly twice
/// because the q6 range (+-4.64 rad) is wider than 2 pi (q6 and q6 - 2 pi both valid).
pub const MAX_IK_SOLUTIONS: usize = 16;

/// One row of the standard Denavit-Hartenberg table:
/// `A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)` with `theta = q + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhLink {
    /// Link offset along z_{i-1}, metres.
    pub d_m: f64,
    /// Link length along x_i, metres.
    pub a_m: f64,
    /// Link twist about x_i, radians.
    pub alpha_rad: f64,
    /// Joint angle offset added to q, radians.
    pub offset_rad: f64,
}

/// Mass properties of one link, in the link's own DH frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkDynamics {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass in DH frame i, metres.
    pub com_m: [f64; 3],
    /// Principal inertia (Ixx, Iyy, Izz) about the COM, axes of frame i, kg m^2.
    pub inertia_kgm2: [f64; 3],
}

/// Drive (motor + gearbox) parameters of one joint, **motor side** as in the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    /// Motor rotor inertia, kg m^2 (motor side).
    pub jm_kgm2: f64,
    /// Gear ratio G: motor angle = G * joint angle (the sign gives the motor direction).
    pub gear_ratio: f64,
    /// Viscous friction, N m s/rad (motor side).
    pub b_nms_per_rad: f64,
    /// Coulomb friction for positive joint velocity, N m (motor side, >= 0).
    pub tc_pos_nm: f64,
    /// Coulomb friction for negative joint velocity, N m (motor side, <= 0).
    pub tc_neg_nm: f64,
}

/// Which drive terms to add to the rigid-body model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveTerms {
    /// Add the reflected motor inertia `Jm G^2` (link side) on each joint.
    pub motor_inertia: bool,
    /// Add viscous `B G^2 qd` and Coulomb `|G| Tc(sign qd)` friction (link side).
    pub friction: bool,
}

impl DriveTerms {
    /// Rigid body only.
    pub const RIGID: DriveTerms = DriveTerms {
        motor_inertia: false,
        friction: false,
    };
    /// Rigid body plus motor inertia and friction.
    pub const FULL: DriveTerms = DriveTerms {
        motor_inertia: true,
        friction: true,
    };
}

/// The PUMA 560 model: DH table, link dynamics, drives, limits, base/tool transforms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Puma560 {
    /// Standard DH rows for joints 1..6.
    pub dh: [DhLink; N],
    /// Link mass properties for links 1..6.
    pub links: [LinkDynamics; N],
    /// Drive parameters for joints 1..6.
    pub drives: [DriveParams; N],
    /// Lower joint limits, rad.
    pub q_min_rad: Joints,
    /// Upper joint limits, rad.
    pub q_max_rad: Joints,
    /// Pose of DH frame 0 in the base frame (identity by default).
    pub base: Pose,
    /// Pose of the tool frame in the flange (DH frame 6) frame (identity by default).
    pub tool: Pose,
    /// Gravity acceleration in the base frame, m/s^2 (default (0, 0, -9.81)).
    pub gravity_base_mps2: Vec3,
}

impl Default for Puma560 {
    fn default() -> Self {
        Self::standard()
    }
}

/// Poses of all DH frames and the tool, all in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFrames {
    /// `link[0]` = DH frame 0 (= base transform), `link[i]` = DH frame i (i = 1..6, 6 = flange).
    pub link: [Pose; N + 1],
    /// Tool frame.
    pub tool: Pose,
}

/// The radii of the PUMA 560's link bodies as capsules ([`Puma560::link_capsules`]),
/// m: column (link 1), upper arm (link 2), forearm (link 3). Our estimates, sized to
/// enclose the arm's proportions (no datasheet gives them): a column about 0.16 m
/// across, an upper arm about 0.14 m deep, a forearm about 0.09 m across.
pub const LINK_CAPSULE_RADII_M: [f64; 3] = [0.08, 0.07, 0.045];

/// A link body: the points within `radius_m` of the segment `a_m`-`b_m` (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkCapsule {
    /// Segment start, base frame, m.
    pub a_m: Vec3,
    /// Segment end, base frame, m.
    pub b_m: Vec3,
    /// Radius, m.
    pub radius_m: f64,
}

/// Shoulder branch of the IK, defined by the horizontal reach
/// `u = a2 c2 + a3 c23 - d4 s23` of the wrist centre along x1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shoulder {
    /// `u >= 0`: the shoulder offset d3 lies to the right of the reach direction (q = 0 is Right).
    Right,
    /// `u < 0`: reaching "over the shoulder".
    Left,
}

/// Elbow branch: position of the elbow relative to the shoulder-wrist line in the arm plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elbow {
    /// Elbow above the shoulder-wrist line.
    Up,
    /// Elbow below the shoulder-wrist line (q = 0 is Down).
    Down,
}

/// Wrist branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrist {
    /// q5 >= 0 (before limits/aliasing).
    NoFlip,
    /// q5 < 0: (q4 + pi, -q5, q6 + pi).
    Flip,
}

/// The branch an IK solution belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Branch {
    /// Shoulder branch.
    pub shoulder: Shoulder,
    /// Elbow branch.
    pub elbow: Elbow,
    /// Wrist branch.
    pub wrist: Wrist,
}

/// One inverse-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles, rad, within the joint limits.
    pub q_rad: Joints,
    /// Branch it came from.
    pub branch: Branch,
    /// True at the wrist singularity (sin q5 ~ 0): q4 is set to the hint passed to
    /// [`Puma560::ik`] (wrapped to the limits) and q6 absorbs the rest of the rotation;
    /// the Flip branch is then omitted (it is the same one-parameter family).
    pub wrist_singular: bool,
}

/// Fixed-capacity list of IK solutions (no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    items: [IkSolution; MAX_IK_SOLUTIONS],
    len: usize,
}

impl IkSolutions {
    const EMPTY: IkSolution = IkSolution {
        q_rad: [0.0; N],
        branch: Branch {
            shoulder: Shoulder::Right,
            elbow: Elbow::Down,
            wrist: Wrist::NoFlip,
        },
        wrist_singular: false,
    };

    fn new() -> Self {
        Self {
            items: [Self::EMPTY; MAX_IK_SOLUTIONS],
            len: 0,
        }
    }

    fn push_unique(&mut self, s: IkSolution) {
        let dup = self.as_slice().iter().any(|o| {
            o.q_rad
                .iter()
                .zip(s.q_rad.iter())
                .all(|(a, b)| libm::fabs(a - b) < 1e-9)
        });
        if !dup && self.len < MAX_IK_SOLUTIONS {
            self.items[self.len] = s;
            self.len += 1;
        }
    }

    /// The solutions as a slice.
    pub fn as_slice(&self) -> &[IkSolution] {
        &self.items[..self.len]
    }

    /// Number of solutions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if there is no solution (never returned by `ik`, which errors instead).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Iterator over the solutions.
    pub fn iter(&self) -> core::slice::Iter<'_, IkSolution> {
        self.as_slice().iter()
    }
}

/// Why a pose has no IK solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkError {
    /// Pose contains NaN/inf or the rotation is not orthonormal.
    InvalidPose,
    /// The wrist centre lies inside the cylinder of radius d3 about the z0 axis
    /// (the shoulder offset cannot be placed): `radius_m` is its distance from z0.
    InsideShoulderCylinder {
        /// Horizontal distance of the wrist centre from the z0 axis, metres.
        radius_m: f64,
    },
    /// The wrist centre is farther from (or closer to) the shoulder than the arm can reach.
    OutOfReach {
        /// Distance from the shoulder (joint 2 axis point) to the wrist centre in the arm plane, m.
        distance_m: f64,
        /// Minimum reachable distance, m.
        min_m: f64,
        /// Maximum reachable distance, m.
        max_m: f64,
    },
    /// Geometric solutions exist but none lies within the joint limits.
    JointLimits {
        /// Number of geometric branches found (all outside the limits).
        branches: usize,
    },
}

impl core::fmt::Display for IkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            IkError::InvalidPose => write!(f, "invalid pose (non-finite or not a rotation)"),
            IkError::InsideShoulderCylinder { radius_m } => write!(
                f,
                "wrist centre {radius_m:.6} m from the z0 axis, inside the shoulder-offset cylinder"
            ),
            IkError::OutOfReach {
                distance_m,
                min_m,
                max_m,
            } => write!(
                f,
                "wrist centre out of reach: distance {distance_m:.6} m not in [{min_m:.6}, {max_m:.6}] m"
            ),
            IkError::JointLimits { branches } => {
                write!(
                    f,
                    "{branches} geometric branches, none within the joint limits"
                )
            }
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for IkError {}

/// Why forward dynamics failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DynamicsError {
    /// An input is NaN or infinite.
    NonFinite,
    /// The mass matrix is not positive definite (Cholesky failed).
    MassMatrixNotPositiveDefinite,
}

impl core::fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DynamicsError::NonFinite => write!(f, "non-finite input"),
            DynamicsError::MassMatrixNotPositiveDefinite => {
                write!(f, "mass matrix is not positive definite")
            }
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for DynamicsError {}

fn dh_transform(l: &DhLink, q_rad: f64) -> Pose {
    let (st, ct) = libm::sincos(q_rad + l.offset_rad);
    let (sa, ca) = libm::sincos(l.alpha_rad);
    Pose::new(
        Mat3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
        Vec3::new(l.a_m * ct, l.a_m * st, l.d_m),
    )
}

impl Puma560 {
    /// The parameters of `puma560.md` (Corke's `DH.Puma560`), identity base and tool,
    /// gravity (0, 0, -9.81) m/s^2.
    pub fn standard() -> Self {
        let h = PI / 2.0;
        let dh = |d_m, a_m, alpha_rad| DhLink {
            d_m,
            a_m,
            alpha_rad,
            offset_rad: 0.0,
        };
        let link = |mass_kg, com_m, inertia_kgm2| LinkDynamics {
            mass_kg,
            com_m,
            inertia_kgm2,
        };
        let drive = |jm_kgm2, gear_ratio, b_nms_per_rad, tc_pos_nm, tc_neg_nm| DriveParams {
            jm_kgm2,
            gear_ratio,
            b_nms_per_rad,
            tc_pos_nm,
            tc_neg_nm,
        };
        Self {
            dh: [
                dh(0.67183, 0.0, h),
                dh(0.0, 0.4318, 0.0),
                dh(0.15005, 0.0203, -h),
                dh(0.4318, 0.0, h),
                dh(0.0, 0.0, -h),
                dh(0.0, 0.0, 0.0),
            ],
            links: [
                link(0.0, [0.0, 0.0, 0.0], [0.0, 0.35, 0.0]),
                link(17.4, [-0.3638, 0.006, 0.2275], [0.13, 0.524, 0.539]),
                link(4.8, [-0.0203, -0.0141, 0.070], [0.066, 0.086, 0.0125]),
                link(0.82, [0.0, 0.019, 0.0], [0.0018, 0.0013, 0.0018]),
                link(0.34, [0.0, 0.0, 0.0], [0.0003, 0.0004, 0.0003]),
                link(0.09, [0.0, 0.0, 0.032], [0.00015, 0.00015, 0.00004]),
            ],
            drives: [
                drive(2.0e-4, -62.6111, 1.48e-3, 0.395, -0.435),
                drive(2.0e-4, 107.815, 8.17e-4, 0.126, -0.071),
                drive(2.0e-4, -53.7063, 1.38e-3, 0.132, -0.105),
                drive(3.3e-5, 76.0364, 7.12e-5, 0.0112, -0.0169),
                drive(3.3e-5, 71.923, 8.26e-5, 0.00926, -0.0145),
                drive(3.3e-5, 76.686, 3.67e-5, 0.00396, -0.0105),
            ],
            q_min_rad: ARM_JOINT_LIMITS.map(|l| l.min_rad),
            q_max_rad: ARM_JOINT_LIMITS.map(|l| l.max_rad),
            base: Pose::IDENTITY,
            tool: Pose::IDENTITY,
            gravity_base_mps2: Vec3::new(0.0, 0.0, -9.81),
        }
    }

    /// True if every joint angle is finite and within `[q_min_rad, q_max_rad]`.
    pub fn within_limits(&self, q_rad: &Joints) -> bool {
        (0..N).all(|i| q_rad[i] >= self.q_min_rad[i] && q_rad[i] <= self.q_max_rad[i])
    }

    /// Poses of DH frames 0..6 and of the tool, in the base frame.
    pub fn frames(&self, q_rad: &Joints) -> ArmFrames {
        let mut link = [self.base; N + 1];
        for i in 0..N {
            link[i + 1] = link[i].compose(&dh_transform(&self.dh[i], q_rad[i]));
        }
        ArmFrames {
            link,
            tool: link[N].compose(&self.tool),
        }
    }

    /// The bodies of links 1..=3 as capsules at `q_rad` (radii
    /// [`LINK_CAPSULE_RADII_M`]), base frame, along the DH geometry: the column from DH
    /// frame 0 up to the shoulder (frame 1); the upper arm beside it, offset by `d3`
    /// along the shoulder axis, from the shoulder to the elbow (frame 2); the forearm
    /// from the elbow towards the wrist centre (frame 4), ending its radius short of it
    /// so that its cap reaches the wrist centre and not beyond. The wrist (links 4..6)
    /// lies within the tool's body and is not among them.
    pub fn link_capsules(&self, q_rad: &Joints) -> [LinkCapsule; 3] {
        let fr = self.frames(q_rad);
        let offset = |i: usize| fr.link[i].rot.column(2) * self.dh[2].d_m;
        let elbow = fr.link[2].pos_m + offset(2);
        let wrist = fr.link[4].pos_m;
        let [r1, r2, r3] = LINK_CAPSULE_RADII_M;
        let forearm = wrist - elbow;
        let forearm_end =
            elbow + forearm * ((forearm.norm() - r3).max(0.0) / forearm.norm().max(1e-12));
        [
            LinkCapsule {
                a_m: fr.link[0].pos_m,
                b_m: fr.link[1].pos_m,
                radius_m: r1,
            },
            LinkCapsule {
                a_m: fr.link[1].pos_m + offset(1),
                b_m: elbow,
                radius_m: r2,
            },
            LinkCapsule {
                a_m: elbow,
                b_m: forearm_end,
                radius_m: r3,
            },
        ]
    }

    /// The smallest distance of any joint to its limits at `q_rad`, rad (negative
    /// outside them).
    pub fn limit_margin_rad(&self, q_rad: &Joints) -> f64 {
        (0..N)
            .map(|i| (q_rad[i] - self.q_min_rad[i]).min(self.q_max_rad[i] - q_rad[i]))
            .fold(f64::INFINITY, f64::min)
    }

    /// How far `q_rad` is from the arm's singular configurations, rad: the smaller of
    /// the wrist's distance from `q5 = 0` (mod pi: joint 4 and 6 axes aligned) and the
    /// elbow's from stretched or folded (`tan q3 = -d4 / a3`: the wrist centre at its
    /// farthest or nearest from the shoulder).
    pub fn singularity_margin_rad(&self, q_rad: &Joints) -> f64 {
        let from_line = |angle_rad: f64| {
            let a = libm::fabs(wrap_pi(angle_rad));
            a.min(PI - a)
        };
        let stretched = libm::atan2(-self.dh[3].d_m, self.dh[2].a_m);
        from_line(q_rad[4]).min(from_line(q_rad[2] - stretched))
    }

    /// The smaller of [`Puma560::limit_margin_rad`] and
    /// [`Puma560::singularity_margin_rad`]: how much room a branch has, rad.
    pub fn margin_rad(&self, q_rad: &Joints) -> f64 {
        self.limit_margin_rad(q_rad)
            .min(self.singularity_margin_rad(q_rad))
    }

    /// Follows the tool poses `tool_path` (base frame) from the joints `q_start`, taking
    /// at every pose the IK solution nearest the previous joints (largest joint change
    /// smallest), and returns the smallest [`Puma560::margin_rad`] (to the joint limits
    /// and the singularities) along the way; `None` if the branch is lost: a pose
    /// without an IK solution, or one whose nearest solution moves a joint by more than
    /// `max_step_rad`.
    pub fn follow(&self, q_start: &Joints, tool_path: &[Pose], max_step_rad: f64) -> Option<f64> {
        let mut q = *q_start;
        let mut margin = self.margin_rad(&q);
        for pose in tool_path {
            let sols = self.ik(pose, q[3]).ok()?;
            let step = |s: &Joints| (0..N).map(|i| (s[i] - q[i]).abs()).fold(0.0, f64::max);
            let next = sols
                .iter()
                .map(|s| s.q_rad)
                .min_by(|a, b| step(a).total_cmp(&step(b)))?;
            if step(&next) > max_step_rad {
                return None;
            }
            q = next;
            margin = margin.min(self.margin_rad(&q));
        }
        Some(margin)
    }

    /// Forward kinematics: pose of the tool frame in the base frame.
    pub fn fk(&self, q_rad: &Joints) -> Pose {
        self.frames(q_rad).tool
    }

    /// Geometric Jacobian of the tool-frame origin, base frame, rows
    /// `[v_x v_y v_z w_x w_y w_z]` (linear over angular): `[v; w] = J qd`.
    pub fn jacobian(&self, q_rad: &Joints) -> Mat6 {
        let fr = self.frames(q_rad);
        let p_e = fr.tool.pos_m;
        let mut j = Mat6::zeros();
        for i in 0..N {
            let z = fr.link[i].rot.column(2).into_owned();
            let lin = z.cross(&(p_e - fr.link[i].pos_m));
            for r in 0..3 {
                j[(r, i)] = lin[r];
                j[(r + 3, i)] = z[r];
            }
        }
        j
    }

    /// Wraps `angle_rad` by multiples of 2 pi into the limits of joint `i`, calling
    /// `f` for every alias that lies within them.
    fn for_each_alias(&self, i: usize, angle_rad: f64, mut f: impl FnMut(f64)) {
        let base = wrap_pi(angle_rad);
        for k in -2..=2 {
            let a = base + 2.0 * PI * k as f64;
            if a >= self.q_min_rad[i] && a <= self.q_max_rad[i] {
                f(a);
            }
        }
    }

    /// Analytic inverse kinematics: every solution within the joint limits for a tool
    /// pose given in the base frame.
    ///
    /// Assumes the PUMA structure of the DH table (a1 = d2 = 0, spherical wrist with
    /// d5 = d6 = a4 = a5 = a6 = 0, twists +-pi/2 as in the standard table); the lengths and
    /// offsets may be changed. `q4_hint_rad` is used for q4 at the wrist singularity
    /// (sin q5 = 0; pass the current q4, or 0). Solutions are deduplicated (1e-9 rad).
    pub fn ik(&self, tool_base: &Pose, q4_hint_rad: f64) -> Result<IkSolutions, IkError> {
        if tool_base
            .rot
            .iter()
            .chain(tool_base.pos_m.iter())
            .any(|v| !v.is_finite())
            || (tool_base.rot.transpose() * tool_base.rot - Mat3::identity()).amax() > 1e-6
        {
            return Err(IkError::InvalidPose);
        }
        // Flange pose in DH frame 0.
        let t06 = self
            .base
            .inverse()
            .compose(tool_base)
            .compose(&self.tool.inverse());
        let [l1, l2, l3, _, _, _] = self.dh;
        let d1 = l1.d_m;
        let a2 = l2.a_m;
        let d3 = l3.d_m;
        let a3 = l3.a_m;
        let d4 = self.dh[3].d_m;
        let px = t06.pos_m.x;
        let py = t06.pos_m.y;
        let v = t06.pos_m.z - d1;
        let r2 = px * px + py * py;
        if r2 < d3 * d3 - 1e-15 {
            return Err(IkError::InsideShoulderCylinder {
                radius_m: libm::sqrt(r2),
            });
        }
        let u_abs = libm::sqrt((r2 - d3 * d3).max(0.0));
        let l_fore = libm::hypot(a3, d4);
        let phi = libm::atan2(d4, a3);
        let dist2 = u_abs * u_abs + v * v;
        let cos_beta = (dist2 - a2 * a2 - l_fore * l_fore) / (2.0 * a2 * l_fore);
        if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&cos_beta) {
            return Err(IkError::OutOfReach {
                distance_m: libm::sqrt(dist2),
                min_m: libm::fabs(a2 - l_fore),
                max_m: a2 + l_fore,
            });
        }
        let beta_abs = libm::acos(cos_beta.clamp(-1.0, 1.0));
        let off: [f64; N] = core::array::from_fn(|i| self.dh[i].offset_rad);

        let mut out = IkSolutions::new();
        let mut branches = 0usize;
        for shoulder in [Shoulder::Right, Shoulder::Left] {
            let u = match shoulder {
                Shoulder::Right => u_abs,
                Shoulder::Left => -u_abs,
            };
            let th1 = libm::atan2(u * py + d3 * px, u * px - d3 * py);
            for beta in [beta_abs, -beta_abs] {
                let elbow = if u * libm::sin(beta) < 0.0 {
                    Elbow::Up
                } else {
                    Elbow::Down
                };
                let th3 = beta - phi;
                let th2 = libm::atan2(v, u)
                    - libm::atan2(l_fore * libm::sin(beta), a2 + l_fore * libm::cos(beta));
                // Rotation of frame 3 in frame 0 from the first three joints.
                let mut t03 = Pose::IDENTITY;
                for (i, th) in [th1, th2, th3].iter().enumerate() {
                    t03 = t03.compose(&dh_transform(&self.dh[i], th - off[i]));
                }
                let r36 = t03.rot.transpose() * t06.rot;
                // R36 = Rz(th4) Ry(-th5) Rz(th6) for twists (+pi/2, -pi/2, 0).
                let s5 = libm::hypot(r36[(0, 2)], r36[(1, 2)]);
                let c5 = r36[(2, 2)];
                let mut wrists: [(Wrist, [f64; 3]); 2] = [(Wrist::NoFlip, [0.0; 3]); 2];
                let singular = s5 < 1e-10;
                let n_wrist;
                if singular {
                    let th4 = q4_hint_rad + off[3];
                    let (th5, th6) = if c5 > 0.0 {
                        (0.0, libm::atan2(r36[(1, 0)], r36[(0, 0)]) - th4)
                    } else {
                        (PI, th4 - libm::atan2(-r36[(0, 1)], r36[(1, 1)]))
                    };
                    wrists[0] = (Wrist::NoFlip, [th4, th5, th6]);
                    n_wrist = 1;
                } else {
                    let th5 = libm::atan2(s5, c5);
                    let th4 = libm::atan2(-r36[(1, 2)], -r36[(0, 2)]);
                    let th6 = libm::atan2(-r36[(2, 1)], r36[(2, 0)]);
                    wrists[0] = (Wrist::NoFlip, [th4, th5, th6]);
                    wrists[1] = (Wrist::Flip, [th4 + PI, -th5, th6 + PI]);
                    n_wrist = 2;
                }
                for (wrist, w) in wrists.iter().take(n_wrist) {
                    branches += 1;
                    let th = [th1, th2, th3, w[0], w[1], w[2]];
                    let branch = Branch {
                        shoulder,
                        elbow,
                        wrist: *wrist,
                    };
                    self.push_aliases(&th, &off, branch, singular, &mut out);
                }
            }
        }
        if out.is_empty() {
            Err(IkError::JointLimits { branches })
        } else {
            Ok(out)
        }
    }

    fn push_aliases(
        &self,
        th: &[f64; N],
        off: &[f64; N],
        branch: Branch,
        singular: bool,
        out: &mut IkSolutions,
    ) {
        // Candidate values per joint (at most 5 aliases each).
        let mut cand = [[0.0f64; 5]; N];
        let mut ncand = [0usize; N];
        for i in 0..N {
            self.for_each_alias(i, th[i] - off[i], |a| {
                if ncand[i] < 5 {
                    cand[i][ncand[i]] = a;
                    ncand[i] += 1;
                }
            });
            if ncand[i] == 0 {
                return;
            }
        }
        let mut idx = [0usize; N];
        loop {
            let q: Joints = core::array::from_fn(|i| cand[i][idx[i]]);
            out.push_unique(IkSolution {
                q_rad: q,
                branch,
                wrist_singular: singular,
            });
            // Odometer increment.
            let mut k = 0;
            loop {
                idx[k] += 1;
                if idx[k] < ncand[k] {
                    break;
                }
                idx[k] = 0;
                k += 1;
                if k == N {
                    return;
                }
            }
        }
    }

    /// Recursive Newton-Euler with an explicit gravity vector (base frame, m/s^2) and
    /// rigid body only. Everything is computed in the base frame.
    fn rne_rigid(&self, q_rad: &Joints, qd: &Joints, qdd: &Joints, gravity: &Vec3) -> Joints {
        let fr = self.frames(q_rad);
        let mut w = [Vec3::zeros(); N];
        let mut wd = [Vec3::zeros(); N];
        let mut com = [Vec3::zeros(); N];
        let mut acc_com = [Vec3::zeros(); N];
        // Forward recursion: angular velocity/acceleration of each link, linear
        // acceleration of each frame origin (gravity as a base acceleration).
        let mut w_prev = Vec3::zeros();
        let mut wd_prev = Vec3::zeros();
        let mut a_prev = -gravity;
        for i in 0..N {
            let z = fr.link[i].rot.column(2).into_owned();
            let wi = w_prev + z * qd[i];
            let wdi = wd_prev + z * qdd[i] + w_prev.cross(&(z * qd[i]));
            let r = fr.link[i + 1].pos_m - fr.link[i].pos_m;
            let ai = a_prev + wdi.cross(&r) + wi.cross(&wi.cross(&r));
            let rc = fr.link[i + 1].rot * Vec3::from(self.links[i].com_m);
            com[i] = fr.link[i + 1].pos_m + rc;
            acc_com[i] = ai + wdi.cross(&rc) + wi.cross(&wi.cross(&rc));
            w[i] = wi;
            wd[i] = wdi;
            w_prev = wi;
            wd_prev = wdi;
            a_prev = ai;
        }
        // Backward recursion: force/moment exerted by link i-1 on link i at o_{i-1}.
        let mut tau = [0.0; N];
        let mut f_next = Vec3::zeros();
        let mut n_next = Vec3::zeros();
        for i in (0..N).rev() {
            let l = &self.links[i];
            let r_link = fr.link[i + 1].rot;
            let inertia =
                r_link * Mat3::from_diagonal(&Vec3::from(l.inertia_kgm2)) * r_link.transpose();
            let fi = acc_com[i] * l.mass_kg + f_next;
            let ni = inertia * wd[i]
                + w[i].cross(&(inertia * w[i]))
                + n_next
                + (com[i] - fr.link[i].pos_m).cross(&fi)
                + (fr.link[i + 1].pos_m - com[i]).cross(&f_next);
            tau[i] = ni.dot(&fr.link[i].rot.column(2));
            f_next = fi;
            n_next = ni;
        }
        tau
    }

    /// Link-side friction torque (N m) the drives must overcome at joint rate `qd`
    /// (rad/s): viscous `B G^2 qd` plus Coulomb `|G| Tc+` for `qd > 0`, `|G| Tc-` for
    /// `qd < 0`, 0 at rest. See the crate docs for how the motor-side table is referred
    /// to the link side.
    pub fn friction_torque(&self, qd: &Joints) -> Joints {
        core::array::from_fn(|i| {
            let d = &self.drives[i];
            let g = d.gear_ratio;
            let coulomb = if qd[i] > 0.0 {
                d.tc_pos_nm
            } else if qd[i] < 0.0 {
                d.tc_neg_nm
            } else {
                0.0
            };
            d.b_nms_per_rad * g * g * qd[i] + libm::fabs(g) * coulomb
        })
    }

    /// Reflected motor inertia on each joint, link side, `Jm G^2` (kg m^2).
    pub fn motor_inertia_link_side(&self) -> Joints {
        core::array::from_fn(|i| {
            let g = self.drives[i].gear_ratio;
            self.drives[i].jm_kgm2 * g * g
        })
    }

    /// Inverse dynamics (recursive Newton-Euler): joint torques (N m, link side) for
    /// `q_rad`, `qd` (rad/s), `qdd` (rad/s^2), gravity [`Puma560::gravity_base_mps2`],
    /// plus the selected drive terms.
    pub fn inverse_dynamics(
        &self,
        q_rad: &Joints,
        qd: &Joints,
        qdd: &Joints,
        drive: DriveTerms,
    ) -> Joints {
        let mut tau = self.rne_rigid(q_rad, qd, qdd, &self.gravity_base_mps2);
        if drive.motor_inertia {
            let jm = self.motor_inertia_link_side();
            for i in 0..N {
                tau[i] += jm[i] * qdd[i];
            }
        }
        if drive.friction {
            let tf = self.friction_torque(qd);
            for i in 0..N {
                tau[i] += tf[i];
            }
        }
        tau
    }

    /// Gravity torque g(q), N m: RNE with zero rates and accelerations.
    pub fn gravity_torque(&self, q_rad: &Joints) -> Joints {
        self.rne_rigid(q_rad, &[0.0; N], &[0.0; N], &self.gravity_base_mps2)
    }

    /// Coriolis and centripetal torque C(q, qd) qd, N m: RNE with zero gravity and qdd.
    pub fn coriolis_torque(&self, q_rad: &Joints, qd: &Joints) -> Joints {
        self.rne_rigid(q_rad, qd, &[0.0; N], &Vec3::zeros())
    }

    /// Joint-space mass matrix M(q), kg m^2, by N RNE calls with unit accelerations
    /// (zero gravity and rates); `motor_inertia` adds `Jm G^2` on the diagonal.
    pub fn mass_matrix(&self, q_rad: &Joints, motor_inertia: bool) -> Mat6 {
        let mut m = Mat6::zeros();
        let jm = self.motor_inertia_link_side();
        for j in 0..N {
            let mut e = [0.0; N];
            e[j] = 1.0;
            let col = self.rne_rigid(q_rad, &[0.0; N], &e, &Vec3::zeros());
            for i in 0..N {
                m[(i, j)] = col[i];
            }
            if motor_inertia {
                m[(j, j)] += jm[j];
            }
        }
        m
    }

    /// Forward dynamics: `qdd = M^-1 (tau - C qd - g - friction)` (rad/s^2) by Cholesky of
    /// the fixed-size mass matrix; `drive` selects motor inertia and friction.
    pub fn forward_dynamics(
        &self,
        q_rad: &Joints,
        qd: &Joints,
        tau_nm: &Joints,
        drive: DriveTerms,
    ) -> Result<Joints, DynamicsError> {
        if q_rad.iter().chain(qd).chain(tau_nm).any(|v| !v.is_finite()) {
            return Err(DynamicsError::NonFinite);
        }
        // tau - (C qd + g + friction) = M qdd: the bias is RNE with qdd = 0.
        let bias = self.inverse_dynamics(
            q_rad,
            qd,
            &[0.0; N],
            DriveTerms {
                motor_inertia: false,
                friction: drive.friction,
            },
        );
        let m = self.mass_matrix(q_rad, drive.motor_inertia);
        let rhs = SVector::<f64, N>::from_fn(|i, _| tau_nm[i] - bias[i]);
        let chol = m
            .cholesky()
            .ok_or(DynamicsError::MassMatrixNotPositiveDefinite)?;
        let qdd = chol.solve(&rhs);
        Ok(core::array::from_fn(|i| qdd[i]))
    }
}
