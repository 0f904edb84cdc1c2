//! Simulated tendon-driven hand: the plant the controller runs against in host tests
//! (and later inside the QEMU image). `no_std`, no allocation, deterministic.
//!
//! Per finger: 4 DC motors (motor-side inertia, viscous and Coulomb friction, torque
//! constant, current-mode amplifier) turning drums through a gear; 4 elastic tendons
//! over the pulleys of the structure matrix `A` (tension `k s + c s_dot` only while the
//! stretch `s = x - A^T q > 0`, zero when slack); 3 joints with inertia, viscous and
//! Coulomb friction and stiff end stops. The pots read the drum angle as a 12-bit
//! count with seeded Gaussian noise. Integration: semi-implicit Euler with fixed
//! substeps ([`PlantParams::substep_s`]).
//!
//! Simplification (documented): the joint inertia is a constant diagonal matrix, no
//! gravity (the hand model has no link masses), no velocity-dependent coupling.

// Index loops over joints/tendons mirror the equations (A[j][t]).
#![allow(clippy::needless_range_loop)]

use robot_model::tendon::{JOINTS, TENDONS};
use robot_model::{Hand, HandParams};

use crate::hw::{
    ADC_CHANNELS, AnalogInput, AnalogOutput, COUNTS_MAX, DAC_CHANNELS, DacScaling, HandLines,
    MOTORS, PotCalibration, SafetyLines,
};
use crate::prng::XorShift64;
use crate::{FINGERS, FirmwareError};
use node_shell::lines::SimLine;

/// Physical parameters of the simulated hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams {
    /// Geometry, limits and tendon routing.
    pub hand: HandParams,
    /// Tendon stiffness, N/m (each tendon).
    pub tendon_stiffness_n_per_m: f64,
    /// Tendon internal damping, N s/m (acts only while stretched).
    pub tendon_damping_n_s_per_m: f64,
    /// Joint inertia (diagonal, constant), kg m^2.
    pub joint_inertia_kg_m2: [f64; JOINTS],
    /// Joint viscous friction, N m s/rad.
    pub joint_damping_nm_s_per_rad: [f64; JOINTS],
    /// Joint Coulomb friction, N m.
    pub joint_friction_nm: [f64; JOINTS],
    /// End-stop stiffness beyond the joint limits, N m/rad.
    pub joint_limit_stiffness_nm_per_rad: f64,
    /// End-stop damping beyond the joint limits, N m s/rad.
    pub joint_limit_damping_nm_s_per_rad: f64,
    /// Motor + gearbox inertia at the motor shaft, kg m^2.
    pub motor_inertia_kg_m2: f64,
    /// Motor viscous friction at the motor shaft, N m s/rad.
    pub motor_damping_nm_s_per_rad: f64,
    /// Motor + gearbox Coulomb friction at the motor shaft, N m.
    pub motor_friction_nm: f64,
    /// Motor torque constant, N m/A.
    pub torque_constant_nm_per_a: f64,
    /// Pot calibration (counts <-> tendon excursion).
    pub pot: PotCalibration,
    /// Amplifier reference scaling (DAC counts <-> current).
    pub dac: DacScaling,
    /// Standard deviation of the pot noise, counts.
    pub pot_noise_counts: f64,
    /// Integration substep, s.
    pub substep_s: f64,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for PlantParams {
    /// Nominal hand: 50 kN/m tendons, small DC motors (1e-6 kg m^2, 10 mN m/A, +-2 A),
    /// 0.5 count pot noise, 50 us substeps.
    fn default() -> Self {
        PlantParams {
            hand: HandParams::default(),
            tendon_stiffness_n_per_m: 50_000.0,
            tendon_damping_n_s_per_m: 20.0,
            joint_inertia_kg_m2: [4e-5, 2e-5, 1e-5],
            joint_damping_nm_s_per_rad: [0.01, 0.005, 0.003],
            joint_friction_nm: [2e-3, 1.5e-3, 1e-3],
            joint_limit_stiffness_nm_per_rad: 20.0,
            joint_limit_damping_nm_s_per_rad: 0.05,
            motor_inertia_kg_m2: 1e-6,
            motor_damping_nm_s_per_rad: 1e-6,
            motor_friction_nm: 1e-4,
            torque_constant_nm_per_a: 0.01,
            pot: PotCalibration::DEFAULT,
            dac: DacScaling::DEFAULT,
            pot_noise_counts: 0.5,
            substep_s: 50e-6,
            seed: 1,
        }
    }
}

