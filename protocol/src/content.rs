//! What every plan-target content format shares: the kinds and their magics, the
//! schema hash, the hand and arm dimensions, the error type, and the in-place
//! reader and encoder that serve each format.
//!
//! A format ([`Format`]) is a postcard header followed by `step_count` postcard
//! steps, nothing after. The header starts with a magic ([`ContentKind::of`] tells
//! the kind from it), a format version and the FNV-1a hash ([`fnv1a32`]) of a schema
//! string that lists every field, and carries the step count and the duration (the
//! last step's time). [`Reader`] checks a header and then every step in place,
//! without allocating; [`encode_into`] writes one with the same checks.
//!
//! [`crate::plan`] (the whole plan) and [`crate::trajectory`] (the boards' parts)
//! each define their header and step types and implement [`Format`] for them; this
//! module knows neither of them.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// First bytes of a whole plan.
pub const PLAN_MAGIC: [u8; 4] = *b"VPLN";
/// First bytes of an arm trajectory.
pub const ARM_MAGIC: [u8; 4] = *b"VARM";
/// First bytes of a hand trajectory.
pub const HAND_MAGIC: [u8; 4] = *b"VHND";

/// Number of fingers of the hand.
pub const FINGERS: usize = 3;
/// Actuated joints per finger.
pub const FINGER_JOINTS: usize = 3;
/// Arm joints.
pub const ARM_JOINTS: usize = 6;
/// Marker for "no sliding finger in this step".
pub const NO_SLIDING_FINGER: u8 = u8::MAX;

/// FNV-1a, 32 bit (the schema hash of every header).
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

/// Why a plan or trajectory was rejected.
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
        found: ContentKind,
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

/// The header fields every format has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Common {
    /// Format version.
    pub format_version: u16,
    /// Schema hash.
    pub schema_hash: u32,
    /// Number of steps that follow.
    pub step_count: u32,
    /// Time of the last step, seconds.
    pub duration_s: f32,
}

/// A format's header: a struct with the fields of [`Common`] (and its own).
pub trait Header: Copy + Serialize + DeserializeOwned {
    /// The fields every format has.
    fn common(&self) -> Common;
    /// This header for `step_count` steps ending at `duration_s`.
    fn with_counts(&self, step_count: u32, duration_s: f32) -> Self;
}

/// Implements [`Header`] for header structs with fields `format_version`,
/// `schema_hash`, `step_count` and `duration_s`.
macro_rules! impl_header {
    ($($header:ty),+ $(,)?) => {$(
        impl $crate::content::Header for $header {
            fn common(&self) -> $crate::content::Common {
                $crate::content::Common {
                    format_version: self.format_version,
                    schema_hash: self.schema_hash,
                    step_count: self.step_count,
                    duration_s: self.duration_s,
                }
            }
            fn with_counts(&self, step_count: u32, duration_s: f32) -> Self {
                Self {
                    step_count,
                    duration_s,
                    ..*self
                }
            }
        }
    )+};
}
pub(crate) use impl_header;

/// One content format: its header and step types and their checks.
pub trait Format {
    /// Header type.
    type Header: Header;
    /// Step type.
    type Step: Clone + Serialize + DeserializeOwned;
    /// The kind (the header's magic).
    const KIND: ContentKind;
    /// Format version the reader accepts.
    const FORMAT_VERSION: u16;
    /// Schema hash the reader accepts.
    const SCHEMA_HASH: u32;
    /// Largest encoded header, bytes.
    const HEADER_MAX: usize;
    /// Kind-specific header checks (none by default).
    fn check_header(header: &Self::Header) -> Result<(), PlanError> {
        let _ = header;
        Ok(())
    }
    /// The checks of step `index` (finite values, sizes, ranges, and its time after
    /// `previous_t_s` with [`check_time`]), in the order the format reports them.
    fn check_step(
        header: &Self::Header,
        step: &Self::Step,
        index: u32,
        previous_t_s: Option<f32>,
    ) -> Result<(), PlanError>;
    /// Time of a step, s.
    fn t_s(step: &Self::Step) -> f32;
}

