//! PUMA 560: kinematics and dynamics against independent truth.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use nalgebra::SMatrix;
use proptest::prelude::*;
use robot_model::pose::{Mat3, Pose, Vec3};
use robot_model::puma560::{DriveTerms, IkError, Joints, N, Puma560};

fn arm() -> Puma560 {
    Puma560::standard()
}

/// Sanity value from puma560.md.
#[test]
fn fk_at_zero_matches_reference() {
    let t = arm().fk(&[0.0; 6]);
    let expect = Vec3::new(0.4521, -0.15005, 1.1036);
    assert!((t.pos_m - expect).amax() < 1e-4, "{:?}", t.pos_m);
    // Exact value from the DH table: d1 + d4 = 1.10363.
    assert!((t.pos_m.z - (0.67183 + 0.4318)).abs() < 1e-12);
    assert!((t.rot - Mat3::identity()).amax() < 1e-12);
}

#[test]
fn base_and_tool_transforms_are_applied() {
    let mut a = arm();
    let q = [0.3, 0.2, -0.5, 0.4, 0.6, -0.7];
    let t0 = a.fk(&q);
    a.base = Pose::translation(Vec3::new(1.0, 2.0, 3.0)).compose(&Pose::rot_z(0.5));
    a.tool = Pose::translation(Vec3::new(0.0, 0.0, 0.1));
    let t1 = a.fk(&q);
    let expect = a.base.compose(&t0).compose(&a.tool);
    assert!(t1.max_abs_diff(&expect) < 1e-12);
    // IK with base/tool still round-trips.
    let sols = a.ik(&t1, 0.0).unwrap();
    assert!(sols.iter().any(|s| max_diff(&s.q_rad, &q) < 1e-8));
    for s in sols.iter() {
        assert!(a.fk(&s.q_rad).max_abs_diff(&t1) < 1e-9);
    }
}