/// Fault injected into one simulated motor drive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MotorFault {
    /// Healthy.
    #[default]
    None,
    /// Amplifier dead: no torque, the tendon back-drives the motor (goes slack).
    Free,
    /// Amplifier stuck at +full-scale current (over-tensions the tendon).
    Runaway,
    /// The tendon came off its pulleys / broke: zero tension whatever the stretch.
    Snapped,
}

/// State of one simulated finger.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct FingerState {
    q_rad: [f64; JOINTS],
    qd_rad_s: [f64; JOINTS],
    motor_rad: [f64; TENDONS],
    motor_rad_s: [f64; TENDONS],
    tension_n: [f64; TENDONS],
}

/// The simulated hand with its converters. Implements [`AnalogInput`] and
/// [`AnalogOutput`], so the controller runs against it unchanged.
#[derive(Clone, Debug)]
pub struct HandPlant {
    params: PlantParams,
    hand: Hand,
    a_m: [[f64; TENDONS]; JOINTS],
    fingers: [FingerState; FINGERS],
    current_a: [f64; MOTORS],
    faults: [MotorFault; MOTORS],
    rng: XorShift64,
    time_s: f64,
    time_us: u64,
    /// The controller's digital lines: the amplifier enables it drives (a motor
    /// carries current only through an enabled amplifier and a closed chain; they
    /// start enabled so that the hand controller alone drives the plant, and the
    /// board application drives them every frame) and the emergency-stop chain a
    /// test opens (`lines.estop_chain_closed.high = false`).
    pub lines: HandLines<SimLine, SimLine>,
    /// The motor currents the controller last commanded, A (before the lines decide
    /// whether they flow).
    pub commanded_a: [f64; MOTORS],
}

fn smooth_sign(v: f64, eps: f64) -> f64 {
    v / (libm::fabs(v) + eps)
}

impl HandPlant {
    /// A plant at rest in joint configuration `q0_rad` (per finger), every tendon just
    /// taut (zero stretch, zero tension) and zero current.
    pub fn new(
        params: PlantParams,
        q0_rad: [[f64; JOINTS]; FINGERS],
    ) -> Result<Self, FirmwareError> {
        let hand = Hand::new(params.hand).map_err(FirmwareError::Hand)?;
        if !(params.substep_s > 0.0
            && params.substep_s <= 1e-3
            && params.tendon_stiffness_n_per_m > 0.0
            && params.motor_inertia_kg_m2 > 0.0
            && params.joint_inertia_kg_m2.iter().all(|i| *i > 0.0))
        {
            return Err(FirmwareError::InvalidParameter);
        }
        let a_m = params.hand.tendon.structure_m;
        let mut plant = HandPlant {
            params,
            hand,
            a_m,
            fingers: [FingerState::default(); FINGERS],
            current_a: [0.0; MOTORS],
            faults: [MotorFault::None; MOTORS],
            rng: XorShift64::new(params.seed),
            time_s: 0.0,
            time_us: 0,
            lines: HandLines {
                amplifier_enable: [SimLine::at(true); FINGERS],
                estop_chain_closed: SimLine::at(true),
            },
            commanded_a: [0.0; MOTORS],
        };
        for (f, q0) in q0_rad.iter().enumerate() {
            let x = plant.excursions_m(q0);
            let st = &mut plant.fingers[f];
            st.q_rad = *q0;
            for t in 0..TENDONS {
                st.motor_rad[t] =
                    x[t] * params.hand.tendon.gear_ratio[t] / params.hand.tendon.drum_radius_m[t];
            }
        }
        Ok(plant)
    }

    /// Parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The hand model of the plant.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    fn excursions_m(&self, q: &[f64; JOINTS]) -> [f64; TENDONS] {
        core::array::from_fn(|t| (0..JOINTS).map(|j| self.a_m[j][t] * q[j]).sum())
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// True joint angles of finger `f`, rad.
    pub fn q_rad(&self, f: usize) -> [f64; JOINTS] {
        self.fingers[f].q_rad
    }

    /// True joint rates of finger `f`, rad/s.
    pub fn qd_rad_s(&self, f: usize) -> [f64; JOINTS] {
        self.fingers[f].qd_rad_s
    }

    /// True tendon tensions of finger `f`, N (0 = slack).
    pub fn tension_n(&self, f: usize) -> [f64; TENDONS] {
        self.fingers[f].tension_n
    }

    /// True fingertip centre of finger `f` in the palm frame, m.
    pub fn tip_palm_m(&self, f: usize) -> [f64; 3] {
        let p = self
            .hand
            .tip_palm_m(f, &self.fingers[f].q_rad)
            .unwrap_or_default();
        [p.x, p.y, p.z]
    }

