//! The ARC board application: four axis channels behind [`BoardIo`], plugged into
//! `node_shell` as its [`Application`].
//!
//! * Axis loops at [`ArcConfig::loop_period_us`] (100 us = 10 kHz), the plan player
//!   and the model feed-forward / computed torque every
//!   [`ArcConfig::trajectory_divider`] loops (1 kHz), telemetry every
//!   `TelemetryPeriodMs` (default 10 ms): `Telemetry::Axis` per axis, and every tenth
//!   period `Telemetry::Timing` (task 0 = axis loop: worst lateness of a loop sample
//!   against its schedule in microseconds, and the number of skipped samples).
//! * Homing on the first `EnableDrives` (potentiometer + index by default); plan
//!   execution and setpoints before every axis is homed latch `Faults::NOT_HOMED`.
//! * Force control of the tool (hybrid position/force, [`crate::hybrid`]) on the board
//!   with the arm's first three joints and a force sensor: parameter `ForceAxes`
//!   selects the force-controlled base directions, `ForceReferenceN(i)` the force; the
//!   law runs at the trajectory rate on the plan's (or the holding) reference, the
//!   other board's joints at their reference, and switches bumplessly both ways.
//! * Safe state (shell: faults, e-stop, heartbeat loss, disable): the plan is aborted,
//!   every axis ramps to zero velocity at `quick_stop_decel_rad_s2`, then (drives not
//!   enabled) the brakes engage and the current is removed.
//!
//! Fault reporting to the shell: [`Application::faults`] returns faults not yet
//! latched by the shell; they are dropped once the shell has latched them
//! (`enter_safe_state` or drive state `Fault`), so `ClearFaults` works with the
//! existing shell.

use crate::adaptive::{AdaptiveConfig, SelfTuning};
use crate::axis::{
    Axis, AxisError, AxisInput, AxisLimits, AxisState, CascadeGains, DEFAULT_OMEGA_V_RAD_S,
    HomingMethod,
};
use crate::ctc::{ComputedTorque, CtcGains, JointReference, mix_state};
use crate::drive::{AxisDrive, PUMA_NOMINAL_Q_RAD, puma560_drives};
use crate::hw::{BoardIo, CHANNELS};
use crate::hybrid::{HybridController, HybridGains, HybridTarget};
use crate::player::{PlanPlayer, PlayerError};
use node_shell::{AppContext, Application};
use protocol::Message;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, ExecStatus, Faults, NackReason, NodeState, ParamError,
    ParamId, ParamValue, Setpoint, Telemetry,
};
use protocol::trajectory::BoardPart;
use robot_model::{ARM_JOINT_LIMITS, DriveTerms, JointLimit, Puma560};
use topology::ArmJoints;

/// How the board computes its axis torques.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlMode {
    /// Decentralized cascade with rate feed-forward only.
    Cascade,
    /// Cascade plus model torque feed-forward `M(q_d) qdd_d + C qd_d + g(q_d) + F(qd_d)`
    /// evaluated on the plan-desired state of the whole arm (default).
    CascadeModelFeedforward,
    /// Computed torque at the trajectory rate while a plan plays (own joints measured,
    /// the other board's at [`ArcConfig::foreign_q_rad`], see [`crate::ctc`]);
    /// holding, homing and setpoints use the cascade with model feed-forward.
    ComputedTorque,
}

/// Static configuration of a board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcConfig {
    /// Which joints this board drives.
    pub joints: ArmJoints,
    /// Control structure.
    pub mode: ControlMode,
    /// Homing method of every axis.
    pub homing: HomingMethod,
    /// Axis loop period, microseconds.
    pub loop_period_us: u32,
    /// Axis loops per trajectory (plan, model) update.
    pub trajectory_divider: u32,
    /// Limits of every axis.
    pub limits: AxisLimits,
    /// Computed-torque bandwidth, rad/s (mode `ComputedTorque`).
    pub ctc_omega_rad_s: f64,
    /// Joint angles the model assumes for the other board's joints (its trajectory
    /// carries this board's joints only), rad.
    pub foreign_q_rad: [f64; 6],
    /// Largest distance between the axes and the plan's first step at start, rad.
    pub start_tolerance_rad: f64,
    /// Run the self-tuning regulator ([`crate::adaptive`]) on every enabled axis in
    /// the cascade modes: the velocity-loop gains follow the identified inertia.
    pub adaptive: bool,
    /// Axis samples skipped in one poll (beyond [`MAX_CATCH_UP`] late ones) that
    /// latch `Faults::LOOP_OVERRUN` while an axis is under closed-loop control;
    /// 0 = never. Skips with every axis unpowered are only counted: no loop is
    /// at stake, and the fault would block the next enable for nothing.
    pub overrun_fault_samples: u32,
}

