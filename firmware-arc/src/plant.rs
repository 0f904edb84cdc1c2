//! Simulated plants implementing the hardware traits, so the controller code runs
//! against them unchanged: a single-axis drive model ([`AxisPlant`], cheap, for axis
//! tests) and the full PUMA 560 ([`PumaPlant`], robot-model forward dynamics with the
//! reflected rotor inertia, viscous and Coulomb friction, current limits, encoder
//! quantisation, index pulses, potentiometers and an optional compliant wall, read
//! through a wrist force sensor model, [`crate::force_sensor`]).
//!
//! Integration: semi-implicit (symplectic) Euler at a fixed step
//! (`v += a dt; q += v dt`), [`PLANT_DT_S`] by default; the PUMA's bias torques
//! `C qd + g` every step (or every [`PumaPlant::bias_update_every`]), its mass matrix
//! every [`DEFAULT_MASS_UPDATE_EVERY`] steps. Coulomb friction is smoothed
//! linearly below [`COULOMB_SMOOTHING_RAD_S`] to keep the fixed-step integration free
//! of chatter. The current loops are ideal (the DAC reference is the motor current),
//! saturated at each drive's current limit.

use crate::drive::AxisDrive;
use crate::force_sensor::ForceSensorModel;
use crate::hw::{
    CHANNELS, CurrentOutput, DigitalLines, EncoderInput, ForceSensor, IndexSensor, SafetyLines,
};
use nalgebra::{SVector, Vector3};
use node_shell::lines::SimLine;
use robot_model::{DriveTerms, Puma560};
use topology::ArmJoints;

/// Default plant integration step, s (10 kHz, the axis loop rate).
pub const PLANT_DT_S: f64 = 1.0e-4;
/// Default steps between mass-matrix updates of [`PumaPlant`] (0.4 ms at 10 kHz).
pub const DEFAULT_MASS_UPDATE_EVERY: u32 = 4;
/// Mass-matrix update period of a plant simulated on an emulated board, steps (2 ms at
/// 10 kHz): with [`EMULATION_BIAS_UPDATE_EVERY`] the plant costs about a third of the
/// instructions of the defaults (`instructions board` in firmware-arc/README.md).
pub const EMULATION_MASS_UPDATE_EVERY: u32 = 20;
/// Bias-torque update period of a plant simulated on an emulated board, steps (0.4 ms
/// at 10 kHz; at the plans' joint rates of at most 0.5 rad/s the arm turns 0.2 mrad in
/// that time).
pub const EMULATION_BIAS_UPDATE_EVERY: u32 = 4;
/// Coulomb friction is `Tc * clamp(qd / v, -1, 1)` with this `v`, rad/s.
pub const COULOMB_SMOOTHING_RAD_S: f64 = 0.01;
/// Width of the simulated index pulse, encoder counts (centred on the index angle;
/// homing faster than this many counts per loop sample could miss it).
pub const INDEX_WIDTH_COUNTS: f64 = 2.0;

/// Smoothed Coulomb friction torque (same sign as `qd`); `tc_pos`, `tc_neg` are the
/// magnitudes (>= 0) for positive and negative motion.
fn coulomb(tc_pos: f64, tc_neg: f64, qd: f64) -> f64 {
    let s = (qd / COULOMB_SMOOTHING_RAD_S).clamp(-1.0, 1.0);
    if s >= 0.0 { tc_pos * s } else { tc_neg * s }
}

fn encoder_counts(drive: &AxisDrive, q_rad: f64, q_power_on_rad: f64) -> i32 {
    let c = (q_rad - q_power_on_rad) / drive.rad_per_count();
    libm::floor(c) as i64 as i32
}

