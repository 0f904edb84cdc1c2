//! The plan format: what the host planner produces and the boards execute.
//!
//! Encoded form (upload, `.plan` files): a postcard [`PlanHeader`] followed by
//! `step_count` postcard [`PlanStep`]s, nothing after. A board reads it in place, one
//! step at a time ([`PlanReader`]), without allocating. The JSON mirror (`.plan.json`)
//! is the serde form of [`Plan`] (feature `std`).
//!
//! Frames: `object_pose_world` is the object frame in the world (= PUMA base) frame;
//! `fingertip_palm_m` are fingertip sphere centres in the palm frame (see
//! robot-model); joint angles are in radians, in the models' joint order. Times are
//! seconds from plan start. All floats are `f32` (sub-micrometre resolution over a
//! metre workspace).

use serde::{Deserialize, Serialize};

/// First bytes of every plan.
pub const PLAN_MAGIC: [u8; 4] = *b"VPLN";
/// Plan format version; bumped on any incompatible change.
pub const PLAN_FORMAT_VERSION: u16 = 1;
/// Number of fingers of the hand.
pub const FINGERS: usize = 3;
/// Actuated joints per finger.
pub const FINGER_JOINTS: usize = 3;
/// Arm joints.
pub const ARM_JOINTS: usize = 6;
/// Marker for "no sliding finger in this step".
pub const NO_SLIDING_FINGER: u8 = u8::MAX;

/// Field-by-field description of the encoded step; its hash is in every header, so a
/// board rejects plans written for another layout. Change it with the structs.
pub const PLAN_SCHEMA: &str = "PlanHeader{magic:[u8;4],format_version:u16,schema_hash:u32,\
step_count:u32,duration_s:f32}PlanStep{t_s:f32,object_pose_world:Pose{pos_m:[f32;3],\
quat_wxyz:[f32;4]},sliding_finger:u8,fingertip_palm_m:[[f32;3];3],\
finger_joints_rad:[[f32;3];3],arm_joints_rad:[f32;6]}";

/// FNV-1a (32 bit) of [`PLAN_SCHEMA`].
pub const PLAN_SCHEMA_HASH: u32 = fnv1a32(PLAN_SCHEMA.as_bytes());

/// FNV-1a, 32 bit.
pub const fn fnv1a32(bytes: &[u8]) -> u32 {
    let mut hash: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        i += 1;
    }
    hash
}

/// A rigid pose: position and unit quaternion (w, x, y, z). The field holding it names
/// the frames (`object_pose_world`: object frame expressed in the world frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Origin position, metres.
    pub pos_m: [f32; 3],
    /// Orientation quaternion, scalar first.
    pub quat_wxyz: [f32; 4],
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose {
        pos_m: [0.0; 3],
        quat_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
}

/// Plan header.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanHeader {
    /// [`PLAN_MAGIC`].
    pub magic: [u8; 4],
    /// [`PLAN_FORMAT_VERSION`].
    pub format_version: u16,
    /// [`PLAN_SCHEMA_HASH`].
    pub schema_hash: u32,
    /// Number of steps that follow.
    pub step_count: u32,
    /// Time of the last step, seconds.
    pub duration_s: f32,
}

impl PlanHeader {
    /// A header of the current format for `step_count` steps.
    pub const fn new(step_count: u32, duration_s: f32) -> Self {
        PlanHeader {
            magic: PLAN_MAGIC,
            format_version: PLAN_FORMAT_VERSION,
            schema_hash: PLAN_SCHEMA_HASH,
            step_count,
            duration_s,
        }
    }
}

/// One plan step: where everything should be at time `t_s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    /// Time from plan start, seconds.
    pub t_s: f32,
    /// Object pose in the world frame.
    pub object_pose_world: Pose,
    /// Finger that slides in this step (paper, section 5), or [`NO_SLIDING_FINGER`].
    pub sliding_finger: u8,
    /// Fingertip centres in the palm frame, metres.
    pub fingertip_palm_m: [[f32; 3]; FINGERS],
    /// Finger joint angles, radians.
    pub finger_joints_rad: [[f32; FINGER_JOINTS]; FINGERS],
    /// Arm joint angles, radians.
    pub arm_joints_rad: [f32; ARM_JOINTS],
}

