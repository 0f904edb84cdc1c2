//! Per-board trajectories: what each board is uploaded and executes, split from a
//! whole [`crate::plan`] on the host ([`crate::plan::Plan::split`]).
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
//! header; in-place readers that validate as they go ([`Reader`]). The object pose
//! stays on the host (no board needs it). The JSON mirrors are the serde forms of
//! [`ArmTrajectory`] and [`HandTrajectory`] (feature `std`).
//!
//! A board checks at commit that the content is its own kind ([`ContentKind::of`]
//! sniffs the magic): valid content of another kind (a whole plan, the other board's
//! joints) is refused with [`NackReason::WrongContent`], anything malformed with
//! [`NackReason::Invalid`] ([`nack_reason`]).

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::messages::NackReason;
use crate::plan::{ARM_JOINTS, FINGER_JOINTS, FINGERS, NO_SLIDING_FINGER, PLAN_MAGIC, PlanError};

/// First bytes of an arm trajectory.
pub const ARM_MAGIC: [u8; 4] = *b"VARM";
/// First bytes of a hand trajectory.
pub const HAND_MAGIC: [u8; 4] = *b"VHND";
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
pub const ARM_SCHEMA_HASH: u32 = crate::plan::fnv1a32(ARM_SCHEMA.as_bytes());

/// Field-by-field description of the hand trajectory.
pub const HAND_SCHEMA: &str = "HandHeader{magic:[u8;4],format_version:u16,schema_hash:u32,\
step_count:u32,duration_s:f32}HandStep{t_s:f32,sliding_finger:u8,\
fingertip_palm_m:[[f32;3];3],finger_joints_rad:[[f32;3];3]}";
/// FNV-1a (32 bit) of [`HAND_SCHEMA`].
pub const HAND_SCHEMA_HASH: u32 = crate::plan::fnv1a32(HAND_SCHEMA.as_bytes());

/// What an uploaded plan-target content is, from its magic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContentKind {
    /// A whole plan ([`crate::plan`]).
    Plan,
    /// An ARC board's arm trajectory.
    Arm,
    /// The tendon controller's hand trajectory.
    Hand,
}

impl ContentKind {
    /// The kind named by the first four bytes, if any.
    pub fn of(bytes: &[u8]) -> Option<ContentKind> {
        match bytes.get(..4)? {
            m if m == PLAN_MAGIC => Some(ContentKind::Plan),
            m if m == ARM_MAGIC => Some(ContentKind::Arm),
            m if m == HAND_MAGIC => Some(ContentKind::Hand),
            _ => None,
        }
    }
}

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

/// One trajectory kind: its header and step types and their checks.
pub trait Format {
    /// Header type.
    type Header: Copy + Serialize + DeserializeOwned;
    /// Step type.
    type Step: Clone + Serialize + DeserializeOwned;
    /// The kind.
    const KIND: ContentKind;
    /// Magic bytes.
    const MAGIC: [u8; 4];
    /// Schema hash.
    const SCHEMA_HASH: u32;
    /// Largest encoded header, bytes.
    const HEADER_MAX: usize;
    /// Format version, schema hash, step count and duration of a header.
    fn common(header: &Self::Header) -> (u16, u32, u32, f32);
    /// A header like `template` for `step_count` steps ending at `duration_s`.
    fn with_counts(template: &Self::Header, step_count: u32, duration_s: f32) -> Self::Header;
    /// Kind-specific header checks.
    fn check_header(header: &Self::Header) -> Result<(), PlanError>;
    /// Kind-specific step checks (finite values, sizes, ranges).
    fn check_step(header: &Self::Header, step: &Self::Step, index: u32) -> Result<(), PlanError>;
    /// Time of a step, s.
    fn t_s(step: &Self::Step) -> f32;
}

/// The arm trajectory format.
#[derive(Clone, Copy, Debug)]
pub struct Arm;

/// The hand trajectory format.
#[derive(Clone, Copy, Debug)]
pub struct Hand;