fn index_level(drive: &AxisDrive, q_rad: f64) -> bool {
    // Motor angle in counts modulo one revolution.
    let motor_counts = drive.gear_ratio * q_rad / (2.0 * core::f64::consts::PI)
        * drive.counts_per_motor_rev as f64;
    let m = motor_counts
        - libm::floor(motor_counts / drive.counts_per_motor_rev as f64)
            * drive.counts_per_motor_rev as f64;
    // Centred on motor angle 2 pi k, so the edge is within half a width of it in
    // either direction of travel.
    m < 0.5 * INDEX_WIDTH_COUNTS || m > drive.counts_per_motor_rev as f64 - 0.5 * INDEX_WIDTH_COUNTS
}

/// The home switch: on at and above its edge.
fn home_switch_level(drive: &AxisDrive, q_rad: f64) -> bool {
    q_rad >= drive.home_switch_rad
}

fn pot_reading(q_rad: f64, axis: usize) -> f64 {
    // Deterministic "noise": a few milliradians of non-linearity.
    q_rad + 0.003 * libm::sin(7.0 * q_rad + axis as f64)
}

/// Parameters of one simulated axis (link side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPlantParams {
    /// Drive (gear, encoder, kt, current limit).
    pub drive: AxisDrive,
    /// Total link-side inertia incl. rotor, kg m^2.
    pub inertia_kgm2: f64,
    /// Viscous friction, N m s / rad (link side).
    pub viscous_nms_per_rad: f64,
    /// Coulomb friction for positive/negative motion, N m (link side, both >= 0).
    pub coulomb_nm: [f64; 2],
    /// Gravity torque amplitude: `tau_g = gravity_nm * cos(q)`, N m.
    pub gravity_nm: f64,
}

impl AxisPlantParams {
    /// Joint `joint` of the PUMA with the inertia at the nominal pose, its friction
    /// and no gravity.
    pub fn puma560(arm: &Puma560, joint: usize) -> Self {
        let drive = crate::drive::puma560_drives(arm)[joint];
        let d = &arm.drives[joint];
        let g = libm::fabs(d.gear_ratio);
        AxisPlantParams {
            drive,
            inertia_kgm2: drive.inertia_nominal_kgm2,
            viscous_nms_per_rad: drive.viscous_nominal_nms_per_rad,
            coulomb_nm: [g * d.tc_pos_nm, -g * d.tc_neg_nm],
            gravity_nm: 0.0,
        }
    }
}

/// One simulated axis: `J qdd = G kt i - B qd - Tc(qd) - tau_g(q)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPlant {
    /// Parameters (may be changed during a run, e.g. a payload change).
    pub params: AxisPlantParams,
    /// Joint angle, rad.
    pub q_rad: f64,
    /// Joint rate, rad/s.
    pub qd_rad_s: f64,
    /// Applied (limited) current, A.
    pub current_a: f64,
    /// External disturbance torque, N m.
    pub disturbance_nm: f64,
    q_power_on_rad: f64,
}

impl AxisPlant {
    /// At rest at `q_rad`; the encoder counts from 0 at this angle.
    pub fn new(params: AxisPlantParams, q_rad: f64) -> Self {
        AxisPlant {
            params,
            q_rad,
            qd_rad_s: 0.0,
            current_a: 0.0,
            disturbance_nm: 0.0,
            q_power_on_rad: q_rad,
        }
    }

    /// Joint torque the motor applies now, N m.
    pub fn motor_torque_nm(&self) -> f64 {
        self.params.drive.current_to_torque_nm(self.current_a)
    }

    /// Integrate one step.
    pub fn step(&mut self, dt_s: f64) {
        let p = &self.params;
        let tau = self.motor_torque_nm()
            - p.viscous_nms_per_rad * self.qd_rad_s
            - coulomb(p.coulomb_nm[0], p.coulomb_nm[1], self.qd_rad_s)
            - p.gravity_nm * libm::cos(self.q_rad)
            + self.disturbance_nm;
        self.qd_rad_s += tau / p.inertia_kgm2 * dt_s;
        self.q_rad += self.qd_rad_s * dt_s;
    }

