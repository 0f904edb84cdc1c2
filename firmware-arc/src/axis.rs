//! One axis of an ARC board: encoder conversion, velocity observer, cascade position
//! P -> velocity PI controller with feed-forward, anti-windup and limits, homing, a
//! CiA 402-like state machine and the position-limit, following-error and encoder
//! plausibility monitors.
//!
//! Units: joint angle `q_rad` and joint rate `qd_rad_s` are link side; the controller
//! computes a link-side torque `torque_nm` and converts it to the motor current
//! reference with [`AxisDrive::torque_to_current_a`].

use crate::drive::AxisDrive;
use protocol::messages::Faults;

/// Anti-windup scheme of the velocity-loop integrator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AntiWindup {
    /// Plain integrator (for comparison only).
    Off,
    /// Conditional integration: stop integrating while the output saturates in the
    /// direction of the error.
    Clamping,
    /// Back-calculation: feed the saturation excess back into the integrator with the
    /// tracking time constant [`CascadeGains::tracking_time_s`].
    BackCalculation,
}

/// Cascade gains, in link-side torque units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CascadeGains {
    /// Position loop gain, 1/s (velocity reference per position error).
    pub kp_1_s: f64,
    /// Velocity loop proportional gain, N m s / rad.
    pub kv_nms_per_rad: f64,
    /// Velocity loop integral gain, N m / rad (torque per integrated velocity error).
    pub ki_nm_per_rad: f64,
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup,
    /// Back-calculation tracking time constant, s.
    pub tracking_time_s: f64,
}

impl CascadeGains {
    /// Pole placement for the velocity loop of `J s v = tau - B v` with a PI:
    /// `J s^2 + (B + kv) s + ki = J (s^2 + 2 zeta w s + w^2)`, so
    /// `kv = 2 zeta w J - B`, `ki = w^2 J`; position gain `kp = w / 4`; tracking time
    /// `Tt = kv / ki` (the integral time). `omega_v_rad_s` is the velocity-loop
    /// bandwidth, rad/s.
    pub fn pole_placement(
        inertia_kgm2: f64,
        viscous_nms_per_rad: f64,
        omega_v_rad_s: f64,
        zeta: f64,
    ) -> Self {
        let kv = (2.0 * zeta * omega_v_rad_s * inertia_kgm2 - viscous_nms_per_rad).max(0.0);
        let ki = omega_v_rad_s * omega_v_rad_s * inertia_kgm2;
        CascadeGains {
            kp_1_s: omega_v_rad_s / 4.0,
            kv_nms_per_rad: kv,
            ki_nm_per_rad: ki,
            anti_windup: AntiWindup::BackCalculation,
            tracking_time_s: if ki > 0.0 { kv / ki } else { 0.01 },
        }
    }

    /// Default tuning of an axis: velocity bandwidth [`DEFAULT_OMEGA_V_RAD_S`],
    /// damping 1, from the drive's nominal inertia and friction.
    pub fn default_for(drive: &AxisDrive) -> Self {
        Self::pole_placement(
            drive.inertia_nominal_kgm2,
            drive.viscous_nominal_nms_per_rad,
            DEFAULT_OMEGA_V_RAD_S,
            1.0,
        )
    }
}

/// Default velocity-loop bandwidth, rad/s (15 Hz): a quarter of the velocity
/// observer's bandwidth, which filters the encoder quantisation.
pub const DEFAULT_OMEGA_V_RAD_S: f64 = 2.0 * core::f64::consts::PI * 15.0;
/// Rate below which a stopping axis counts as at rest, rad/s.
pub const STOPPED_RATE_RAD_S: f64 = 0.02;
/// Default velocity observer bandwidth, rad/s (100 Hz).
pub const DEFAULT_OBSERVER_RAD_S: f64 = 2.0 * core::f64::consts::PI * 100.0;

/// Limits and monitor thresholds of an axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisLimits {
    /// Velocity reference limit, rad/s.
    pub velocity_max_rad_s: f64,
    /// Current reference slew limit, A/s.
    pub current_rate_a_per_s: f64,
    /// Following error limit (|q_ref - q|) while enabled, rad.
    pub following_error_max_rad: f64,
    /// Deceleration of the quick-stop ramp, rad/s^2.
    pub quick_stop_decel_rad_s2: f64,
    /// Fastest plausible joint speed; a larger count change in one sample is an
    /// encoder fault, rad/s.
    pub speed_plausible_rad_s: f64,
    /// Margin beyond the joint limits before the position-limit fault, rad.
    pub position_margin_rad: f64,
}

