//! The hand-arm realisation of the paper's section 5: the palm pose (6 DOF, the arm's
//! tool frame) and the three fingers' joints (3 x 3) solved together, so that every
//! rolling or resting fingertip has the pose the contact kinematics ask for (position
//! and orientation, 6 values each) and the sliding fingertip its position (3 values).
//! With one sliding finger that is 6 + 6 + 3 = 15 equations for 15 unknowns.
//!
//! Unknowns `x = (w, v, q_0, q_1, q_2)`: a world-frame twist of the palm about its
//! origin (`palm = (exp(w) R, p + v)`), `q_f` the joints of finger `f`. Residual per
//! fingertip: its centre minus the target centre (m), and for a rolling fingertip the
//! rotation error `phi = log(R R_target^T)` (rad) scaled by the fingertip radius, so
//! every row is a length. Damped least squares (Levenberg-Marquardt) with the analytic
//! Jacobian, re-linearised at the current palm after every accepted step (so the twist
//! is always taken at zero), warm-started from the previous sample:
//!
//! ```text
//! d c_f / d w   = -[c_f - p]x          d c_f / d v = I     d c_f / d q_f = R_b J_f(q_f)
//! d phi / d w   = J_l^-1(phi)           d phi / d q_f = J_l^-1(phi) R_b [e_x, a, a]
//! ```
//!
//! with `R_b` the finger base in world, `J_f` the finger's positional Jacobian
//! ([`robot_model::hand::Finger::jacobian`]), `e_x` the abduction axis and `a` the
//! flexion axis of the finger (both in its base frame) and `J_l^-1` the inverse left
//! Jacobian of SO(3).

use nalgebra::{SMatrix, SVector};
use robot_model::hand::FINGERS;

use crate::geometry::{Mat3, Pose, Vec3};
use crate::scene::Scene;

/// Unknowns: palm twist (6) and the fingers' joints (9).
const N: usize = 6 + 3 * FINGERS;
/// Residual rows at most: 6 per fingertip.
const M: usize = 6 * FINGERS;

/// A realisation whose fingertips are off by more than this (position, or orientation
/// times the fingertip radius) is not accepted, m: 5 um, a fiftieth of what the boards
/// track (tenths of a millimetre), so an accepted solve is exact for the plan. Also the
/// default [`SolveOptions::stall_below_m`].
pub const ACCEPT_M: f64 = 5e-6;

/// What one fingertip must do at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipTarget {
    /// Fingertip sphere centre, world, m.
    pub centre_world_m: Vec3,
    /// The distal link's orientation in world, for a rolling or resting fingertip;
    /// `None` for the sliding fingertip, whose orientation the contact does not fix.
    pub rot_world: Option<Mat3>,
}

/// Iteration limits and tolerances of the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Iterations at most.
    pub max_iterations: usize,
    /// Converged when every residual row is below this, m.
    pub tolerance_m: f64,
    /// Also stop once an accepted step no longer halves the largest row, if that row is
    /// below this (good enough, m) or the rate cannot bring it below [`ACCEPT_M`] within
    /// the iterations left (hopeless). Near a singular configuration of the hand (at the
    /// demo's grasp the smallest singular value of the Jacobian is 1e-3 of the next) the
    /// last micrometres take tens of iterations, and a target off the
    /// reachable set is approached ever more slowly.
    pub stall_below_m: f64,
    /// Initial damping (Levenberg-Marquardt lambda, squared units of the rows).
    pub damping: f64,
}

impl Default for SolveOptions {
    /// 30 iterations, 1e-9 m, stalled below [`ACCEPT_M`], damping 1e-6.
    fn default() -> Self {
        SolveOptions {
            max_iterations: 30,
            tolerance_m: 1e-9,
            stall_below_m: ACCEPT_M,
            damping: 1e-6,
        }
    }
}

/// A solved sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realised {
    /// Palm (tool) frame in world.
    pub palm_world: Pose,
    /// Joint angles of the three fingers, rad.
    pub finger_q_rad: [[f64; 3]; FINGERS],
    /// Largest residual row at the end, m.
    pub residual_m: f64,
    /// Iterations taken.
    pub iterations: usize,
}