    /// Encoder count now.
    pub fn counts(&self) -> i32 {
        encoder_counts(&self.params.drive, self.q_rad, self.q_power_on_rad)
    }

    /// Set the current reference (saturated at the current limit).
    pub fn set_current_a(&mut self, current_a: f64) {
        let l = self.params.drive.current_limit_a;
        self.current_a = if current_a.is_finite() {
            current_a.clamp(-l, l)
        } else {
            0.0
        };
    }
}

/// Up to [`CHANNELS`] independent axes on one simulated board, with a clock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisBoardSim {
    /// The axes.
    pub axes: [AxisPlant; CHANNELS],
    /// Simulated time, microseconds.
    pub now_us: u64,
    /// Integration step, microseconds.
    pub step_us: u64,
    latched: [i32; CHANNELS],
}

impl AxisBoardSim {
    /// A board of these axes at time 0, integrating every `step_us`.
    pub fn new(axes: [AxisPlant; CHANNELS], step_us: u64) -> Self {
        let latched = core::array::from_fn(|i| axes[i].counts());
        AxisBoardSim {
            axes,
            now_us: 0,
            step_us: step_us.max(1),
            latched,
        }
    }
    /// Integrate up to `now_us`.
    pub fn advance_to(&mut self, now_us: u64) {
        while self.now_us + self.step_us <= now_us {
            let dt = self.step_us as f64 * 1e-6;
            for a in &mut self.axes {
                a.step(dt);
            }
            self.now_us += self.step_us;
        }
    }
}

/// Independent axes carry no tool: no force sensor.
impl ForceSensor for AxisBoardSim {
    fn force_base_n(&mut self) -> Option<[f64; 3]> {
        None
    }
}

impl EncoderInput for AxisBoardSim {
    fn latch(&mut self, now_us: u64) {
        self.advance_to(now_us);
        self.latched = core::array::from_fn(|i| self.axes[i].counts());
    }
    fn counts(&self, axis: usize) -> i32 {
        self.latched.get(axis).copied().unwrap_or(0)
    }
}

impl CurrentOutput for AxisBoardSim {
    fn set_current_a(&mut self, axis: usize, current_a: f64) {
        if let Some(a) = self.axes.get_mut(axis) {
            a.set_current_a(current_a);
        }
    }
}

/// The axis simulation has no lines: no enable, no switches, the chain always closed.
impl SafetyLines for AxisBoardSim {
    fn set_amplifier_enable(&mut self, _: usize, _: bool) {}
    fn limit_tripped(&mut self, _: usize) -> bool {
        false
    }
    fn estop_open(&mut self) -> bool {
        false
    }
}

impl IndexSensor for AxisBoardSim {
    fn index_pulse(&self, axis: usize) -> bool {
        self.axes
            .get(axis)
            .is_some_and(|a| index_level(&a.params.drive, a.q_rad))
    }
    fn potentiometer_rad(&self, axis: usize) -> f64 {
        self.axes
            .get(axis)
            .map_or(0.0, |a| pot_reading(a.q_rad, axis))
    }
    fn home_switch(&mut self, axis: usize) -> bool {
        self.axes
            .get(axis)
            .is_some_and(|a| home_switch_level(&a.params.drive, a.q_rad))
    }
}

/// A stiff planar wall: contact force `F = n (k p - d (v . n))` (clamped >= 0) for
/// penetration `p = -(x - x0) . n > 0` of the tool origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// Unit normal pointing out of the wall into free space, base frame.
    pub normal_base: [f64; 3],
    /// A point on the wall surface, base frame, m.
    pub point_base_m: [f64; 3],
    /// Stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping, N s/m.
    pub damping_ns_per_m: f64,
}

