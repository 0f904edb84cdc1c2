//! Plan player: reads the committed arm trajectory ([`protocol::trajectory`], this
//! board's joints only) in place and interpolates its joint angles at the trajectory
//! rate (1 kHz).
//!
//! Interpolation is the arm trajectory's cubic Hermite spline
//! ([`protocol::interpolation`]: Catmull-Rom knot rates, zero at the first and last
//! step, so a plan starts and ends at rest): angle and rate are continuous and the
//! acceleration feed-forward is piecewise linear. Before the first step it holds the
//! first step, after the last it holds the last. Plan time starts at the sync tick of
//! `StartAtTick`, extrapolated with the local clock from the latest sync
//! (`start_us = sync.at_us - (sync.tick - start_tick) * sync_period_us`), then advances
//! with the local clock at a time-scale rate of 1. Only a sync received after the
//! `StartAtTick` can start the plan: the host numbers its ticks from 1 in every
//! session, so a sync kept from an earlier session can carry a tick past the new
//! start and would jump the reference into the plan. Pause ramps the rate to 0 over
//! [`TIME_SCALE_RAMP_S`] (the arm decelerates along the path instead of stopping
//! dead), Resume ramps it back; the rate and its change scale the rate and
//! acceleration feed-forward (`qd = r q'`, `qdd = r^2 q'' + r' q'`).
//!
//! The player writes the joints the trajectory carries (`first_joint ..`) into the
//! whole-arm [`JointReference`] and leaves the others as the application set them.

use crate::ctc::JointReference;
use protocol::interpolation::{hermite, knot_rate};
use protocol::messages::ExecState;
use protocol::trajectory::{ARM_AXES_MAX, Arm, ArmReader, ArmStep, step_at};

/// Why a plan cannot be played.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlayerError {
    /// No plan committed.
    NoPlan,
    /// The trajectory bytes do not decode (header or a step), or are not an arm
    /// trajectory.
    Malformed,
    /// The plan's first step is too far from where the axes are.
    StartTooFar,
}

impl core::fmt::Display for PlayerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            PlayerError::NoPlan => "no plan committed",
            PlayerError::Malformed => "plan does not decode",
            PlayerError::StartTooFar => "plan starts too far from the current position",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for PlayerError {}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Knot {
    t_s: f64,
    /// Angles of the trajectory's joints, by position in the step.
    q_rad: [f64; ARM_AXES_MAX],
}

impl From<&ArmStep> for Knot {
    fn from(s: &ArmStep) -> Self {
        Knot {
            t_s: s.t_s as f64,
            q_rad: core::array::from_fn(|i| s.joints_rad.get(i).map_or(0.0, |&q| q as f64)),
        }
    }
}

/// Time over which a pause slows plan time from real time to a stop (and a resume
/// back), s.
pub const TIME_SCALE_RAMP_S: f64 = 0.1;

/// Location of the steps in a committed arm trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlanInfo {
    /// Number of steps.
    pub step_count: u32,
    /// Byte offset of the first step.
    pub steps_offset: usize,
    /// Total length of the trajectory, bytes.
    pub len: usize,
    /// Arm joint index of the trajectory's first joint.
    pub first_joint: usize,
    /// Joints per step.
    pub joint_count: usize,
}

impl PlanInfo {
    /// Parse the header of an encoded arm trajectory.
    pub fn parse(plan: &[u8]) -> Result<Self, PlayerError> {
        let reader = ArmReader::new(plan).map_err(|_| PlayerError::Malformed)?;
        let h = reader.header();
        Ok(PlanInfo {
            step_count: h.step_count,
            steps_offset: reader.steps_offset(),
            len: plan.len(),
            first_joint: h.first_joint as usize,
            joint_count: h.joint_count as usize,
        })
    }
}

fn decode_step(plan: &[u8], offset: usize) -> Result<(ArmStep, usize), PlayerError> {
    step_at::<Arm>(plan, offset).map_err(|_| PlayerError::Malformed)
}

/// Interpolating reader of the committed plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanPlayer {
    state: ExecState,
    info: Option<PlanInfo>,
    start_tick: u32,
    /// Reception time of the latest sync when the plan was armed: only later ones
    /// start it.
    armed_after_us: Option<u64>,
    start_us: Option<u64>,
    last_us: u64,
    rate: f64,
    rate_change_1_s2: f64,
    index: u32,
    next_offset: usize,
    p: Knot,
    a: Knot,
    b: Knot,
    n: Knot,
    t_s: f64,
}

