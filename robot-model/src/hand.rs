//! TUB-PC three-fingered hand: palm, finger kinematics (FK, Jacobian, closed-form IK).
//!
//! Frames (see the crate docs for the sketch):
//! * **palm frame** P: origin at the arm's tool frame (flange), z out of the palm face,
//!   identical to the PUMA tool frame;
//! * **finger base frame** F_i: origin on the palm at radius `palm_radius_m` and angle
//!   `120 deg * i` about z_P; x_F radial outward, z_F = z_P, y_F = z_F x x_F.
//!
//! Finger chain in F (`q = [q1, q2, q3]` rad, all actuated, plus the manual slide `s`):
//! slide `s` along x_F, then joint 1 (abduction) about +x_F, link 1 (`l1`) along the
//! rotated z axis `z' = Rx(q1) z_F`, joint 2 and joint 3 (flexion, parallel axes
//! `-Rx(q1) y_F`, positive = bending towards the palm centre), links `l2`, `l3`; the
//! fingertip sphere centre is at the end of link 3. In F:
//!
//! ```text
//! h = l1 + l2 cos q2 + l3 cos(q2+q3)
//! p = ( s - l2 sin q2 - l3 sin(q2+q3),  -sin q1 * h,  cos q1 * h )
//! ```

use crate::limits::FINGER_JOINT_LIMITS;
use crate::pose::{Mat3, Pose, Vec3, wrap_pi};
use crate::tendon::{TendonError, TendonParams, Tendons};
use core::f64::consts::PI;

/// Number of fingers.
pub const FINGERS: usize = 3;
/// Joints per finger (actuated).
pub const FINGER_JOINTS: usize = 3;
/// Maximum number of finger IK solutions (abduction +-, elbow +-).
pub const MAX_FINGER_IK: usize = 4;

/// Geometry and limits of one finger (all fingers are identical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerParams {
    /// Link lengths `[l1 proximal, l2 middle, l3 distal]`, metres (l3 ends at the tip centre).
    pub link_m: [f64; 3],
    /// Fingertip sphere radius, metres.
    pub tip_radius_m: f64,
    /// Lower joint limits, rad.
    pub q_min_rad: [f64; 3],
    /// Upper joint limits, rad.
    pub q_max_rad: [f64; 3],
    /// Manual slide travel, metres (slide setting must lie in `[slide_min_m, slide_max_m]`).
    pub slide_min_m: f64,
    /// Manual slide travel upper end, metres.
    pub slide_max_m: f64,
}

impl Default for FingerParams {
    /// Human-hand scale: 45/35/25 mm links, 8 mm tip, abduction +-30 deg,
    /// flexion -10..90 deg and -30..110 deg ([`FINGER_JOINT_LIMITS`]), slide 0..20 mm.
    fn default() -> Self {
        Self {
            link_m: [0.045, 0.035, 0.025],
            tip_radius_m: 0.008,
            q_min_rad: FINGER_JOINT_LIMITS.map(|l| l.min_rad),
            q_max_rad: FINGER_JOINT_LIMITS.map(|l| l.max_rad),
            slide_min_m: 0.0,
            slide_max_m: 0.02,
        }
    }
}

/// All hand parameters: palm, per-finger slide settings, finger geometry, tendons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandParams {
    /// Radius of the circle on which the finger bases sit, metres.
    pub palm_radius_m: f64,
    /// Manual slide setting of each finger (radial, outward positive), metres.
    pub slide_m: [f64; FINGERS],
    /// Finger geometry and joint limits (shared by all fingers).
    pub finger: FingerParams,
    /// Tendon routing and drives (shared by all fingers).
    pub tendon: TendonParams,
}

impl Default for HandParams {
    /// Palm radius 50 mm, slides at 10 mm, default finger and tendons.
    fn default() -> Self {
        Self {
            palm_radius_m: 0.05,
            slide_m: [0.01; FINGERS],
            finger: FingerParams::default(),
            tendon: TendonParams::default(),
        }
    }
}