    /// True tendon excursion taken up by motor `m`, m.
    pub fn excursion_m(&self, m: usize) -> f64 {
        let (f, t) = (m / TENDONS, m % TENDONS);
        self.fingers[f].motor_rad[t] * self.params.hand.tendon.drum_radius_m[t]
            / self.params.hand.tendon.gear_ratio[t]
    }

    /// Current reference applied to motor `m`, A.
    pub fn current_a(&self, m: usize) -> f64 {
        self.current_a[m]
    }

    /// Inject a drive fault into motor `m` (0..12).
    pub fn set_motor_fault(&mut self, m: usize, fault: MotorFault) {
        if m < MOTORS {
            self.faults[m] = fault;
        }
    }

    /// Integrate until the simulated time reaches `now_us` (fixed substeps; the
    /// remainder below one substep is carried to the next call).
    pub fn advance_to_us(&mut self, now_us: u64) {
        let sub_us = (self.params.substep_s * 1e6) as u64;
        let sub_us = sub_us.max(1);
        while self.time_us + sub_us <= now_us {
            self.substep(sub_us as f64 * 1e-6);
            self.time_us += sub_us;
        }
    }

    /// Set the simulated clock to `now_us` without integrating (align the plant with
    /// the board clock once at start-up, before the first [`HandPlant::advance_to_us`]).
    pub fn set_time_us(&mut self, now_us: u64) {
        self.time_us = now_us;
    }

    /// Simulated time, us.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Integrate `dt_s` seconds in fixed substeps.
    pub fn step(&mut self, dt_s: f64) {
        let target = self.time_us + libm::round(dt_s * 1e6) as u64;
        self.advance_to_us(target);
    }

    fn substep(&mut self, h: f64) {
        let p = &self.params;
        let tp = &p.hand.tendon;
        let fp = &p.hand.finger;
        for f in 0..FINGERS {
            let mut st = self.fingers[f];
            // Tendon stretch and tension.
            let x_q: [f64; TENDONS] =
                core::array::from_fn(|t| (0..JOINTS).map(|j| self.a_m[j][t] * st.q_rad[j]).sum());
            let xd_q: [f64; TENDONS] = core::array::from_fn(|t| {
                (0..JOINTS).map(|j| self.a_m[j][t] * st.qd_rad_s[j]).sum()
            });
            for t in 0..TENDONS {
                let k_drum = tp.drum_radius_m[t] / tp.gear_ratio[t];
                let s = st.motor_rad[t] * k_drum - x_q[t];
                let sd = st.motor_rad_s[t] * k_drum - xd_q[t];
                let snapped = self.faults[f * TENDONS + t] == MotorFault::Snapped;
                st.tension_n[t] = if s > 0.0 && !snapped {
                    (p.tendon_stiffness_n_per_m * s + p.tendon_damping_n_s_per_m * sd).max(0.0)
                } else {
                    0.0
                };
            }
            // Motors.
            for t in 0..TENDONS {
                let m = f * TENDONS + t;
                let k_drum = tp.drum_radius_m[t] / tp.gear_ratio[t];
                let i_a = match self.faults[m] {
                    MotorFault::None | MotorFault::Snapped => self.current_a[m],
                    MotorFault::Free => 0.0,
                    MotorFault::Runaway => p.dac.i_max_a,
                };
                let w = st.motor_rad_s[t];
                let torque = p.torque_constant_nm_per_a * i_a
                    - p.motor_damping_nm_s_per_rad * w
                    - p.motor_friction_nm * smooth_sign(w, 1.0)
                    - k_drum * st.tension_n[t];
                st.motor_rad_s[t] = w + h * torque / p.motor_inertia_kg_m2;
                st.motor_rad[t] += h * st.motor_rad_s[t];
            }
            // Joints.
            for j in 0..JOINTS {
                let qd = st.qd_rad_s[j];
                let q = st.q_rad[j];
                let mut tau: f64 = (0..TENDONS).map(|t| self.a_m[j][t] * st.tension_n[t]).sum();
                tau -= p.joint_damping_nm_s_per_rad[j] * qd;
                tau -= p.joint_friction_nm[j] * smooth_sign(qd, 0.05);
                if q < fp.q_min_rad[j] {
                    tau += p.joint_limit_stiffness_nm_per_rad * (fp.q_min_rad[j] - q)
                        - p.joint_limit_damping_nm_s_per_rad * qd;
                } else if q > fp.q_max_rad[j] {
                    tau += p.joint_limit_stiffness_nm_per_rad * (fp.q_max_rad[j] - q)
                        - p.joint_limit_damping_nm_s_per_rad * qd;
                }
                st.qd_rad_s[j] = qd + h * tau / p.joint_inertia_kg_m2[j];
                st.q_rad[j] = q + h * st.qd_rad_s[j];
            }
            self.fingers[f] = st;
        }
        self.time_s += h;
    }
}

