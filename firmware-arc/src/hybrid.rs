//! Hybrid position/force control (Raibert-Craig) of the PUMA 560 in the base frame.
//!
//! A diagonal selection matrix `S` (per translational base axis x, y, z: 1 = force
//! controlled) splits the task; orientation is always position controlled. With the
//! tool pose `(p, R)` from forward kinematics, `[v; w] = J(q) qd` (robot-model's
//! geometric Jacobian, rows linear over angular) and the measured contact force
//! `F_c` on the tool (the robot applies `F_a = -F_c` to the environment):
//!
//! ```text
//! F_pos = Kp (p_d - p) + Ki int(p_d - p) + Kd (v_d - v)  position part, N
//! F_frc = F_d + Kfp (F_d - F_a) + I - Kdf v            force part, N
//! I    += Kfi (F_d - F_a) dt                           force integrator, N
//! M     = Kr e_R + Krd (w_d - w),  e_R = 1/2 sum_i r_i x r_d,i  orientation part, N m
//! tau   = J^T [ S F_frc + (I - S) F_pos ; M ] + RNE(q, qd_d, qdd_d) + F(qd_d) - Kq qd
//! ```
//!
//! with the model feed-forward at the desired joint motion of the position
//! directions and the orientation, `qd_d = J^-1 [(I - S) v_d; w_d]`,
//! `qdd_d = J^-1 [(I - S) a_d; dw_d]`
//! (`J' qd` neglected): one Newton-Euler pass gives `M qdd_d + C qd_d + g` with the
//! rotor inertia, `F` is the friction model (the joints' Coulomb friction referred to
//! the tool is tens of newtons, as large as the contact forces).
//!
//! **Bumpless switching**: when a direction changes from position to force control
//! its force integrator is set so that `F_frc` equals the `F_pos` it replaces at that
//! instant; when it changes back, the position reference of that direction starts at
//! the current position and its position integrator is set so that `F_pos` equals
//! the `F_frc` it replaces. The commanded wrench, and so the joint torque, is
//! continuous across the switch both ways. Back in position control, the reference
//! of that direction then moves to the target at most
//! [`HybridGains::return_speed_m_s`] (the tool leaves a surface it pressed on at a
//! walking pace, not with the step between where the surface stopped it and where
//! the target is), and the direction follows the target again once it is there
//! ([`HybridController::returning`]).
//!
//! **Approach**: in a force-controlled direction without contact (the sensed force
//! below [`HybridGains::contact_threshold_n`]) the force integrator stops growing
//! once the tool moves towards the surface at [`HybridGains::approach_speed_m_s`]:
//! the tool meets the surface at about that speed, not with what the integrator
//! gathered on the way. The integrator is also bounded by
//! [`HybridGains::force_integral_max_n`].
//!
//! The law needs the whole arm's state; the board application
//! ([`crate::app`]) runs it on the board with the first three joints, with the
//! measured state of its own joints and the reference of the others (held by their
//! board in position control), and applies the torques of its own joints.

use nalgebra::{Matrix3, SVector, Vector3};
use robot_model::Puma560;

/// Gains of the hybrid controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridGains {
    /// Position stiffness, N/m.
    pub kp_n_per_m: f64,
    /// Position damping, N s/m.
    pub kd_ns_per_m: f64,
    /// Position integral gain, N/(m s).
    pub ki_n_per_m_s: f64,
    /// Orientation stiffness, N m/rad.
    pub kr_nm_per_rad: f64,
    /// Orientation damping, N m s/rad.
    pub krd_nms_per_rad: f64,
    /// Force proportional gain (dimensionless).
    pub kfp: f64,
    /// Force integral gain, 1/s.
    pub kfi_1_s: f64,
    /// Damping in force-controlled directions, N s/m.
    pub kdf_ns_per_m: f64,
    /// Joint damping, N m s/rad.
    pub kq_nms_per_rad: f64,
    /// Bound of the force integrator, N (above what the joints' friction referred to
    /// the tool needs while sliding: the slide test needs 100 to 200 N).
    pub force_integral_max_n: f64,
    /// Fastest motion of a position reference returning to its target after a
    /// switch back from force control, m/s.
    pub return_speed_m_s: f64,
    /// Sensed force below which a force-controlled direction has no contact, N.
    pub contact_threshold_n: f64,
    /// Speed towards the surface beyond which the force integrator does not grow
    /// without contact, m/s.
    pub approach_speed_m_s: f64,
}