impl ArcConfig {
    /// Defaults for a board driving `joints`: 10 kHz loops, 1 kHz trajectory, model feed-forward,
    /// index homing at 0.2 rad/s.
    pub fn new(joints: ArmJoints) -> Self {
        ArcConfig {
            joints,
            mode: ControlMode::CascadeModelFeedforward,
            homing: HomingMethod::PotentiometerAndIndex { speed_rad_s: 0.2 },
            loop_period_us: 100,
            trajectory_divider: 10,
            limits: AxisLimits::default(),
            ctc_omega_rad_s: 2.0 * core::f64::consts::PI * 8.0,
            foreign_q_rad: PUMA_NOMINAL_Q_RAD,
            start_tolerance_rad: 0.05,
            adaptive: false,
            overrun_fault_samples: 10,
        }
    }
}

/// Most loop samples run in one poll to catch up; beyond that they are skipped.
pub const MAX_CATCH_UP: u32 = 20;

/// Period at which the execution status is repeated, us.
pub const STATUS_PERIOD_US: u64 = 100_000;

/// Largest force reference (`ForceReferenceN`), N: a tenth of what the PUMA's
/// shoulder and elbow can push at the tool in its working poses.
pub const FORCE_REFERENCE_MAX_N: f64 = 100.0;

/// `ForceAxes` bits: base x, y, z.
const FORCE_AXES_MASK: u32 = 0b111;

/// The ARC board application.
pub struct ArcApp<H: BoardIo> {
    hw: H,
    config: ArcConfig,
    arm: Puma560,
    axes: [Axis; CHANNELS],
    tuners: [SelfTuning; CHANNELS],
    max_current_a: [f64; CHANNELS],
    ctc: ComputedTorque,
    player: PlanPlayer,
    reference: JointReference,
    sync: Option<(u32, u64)>,
    next_tick_us: Option<u64>,
    ticks: u64,
    pending: Faults,
    reported: Faults,
    drive: DriveState,
    last_telemetry_us: u64,
    telemetry_count: u32,
    max_late_us: u32,
    overruns: u32,
    sync_period_us: u32,
    telemetry_period_ms: u32,
    rejected_setpoints: u32,
    last_exec_state: ExecState,
    /// When the execution status is repeated next (a lost report is not final).
    next_status_us: u64,
    playing: bool,
    /// The emergency-stop chain was open at the last sample.
    estop_open: bool,
    /// The chain opened since the last poll: tell the other boards.
    estop_to_announce: bool,
    /// Hybrid position/force control of the tool (boards with joints 1-3 and a
    /// force sensor only, [`ArcApp::force_capable`]).
    hybrid: HybridController,
    force_capable: bool,
    /// Force-controlled base directions (`ForceAxes`).
    force_axes: [bool; 3],
    /// Force the tool applies in them, base frame, N (`ForceReferenceN`).
    force_ref_n: [f64; 3],
    /// The force sensor's last reading, base frame, N (`ContactForceN`).
    contact_force_n: [f64; 3],
    /// The hybrid law decided this trajectory sample's torques.
    force_engaged: bool,
}

impl<H: BoardIo> ArcApp<H> {
    /// A board application on hardware `hw`. Axes start disabled and un-homed.
    pub fn new(mut hw: H, config: ArcConfig) -> Self {
        // The law needs the joints that place the tool: the shoulder and elbow.
        let force_capable = config.joints.first_joint() == 0
            && config.joints.axes() >= 3
            && hw.force_base_n().is_some();
        let arm = Puma560::standard();
        let drives = puma560_drives(&arm);
        let dt = config.loop_period_us as f64 * 1e-6;
        let axes = core::array::from_fn(|c| {
            let j = (config.joints.first_joint() + c).min(5);
            let d: AxisDrive = drives[j];
            Axis::new(d, CascadeGains::default_for(&d), config.limits, dt)
        });
        let tuners = core::array::from_fn(|c: usize| {
            let a: &Axis = &axes[c];
            SelfTuning::new(
                a,
                AdaptiveConfig::new(a.drive.inertia_nominal_kgm2, DEFAULT_OMEGA_V_RAD_S),
            )
        });
        let max_current_a = core::array::from_fn(|c| {
            drives[(config.joints.first_joint() + c).min(5)].current_limit_a
        });
        let reference = JointReference {
            q_rad: config.foreign_q_rad,
            ..JointReference::default()
        };
        ArcApp {
            hw,
            config,
            arm,
            axes,
            tuners,
            max_current_a,
            ctc: ComputedTorque::new(CtcGains::bandwidth(config.ctc_omega_rad_s, 1.0)),
            player: PlanPlayer::new(),
            reference,
            sync: None,
            next_tick_us: None,
            ticks: 0,
            pending: Faults::NONE,
            reported: Faults::NONE,
            drive: DriveState::Disabled,
            last_telemetry_us: 0,
            telemetry_count: 0,
            max_late_us: 0,
            overruns: 0,
            sync_period_us: 10_000,
            telemetry_period_ms: 10,
            rejected_setpoints: 0,
            last_exec_state: ExecState::Idle,
            next_status_us: 0,
            playing: false,
            estop_open: false,
            estop_to_announce: false,
            hybrid: HybridController::new(HybridGains::default()),
            force_capable,
            force_axes: [false; 3],
            force_ref_n: [0.0; 3],
            contact_force_n: [0.0; 3],
            force_engaged: false,
        }
    }