impl Default for PlanPlayer {
    fn default() -> Self {
        Self::new()
    }
}

impl PlanPlayer {
    /// Idle, without a plan.
    pub const fn new() -> Self {
        let k = Knot {
            t_s: 0.0,
            q_rad: [0.0; ARM_AXES_MAX],
        };
        PlanPlayer {
            state: ExecState::Idle,
            info: None,
            start_tick: 0,
            armed_after_us: None,
            start_us: None,
            last_us: 0,
            rate: 0.0,
            rate_change_1_s2: 0.0,
            index: 0,
            next_offset: 0,
            p: k,
            a: k,
            b: k,
            n: k,
            t_s: 0.0,
        }
    }

    /// Execution state.
    pub fn state(&self) -> ExecState {
        self.state
    }
    /// Index of the current plan step.
    pub fn step(&self) -> u32 {
        self.index
    }
    /// Plan time of the last sample, s.
    pub fn t_s(&self) -> f64 {
        self.t_s
    }
    /// Whether the player drives the axes (armed, running, paused or done).
    pub fn active(&self) -> bool {
        matches!(
            self.state,
            ExecState::Armed | ExecState::Running | ExecState::Paused | ExecState::Done
        )
    }

    /// A trajectory was committed: remember where its steps are; any execution stops.
    pub fn load(&mut self, plan: &[u8]) -> Result<(), PlayerError> {
        self.state = ExecState::Idle;
        self.info = None;
        self.info = Some(PlanInfo::parse(plan)?);
        Ok(())
    }

    /// The loaded trajectory's layout.
    pub fn info(&self) -> Option<PlanInfo> {
        self.info
    }

    /// First step's joint angles, rad, by position in the step (joint `first_joint +
    /// i` at `i`).
    pub fn first_q_rad(&self, plan: &[u8]) -> Result<[f64; ARM_AXES_MAX], PlayerError> {
        let info = self.checked_info(plan)?;
        let (s, _) = decode_step(plan, info.steps_offset)?;
        Ok(Knot::from(&s).q_rad)
    }

    fn checked_info(&self, plan: &[u8]) -> Result<PlanInfo, PlayerError> {
        let info = self.info.ok_or(PlayerError::NoPlan)?;
        if info.len != plan.len() {
            return Err(PlayerError::NoPlan);
        }
        Ok(info)
    }

    /// Arm: start when the sync tick reaches `start_tick`, counting only syncs received
    /// after `latest_sync` (the sync point the board holds now: `(tick, at_us)`).
    pub fn arm(
        &mut self,
        plan: &[u8],
        start_tick: u32,
        latest_sync: Option<(u32, u64)>,
    ) -> Result<(), PlayerError> {
        let info = self.checked_info(plan)?;
        let (s0, mut off) = decode_step(plan, info.steps_offset)?;
        self.a = Knot::from(&s0);
        self.p = self.a;
        self.b = self.a;
        self.n = self.a;
        if info.step_count > 1 {
            let (s1, o) = decode_step(plan, off)?;
            self.b = Knot::from(&s1);
            self.n = self.b;
            off = o;
        }
        if info.step_count > 2 {
            let (s2, o) = decode_step(plan, off)?;
            self.n = Knot::from(&s2);
            off = o;
        }
        self.next_offset = off;
        self.index = 0;
        self.start_tick = start_tick;
        self.armed_after_us = latest_sync.map(|(_, at_us)| at_us);
        self.start_us = None;
        self.rate = 0.0;
        self.rate_change_1_s2 = 0.0;
        self.t_s = 0.0;
        self.state = ExecState::Armed;
        Ok(())
    }

    /// Pause: plan time slows to a stop over [`TIME_SCALE_RAMP_S`] (the motion
    /// decelerates along the path) and holds.
    pub fn pause(&mut self, _now_us: u64) {
        if self.state == ExecState::Running {
            self.state = ExecState::Paused;
        } else if self.state == ExecState::Armed {
            self.state = ExecState::Idle;
        }
    }

    /// Resume after a pause (plan time speeds up to real time over the same ramp).
    pub fn resume(&mut self, _now_us: u64) {
        if self.state == ExecState::Paused {
            self.state = ExecState::Running;
        }
    }

    /// Drop the execution.
    pub fn abort(&mut self) {
        if self.state != ExecState::Idle {
            self.state = ExecState::Aborted;
        }
    }