impl Format for Arm {
    type Header = ArmHeader;
    type Step = ArmStep;
    const KIND: ContentKind = ContentKind::Arm;
    const MAGIC: [u8; 4] = ARM_MAGIC;
    const SCHEMA_HASH: u32 = ARM_SCHEMA_HASH;
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4 + 1 + 1;
    fn common(h: &ArmHeader) -> (u16, u32, u32, f32) {
        (h.format_version, h.schema_hash, h.step_count, h.duration_s)
    }
    fn with_counts(t: &ArmHeader, step_count: u32, duration_s: f32) -> ArmHeader {
        ArmHeader {
            step_count,
            duration_s,
            ..*t
        }
    }
    fn check_header(h: &ArmHeader) -> Result<(), PlanError> {
        let n = h.joint_count as usize;
        if n == 0 || n > ARM_AXES_MAX || h.first_joint as usize + n > ARM_JOINTS {
            return Err(PlanError::BadJoints);
        }
        Ok(())
    }
    fn check_step(h: &ArmHeader, s: &ArmStep, index: u32) -> Result<(), PlanError> {
        if s.joints_rad.len() != h.joint_count as usize {
            return Err(PlanError::Malformed { step: Some(index) });
        }
        if !s.t_s.is_finite() || !s.joints_rad.iter().all(|v| v.is_finite()) {
            return Err(PlanError::NotFinite { step: index });
        }
        Ok(())
    }
    fn t_s(s: &ArmStep) -> f32 {
        s.t_s
    }
}

impl Format for Hand {
    type Header = HandHeader;
    type Step = HandStep;
    const KIND: ContentKind = ContentKind::Hand;
    const MAGIC: [u8; 4] = HAND_MAGIC;
    const SCHEMA_HASH: u32 = HAND_SCHEMA_HASH;
    const HEADER_MAX: usize = 4 + 3 + 5 + 5 + 4;
    fn common(h: &HandHeader) -> (u16, u32, u32, f32) {
        (h.format_version, h.schema_hash, h.step_count, h.duration_s)
    }
    fn with_counts(t: &HandHeader, step_count: u32, duration_s: f32) -> HandHeader {
        HandHeader {
            step_count,
            duration_s,
            ..*t
        }
    }
    fn check_header(_: &HandHeader) -> Result<(), PlanError> {
        Ok(())
    }
    fn check_step(_: &HandHeader, s: &HandStep, index: u32) -> Result<(), PlanError> {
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
        Ok(())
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

/// Decode the step at byte `offset` of `bytes`: the step and the offset after it.
pub fn step_at<F: Format>(bytes: &[u8], offset: usize) -> Result<(F::Step, usize), PlanError> {
    let malformed = PlanError::Malformed { step: None };
    let rest = bytes.get(offset..).ok_or(malformed)?;
    let (step, after): (F::Step, _) = postcard::take_from_bytes(rest).map_err(|_| malformed)?;
    Ok((step, bytes.len() - after.len()))
}

/// Reads an encoded trajectory of format `F` in place, validating as it goes.
#[derive(Clone, Copy, Debug)]
pub struct Reader<'a, F: Format> {
    header: F::Header,
    bytes: &'a [u8],
    steps_offset: usize,
}

/// Reader of arm trajectories.
pub type ArmReader<'a> = Reader<'a, Arm>;
/// Reader of hand trajectories.
pub type HandReader<'a> = Reader<'a, Hand>;

impl<'a, F: Format> Reader<'a, F> {
    /// Parse and check the header; steps are checked by [`Reader::validate`] and while
    /// iterating. Content of another known kind is [`PlanError::WrongKind`].
    pub fn new(bytes: &'a [u8]) -> Result<Self, PlanError> {
        match ContentKind::of(bytes) {
            Some(k) if k == F::KIND => {}
            Some(found) => return Err(PlanError::WrongKind { found }),
            None => return Err(PlanError::NotAPlan),
        }
        let (header, rest): (F::Header, _) =
            postcard::take_from_bytes(bytes).map_err(|_| PlanError::Malformed { step: None })?;
        let (version, schema_hash, step_count, _) = F::common(&header);
        if version != TRAJECTORY_FORMAT_VERSION {
            return Err(PlanError::UnsupportedVersion(version));
        }
        if schema_hash != F::SCHEMA_HASH {
            return Err(PlanError::SchemaMismatch {
                found: schema_hash,
                expected: F::SCHEMA_HASH,
            });
        }
        if step_count == 0 {
            return Err(PlanError::Empty);
        }
        F::check_header(&header)?;
        Ok(Reader {
            header,
            bytes,
            steps_offset: bytes.len() - rest.len(),
        })
    }

    /// The header.
    pub fn header(&self) -> &F::Header {
        &self.header
    }

    /// Number of steps.
    pub fn step_count(&self) -> u32 {
        F::common(&self.header).2
    }

    /// Byte offset of the first step (for [`step_at`]).
    pub fn steps_offset(&self) -> usize {
        self.steps_offset
    }

