//! The board application: [`TendonApp`] implements [`node_shell::Application`] and
//! runs the seven processes of the [`crate::sched`] executive from
//! [`Application::poll`].

use node_shell::{AppContext, Application, SyncPoint};
use protocol::Message;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, ExecStatus, Faults, NodeState, ParamError, ParamId,
    ParamValue, Setpoint, Telemetry,
};

use crate::FINGERS;
use crate::control::{ControlParams, DriveMode, HandController};
use crate::hw::{AnalogInput, AnalogOutput, Clock, MOTORS, SafetyLines};
use crate::player::PlanPlayer;
use crate::sched::{Executive, TASKS, TaskId};
use robot_model::limits::{FINGER_JOINT_LIMITS, JointLimit};

/// Configuration of the application.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppConfig {
    /// Control law parameters.
    pub control: ControlParams,
    /// Telemetry period, ms (parameter `TelemetryPeriodMs`).
    pub telemetry_period_ms: u32,
    /// Sync tick length, us (parameter `SyncPeriodUs`).
    pub sync_period_us: u32,
    /// Period of the information exchange task, frames (ms).
    pub info_period_frames: u32,
}

impl Default for AppConfig {
    /// Default control parameters, telemetry every 20 ms, 10 ms sync ticks,
    /// information exchange every 10 ms.
    fn default() -> Self {
        AppConfig {
            control: ControlParams::default(),
            telemetry_period_ms: 20,
            sync_period_us: 10_000,
            info_period_frames: 10,
        }
    }
}

/// Counters of the application.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AppStats {
    /// Setpoints accepted.
    pub setpoints: u32,
    /// Setpoints ignored (bad finger, plan running, unreachable).
    pub setpoints_ignored: u32,
    /// Telemetry messages queued.
    pub telemetry: u32,
    /// Telemetry messages the outbox refused.
    pub telemetry_dropped: u32,
    /// Safe-state entries.
    pub safe_entries: u32,
}

/// The tendon hand board application, generic over its converters `IO` and clock `C`.
pub struct TendonApp<IO, C> {
    io: IO,
    clock: C,
    ctrl: HandController,
    player: PlanPlayer,
    exec: Executive,
    telemetry_period_ms: u32,
    pending_faults: Faults,
    safe: bool,
    hold_requested: bool,
    setpoints: [Option<[f64; 3]>; FINGERS],
    last_sync: Option<SyncPoint>,
    last_status: ExecState,
    status_counter: u32,
    last_telemetry_us: Option<u64>,
    timing_rr: usize,
    safe_since_us: Option<u64>,
    pending_safe: bool,
    now_us: u64,
    stats: AppStats,
    /// The emergency-stop chain was open at the last frame.
    estop_open: bool,
}

impl<IO: AnalogInput + AnalogOutput + SafetyLines, C: Clock> TendonApp<IO, C> {
    /// The application on converters `io` (the board's ADC/DAC or a
    /// [`crate::plant::HandPlant`]) and execution-time clock `clock`.
    pub fn new(io: IO, clock: C, config: AppConfig) -> Result<Self, crate::FirmwareError> {
        if !(1..=60_000).contains(&config.telemetry_period_ms) {
            return Err(crate::FirmwareError::InvalidParameter);
        }
        Ok(TendonApp {
            io,
            clock,
            ctrl: HandController::new(config.control)?,
            player: PlanPlayer::new(config.sync_period_us),
            exec: Executive::new(config.info_period_frames),
            telemetry_period_ms: config.telemetry_period_ms,
            pending_faults: Faults::NONE,
            safe: false,
            hold_requested: false,
            setpoints: [None; FINGERS],
            last_sync: None,
            last_status: ExecState::Idle,
            status_counter: 0,
            last_telemetry_us: None,
            timing_rr: 0,
            safe_since_us: None,
            pending_safe: false,
            estop_open: false,
            now_us: 0,
            stats: AppStats::default(),
        })
    }

    /// The converters (the plant in simulation).
    pub fn io(&self) -> &IO {
        &self.io
    }

