//! The slip measurement against motions whose slip is known: a ball rolling on a fixed
//! sphere without slip, the same ball carried around without turning (pure sliding),
//! and the figures of the demo plan.

use planner::Scene;
use planner::geometry::{Mat3, Pose, Vec3};
use planner::slip::{SlipOptions, Snapshot, measure, slip_at};

const R_OBJ: f64 = 0.03;
const R_TIP: f64 = 0.008;

fn rot_z(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// A fingertip ball on the fixed sphere, its centre at angle `theta(t)` on the equator,
/// turned by `spin(t)` about z.
fn ball(t: f64, theta: &dyn Fn(f64) -> f64, spin: &dyn Fn(f64) -> f64) -> Snapshot {
    let th = theta(t);
    Snapshot {
        object_world: Pose::IDENTITY,
        tip_centre_world_m: Vec3::new(th.cos(), th.sin(), 0.0) * (R_OBJ + R_TIP),
        tip_rot_world: rot_z(spin(t)),
    }
}

fn sphere(p: &Vec3) -> (Vec3, Vec3) {
    let n = p.normalize();
    (n * R_OBJ, n)
}

fn at(t: f64, theta: &dyn Fn(f64) -> f64, spin: &dyn Fn(f64) -> f64) -> (f64, f64, f64, f64) {
    let h = 1e-4;
    slip_at(
        &ball(t - h, theta, spin),
        &ball(t, theta, spin),
        &ball(t + h, theta, spin),
        h,
        R_TIP,
        &sphere,
    )
}

#[test]
fn rolling_on_a_sphere_has_no_slip_and_sliding_has_the_centre_speed() {
    let rate = 0.7; // rad/s of the centre about the sphere
    let theta = |t: f64| rate * t;
    // Rolling without slip: the contact point of the ball is at rest, so the ball
    // turns at (R + r) / r times the centre's rate.
    let rolling_spin = |t: f64| (R_OBJ + R_TIP) / R_TIP * rate * t;
    for t in [0.1, 0.5, 1.3] {
        let (slip, travel, rotation, gap) = at(t, &theta, &rolling_spin);
        assert!(slip < 1e-9, "slip {slip} m/s");
        assert!((travel - R_OBJ * rate).abs() < 1e-9, "travel {travel}");
        assert!(
            (rotation - (R_OBJ + R_TIP) / R_TIP * rate).abs() < 1e-6,
            "{rotation}"
        );
        assert!(gap < 1e-12, "gap {gap}");
    }
    // Carried without turning: the ball's material point at the contact moves with
    // the centre, (R + r) rate, all of it slip.
    let still = |_: f64| 0.0;
    let (slip, travel, rotation, _) = at(0.5, &theta, &still);
    assert!((slip - (R_OBJ + R_TIP) * rate).abs() < 1e-9, "slip {slip}");
    assert!((travel - R_OBJ * rate).abs() < 1e-9);
    assert!(rotation < 1e-9);
    // Turning in place on the spot (the centre at rest): spin about the normal is not
    // slip, the relative rotation is.
    let fixed = |_: f64| 0.4;
    let spin_about_normal = |t: f64| 2.0 * t;
    let h = 1e-4;
    let spot = |t: f64| Snapshot {
        object_world: Pose::IDENTITY,
        tip_centre_world_m: Vec3::new(0.0, 0.0, R_OBJ + R_TIP),
        tip_rot_world: rot_z(spin_about_normal(t) + fixed(t)),
    };
    let (slip, travel, rotation, _) = slip_at(
        &spot(1.0 - h),
        &spot(1.0),
        &spot(1.0 + h),
        h,
        R_TIP,
        &sphere,
    );
    assert!(slip < 1e-9 && travel < 1e-9, "{slip} {travel}");
    assert!((rotation - 2.0).abs() < 1e-6);
}

#[test]
fn a_moving_object_carrying_the_ball_rigidly_has_no_slip() {
    // Object and ball turn together about z and translate: no relative motion.
    let h = 1e-4;
    let snap = |t: f64| {
        let o = Pose {
            rot: rot_z(0.9 * t),
            pos_m: Vec3::new(0.1 * t, -0.05 * t, 0.02),
        };
        Snapshot {
            object_world: o,
            tip_centre_world_m: o.transform_point(&Vec3::new(R_OBJ + R_TIP, 0.0, 0.0)),
            tip_rot_world: o.rot,
        }
    };
    let (slip, travel, rotation, gap) = slip_at(
        &snap(0.3 - h),
        &snap(0.3),
        &snap(0.3 + h),
        h,
        R_TIP,
        &sphere,
    );
    assert!(slip < 1e-9 && travel < 1e-9 && rotation < 1e-6 && gap < 1e-12);
}

#[test]
fn the_demo_plan_keeps_its_contacts_and_its_figures_are_reported() {
    let plan =
        protocol::plan::Plan::decode(include_bytes!("../../examples/plans/sphere-rotate.plan"))
            .expect("the recorded demo plan");
    let scene = Scene::demo();
    let slips = measure(&scene, &plan, &SlipOptions::default()).expect("measured");
    assert_eq!(slips.len(), 3);
    let duration = f64::from(plan.header.duration_s);
    for s in &slips {
        println!("{s:?}");
        // Every sample of the plan is counted once, as rolling or sliding.
        let samples = s.rolling.samples + s.sliding.samples;
        assert!(
            ((samples as f64) * 1e-3 - duration).abs() < 0.02,
            "{samples}"
        );
        // The fingertips stay on the surface within a millimetre between the steps.
        assert!(s.rolling.gap_max_m.max(s.sliding.gap_max_m) < 1e-3, "{s:?}");
    }
}