impl AnalogInput for HandPlant {
    fn read_all(&mut self, counts: &mut [u16; ADC_CHANNELS]) {
        for (ch, c) in counts.iter_mut().enumerate() {
            let ideal = if ch < MOTORS {
                self.params.pot.to_counts_f(self.excursion_m(ch))
            } else {
                // Spare inputs: mid scale.
                2048.0
            };
            let noisy = ideal + self.params.pot_noise_counts * self.rng.normal();
            *c = libm::round(noisy).clamp(0.0, COUNTS_MAX as f64) as u16;
        }
    }
}

impl AnalogOutput for HandPlant {
    fn write_all(&mut self, counts: &[u16; DAC_CHANNELS]) {
        let supplied = self.lines.estop_chain_closed.high;
        for (m, c) in counts.iter().enumerate().take(MOTORS) {
            let on = supplied && self.lines.amplifier_enable[m / 4].high;
            self.commanded_a[m] = self.params.dac.to_a(*c);
            self.current_a[m] = if on { self.commanded_a[m] } else { 0.0 };
        }
    }
}

impl SafetyLines for HandPlant {
    fn set_amplifier_enable(&mut self, finger: usize, on: bool) {
        self.lines.set_amplifier_enable(finger, on);
    }
    fn estop_open(&mut self) -> bool {
        self.lines.estop_open()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Q0: [[f64; 3]; 3] = [[0.0, 0.5, 0.6]; 3];

    #[test]
    fn at_rest_without_current_nothing_moves_and_tendons_carry_nothing() {
        let mut p = HandPlant::new(PlantParams::default(), Q0).unwrap();
        p.step(0.2);
        for f in 0..FINGERS {
            assert!(p.tension_n(f).iter().all(|t| *t == 0.0));
            for j in 0..3 {
                assert!((p.q_rad(f)[j] - Q0[f][j]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn slack_tendons_carry_no_tension_and_stretched_ones_follow_k_s() {
        let mut p = HandPlant::new(PlantParams::default(), Q0).unwrap();
        // Pay out tendon 0 of finger 0 (slack) and pull in tendon 2 by 0.1 mm.
        let g = 64.0 / 0.005;
        p.fingers[0].motor_rad[0] -= 1e-3 * g;
        p.fingers[0].motor_rad[2] += 1e-4 * g;
        p.substep(1e-9);
        let t = p.tension_n(0);
        assert_eq!(t[0], 0.0);
        assert!((t[2] - 50_000.0 * 1e-4).abs() < 1e-6, "{t:?}");
    }

    #[test]
    fn pots_are_deterministic_per_seed_and_calibrated() {
        let mut a = HandPlant::new(PlantParams::default(), Q0).unwrap();
        let mut b = HandPlant::new(PlantParams::default(), Q0).unwrap();
        let (mut ca, mut cb) = ([0u16; ADC_CHANNELS], [0u16; ADC_CHANNELS]);
        for _ in 0..10 {
            a.read_all(&mut ca);
            b.read_all(&mut cb);
            assert_eq!(ca, cb);
        }
        let cal = PotCalibration::DEFAULT;
        for m in 0..MOTORS {
            assert!((cal.to_m(ca[m]) - a.excursion_m(m)).abs() < 3.0 * cal.m_per_count());
        }
        let mut c = HandPlant::new(
            PlantParams {
                seed: 2,
                ..PlantParams::default()
            },
            Q0,
        )
        .unwrap();
        let mut cc = [0u16; ADC_CHANNELS];
        c.read_all(&mut cc);
        a.read_all(&mut ca);
        assert_ne!(ca, cc);
    }

    #[test]
    fn dac_scaling_round_trip() {
        let d = DacScaling::DEFAULT;
        assert_eq!(d.to_counts(0.0), crate::hw::DAC_ZERO);
        assert_eq!(d.to_counts(5.0), COUNTS_MAX);
        assert_eq!(d.to_counts(-5.0), 0);
        assert!((d.to_a(d.to_counts(0.7)) - 0.7).abs() < 1e-3);
        assert_eq!(d.to_counts(f64::NAN), crate::hw::DAC_ZERO);
    }
}
