//! Plan player: reads the committed hand trajectory ([`protocol::trajectory`]) in
//! place (one step at a time, no allocation), interpolates the fingertip targets at the control rate, starts on a
//! sync tick shared with the ARC boards, and pauses/aborts by ramping the plan time
//! scale down to zero (the hand decelerates along the path instead of stopping dead).
//!
//! Plan time: `t = (now - t0) - lost`, where `t0` is the local time of the start tick
//! (`sync.at_us + (start_tick - sync.tick) * sync_period`, re-evaluated from every new
//! sync point while armed) and `lost` integrates `(1 - s) dt` of the time scale
//! `s in [0, 1]`; while `s = 1` the plan stays locked to the shared sync time base.
//! Only syncs received after the `StartAtTick` count: the host numbers its ticks from 1
//! in every session, so a sync kept from an earlier session can carry a tick past the
//! new start and would jump the plan ahead.

use node_shell::SyncPoint;
use protocol::messages::{ExecState, ExecStatus};
use protocol::plan::PlanError;
use protocol::trajectory::{Hand, HandHeader, HandReader, HandStep, step_at};

use crate::FINGERS;

/// What ended (or is ending) a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ramp {
    None,
    Pause,
    Abort,
}

/// Why an execution command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExecError {
    /// No committed plan.
    NoPlan,
    /// The plan does not parse.
    Plan(PlanError),
    /// Command not valid in the current state.
    WrongState,
}

#[derive(Clone, Copy, Debug)]
struct Cursor {
    /// Index of step `a`.
    k: u32,
    a: HandStep,
    b: HandStep,
    /// Byte offset (in the plan) of the step after `b`.
    next_offset: usize,
}

/// The plan player.
#[derive(Clone, Debug)]
pub struct PlanPlayer {
    state: ExecState,
    header: Option<HandHeader>,
    plan_len: usize,
    steps_offset: usize,
    cursor: Option<Cursor>,
    start_tick: u32,
    /// Reception time of the latest sync when the plan was armed: only later ones
    /// place the start.
    armed_after_us: Option<u64>,
    t0_us: Option<u64>,
    last_us: Option<u64>,
    lost_s: f64,
    scale: f64,
    ramp: Ramp,
    t_plan_s: f64,
    sync_period_us: u32,
    ramp_time_s: f64,
    aborted_event: bool,
}

fn decode_step(plan: &[u8], offset: usize) -> Result<(HandStep, usize), PlanError> {
    step_at::<Hand>(plan, offset)
}

/// Interpolated plan point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanTargets {
    /// Fingertip centres in the palm frame, m.
    pub tips_palm_m: [[f64; 3]; FINGERS],
    /// The plan's joint angles (IK branch hint), rad.
    pub q_rad: [[f64; 3]; FINGERS],
}

fn lerp3(a: &[[f32; 3]; FINGERS], b: &[[f32; 3]; FINGERS], u: f64) -> [[f64; 3]; FINGERS] {
    core::array::from_fn(|f| {
        core::array::from_fn(|i| {
            let (pa, pb) = (a[f][i] as f64, b[f][i] as f64);
            pa + u * (pb - pa)
        })
    })
}