    /// Check every step, the time order, the duration and the absence of trailing
    /// bytes.
    pub fn validate(&self) -> Result<(), PlanError> {
        let mut offset = self.steps_offset;
        let mut previous: Option<f32> = None;
        for i in 0..self.step_count() {
            let (step, next) = step_at::<F>(self.bytes, offset)
                .map_err(|_| PlanError::Malformed { step: Some(i) })?;
            F::check_step(&self.header, &step, i)?;
            let t = F::t_s(&step);
            if previous.is_some_and(|p| t <= p) {
                return Err(PlanError::TimeNotIncreasing { step: i });
            }
            previous = Some(t);
            offset = next;
        }
        if offset != self.bytes.len() {
            return Err(PlanError::TrailingBytes);
        }
        if previous != Some(F::common(&self.header).3) {
            return Err(PlanError::DurationMismatch);
        }
        Ok(())
    }

    /// Iterate over the steps (stops being useful at the first malformed one).
    pub fn steps(&self) -> impl Iterator<Item = Result<F::Step, PlanError>> + 'a {
        let bytes = self.bytes;
        let mut offset = self.steps_offset;
        (0..self.step_count()).map(move |i| {
            let (step, next) =
                step_at::<F>(bytes, offset).map_err(|_| PlanError::Malformed { step: Some(i) })?;
            offset = next;
            Ok(step)
        })
    }
}

/// Encode `steps` under a header like `template` (its counts are set from the steps)
/// into `buf`; returns the bytes used.
pub fn encode_into<'s, F: Format>(
    template: &F::Header,
    steps: impl IntoIterator<Item = &'s F::Step>,
    buf: &mut [u8],
) -> Result<usize, PlanError>
where
    F::Step: 's,
{
    F::check_header(template)?;
    // Steps go after room for the largest header, which is then moved up to them.
    if buf.len() < F::HEADER_MAX {
        return Err(PlanError::BufferTooSmall);
    }
    let (mut used, mut count, mut duration_s) = (0, 0u32, 0.0);
    let mut previous: Option<f32> = None;
    for step in steps {
        F::check_step(template, step, count)?;
        let t = F::t_s(step);
        if previous.is_some_and(|p| t <= p) {
            return Err(PlanError::TimeNotIncreasing { step: count });
        }
        previous = Some(t);
        duration_s = t;
        used += postcard::to_slice(step, &mut buf[F::HEADER_MAX + used..])
            .map_err(|_| PlanError::BufferTooSmall)?
            .len();
        count += 1;
    }
    if count == 0 {
        return Err(PlanError::Empty);
    }
    let header = F::with_counts(template, count, duration_s);
    let mut hbuf = [0u8; 32];
    let hlen = postcard::to_slice(&header, &mut hbuf)
        .map_err(|_| PlanError::BufferTooSmall)?
        .len();
    buf.copy_within(F::HEADER_MAX..F::HEADER_MAX + used, hlen);
    buf[..hlen].copy_from_slice(&hbuf[..hlen]);
    Ok(hlen + used)
}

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
fn encode_vec<F: Format>(
    header: &F::Header,
    steps: &[F::Step],
    step_max: usize,
) -> Result<std::vec::Vec<u8>, PlanError> {
    let mut buf = std::vec![0u8; F::HEADER_MAX + steps.len() * step_max];
    let n = encode_into::<F>(header, steps, &mut buf)?;
    buf.truncate(n);
    Ok(buf)
}

#[cfg(feature = "std")]
fn decode_vec<F: Format>(bytes: &[u8]) -> Result<(F::Header, std::vec::Vec<F::Step>), PlanError> {
    let reader = Reader::<F>::new(bytes)?;
    reader.validate()?;
    Ok((*reader.header(), reader.steps().collect::<Result<_, _>>()?))
}

#[cfg(feature = "std")]
impl ArmTrajectory {
    /// The compact upload form.
    pub fn encode(&self) -> Result<std::vec::Vec<u8>, PlanError> {
        encode_vec::<Arm>(&self.header, &self.steps, 4 + 1 + 4 * ARM_AXES_MAX)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let (header, steps) = decode_vec::<Arm>(bytes)?;
        Ok(ArmTrajectory { header, steps })
    }
}

#[cfg(feature = "std")]
impl HandTrajectory {
    /// The compact upload form.
    pub fn encode(&self) -> Result<std::vec::Vec<u8>, PlanError> {
        encode_vec::<Hand>(&self.header, &self.steps, 4 + 1 + 4 * 18)
    }

    /// Decode and validate the compact form.
    pub fn decode(bytes: &[u8]) -> Result<Self, PlanError> {
        let (header, steps) = decode_vec::<Hand>(bytes)?;
        Ok(HandTrajectory { header, steps })
    }
}