/// Why a plan was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanError {
    /// Header or step bytes are not valid postcard of the expected layout.
    Malformed {
        /// Index of the step that failed (`None` for the header).
        step: Option<u32>,
    },
    /// The magic bytes are wrong: not a plan.
    NotAPlan,
    /// Written by an incompatible format version.
    UnsupportedVersion(u16),
    /// Written for another schema.
    SchemaMismatch {
        /// Hash found in the header.
        found: u32,
        /// Hash of the schema the reader knows.
        expected: u32,
    },
    /// Bytes left after the last step.
    TrailingBytes,
    /// A value is not finite.
    NotFinite {
        /// Step index.
        step: u32,
    },
    /// Times do not increase.
    TimeNotIncreasing {
        /// Step index.
        step: u32,
    },
    /// A sliding finger index out of range.
    BadFinger {
        /// Step index.
        step: u32,
    },
    /// The header's duration differs from the last step's time.
    DurationMismatch,
    /// The encoding buffer is too small.
    BufferTooSmall,
    /// No steps.
    Empty,
    /// Valid magic of another content kind (e.g. a whole plan where a board's
    /// trajectory was expected).
    WrongKind {
        /// The kind found.
        found: crate::trajectory::ContentKind,
    },
    /// An arm trajectory's joint range is empty, too long or beyond the arm.
    BadJoints,
    /// An arm trajectory of joints other than the board drives.
    WrongJoints,
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PlanError::Malformed { step: None } => f.write_str("malformed plan header"),
            PlanError::Malformed { step: Some(i) } => write!(f, "malformed plan step {i}"),
            PlanError::NotAPlan => f.write_str("not a plan (bad magic)"),
            PlanError::UnsupportedVersion(v) => write!(f, "unsupported plan format version {v}"),
            PlanError::SchemaMismatch { found, expected } => {
                write!(f, "schema hash {found:#010x} differs from {expected:#010x}")
            }
            PlanError::TrailingBytes => f.write_str("bytes after the last plan step"),
            PlanError::NotFinite { step } => write!(f, "non-finite value in step {step}"),
            PlanError::TimeNotIncreasing { step } => {
                write!(f, "time does not increase at step {step}")
            }
            PlanError::BadFinger { step } => {
                write!(f, "sliding finger out of range in step {step}")
            }
            PlanError::DurationMismatch => {
                f.write_str("header duration differs from the last step time")
            }
            PlanError::BufferTooSmall => f.write_str("buffer too small for the plan"),
            PlanError::Empty => f.write_str("plan has no steps"),
            PlanError::WrongKind { found } => write!(f, "wrong kind of content ({found:?})"),
            PlanError::BadJoints => f.write_str("arm trajectory joint range invalid"),
            PlanError::WrongJoints => {
                f.write_str("arm trajectory for other joints than this board drives")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for PlanError {}

impl PlanStep {
    fn floats(&self) -> impl Iterator<Item = f32> + '_ {
        core::iter::once(self.t_s)
            .chain(self.object_pose_world.pos_m)
            .chain(self.object_pose_world.quat_wxyz)
            .chain(self.fingertip_palm_m.iter().flatten().copied())
            .chain(self.finger_joints_rad.iter().flatten().copied())
            .chain(self.arm_joints_rad)
    }

    fn check(&self, index: u32, previous_t_s: Option<f32>) -> Result<(), PlanError> {
        if !self.floats().all(f32::is_finite) {
            return Err(PlanError::NotFinite { step: index });
        }
        if previous_t_s.is_some_and(|t| self.t_s <= t) {
            return Err(PlanError::TimeNotIncreasing { step: index });
        }
        if self.sliding_finger != NO_SLIDING_FINGER && self.sliding_finger as usize >= FINGERS {
            return Err(PlanError::BadFinger { step: index });
        }
        Ok(())
    }
}