/// Why hand parameters are rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandError {
    /// A length is not finite and positive, or joint limits are not ordered.
    InvalidGeometry,
    /// The slide of finger `finger` is outside `[slide_min_m, slide_max_m]`.
    SlideOutOfRange {
        /// Finger index 0..3.
        finger: usize,
    },
    /// The tendon routing is invalid.
    Tendon(TendonError),
}

impl core::fmt::Display for HandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            HandError::InvalidGeometry => write!(f, "invalid finger geometry or joint limits"),
            HandError::SlideOutOfRange { finger } => {
                write!(f, "slide setting of finger {finger} out of range")
            }
            HandError::Tendon(e) => write!(f, "tendon routing: {e}"),
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for HandError {}

/// Why a fingertip position has no admissible joint solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FingerIkError {
    /// Position contains NaN/inf (or the finger index is invalid).
    InvalidInput,
    /// The target lies on the abduction axis (x_F line): q1 undefined.
    OnAbductionAxis,
    /// The target is outside the annulus reachable by links 2 and 3.
    OutOfReach {
        /// Distance from joint 2 to the target (abduction branch with the finger
        /// pointing out of the palm, h > 0), m.
        distance_m: f64,
        /// Minimum reachable distance `|l2 - l3|`, m.
        min_m: f64,
        /// Maximum reachable distance `l2 + l3`, m.
        max_m: f64,
    },
    /// Geometric solutions exist, but each violates a joint limit; `joint` (0-based) is
    /// the violated joint of the solution closest to its limits.
    JointLimit {
        /// Violated joint, 0-based.
        joint: usize,
    },
    /// Reachable, but not with the requested elbow branch within the limits.
    BranchUnavailable,
}

impl core::fmt::Display for FingerIkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FingerIkError::InvalidInput => write!(f, "invalid input (non-finite or bad finger)"),
            FingerIkError::OnAbductionAxis => write!(f, "target on the abduction axis"),
            FingerIkError::OutOfReach {
                distance_m,
                min_m,
                max_m,
            } => write!(
                f,
                "out of reach: distance {distance_m:.6} m not in [{min_m:.6}, {max_m:.6}] m"
            ),
            FingerIkError::JointLimit { joint } => {
                write!(f, "joint limit of finger joint {} violated", joint + 1)
            }
            FingerIkError::BranchUnavailable => {
                write!(f, "requested elbow branch not available within the limits")
            }
        }
    }
}

#[cfg(any(test, feature = "std"))]
impl std::error::Error for FingerIkError {}

/// Elbow (joint 3) branch of the finger IK.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FingerElbow {
    /// q3 >= 0: distal link bent towards the palm centre (the natural branch).
    Flexed,
    /// q3 < 0: hyperextended.
    Extended,
}

/// One finger IK solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerIkSolution {
    /// Joint angles, rad, within the limits.
    pub q_rad: [f64; 3],
    /// Elbow branch.
    pub elbow: FingerElbow,
}

/// Fixed-capacity list of finger IK solutions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerIkSolutions {
    items: [FingerIkSolution; MAX_FINGER_IK],
    len: usize,
}

impl FingerIkSolutions {
    /// The solutions as a slice.
    pub fn as_slice(&self) -> &[FingerIkSolution] {
        &self.items[..self.len]
    }
    /// Number of solutions.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True if empty (never returned by `ik`, which errors instead).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Iterator over the solutions.
    pub fn iter(&self) -> core::slice::Iter<'_, FingerIkSolution> {
        self.as_slice().iter()
    }
}

/// Finger FK result, all points in the finger base frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerFk {
    /// Fingertip sphere centre.
    pub tip_m: Vec3,
    /// Chain points: `[base origin, joint 1 (after slide), joint 2, joint 3, tip centre]`;
    /// consecutive points are the segments for capsule collision checks (segment 0 is the
    /// slide, 1..3 are links 1..3).
    pub points_m: [Vec3; 5],
}

/// The tip centre's pose and Jacobian at one configuration ([`Finger::tip_kinematics`]),
/// finger base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipKinematics {
    /// Tip centre, m.
    pub tip_m: Vec3,
    /// Orientation of the distal link ([`Finger::distal_rot`]).
    pub distal_rot: Mat3,
    /// Positional Jacobian `d tip / d q` (m/rad).
    pub jacobian: Mat3,
    /// The flexion joints' axis (abduction turns about the base x axis).
    pub flexion_axis: Vec3,
}