impl Realised {
    /// Whether the residual is within `tolerance_m`.
    pub fn converged(&self, tolerance_m: f64) -> bool {
        self.residual_m <= tolerance_m
    }
}

/// Rotation vector of `r` (axis times angle), for rotations below a half turn.
fn log_rot(r: &Mat3) -> Vec3 {
    let cos = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let v = Vec3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    if angle < 1e-9 {
        return v / 2.0;
    }
    v * (angle / (2.0 * angle.sin()))
}

/// The rotation of rotation vector `w` (Rodrigues).
fn exp_rot(w: &Vec3) -> Mat3 {
    nalgebra::Rotation3::new(*w).into_inner()
}

/// The inverse left Jacobian of SO(3) at rotation vector `phi`: `d log(exp(d) E) / d d`
/// at `d = 0` for `E = exp(phi)`.
fn inv_left_jacobian(phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let k = phi.cross_matrix();
    if theta < 1e-6 {
        return Mat3::identity() - k * 0.5 + k * k / 12.0;
    }
    let (s, c) = theta.sin_cos();
    let b = 1.0 / (theta * theta) - (1.0 + c) / (2.0 * theta * s);
    Mat3::identity() - k * 0.5 + k * k * b
}

/// The unknowns other than the palm twist: the palm itself (the linearisation point)
/// and the fingers' joints.
#[derive(Debug, Clone, Copy)]
struct Point {
    palm: Pose,
    q: [[f64; 3]; FINGERS],
}

impl Point {
    /// This point after step `dx` (twist of the palm about its origin in world, then
    /// the joints).
    fn stepped(&self, dx: &SVector<f64, N>) -> Point {
        let w = Vec3::new(dx[0], dx[1], dx[2]);
        let v = Vec3::new(dx[3], dx[4], dx[5]);
        Point {
            palm: Pose {
                rot: exp_rot(&w) * self.palm.rot,
                pos_m: self.palm.pos_m + v,
            },
            q: core::array::from_fn(|f| core::array::from_fn(|j| self.q[f][j] + dx[6 + 3 * f + j])),
        }
    }
}

/// The hand's kinematics as the solve sees it.
struct Hand<'a> {
    scene: &'a Scene,
    targets: &'a [Option<TipTarget>; FINGERS],
    weight_rot_m: f64,
}

impl Hand<'_> {
    /// Finger `f`'s base frame in world with the palm at `palm`.
    fn base(&self, palm: &Pose, f: usize) -> Pose {
        palm.compose(
            &self
                .scene
                .hand
                .finger_base_palm(f)
                .unwrap_or(Pose::IDENTITY),
        )
    }

    /// The residual rows at `x` (unused rows zero) and, with `jacobian`, their
    /// derivatives by the step of [`Point::stepped`].
    fn linearise(&self, x: &Point, mut jacobian: Option<&mut Jacobian>) -> SVector<f64, M> {
        let mut r = SVector::<f64, M>::zeros();
        if let Some(j) = jacobian.as_deref_mut() {
            *j = Jacobian::default();
        }
        for (f, target) in self.targets.iter().enumerate() {
            let Some(t) = target else { continue };
            let finger = self.scene.hand.finger(f).expect("three fingers");
            let base = self.base(&x.palm, f);
            let q = &x.q[f];
            let kin = finger.tip_kinematics(q);
            let c = base.transform_point(&kin.tip_m);
            r.fixed_rows_mut::<3>(6 * f)
                .copy_from(&(c - t.centre_world_m));
            let phi = t.rot_world.map(|rt| {
                let phi = log_rot(&(base.rot * kin.distal_rot * rt.transpose()));
                r.fixed_rows_mut::<3>(6 * f + 3)
                    .copy_from(&(phi * self.weight_rot_m));
                phi
            });
            let Some(j) = jacobian.as_deref_mut() else {
                continue;
            };
            let (palm, joints) = (&mut j.palm[f], &mut j.joints[f]);
            palm.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&-(c - x.palm.pos_m).cross_matrix());
            palm.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Mat3::identity());
            joints
                .fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(base.rot * kin.jacobian));
            if let Some(phi) = phi {
                let jl = inv_left_jacobian(&phi) * self.weight_rot_m;
                let flexion = base.rot * kin.flexion_axis;
                let axes = Mat3::from_columns(&[base.rot * Vec3::x(), flexion, flexion]);
                palm.fixed_view_mut::<3, 3>(3, 0).copy_from(&jl);
                joints.fixed_view_mut::<3, 3>(3, 0).copy_from(&(jl * axes));
            }
        }
        r
    }
}