impl Default for AxisLimits {
    fn default() -> Self {
        AxisLimits {
            velocity_max_rad_s: 2.0,
            current_rate_a_per_s: 5_000.0,
            following_error_max_rad: 0.1,
            quick_stop_decel_rad_s2: 20.0,
            speed_plausible_rad_s: 10.0,
            position_margin_rad: 0.02,
        }
    }
}

/// CiA 402-like axis state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisState {
    /// Switch-on disabled: no current.
    Disabled,
    /// Ready to switch on: no current, waiting for homing or enable.
    Ready,
    /// Homing procedure running (controlled motion, relative coordinates).
    Homing,
    /// Operation enabled: tracking the reference.
    Enabled,
    /// Quick stop: ramping to zero velocity, then holding.
    QuickStop,
    /// Fault: fault reaction (quick stop and hold, or zero current after an
    /// encoder fault); needs [`Axis::reset_fault`].
    Fault,
}

impl AxisState {
    /// Whether the axis is under closed-loop control: homing, tracking, stopping or
    /// in its fault reaction (everything but unpowered).
    pub const fn under_control(self) -> bool {
        !matches!(self, AxisState::Disabled | AxisState::Ready)
    }
}

/// Homing methods (the paper's calibration step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HomingMethod {
    /// Take the potentiometer reading as the absolute position (accuracy = pot).
    Potentiometer,
    /// Move at `speed_rad_s` (signed) to the next encoder index pulse; the pot reading
    /// selects which motor revolution it is, the index gives the exact angle.
    PotentiometerAndIndex {
        /// Homing speed, rad/s (signed direction).
        speed_rad_s: f64,
    },
    /// Move at `speed_rad_s` towards the home switch's edge
    /// ([`AxisDrive::home_switch_rad`]; up when the switch is off, down when it is
    /// on), then on to the first encoder index pulse past the edge: that pulse's angle
    /// is known exactly (the edge sits half an index spacing from the pulses), so no
    /// potentiometer is needed. Without an edge within the joint's range of travel,
    /// or a pulse within 1.5 motor revolutions past it, the axis faults `NOT_HOMED`.
    HomeSwitchAndIndex {
        /// Homing speed, rad/s (magnitude; the switch gives the direction).
        speed_rad_s: f64,
    },
}

/// Why an axis command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisError {
    /// Motion command before the axis is homed.
    NotHomed,
    /// The axis is not enabled.
    NotEnabled,
    /// The axis is in fault; reset it first.
    InFault,
    /// The target is outside the joint limits.
    OutOfLimits,
    /// The value is not finite.
    NotFinite,
    /// The command is not allowed in the current state.
    WrongState(AxisState),
}

impl core::fmt::Display for AxisError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            AxisError::NotHomed => f.write_str("axis not homed"),
            AxisError::NotEnabled => f.write_str("axis not enabled"),
            AxisError::InFault => f.write_str("axis in fault"),
            AxisError::OutOfLimits => f.write_str("target outside the joint limits"),
            AxisError::NotFinite => f.write_str("non-finite value"),
            AxisError::WrongState(s) => write!(f, "command not allowed in state {s:?}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for AxisError {}

impl AxisError {
    /// The wire fault code for this error.
    pub fn fault(self) -> Faults {
        match self {
            AxisError::NotHomed => Faults::NOT_HOMED,
            AxisError::OutOfLimits => Faults::POSITION_LIMIT,
            _ => Faults::NONE,
        }
    }
}

/// One sample of an axis's inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisInput {
    /// Latched encoder count.
    pub counts: i32,
    /// Index channel level.
    pub index: bool,
    /// Potentiometer reading, rad.
    pub potentiometer_rad: f64,
    /// Home switch level (true: at or above its edge).
    pub home_switch: bool,
}

/// Third-order (alpha-beta-gamma) tracking observer: angle, rate and acceleration
/// from quantised angles, with error dynamics `(s + w)^3`, so a constant acceleration
/// is tracked without rate lag.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityObserver {
    /// Estimated angle, rad.
    pub q_rad: f64,
    /// Estimated rate, rad/s.
    pub qd_rad_s: f64,
    /// Estimated acceleration, rad/s^2.
    pub qdd_rad_s2: f64,
    l1: f64,
    l2: f64,
    l3: f64,
}