/// The simulated PUMA 560 with drives.
#[derive(Clone, Debug, PartialEq)]
pub struct PumaPlant {
    /// Arm model used for the simulation (change `links[5].mass_kg` for a payload).
    pub arm: Puma560,
    /// Drives (gear, encoder, kt, current limit).
    pub drives: [AxisDrive; 6],
    /// Joint angles, rad.
    pub q_rad: [f64; 6],
    /// Joint rates, rad/s.
    pub qd_rad_s: [f64; 6],
    /// Applied currents, A.
    pub current_a: [f64; 6],
    /// Optional wall in contact with the tool.
    pub wall: Option<Wall>,
    /// Last contact force on the tool, base frame, N.
    pub contact_force_base_n: [f64; 3],
    /// Simulated time, microseconds.
    pub now_us: u64,
    /// Integration step, microseconds.
    pub step_us: u64,
    /// Holding brakes: a braked joint is locked at its angle.
    pub brake: [bool; 6],
    /// Added to the encoder counts (fault injection: a non-zero step is a jump).
    pub encoder_glitch_counts: [i32; 6],
    /// Steps between mass-matrix updates (1 = every step); M changes slowly with q.
    pub mass_update_every: u32,
    /// Steps between updates of the bias torques `C(q, qd) qd + g(q)` (1 = every
    /// step, the default); an emulated board that cannot afford the dynamics every
    /// step trades accuracy for speed here.
    pub bias_update_every: u32,
    /// Last bias torque `C(q, qd) qd + g(q)`, N m.
    pub bias_nm: [f64; 6],
    /// Lower Cholesky factor of the mass matrix M (rotor inertia included) at its last
    /// update, or `None` if M was not positive definite.
    mass_factor: Option<robot_model::puma560::Mat6>,
    steps: u64,
    q_power_on_rad: [f64; 6],
    latched: [i32; 6],
    /// Index seen at an integration step since the last latch, and what the last latch
    /// captured: like an encoder interface's index capture, so a loop that samples
    /// late (a stalled emulator) still sees an index the joint passed in between.
    index_seen: [bool; 6],
    index_captured: [bool; 6],
    steps_at_latch: u64,
}

impl PumaPlant {
    /// The standard PUMA at rest at `q_rad`, encoders counting from 0 there.
    pub fn new(q_rad: [f64; 6]) -> Self {
        let arm = Puma560::standard();
        let drives = crate::drive::puma560_drives(&arm);
        let mut p = PumaPlant {
            arm,
            drives,
            q_rad,
            qd_rad_s: [0.0; 6],
            current_a: [0.0; 6],
            wall: None,
            contact_force_base_n: [0.0; 3],
            now_us: 0,
            step_us: (PLANT_DT_S * 1e6) as u64,
            brake: [false; 6],
            encoder_glitch_counts: [0; 6],
            mass_update_every: DEFAULT_MASS_UPDATE_EVERY,
            bias_update_every: 1,
            bias_nm: [0.0; 6],
            mass_factor: None,
            steps: 0,
            q_power_on_rad: q_rad,
            latched: [0; 6],
            index_seen: [false; 6],
            index_captured: [false; 6],
            steps_at_latch: 0,
        };
        p.latch_all();
        p
    }

    fn latch_all(&mut self) {
        // A second latch at the same instant (the other board on a shared arm) keeps
        // the capture.
        if self.steps != self.steps_at_latch {
            self.index_captured = self.index_seen;
            self.index_seen = [false; 6];
            self.steps_at_latch = self.steps;
        }
        self.latched = core::array::from_fn(|i| {
            encoder_counts(&self.drives[i], self.q_rad[i], self.q_power_on_rad[i])
                .wrapping_add(self.encoder_glitch_counts[i])
        });
    }

    /// Joint torques the motors apply now, N m.
    pub fn motor_torque_nm(&self) -> [f64; 6] {
        core::array::from_fn(|i| self.drives[i].current_to_torque_nm(self.current_a[i]))
    }

    /// Set the current of joint `joint` (saturated at its limit).
    pub fn set_current_a(&mut self, joint: usize, current_a: f64) {
        if let Some(d) = self.drives.get(joint) {
            let l = d.current_limit_a;
            self.current_a[joint] = if current_a.is_finite() {
                current_a.clamp(-l, l)
            } else {
                0.0
            };
        }
    }