/// The Jacobian by blocks: finger `f`'s six rows depend on the palm twist (`palm[f]`)
/// and on its own joints (`joints[f]`) only, so the normal equations are assembled
/// finger by finger ([`Jacobian::normal_equations`]) at a fraction of the dense cost.
#[derive(Debug, Clone, Copy, Default)]
struct Jacobian {
    palm: [SMatrix<f64, 6, 6>; FINGERS],
    joints: [SMatrix<f64, 6, 3>; FINGERS],
}

impl Jacobian {
    /// `(J^T J, J^T r)`.
    fn normal_equations(&self, r: &SVector<f64, M>) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let mut a = SMatrix::<f64, N, N>::zeros();
        let mut g = SVector::<f64, N>::zeros();
        for f in 0..FINGERS {
            let (p, q) = (&self.palm[f], &self.joints[f]);
            let rf = r.fixed_rows::<6>(6 * f);
            let col = 6 + 3 * f;
            let pq = p.transpose() * q;
            let mut pp = a.fixed_view_mut::<6, 6>(0, 0);
            pp += p.transpose() * p;
            a.fixed_view_mut::<6, 3>(0, col).copy_from(&pq);
            a.fixed_view_mut::<3, 6>(col, 0).copy_from(&pq.transpose());
            a.fixed_view_mut::<3, 3>(col, col)
                .copy_from(&(q.transpose() * q));
            let mut top = g.fixed_rows_mut::<6>(0);
            top += p.transpose() * rf;
            g.fixed_rows_mut::<3>(col).copy_from(&(q.transpose() * rf));
        }
        (a, g)
    }

    /// The dense Jacobian (rows: 6 per finger; columns: palm twist, then the joints).
    #[cfg(test)]
    fn dense(&self) -> SMatrix<f64, M, N> {
        let mut j = SMatrix::<f64, M, N>::zeros();
        for f in 0..FINGERS {
            j.fixed_view_mut::<6, 6>(6 * f, 0).copy_from(&self.palm[f]);
            j.fixed_view_mut::<6, 3>(6 * f, 6 + 3 * f)
                .copy_from(&self.joints[f]);
        }
        j
    }
}

/// Solve the palm and the finger joints for `targets` (one per finger; `None` for a
/// finger without a contact, whose joints stay), from the palm `palm_world` and joints
/// `q_rad` (the previous sample's). Returns the best point found; check
/// [`Realised::converged`].
pub fn solve(
    scene: &Scene,
    targets: &[Option<TipTarget>; FINGERS],
    palm_world: &Pose,
    q_rad: &[[f64; 3]; FINGERS],
    opts: &SolveOptions,
) -> Realised {
    let hand = Hand {
        scene,
        targets,
        weight_rot_m: scene.tip_radius_m(),
    };
    let mut x = Point {
        palm: *palm_world,
        q: *q_rad,
    };
    let mut j = Jacobian::default();
    let mut r = hand.linearise(&x, Some(&mut j));
    let mut normal = j.normal_equations(&r);
    let mut lambda = opts.damping;
    let mut iterations = 0;
    while iterations < opts.max_iterations && r.amax() > opts.tolerance_m {
        iterations += 1;
        let (jtj, jtr) = &normal;
        let a = jtj + SMatrix::<f64, N, N>::identity() * lambda;
        let Some(step) = a.cholesky().map(|c| c.solve(&-jtr)) else {
            break;
        };
        let x_new = x.stepped(&step);
        // Linearised at once: most steps are taken.
        let r_new = hand.linearise(&x_new, Some(&mut j));
        if r_new.norm() < r.norm() {
            // Slower than halving: good enough below `stall_below_m`, hopeless if the
            // rate cannot get below `ACCEPT_M` within the iterations left.
            let rate = r_new.amax() / r.amax();
            let left = (opts.max_iterations - iterations) as i32;
            let stalled = rate > 0.5
                && (r_new.amax() < opts.stall_below_m || r_new.amax() * rate.powi(left) > ACCEPT_M);
            x = x_new;
            r = r_new;
            normal = j.normal_equations(&r);
            lambda = (lambda * 0.3).max(1e-12);
            if stalled {
                break;
            }
        } else {
            lambda *= 10.0;
        }
    }
    Realised {
        palm_world: x.palm,
        finger_q_rad: x.q,
        residual_m: r.amax(),
        iterations,
    }
}