/// One finger with its slide setting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finger {
    /// Geometry and limits.
    pub params: FingerParams,
    /// Slide setting, metres.
    pub slide_m: f64,
}

impl Finger {
    /// True if all angles lie within the joint limits.
    pub fn within_limits(&self, q_rad: &[f64; 3]) -> bool {
        (0..3).all(|i| q_rad[i] >= self.params.q_min_rad[i] && q_rad[i] <= self.params.q_max_rad[i])
    }

    /// Forward kinematics in the finger base frame.
    pub fn fk(&self, q_rad: &[f64; 3]) -> FingerFk {
        let [l1, l2, l3] = self.params.link_m;
        let (s1, c1) = libm::sincos(q_rad[0]);
        let (s2, c2) = libm::sincos(q_rad[1]);
        let (s23, c23) = libm::sincos(q_rad[1] + q_rad[2]);
        let s = self.slide_m;
        // In-plane coordinates (inward x, along z') mapped by Rx(q1).
        let map = |inward: f64, along: f64| Vec3::new(s - inward, -s1 * along, c1 * along);
        let p0 = Vec3::zeros();
        let p1 = map(0.0, 0.0);
        let p2 = map(0.0, l1);
        let p3 = map(l2 * s2, l1 + l2 * c2);
        let p4 = map(l2 * s2 + l3 * s23, l1 + l2 * c2 + l3 * c23);
        FingerFk {
            tip_m: p4,
            points_m: [p0, p1, p2, p3, p4],
        }
    }

    /// Orientation of the distal link (the fingertip sphere is rigid on it) in the
    /// finger base frame: x along the link towards the tip, y along the flexion axis,
    /// z = x cross y. Abduction `q[0]` turns the finger plane about the base x axis, the
    /// flexions `q[1] + q[2]` turn the distal link within it.
    pub fn distal_rot(&self, q_rad: &[f64; 3]) -> Mat3 {
        self.tip_kinematics(q_rad).distal_rot
    }

    /// Positional Jacobian `d tip / d q` of the tip centre, finger base frame (m/rad).
    pub fn jacobian(&self, q_rad: &[f64; 3]) -> Mat3 {
        self.tip_kinematics(q_rad).jacobian
    }

    /// [`Finger::fk`]'s tip centre, [`Finger::distal_rot`] and [`Finger::jacobian`] at
    /// once (the joint angles' sines and cosines computed once), finger base frame.
    pub fn tip_kinematics(&self, q_rad: &[f64; 3]) -> TipKinematics {
        let [l1, l2, l3] = self.params.link_m;
        let (s1, c1) = libm::sincos(q_rad[0]);
        let (s2, c2) = libm::sincos(q_rad[1]);
        let (s23, c23) = libm::sincos(q_rad[1] + q_rad[2]);
        let h = l1 + l2 * c2 + l3 * c23;
        let w = l2 * s2 + l3 * s23;
        let link = Vec3::new(-s23, -s1 * c23, c1 * c23);
        let axis = Vec3::new(0.0, -c1, -s1);
        TipKinematics {
            tip_m: Vec3::new(self.slide_m - w, -s1 * h, c1 * h),
            distal_rot: Mat3::from_columns(&[link, axis, link.cross(&axis)]),
            jacobian: Mat3::new(
                0.0,
                -(l2 * c2 + l3 * c23),
                -l3 * c23,
                -c1 * h,
                s1 * w,
                s1 * l3 * s23,
                -s1 * h,
                -c1 * w,
                -c1 * l3 * s23,
            ),
            flexion_axis: axis,
        }
    }

