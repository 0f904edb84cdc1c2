//! Per-board trajectories: what each board is uploaded and executes, split from a
//! whole [`crate::plan`] on the host (`Plan::split`, defined here, feature `std`).
//!
//! * **Arm trajectory** ([`ArmHeader`] + [`ArmStep`]s, magic `VARM`): the joint angles
//!   of the arm joints one ARC board drives, `first_joint .. first_joint +
//!   joint_count` (0-based PUMA joint indices, at most [`ARM_AXES_MAX`]: the board's
//!   four axis channels; board 1 carries joints 0..4, board 2 joints 4..6).
//! * **Hand trajectory** ([`HandHeader`] + [`HandStep`]s, magic `VHND`): the
//!   tendon controller's part: sliding finger, fingertip centres in the palm frame and
//!   finger joint angles.
//!
//! Same conventions as the whole plan: postcard header followed by `step_count`
//! postcard steps, nothing after; a schema string whose FNV-1a hash is in every
//! header; in-place readers that validate as they go ([`Reader`], shared with the
//! whole plan through [`crate::content`]). The object pose
//! stays on the host (no board needs it). The JSON mirrors are the serde forms of
//! [`ArmTrajectory`] and [`HandTrajectory`] (feature `std`).
//!
//! A board checks at commit that the content is its own kind ([`ContentKind::of`]
//! sniffs the magic): valid content of another kind (a whole plan, the other board's
//! joints) is refused with [`NackReason::WrongContent`], anything malformed with
//! [`NackReason::Invalid`] ([`nack_reason`]).

use serde::{Deserialize, Serialize};

use crate::content::{
    ARM_JOINTS, FINGER_JOINTS, FINGERS, NO_SLIDING_FINGER, PlanError, check_time, impl_header,
};
pub use crate::content::{
    ARM_MAGIC, ContentKind, Format, HAND_MAGIC, Reader, encode_into, step_at,
};
use crate::messages::NackReason;

/// Format version of both trajectory kinds; bumped on any incompatible change.
pub const TRAJECTORY_FORMAT_VERSION: u16 = 1;
/// Most joints in one arm trajectory (axis channels of an ARC board).
pub const ARM_AXES_MAX: usize = 4;

/// Field-by-field description of the arm trajectory (`joints_rad` holds exactly
/// `joint_count` values; postcard writes its length first).
pub const ARM_SCHEMA: &str = "ArmHeader{magic:[u8;4],format_version:u16,schema_hash:u32,\
step_count:u32,duration_s:f32,first_joint:u8,joint_count:u8}ArmStep{t_s:f32,\
joints_rad:Vec<f32,4>}";
/// FNV-1a (32 bit) of [`ARM_SCHEMA`].
pub const ARM_SCHEMA_HASH: u32 = crate::content::fnv1a32(ARM_SCHEMA.as_bytes());

/// Field-by-field description of the hand trajectory.
pub const HAND_SCHEMA: &str = "HandHeader{magic:[u8;4],format_version:u16,schema_hash:u32,\
step_count:u32,duration_s:f32}HandStep{t_s:f32,sliding_finger:u8,\
fingertip_palm_m:[[f32;3];3],finger_joints_rad:[[f32;3];3]}";
/// FNV-1a (32 bit) of [`HAND_SCHEMA`].
pub const HAND_SCHEMA_HASH: u32 = crate::content::fnv1a32(HAND_SCHEMA.as_bytes());

/// Which part of a plan a board executes (the host's board roster names one per
/// board; [`crate::plan::Plan::split`] produces it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoardPart {
    /// Arm joints `first_joint .. first_joint + joint_count` (an ARC board).
    Arm {
        /// First arm joint index (0-based).
        first_joint: u8,
        /// Number of joints, 1..=[`ARM_AXES_MAX`].
        joint_count: u8,
    },
    /// The hand (the tendon controller).
    Hand,
}