    /// Set a joint torque directly (converted to current and saturated), N m.
    pub fn set_torque_nm(&mut self, joint: usize, torque_nm: f64) {
        if let Some(d) = self.drives.get(joint) {
            let i = d.torque_to_current_a(torque_nm);
            self.set_current_a(joint, i);
        }
    }

    /// Friction torque at the current rates, N m (link side, opposing motion).
    pub fn friction_nm(&self) -> [f64; 6] {
        core::array::from_fn(|i| {
            let d = &self.arm.drives[i];
            let g = d.gear_ratio;
            d.b_nms_per_rad * g * g * self.qd_rad_s[i]
                + libm::fabs(g) * coulomb(d.tc_pos_nm, -d.tc_neg_nm, self.qd_rad_s[i])
        })
    }

    /// Joint torque of the external (contact) force, N m, and updates the force.
    fn contact_torque_nm(&mut self) -> [f64; 6] {
        let Some(w) = self.wall else {
            self.contact_force_base_n = [0.0; 3];
            return [0.0; 6];
        };
        let pose = self.arm.fk(&self.q_rad);
        let j = self.arm.jacobian(&self.q_rad);
        let n = Vector3::from(w.normal_base);
        let x = pose.pos_m - Vector3::from(w.point_base_m);
        let pen = -x.dot(&n);
        if pen <= 0.0 {
            self.contact_force_base_n = [0.0; 3];
            return [0.0; 6];
        }
        let qd = SVector::<f64, 6>::from_column_slice(&self.qd_rad_s);
        let v = (j * qd).fixed_rows::<3>(0).into_owned();
        let mag = (w.stiffness_n_per_m * pen - w.damping_ns_per_m * v.dot(&n)).max(0.0);
        let f = n * mag;
        self.contact_force_base_n = [f[0], f[1], f[2]];
        core::array::from_fn(|i| j[(0, i)] * f[0] + j[(1, i)] * f[1] + j[(2, i)] * f[2])
    }

    /// Integrate one step of `dt_s`: `M(q) qdd = tau_motor - C qd - g - friction + J^T F`.
    pub fn step(&mut self, dt_s: f64) {
        let tau_m = self.motor_torque_nm();
        let fr = self.friction_nm();
        let ext = self.contact_torque_nm();
        let tau: [f64; 6] = core::array::from_fn(|i| tau_m[i] - fr[i] + ext[i]);
        if !tau
            .iter()
            .chain(&self.q_rad)
            .chain(&self.qd_rad_s)
            .all(|v| v.is_finite())
        {
            return;
        }
        // M qdd = tau - (C qd + g), M with the rotor inertia, by Cholesky (factored
        // when M is updated).
        let due = |every: u32| self.steps.is_multiple_of(every.max(1) as u64);
        if due(self.bias_update_every) {
            self.bias_nm = self.arm.inverse_dynamics(
                &self.q_rad,
                &self.qd_rad_s,
                &[0.0; 6],
                DriveTerms::RIGID,
            );
        }
        if due(self.mass_update_every) || self.mass_factor.is_none() {
            let mass = self.arm.mass_matrix(&self.q_rad, true);
            self.mass_factor = mass.cholesky().map(|c| c.l());
        }
        self.steps += 1;
        let rhs = SVector::<f64, 6>::from_fn(|i, _| tau[i] - self.bias_nm[i]);
        let Some(qdd) = self.mass_factor.as_ref().and_then(|l| {
            let y = l.solve_lower_triangular(&rhs)?;
            l.tr_solve_lower_triangular(&y)
        }) else {
            return;
        };
        let q_before = self.q_rad;
        for i in 0..6 {
            if self.brake[i] {
                // Locked joint (the reaction on the other joints is neglected).
                self.qd_rad_s[i] = 0.0;
                continue;
            }
            self.qd_rad_s[i] += qdd[i] * dt_s;
            self.q_rad[i] += self.qd_rad_s[i] * dt_s;
        }
        for (i, q_old) in q_before.iter().enumerate() {
            // The index sits at whole motor revolutions: seen when on it or crossed.
            let d = &self.drives[i];
            let rev = |q: f64| libm::floor(d.gear_ratio * q / (2.0 * core::f64::consts::PI));
            self.index_seen[i] |=
                index_level(d, self.q_rad[i]) || rev(*q_old) != rev(self.q_rad[i]);
        }
    }