fn max_diff(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Distance of configuration from the three IK singularities.
fn generic(q: &Joints) -> bool {
    let a = arm();
    let (a2, a3, d4) = (a.dh[1].a_m, a.dh[2].a_m, a.dh[3].d_m);
    let u = a2 * q[1].cos() + a3 * (q[1] + q[2]).cos() - d4 * (q[1] + q[2]).sin();
    let beta = q[2] + d4.atan2(a3);
    q[4].sin().abs() > 1e-3 && u.abs() > 1e-3 && beta.sin().abs() > 1e-3
}

fn q_in_limits() -> impl Strategy<Value = Joints> {
    let a = arm();
    let r: Vec<_> = (0..N).map(|i| a.q_min_rad[i]..a.q_max_rad[i]).collect();
    (
        r[0].clone(),
        r[1].clone(),
        r[2].clone(),
        r[3].clone(),
        r[4].clone(),
        r[5].clone(),
    )
        .prop_map(|(a, b, c, d, e, f)| [a, b, c, d, e, f])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Every IK solution reproduces the pose and the original q is among them.
    #[test]
    fn ik_round_trip(q in q_in_limits()) {
        prop_assume!(generic(&q));
        let a = arm();
        let t = a.fk(&q);
        let sols = a.ik(&t, 0.0).unwrap();
        for s in sols.iter() {
            prop_assert!(a.within_limits(&s.q_rad));
            prop_assert!(!s.wrist_singular);
            prop_assert!(a.fk(&s.q_rad).max_abs_diff(&t) < 1e-9, "{:?}", s);
        }
        let best = sols.iter().map(|s| max_diff(&s.q_rad, &q)).fold(f64::INFINITY, f64::min);
        prop_assert!(best < 1e-7, "original not found, best diff {best}");
    }

    /// With unlimited joints every generic pose has all 8 geometric branches.
    #[test]
    fn ik_all_eight_branches(q in q_in_limits()) {
        prop_assume!(generic(&q));
        let mut a = arm();
        a.q_min_rad = [-core::f64::consts::PI; 6];
        a.q_max_rad = [core::f64::consts::PI - 1e-12; 6];
        let t = a.fk(&q);
        let sols = a.ik(&t, 0.0).unwrap();
        prop_assert_eq!(sols.len(), 8);
        let mut seen = std::collections::HashSet::new();
        for s in sols.iter() {
            prop_assert!(a.fk(&s.q_rad).max_abs_diff(&t) < 1e-9);
            seen.insert(format!("{:?}", s.branch));
        }
        prop_assert_eq!(seen.len(), 8);
    }

    /// Geometric Jacobian against central finite differences of FK.
    #[test]
    fn jacobian_matches_finite_differences(q in q_in_limits()) {
        let a = arm();
        let j = a.jacobian(&q);
        let h = 1e-6;
        let t0 = a.fk(&q);
        for k in 0..N {
            let mut qp = q; qp[k] += h;
            let mut qm = q; qm[k] -= h;
            let (tp, tm) = (a.fk(&qp), a.fk(&qm));
            let v = (tp.pos_m - tm.pos_m) / (2.0 * h);
            // dR/dq R^T = [w]x
            let w = ((tp.rot - tm.rot) / (2.0 * h)) * t0.rot.transpose();
            let w = Vec3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            for r in 0..3 {
                prop_assert!((j[(r, k)] - v[r]).abs() < 1e-7);
                prop_assert!((j[(r + 3, k)] - w[r]).abs() < 1e-7);
            }
        }
    }
}

#[test]
fn wrist_singularity_is_flagged_with_hint_convention() {
    let a = arm();
    let q = [0.2, 0.5, -1.0, 0.7, 0.0, 0.3];
    let t = a.fk(&q);
    let sols = a.ik(&t, 0.25).unwrap();
    assert!(!sols.is_empty());
    // Other arm branches have a different forearm direction, so only the original
    // shoulder/elbow branch is singular.
    let mut n_singular = 0;
    for s in sols.iter() {
        assert!(a.fk(&s.q_rad).max_abs_diff(&t) < 1e-9);
        let same_arm = (s.q_rad[0] - 0.2).abs() < 1e-9 && (s.q_rad[1] - 0.5).abs() < 1e-9;
        assert_eq!(s.wrist_singular, same_arm);
        if s.wrist_singular {
            n_singular += 1;
            assert!((s.q_rad[3] - 0.25).abs() < 1e-12);
        }
    }
    // One singular solution (Flip omitted), q6 possibly also with its 2 pi alias.
    assert!((1..=2).contains(&n_singular));
    // q4 + q6 is preserved on the branch of the original arm configuration.
    assert!(sols.iter().any(|s| (s.q_rad[0] - 0.2).abs() < 1e-9
        && (s.q_rad[1] - 0.5).abs() < 1e-9
        && (s.q_rad[3] + s.q_rad[5] - 1.0).abs() < 1e-9));
}

#[test]
fn unreachable_poses_are_typed() {
    let a = arm();
    let far = Pose::translation(Vec3::new(2.0, 0.0, 0.7));
    assert!(matches!(a.ik(&far, 0.0), Err(IkError::OutOfReach { .. })));
    let on_axis = Pose::translation(Vec3::new(0.0, 0.05, 1.0));
    assert!(matches!(
        a.ik(&on_axis, 0.0),
        Err(IkError::InsideShoulderCylinder { .. })
    ));
    let mut bad = Pose::IDENTITY;
    bad.rot[(0, 0)] = 2.0;
    assert_eq!(a.ik(&bad, 0.0), Err(IkError::InvalidPose));
    // Reachable geometrically, but only with joints outside tight limits.
    let mut tight = arm();
    tight.q_min_rad = [-0.01; 6];
    tight.q_max_rad = [0.01; 6];
    let t = a.fk(&[1.0, 0.5, -0.5, 0.5, 0.5, 0.5]);
    assert!(matches!(
        tight.ik(&t, 0.0),
        Err(IkError::JointLimits { branches: 8 })
    ));
}

#[test]
fn joint_limits_from_table() {
    let a = arm();
    assert!(a.within_limits(&[0.0; 6]));
    assert!(!a.within_limits(&[2.8, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(a.within_limits(&[0.0, 3.9, 0.0, 0.0, 0.0, 0.0]));
    assert!(!a.within_limits(&[0.0, 0.0, 0.8, 0.0, 0.0, 0.0]));
    assert!(a.within_limits(&[0.0, 0.0, 0.0, 0.0, 0.0, 4.6]));
    assert!(!a.within_limits(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0]));
}

/// The singularity margin vanishes exactly where the Jacobian loses rank (its smallest
/// singular value, an independent measure, goes to zero) and grows with the distance.
#[test]
fn singularity_margin_is_zero_where_the_jacobian_loses_rank() {
    let a = arm();
    let sigma_min = |q: &Joints| {
        a.jacobian(q)
            .singular_values()
            .iter()
            .fold(f64::INFINITY, |m, &s| m.min(s))
    };
    let generic = [0.3, 0.8, -2.9, 0.4, 0.7, 0.2];
    assert!(sigma_min(&generic) > 1e-2, "{}", sigma_min(&generic));
    assert!((a.singularity_margin_rad(&generic) - 0.7).abs() < 1e-12);
    // Wrist: q5 = 0 and q5 = pi.
    for q5 in [0.0, std::f64::consts::PI] {
        let mut q = generic;
        q[4] = q5;
        assert!(a.singularity_margin_rad(&q) < 1e-12);
        assert!(sigma_min(&q) < 1e-9, "q5 = {q5}: {}", sigma_min(&q));
    }
    // Elbow: stretched (tan q3 = -d4 / a3) and folded (pi further).
    let stretched = (-a.dh[3].d_m).atan2(a.dh[2].a_m);
    for q3 in [stretched, stretched + std::f64::consts::PI] {
        let mut q = generic;
        q[2] = q3;
        assert!(a.singularity_margin_rad(&q) < 1e-12);
        assert!(sigma_min(&q) < 1e-9, "q3 = {q3}: {}", sigma_min(&q));
        q[2] = q3 + 0.1;
        assert!((a.singularity_margin_rad(&q) - 0.1).abs() < 1e-12);
        assert!(sigma_min(&q) > 1e-3, "q3 = {q3} + 0.1: {}", sigma_min(&q));
    }
    // The margin of a branch is the smaller of the two kinds.
    let mut q = generic;
    q[0] = a.q_max_rad[0] - 0.05;
    assert!((a.margin_rad(&q) - 0.05).abs() < 1e-9);
}

// ---------------------------------------------------------------- dynamics

/// Kinetic and potential energy computed from link COM velocities (not via RNE).
fn energy(a: &Puma560, q: &Joints, qd: &Joints, motor: bool) -> f64 {
    let fr = a.frames(q);
    let mut e = 0.0;
    for i in 0..N {
        let l = &a.links[i];
        let r = fr.link[i + 1].rot;
        let c = fr.link[i + 1].pos_m + r * Vec3::from(l.com_m);
        let mut v = Vec3::zeros();
        let mut w = Vec3::zeros();
        for j in 0..=i {
            let z = fr.link[j].rot.column(2).into_owned();
            v += z.cross(&(c - fr.link[j].pos_m)) * qd[j];
            w += z * qd[j];
        }
        let inertia = r * Mat3::from_diagonal(&Vec3::from(l.inertia_kgm2)) * r.transpose();
        e += 0.5 * l.mass_kg * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
        e -= l.mass_kg * a.gravity_base_mps2.dot(&c);
    }
    if motor {
        let jm = a.motor_inertia_link_side();
        e += (0..N).map(|i| 0.5 * jm[i] * qd[i] * qd[i]).sum::<f64>();
    }
    e
}

fn potential(a: &Puma560, q: &Joints) -> f64 {
    energy(a, q, &[0.0; N], false)
}

fn traj(p: &[f64; 18], t: f64) -> (Joints, Joints, Joints) {
    let mut q = [0.0; N];
    let mut qd = [0.0; N];
    let mut qdd = [0.0; N];
    for i in 0..N {
        let (q0, amp, w) = (p[i], p[6 + i], p[12 + i]);
        q[i] = q0 + amp * (w * t).sin();
        qd[i] = amp * w * (w * t).cos();
        qdd[i] = -amp * w * w * (w * t).sin();
    }
    (q, qd, qdd)
}

fn traj_params() -> impl Strategy<Value = [f64; 18]> {
    proptest::collection::vec(-1.0f64..1.0, 18).prop_map(|v| {
        let mut p = [0.0; 18];
        for i in 0..6 {
            p[i] = v[i] * 1.5;
            p[6 + i] = v[6 + i];
            p[12 + i] = 1.0 + 2.0 * v[12 + i].abs();
        }
        p
    })
}

fn random_state() -> impl Strategy<Value = (Joints, Joints, Joints)> {
    proptest::collection::vec(-2.0f64..2.0, 18).prop_map(|v| {
        (
            core::array::from_fn(|i| v[i]),
            core::array::from_fn(|i| v[6 + i]),
            core::array::from_fn(|i| v[12 + i]),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// tau . qd = dE/dt along random trajectories (no friction), with and without
    /// reflected motor inertia.
    #[test]
    fn power_identity(p in traj_params(), t in 0.0f64..3.0, motor in any::<bool>()) {
        let a = arm();
        let (q, qd, qdd) = traj(&p, t);
        let drive = DriveTerms { motor_inertia: motor, friction: false };
        let tau = a.inverse_dynamics(&q, &qd, &qdd, drive);
        let power: f64 = (0..N).map(|i| tau[i] * qd[i]).sum();
        let h = 1e-5;
        let (qp, qdp, _) = traj(&p, t + h);
        let (qm, qdm, _) = traj(&p, t - h);
        let de = (energy(&a, &qp, &qdp, motor) - energy(&a, &qm, &qdm, motor)) / (2.0 * h);
        let scale = 1.0 + power.abs() + (0..N).map(|i| (tau[i] * qd[i]).abs()).sum::<f64>();
        prop_assert!((power - de).abs() < 1e-6 * scale, "power {power} dE/dt {de}");
    }

    /// Static gravity balance: RNE with qd = qdd = 0 equals dP/dq.
    #[test]
    fn gravity_is_potential_gradient((q, _, _) in random_state()) {
        let a = arm();
        let g = a.gravity_torque(&q);
        let g2 = a.inverse_dynamics(&q, &[0.0; N], &[0.0; N], DriveTerms::RIGID);
        let h = 1e-6;
        for k in 0..N {
            let mut qp = q; qp[k] += h;
            let mut qm = q; qm[k] -= h;
            let dp = (potential(&a, &qp) - potential(&a, &qm)) / (2.0 * h);
            prop_assert!((g[k] - dp).abs() < 1e-6 * (1.0 + dp.abs()), "joint {k}: {} vs {dp}", g[k]);
            prop_assert_eq!(g[k], g2[k]);
        }
    }

    /// M(q) symmetric positive definite and 1/2 qd' M qd equals the kinetic energy.
    #[test]
    fn mass_matrix_spd_and_kinetic_energy((q, qd, _) in random_state(), motor in any::<bool>()) {
        let a = arm();
        let m = a.mass_matrix(&q, motor);
        prop_assert!((m - m.transpose()).amax() < 1e-12);
        prop_assert!(m.cholesky().is_some());
        let v = SMatrix::<f64, 6, 1>::from_fn(|i, _| qd[i]);
        let ke = 0.5 * (v.transpose() * m * v)[(0, 0)];
        let ke_ref = energy(&a, &q, &qd, motor) - potential(&a, &q);
        prop_assert!((ke - ke_ref).abs() < 1e-9 * (1.0 + ke_ref.abs()));
    }

    /// RNE = M qdd + C qd + g (+ friction), and forward dynamics inverts RNE.
    #[test]
    fn forward_dynamics_inverts_rne((q, qd, qdd) in random_state(), full in any::<bool>()) {
        let a = arm();
        let drive = if full { DriveTerms::FULL } else { DriveTerms::RIGID };
        let tau = a.inverse_dynamics(&q, &qd, &qdd, drive);
        let back = a.forward_dynamics(&q, &qd, &tau, drive).unwrap();
        prop_assert!(max_diff(&back, &qdd) < 1e-8, "{back:?} vs {qdd:?}");
        // Decomposition.
        let m = a.mass_matrix(&q, full);
        let c = a.coriolis_torque(&q, &qd);
        let g = a.gravity_torque(&q);
        let f = if full { a.friction_torque(&qd) } else { [0.0; N] };
        for i in 0..N {
            let mq: f64 = (0..N).map(|j| m[(i, j)] * qdd[j]).sum();
            prop_assert!((mq + c[i] + g[i] + f[i] - tau[i]).abs() < 1e-9 * (1.0 + tau[i].abs()));
        }
    }

    /// Friction dissipates: tau_f . qd >= 0.
    #[test]
    fn friction_dissipates((_, qd, _) in random_state()) {
        let a = arm();
        let f = a.friction_torque(&qd);
        for i in 0..N {
            prop_assert!(f[i] * qd[i] >= 0.0);
        }
    }
}

#[test]
fn friction_refers_motor_table_to_link_side() {
    let a = arm();
    // Joint 1 positive: B G^2 qd + |G| Tc+.
    let f = a.friction_torque(&[1.0, -1.0, 0.0, 0.0, 0.0, 0.0]);
    let g1: f64 = -62.6111;
    assert!((f[0] - (1.48e-3 * g1 * g1 + g1.abs() * 0.395)).abs() < 1e-12);
    let g2: f64 = 107.815;
    assert!((f[1] - (-8.17e-4 * g2 * g2 + g2 * -0.071)).abs() < 1e-12);
    assert_eq!(f[2], 0.0);
    // Reflected motor inertia of joint 2: 2e-4 * 107.815^2 = 2.3248 kg m^2.
    assert!((a.motor_inertia_link_side()[1] - 2.0e-4 * g2 * g2).abs() < 1e-12);
}

#[test]
fn forward_dynamics_rejects_nan() {
    let a = arm();
    let mut tau = [0.0; N];
    tau[2] = f64::NAN;
    assert!(
        a.forward_dynamics(&[0.0; N], &[0.0; N], &tau, DriveTerms::RIGID)
            .is_err()
    );
}

/// Gravity torque at q = 0 worked out by hand from the table: joint 2 carries all link
/// masses at their horizontal COM distance from the shoulder, joint 3 only links 4..6
/// (link 3's COM lies on the joint 3 axis, x = a2).
#[test]
fn gravity_torque_at_zero_by_hand() {
    let g = arm().gravity_torque(&[0.0; 6]);
    let wrist_mass = 0.82 + 0.34 + 0.09;
    let tau2 = 9.81 * (17.4 * (0.4318 - 0.3638) + 4.8 * 0.4318 + wrist_mass * 0.4521);
    let tau3 = 9.81 * wrist_mass * 0.0203;
    let expect = [0.0, tau2, tau3, 0.0, 0.0, 0.0];
    for i in 0..6 {
        assert!(
            (g[i] - expect[i]).abs() < 1e-10,
            "joint {}: {} vs {}",
            i + 1,
            g[i],
            expect[i]
        );
    }
    // Published value (Corke, gravload(qz)): 37.4837 and 0.2489 N m.
    assert!((g[1] - 37.4837).abs() < 1e-3 && (g[2] - 0.2489).abs() < 1e-3);
}

/// Branch labels follow their documented geometric definitions.
#[test]
fn branch_labels_match_geometry() {
    use robot_model::puma560::{Elbow, Shoulder, Wrist};
    let a = arm();
    // q = 0 arm shape: wrist in front (u > 0), elbow below the shoulder-wrist line.
    let q = [0.0, 0.0, 0.0, 0.0, 0.5, 0.0];
    let sols = a.ik(&a.fk(&q), 0.0).unwrap();
    let s = sols.iter().find(|s| max_diff(&s.q_rad, &q) < 1e-9).unwrap();
    assert_eq!(s.branch.shoulder, Shoulder::Right);
    assert_eq!(s.branch.elbow, Elbow::Down);
    assert_eq!(s.branch.wrist, Wrist::NoFlip);
    // Flipped wrist (q4 + pi, -q5, q6 - pi) is also a solution; q4 = -0.3 keeps it in limits.
    let q = [0.0, 0.0, 0.0, -0.3, 0.5, 0.2];
    let sols = a.ik(&a.fk(&q), 0.0).unwrap();
    let pi = core::f64::consts::PI;
    let flipped = [0.0, 0.0, 0.0, -0.3 + pi, -0.5, 0.2 - pi];
    let s = sols
        .iter()
        .find(|s| max_diff(&s.q_rad, &flipped) < 1e-9)
        .unwrap();
    assert_eq!(s.branch.wrist, Wrist::Flip);
}

/// Motor inertia adds exactly Jm G^2 qdd on each joint.
#[test]
fn motor_inertia_term() {
    let a = arm();
    let q = [0.1, 0.2, -0.3, 0.4, 0.5, 0.6];
    let qd = [0.3; 6];
    let qdd = [1.0, -2.0, 3.0, -1.0, 0.5, 2.0];
    let rigid = a.inverse_dynamics(&q, &qd, &qdd, DriveTerms::RIGID);
    let inertia = a.inverse_dynamics(
        &q,
        &qd,
        &qdd,
        DriveTerms {
            motor_inertia: true,
            friction: false,
        },
    );
    for i in 0..N {
        let d = &a.drives[i];
        let extra = d.jm_kgm2 * d.gear_ratio * d.gear_ratio * qdd[i];
        assert!((inertia[i] - rigid[i] - extra).abs() < 1e-9);
    }
}

#[test]
fn link_capsules_follow_the_dh_geometry_at_zero() {
    use robot_model::puma560::LINK_CAPSULE_RADII_M;
    let arm = Puma560::standard();
    let [column, upper, fore] = arm.link_capsules(&[0.0; 6]);
    // Worked out by hand from the DH table at q = 0: the shoulder at d1 = 0.67183 above
    // the base, the joint 2 axis along -y, the upper arm offset by d3 = 0.15005 along it
    // and a2 = 0.4318 long along x, the forearm up along z by d4 = 0.4318 to the wrist
    // centre (the tool origin at (0.4521, -0.15005, 1.1036)), a3 = 0.0203 along x.
    let near = |a: Vec3, b: Vec3| (a - b).amax() < 1e-12;
    assert!(near(column.a_m, Vec3::zeros()));
    assert!(near(column.b_m, Vec3::new(0.0, 0.0, 0.67183)));
    assert!(near(upper.a_m, Vec3::new(0.0, -0.15005, 0.67183)));
    assert!(near(upper.b_m, Vec3::new(0.4318, -0.15005, 0.67183)));
    assert!(near(fore.a_m, upper.b_m));
    let wrist = Vec3::new(0.4318 + 0.0203, -0.15005, 0.67183 + 0.4318);
    assert!(near(arm.fk(&[0.0; 6]).pos_m, wrist));
    // The forearm ends its radius short of the wrist centre, on the line towards it.
    let r = LINK_CAPSULE_RADII_M[2];
    assert!(((wrist - fore.b_m).norm() - r).abs() < 1e-12);
    let along = (wrist - fore.a_m).normalize();
    assert!(near((fore.b_m - fore.a_m).normalize(), along));
    let radii = [column.radius_m, upper.radius_m, fore.radius_m];
    assert_eq!(radii, LINK_CAPSULE_RADII_M);
}

#[test]
fn link_capsules_move_rigidly_with_their_joints() {
    // Joint 1 turns everything about the base z axis; the column stays.
    let arm = Puma560::standard();
    let q = [0.3, -0.4, 0.2, 0.1, 0.5, -0.2];
    let mut q_turned = q;
    q_turned[0] += 0.7;
    let rz = robot_model::Pose::rot_z(0.7);
    let (a, b) = (arm.link_capsules(&q), arm.link_capsules(&q_turned));
    for (x, y) in a.iter().zip(&b) {
        assert!((rz.transform_point(&x.a_m) - y.a_m).amax() < 1e-12);
        assert!((rz.transform_point(&x.b_m) - y.b_m).amax() < 1e-12);
    }
    // The links keep their lengths at any configuration.
    let c0 = arm.link_capsules(&[0.0; 6]);
    for (x, y) in a.iter().zip(&c0) {
        assert!(((x.b_m - x.a_m).norm() - (y.b_m - y.a_m).norm()).abs() < 1e-12);
    }
}

#[test]
fn follow_tracks_a_joint_path_through_its_tool_poses() {
    // Tool poses made by FK along a joint path: following them from its start gives
    // back the path's smallest limit margin; asked to move less per pose than the path
    // does, the branch is lost.
    let arm = Puma560::standard();
    let q_at = |s: f64| {
        [
            0.3 + 0.4 * s,
            -0.5 + 0.2 * s,
            0.4 - 0.3 * s,
            0.2,
            0.6 - 0.2 * s,
            -0.3 + s,
        ]
    };
    let n = 40;
    let path: Vec<Pose> = (1..=n)
        .map(|k| arm.fk(&q_at(k as f64 / n as f64)))
        .collect();
    let want = (0..=n)
        .map(|k| arm.limit_margin_rad(&q_at(k as f64 / n as f64)))
        .fold(f64::INFINITY, f64::min);
    let got = arm.follow(&q_at(0.0), &path, 0.1).expect("followed");
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    assert_eq!(arm.follow(&q_at(0.0), &path, 0.01), None);
    // The margin is the distance to the nearest limit.
    let mut q = [0.0; 6];
    q[1] = arm.q_min_rad[1] + 0.2;
    assert!((arm.limit_margin_rad(&q) - 0.2).abs() < 1e-12);
}