/// Arm trajectory header.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmHeader {
    /// [`ARM_MAGIC`].
    pub magic: [u8; 4],
    /// [`TRAJECTORY_FORMAT_VERSION`].
    pub format_version: u16,
    /// [`ARM_SCHEMA_HASH`].
    pub schema_hash: u32,
    /// Number of steps that follow.
    pub step_count: u32,
    /// Time of the last step, seconds.
    pub duration_s: f32,
    /// Arm joint index (0-based) of `joints_rad[0]`.
    pub first_joint: u8,
    /// Joints per step, 1..=[`ARM_AXES_MAX`], `first_joint + joint_count <= 6`.
    pub joint_count: u8,
}

/// One arm trajectory step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmStep {
    /// Time from plan start, seconds.
    pub t_s: f32,
    /// Angles of joints `first_joint ..`, radians.
    pub joints_rad: heapless::Vec<f32, ARM_AXES_MAX>,
}

/// Hand trajectory header.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandHeader {
    /// [`HAND_MAGIC`].
    pub magic: [u8; 4],
    /// [`TRAJECTORY_FORMAT_VERSION`].
    pub format_version: u16,
    /// [`HAND_SCHEMA_HASH`].
    pub schema_hash: u32,
    /// Number of steps that follow.
    pub step_count: u32,
    /// Time of the last step, seconds.
    pub duration_s: f32,
}

/// One hand trajectory step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandStep {
    /// Time from plan start, seconds.
    pub t_s: f32,
    /// Finger that slides in this step, or [`NO_SLIDING_FINGER`].
    pub sliding_finger: u8,
    /// Fingertip centres in the palm frame, metres.
    pub fingertip_palm_m: [[f32; 3]; FINGERS],
    /// Finger joint angles, radians.
    pub finger_joints_rad: [[f32; FINGER_JOINTS]; FINGERS],
}

/// The arm trajectory format.
#[derive(Clone, Copy, Debug)]
pub struct Arm;

/// The hand trajectory format.
#[derive(Clone, Copy, Debug)]
pub struct Hand;

impl_header!(ArmHeader, HandHeader);

impl Format for Arm {
    type Header = ArmHeader;
    type Step = ArmStep;
    const KIND: ContentKind = ContentKind::Arm;
    const FORMAT_VERSION: u16 = TRAJECTORY_FORMAT_VERSION;
    const SCHEMA_HASH: u32 = ARM_SCHEMA_HASH;
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4 + 1 + 1;
    fn check_header(h: &ArmHeader) -> Result<(), PlanError> {
        let n = h.joint_count as usize;
        if n == 0 || n > ARM_AXES_MAX || h.first_joint as usize + n > ARM_JOINTS {
            return Err(PlanError::BadJoints);
        }
        Ok(())
    }
    fn check_step(
        h: &ArmHeader,
        s: &ArmStep,
        index: u32,
        previous_t_s: Option<f32>,
    ) -> Result<(), PlanError> {
        if s.joints_rad.len() != h.joint_count as usize {
            return Err(PlanError::Malformed { step: Some(index) });
        }
        if !s.t_s.is_finite() || !s.joints_rad.iter().all(|v| v.is_finite()) {
            return Err(PlanError::NotFinite { step: index });
        }
        check_time(s.t_s, previous_t_s, index)
    }
    fn t_s(s: &ArmStep) -> f32 {
        s.t_s
    }
}

impl Format for Hand {
    type Header = HandHeader;
    type Step = HandStep;
    const KIND: ContentKind = ContentKind::Hand;
    const FORMAT_VERSION: u16 = TRAJECTORY_FORMAT_VERSION;
    const SCHEMA_HASH: u32 = HAND_SCHEMA_HASH;
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4;
    fn check_step(
        _: &HandHeader,
        s: &HandStep,
        index: u32,
        previous_t_s: Option<f32>,
    ) -> Result<(), PlanError> {
        let finite = core::iter::once(s.t_s)
            .chain(s.fingertip_palm_m.iter().flatten().copied())
            .chain(s.finger_joints_rad.iter().flatten().copied())
            .all(f32::is_finite);
        if !finite {
            return Err(PlanError::NotFinite { step: index });
        }
        if s.sliding_finger != NO_SLIDING_FINGER && s.sliding_finger as usize >= FINGERS {
            return Err(PlanError::BadFinger { step: index });
        }
        check_time(s.t_s, previous_t_s, index)
    }
    fn t_s(s: &HandStep) -> f32 {
        s.t_s
    }
}

