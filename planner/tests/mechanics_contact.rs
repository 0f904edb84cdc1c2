//! Contact kinematics against closed-form trajectories and an independent integration
//! of the fingertip pose (projection onto the object instead of Montana's equations).

use planner::geometry::{Mat3, Polyhedron, Shape, Vec3};
use planner::mechanics::contact::{ContactEvent, ContactKinematics, ContactState, RelativeMotion};

fn rot(axis: &Vec3, angle: f64) -> Mat3 {
    *nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(*axis), angle).matrix()
}

#[test]
fn sphere_rolling_on_plane_closed_form() {
    let r = 0.01;
    let ck = ContactKinematics::new(Shape::Plane, r);
    let s0 = ck.initial_state(&Vec3::new(0.01, -0.02, 0.0));
    let g0 = ck.frame(&s0);
    let pf0 = ck.tip.geom(&s0.tip).p;
    let w = 0.7;
    for (motion, axis) in [
        (RelativeMotion::RollX(w), g0.x),
        (RelativeMotion::RollY(w), g0.y),
    ] {
        let t = 1.3;
        let out = ck.integrate(&s0, motion, t, 50);
        assert!(out.event.is_none());
        let g = ck.frame(&out.state);
        // Contact on the plane: straight line, speed r w, direction (w x n) sense.
        let expect = g0.p + axis.cross(&g0.n) * (r * w * t);
        assert!((g.p - expect).norm() < 1e-9, "{:?} {:?}", g.p, expect);
        // Finger rotation: Rot(axis, w t) (initial fingertip frame = object frame).
        let r_exp = rot(&axis, w * t);
        assert!((ck.tip_rotation(&out.state) - r_exp).norm() < 1e-8);
        // Contact point on the fingertip: rotated back by the finger rotation.
        let pf = ck.tip.geom(&out.state.tip).p;
        assert!((pf - r_exp.transpose() * pf0).norm() < 1e-9);
        // Fingertip centre stays at height r.
        assert!((ck.tip_centre(&out.state).z - r).abs() < 1e-12);
    }
}

#[test]
fn sphere_rolling_and_sliding_on_sphere_closed_form() {
    let (big, r) = (0.04, 0.008);
    let ck = ContactKinematics::new(Shape::Sphere { radius_m: big }, r);
    let p0 = Vec3::new(1.0, 0.5, 0.3).normalize() * big;
    let s0 = ck.initial_state(&p0);
    let g0 = ck.frame(&s0);
    let (w, v, t) = (0.9, 0.02, 1.5);
    // Rolling about x: contact moves towards -y at angular rate r w / (R + r).
    let out = ck.integrate(&s0, RelativeMotion::RollX(w), t, 40);
    let phi = r * w * t / (big + r);
    let expect = (g0.n * phi.cos() - g0.y * phi.sin()) * big;
    assert!((ck.frame(&out.state).p - expect).norm() < 1e-9);
    // Finger rotation about the fixed axis x0 through the object centre: the fingertip
    // rotates by phi (orbit) plus its own rolling, total w t about x0.
    let r_exp = rot(&g0.x, w * t);
    assert!((ck.tip_rotation(&out.state) - r_exp).norm() < 1e-8);
    // Sliding along x: fingertip translates (no rotation), contact moves at v / (R + r)
    // rad/s on the object; on the fingertip it is at -r n.
    let out = ck.integrate(&s0, RelativeMotion::SlideX(v), t, 40);
    let phi = v * t / (big + r);
    let expect = (g0.n * phi.cos() + g0.x * phi.sin()) * big;
    assert!((ck.frame(&out.state).p - expect).norm() < 1e-9);
    assert!((ck.tip.geom(&out.state.tip).p + expect.normalize() * r).norm() < 1e-9);
    assert!((ck.tip_rotation(&out.state) - Mat3::identity()).norm() < 1e-8);
    // Spin: contact points fixed, psi decreases by w t.
    let out = ck.integrate(&s0, RelativeMotion::Spin(w), t, 10);
    assert!((ck.frame(&out.state).p - p0).norm() < 1e-12);
    let dpsi = (out.state.psi_rad - s0.psi_rad + w * t).rem_euclid(std::f64::consts::TAU);
    assert!(!(1e-9..=std::f64::consts::TAU - 1e-9).contains(&dpsi));
}