    /// Closed-form IK of the tip centre given in the finger base frame: all solutions
    /// (abduction branch x elbow branch) within the joint limits.
    pub fn ik(&self, tip_m: &Vec3) -> Result<FingerIkSolutions, FingerIkError> {
        if tip_m.iter().any(|v| !v.is_finite()) {
            return Err(FingerIkError::InvalidInput);
        }
        let [l1, l2, l3] = self.params.link_m;
        let rho = libm::hypot(tip_m.y, tip_m.z);
        if rho < 1e-12 {
            return Err(FingerIkError::OnAbductionAxis);
        }
        let inward = self.slide_m - tip_m.x;
        let mut out = FingerIkSolutions {
            items: [FingerIkSolution {
                q_rad: [0.0; 3],
                elbow: FingerElbow::Flexed,
            }; MAX_FINGER_IK],
            len: 0,
        };
        let mut geometric = 0;
        let mut best_violation = (f64::INFINITY, 0usize);
        let mut best_dist = 0.0;
        for sigma in [1.0, -1.0] {
            let h = sigma * rho;
            let q1 = libm::atan2(-tip_m.y / h, tip_m.z / h);
            let z = h - l1;
            let d2 = inward * inward + z * z;
            let dist = libm::sqrt(d2);
            if sigma > 0.0 {
                // Report the distance for the branch pointing out of the palm.
                best_dist = dist;
            }
            let c3 = (d2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3);
            if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&c3) {
                continue;
            }
            let q3_abs = libm::acos(c3.clamp(-1.0, 1.0));
            for q3 in [q3_abs, -q3_abs] {
                geometric += 1;
                let q2 = libm::atan2(inward, z)
                    - libm::atan2(l3 * libm::sin(q3), l2 + l3 * libm::cos(q3));
                let q = [wrap_pi(q1), wrap_pi(q2), wrap_pi(q3)];
                // Joint-limit bookkeeping for the error report.
                let mut worst = (0.0f64, 0usize);
                for i in 0..3 {
                    let v = (self.params.q_min_rad[i] - q[i])
                        .max(q[i] - self.params.q_max_rad[i])
                        .max(0.0);
                    if v > worst.0 {
                        worst = (v, i);
                    }
                }
                if worst.0 == 0.0 {
                    let dup = out
                        .as_slice()
                        .iter()
                        .any(|o| (0..3).all(|i| libm::fabs(o.q_rad[i] - q[i]) < 1e-12));
                    if !dup && out.len < MAX_FINGER_IK {
                        out.items[out.len] = FingerIkSolution {
                            q_rad: q,
                            elbow: if q3 >= 0.0 {
                                FingerElbow::Flexed
                            } else {
                                FingerElbow::Extended
                            },
                        };
                        out.len += 1;
                    }
                } else if worst.0 < best_violation.0 {
                    best_violation = worst;
                }
            }
        }
        if out.len > 0 {
            Ok(out)
        } else if geometric == 0 {
            Err(FingerIkError::OutOfReach {
                distance_m: best_dist,
                min_m: libm::fabs(l2 - l3),
                max_m: l2 + l3,
            })
        } else {
            Err(FingerIkError::JointLimit {
                joint: best_violation.1,
            })
        }
    }

    /// IK restricted to one elbow branch (first matching solution).
    pub fn ik_branch(
        &self,
        tip_m: &Vec3,
        elbow: FingerElbow,
    ) -> Result<FingerIkSolution, FingerIkError> {
        let sols = self.ik(tip_m)?;
        sols.iter()
            .find(|s| s.elbow == elbow)
            .copied()
            .ok_or(FingerIkError::BranchUnavailable)
    }

    /// Reachability test (finger base frame): `Ok(())` if some solution within limits exists.
    pub fn reachable(&self, tip_m: &Vec3) -> Result<(), FingerIkError> {
        self.ik(tip_m).map(|_| ())
    }
}

/// The hand: validated parameters plus the tendon routing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hand {
    params: HandParams,
    tendons: Tendons,
}