    /// The hardware (e.g. the simulated plant).
    pub fn hw(&self) -> &H {
        &self.hw
    }
    /// The hardware, mutably.
    pub fn hw_mut(&mut self) -> &mut H {
        &mut self.hw
    }
    /// Configuration.
    pub fn config(&self) -> &ArcConfig {
        &self.config
    }
    /// Axis of channel `c`.
    pub fn axis(&self, c: usize) -> Option<&Axis> {
        self.axes[..self.n()].get(c)
    }
    /// Axis of channel `c`, mutably (tuning, tests).
    pub fn axis_mut(&mut self, c: usize) -> Option<&mut Axis> {
        let n = self.n();
        self.axes[..n].get_mut(c)
    }
    /// Self-tuning regulator of channel `c` (active with [`ArcConfig::adaptive`]).
    pub fn tuner(&self, c: usize) -> Option<&SelfTuning> {
        self.tuners[..self.n()].get(c)
    }
    /// Plan player.
    pub fn player(&self) -> &PlanPlayer {
        &self.player
    }
    /// Whether every axis is homed.
    pub fn homed(&self) -> bool {
        self.axes[..self.n()].iter().all(|a| a.is_homed())
    }
    /// Whether every axis is homed, enabled and not moving (homing return done).
    pub fn ready_for_motion(&self) -> bool {
        self.axes[..self.n()]
            .iter()
            .all(|a| a.is_homed() && a.state() == AxisState::Enabled && !a.moving())
    }
    /// Loop samples skipped because the poll came too late.
    pub fn overruns(&self) -> u32 {
        self.overruns
    }
    /// Whether any axis is under closed-loop control (homing, tracking, stopping
    /// or holding in its fault reaction): the state in which skipped samples are a
    /// loop fault.
    pub fn closed_loop(&self) -> bool {
        self.axes.iter().any(|a| a.state().under_control())
    }
    /// Setpoints refused (not enabled, out of limits, plan running).
    pub fn rejected_setpoints(&self) -> u32 {
        self.rejected_setpoints
    }
    /// Current joint reference of the whole arm (own joints: the axis targets).
    pub fn reference(&self) -> &JointReference {
        &self.reference
    }
    /// Whether this board can control the tool's force: it drives joints 1-3 and
    /// its hardware has a force sensor.
    pub fn force_capable(&self) -> bool {
        self.force_capable
    }
    /// Whether the hybrid position/force law decides the torques now (a direction
    /// force controlled, or returning from it to its position reference).
    pub fn force_engaged(&self) -> bool {
        self.force_engaged
    }
    /// The hybrid position/force controller.
    pub fn hybrid(&self) -> &HybridController {
        &self.hybrid
    }

    /// Whether every axis is homed and enabled (not stopping, not in a fault
    /// reaction): the state force control runs in.
    fn axes_enabled(&self) -> bool {
        self.axes[..self.n()]
            .iter()
            .all(|a| a.is_homed() && a.state() == AxisState::Enabled)
    }

    /// Back to position control everywhere at once, without the return (the axes
    /// left closed-loop control or a new enable starts afresh).
    fn drop_force_task(&mut self) {
        self.force_axes = [false; 3];
        self.force_engaged = false;
        self.hybrid = HybridController::new(self.hybrid.gains);
    }

    fn n(&self) -> usize {
        self.config.joints.axes()
    }

    fn channel(&self, id_axis: u8) -> Result<usize, ParamError> {
        let c = id_axis as usize;
        if c < self.n() {
            Ok(c)
        } else {
            Err(ParamError::Unknown)
        }
    }

    /// A plan sample the axis refused. Outside the axis's position range it latches
    /// [`Faults::POSITION_LIMIT`], so the shell takes the board to its safe state and
    /// the run ends aborted: a plan step is never held in silence.
    fn note_error(&mut self, e: AxisError) {
        self.rejected_setpoints += 1;
        match e {
            AxisError::NotHomed => self.pending.insert(Faults::NOT_HOMED),
            AxisError::OutOfLimits => self.pending.insert(Faults::POSITION_LIMIT),
            _ => {}
        }
    }

    /// The safety lines, every sample: an open emergency-stop chain has cut the power
    /// stages, so every axis brakes at once ([`Axis::cut_power`]) and
    /// [`Faults::EMERGENCY_STOP`] latches; a tripped limit switch latches
    /// [`Faults::POSITION_LIMIT`] on its axis (the joint overran its software limits).
    fn safety_lines(&mut self) {
        let n = self.n();
        let open = self.hw.estop_open();
        if open {
            for a in &mut self.axes[..n] {
                a.cut_power(Faults::EMERGENCY_STOP);
            }
            self.pending.insert(Faults::EMERGENCY_STOP);
            self.estop_to_announce |= !self.estop_open;
        }
        self.estop_open = open;
        for c in 0..n {
            if self.hw.limit_tripped(c) && !self.axes[c].faults().contains(Faults::POSITION_LIMIT) {
                self.axes[c].raise_fault(Faults::POSITION_LIMIT);
            }
        }
    }