impl VelocityObserver {
    /// Observer of bandwidth `omega_rad_s` (triple pole) sampled every `dt_s`.
    pub fn new(omega_rad_s: f64, dt_s: f64) -> Self {
        let w = omega_rad_s;
        VelocityObserver {
            q_rad: 0.0,
            qd_rad_s: 0.0,
            qdd_rad_s2: 0.0,
            l1: 3.0 * w * dt_s,
            l2: 3.0 * w * w * dt_s,
            l3: w * w * w * dt_s,
        }
    }

    /// Reset to a known state (zero acceleration).
    pub fn reset(&mut self, q_rad: f64, qd_rad_s: f64) {
        self.q_rad = q_rad;
        self.qd_rad_s = qd_rad_s;
        self.qdd_rad_s2 = 0.0;
    }

    /// One sample with the measured angle.
    pub fn update(&mut self, q_meas_rad: f64, dt_s: f64) {
        let q_pred = self.q_rad + (self.qd_rad_s + 0.5 * self.qdd_rad_s2 * dt_s) * dt_s;
        let v_pred = self.qd_rad_s + self.qdd_rad_s2 * dt_s;
        let e = q_meas_rad - q_pred;
        self.q_rad = q_pred + self.l1 * e;
        self.qd_rad_s = v_pred + self.l2 * e;
        self.qdd_rad_s2 += self.l3 * e;
    }
}

/// Cascade controller state (integrator, last output) and its update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cascade {
    /// Gains.
    pub gains: CascadeGains,
    /// Integrator, N m.
    pub integral_nm: f64,
    /// Last (limited) torque output, N m.
    pub torque_nm: f64,
    /// Whether the last output was limited.
    pub saturated: bool,
}

impl Cascade {
    /// A controller at rest.
    pub fn new(gains: CascadeGains) -> Self {
        Cascade {
            gains,
            integral_nm: 0.0,
            torque_nm: 0.0,
            saturated: false,
        }
    }

    /// Reset integrator and output.
    pub fn reset(&mut self) {
        self.integral_nm = 0.0;
        self.torque_nm = 0.0;
        self.saturated = false;
    }

    /// One sample: `v_ref = clamp(qd_ff + kp (q_ref - q), +-v_max)`,
    /// `tau = kv (v_ref - qd) + I + tau_ff`, limited to `+-torque_limit_nm` and
    /// by `torque_rate_nm_s`; returns the limited torque, N m.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        q_ref_rad: f64,
        qd_ff_rad_s: f64,
        torque_ff_nm: f64,
        q_rad: f64,
        qd_rad_s: f64,
        velocity_max_rad_s: f64,
        torque_limit_nm: f64,
        torque_rate_nm_s: f64,
        dt_s: f64,
    ) -> f64 {
        let g = &self.gains;
        let v_ref = (qd_ff_rad_s + g.kp_1_s * (q_ref_rad - q_rad))
            .clamp(-velocity_max_rad_s, velocity_max_rad_s);
        let e_v = v_ref - qd_rad_s;
        let unsat = g.kv_nms_per_rad * e_v + self.integral_nm + torque_ff_nm;
        let step = torque_rate_nm_s * dt_s;
        let tau = unsat
            .clamp(-torque_limit_nm, torque_limit_nm)
            .clamp(self.torque_nm - step, self.torque_nm + step);
        self.saturated = tau != unsat;
        match g.anti_windup {
            AntiWindup::Off => self.integral_nm += g.ki_nm_per_rad * e_v * dt_s,
            AntiWindup::Clamping => {
                let pushing = (unsat - tau) * e_v > 0.0;
                if !(self.saturated && pushing) {
                    self.integral_nm += g.ki_nm_per_rad * e_v * dt_s;
                }
            }
            AntiWindup::BackCalculation => {
                let tt = g.tracking_time_s.max(dt_s);
                self.integral_nm += (g.ki_nm_per_rad * e_v + (tau - unsat) / tt) * dt_s;
            }
        }
        self.torque_nm = tau;
        tau
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct HomingRun {
    speed_rad_s: f64,
    start_rel_rad: f64,
    travelled_rad: f64,
    last_index: bool,
    /// Home-switch method: the switch's level at the start (`None` before the first
    /// sample), and whether the edge has been passed.
    switch: Option<SwitchSeek>,
}

/// The home-switch search of [`HomingMethod::HomeSwitchAndIndex`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct SwitchSeek {
    started_on: Option<bool>,
    edge_passed: bool,
}