    /// Integrate up to `now_us` in fixed steps.
    pub fn advance_to(&mut self, now_us: u64) {
        while self.now_us + self.step_us <= now_us {
            self.step(self.step_us as f64 * 1e-6);
            self.now_us += self.step_us;
        }
    }

    /// Integrate to `now_us` and latch all encoders.
    pub fn latch(&mut self, now_us: u64) {
        self.advance_to(now_us);
        self.latch_all();
    }

    /// Latched encoder count of joint `joint`.
    pub fn counts(&self, joint: usize) -> i32 {
        self.latched.get(joint).copied().unwrap_or(0)
    }

    /// Index channel of joint `joint`: its level now, or an index passed since the
    /// previous latch (captured).
    pub fn index_pulse(&self, joint: usize) -> bool {
        joint < 6
            && (self.index_captured[joint] || index_level(&self.drives[joint], self.q_rad[joint]))
    }

    /// Whether joint `joint` is on its home switch (at or above its edge).
    pub fn home_switch(&self, joint: usize) -> bool {
        joint < 6 && home_switch_level(&self.drives[joint], self.q_rad[joint])
    }

    /// Potentiometer reading of joint `joint`, rad.
    pub fn potentiometer_rad(&self, joint: usize) -> f64 {
        if joint < 6 {
            pot_reading(self.q_rad[joint], joint)
        } else {
            0.0
        }
    }
}

/// One board's view of a simulated PUMA: its channels map to its joints; the other
/// board's joints are held by a built-in ideal controller (model compensation plus a
/// stiff PD to their initial angles), standing in for the other board. This is the
/// hardware of a single-board simulation (host tests, QEMU image).
#[derive(Clone, Debug, PartialEq)]
pub struct SimBoard {
    /// The simulated arm.
    pub plant: PumaPlant,
    /// Which joints the board drives.
    pub joints: ArmJoints,
    /// Hold targets of the foreign joints, rad.
    pub foreign_hold_rad: [f64; 6],
    /// The board's digital lines: the amplifier enables and brake releases the
    /// firmware drives (the plant applies current only through an enabled amplifier
    /// and a released brake), the limit switches the plant drives (just past each
    /// joint's range, [`LIMIT_SWITCH_MARGIN_RAD`]) and the emergency-stop chain a
    /// test opens (`lines.estop_chain_closed.high = false`; it also cuts the
    /// amplifiers' supply).
    pub lines: DigitalLines<SimLine, SimLine>,
    /// The current the firmware last commanded per channel, A (before the lines
    /// decide whether it flows).
    pub commanded_a: [f64; CHANNELS],
    /// The wrist force sensor, on the board that drives joint 1 (the board that
    /// can run force control); `None` on the others.
    pub force_sensor: Option<ForceSensorModel>,
}

impl SimBoard {
    /// A board driving `joints` of a PUMA at rest at `q_rad`.
    pub fn new(joints: ArmJoints, q_rad: [f64; 6]) -> Self {
        SimBoard {
            plant: PumaPlant::new(q_rad),
            joints,
            foreign_hold_rad: q_rad,
            lines: DigitalLines {
                amplifier_enable: [SimLine::at(false); CHANNELS],
                brake_release: [SimLine::at(false); CHANNELS],
                limit_ok: [[SimLine::at(true); 2]; CHANNELS],
                home: [SimLine::at(false); CHANNELS],
                estop_chain_closed: SimLine::at(true),
            },
            commanded_a: [0.0; CHANNELS],
            force_sensor: (joints.first_joint() == 0).then(ForceSensorModel::default),
        }
    }