    /// Run one axis-loop sample scheduled at `t_us`.
    fn tick(&mut self, t_us: u64, plan: Option<&[u8]>) {
        self.hw.latch(t_us);
        self.safety_lines();
        let n = self.n();
        for c in 0..n {
            // Index, potentiometer and home switch only matter while homing.
            let homing = self.axes[c].state() == AxisState::Homing;
            let input = AxisInput {
                counts: self.hw.counts(c),
                index: homing && self.hw.index_pulse(c),
                potentiometer_rad: if homing {
                    self.hw.potentiometer_rad(c)
                } else {
                    0.0
                },
                home_switch: homing && self.hw.home_switch(c),
            };
            self.axes[c].sense(&input);
        }
        if self
            .ticks
            .is_multiple_of(self.config.trajectory_divider.max(1) as u64)
        {
            self.trajectory(t_us, plan);
        }
        for c in 0..CHANNELS {
            if c >= n {
                self.hw.set_amplifier_enable(c, false);
                self.hw.set_current_a(c, 0.0);
                self.hw.set_brake(c, true);
                continue;
            }
            let a = &mut self.axes[c];
            let torque_mode = (self.force_engaged
                || self.playing && self.config.mode == ControlMode::ComputedTorque)
                && a.state() == AxisState::Enabled;
            let i = if torque_mode {
                a.current_a()
            } else {
                a.control()
            };
            if self.config.adaptive && !torque_mode && a.state() == AxisState::Enabled {
                self.tuners[c].update(a);
            }
            let brake = a.braked();
            let f = a.faults();
            // The amplifier carries current only for an axis under control.
            let powered = !brake && a.state().under_control();
            self.hw.set_brake(c, brake);
            self.hw.set_amplifier_enable(c, powered);
            self.hw.set_current_a(c, if powered { i } else { 0.0 });
            if !self.reported.contains(f) {
                self.pending.insert(f);
                self.reported.insert(f);
            }
        }
        self.ticks += 1;
    }

    /// Trajectory-rate work: plan sample, model feed-forward or computed torque.
    fn trajectory(&mut self, t_us: u64, plan: Option<&[u8]>) {
        let n = self.n();
        let first = self.config.joints.first_joint();
        let playing = self.player.sample(
            plan,
            t_us,
            self.sync,
            self.sync_period_us,
            &mut self.reference,
        );
        if !playing {
            // Holding / setpoint mode: own joints follow the axis targets.
            for c in 0..n {
                self.reference.q_rad[first + c] = self.axes[c].q_ref_rad();
                self.reference.qd_rad_s[first + c] = 0.0;
                self.reference.qdd_rad_s2[first + c] = 0.0;
            }
        }
        self.playing = playing;
        if self.force_control() {
            return;
        }
        match self.config.mode {
            ControlMode::ComputedTorque if playing => {
                let q: [f64; CHANNELS] = core::array::from_fn(|c| self.axes[c].q_rad());
                let qd: [f64; CHANNELS] = core::array::from_fn(|c| self.axes[c].qd_rad_s());
                let (qm, qdm) = mix_state(self.config.joints, &q[..n], &qd[..n], &self.reference);
                let tau = self.ctc.torque_nm(&qm, &qdm, &self.reference);
                for c in 0..n {
                    let j = first + c;
                    if self.axes[c].state() == AxisState::Enabled {
                        let r = self.axes[c].set_torque(
                            tau[j],
                            self.reference.q_rad[j],
                            self.reference.qd_rad_s[j],
                        );
                        if let Err(e) = r {
                            self.note_error(e);
                        }
                    }
                }
            }
            _ => {
                let tau = self.model_feedforward_nm();
                for c in 0..n {
                    let j = first + c;
                    if self.axes[c].state() != AxisState::Enabled {
                        continue;
                    }
                    if !playing {
                        self.axes[c].set_torque_feedforward(tau[j]);
                        continue;
                    }
                    let (q, qd) = (self.reference.q_rad[j], self.reference.qd_rad_s[j]);
                    if let Err(e) = self.axes[c].set_target(q, qd, tau[j]) {
                        self.note_error(e);
                    }
                }
            }
        }
    }