/// The index `k` of the first pulse (joint angle `2 pi k / G`) past `edge_rad` moving
/// up (`up`) or down.
fn first_pulse_past(gear_ratio: f64, edge_rad: f64, up: bool) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let k0 = libm::round(gear_ratio * edge_rad / two_pi);
    let past = |k: f64| {
        let q = two_pi * k / gear_ratio;
        if up { q > edge_rad } else { q < edge_rad }
    };
    let gap = |k: f64| libm::fabs(two_pi * k / gear_ratio - edge_rad);
    [k0 - 1.0, k0, k0 + 1.0]
        .into_iter()
        .filter(|&k| past(k))
        .min_by(|&a, &b| gap(a).total_cmp(&gap(b)))
        .unwrap_or(k0)
}

/// One axis: drive, sensor processing, controller, state machine and monitors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Drive parameters.
    pub drive: AxisDrive,
    /// Limits and monitor thresholds.
    pub limits: AxisLimits,
    /// Cascade controller.
    pub cascade: Cascade,
    /// Velocity observer (absolute coordinates once homed).
    pub observer: VelocityObserver,
    state: AxisState,
    homed: bool,
    /// The power stage lost its supply (the hardware emergency-stop chain): braked
    /// at once, no stop ramp, until the fault is reset.
    power_cut: bool,
    homing: Option<HomingRun>,
    offset_rad: f64,
    position_counts: i64,
    last_counts: Option<i32>,
    /// Samples the loop skipped since the last sensed one (late polls): the encoder
    /// moved for that much longer.
    skipped_samples: u32,
    q_ref_rad: f64,
    qd_ff_rad_s: f64,
    torque_ff_nm: f64,
    qs_velocity_rad_s: f64,
    move_to: Option<(f64, f64)>,
    current_a: f64,
    faults: Faults,
    dt_s: f64,
}

impl Axis {
    /// An axis sampled every `dt_s` seconds, disabled and not homed.
    pub fn new(drive: AxisDrive, gains: CascadeGains, limits: AxisLimits, dt_s: f64) -> Self {
        Axis {
            drive,
            limits,
            cascade: Cascade::new(gains),
            observer: VelocityObserver::new(DEFAULT_OBSERVER_RAD_S, dt_s),
            state: AxisState::Disabled,
            homed: false,
            power_cut: false,
            homing: None,
            offset_rad: 0.0,
            position_counts: 0,
            last_counts: None,
            skipped_samples: 0,
            q_ref_rad: 0.0,
            qd_ff_rad_s: 0.0,
            torque_ff_nm: 0.0,
            qs_velocity_rad_s: 0.0,
            move_to: None,
            current_a: 0.0,
            faults: Faults::NONE,
            dt_s,
        }
    }

