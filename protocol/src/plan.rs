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

pub use crate::content::{
    ARM_JOINTS, FINGER_JOINTS, FINGERS, NO_SLIDING_FINGER, PLAN_MAGIC, PlanError, fnv1a32,
};
use crate::content::{Format, Reader, check_time, impl_header};

/// Plan format version; bumped on any incompatible change.
pub const PLAN_FORMAT_VERSION: u16 = 1;

/// Field-by-field description of the encoded step; its hash is in every header, so a
/// board rejects plans written for another layout. Change it with the structs.
pub const PLAN_SCHEMA: &str = "PlanHeader{magic:[u8;4],format_version:u16,schema_hash:u32,\
step_count:u32,duration_s:f32}PlanStep{t_s:f32,object_pose_world:Pose{pos_m:[f32;3],\
quat_wxyz:[f32;4]},sliding_finger:u8,fingertip_palm_m:[[f32;3];3],\
finger_joints_rad:[[f32;3];3],arm_joints_rad:[f32;6]}";

/// FNV-1a (32 bit) of [`PLAN_SCHEMA`].
pub const PLAN_SCHEMA_HASH: u32 = fnv1a32(PLAN_SCHEMA.as_bytes());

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

impl PlanStep {
    fn floats(&self) -> impl Iterator<Item = f32> + '_ {
        core::iter::once(self.t_s)
            .chain(self.object_pose_world.pos_m)
            .chain(self.object_pose_world.quat_wxyz)
            .chain(self.fingertip_palm_m.iter().flatten().copied())
            .chain(self.finger_joints_rad.iter().flatten().copied())
            .chain(self.arm_joints_rad)
    }
}

impl_header!(PlanHeader);

/// The whole-plan format (magic `VPLN`).
#[derive(Clone, Copy, Debug)]
pub struct PlanFormat;

impl Format for PlanFormat {
    type Header = PlanHeader;
    type Step = PlanStep;
    const KIND: crate::content::ContentKind = crate::content::ContentKind::Plan;
    const FORMAT_VERSION: u16 = PLAN_FORMAT_VERSION;
    const SCHEMA_HASH: u32 = PLAN_SCHEMA_HASH;
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4;
    fn check_step(
        _: &PlanHeader,
        step: &PlanStep,
        index: u32,
        previous_t_s: Option<f32>,
    ) -> Result<(), PlanError> {
        if !step.floats().all(f32::is_finite) {
            return Err(PlanError::NotFinite { step: index });
        }
        check_time(step.t_s, previous_t_s, index)?;
        if step.sliding_finger != NO_SLIDING_FINGER && step.sliding_finger as usize >= FINGERS {
            return Err(PlanError::BadFinger { step: index });
        }
        Ok(())
    }
    fn t_s(step: &PlanStep) -> f32 {
        step.t_s
    }
}

/// Reads an encoded plan in place, validating as it goes: [`Reader::new`] checks the
/// header, [`Reader::validate`] and the iteration the steps.
pub type PlanReader<'a> = Reader<'a, PlanFormat>;

/// Validate an encoded plan completely (the upload content check).
pub fn validate(bytes: &[u8]) -> Result<(), PlanError> {
    PlanReader::new(bytes)?.validate()
}

/// Encode a header and its steps into `buf`; returns the bytes used.
pub fn encode_into<'s>(
    steps: impl IntoIterator<Item = &'s PlanStep>,
    buf: &mut [u8],
) -> Result<usize, PlanError> {
    crate::content::encode_into::<PlanFormat>(&PlanHeader::new(0, 0.0), steps, buf)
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
        // 4 bytes per float, 1 per u8, plus headroom for the header. The header is
        // written anew from the steps, in the current format.
        let room = 64 + self.steps.len() * core::mem::size_of::<PlanStep>() * 2;
        crate::content::encode_vec::<PlanFormat>(&PlanHeader::new(0, 0.0), &self.steps, room)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let (header, steps) = crate::content::decode_vec::<PlanFormat>(bytes)?;
        Ok(Plan { header, steps })
    }
}