    /// Trajectory-rate hybrid position/force control while a direction is force
    /// controlled or returning from it, with every axis enabled; whether it decided
    /// the torques. The tool's reference pose and motion come from the joint
    /// reference (the plan, or the axes' targets when holding); the law sees this
    /// board's joints measured and the other board's at their reference, and the
    /// axes' following error stays checked against the joint reference. When the
    /// law hands back to the cascade its integrators take over the last torque.
    fn force_control(&mut self) -> bool {
        if !self.force_capable {
            return false;
        }
        if let Some(f) = self.hw.force_base_n() {
            self.contact_force_n = f;
        }
        let n = self.n();
        let wanted = self.force_axes.iter().any(|&f| f) || self.hybrid.engaged();
        if !wanted {
            return false;
        }
        if !self.axes_enabled() {
            // An axis left control (stop, fault): the task ends with it.
            self.drop_force_task();
            return false;
        }
        let first = self.config.joints.first_joint();
        let q: [f64; CHANNELS] = core::array::from_fn(|c| self.axes[c].q_rad());
        let qd: [f64; CHANNELS] = core::array::from_fn(|c| self.axes[c].qd_rad_s());
        let (qm, qdm) = mix_state(self.config.joints, &q[..n], &qd[..n], &self.reference);
        let r = self.reference;
        let pose = self.arm.fk(&r.q_rad);
        let jac = self.arm.jacobian(&r.q_rad);
        let twist = jac * nalgebra::SVector::<f64, 6>::from_column_slice(&r.qd_rad_s);
        let accel = jac * nalgebra::SVector::<f64, 6>::from_column_slice(&r.qdd_rad_s2);
        let target = HybridTarget {
            pos_base_m: [pose.pos_m[0], pose.pos_m[1], pose.pos_m[2]],
            vel_base_m_s: [twist[0], twist[1], twist[2]],
            // J' qd neglected, as in the law's own feed-forward.
            acc_base_m_s2: [accel[0], accel[1], accel[2]],
            rot_base: pose.rot,
            ang_vel_base_rad_s: [twist[3], twist[4], twist[5]],
            ang_acc_base_rad_s2: [accel[3], accel[4], accel[5]],
            force_base_n: self.force_ref_n,
            force_axes: self.force_axes,
        };
        let dt_s = f64::from(self.config.loop_period_us)
            * f64::from(self.config.trajectory_divider.max(1))
            * 1e-6;
        let tau = self
            .hybrid
            .torque_nm(&qm, &qdm, &target, &self.contact_force_n, dt_s, true);
        for c in 0..n {
            let j = first + c;
            if let Err(e) = self.axes[c].set_torque(tau[j], r.q_rad[j], r.qd_rad_s[j]) {
                self.note_error(e);
            }
        }
        self.force_engaged = self.hybrid.engaged();
        if !self.force_engaged {
            // Handed back: the cascade's integrator carries the torque just
            // commanded, less the feed-forward the cascade adds itself.
            let ff = self.model_feedforward_nm();
            for c in 0..n {
                let j = first + c;
                let a = &mut self.axes[c];
                a.cascade.integral_nm -= ff[j];
                if let Err(e) = a.set_target(r.q_rad[j], r.qd_rad_s[j], ff[j]) {
                    self.note_error(e);
                }
            }
        }
        true
    }

    /// The model torque `M qdd + C qd + g + F(qd)` at the joint reference (zero in
    /// `Cascade` mode), N m.
    fn model_feedforward_nm(&self) -> [f64; 6] {
        if self.config.mode == ControlMode::Cascade {
            return [0.0; 6];
        }
        let mut t = self.arm.inverse_dynamics(
            &self.reference.q_rad,
            &self.reference.qd_rad_s,
            &self.reference.qdd_rad_s2,
            DriveTerms {
                motor_inertia: true,
                friction: false,
            },
        );
        let f = self.arm.friction_torque(&self.reference.qd_rad_s);
        for j in 0..6 {
            t[j] += f[j];
        }
        t
    }

    fn telemetry(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        let period_us = self.telemetry_period_ms as u64 * 1000;
        if period_us == 0 || now_us.saturating_sub(self.last_telemetry_us) < period_us {
            return;
        }
        self.last_telemetry_us = now_us;
        for c in 0..self.n() {
            let a = &self.axes[c];
            let sat = |v: f64, lim: f64| v.clamp(-lim, lim);
            ctx.outbox.push(&Message::Telemetry(Telemetry::Axis {
                axis: c as u8,
                position_urad: sat(a.q_rad() * 1e6, i32::MAX as f64) as i32,
                velocity_urad_s: sat(a.qd_rad_s() * 1e6, i32::MAX as f64) as i32,
                current_ma: sat(a.current_a() * 1e3, i16::MAX as f64) as i16,
            }));
        }
        self.telemetry_count += 1;
        if self.telemetry_count.is_multiple_of(10) {
            ctx.outbox.push(&Message::Telemetry(Telemetry::Timing {
                task: 0,
                max_exec_us: self.max_late_us,
                overruns: self.overruns,
            }));
        }
    }

    fn status(&self) -> ExecStatus {
        ExecStatus {
            state: self.player.state(),
            step: self.player.step(),
            tick: self.sync.map_or(0, |s| s.0),
        }
    }