impl ArmHeader {
    /// A current-format header for joints `first_joint ..` (`joint_count` of them).
    pub const fn new(first_joint: u8, joint_count: u8, step_count: u32, duration_s: f32) -> Self {
        ArmHeader {
            magic: ARM_MAGIC,
            format_version: TRAJECTORY_FORMAT_VERSION,
            schema_hash: ARM_SCHEMA_HASH,
            step_count,
            duration_s,
            first_joint,
            joint_count,
        }
    }
}

impl HandHeader {
    /// A current-format header.
    pub const fn new(step_count: u32, duration_s: f32) -> Self {
        HandHeader {
            magic: HAND_MAGIC,
            format_version: TRAJECTORY_FORMAT_VERSION,
            schema_hash: HAND_SCHEMA_HASH,
            step_count,
            duration_s,
        }
    }
}

/// Reader of arm trajectories.
pub type ArmReader<'a> = Reader<'a, Arm>;
/// Reader of hand trajectories.
pub type HandReader<'a> = Reader<'a, Hand>;

/// Validate content of any known kind completely (whole plan or trajectory).
pub fn validate_any(bytes: &[u8]) -> Result<ContentKind, PlanError> {
    let kind = ContentKind::of(bytes).ok_or(PlanError::NotAPlan)?;
    match kind {
        ContentKind::Plan => crate::plan::validate(bytes)?,
        ContentKind::Arm => ArmReader::new(bytes)?.validate()?,
        ContentKind::Hand => HandReader::new(bytes)?.validate()?,
    }
    Ok(kind)
}

/// The refusal for a content check that failed: valid content of the wrong kind is
/// [`NackReason::WrongContent`], everything else [`NackReason::Invalid`].
pub fn nack_reason(e: PlanError) -> NackReason {
    match e {
        PlanError::WrongKind { .. } | PlanError::WrongJoints => NackReason::WrongContent,
        _ => NackReason::Invalid,
    }
}

/// Check that `bytes` is a complete, valid arm trajectory of exactly joints
/// `first_joint ..` (`joint_count`): what an ARC board accepts at commit.
pub fn check_arm(bytes: &[u8], first_joint: u8, joint_count: u8) -> Result<(), PlanError> {
    let reader = ArmReader::new(bytes)?;
    reader.validate()?;
    let h = reader.header();
    if h.first_joint != first_joint || h.joint_count != joint_count {
        return Err(PlanError::WrongJoints);
    }
    Ok(())
}

/// Check that `bytes` is a complete, valid hand trajectory.
pub fn check_hand(bytes: &[u8]) -> Result<(), PlanError> {
    HandReader::new(bytes)?.validate()
}

/// Check that `bytes` is exactly the content a board executing `part` accepts.
pub fn check_part(bytes: &[u8], part: BoardPart) -> Result<(), PlanError> {
    match part {
        BoardPart::Arm {
            first_joint,
            joint_count,
        } => check_arm(bytes, first_joint, joint_count),
        BoardPart::Hand => check_hand(bytes),
    }
}

/// An arm trajectory in memory (host side; the JSON mirror).
#[cfg(feature = "std")]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmTrajectory {
    /// Header (its `step_count` and `duration_s` match `steps`).
    pub header: ArmHeader,
    /// The steps.
    pub steps: std::vec::Vec<ArmStep>,
}

/// A hand trajectory in memory (host side; the JSON mirror).
#[cfg(feature = "std")]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandTrajectory {
    /// Header (its `step_count` and `duration_s` match `steps`).
    pub header: HandHeader,
    /// The steps.
    pub steps: std::vec::Vec<HandStep>,
}