impl Hand {
    /// Validates the parameters (positive lengths, ordered limits, slides in range,
    /// tendon routing with a positive null vector).
    pub fn new(params: HandParams) -> Result<Self, HandError> {
        let f = &params.finger;
        let ok_len = |v: f64| v.is_finite() && v > 0.0;
        let limits_ok = (0..3).all(|i| {
            f.q_min_rad[i].is_finite()
                && f.q_max_rad[i].is_finite()
                && f.q_min_rad[i] <= f.q_max_rad[i]
        });
        let slide_ok = f.slide_min_m.is_finite()
            && f.slide_max_m.is_finite()
            && f.slide_min_m <= f.slide_max_m;
        let lengths_ok = ok_len(params.palm_radius_m)
            && f.link_m.iter().all(|l| ok_len(*l))
            && ok_len(f.tip_radius_m);
        if !(limits_ok && slide_ok && lengths_ok) {
            return Err(HandError::InvalidGeometry);
        }
        for (i, s) in params.slide_m.iter().enumerate() {
            if !(s.is_finite() && *s >= f.slide_min_m && *s <= f.slide_max_m) {
                return Err(HandError::SlideOutOfRange { finger: i });
            }
        }
        let tendons = Tendons::new(&params.tendon).map_err(HandError::Tendon)?;
        Ok(Self { params, tendons })
    }

    /// The parameters.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// Tendon routing (same for all fingers).
    pub fn tendons(&self) -> &Tendons {
        &self.tendons
    }

    /// Finger `i` (0..3) with its slide setting; `None` for a bad index.
    pub fn finger(&self, i: usize) -> Option<Finger> {
        (i < FINGERS).then(|| Finger {
            params: self.params.finger,
            slide_m: self.params.slide_m[i],
        })
    }

    /// Pose of finger base frame `i` in the palm frame: `Rz(120 deg * i)` then
    /// translation by `palm_radius_m` along the new x axis. `None` for a bad index.
    pub fn finger_base_palm(&self, i: usize) -> Option<Pose> {
        (i < FINGERS).then(|| {
            let rz = Pose::rot_z(2.0 * PI / 3.0 * i as f64);
            rz.compose(&Pose::translation(Vec3::new(
                self.params.palm_radius_m,
                0.0,
                0.0,
            )))
        })
    }

    /// Fingertip centre of finger `i` in the palm frame (m).
    pub fn tip_palm_m(&self, i: usize, q_rad: &[f64; 3]) -> Option<Vec3> {
        let base = self.finger_base_palm(i)?;
        Some(base.transform_point(&self.finger(i)?.fk(q_rad).tip_m))
    }

    /// The distal link of finger `i` at `q_rad` with the palm at `palm`: origin at the
    /// fingertip centre, axes [`Finger::distal_rot`]'s, in the frame `palm` is given
    /// in (world for a palm pose in world).
    pub fn distal_pose(&self, i: usize, palm: &Pose, q_rad: &[f64; 3]) -> Option<Pose> {
        let base = palm.compose(&self.finger_base_palm(i)?);
        let finger = self.finger(i)?;
        Some(Pose {
            rot: base.rot * finger.distal_rot(q_rad),
            pos_m: base.transform_point(&finger.fk(q_rad).tip_m),
        })
    }

    /// Chain points of finger `i` in the palm frame (m), see [`FingerFk::points_m`].
    pub fn points_palm_m(&self, i: usize, q_rad: &[f64; 3]) -> Option<[Vec3; 5]> {
        let base = self.finger_base_palm(i)?;
        let pts = self.finger(i)?.fk(q_rad).points_m;
        Some(core::array::from_fn(|k| base.transform_point(&pts[k])))
    }

    /// Positional Jacobian of finger `i`'s tip centre in the palm frame (m/rad).
    pub fn jacobian_palm(&self, i: usize, q_rad: &[f64; 3]) -> Option<Mat3> {
        Some(self.finger_base_palm(i)?.rot * self.finger(i)?.jacobian(q_rad))
    }

    /// IK of finger `i` for a tip-centre target given in the palm frame.
    pub fn ik_palm(&self, i: usize, tip_palm_m: &Vec3) -> Result<FingerIkSolutions, FingerIkError> {
        let base = self
            .finger_base_palm(i)
            .ok_or(FingerIkError::InvalidInput)?;
        let finger = self.finger(i).ok_or(FingerIkError::InvalidInput)?;
        finger.ik(&base.inverse().transform_point(tip_palm_m))
    }
}