/// The fixed orientation of the contact kinematics' fingertip frame in the distal link
/// of finger `f` (the fingertip sphere is rigid on the link): `M = R_distal^T R_tip`
/// at a configuration where both are known.
pub fn mounting(
    scene: &Scene,
    palm_world: &Pose,
    f: usize,
    q_rad: &[f64; 3],
    tip_rot_world: &Mat3,
) -> Mat3 {
    let distal = scene
        .hand
        .distal_pose(f, palm_world, q_rad)
        .expect("three fingers");
    distal.rot.transpose() * tip_rot_world
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic Jacobian against central differences of the residual, at
    /// configurations away from the solution (large rotation errors included).
    #[test]
    fn the_jacobian_is_the_derivative_of_the_residual() {
        let scene = Scene::demo();
        let finger = |f: usize| scene.hand.finger(f).unwrap();
        let q_ref = [[0.1, 0.5, 0.6], [-0.05, 0.4, 0.8], [0.08, 0.6, 0.5]];
        let targets: [Option<TipTarget>; FINGERS] = core::array::from_fn(|f| {
            let base = scene
                .palm_world
                .compose(&scene.hand.finger_base_palm(f).unwrap());
            Some(TipTarget {
                centre_world_m: base.transform_point(&finger(f).fk(&q_ref[f]).tip_m),
                rot_world: (f != 1).then(|| base.rot * finger(f).distal_rot(&q_ref[f])),
            })
        });
        let hand = Hand {
            scene: &scene,
            targets: &targets,
            weight_rot_m: scene.tip_radius_m(),
        };
        for (k, off) in [0.0, 0.3, 1.2].into_iter().enumerate() {
            let x = Point {
                palm: Pose {
                    rot: exp_rot(&Vec3::new(0.2 * off, -0.3 * off, 0.1)) * scene.palm_world.rot,
                    pos_m: scene.palm_world.pos_m + Vec3::new(0.01, -0.02, 0.005) * off,
                },
                q: q_ref.map(|q| q.map(|v| v + 0.1 * off - 0.02 * k as f64)),
            };
            let mut blocks = Jacobian::default();
            let r = hand.linearise(&x, Some(&mut blocks));
            let j = blocks.dense();
            let (jtj, jtr) = blocks.normal_equations(&r);
            assert!((jtj - j.transpose() * j).amax() < 1e-12);
            assert!((jtr - j.transpose() * r).amax() < 1e-12);
            const H: f64 = 1e-6;
            for c in 0..N {
                let mut d = SVector::<f64, N>::zeros();
                d[c] = H;
                let plus = hand.linearise(&x.stepped(&d), None);
                let minus = hand.linearise(&x.stepped(&-d), None);
                let numeric = (plus - minus) / (2.0 * H);
                let err = (numeric - j.column(c)).amax();
                assert!(err < 1e-7, "offset {off}, column {c}: {err:e}");
            }
        }
    }

    /// `J_l^-1` inverts the left Jacobian `J_l(phi) = sum (phi^)^k / (k + 1)!`.
    #[test]
    fn the_inverse_left_jacobian_inverts_the_series() {
        for phi in [
            Vec3::new(1e-8, 0.0, 0.0),
            Vec3::new(0.3, -0.2, 0.1),
            Vec3::new(1.5, 1.0, -0.7),
        ] {
            let k = phi.cross_matrix();
            let mut jl = Mat3::zeros();
            let mut term = Mat3::identity();
            let mut fact = 1.0;
            for n in 0..40 {
                fact *= (n + 1) as f64;
                jl += term / fact;
                term *= k;
            }
            let err = (inv_left_jacobian(&phi) * jl - Mat3::identity()).amax();
            assert!(err < 1e-12, "{phi:?}: {err:e}");
        }
    }
}