    fn hold_foreign(&mut self) {
        let p = &mut self.plant;
        // Bias (gravity, Coriolis) plus friction plus a stiff PD for the joints of the
        // other board (the bias of the previous step).
        let g = p.bias_nm;
        let fr = p.friction_nm();
        let m = p.arm.motor_inertia_link_side();
        for j in 0..6 {
            if !self.joints.owns(j) {
                let w = 60.0;
                let kp = m[j] * w * w;
                let kd = 2.0 * m[j] * w;
                let tau = g[j] + fr[j] + kp * (self.foreign_hold_rad[j] - p.q_rad[j])
                    - kd * p.qd_rad_s[j];
                p.set_torque_nm(j, tau);
            }
        }
    }

    /// Integrate to `now_us`, updating the foreign joints' controller every step.
    pub fn advance_to(&mut self, now_us: u64) {
        while self.plant.now_us + self.plant.step_us <= now_us {
            self.hold_foreign();
            let dt = self.plant.step_us as f64 * 1e-6;
            self.plant.step(dt);
            self.plant.now_us += self.plant.step_us;
            if let Some(sensor) = &mut self.force_sensor {
                sensor.step(&self.plant.contact_force_base_n, dt);
            }
        }
    }

    fn joint(&self, axis: usize) -> Option<usize> {
        (axis < self.joints.axes()).then(|| self.joints.first_joint() + axis)
    }

    /// Simulated time, microseconds.
    pub fn time_us(&self) -> u64 {
        self.plant.now_us
    }

    /// Jump the simulated time to `now_us` without integrating (the simulated world
    /// pauses, e.g. while an emulator is descheduled); never moves time back.
    pub fn set_time_us(&mut self, now_us: u64) {
        self.plant.now_us = self.plant.now_us.max(now_us);
    }
}

impl EncoderInput for SimBoard {
    fn latch(&mut self, now_us: u64) {
        self.advance_to(now_us);
        self.plant.latch_all();
        for c in 0..self.joints.axes() {
            let j = self.joints.first_joint() + c;
            let q = self.plant.q_rad[j];
            let arm = &self.plant.arm;
            self.lines.limit_ok[c] = [
                SimLine::at(q >= arm.q_min_rad[j] - LIMIT_SWITCH_MARGIN_RAD),
                SimLine::at(q <= arm.q_max_rad[j] + LIMIT_SWITCH_MARGIN_RAD),
            ];
            self.lines.home[c] = SimLine::at(self.plant.home_switch(j));
        }
    }
    fn counts(&self, axis: usize) -> i32 {
        self.joint(axis).map_or(0, |j| self.plant.counts(j))
    }
}

impl CurrentOutput for SimBoard {
    fn set_current_a(&mut self, axis: usize, current_a: f64) {
        if let Some(c) = self.commanded_a.get_mut(axis) {
            *c = current_a;
        }
        if let Some(j) = self.joint(axis) {
            let powered = self.lines.amplifier_enable[axis].high
                && self.lines.brake_release[axis].high
                && self.lines.estop_chain_closed.high;
            self.plant
                .set_current_a(j, if powered { current_a } else { 0.0 });
        }
    }
    fn set_brake(&mut self, axis: usize, engaged: bool) {
        if let Some(j) = self.joint(axis) {
            self.lines.set_brake(axis, engaged);
            self.plant.brake[j] = !self.lines.brake_release[axis].high;
        }
    }
}

impl SafetyLines for SimBoard {
    fn set_amplifier_enable(&mut self, axis: usize, on: bool) {
        self.lines.set_amplifier_enable(axis, on);
    }
    fn limit_tripped(&mut self, axis: usize) -> bool {
        self.lines.limit_tripped(axis)
    }
    fn estop_open(&mut self) -> bool {
        self.lines.estop_open()
    }
}

