//! Computed-torque control of the whole arm with robot-model's PUMA 560 dynamics, the
//! decentralized PD it is compared with, and the two-board state sharing.
//!
//! Control law (joint space, link-side torques, N m):
//!
//! ```text
//! a   = qdd_d + Kp (q_d - q) + Kd (qd_d - qd)
//! tau = M(q) a + C(q, qd) qd + g(q) + Jm G^2 a + F(qd_d)
//! ```
//!
//! evaluated with **one** recursive Newton-Euler pass
//! (`inverse_dynamics(q, qd, a, motor inertia)`), which is exactly
//! `M(q) a + C(q, qd) qd + g(q)` including the reflected rotor inertia, plus the
//! friction model `F` at the *desired* rate (the measured rate is noisy around zero
//! and would toggle the Coulomb term). With `Kp = w^2`, `Kd = 2 zeta w` the error
//! dynamics are `e'' + 2 zeta w e' + w^2 e = 0` for a perfect model.
//!
//! ## Two boards
//! Board 1 owns joints 0..4, board 2 joints 4..6, but the model needs all six. Each
//! board is uploaded only its own joints' trajectory ([`protocol::trajectory`]), so it
//! evaluates the full model with its **own measured** `q, qd` and, for the other
//! board's joints, the application's `ArcConfig::foreign_q_rad` at rest (zero rate
//! and acceleration; [`mix_state`]). The error this makes is the coupling torque of
//! the foreign joints' motion, `dtau ~ dg/dq dq_f + M_of qdd_f + C(q, qd_f)`, which the
//! feedback absorbs: in `tests/two_boards.rs` (all six joints moving 0.15 to 0.4 rad
//! in 0.6 s) the worst joint's largest error is 1.0e-4 rad, against 1.3e-4 rad when
//! both boards read the other board's desired joints from a shared whole plan
//! (joints 4-6 grew from 2-3e-5 to 5-9e-5 rad).

use robot_model::{DriveTerms, Puma560};
use topology::ArmJoints;

/// Computed-torque gains per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CtcGains {
    /// Position gain `w^2`, 1/s^2.
    pub kp_1_s2: [f64; 6],
    /// Rate gain `2 zeta w`, 1/s.
    pub kd_1_s: [f64; 6],
}

impl CtcGains {
    /// Same bandwidth `omega_rad_s` and damping `zeta` on every joint.
    pub fn bandwidth(omega_rad_s: f64, zeta: f64) -> Self {
        CtcGains {
            kp_1_s2: [omega_rad_s * omega_rad_s; 6],
            kd_1_s: [2.0 * zeta * omega_rad_s; 6],
        }
    }
}

/// Desired joint trajectory sample.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct JointReference {
    /// Desired angles, rad.
    pub q_rad: [f64; 6],
    /// Desired rates, rad/s.
    pub qd_rad_s: [f64; 6],
    /// Desired accelerations, rad/s^2.
    pub qdd_rad_s2: [f64; 6],
}

/// The computed-torque controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComputedTorque {
    /// Model used for the control law.
    pub arm: Puma560,
    /// Gains.
    pub gains: CtcGains,
    /// Whether to add the friction model at the desired rate.
    pub friction_feedforward: bool,
}

impl ComputedTorque {
    /// Standard PUMA model with these gains, friction feed-forward on.
    pub fn new(gains: CtcGains) -> Self {
        ComputedTorque {
            arm: Puma560::standard(),
            gains,
            friction_feedforward: true,
        }
    }

    /// Joint torques, N m, for the measured state `q_rad`, `qd_rad_s` and the
    /// reference.
    pub fn torque_nm(
        &self,
        q_rad: &[f64; 6],
        qd_rad_s: &[f64; 6],
        reference: &JointReference,
    ) -> [f64; 6] {
        let g = &self.gains;
        let a: [f64; 6] = core::array::from_fn(|i| {
            reference.qdd_rad_s2[i]
                + g.kp_1_s2[i] * (reference.q_rad[i] - q_rad[i])
                + g.kd_1_s[i] * (reference.qd_rad_s[i] - qd_rad_s[i])
        });
        let mut tau = self.arm.inverse_dynamics(
            q_rad,
            qd_rad_s,
            &a,
            DriveTerms {
                motor_inertia: true,
                friction: false,
            },
        );
        if self.friction_feedforward {
            let f = self.arm.friction_torque(&reference.qd_rad_s);
            for i in 0..6 {
                tau[i] += f[i];
            }
        }
        tau
    }
}

/// Full-arm state for a board: its own joints measured, the others from the plan.
/// `own_q_rad`/`own_qd_rad_s` are indexed by board channel.
pub fn mix_state(
    joints: ArmJoints,
    own_q_rad: &[f64],
    own_qd_rad_s: &[f64],
    reference: &JointReference,
) -> ([f64; 6], [f64; 6]) {
    let mut q = reference.q_rad;
    let mut qd = reference.qd_rad_s;
    for c in 0..joints.axes().min(own_q_rad.len()).min(own_qd_rad_s.len()) {
        let j = joints.first_joint() + c;
        q[j] = own_q_rad[c];
        qd[j] = own_qd_rad_s[c];
    }
    (q, qd)
}

/// Decentralized PD per joint (no model), for comparison: `tau = Kp e + Kd e'`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecentralizedPd {
    /// Position gains, N m / rad.
    pub kp_nm_per_rad: [f64; 6],
    /// Rate gains, N m s / rad.
    pub kd_nms_per_rad: [f64; 6],
}

impl DecentralizedPd {
    /// Tuned to bandwidth `omega_rad_s`, damping `zeta`, on the nominal inertias
    /// `inertia_kgm2` (diagonal of M incl. rotor): `Kp = J w^2`, `Kd = 2 zeta w J`.
    pub fn bandwidth(inertia_kgm2: &[f64; 6], omega_rad_s: f64, zeta: f64) -> Self {
        DecentralizedPd {
            kp_nm_per_rad: core::array::from_fn(|i| inertia_kgm2[i] * omega_rad_s * omega_rad_s),
            kd_nms_per_rad: core::array::from_fn(|i| 2.0 * zeta * omega_rad_s * inertia_kgm2[i]),
        }
    }

    /// Joint torques, N m.
    pub fn torque_nm(
        &self,
        q_rad: &[f64; 6],
        qd_rad_s: &[f64; 6],
        reference: &JointReference,
    ) -> [f64; 6] {
        core::array::from_fn(|i| {
            self.kp_nm_per_rad[i] * (reference.q_rad[i] - q_rad[i])
                + self.kd_nms_per_rad[i] * (reference.qd_rad_s[i] - qd_rad_s[i])
        })
    }
}