impl Default for HybridGains {
    fn default() -> Self {
        HybridGains {
            kp_n_per_m: 30_000.0,
            kd_ns_per_m: 1_200.0,
            ki_n_per_m_s: 300_000.0,
            kr_nm_per_rad: 150.0,
            krd_nms_per_rad: 10.0,
            kfp: 1.0,
            kfi_1_s: 100.0,
            kdf_ns_per_m: 1_500.0,
            kq_nms_per_rad: 2.0,
            force_integral_max_n: 200.0,
            return_speed_m_s: 0.01,
            contact_threshold_n: 1.0,
            approach_speed_m_s: 0.01,
        }
    }
}

/// What the hybrid controller tracks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridTarget {
    /// Tool position reference, base frame, m (used in position directions).
    pub pos_base_m: [f64; 3],
    /// Tool velocity reference, base frame, m/s (feed-forward, position directions).
    pub vel_base_m_s: [f64; 3],
    /// Tool acceleration reference, base frame, m/s^2 (feed-forward).
    pub acc_base_m_s2: [f64; 3],
    /// Tool orientation reference (rotation of the tool frame in the base frame).
    pub rot_base: Matrix3<f64>,
    /// Tool angular velocity reference, base frame, rad/s.
    pub ang_vel_base_rad_s: [f64; 3],
    /// Tool angular acceleration reference, base frame, rad/s^2 (feed-forward).
    pub ang_acc_base_rad_s2: [f64; 3],
    /// Force the tool applies to the environment, base frame, N (force directions).
    pub force_base_n: [f64; 3],
    /// Force-controlled directions (x, y, z of the base frame).
    pub force_axes: [bool; 3],
}

/// Hybrid position/force controller with its integrators.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridController {
    /// Model (kinematics, gravity).
    pub arm: Puma560,
    /// Gains.
    pub gains: HybridGains,
    force_integral_n: [f64; 3],
    pos_integral_n: [f64; 3],
    force_axes: [bool; 3],
    pos_hold_m: [Option<f64>; 3],
    last_f_frc_n: [f64; 3],
}

impl HybridController {
    /// All directions position controlled.
    pub fn new(gains: HybridGains) -> Self {
        HybridController {
            arm: Puma560::standard(),
            gains,
            force_integral_n: [0.0; 3],
            pos_integral_n: [0.0; 3],
            force_axes: [false; 3],
            pos_hold_m: [None; 3],
            last_f_frc_n: [0.0; 3],
        }
    }

    /// Whether a direction switched back to position control is still on its way
    /// to the target (its reference moving at [`HybridGains::return_speed_m_s`]).
    pub fn returning(&self) -> bool {
        self.pos_hold_m.iter().any(Option::is_some)
    }

    /// Whether any direction is force controlled or returning from it: the law
    /// still decides the torques.
    pub fn engaged(&self) -> bool {
        self.force_axes.iter().any(|&f| f) || self.returning()
    }

    /// Force integrator state, N.
    pub fn force_integral_n(&self) -> [f64; 3] {
        self.force_integral_n
    }