    /// State.
    pub fn state(&self) -> AxisState {
        self.state
    }
    /// Whether the absolute position is known.
    pub fn is_homed(&self) -> bool {
        self.homed
    }
    /// Faults latched by this axis.
    pub fn faults(&self) -> Faults {
        self.faults
    }
    /// Estimated joint angle, rad.
    pub fn q_rad(&self) -> f64 {
        self.observer.q_rad
    }
    /// Estimated joint rate, rad/s.
    pub fn qd_rad_s(&self) -> f64 {
        self.observer.qd_rad_s
    }
    /// Joint angle from the last count (quantised, no filtering), rad.
    pub fn q_measured_rad(&self) -> f64 {
        self.offset_rad + self.drive.counts_to_rad(self.position_counts)
    }
    /// Current position reference, rad.
    pub fn q_ref_rad(&self) -> f64 {
        self.q_ref_rad
    }
    /// Last current reference, A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }
    /// Last torque command, N m.
    pub fn torque_nm(&self) -> f64 {
        self.cascade.torque_nm
    }
    /// Sample period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    fn hold_here(&mut self) {
        self.move_to = None;
        self.q_ref_rad = self.observer.q_rad;
        self.qd_ff_rad_s = 0.0;
        self.torque_ff_nm = 0.0;
    }

    /// Power stage on, waiting for homing/enable (Disabled -> Ready).
    pub fn shutdown(&mut self) -> Result<(), AxisError> {
        match self.state {
            AxisState::Fault => Err(AxisError::InFault),
            _ => {
                self.state = AxisState::Ready;
                self.cascade.reset();
                Ok(())
            }
        }
    }

    /// Start homing (Ready -> Homing, or -> Enabled at once for the potentiometer
    /// method; the pot method needs one sample first).
    pub fn home(&mut self, method: HomingMethod) -> Result<(), AxisError> {
        match self.state {
            AxisState::Fault => return Err(AxisError::InFault),
            AxisState::Disabled => self.shutdown()?,
            AxisState::Ready => {}
            s => return Err(AxisError::WrongState(s)),
        }
        self.homed = false;
        self.offset_rad = 0.0;
        self.observer.reset(self.q_measured_rad(), 0.0);
        self.hold_here();
        self.cascade.reset();
        match method {
            HomingMethod::Potentiometer => self.homing = None,
            HomingMethod::PotentiometerAndIndex { speed_rad_s } => {
                if !speed_rad_s.is_finite() || speed_rad_s == 0.0 {
                    return Err(AxisError::NotFinite);
                }
                self.homing = Some(HomingRun {
                    speed_rad_s,
                    start_rel_rad: self.observer.q_rad,
                    travelled_rad: 0.0,
                    last_index: true, // need a rising edge
                    switch: None,
                })
            }
            HomingMethod::HomeSwitchAndIndex { speed_rad_s } => {
                if !speed_rad_s.is_finite() || speed_rad_s == 0.0 {
                    return Err(AxisError::NotFinite);
                }
                self.homing = Some(HomingRun {
                    // The direction is chosen at the first sample, before any motion.
                    speed_rad_s: libm::fabs(speed_rad_s),
                    start_rel_rad: self.observer.q_rad,
                    travelled_rad: 0.0,
                    last_index: true,
                    switch: Some(SwitchSeek {
                        started_on: None,
                        edge_passed: false,
                    }),
                })
            }
        }
        self.state = AxisState::Homing;
        Ok(())
    }

    /// Mark the axis homed with a known absolute angle of the current count (for an
    /// absolute encoder or a test fixture).
    pub fn set_absolute(&mut self, q_now_rad: f64) {
        self.offset_rad = q_now_rad - self.drive.counts_to_rad(self.position_counts);
        self.homed = true;
        self.observer.reset(self.q_measured_rad(), 0.0);
        self.hold_here();
    }

    /// Enable (Ready/QuickStop -> Enabled), holding the current position.
    pub fn enable(&mut self) -> Result<(), AxisError> {
        match self.state {
            AxisState::Fault => Err(AxisError::InFault),
            _ if !self.homed => Err(AxisError::NotHomed),
            AxisState::Disabled | AxisState::Ready | AxisState::QuickStop => {
                if self.state != AxisState::QuickStop {
                    self.cascade.reset();
                }
                self.hold_here();
                self.state = AxisState::Enabled;
                Ok(())
            }
            AxisState::Enabled => Ok(()),
            AxisState::Homing => Err(AxisError::WrongState(AxisState::Homing)),
        }
    }

    /// Remove current (any state but Fault -> Ready).
    pub fn disable(&mut self) {
        if self.state != AxisState::Fault {
            self.state = AxisState::Ready;
        }
        self.homing = None;
        self.cascade.reset();
        self.current_a = 0.0;
    }

    /// Quick stop: ramp to zero velocity, then hold.
    pub fn quick_stop(&mut self) {
        if matches!(self.state, AxisState::Enabled | AxisState::Homing) {
            self.begin_ramp();
            self.state = AxisState::QuickStop;
        }
    }

    fn begin_ramp(&mut self) {
        self.move_to = None;
        self.qs_velocity_rad_s = self.observer.qd_rad_s.clamp(
            -self.limits.velocity_max_rad_s,
            self.limits.velocity_max_rad_s,
        );
        self.q_ref_rad = self.observer.q_rad;
        self.torque_ff_nm = 0.0;
    }

    /// Latch `faults` and start the fault reaction.
    pub fn raise_fault(&mut self, faults: Faults) {
        self.faults.insert(faults);
        if self.state != AxisState::Fault {
            let was_active = matches!(
                self.state,
                AxisState::Enabled | AxisState::QuickStop | AxisState::Homing
            );
            self.state = AxisState::Fault;
            if was_active {
                self.begin_ramp();
            } else {
                self.current_a = 0.0;
                self.qs_velocity_rad_s = 0.0;
                self.hold_here();
            }
            self.homing = None;
        }
        if faults.contains(Faults::ENCODER_JUMP) {
            self.homed = false;
        }
    }

    /// Clear the latched faults (Fault -> Ready). An encoder fault leaves the axis
    /// un-homed.
    pub fn reset_fault(&mut self) {
        if self.state == AxisState::Fault {
            self.state = AxisState::Ready;
            self.cascade.reset();
            self.current_a = 0.0;
        }
        self.faults = Faults::NONE;
        self.power_cut = false;
    }

    /// The power stage lost its supply (the hardware emergency-stop chain opened):
    /// latch `faults` and brake at once. Without current there is no stop ramp to
    /// wait for (a stop category 0, where [`Axis::raise_fault`] ramps down first).
    pub fn cut_power(&mut self, faults: Faults) {
        self.raise_fault(faults);
        self.power_cut = true;
        self.qs_velocity_rad_s = 0.0;
        self.current_a = 0.0;
        self.cascade.reset();
    }

    /// New reference: angle (rad), rate feed-forward (rad/s), torque feed-forward
    /// (N m). Accepted only when enabled and homed, inside the joint limits.
    pub fn set_target(
        &mut self,
        q_ref_rad: f64,
        qd_ff_rad_s: f64,
        torque_ff_nm: f64,
    ) -> Result<(), AxisError> {
        if !(q_ref_rad.is_finite() && qd_ff_rad_s.is_finite() && torque_ff_nm.is_finite()) {
            return Err(AxisError::NotFinite);
        }
        if !self.homed {
            return Err(AxisError::NotHomed);
        }
        match self.state {
            AxisState::Enabled => {}
            AxisState::Fault => return Err(AxisError::InFault),
            _ => return Err(AxisError::NotEnabled),
        }
        if q_ref_rad < self.drive.q_min_rad || q_ref_rad > self.drive.q_max_rad {
            return Err(AxisError::OutOfLimits);
        }
        self.q_ref_rad = q_ref_rad;
        self.qd_ff_rad_s = qd_ff_rad_s;
        self.torque_ff_nm = torque_ff_nm;
        self.move_to = None;
        Ok(())
    }

    /// Move to `q_target_rad` at constant `speed_rad_s` (a simple point-to-point
    /// move; also used to return after homing). Needs `Enabled` and homed.
    pub fn move_to(&mut self, q_target_rad: f64, speed_rad_s: f64) -> Result<(), AxisError> {
        if !(q_target_rad.is_finite() && speed_rad_s.is_finite()) || speed_rad_s <= 0.0 {
            return Err(AxisError::NotFinite);
        }
        self.set_target(self.q_ref_rad, 0.0, self.torque_ff_nm)?;
        if q_target_rad < self.drive.q_min_rad || q_target_rad > self.drive.q_max_rad {
            return Err(AxisError::OutOfLimits);
        }
        self.move_to = Some((q_target_rad, speed_rad_s));
        Ok(())
    }

    /// Whether a [`Axis::move_to`] move is in progress.
    pub fn moving(&self) -> bool {
        self.move_to.is_some()
    }

    /// Replace only the torque feed-forward, N m (keeps the reference and any move).
    pub fn set_torque_feedforward(&mut self, torque_ff_nm: f64) {
        if torque_ff_nm.is_finite() {
            self.torque_ff_nm = torque_ff_nm;
        }
    }

    /// Direct torque command (computed torque, force control), N m, bypassing the
    /// cascade; the torque limit, state rules, position range and monitors apply (the
    /// following error is checked against `q_ref_rad`). Only in `Enabled`: in any other state call
    /// [`Axis::control`] for the state's own reaction (quick stop, fault hold).
    pub fn set_torque(
        &mut self,
        torque_nm: f64,
        q_ref_rad: f64,
        qd_ref_rad_s: f64,
    ) -> Result<(), AxisError> {
        if !(torque_nm.is_finite() && q_ref_rad.is_finite() && qd_ref_rad_s.is_finite()) {
            return Err(AxisError::NotFinite);
        }
        if !self.homed {
            return Err(AxisError::NotHomed);
        }
        if self.state != AxisState::Enabled {
            return Err(AxisError::NotEnabled);
        }
        if q_ref_rad < self.drive.q_min_rad || q_ref_rad > self.drive.q_max_rad {
            return Err(AxisError::OutOfLimits);
        }
        let lim = self.drive.torque_limit_nm();
        let tau = torque_nm.clamp(-lim, lim);
        self.q_ref_rad = q_ref_rad;
        self.qd_ff_rad_s = qd_ref_rad_s;
        self.torque_ff_nm = 0.0;
        self.cascade.torque_nm = tau;
        self.cascade.integral_nm = tau;
        self.current_a = self.drive.torque_to_current_a(tau);
        Ok(())
    }

    /// The loop skipped `n` samples (it was polled too late): the next sample's encoder
    /// change spans `n + 1` periods, which the jump monitor allows for.
    pub fn samples_skipped(&mut self, n: u32) {
        self.skipped_samples = self.skipped_samples.saturating_add(n);
    }

    /// Process one sample of the inputs (encoder, index, pot) without computing an
    /// output: updates the position, observer and monitors.
    pub fn sense(&mut self, input: &AxisInput) {
        if let Some(last) = self.last_counts {
            let delta = input.counts.wrapping_sub(last) as i64;
            let elapsed_s = self.dt_s * f64::from(self.skipped_samples.saturating_add(1));
            let jump_limit = self.limits.speed_plausible_rad_s * elapsed_s
                / libm::fabs(self.drive.rad_per_count());
            if libm::fabs(delta as f64) > jump_limit.max(2.0) {
                self.raise_fault(Faults::ENCODER_JUMP);
            } else {
                self.position_counts += delta;
            }
        } else {
            self.observer.reset(self.q_measured_rad(), 0.0);
        }
        self.last_counts = Some(input.counts);
        self.skipped_samples = 0;
        self.observer.update(self.q_measured_rad(), self.dt_s);
        if self.homed && matches!(self.state, AxisState::Enabled | AxisState::QuickStop) {
            let q = self.observer.q_rad;
            let m = self.limits.position_margin_rad;
            if q < self.drive.q_min_rad - m || q > self.drive.q_max_rad + m {
                self.raise_fault(Faults::POSITION_LIMIT);
            } else if self.state == AxisState::Enabled
                && libm::fabs(self.q_ref_rad - q) > self.limits.following_error_max_rad
            {
                self.raise_fault(Faults::FOLLOWING_ERROR);
            }
        }
        if self.state == AxisState::Homing {
            self.homing_step(input);
        }
    }

    fn homing_step(&mut self, input: &AxisInput) {
        let Some(mut run) = self.homing else {
            // Potentiometer method: absolute at once.
            self.set_absolute(input.potentiometer_rad);
            self.state = AxisState::Enabled;
            return;
        };
        let g = self.drive.gear_ratio;
        let two_pi = 2.0 * core::f64::consts::PI;
        if let Some(seek) = run.switch.as_mut() {
            let on = input.home_switch;
            let started_on = *seek.started_on.get_or_insert_with(|| {
                // On the switch: go down to its edge; off it: go up.
                run.speed_rad_s = if on {
                    -run.speed_rad_s
                } else {
                    run.speed_rad_s
                };
                on
            });
            if !seek.edge_passed {
                run.last_index = input.index;
                if on != started_on {
                    seek.edge_passed = true;
                    run.travelled_rad = 0.0;
                } else {
                    run.travelled_rad += libm::fabs(run.speed_rad_s) * self.dt_s;
                    if run.travelled_rad > self.drive.q_max_rad - self.drive.q_min_rad {
                        self.homing = None;
                        self.raise_fault(Faults::NOT_HOMED);
                        return;
                    }
                }
                self.homing = Some(run);
                return;
            }
        }
        if input.index && !run.last_index {
            // Rising edge: the index sits at motor angle 2 pi k, joint angle 2 pi k / G;
            // which k, the potentiometer tells, or (home switch) the travel direction:
            // the first pulse past the switch's edge.
            let k = match run.switch {
                Some(_) => first_pulse_past(g, self.drive.home_switch_rad, run.speed_rad_s > 0.0),
                None => libm::round(g * input.potentiometer_rad / two_pi),
            };
            let old_offset = self.offset_rad;
            self.set_absolute(two_pi * k / g);
            // Return to where the homing started, at the homing speed.
            let start_abs = run.start_rel_rad - old_offset + self.offset_rad;
            self.q_ref_rad = self.observer.q_rad;
            self.move_to = Some((start_abs, libm::fabs(run.speed_rad_s)));
            self.homing = None;
            self.state = AxisState::Enabled;
            return;
        }
        run.last_index = input.index;
        run.travelled_rad += libm::fabs(run.speed_rad_s) * self.dt_s;
        let rev = two_pi / libm::fabs(g);
        if run.travelled_rad > 1.5 * rev {
            self.homing = None;
            self.raise_fault(Faults::NOT_HOMED);
            return;
        }
        self.homing = Some(run);
    }

    /// Compute the output for the current state after [`Axis::sense`]: returns the
    /// motor current reference, A. In `Enabled` with a direct torque command from
    /// [`Axis::set_torque`] call [`Axis::current_a`] instead.
    pub fn control(&mut self) -> f64 {
        let dt = self.dt_s;
        let lim = self.drive.torque_limit_nm();
        let rate = self.limits.current_rate_a_per_s
            * libm::fabs(self.drive.gear_ratio)
            * self.drive.kt_nm_per_a;
        let (q_ref, v_ff, tau_ff) = match self.state {
            AxisState::Disabled | AxisState::Ready => {
                self.hold_here();
                self.cascade.reset();
                self.current_a = 0.0;
                return 0.0;
            }
            AxisState::Fault if self.faults.contains(Faults::ENCODER_JUMP) || self.braked() => {
                self.cascade.reset();
                self.current_a = 0.0;
                return 0.0;
            }
            AxisState::Homing => {
                let v = self.homing.map_or(0.0, |r| r.speed_rad_s);
                self.q_ref_rad += v * dt;
                (self.q_ref_rad, v, 0.0)
            }
            AxisState::Enabled => {
                if let Some((target, speed)) = self.move_to {
                    let step = speed * dt;
                    let d = target - self.q_ref_rad;
                    if libm::fabs(d) <= step {
                        self.q_ref_rad = target;
                        self.qd_ff_rad_s = 0.0;
                        self.move_to = None;
                    } else {
                        self.qd_ff_rad_s = if d > 0.0 { speed } else { -speed };
                    }
                }
                // Advance the reference by its rate between setpoints (first-order hold).
                let q = self.q_ref_rad;
                self.q_ref_rad =
                    (q + self.qd_ff_rad_s * dt).clamp(self.drive.q_min_rad, self.drive.q_max_rad);
                (q, self.qd_ff_rad_s, self.torque_ff_nm)
            }
            AxisState::QuickStop | AxisState::Fault => {
                let dv = self.limits.quick_stop_decel_rad_s2 * dt;
                let v = self.qs_velocity_rad_s;
                self.qs_velocity_rad_s = if v > dv {
                    v - dv
                } else if v < -dv {
                    v + dv
                } else {
                    0.0
                };
                self.q_ref_rad += self.qs_velocity_rad_s * dt;
                (self.q_ref_rad, self.qs_velocity_rad_s, 0.0)
            }
        };
        let tau = self.cascade.update(
            q_ref,
            v_ff,
            tau_ff,
            self.observer.q_rad,
            self.observer.qd_rad_s,
            self.limits.velocity_max_rad_s,
            lim,
            rate,
            dt,
        );
        self.current_a = self.drive.torque_to_current_a(tau);
        self.current_a
    }

    /// Whether the quick-stop / fault ramp has reached zero velocity (and the axis
    /// has come to rest within [`STOPPED_RATE_RAD_S`]).
    pub fn stopped(&self) -> bool {
        self.qs_velocity_rad_s == 0.0 && libm::fabs(self.observer.qd_rad_s) < STOPPED_RATE_RAD_S
    }

    /// Whether the holding brake should be engaged: no current (disabled, ready), an
    /// encoder fault, lost power ([`Axis::cut_power`]), or a fault whose stop ramp has
    /// finished.
    pub fn braked(&self) -> bool {
        match self.state {
            AxisState::Disabled | AxisState::Ready => true,
            AxisState::Fault => {
                self.faults.contains(Faults::ENCODER_JUMP)
                    || self.power_cut
                    || (self.qs_velocity_rad_s == 0.0
                        && libm::fabs(self.observer.qd_rad_s) < STOPPED_RATE_RAD_S)
            }
            _ => false,
        }
    }
}