/// Reads an encoded plan in place, validating as it goes.
#[derive(Clone, Debug)]
pub struct PlanReader<'a> {
    header: PlanHeader,
    steps: &'a [u8],
}

impl<'a> PlanReader<'a> {
    /// Parse and check the header; steps are checked by [`PlanReader::validate`] and
    /// while iterating.
    pub fn new(bytes: &'a [u8]) -> Result<Self, PlanError> {
        match crate::trajectory::ContentKind::of(bytes) {
            Some(crate::trajectory::ContentKind::Plan) => {}
            Some(found) => return Err(PlanError::WrongKind { found }),
            None => return Err(PlanError::NotAPlan),
        }
        let (header, steps): (PlanHeader, _) =
            postcard::take_from_bytes(bytes).map_err(|_| PlanError::Malformed { step: None })?;
        if header.format_version != PLAN_FORMAT_VERSION {
            return Err(PlanError::UnsupportedVersion(header.format_version));
        }
        if header.schema_hash != PLAN_SCHEMA_HASH {
            return Err(PlanError::SchemaMismatch {
                found: header.schema_hash,
                expected: PLAN_SCHEMA_HASH,
            });
        }
        if header.step_count == 0 {
            return Err(PlanError::Empty);
        }
        Ok(PlanReader { header, steps })
    }

    /// The header.
    pub fn header(&self) -> &PlanHeader {
        &self.header
    }

    /// Check every step and the absence of trailing bytes.
    pub fn validate(&self) -> Result<(), PlanError> {
        let mut rest = self.steps;
        let mut previous = None;
        for i in 0..self.header.step_count {
            let (step, r): (PlanStep, _) = postcard::take_from_bytes(rest)
                .map_err(|_| PlanError::Malformed { step: Some(i) })?;
            step.check(i, previous)?;
            previous = Some(step.t_s);
            rest = r;
        }
        if !rest.is_empty() {
            return Err(PlanError::TrailingBytes);
        }
        if previous != Some(self.header.duration_s) {
            return Err(PlanError::DurationMismatch);
        }
        Ok(())
    }

    /// Iterate over the steps (stops at the first malformed one).
    pub fn steps(&self) -> impl Iterator<Item = Result<PlanStep, PlanError>> + 'a {
        let mut rest = self.steps;
        (0..self.header.step_count).map(move |i| {
            let (step, r): (PlanStep, _) = postcard::take_from_bytes(rest)
                .map_err(|_| PlanError::Malformed { step: Some(i) })?;
            rest = r;
            Ok(step)
        })
    }
}

/// Validate an encoded plan completely (the upload content check).
pub fn validate(bytes: &[u8]) -> Result<(), PlanError> {
    PlanReader::new(bytes)?.validate()
}

/// Encode a header and its steps into `buf`; returns the bytes used.
pub fn encode_into<'s>(
    steps: impl IntoIterator<Item = &'s PlanStep>,
    buf: &mut [u8],
) -> Result<usize, PlanError> {
    // Header first with a placeholder count, patched after counting the steps: the
    // header's varint sizes change with the count, so encode steps after a fixed
    // maximum-size header position and move them.
    let steps_iter = steps.into_iter();
    let mut used = 0;
    let mut count: u32 = 0;
    let mut duration_s = 0.0;
    let mut previous = None;
    // Steps are written at an offset that leaves room for the largest header.
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4;
    if buf.len() < HEADER_MAX {
        return Err(PlanError::BufferTooSmall);
    }
    for step in steps_iter {
        step.check(count, previous)?;
        previous = Some(step.t_s);
        duration_s = step.t_s;
        let n = postcard::to_slice(step, &mut buf[HEADER_MAX + used..])
            .map_err(|_| PlanError::BufferTooSmall)?
            .len();
        used += n;
        count += 1;
    }
    if count == 0 {
        return Err(PlanError::Empty);
    }
    let header = PlanHeader::new(count, duration_s);
    let mut hbuf = [0u8; HEADER_MAX];
    let hlen = postcard::to_slice(&header, &mut hbuf)
        .map_err(|_| PlanError::BufferTooSmall)?
        .len();
    buf.copy_within(HEADER_MAX..HEADER_MAX + used, hlen);
    buf[..hlen].copy_from_slice(&hbuf[..hlen]);
    Ok(hlen + used)
}