    /// Joint torques, N m, for the measured state, target, and the measured contact
    /// force on the tool `contact_force_base_n` (base frame, N), one sample of `dt_s`.
    /// `bumpless = false` switches without initialising (for comparison).
    pub fn torque_nm(
        &mut self,
        q_rad: &[f64; 6],
        qd_rad_s: &[f64; 6],
        target: &HybridTarget,
        contact_force_base_n: &[f64; 3],
        dt_s: f64,
        bumpless: bool,
    ) -> [f64; 6] {
        let g = self.gains;
        let pose = self.arm.fk(q_rad);
        let j = self.arm.jacobian(q_rad);
        let qd = SVector::<f64, 6>::from_column_slice(qd_rad_s);
        let twist = j * qd;
        let v = Vector3::new(twist[0], twist[1], twist[2]);
        let w = Vector3::new(twist[3], twist[4], twist[5]);
        let mut f = Vector3::zeros();
        for i in 0..3 {
            let to_force = target.force_axes[i] && !self.force_axes[i];
            let to_position = !target.force_axes[i] && self.force_axes[i];
            if to_position && bumpless {
                // The reference starts here and the integrator carries the force
                // the force loop applied: F_pos(now) = F_frc(before).
                self.pos_hold_m[i] = Some(pose.pos_m[i]);
                self.pos_integral_n[i] =
                    self.last_f_frc_n[i] - g.kd_ns_per_m * (target.vel_base_m_s[i] - v[i]);
            }
            if target.force_axes[i] {
                self.pos_hold_m[i] = None;
            }
            if let Some(hold) = self.pos_hold_m[i].as_mut() {
                // Towards the target at the return speed; there, follow it again.
                let step = g.return_speed_m_s * dt_s;
                let gap = target.pos_base_m[i] - *hold;
                if gap.abs() <= step {
                    self.pos_hold_m[i] = None;
                } else {
                    *hold += step.copysign(gap);
                }
            }
            let p_ref = self.pos_hold_m[i].unwrap_or(target.pos_base_m[i]);
            let e = p_ref - pose.pos_m[i];
            let vel_ref = if self.pos_hold_m[i].is_some() {
                0.0
            } else {
                target.vel_base_m_s[i]
            };
            let f_pos =
                g.kp_n_per_m * e + self.pos_integral_n[i] + g.kd_ns_per_m * (vel_ref - v[i]);
            let applied = -contact_force_base_n[i];
            let fd = target.force_base_n[i];
            let err = fd - applied;
            let i_max = g.force_integral_max_n;
            if to_force {
                // F_frc(now) = F_pos(now): I = F_pos - F_d - Kfp err + Kdf v.
                self.force_integral_n[i] = if bumpless {
                    (f_pos - fd - g.kfp * err + g.kdf_ns_per_m * v[i]).clamp(-i_max, i_max)
                } else {
                    0.0
                };
            }
            if target.force_axes[i] {
                self.pos_integral_n[i] = 0.0;
            } else {
                self.pos_integral_n[i] += g.ki_n_per_m_s * e * dt_s;
            }
            f[i] = if target.force_axes[i] {
                // Moving towards the surface (along the force the tool is to apply)
                // fast enough without touching it: the integrator waits.
                let free = applied.abs() < g.contact_threshold_n;
                let approaching = v[i] * fd.signum() >= g.approach_speed_m_s;
                let waiting = free && approaching && err * fd > 0.0;
                if !(to_force || waiting) {
                    self.force_integral_n[i] =
                        (self.force_integral_n[i] + g.kfi_1_s * err * dt_s).clamp(-i_max, i_max);
                }
                fd + g.kfp * err + self.force_integral_n[i] - g.kdf_ns_per_m * v[i]
            } else {
                f_pos
            };
            self.last_f_frc_n[i] = f[i];
        }
        self.force_axes = target.force_axes;
        let r = &pose.rot;
        let rd = &target.rot_base;
        let mut e_r = Vector3::zeros();
        for c in 0..3 {
            e_r += r.column(c).cross(&rd.column(c));
        }
        e_r *= 0.5;
        let w_d = Vector3::from(target.ang_vel_base_rad_s);
        let m = e_r * g.kr_nm_per_rad + (w_d - w) * g.krd_nms_per_rad;
        let wrench = SVector::<f64, 6>::new(f[0], f[1], f[2], m[0], m[1], m[2]);
        let tau_task = j.transpose() * wrench;
        let mut twist_d = SVector::<f64, 6>::zeros();
        let mut acc_d = SVector::<f64, 6>::zeros();
        for i in 0..3 {
            if !target.force_axes[i] {
                twist_d[i] = target.vel_base_m_s[i];
                acc_d[i] = target.acc_base_m_s2[i];
            }
            twist_d[3 + i] = target.ang_vel_base_rad_s[i];
            acc_d[3 + i] = target.ang_acc_base_rad_s2[i];
        }
        let lu = j.lu();
        let (qd_d, qdd_d): ([f64; 6], [f64; 6]) = match (lu.solve(&twist_d), lu.solve(&acc_d)) {
            (Some(a), Some(b)) => (
                core::array::from_fn(|i| a[i]),
                core::array::from_fn(|i| b[i]),
            ),
            _ => ([0.0; 6], [0.0; 6]),
        };
        let model = self.arm.inverse_dynamics(
            q_rad,
            &qd_d,
            &qdd_d,
            robot_model::DriveTerms {
                motor_inertia: true,
                friction: false,
            },
        );
        let fric = self.arm.friction_torque(&qd_d);
        core::array::from_fn(|i| tau_task[i] + model[i] + fric[i] - g.kq_nms_per_rad * qd_rad_s[i])
    }
}
