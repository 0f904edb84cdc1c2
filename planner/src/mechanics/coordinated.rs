//! The hand-arm realisation of the paper's section 5: the palm pose (6 DOF, the arm's
//! tool frame) and the three fingers' joints (3 x 3) solved together, so that every
//! rolling or resting fingertip has the pose the contact kinematics ask for (position
//! and orientation, 6 values each) and the sliding fingertip its position (3 values).
//! With one sliding finger that is 6 + 6 + 3 = 15 equations for 15 unknowns.
//!
//! Unknowns `x = (delta, q_0, q_1, q_2)`: `delta` a world-frame twist applied to the
//! palm (`palm = exp(delta) palm_k`), `q_f` the joints of finger `f`. Residual per
//! fingertip: its centre minus the target centre (m), and for a rolling fingertip the
//! rotation error `log(R_target R^T)` (rad) scaled by the fingertip radius, so every
//! row is a length. Damped least squares (Levenberg-Marquardt steps with a
//! forward-difference Jacobian), warm-started from the previous sample.

use nalgebra::{SMatrix, SVector};
use robot_model::hand::FINGERS;

use crate::geometry::{Mat3, Pose, Vec3};
use crate::scene::Scene;

/// Unknowns: palm twist (6) and the fingers' joints (9).
const N: usize = 6 + 3 * FINGERS;
/// Residual rows at most: 6 per fingertip.
const M: usize = 6 * FINGERS;

/// What one fingertip must do at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipTarget {
    /// Fingertip sphere centre, world, m.
    pub centre_world_m: Vec3,
    /// The distal link's orientation in world, for a rolling or resting fingertip;
    /// `None` for the sliding fingertip, whose orientation the contact does not fix.
    pub rot_world: Option<Mat3>,
}

/// Iteration limits and tolerance of the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Iterations at most.
    pub max_iterations: usize,
    /// Converged when every residual row is below this, m.
    pub tolerance_m: f64,
    /// Initial damping (Levenberg-Marquardt lambda, squared units of the rows).
    pub damping: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            max_iterations: 30,
            tolerance_m: 1e-9,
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

/// The hand's kinematics as the solve sees it.
struct Hand<'a> {
    scene: &'a Scene,
    targets: &'a [Option<TipTarget>; FINGERS],
    palm: Pose,
    weight_rot_m: f64,
}

impl Hand<'_> {
    /// The palm after twist `delta` (world frame, about the palm origin).
    fn palm_at(&self, x: &SVector<f64, N>) -> Pose {
        let w = Vec3::new(x[0], x[1], x[2]);
        let v = Vec3::new(x[3], x[4], x[5]);
        Pose {
            rot: exp_rot(&w) * self.palm.rot,
            pos_m: self.palm.pos_m + v,
        }
    }

    /// Centre and distal orientation of finger `f` at `q` with the palm at `palm`.
    fn tip(&self, palm: &Pose, f: usize, q: &[f64; 3]) -> (Vec3, Mat3) {
        let base = palm.compose(
            &self
                .scene
                .hand
                .finger_base_palm(f)
                .unwrap_or(Pose::IDENTITY),
        );
        let finger = self.scene.hand.finger(f).expect("three fingers");
        (
            base.transform_point(&finger.fk(q).tip_m),
            base.rot * finger.distal_rot(q),
        )
    }

    /// The residual rows at `x` (unused rows zero).
    fn residual(&self, x: &SVector<f64, N>) -> SVector<f64, M> {
        let palm = self.palm_at(x);
        let mut r = SVector::<f64, M>::zeros();
        for (f, target) in self.targets.iter().enumerate() {
            let Some(t) = target else { continue };
            let q = [x[6 + 3 * f], x[7 + 3 * f], x[8 + 3 * f]];
            let (c, rot) = self.tip(&palm, f, &q);
            let dp = c - t.centre_world_m;
            r.fixed_rows_mut::<3>(6 * f).copy_from(&dp);
            if let Some(rt) = t.rot_world {
                let dr = log_rot(&(rot * rt.transpose())) * self.weight_rot_m;
                r.fixed_rows_mut::<3>(6 * f + 3).copy_from(&dr);
            }
        }
        r
    }

    /// Forward-difference Jacobian of [`Hand::residual`] at `x`.
    fn jacobian(&self, x: &SVector<f64, N>, r0: &SVector<f64, M>) -> SMatrix<f64, M, N> {
        const H: f64 = 1e-7;
        let mut j = SMatrix::<f64, M, N>::zeros();
        for k in 0..N {
            let mut xk = *x;
            xk[k] += H;
            j.set_column(k, &((self.residual(&xk) - r0) / H));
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
        palm: *palm_world,
        weight_rot_m: scene.tip_radius_m(),
    };
    let mut x = SVector::<f64, N>::zeros();
    for f in 0..FINGERS {
        for j in 0..3 {
            x[6 + 3 * f + j] = q_rad[f][j];
        }
    }
    let worst = |r: &SVector<f64, M>| r.amax();
    let mut r = hand.residual(&x);
    let mut lambda = opts.damping;
    let mut iterations = 0;
    while iterations < opts.max_iterations && worst(&r) > opts.tolerance_m {
        iterations += 1;
        let j = hand.jacobian(&x, &r);
        let jt = j.transpose();
        let a = jt * j + SMatrix::<f64, N, N>::identity() * lambda;
        let Some(step) = a.cholesky().map(|c| c.solve(&(-(jt * r)))) else {
            break;
        };
        let x_new = x + step;
        let r_new = hand.residual(&x_new);
        if r_new.norm() < r.norm() {
            x = x_new;
            r = r_new;
            lambda = (lambda * 0.3).max(1e-12);
        } else {
            lambda *= 10.0;
        }
    }
    Realised {
        palm_world: hand.palm_at(&x),
        finger_q_rad: core::array::from_fn(|f| [x[6 + 3 * f], x[7 + 3 * f], x[8 + 3 * f]]),
        residual_m: worst(&r),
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
    let base = palm_world.compose(&scene.hand.finger_base_palm(f).unwrap_or(Pose::IDENTITY));
    let finger = scene.hand.finger(f).expect("three fingers");
    let distal = base.rot * finger.distal_rot(q_rad);
    distal.transpose() * tip_rot_world
}