    /// The converters, mutably (step the simulated plant here).
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// The clock, mutably.
    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }

    /// The controller.
    pub fn controller(&self) -> &HandController {
        &self.ctrl
    }

    /// The plan player.
    pub fn player(&self) -> &PlanPlayer {
        &self.player
    }

    /// The executive (timing measurements).
    pub fn executive(&self) -> &Executive {
        &self.exec
    }

    /// The executive, mutably (budgets, load injection).
    pub fn executive_mut(&mut self) -> &mut Executive {
        &mut self.exec
    }

    /// Counters.
    pub fn stats(&self) -> AppStats {
        self.stats
    }

    /// Local time the last safe state was entered, us.
    pub fn safe_since_us(&self) -> Option<u64> {
        self.safe_since_us
    }

    /// Whether the application is in its safe state (hold at minimum pretension).
    pub fn is_safe(&self) -> bool {
        self.safe
    }

    fn tick_of_now(&self) -> u32 {
        match self.last_sync {
            Some(s) => {
                let dt = self.now_us.saturating_sub(s.at_us) / self.player.sync_period_us() as u64;
                s.tick.wrapping_add(dt as u32)
            }
            None => 0,
        }
    }

    fn go_safe(&mut self) {
        self.safe = true;
        self.player.stop();
        self.setpoints = [None; FINGERS];
        if self.ctrl.mode() != DriveMode::Off {
            self.ctrl.set_mode(DriveMode::Hold);
        }
        self.safe_since_us = None;
        self.pending_safe = true;
        self.stats.safe_entries += 1;
    }

    /// The drive mode for `drive`, unless the emergency-stop chain is open: then the
    /// amplifiers have no supply and the motors are `Off`.
    fn effective_mode(&self, drive: DriveState) -> DriveMode {
        if self.estop_open {
            DriveMode::Off
        } else {
            self.desired_mode(drive)
        }
    }

    fn desired_mode(&self, drive: DriveState) -> DriveMode {
        match drive {
            DriveState::Disabled => DriveMode::Off,
            DriveState::Fault | DriveState::QuickStop => {
                if self.ctrl.mode() == DriveMode::Off {
                    DriveMode::Off
                } else {
                    DriveMode::Hold
                }
            }
            DriveState::Enabled if self.safe || self.hold_requested => DriveMode::Hold,
            DriveState::Enabled => DriveMode::Track,
        }
    }

    fn run_frame(&mut self, frame: u64, now_us: u64, ctx: &mut AppContext<'_>) {
        // Scheduler: mode decisions and bookkeeping.
        let t0 = self.clock.now_ns();
        if ctx.drive == DriveState::Fault {
            // The shell latched what we reported; report only new conditions.
            self.pending_faults = Faults::NONE;
        }
        // An open emergency-stop chain has cut the amplifiers' supply: the motors are
        // off whatever the drive state, EMERGENCY_STOP latches and, at the opening, the
        // other boards are told.
        let estop = self.io.estop_open();
        if estop {
            self.pending_faults.insert(Faults::EMERGENCY_STOP);
            if !self.estop_open {
                self.push(ctx, &Message::EmergencyStop(node_shell::lines::CHAIN_OPEN));
            }
        }
        self.estop_open = estop;
        let mode = self.effective_mode(ctx.drive);
        self.ctrl.set_mode(mode);
        for f in 0..FINGERS {
            self.io.set_amplifier_enable(f, mode != DriveMode::Off);
        }
        if self.pending_safe {
            self.safe_since_us = Some(now_us);
            self.pending_safe = false;
        }
        self.exec.finish(TaskId::Scheduler, t0, &mut self.clock);

        // Plan reader / interpolator.
        let mut plan_tips = None;
        if self.exec.due(TaskId::PlanReader, frame) {
            let t0 = self.clock.now_ns();
            match self.player.update(now_us, ctx.sync, ctx.plan) {
                Ok(t) => plan_tips = t,
                Err(_) => {
                    self.pending_faults.insert(Faults::PLAN_INVALID);
                    self.player.stop();
                }
            }
            if self.player.take_aborted() {
                self.hold_requested = true;
                self.safe_since_us = Some(now_us);
                self.ctrl.set_mode(self.effective_mode(ctx.drive));
            }
            self.exec.finish(TaskId::PlanReader, t0, &mut self.clock);
        }

        // Finger kinematics.
        for f in 0..FINGERS {
            let task = TaskId::kinematics(f);
            if !self.exec.due(task, frame) {
                continue;
            }
            let t0 = self.clock.now_ns();
            let from_plan = plan_tips.is_some();
            let (target, hint) = match plan_tips {
                Some(t) => (Some(t.tips_palm_m[f]), Some(t.q_rad[f])),
                None if self.ctrl.ready() => (self.setpoints[f].take(), None),
                None => (None, None),
            };
            if self.ctrl.kinematics(f, target, hint).is_err() {
                if from_plan {
                    self.pending_faults.insert(Faults::PLAN_INVALID);
                } else {
                    self.stats.setpoints_ignored += 1;
                }
            }
            self.exec.finish(task, t0, &mut self.clock);
        }

        // Hand control law.
        if self.exec.due(TaskId::ControlLaw, frame) {
            let t0 = self.clock.now_ns();
            self.ctrl.control(&mut self.io);
            let flags = self.ctrl.flags();
            if flags.slack {
                self.pending_faults.insert(Faults::TENDON_SLACK);
            }
            if flags.tension_limit {
                self.pending_faults.insert(Faults::TENSION_LIMIT);
            }
            if flags.position_limit {
                self.pending_faults.insert(Faults::POSITION_LIMIT);
            }
            if flags.overcurrent {
                self.pending_faults.insert(Faults::OVERCURRENT);
            }
            // Missed frames are a loop fault only while the motors are under
            // control; with them off they are counted and nothing is at stake.
            if self.exec.loop_overrun() && self.motors_under_control() {
                self.pending_faults.insert(Faults::LOOP_OVERRUN);
            }
            self.exec.note_control(now_us);
            self.exec.finish(TaskId::ControlLaw, t0, &mut self.clock);
        }

        // Robot/hand information exchange.
        if self.exec.due(TaskId::InfoExchange, frame) {
            let t0 = self.clock.now_ns();
            self.info_exchange(now_us, ctx);
            self.exec.finish(TaskId::InfoExchange, t0, &mut self.clock);
        }
    }

    fn push(&mut self, ctx: &mut AppContext<'_>, m: &Message<'_>) {
        if ctx.outbox.push(m) {
            self.stats.telemetry += 1;
        } else {
            self.stats.telemetry_dropped += 1;
        }
    }

    fn info_exchange(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        let state = self.player.state();
        self.status_counter += 1;
        // Repeated while there is an execution, done and aborted included: a lost
        // report is not final.
        let periodic = state != ExecState::Idle && self.status_counter >= 10;
        if state != self.last_status || periodic {
            self.status_counter = 0;
            self.last_status = state;
            let status = self.player.status(self.tick_of_now());
            self.push(ctx, &Message::ExecStatus(status));
        }
        let due = self
            .last_telemetry_us
            .is_none_or(|t| now_us.saturating_sub(t) >= self.telemetry_period_ms as u64 * 1000);
        if !due {
            return;
        }
        self.last_telemetry_us = Some(now_us);
        for f in 0..FINGERS {
            let tip = self.ctrl.tip_est_palm_m(f);
            let tip_palm_um = tip.map(|v| libm::round(v * 1e6) as i32);
            self.push(
                ctx,
                &Message::Telemetry(Telemetry::Fingertip {
                    finger: f as u8,
                    tip_palm_um,
                }),
            );
            let est = self.ctrl.finger(f).tension_est_n;
            let tension_cn = est.map(|t| libm::round(t * 100.0).clamp(0.0, u16::MAX as f64) as u16);
            self.push(
                ctx,
                &Message::Telemetry(Telemetry::Tendons {
                    finger: f as u8,
                    tension_cn,
                }),
            );
        }
        let task = TaskId::ALL[self.timing_rr % TASKS];
        self.timing_rr = self.timing_rr.wrapping_add(1);
        let s = self.exec.stats(task);
        self.push(
            ctx,
            &Message::Telemetry(Telemetry::Timing {
                task: task as u8,
                max_exec_us: (s.max_exec_ns / 1000).min(u32::MAX as u64) as u32,
                overruns: s.overruns,
            }),
        );
    }

    /// Whether the motors are under control (any drive mode but `Off`).
    fn motors_under_control(&self) -> bool {
        self.ctrl.mode() != DriveMode::Off
    }

    fn f32_param(v: ParamValue) -> Result<f64, ParamError> {
        match v {
            ParamValue::F32(x) if x.is_finite() => Ok(x as f64),
            ParamValue::F32(_) => Err(ParamError::OutOfRange),
            ParamValue::U32(_) => Err(ParamError::WrongType),
        }
    }
}