    /// Advance to local time `now_us` with the latest sync point and sample the
    /// reference of the trajectory's joints into `out` (indexed by arm joint; the
    /// other joints are left as they are). Returns false while there is nothing to
    /// play (idle, armed before the start, aborted).
    pub fn sample(
        &mut self,
        plan: Option<&[u8]>,
        now_us: u64,
        sync: Option<(u32, u64)>,
        sync_period_us: u32,
        out: &mut JointReference,
    ) -> bool {
        if self.state == ExecState::Armed
            && let Some((tick, at_us)) = sync
            && self.armed_after_us.is_none_or(|armed| at_us > armed)
        {
            let ahead = tick.wrapping_sub(self.start_tick) as i32;
            if ahead >= 0 {
                let back = ahead as u64 * sync_period_us as u64;
                let start = at_us.saturating_sub(back);
                self.start_us = Some(start);
                self.t_s = now_us.saturating_sub(start) as f64 * 1e-6;
                self.last_us = now_us;
                self.rate = 1.0;
                self.state = ExecState::Running;
            }
        }
        let t = match self.state {
            ExecState::Running | ExecState::Paused => {
                // Plan time advances at `rate` (1 = real time), ramped for pauses.
                let dt = now_us.saturating_sub(self.last_us) as f64 * 1e-6;
                self.last_us = now_us;
                let target = if self.state == ExecState::Running {
                    1.0
                } else {
                    0.0
                };
                let step = dt / TIME_SCALE_RAMP_S;
                let old = self.rate;
                self.rate = if target > old {
                    (old + step).min(target)
                } else {
                    (old - step).max(target)
                };
                self.rate_change_1_s2 = if dt > 0.0 {
                    (self.rate - old) / dt
                } else {
                    0.0
                };
                self.t_s + 0.5 * (old + self.rate) * dt
            }
            ExecState::Done => self.b.t_s,
            _ => return false,
        };
        let Some(plan) = plan else {
            self.state = ExecState::Aborted;
            return false;
        };
        let Ok(info) = self.checked_info(plan) else {
            self.state = ExecState::Aborted;
            return false;
        };
        while t >= self.b.t_s && self.index + 2 < info.step_count {
            self.p = self.a;
            self.a = self.b;
            self.b = self.n;
            self.index += 1;
            if self.index + 2 < info.step_count {
                match decode_step(plan, self.next_offset) {
                    Ok((s, off)) => {
                        self.n = Knot::from(&s);
                        self.next_offset = off;
                    }
                    Err(_) => {
                        self.state = ExecState::Aborted;
                        return false;
                    }
                }
            }
        }
        self.t_s = t;
        let h = self.b.t_s - self.a.t_s;
        let moving = matches!(self.state, ExecState::Running | ExecState::Paused);
        let first = self.index == 0;
        let last = self.index + 2 >= info.step_count;
        let joints = info.joint_count.min(ARM_AXES_MAX);
        for i in 0..joints {
            let j = info.first_joint + i;
            if j >= out.q_rad.len() {
                break;
            }
            let (q, qd, qdd) = if t >= self.b.t_s || h <= 0.0 {
                (self.b.q_rad[i], 0.0, 0.0)
            } else if t <= self.a.t_s {
                (self.a.q_rad[i], 0.0, 0.0)
            } else {
                let va = if first {
                    0.0
                } else {
                    knot_rate(self.p.t_s, self.p.q_rad[i], self.b.t_s, self.b.q_rad[i])
                };
                let vb = if last {
                    0.0
                } else {
                    knot_rate(self.a.t_s, self.a.q_rad[i], self.n.t_s, self.n.q_rad[i])
                };
                hermite(
                    self.a.q_rad[i],
                    va,
                    self.b.q_rad[i],
                    vb,
                    h,
                    (t - self.a.t_s) / h,
                )
            };
            // d/dt of q(tau(t)) with d tau/dt = rate.
            out.q_rad[j] = q;
            out.qd_rad_s[j] = if moving { self.rate * qd } else { 0.0 };
            out.qdd_rad_s2[j] = if moving {
                self.rate * self.rate * qdd + self.rate_change_1_s2 * qd
            } else {
                0.0
            };
        }
        if moving && t >= self.b.t_s {
            self.index = info.step_count - 1;
            self.state = ExecState::Done;
        }
        true
    }
}