/// Step `index` at `t_s` after a step at `previous_t_s`: times must increase.
pub fn check_time(t_s: f32, previous_t_s: Option<f32>, index: u32) -> Result<(), PlanError> {
    if previous_t_s.is_some_and(|p| t_s <= p) {
        return Err(PlanError::TimeNotIncreasing { step: index });
    }
    Ok(())
}

/// Decode the step at byte `offset` of `bytes`: the step and the offset after it.
pub fn step_at<F: Format>(bytes: &[u8], offset: usize) -> Result<(F::Step, usize), PlanError> {
    let malformed = PlanError::Malformed { step: None };
    let rest = bytes.get(offset..).ok_or(malformed)?;
    let (step, after): (F::Step, _) = postcard::take_from_bytes(rest).map_err(|_| malformed)?;
    Ok((step, bytes.len() - after.len()))
}

/// Reads encoded content of format `F` in place, validating as it goes.
#[derive(Clone, Copy, Debug)]
pub struct Reader<'a, F: Format> {
    header: F::Header,
    bytes: &'a [u8],
    steps_offset: usize,
}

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
        let common = header.common();
        if common.format_version != F::FORMAT_VERSION {
            return Err(PlanError::UnsupportedVersion(common.format_version));
        }
        if common.schema_hash != F::SCHEMA_HASH {
            return Err(PlanError::SchemaMismatch {
                found: common.schema_hash,
                expected: F::SCHEMA_HASH,
            });
        }
        if common.step_count == 0 {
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
        self.header.common().step_count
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
            F::check_step(&self.header, &step, i, previous)?;
            previous = Some(F::t_s(&step));
            offset = next;
        }
        if offset != self.bytes.len() {
            return Err(PlanError::TrailingBytes);
        }
        if previous != Some(self.header.common().duration_s) {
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
    // The header's varint sizes depend on the counts: steps go after room for the
    // largest header, which is then moved up to them.
    if buf.len() < F::HEADER_MAX {
        return Err(PlanError::BufferTooSmall);
    }
    let (mut used, mut count, mut duration_s) = (0, 0u32, 0.0);
    let mut previous: Option<f32> = None;
    for step in steps {
        F::check_step(template, step, count, previous)?;
        let t = F::t_s(step);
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
    let header = template.with_counts(count, duration_s);
    let mut hbuf = [0u8; HEADER_BUF];
    let hlen = postcard::to_slice(&header, &mut hbuf)
        .map_err(|_| PlanError::BufferTooSmall)?
        .len();
    buf.copy_within(F::HEADER_MAX..F::HEADER_MAX + used, hlen);
    buf[..hlen].copy_from_slice(&hbuf[..hlen]);
    Ok(hlen + used)
}

/// Room for any format's encoded header ([`Format::HEADER_MAX`] of each is below).
const HEADER_BUF: usize = 32;

/// Encode into a fresh vector of `room` bytes, cut to the bytes used.
#[cfg(feature = "std")]
pub(crate) fn encode_vec<F: Format>(
    header: &F::Header,
    steps: &[F::Step],
    room: usize,
) -> Result<std::vec::Vec<u8>, PlanError> {
    let mut buf = std::vec![0u8; room];
    let n = encode_into::<F>(header, steps, &mut buf)?;
    buf.truncate(n);
    Ok(buf)
}

/// Decode and validate the whole content: header and steps.
#[cfg(feature = "std")]
pub(crate) fn decode_vec<F: Format>(
    bytes: &[u8],
) -> Result<(F::Header, std::vec::Vec<F::Step>), PlanError> {
    let reader = Reader::<F>::new(bytes)?;
    reader.validate()?;
    Ok((*reader.header(), reader.steps().collect::<Result<_, _>>()?))
}