impl IndexSensor for SimBoard {
    fn index_pulse(&self, axis: usize) -> bool {
        self.joint(axis).is_some_and(|j| self.plant.index_pulse(j))
    }
    fn potentiometer_rad(&self, axis: usize) -> f64 {
        self.joint(axis)
            .map_or(0.0, |j| self.plant.potentiometer_rad(j))
    }
    fn home_switch(&mut self, axis: usize) -> bool {
        self.lines.home_switch(axis)
    }
}

/// The wrist force sensor is wired to the board that drives the arm's first joints
/// ([`SimBoard::force_sensor`]); it reads the plant's contact force through the
/// sensor model.
impl ForceSensor for SimBoard {
    fn force_base_n(&mut self) -> Option<[f64; 3]> {
        self.force_sensor.as_mut().map(ForceSensorModel::read)
    }
}

/// How far past the joint's range its limit switches sit, rad: the software limits
/// act first, the switches catch a joint that overran them.
pub const LIMIT_SWITCH_MARGIN_RAD: f64 = 0.02;

/// One board's port onto a simulated arm shared by both boards (no foreign-joint
/// stand-in: the other board drives its own joints through its own port). The plant
/// integrates to the latest latch time of either board.
#[derive(Clone, Copy, Debug)]
pub struct SharedArmPort<'a> {
    /// The shared arm.
    pub plant: &'a core::cell::RefCell<PumaPlant>,
    /// Which joints this port's channels map to.
    pub joints: ArmJoints,
}

impl SharedArmPort<'_> {
    fn joint(&self, axis: usize) -> Option<usize> {
        (axis < self.joints.axes()).then(|| self.joints.first_joint() + axis)
    }
}

impl EncoderInput for SharedArmPort<'_> {
    fn latch(&mut self, now_us: u64) {
        self.plant.borrow_mut().latch(now_us);
    }
    fn counts(&self, axis: usize) -> i32 {
        self.joint(axis)
            .map_or(0, |j| self.plant.borrow().counts(j))
    }
}

impl CurrentOutput for SharedArmPort<'_> {
    fn set_current_a(&mut self, axis: usize, current_a: f64) {
        if let Some(j) = self.joint(axis) {
            self.plant.borrow_mut().set_current_a(j, current_a);
        }
    }
    fn set_brake(&mut self, axis: usize, engaged: bool) {
        if let Some(j) = self.joint(axis) {
            self.plant.borrow_mut().brake[j] = engaged;
        }
    }
}

/// The shared-arm port has no lines: no enable, no switches, the chain always closed
/// (two boards on one simulated arm test the coordination, not the lines).
impl SafetyLines for SharedArmPort<'_> {
    fn set_amplifier_enable(&mut self, _: usize, _: bool) {}
    fn limit_tripped(&mut self, _: usize) -> bool {
        false
    }
    fn estop_open(&mut self) -> bool {
        false
    }
}

/// Two boards on one simulated arm: the contact force as it is (no sensor model).
impl ForceSensor for SharedArmPort<'_> {
    fn force_base_n(&mut self) -> Option<[f64; 3]> {
        Some(self.plant.borrow().contact_force_base_n)
    }
}

impl IndexSensor for SharedArmPort<'_> {
    fn index_pulse(&self, axis: usize) -> bool {
        self.joint(axis)
            .is_some_and(|j| self.plant.borrow().index_pulse(j))
    }
    fn potentiometer_rad(&self, axis: usize) -> f64 {
        self.joint(axis)
            .map_or(0.0, |j| self.plant.borrow().potentiometer_rad(j))
    }
    fn home_switch(&mut self, axis: usize) -> bool {
        self.joint(axis)
            .is_some_and(|j| self.plant.borrow().home_switch(j))
    }
}
