//! TUB-PC finger kinematics against geometry worked out by hand.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use proptest::prelude::*;
use robot_model::hand::{FINGERS, Finger, FingerElbow, FingerIkError, Hand, HandError, HandParams};
use robot_model::pose::{Mat3, Vec3};
use std::f64::consts::{FRAC_PI_2, PI};

fn hand() -> Hand {
    Hand::new(HandParams::default()).unwrap()
}

fn finger() -> Finger {
    hand().finger(0).unwrap()
}

#[test]
fn fk_reference_configurations() {
    let f = finger();
    let s = f.slide_m;
    let [l1, l2, l3] = f.params.link_m;
    // Straight finger: along z_F above the slide.
    let p = f.fk(&[0.0; 3]).tip_m;
    assert!((p - Vec3::new(s, 0.0, l1 + l2 + l3)).amax() < 1e-15);
    // Middle link bent 90 deg towards the palm centre (-x_F).
    let p = f.fk(&[0.0, FRAC_PI_2, 0.0]).tip_m;
    assert!((p - Vec3::new(s - l2 - l3, 0.0, l1)).amax() < 1e-15);
    // Abduction 90 deg about +x_F tilts the straight finger to -y_F.
    let p = f.fk(&[FRAC_PI_2, 0.0, 0.0]).tip_m;
    assert!((p - Vec3::new(s, -(l1 + l2 + l3), 0.0)).amax() < 1e-15);
    // Link segment endpoints: lengths are the slide and link lengths.
    let pts = f.fk(&[0.3, 0.4, 0.5]).points_m;
    let lens: Vec<f64> = (0..4).map(|k| (pts[k + 1] - pts[k]).norm()).collect();
    for (got, want) in lens.iter().zip([s, l1, l2, l3]) {
        assert!((got - want).abs() < 1e-15);
    }
}

#[test]
fn palm_frame_layout() {
    let h = hand();
    let r = h.params().palm_radius_m;
    for i in 0..FINGERS {
        let b = h.finger_base_palm(i).unwrap();
        let ang = 2.0 * PI / 3.0 * i as f64;
        assert!((b.pos_m - Vec3::new(r * ang.cos(), r * ang.sin(), 0.0)).amax() < 1e-15);
        assert!((b.rot.column(2) - Vec3::z()).amax() < 1e-15);
    }
    // Symmetry: finger i's tip is finger 0's tip rotated by 120 deg * i about z_P.
    let q = [0.2, 0.6, 0.4];
    let p0 = h.tip_palm_m(0, &q).unwrap();
    for i in 1..FINGERS {
        let ang = 2.0 * PI / 3.0 * i as f64;
        let rot = robot_model::Pose::rot_z(ang);
        assert!((h.tip_palm_m(i, &q).unwrap() - rot.transform_point(&p0)).amax() < 1e-15);
    }
    assert!(h.finger(3).is_none());
    assert!(h.finger_base_palm(3).is_none());
}

#[test]
fn distal_pose_moves_with_the_palm() {
    let h = hand();
    let q = [0.2, 0.6, 0.4];
    let palm = robot_model::Pose::rot_z(0.7)
        .compose(&robot_model::Pose::translation(Vec3::new(0.4, -0.1, 0.5)));
    for i in 0..FINGERS {
        let local = h.distal_pose(i, &robot_model::Pose::IDENTITY, &q).unwrap();
        // In the palm frame: the tip centre of `tip_palm_m`, the distal axes turned
        // by the finger base.
        assert!((local.pos_m - h.tip_palm_m(i, &q).unwrap()).amax() < 1e-15);
        let rot = h.finger_base_palm(i).unwrap().rot * h.finger(i).unwrap().distal_rot(&q);
        assert!((local.rot - rot).amax() < 1e-15);
        // Anywhere else: the palm's pose composed with it.
        let moved = h.distal_pose(i, &palm, &q).unwrap();
        let want = palm.compose(&local);
        assert!((moved.pos_m - want.pos_m).amax() < 1e-15);
        assert!((moved.rot - want.rot).amax() < 1e-15);
    }
    assert!(h.distal_pose(3, &palm, &q).is_none());
}