fn lerp_tips(a: &HandStep, b: &HandStep, t_s: f64) -> PlanTargets {
    let (ta, tb) = (a.t_s as f64, b.t_s as f64);
    let u = if tb > ta {
        ((t_s - ta) / (tb - ta)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    PlanTargets {
        tips_palm_m: lerp3(&a.fingertip_palm_m, &b.fingertip_palm_m, u),
        q_rad: lerp3(&a.finger_joints_rad, &b.finger_joints_rad, u),
    }
}

impl PlanPlayer {
    /// Default time-scale ramp for pause and abort, s.
    pub const DEFAULT_RAMP_S: f64 = 0.1;

    /// An idle player; `sync_period_us` is the length of one sync tick.
    pub fn new(sync_period_us: u32) -> Self {
        PlanPlayer {
            state: ExecState::Idle,
            header: None,
            plan_len: 0,
            steps_offset: 0,
            cursor: None,
            start_tick: 0,
            armed_after_us: None,
            t0_us: None,
            last_us: None,
            lost_s: 0.0,
            scale: 0.0,
            ramp: Ramp::None,
            t_plan_s: 0.0,
            sync_period_us: sync_period_us.max(1),
            ramp_time_s: Self::DEFAULT_RAMP_S,
            aborted_event: false,
        }
    }

    /// Sync tick length, us.
    pub fn sync_period_us(&self) -> u32 {
        self.sync_period_us
    }

    /// Set the sync tick length, us (>= 1).
    pub fn set_sync_period_us(&mut self, us: u32) {
        self.sync_period_us = us.max(1);
    }

    /// Pause/abort ramp time, s.
    pub fn set_ramp_time_s(&mut self, s: f64) {
        self.ramp_time_s = s.max(1e-3);
    }

    /// State.
    pub fn state(&self) -> ExecState {
        self.state
    }

    /// Current plan time, s.
    pub fn plan_time_s(&self) -> f64 {
        self.t_plan_s
    }

    /// Current time scale (1 = nominal speed).
    pub fn time_scale(&self) -> f64 {
        self.scale
    }

    /// Index of the current step.
    pub fn step(&self) -> u32 {
        self.cursor.map_or(0, |c| c.k)
    }

    /// Status report for sync tick `tick`.
    pub fn status(&self, tick: u32) -> ExecStatus {
        ExecStatus {
            state: self.state,
            step: self.step(),
            tick,
        }
    }

    /// A hand trajectory was committed: check it and go idle.
    pub fn load(&mut self, plan: &[u8]) -> Result<(), PlanError> {
        self.state = ExecState::Idle;
        self.cursor = None;
        self.header = None;
        let reader = HandReader::new(plan)?;
        reader.validate()?;
        self.header = Some(*reader.header());
        self.plan_len = plan.len();
        self.steps_offset = reader.steps_offset();
        Ok(())
    }

    fn rewind(&mut self, plan: &[u8]) -> Result<(), PlanError> {
        let header = self.header.ok_or(PlanError::Empty)?;
        let (a, off) = decode_step(plan, self.steps_offset)?;
        let (b, next) = if header.step_count > 1 {
            decode_step(plan, off)?
        } else {
            (a, off)
        };
        self.cursor = Some(Cursor {
            k: 0,
            a,
            b,
            next_offset: next,
        });
        Ok(())
    }

    /// `StartAtTick`: arm the plan to start when the sync tick reaches `tick`, counting
    /// only syncs received after `latest_sync` (the sync point the board holds now).
    pub fn start_at_tick(
        &mut self,
        tick: u32,
        plan: Option<&[u8]>,
        latest_sync: Option<SyncPoint>,
    ) -> Result<(), ExecError> {
        let plan = plan.ok_or(ExecError::NoPlan)?;
        if matches!(self.state, ExecState::Running | ExecState::Paused) {
            return Err(ExecError::WrongState);
        }
        if self.header.is_none() || self.plan_len != plan.len() {
            self.load(plan).map_err(ExecError::Plan)?;
        }
        self.rewind(plan).map_err(ExecError::Plan)?;
        self.start_tick = tick;
        self.armed_after_us = latest_sync.map(|s| s.at_us);
        self.t0_us = None;
        self.last_us = None;
        self.lost_s = 0.0;
        self.scale = 1.0;
        self.ramp = Ramp::None;
        self.t_plan_s = 0.0;
        self.state = ExecState::Armed;
        Ok(())
    }

    /// `Pause`: ramp the time scale to 0 and hold there.
    pub fn pause(&mut self) -> Result<(), ExecError> {
        match self.state {
            ExecState::Running => {
                self.ramp = Ramp::Pause;
                self.state = ExecState::Paused;
                Ok(())
            }
            ExecState::Paused => Ok(()),
            _ => Err(ExecError::WrongState),
        }
    }

    /// `Resume`: ramp the time scale back to 1.
    pub fn resume(&mut self) -> Result<(), ExecError> {
        if self.state == ExecState::Paused && self.ramp != Ramp::Abort {
            self.ramp = Ramp::None;
            self.state = ExecState::Running;
            Ok(())
        } else {
            Err(ExecError::WrongState)
        }
    }

    /// `Abort`: ramp down and end the run (`Aborted` once the scale reached 0; at once
    /// if not moving). Returns true when the run is over immediately.
    pub fn abort(&mut self) -> bool {
        match self.state {
            ExecState::Running | ExecState::Paused if self.scale > 0.0 => {
                self.ramp = Ramp::Abort;
                false
            }
            _ => {
                self.state = ExecState::Aborted;
                self.ramp = Ramp::None;
                self.aborted_event = true;
                true
            }
        }
    }

    /// Drop the run at once (faults, safe state).
    pub fn stop(&mut self) {
        if !matches!(self.state, ExecState::Idle | ExecState::Done) {
            self.state = ExecState::Aborted;
        }
        self.ramp = Ramp::None;
        self.scale = 0.0;
    }

    /// True once after an abort completed (the ramp reached zero): the hand should
    /// now hold at minimum pretension.
    pub fn take_aborted(&mut self) -> bool {
        core::mem::take(&mut self.aborted_event)
    }

    /// Whether an abort ramp is in progress.
    pub fn aborting(&self) -> bool {
        self.ramp == Ramp::Abort && self.state != ExecState::Aborted
    }

    /// One interpolation step at local time `now_us`: the fingertip targets (palm
    /// frame, m) with the plan's joint angles, or `None` when the player has nothing to say (idle, done, aborted).
    pub fn update(
        &mut self,
        now_us: u64,
        sync: Option<SyncPoint>,
        plan: Option<&[u8]>,
    ) -> Result<Option<PlanTargets>, PlanError> {
        let Some(plan) = plan else {
            if !matches!(
                self.state,
                ExecState::Idle | ExecState::Done | ExecState::Aborted
            ) {
                self.stop();
            }
            return Ok(None);
        };
        let Some(header) = self.header else {
            return Ok(None);
        };
        match self.state {
            ExecState::Idle | ExecState::Done | ExecState::Aborted => return Ok(None),
            ExecState::Armed => {
                if let Some(s) = sync
                    && self.armed_after_us.is_none_or(|armed| s.at_us > armed)
                {
                    let dt_ticks = self.start_tick as i64 - s.tick as i64;
                    let t0 = s.at_us as i64 + dt_ticks * self.sync_period_us as i64;
                    self.t0_us = Some(t0.max(0) as u64);
                }
                match self.t0_us {
                    Some(t0) if now_us >= t0 => {
                        self.state = ExecState::Running;
                        self.last_us = Some(t0);
                    }
                    _ => {
                        // Approach: hold the first step's targets.
                        let c = self.cursor.ok_or(PlanError::Empty)?;
                        return Ok(Some(lerp_tips(&c.a, &c.a, 0.0)));
                    }
                }
            }
            ExecState::Running | ExecState::Paused => {}
        }
        // Time scale ramps.
        let last = self.last_us.unwrap_or(now_us);
        let dt_s = now_us.saturating_sub(last) as f64 * 1e-6;
        self.last_us = Some(now_us);
        let target = if self.ramp == Ramp::None { 1.0 } else { 0.0 };
        let rate = dt_s / self.ramp_time_s;
        let old = self.scale;
        self.scale = if target > old {
            (old + rate).min(target)
        } else {
            (old - rate).max(target)
        };
        self.lost_s += (1.0 - 0.5 * (old + self.scale)) * dt_s;
        if self.scale == 0.0 && self.ramp == Ramp::Abort {
            self.state = ExecState::Aborted;
            self.ramp = Ramp::None;
            self.aborted_event = true;
        }
        let t0 = self.t0_us.unwrap_or(now_us);
        self.t_plan_s = (now_us.saturating_sub(t0) as f64 * 1e-6 - self.lost_s).max(0.0);
        let duration = header.duration_s as f64;
        // Advance the cursor to the segment containing t.
        let mut c = self.cursor.ok_or(PlanError::Empty)?;
        while self.t_plan_s >= c.b.t_s as f64 && c.k + 2 < header.step_count {
            let (next, off) = decode_step(plan, c.next_offset)?;
            c.a = c.b;
            c.b = next;
            c.next_offset = off;
            c.k += 1;
        }
        self.cursor = Some(c);
        let t = self.t_plan_s.min(duration);
        if self.t_plan_s >= duration && self.state == ExecState::Running {
            self.state = ExecState::Done;
            c.k = header.step_count - 1;
            self.cursor = Some(c);
            return Ok(Some(lerp_tips(&c.a, &c.b, duration)));
        }
        Ok(Some(lerp_tips(&c.a, &c.b, t)))
    }
}