    /// Gain and limit writes are refused while a plan drives the axes.
    fn tunable(&self) -> Result<(), ParamError> {
        if self.player.active() && self.player.state() != ExecState::Done {
            Err(ParamError::WrongState)
        } else {
            Ok(())
        }
    }
}

/// Rounding of an angle of a few rad to f32 (the wire type), with margin, rad.
const F32_ROUNDING_RAD: f64 = 1e-6;

fn f32_of(value: ParamValue) -> Result<f64, ParamError> {
    match value {
        ParamValue::F32(v) if v.is_finite() => Ok(v as f64),
        ParamValue::F32(_) => Err(ParamError::OutOfRange),
        ParamValue::U32(_) => Err(ParamError::WrongType),
    }
}

impl<H: BoardIo> Application for ArcApp<H> {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        let f = |v: f64| Ok(ParamValue::F32(v as f32));
        match id {
            ParamId::SyncPeriodUs => Ok(ParamValue::U32(self.sync_period_us)),
            ParamId::TelemetryPeriodMs => Ok(ParamValue::U32(self.telemetry_period_ms)),
            ParamId::ReadyForMotion => Ok(ParamValue::U32(u32::from(self.ready_for_motion()))),
            ParamId::PositionGain(a) => f(self.axes[self.channel(a)?].cascade.gains.kp_1_s),
            ParamId::VelocityGain(a) => {
                let ax = &self.axes[self.channel(a)?];
                f(ax.cascade.gains.kv_nms_per_rad / ax.drive.torque_limit_nm()
                    * ax.drive.current_limit_a)
            }
            ParamId::VelocityIntegralGain(a) => {
                let ax = &self.axes[self.channel(a)?];
                f(ax.cascade.gains.ki_nm_per_rad / ax.drive.torque_limit_nm()
                    * ax.drive.current_limit_a)
            }
            ParamId::CurrentLimitA(a) => f(self.axes[self.channel(a)?].drive.current_limit_a),
            ParamId::PositionMinRad(a) => f(self.axes[self.channel(a)?].drive.q_min_rad),
            ParamId::PositionMaxRad(a) => f(self.axes[self.channel(a)?].drive.q_max_rad),
            ParamId::FollowingErrorMaxRad(a) => {
                f(self.axes[self.channel(a)?].limits.following_error_max_rad)
            }
            ParamId::ForceAxes if self.force_capable => Ok(ParamValue::U32(
                (0..3).filter(|&i| self.force_axes[i]).map(|i| 1 << i).sum(),
            )),
            ParamId::ForceReferenceN(i) if self.force_capable => f(*self
                .force_ref_n
                .get(i as usize)
                .ok_or(ParamError::Unknown)?),
            ParamId::ContactForceN(i) if self.force_capable => f(*self
                .contact_force_n
                .get(i as usize)
                .ok_or(ParamError::Unknown)?),
            _ => Err(ParamError::Unknown),
        }
    }

    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        _state: NodeState,
    ) -> Result<(), ParamError> {
        match (id, value) {
            (ParamId::SyncPeriodUs, ParamValue::U32(v)) => {
                if !(100..=1_000_000).contains(&v) {
                    return Err(ParamError::OutOfRange);
                }
                self.tunable()?;
                self.sync_period_us = v;
                return Ok(());
            }
            (ParamId::TelemetryPeriodMs, ParamValue::U32(v)) => {
                if v > 10_000 {
                    return Err(ParamError::OutOfRange);
                }
                self.telemetry_period_ms = v;
                return Ok(());
            }
            (ParamId::SyncPeriodUs | ParamId::TelemetryPeriodMs, _) => {
                return Err(ParamError::WrongType);
            }
            // Force control: with every axis enabled, holding or playing a plan (the
            // law switches bumplessly), from the next trajectory sample.
            (ParamId::ForceAxes, _) if self.force_capable => {
                let ParamValue::U32(bits) = value else {
                    return Err(ParamError::WrongType);
                };
                if bits & !FORCE_AXES_MASK != 0 {
                    return Err(ParamError::OutOfRange);
                }
                if bits != 0 && !self.axes_enabled() {
                    return Err(ParamError::WrongState);
                }
                self.force_axes = core::array::from_fn(|i| bits & (1 << i) != 0);
                return Ok(());
            }
            (ParamId::ForceReferenceN(i), _) if self.force_capable => {
                let slot = self
                    .force_ref_n
                    .get_mut(i as usize)
                    .ok_or(ParamError::Unknown)?;
                let v = f32_of(value)?;
                if libm::fabs(v) > FORCE_REFERENCE_MAX_N {
                    return Err(ParamError::OutOfRange);
                }
                *slot = v;
                return Ok(());
            }
            _ => {}
        }
        let (c, v) = match id {
            ParamId::PositionGain(a)
            | ParamId::VelocityGain(a)
            | ParamId::VelocityIntegralGain(a)
            | ParamId::CurrentLimitA(a)
            | ParamId::PositionMinRad(a)
            | ParamId::PositionMaxRad(a)
            | ParamId::FollowingErrorMaxRad(a) => (self.channel(a)?, f32_of(value)?),
            _ => return Err(ParamError::Unknown),
        };
        self.tunable()?;
        let max_i = self.max_current_a[c];
        let hard = ARM_JOINT_LIMITS[self.config.joints.joint_of_axis(c).unwrap_or(0)];
        let ax = &mut self.axes[c];
        let range_param = matches!(id, ParamId::PositionMinRad(_) | ParamId::PositionMaxRad(_));
        if range_param && ax.state().under_control() {
            // The range the loop enforces does not move under it.
            return Err(ParamError::WrongState);
        }
        // A s/rad and A/rad on the wire; N m s/rad and N m/rad inside.
        let a_to_nm = libm::fabs(ax.drive.gear_ratio) * ax.drive.kt_nm_per_a;
        let range = |ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(ParamError::OutOfRange)
            }
        };
        match id {
            ParamId::PositionGain(_) => {
                range((0.0..=500.0).contains(&v))?;
                ax.cascade.gains.kp_1_s = v;
            }
            ParamId::VelocityGain(_) => {
                range((0.0..=100.0).contains(&v))?;
                ax.cascade.gains.kv_nms_per_rad = v * a_to_nm;
            }
            ParamId::VelocityIntegralGain(_) => {
                range((0.0..=10_000.0).contains(&v))?;
                ax.cascade.gains.ki_nm_per_rad = v * a_to_nm;
            }
            ParamId::CurrentLimitA(_) => {
                range(v > 0.0 && v <= max_i)?;
                ax.drive.current_limit_a = v;
            }
            // Narrower than the joint's hard range is fine; wider never is.
            // (A hard limit read back as f32 and written again is within rounding.)
            ParamId::PositionMinRad(_) => {
                range(v >= hard.min_rad - F32_ROUNDING_RAD && v < ax.drive.q_max_rad)?;
                ax.drive.q_min_rad = v.max(hard.min_rad);
            }
            ParamId::PositionMaxRad(_) => {
                range(v <= hard.max_rad + F32_ROUNDING_RAD && v > ax.drive.q_min_rad)?;
                ax.drive.q_max_rad = v.min(hard.max_rad);
            }
            ParamId::FollowingErrorMaxRad(_) => {
                range(v > 0.0 && v <= 1.0)?;
                ax.limits.following_error_max_rad = v;
            }
            _ => return Err(ParamError::Unknown),
        }
        Ok(())
    }

    fn enter_safe_state(&mut self, faults: Faults) {
        // The shell has latched these.
        self.pending = Faults::NONE;
        let _ = faults;
        self.player.abort();
        self.drop_force_task();
        for a in &mut self.axes {
            a.quick_stop();
        }
    }

    /// Every axis homing or enabled: the drives are on already (a resent or
    /// duplicated command), and a running plan, a homing and force control carry on.
    /// Otherwise stopped axes are enabled again and un-homed ones home.
    fn enable_drives(&mut self) -> Result<(), Faults> {
        let on = self.axes[..self.n()]
            .iter()
            .all(|a| matches!(a.state(), AxisState::Enabled | AxisState::Homing));
        if on {
            return Ok(());
        }
        self.pending = Faults::NONE;
        self.reported = Faults::NONE;
        self.player.abort();
        // Enabling stopped axes starts in position control; force control is asked
        // for again.
        self.drop_force_task();
        let method = self.config.homing;
        for c in 0..self.n() {
            let a = &mut self.axes[c];
            a.reset_fault();
            if a.is_homed() {
                a.enable().map_err(|e| e.fault())?;
            } else {
                a.home(method).map_err(|e| e.fault())?;
            }
        }
        Ok(())
    }

    fn on_setpoint(&mut self, setpoint: &Setpoint) {
        let Setpoint::Axis {
            axis,
            position_urad,
            velocity_urad_s,
        } = *setpoint
        else {
            self.rejected_setpoints += 1;
            return;
        };
        let c = axis as usize;
        if c >= self.n() || self.player.active() {
            self.rejected_setpoints += 1;
            return;
        }
        let a = &mut self.axes[c];
        // A stopped axis moves again only after an explicit enable (EnableDrives,
        // or a plan start that checked its start pose), never by a setpoint.
        if a.state() != AxisState::Enabled {
            self.rejected_setpoints += 1;
            return;
        }
        let r = a.set_target(
            position_urad as f64 * 1e-6,
            velocity_urad_s as f64 * 1e-6,
            0.0,
        );
        if let Err(e) = r {
            self.note_error(e);
        }
    }

    fn on_exec(&mut self, command: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        let now = self.next_tick_us.unwrap_or(0);
        match *command {
            ExecCommand::StartAtTick { tick } => {
                if !self.ready_for_motion() {
                    self.pending.insert(Faults::NOT_HOMED);
                    return ExecStatus {
                        state: ExecState::Idle,
                        ..self.status()
                    };
                }
                let Some(plan) = plan else {
                    return self.status();
                };
                let start = match self.player.first_q_rad(plan) {
                    Ok(q) => q,
                    Err(PlayerError::Malformed) => {
                        self.pending.insert(Faults::PLAN_INVALID);
                        return self.status();
                    }
                    Err(_) => return self.status(),
                };
                let far = (0..self.n()).any(|c| {
                    libm::fabs(start[c] - self.axes[c].q_rad()) > self.config.start_tolerance_rad
                });
                if far {
                    return ExecStatus {
                        state: ExecState::Idle,
                        ..self.status()
                    };
                }
                for a in &mut self.axes[..self.config.joints.axes()] {
                    if a.state() == AxisState::QuickStop {
                        let _ = a.enable();
                    }
                }
                if self.player.arm(plan, tick, self.sync).is_err() {
                    self.pending.insert(Faults::PLAN_INVALID);
                }
            }
            ExecCommand::Pause => self.player.pause(now),
            ExecCommand::Resume => self.player.resume(now),
            ExecCommand::Abort => {
                self.player.abort();
                for a in &mut self.axes {
                    a.quick_stop();
                }
            }
        }
        self.status()
    }

    fn on_plan_committed(&mut self, plan: &[u8]) {
        if self.player.load(plan).is_err() {
            self.pending.insert(Faults::PLAN_INVALID);
        }
    }

    /// Only the arm trajectory of this board's joints ([`ArmJoints::part`]), within
    /// the arm's joint limits ([`topology::limits::check_arm`]) and the axes'
    /// configured position ranges where those are narrower.
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        let BoardPart::Arm {
            first_joint,
            joint_count,
        } = self.config.joints.part()
        else {
            return Err(NackReason::WrongContent);
        };
        let limits: [JointLimit; CHANNELS] = core::array::from_fn(|c| {
            let joint = self.config.joints.joint_of_axis(c).unwrap_or(0);
            let drive = &self.axes[c].drive;
            ARM_JOINT_LIMITS[joint].narrowed_to(drive.q_min_rad, drive.q_max_rad)
        });
        topology::limits::check_arm(payload, first_joint, joint_count, &limits)
            .map_err(|e| e.nack())
    }

    fn faults(&self) -> Faults {
        self.pending
    }

    /// The next axis-loop sample.
    fn next_work_us(&self) -> Option<u64> {
        self.next_tick_us
    }

    /// The player's.
    fn time_base(&self) -> node_shell::TimeBase {
        node_shell::TimeBase::of(self.player.state())
    }

    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        self.sync = ctx.sync.map(|s| (s.tick, s.at_us));
        self.drive = ctx.drive;
        if ctx.drive == DriveState::Fault {
            self.pending = Faults::NONE;
        }
        let period = self.config.loop_period_us.max(1) as u64;
        let mut next = *self
            .next_tick_us
            .get_or_insert(now_us.div_ceil(period) * period);
        let mut ran = 0;
        while next <= now_us {
            if ran >= MAX_CATCH_UP {
                let skipped = (now_us - next) / period + 1;
                self.overruns = self.overruns.saturating_add(skipped as u32);
                for a in &mut self.axes {
                    a.samples_skipped(skipped.min(u64::from(u32::MAX)) as u32);
                }
                let limit = self.config.overrun_fault_samples as u64;
                if limit > 0 && skipped >= limit && self.closed_loop() {
                    self.pending.insert(Faults::LOOP_OVERRUN);
                }
                next += skipped * period;
                break;
            }
            let late = (now_us - next).min(u32::MAX as u64) as u32;
            self.max_late_us = self.max_late_us.max(late);
            self.tick(next, ctx.plan);
            next += period;
            ran += 1;
        }
        self.next_tick_us = Some(next);
        if core::mem::take(&mut self.estop_to_announce) {
            // The other boards stop too (they latch it from any node's stop).
            ctx.outbox
                .push(&Message::EmergencyStop(node_shell::lines::CHAIN_OPEN));
        }
        if ctx.drive != DriveState::Enabled {
            // After the stop ramp: brake and remove the current.
            for a in &mut self.axes {
                if a.state() == AxisState::QuickStop && a.stopped() {
                    a.disable();
                }
            }
        }
        // Reported on every change and repeated every STATUS_PERIOD_US while there is
        // an execution (done and aborted included): a lost frame is not final.
        let state = self.player.state();
        let repeat = state != ExecState::Idle && now_us >= self.next_status_us;
        if state != self.last_exec_state || repeat {
            self.last_exec_state = state;
            self.next_status_us = now_us + STATUS_PERIOD_US;
            ctx.outbox.push(&Message::ExecStatus(self.status()));
        }
        self.telemetry(now_us, ctx);
    }
}