impl<C: Clock> TendonApp<crate::plant::HandPlant, C> {
    /// The application on a simulated hand at rest in `q0_rad` (default plant
    /// parameters, plant clock at `now_us`): what a board image without converters runs.
    /// Step the plant after every node poll with
    /// `node.app_mut().io_mut().advance_to_us(now_us)`.
    pub fn simulated(
        clock: C,
        q0_rad: [[f64; 3]; FINGERS],
        now_us: u64,
    ) -> Result<Self, crate::FirmwareError> {
        let mut plant = crate::plant::HandPlant::new(crate::plant::PlantParams::default(), q0_rad)?;
        plant.set_time_us(now_us);
        Self::new(plant, clock, AppConfig::default())
    }
}

impl<IO: AnalogInput + AnalogOutput + SafetyLines, C: Clock> Application for TendonApp<IO, C> {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        let p = self.ctrl.params();
        let f = |v: f64| Ok(ParamValue::F32(v as f32));
        match id {
            ParamId::TensionMinN => f(p.hand.tendon.t_min_n),
            ParamId::TensionMaxN => f(p.hand.tendon.t_max_n),
            ParamId::TelemetryPeriodMs => Ok(ParamValue::U32(self.telemetry_period_ms)),
            ParamId::ReadyForMotion => Ok(ParamValue::U32(u32::from(
                !self.safe && self.ctrl.mode() == DriveMode::Track,
            ))),
            ParamId::SyncPeriodUs => Ok(ParamValue::U32(self.player.sync_period_us())),
            ParamId::PositionGain(m) if (m as usize) < MOTORS => f(p.motor_kp_per_s[m as usize]),
            ParamId::VelocityGain(m) if (m as usize) < MOTORS => {
                f(p.motor_kv_a_s_per_rad[m as usize])
            }
            ParamId::VelocityIntegralGain(m) if (m as usize) < MOTORS => {
                f(p.motor_ki_a_per_rad[m as usize])
            }
            ParamId::PositionMinRad(j) if j < 3 => f(p.hand.finger.q_min_rad[j as usize]),
            ParamId::PositionMaxRad(j) if j < 3 => f(p.hand.finger.q_max_rad[j as usize]),
            _ => Err(ParamError::Unknown),
        }
    }

    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        state: NodeState,
    ) -> Result<(), ParamError> {
        let mut p = *self.ctrl.params();
        let gains_locked = state == NodeState::Operational;
        match id {
            ParamId::TelemetryPeriodMs => match value {
                ParamValue::U32(v) if (1..=60_000).contains(&v) => {
                    self.telemetry_period_ms = v;
                    return Ok(());
                }
                ParamValue::U32(_) => return Err(ParamError::OutOfRange),
                ParamValue::F32(_) => return Err(ParamError::WrongType),
            },
            ParamId::SyncPeriodUs => match value {
                ParamValue::U32(v) if (100..=1_000_000).contains(&v) => {
                    self.player.set_sync_period_us(v);
                    return Ok(());
                }
                ParamValue::U32(_) => return Err(ParamError::OutOfRange),
                ParamValue::F32(_) => return Err(ParamError::WrongType),
            },
            ParamId::TensionMinN | ParamId::TensionMaxN => {
                // Not while the motors pull against them; never wider than the hand's
                // specified range.
                if self.motors_under_control() {
                    return Err(ParamError::WrongState);
                }
                let v = Self::f32_param(value)?;
                let (lowest, highest) = robot_model::TENDON_TENSION_RANGE_N;
                if !(lowest..=highest).contains(&v) {
                    return Err(ParamError::OutOfRange);
                }
                if id == ParamId::TensionMinN {
                    p.hand.tendon.t_min_n = v;
                } else {
                    p.hand.tendon.t_max_n = v;
                }
            }
            ParamId::PositionGain(m) if (m as usize) < MOTORS => {
                if gains_locked {
                    return Err(ParamError::WrongState);
                }
                p.motor_kp_per_s[m as usize] = Self::f32_param(value)?;
            }
            ParamId::VelocityGain(m) if (m as usize) < MOTORS => {
                if gains_locked {
                    return Err(ParamError::WrongState);
                }
                p.motor_kv_a_s_per_rad[m as usize] = Self::f32_param(value)?;
            }
            ParamId::VelocityIntegralGain(m) if (m as usize) < MOTORS => {
                if gains_locked {
                    return Err(ParamError::WrongState);
                }
                p.motor_ki_a_per_rad[m as usize] = Self::f32_param(value)?;
            }
            ParamId::PositionMinRad(j) | ParamId::PositionMaxRad(j) if j < 3 => {
                return Err(ParamError::ReadOnly);
            }
            _ => return Err(ParamError::Unknown),
        }
        let gains_ok = p.motor_kp_per_s.iter().all(|v| *v >= 0.0)
            && p.motor_kv_a_s_per_rad.iter().all(|v| *v >= 0.0)
            && p.motor_ki_a_per_rad.iter().all(|v| *v >= 0.0);
        if !gains_ok {
            return Err(ParamError::OutOfRange);
        }
        self.ctrl.set_params(p).map_err(|_| ParamError::OutOfRange)
    }

    fn enter_safe_state(&mut self, faults: Faults) {
        let _ = faults;
        self.go_safe();
    }

    fn enable_drives(&mut self) -> Result<(), Faults> {
        if !self.pending_faults.is_empty() {
            return Err(self.pending_faults);
        }
        self.safe = false;
        self.hold_requested = false;
        self.ctrl.set_mode(DriveMode::Track);
        Ok(())
    }

    fn on_setpoint(&mut self, setpoint: &Setpoint) {
        match *setpoint {
            Setpoint::Fingertip {
                finger,
                tip_palm_um,
            } if (finger as usize) < FINGERS
                && !matches!(
                    self.player.state(),
                    ExecState::Armed | ExecState::Running | ExecState::Paused
                ) =>
            {
                self.setpoints[finger as usize] = Some(tip_palm_um.map(|v| v as f64 * 1e-6));
                if !self.safe {
                    self.hold_requested = false;
                }
                self.stats.setpoints += 1;
            }
            _ => self.stats.setpoints_ignored += 1,
        }
    }

    fn on_exec(&mut self, command: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        match *command {
            ExecCommand::StartAtTick { tick } => {
                if !self.safe
                    && self
                        .player
                        .start_at_tick(tick, plan, self.last_sync)
                        .is_ok()
                {
                    self.hold_requested = false;
                }
            }
            ExecCommand::Pause => {
                let _ = self.player.pause();
            }
            ExecCommand::Resume => {
                let _ = self.player.resume();
            }
            ExecCommand::Abort => {
                self.player.abort();
            }
        }
        self.last_status = self.player.state();
        self.status_counter = 0;
        self.player.status(self.tick_of_now())
    }

    fn on_plan_committed(&mut self, plan: &[u8]) {
        if self.player.load(plan).is_err() {
            self.pending_faults.insert(Faults::PLAN_INVALID);
        }
    }

    /// Only hand trajectories ([`protocol::trajectory`]) within the fingers' joint
    /// limits ([`topology::limits::check_hand`]) and the configured finger joint
    /// ranges where those are narrower.
    fn check_plan(&self, payload: &[u8]) -> Result<(), protocol::messages::NackReason> {
        let finger = &self.ctrl.params().hand.finger;
        let limits: [JointLimit; 3] = core::array::from_fn(|j| {
            FINGER_JOINT_LIMITS[j].narrowed_to(finger.q_min_rad[j], finger.q_max_rad[j])
        });
        topology::limits::check_hand(payload, &limits).map_err(|e| e.nack())
    }

    fn faults(&self) -> Faults {
        self.pending_faults
    }

    /// The next control frame.
    fn next_work_us(&self) -> Option<u64> {
        self.exec.next_frame_us()
    }

    /// The player's.
    fn time_base(&self) -> node_shell::TimeBase {
        node_shell::TimeBase::of(self.player.state())
    }

    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        self.now_us = now_us;
        if ctx.sync.is_some() {
            self.last_sync = ctx.sync;
        }
        if let Some(frame) = self.exec.begin_frame(now_us) {
            self.run_frame(frame, now_us, ctx);
        }
    }
}