#[cfg(feature = "std")]
impl ArmTrajectory {
    /// The compact upload form.
    pub fn encode(&self) -> Result<std::vec::Vec<u8>, PlanError> {
        let room = Arm::HEADER_MAX + self.steps.len() * (4 + 1 + 4 * ARM_AXES_MAX);
        crate::content::encode_vec::<Arm>(&self.header, &self.steps, room)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let (header, steps) = crate::content::decode_vec::<Arm>(bytes)?;
        Ok(ArmTrajectory { header, steps })
    }
}

#[cfg(feature = "std")]
impl HandTrajectory {
    /// The compact upload form.
    pub fn encode(&self) -> Result<std::vec::Vec<u8>, PlanError> {
        let room = Hand::HEADER_MAX + self.steps.len() * (4 + 1 + 4 * 18);
        crate::content::encode_vec::<Hand>(&self.header, &self.steps, room)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let (header, steps) = crate::content::decode_vec::<Hand>(bytes)?;
        Ok(HandTrajectory { header, steps })
    }
}

#[cfg(feature = "std")]
impl crate::plan::Plan {
    /// The arm trajectory of joints `first_joint ..` (`joint_count` of them): what an
    /// ARC board executes.
    pub fn arm_trajectory(
        &self,
        first_joint: u8,
        joint_count: u8,
    ) -> Result<ArmTrajectory, PlanError> {
        let header = ArmHeader::new(
            first_joint,
            joint_count,
            self.steps.len() as u32,
            self.header.duration_s,
        );
        Arm::check_header(&header)?;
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
    pub fn hand_trajectory(&self) -> HandTrajectory {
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
    pub fn split(&self, part: BoardPart) -> Result<std::vec::Vec<u8>, PlanError> {
        match part {
            BoardPart::Arm {
                first_joint,
                joint_count,
            } => self.arm_trajectory(first_joint, joint_count)?.encode(),
            BoardPart::Hand => self.hand_trajectory().encode(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{PlanStep, Pose};

    /// Each format reports its checks in its own order: a step that goes back in
    /// time and names a finger out of range is `TimeNotIncreasing` in a whole plan
    /// and `BadFinger` in a hand trajectory.
    #[test]
    fn each_format_keeps_its_order_of_step_checks() {
        let plan_step = |t_s, sliding_finger| PlanStep {
            t_s,
            object_pose_world: Pose::IDENTITY,
            sliding_finger,
            fingertip_palm_m: [[0.0; 3]; FINGERS],
            finger_joints_rad: [[0.0; FINGER_JOINTS]; FINGERS],
            arm_joints_rad: [0.0; ARM_JOINTS],
        };
        let mut buf = [0u8; 512];
        let plan = [plan_step(1.0, NO_SLIDING_FINGER), plan_step(0.5, 7)];
        assert_eq!(
            crate::plan::encode_into(&plan, &mut buf),
            Err(PlanError::TimeNotIncreasing { step: 1 })
        );
        let hand_step = |t_s, sliding_finger| HandStep {
            t_s,
            sliding_finger,
            fingertip_palm_m: [[0.0; 3]; FINGERS],
            finger_joints_rad: [[0.0; FINGER_JOINTS]; FINGERS],
        };
        let hand = [hand_step(1.0, NO_SLIDING_FINGER), hand_step(0.5, 7)];
        assert_eq!(
            encode_into::<Hand>(&HandHeader::new(0, 0.0), &hand, &mut buf),
            Err(PlanError::BadFinger { step: 1 })
        );
        // A NaN time is not finite before it is out of order, in every format.
        let arm = [
            ArmStep {
                t_s: 1.0,
                joints_rad: heapless::Vec::from_slice(&[0.0; 2]).unwrap(),
            },
            ArmStep {
                t_s: f32::NAN,
                joints_rad: heapless::Vec::from_slice(&[0.0; 2]).unwrap(),
            },
        ];
        assert_eq!(
            encode_into::<Arm>(&ArmHeader::new(4, 2, 0, 0.0), &arm, &mut buf),
            Err(PlanError::NotFinite { step: 1 })
        );
    }
}