/// Independent reference: integrate the fingertip pose (centre c, rotation R) and the
/// motion frame x_m (parallel transported: dx_m = -(x_m . dn) n) under the twist given in
/// the motion frame at the projected contact point; no Montana equations involved.
fn reference(
    ck: &ContactKinematics,
    s0: &ContactState,
    v: [f64; 2],
    w: [f64; 3],
    t: f64,
    n: usize,
) -> (Vec3, Mat3, Vec3) {
    let r = ck.tip_radius_m;
    let f = |c: &Vec3, rm: &Mat3, xm: &Vec3| -> (Vec3, Mat3, Vec3) {
        let (p, nrm) = ck.object.project(c);
        let xm = (xm - nrm * nrm.dot(xm)).normalize();
        let ym = nrm.cross(&xm);
        let vel = xm * v[0] + ym * v[1];
        let om = xm * w[0] + ym * w[1] + nrm * w[2];
        let dc = vel + om.cross(&(c - p));
        let eps = 1e-6;
        let dp = (ck.object.project(&(c + dc * eps)).0 - ck.object.project(&(c - dc * eps)).0)
            / (2.0 * eps);
        let dn = (dc - dp) / r;
        (dc, om.cross_matrix() * rm, -nrm * xm.dot(&dn))
    };
    let mut c = ck.tip_centre(s0);
    let mut rm = Mat3::identity();
    let mut xm = ck.frame(s0).x;
    let h = t / n as f64;
    for _ in 0..n {
        let (k1c, k1r, k1x) = f(&c, &rm, &xm);
        let (k2c, k2r, k2x) = f(
            &(c + k1c * (h / 2.0)),
            &(rm + k1r * (h / 2.0)),
            &(xm + k1x * (h / 2.0)),
        );
        let (k3c, k3r, k3x) = f(
            &(c + k2c * (h / 2.0)),
            &(rm + k2r * (h / 2.0)),
            &(xm + k2x * (h / 2.0)),
        );
        let (k4c, k4r, k4x) = f(&(c + k3c * h), &(rm + k3r * h), &(xm + k3x * h));
        c += (k1c + k2c * 2.0 + k3c * 2.0 + k4c) * (h / 6.0);
        rm += (k1r + k2r * 2.0 + k3r * 2.0 + k4r) * (h / 6.0);
        xm += (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (h / 6.0);
        let svd = rm.svd(true, true);
        rm = svd.u.unwrap() * svd.v_t.unwrap();
    }
    let p = ck.object.project(&c).0;
    (p, rm, rm.transpose() * (p - c))
}

#[test]
fn ellipsoid_matches_pose_integration() {
    let ck = ContactKinematics::new(
        Shape::Ellipsoid {
            semi_axes_m: [0.05, 0.035, 0.025],
        },
        0.008,
    );
    let p0 = ck.object.project(&Vec3::new(0.3, 0.5, 0.2)).0;
    let s0 = ck.initial_state(&p0);
    assert_eq!(s0.obj.region, 0);
    let cases = [
        ([0.0, 0.0], [0.8, 0.0, 0.0]),
        ([0.0, 0.0], [0.0, -0.6, 0.0]),
        ([0.01, 0.0], [0.0, 0.0, 0.0]),
        ([0.0, -0.012], [0.0, 0.0, 0.5]),
        ([0.004, 0.003], [0.3, 0.2, -0.4]),
    ];
    for (v, w) in cases {
        let t = 0.8;
        let out = ck.integrate(&s0, RelativeMotion::Twist { v, w }, t, 200);
        assert!(out.event.is_none());
        let (p_ref, r_ref, pf_ref) = reference(&ck, &s0, v, w, t, 2000);
        let p = ck.frame(&out.state).p;
        assert!(
            (p - p_ref).norm() < 1e-7,
            "{v:?} {w:?}: {:?} vs {:?}",
            p,
            p_ref
        );
        assert!(
            (ck.tip_rotation(&out.state) - r_ref).norm() < 1e-6,
            "{v:?} {w:?} rotation"
        );
        assert!((ck.tip.geom(&out.state.tip).p - pf_ref).norm() < 1e-7);
        assert!(ck.object.signed_distance(&p).abs() < 1e-12);
    }
}

#[test]
fn sphere_chart_switch_over_the_pole() {
    // Roll over the pole of chart 0: the integrator switches charts and the result
    // still matches the closed form.
    let (big, r) = (0.03, 0.008);
    let ck = ContactKinematics::new(Shape::Sphere { radius_m: big }, r);
    let s0 = ck.initial_state(&Vec3::new(1.0, 0.0, 0.0).scale(big));
    let g0 = ck.frame(&s0);
    let (w, t) = (3.0, 3.0);
    let out = ck.integrate(&s0, RelativeMotion::RollY(w), t, 300);
    let phi = r * w * t / (big + r);
    // a = (K)^-1 (wy, 0): moves along +x_o.
    let expect = (g0.n * phi.cos() + g0.x * phi.sin()) * big;
    assert!(phi > 1.6, "must pass the pole");
    assert!(
        (ck.frame(&out.state).p - expect).norm() < 1e-8,
        "{:?} {:?}",
        ck.frame(&out.state).p,
        expect
    );
    assert!((ck.tip_rotation(&out.state) - rot(&g0.y, w * t)).norm() < 1e-7);
}

#[test]
fn rounded_box_rolls_over_its_edge() {
    let ck = ContactKinematics::new(
        Shape::RoundedBox {
            half_extents_m: [0.03, 0.02, 0.02],
            edge_radius_m: 0.005,
        },
        0.008,
    );
    let s0 = ck.initial_state(&Vec3::new(0.0, 0.0, 0.02));
    let g0 = ck.frame(&s0);
    // Slide along +x_o on the top face past the edge at x = 0.025.
    let dir = if g0.x.x > 0.5 {
        1.0
    } else if g0.y.x > 0.5 {
        0.0
    } else {
        -1.0
    };
    let motion = if dir == 0.0 {
        RelativeMotion::SlideY(0.01)
    } else {
        RelativeMotion::SlideX(0.01 * dir)
    };
    let out = ck.integrate(&s0, motion, 3.0, 300);
    assert!(out.event.is_none());
    let p = ck.frame(&out.state).p;
    assert!(ck.object.signed_distance(&p).abs() < 1e-9);
    assert!(
        p.x > 0.025 && p.z < 0.02,
        "contact went over the rounded edge: {p:?}"
    );
}

#[test]
fn polyhedron_and_cylinder_edges_stop_the_contact() {
    let cube: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { -0.02 } else { 0.02 },
                if i & 2 == 0 { -0.02 } else { 0.02 },
                if i & 4 == 0 { -0.02 } else { 0.02 },
            )
        })
        .collect();
    let poly = Polyhedron::from_vertices(cube).unwrap();
    assert_eq!(poly.faces.len(), 6);
    let ck = ContactKinematics::new(Shape::Polyhedron(poly), 0.008);
    let s0 = ck.initial_state(&Vec3::new(0.0, 0.005, 0.02));
    let g0 = ck.frame(&s0);
    let out = ck.integrate(&s0, RelativeMotion::SlideX(0.01), 10.0, 100);
    // Distance to the edge along x_o within the face |x|,|y| <= 0.02.
    let d = [(0usize, 0.02), (1, 0.02)]
        .iter()
        .filter_map(|&(i, lim)| {
            let c = g0.x[i];
            if c.abs() < 1e-12 {
                None
            } else {
                Some(((lim * c.signum()) - g0.p[i]) / c)
            }
        })
        .fold(f64::INFINITY, f64::min);
    match out.event {
        Some(ContactEvent::SharpEdge { t_s }) => {
            assert!((t_s - d / 0.01).abs() < 1e-4, "{t_s} vs {}", d / 0.01)
        }
        None => panic!("edge not reported"),
    }
    let cyl = ContactKinematics::new(
        Shape::Cylinder {
            radius_m: 0.02,
            half_height_m: 0.03,
        },
        0.008,
    );
    let s0 = cyl.initial_state(&Vec3::new(0.02, 0.0, 0.0));
    let out = cyl.integrate(&s0, RelativeMotion::SlideY(0.01), 10.0, 100);
    assert!(matches!(out.event, Some(ContactEvent::SharpEdge { .. })));
    assert!((cyl.frame(&out.state).p.z.abs() - 0.03).abs() < 1e-6);
}