/// A whole plan in memory (host side).
#[cfg(feature = "std")]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Header (its `step_count` and `duration_s` match `steps`).
    pub header: PlanHeader,
    /// The steps.
    pub steps: std::vec::Vec<PlanStep>,
}

#[cfg(feature = "std")]
impl Plan {
    /// A plan of these steps with a current-format header.
    pub fn new(steps: std::vec::Vec<PlanStep>) -> Self {
        let duration_s = steps.last().map_or(0.0, |s| s.t_s);
        Plan {
            header: PlanHeader::new(steps.len() as u32, duration_s),
            steps,
        }
    }

    /// The compact upload form.
    pub fn encode(&self) -> Result<std::vec::Vec<u8>, PlanError> {
        // 4 bytes per float, 1 per u8, plus headroom for the header.
        let mut buf = std::vec![0u8; 64 + self.steps.len() * core::mem::size_of::<PlanStep>() * 2];
        let n = encode_into(&self.steps, &mut buf)?;
        buf.truncate(n);
        Ok(buf)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let reader = PlanReader::new(bytes)?;
        reader.validate()?;
        let steps = reader.steps().collect::<Result<_, _>>()?;
        Ok(Plan {
            header: *reader.header(),
            steps,
        })
    }
}

#[cfg(feature = "std")]
impl Plan {
    /// The arm trajectory of joints `first_joint ..` (`joint_count` of them): what an
    /// ARC board executes.
    pub fn arm_trajectory(
        &self,
        first_joint: u8,
        joint_count: u8,
    ) -> Result<crate::trajectory::ArmTrajectory, PlanError> {
        use crate::trajectory::{ArmHeader, ArmStep, ArmTrajectory};
        let header = ArmHeader::new(
            first_joint,
            joint_count,
            self.steps.len() as u32,
            self.header.duration_s,
        );
        <crate::trajectory::Arm as crate::trajectory::Format>::check_header(&header)?;
        let joints = first_joint as usize..first_joint as usize + joint_count as usize;
        let steps = self
            .steps
            .iter()
            .map(|s| ArmStep {
                t_s: s.t_s,
                joints_rad: s.arm_joints_rad[joints.clone()].iter().copied().collect(),
            })
            .collect();
        Ok(ArmTrajectory { header, steps })
    }

    /// The hand trajectory: what the tendon controller executes.
    pub fn hand_trajectory(&self) -> crate::trajectory::HandTrajectory {
        use crate::trajectory::{HandHeader, HandStep, HandTrajectory};
        HandTrajectory {
            header: HandHeader::new(self.steps.len() as u32, self.header.duration_s),
            steps: self
                .steps
                .iter()
                .map(|s| HandStep {
                    t_s: s.t_s,
                    sliding_finger: s.sliding_finger,
                    fingertip_palm_m: s.fingertip_palm_m,
                    finger_joints_rad: s.finger_joints_rad,
                })
                .collect(),
        }
    }

    /// The encoded content for a board executing `part` of this plan.
    pub fn split(
        &self,
        part: crate::trajectory::BoardPart,
    ) -> Result<std::vec::Vec<u8>, PlanError> {
        match part {
            crate::trajectory::BoardPart::Arm {
                first_joint,
                joint_count,
            } => self.arm_trajectory(first_joint, joint_count)?.encode(),
            crate::trajectory::BoardPart::Hand => self.hand_trajectory().encode(),
        }
    }
}