fn q_in_limits() -> impl Strategy<Value = [f64; 3]> {
    let p = HandParams::default().finger;
    (
        p.q_min_rad[0]..p.q_max_rad[0],
        p.q_min_rad[1]..p.q_max_rad[1],
        p.q_min_rad[2]..p.q_max_rad[2],
    )
        .prop_map(|(a, b, c)| [a, b, c])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn ik_round_trip(q in q_in_limits(), i in 0usize..3, slide in 0.0f64..0.02) {
        prop_assume!(q[2].abs() > 1e-4);
        let mut params = HandParams::default();
        params.slide_m[i] = slide;
        let h = Hand::new(params).unwrap();
        let f = h.finger(i).unwrap();
        let p = f.fk(&q).tip_m;
        let sols = f.ik(&p).unwrap();
        for s in sols.iter() {
            prop_assert!(f.within_limits(&s.q_rad));
            prop_assert!((f.fk(&s.q_rad).tip_m - p).amax() < 1e-12);
            prop_assert_eq!(s.elbow == FingerElbow::Flexed, s.q_rad[2] >= 0.0);
        }
        let best = sols.iter()
            .map(|s| (0..3).map(|k| (s.q_rad[k] - q[k]).abs()).fold(0.0, f64::max))
            .fold(f64::INFINITY, f64::min);
        prop_assert!(best < 1e-9);
        // Same target from the palm frame.
        let p_palm = h.tip_palm_m(i, &q).unwrap();
        let sols_palm = h.ik_palm(i, &p_palm).unwrap();
        prop_assert!(sols_palm.iter().any(|s| (0..3).all(|k| (s.q_rad[k] - q[k]).abs() < 1e-9)));
        // Branch selection.
        let want = if q[2] >= 0.0 { FingerElbow::Flexed } else { FingerElbow::Extended };
        let s = f.ik_branch(&p, want).unwrap();
        prop_assert_eq!(s.elbow, want);
    }

    #[test]
    fn jacobian_matches_finite_differences(q in q_in_limits(), i in 0usize..3) {
        let h = hand();
        let f = h.finger(i).unwrap();
        let j = f.jacobian(&q);
        let jp = h.jacobian_palm(i, &q).unwrap();
        let e = 1e-6;
        for k in 0..3 {
            let mut qp = q; qp[k] += e;
            let mut qm = q; qm[k] -= e;
            let d = (f.fk(&qp).tip_m - f.fk(&qm).tip_m) / (2.0 * e);
            let dp = (h.tip_palm_m(i, &qp).unwrap() - h.tip_palm_m(i, &qm).unwrap()) / (2.0 * e);
            for r in 0..3 {
                prop_assert!((j[(r, k)] - d[r]).abs() < 1e-9);
                prop_assert!((jp[(r, k)] - dp[r]).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn reachability_edge_cases() {
    let f = finger();
    let s = f.slide_m;
    let [l1, l2, l3] = f.params.link_m;
    // Fully stretched: exactly at the outer boundary, one solution q = 0.
    let sols = f.ik(&Vec3::new(s, 0.0, l1 + l2 + l3)).unwrap();
    assert!(sols.iter().any(|x| x.q_rad.iter().all(|v| v.abs() < 1e-7)));
    // Just beyond.
    assert!(matches!(
        f.reachable(&Vec3::new(s, 0.0, l1 + l2 + l3 + 1e-6)),
        Err(FingerIkError::OutOfReach { .. })
    ));
    // Far away.
    assert!(matches!(
        f.reachable(&Vec3::new(1.0, 1.0, 1.0)),
        Err(FingerIkError::OutOfReach { .. })
    ));
    // On the abduction axis.
    assert_eq!(
        f.reachable(&Vec3::new(0.03, 0.0, 0.0)),
        Err(FingerIkError::OnAbductionAxis)
    );
    // Abduction of 60 deg needed (limit 30 deg).
    let mut wide = f;
    wide.params.q_min_rad[0] = -PI;
    wide.params.q_max_rad[0] = PI;
    let p = wide.fk(&[60f64.to_radians(), 0.5, 0.5]).tip_m;
    assert_eq!(f.reachable(&p), Err(FingerIkError::JointLimit { joint: 0 }));
    // Bending away from the palm centre (q2 = -60 deg, limit -10 deg), q3 = 0.
    let mut wide = f;
    wide.params.q_min_rad[1] = -PI;
    let p = wide.fk(&[0.0, -60f64.to_radians(), 0.0]).tip_m;
    assert_eq!(f.reachable(&p), Err(FingerIkError::JointLimit { joint: 1 }));
    // Requested branch unavailable: stretched pose has only q3 = 0 (Flexed).
    assert_eq!(
        f.ik_branch(&Vec3::new(s, 0.0, l1 + l2 + l3), FingerElbow::Extended),
        Err(FingerIkError::BranchUnavailable)
    );
    // NaN.
    assert_eq!(
        f.reachable(&Vec3::new(f64::NAN, 0.0, 0.05)),
        Err(FingerIkError::InvalidInput)
    );
}

#[test]
fn joint_limits_and_slide_setting() {
    let f = finger();
    assert!(f.within_limits(&[0.0, 0.0, 0.0]));
    assert!(!f.within_limits(&[0.6, 0.0, 0.0]));
    assert!(!f.within_limits(&[0.0, -0.2, 0.0]));
    assert!(!f.within_limits(&[0.0, 0.0, 2.0]));
    // The slide shifts the whole finger radially.
    let mut p = HandParams::default();
    p.slide_m = [0.0, 0.01, 0.02];
    let h = Hand::new(p).unwrap();
    let q = [0.1, 0.7, 0.9];
    let t0 = h.finger(0).unwrap().fk(&q).tip_m;
    let t2 = h.finger(2).unwrap().fk(&q).tip_m;
    assert!((t2 - t0 - Vec3::new(0.02, 0.0, 0.0)).amax() < 1e-15);
    // Out-of-range slide rejected.
    p.slide_m[1] = 0.03;
    assert_eq!(Hand::new(p), Err(HandError::SlideOutOfRange { finger: 1 }));
    let mut p = HandParams::default();
    p.finger.link_m[1] = -0.01;
    assert_eq!(Hand::new(p), Err(HandError::InvalidGeometry));
}

#[test]
fn the_distal_frame_follows_the_finger_links() {
    let hand = Hand::new(HandParams::default()).unwrap();
    let finger = hand.finger(0).unwrap();
    for q in [[0.0, 0.0, 0.0], [0.3, 0.5, 0.7], [-0.4, 1.2, -0.2]] {
        let r = finger.distal_rot(&q);
        let p = finger.fk(&q).points_m;
        let link = (p[4] - p[3]).normalize();
        assert!((r.column(0) - link).norm() < 1e-12, "{q:?}");
        // The flexion axis is normal to every link of the finger plane.
        for k in 1..4 {
            let seg = p[k + 1] - p[k];
            assert!(r.column(1).dot(&seg).abs() < 1e-12, "{q:?} link {k}");
        }
        assert!((r.transpose() * r - Mat3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
}

/// The combined tip kinematics: the tip equals the forward kinematics' (computed apart,
/// through the chain points), the flexion axis the distal frame's y axis. (The distal
/// orientation and the Jacobian are read from them and tested above against geometry
/// and finite differences.)
#[test]
fn tip_kinematics_agree_with_the_chain() {
    let hand = Hand::new(HandParams::default()).unwrap();
    for f in 0..3 {
        let finger = hand.finger(f).unwrap();
        for k in 0..50 {
            let t = k as f64 * 0.37;
            let q = [
                0.3 * t.sin(),
                1.2 * (0.7 * t).cos(),
                0.9 * (1.3 * t).sin() + 0.5,
            ];
            let all = finger.tip_kinematics(&q);
            assert!((all.tip_m - finger.fk(&q).tip_m).norm() < 1e-15);
            assert!((all.flexion_axis - finger.distal_rot(&q).column(1)).amax() < 1e-15);
        }
    }
}
