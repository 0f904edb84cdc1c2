//! The hand-arm realisation (section 5): the solve against forward kinematics, and the
//! demo scene planned with it against the slip measured from the plan's joints alone.

use planner::diagnostics::planned_slides;
use planner::geometry::{Pose, Vec3};
use planner::mechanics::coordinated::{ACCEPT_M, SolveOptions, TipTarget, solve};
use planner::mechanics::interval::PalmMotion;
use planner::slip::{FingerSlip, SlipOptions, measure, slide_agreement};
use planner::{PlanOptions, Scene, plan_scene};

/// Fingertip centre and distal orientation of finger `f` at `q` with the palm at `palm`.
fn fk(scene: &Scene, palm: &Pose, f: usize, q: &[f64; 3]) -> (Vec3, planner::geometry::Mat3) {
    let distal = scene.hand.distal_pose(f, palm, q).unwrap();
    (distal.pos_m, distal.rot)
}

fn turned(p: &Pose, w: Vec3, v: Vec3) -> Pose {
    Pose {
        rot: nalgebra::Rotation3::new(w).into_inner() * p.rot,
        pos_m: p.pos_m + v,
    }
}

#[test]
fn the_solve_recovers_a_configuration_from_its_fingertip_poses() {
    let scene = Scene::demo();
    let palm = scene.palm_world;
    let q_true = [[0.1, 0.5, 0.6], [-0.05, 0.4, 0.8], [0.08, 0.6, 0.5]];
    // Fingers 0 and 1 roll (pose), finger 2 slides (position only).
    let targets = core::array::from_fn(|f| {
        let (c, r) = fk(&scene, &palm, f, &q_true[f]);
        Some(TipTarget {
            centre_world_m: c,
            rot_world: (f < 2).then_some(r),
        })
    });
    // Start 20 mrad and 3 mm off, joints 0.05 rad off.
    let start = turned(
        &palm,
        Vec3::new(0.02, -0.01, 0.015),
        Vec3::new(0.003, -0.002, 0.001),
    );
    let q0 = q_true.map(|q| q.map(|x| x + 0.05));
    // The planner's options stop once progress stalls below a micrometre.
    let quick = solve(&scene, &targets, &start, &q0, &SolveOptions::default());
    assert!(
        quick.converged(ACCEPT_M) && quick.iterations <= 6,
        "{quick:?}"
    );
    // Run to 1e-9 m: this grasp is near a singular configuration (the smallest singular
    // value of the Jacobian is three orders below the next), so the last digits come
    // slowly.
    let opts = SolveOptions {
        stall_below_m: 0.0,
        ..SolveOptions::default()
    };
    let r = solve(&scene, &targets, &start, &q0, &opts);
    assert!(r.converged(opts.tolerance_m), "{r:?}");
    assert!(r.iterations < 15, "{r:?}");
    for (f, t) in targets.iter().enumerate() {
        let t = t.unwrap();
        let (c, rot) = fk(&scene, &r.palm_world, f, &r.finger_q_rad[f]);
        assert!((c - t.centre_world_m).norm() < 1e-6, "finger {f}");
        if let Some(rt) = t.rot_world {
            assert!((rot - rt).norm() < 1e-5, "finger {f}");
        }
    }
    // Two full poses and a position fix the 15 unknowns: the palm comes back.
    let (dp, dr) = (
        (r.palm_world.pos_m - palm.pos_m).norm(),
        (r.palm_world.rot - palm.rot).norm(),
    );
    println!("{r:?}: palm off by {dp:.2e} m, {dr:.2e}");
    assert!(dp < 1e-6 && dr < 1e-5, "{dp} {dr}");
}

#[test]
fn fingertip_poses_no_hand_can_take_do_not_converge() {
    let scene = Scene::demo();
    let palm = scene.palm_world;
    let q = [[0.1, 0.5, 0.6]; 3];
    // Three full poses (18 rows for 15 unknowns), one of them turned 0.5 rad about
    // its link: no configuration fits all three.
    let targets = core::array::from_fn(|f| {
        let (c, r) = fk(&scene, &palm, f, &q[f]);
        let r = if f == 2 {
            r * nalgebra::Rotation3::new(Vec3::new(0.5, 0.0, 0.0)).into_inner()
        } else {
            r
        };
        Some(TipTarget {
            centre_world_m: c,
            rot_world: Some(r),
        })
    });
    let opts = SolveOptions::default();
    let r = solve(&scene, &targets, &palm, &q, &opts);
    assert!(!r.converged(opts.tolerance_m * 10.0), "{r:?}");
}

fn demo_slips(palm: PalmMotion) -> Vec<FingerSlip> {
    let scene = Scene::demo();
    let mut options = PlanOptions::default();
    options.local.palm = Some(palm);
    let out = plan_scene(&scene, &options, &mut |_| {}).expect("the demo scene plans");
    measure(&scene, &out.plan, &SlipOptions::default()).expect("measured")
}

/// With the palm following the object the rolling contacts slip more than they
/// travel; with the hand-arm realisation they roll: their slip is a small fraction of
/// their travel (what remains comes from the boards' linear interpolation between the
/// plan's steps, which the solve makes exact at), and their fingertips turn against
/// the object as rolling on it needs.
#[test]
fn the_coordinated_demo_plan_rolls_where_following_the_object_slides() {
    let follow = demo_slips(PalmMotion::FollowObject);
    let coordinated = demo_slips(PalmMotion::Coordinated);
    for (a, b) in follow.iter().zip(&coordinated) {
        println!("follow-object {a:?}\ncoordinated   {b:?}");
        assert!(a.rolling.slip_m > 1.5 * a.rolling.travel_m, "{a:?}");
        assert!(b.rolling.slip_m < 0.1 * b.rolling.travel_m, "{b:?}");
        assert!(b.rolling.slip_m < 0.05 * a.rolling.slip_m, "{a:?} {b:?}");
        assert!(b.rolling.tip_rotation_rad > 2.0 * a.rolling.tip_rotation_rad);
        // The contacts stay on the surface either way.
        assert!(b.rolling.gap_max_m.max(b.sliding.gap_max_m) < 1e-4, "{b:?}");
    }
}

/// The figures of PLANNER.md, "Hand-arm realisation": every example scene planned with
/// the palm following the object and with the realisation, the rolling contacts' slip
/// and travel measured from the plans' joints, and the planning time.
/// `cargo test --release -p planner --test coordinated -- --ignored --nocapture`
#[test]
#[ignore = "figures; run on request in release"]
fn example_scene_figures() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    for name in [
        "sphere-rotate",
        "box-lift",
        "cylinder-turn",
        "ellipsoid-regrasp",
        "polyhedron",
        "sphere-turn-120",
        "sphere-tilt",
        "cylinder-tilt",
    ] {
        let path = std::path::PathBuf::from(format!("{dir}/{name}.toml"));
        let scene = Scene::load(&path).expect("an example scene");
        for palm in [PalmMotion::FollowObject, PalmMotion::Coordinated] {
            let mut options = PlanOptions::default();
            options.local.palm = Some(palm);
            let t = std::time::Instant::now();
            let out = match plan_scene(&scene, &options, &mut |_| {}) {
                Ok(out) => out,
                Err(e) => {
                    println!("| {name} | {palm:?} | refused: {e} | | | |");
                    continue;
                }
            };
            let time_s = t.elapsed().as_secs_f64();
            let slips = measure(&scene, &out.plan, &SlipOptions::default()).expect("measured");
            let slip: f64 = slips.iter().map(|s| s.rolling.slip_m).sum();
            let travel: f64 = slips.iter().map(|s| s.rolling.travel_m).sum();
            println!(
                "| {name} | {palm:?} | {:.3} | {:.2} mm | {:.2} mm | {time_s:.2} s |",
                out.diagnostics.energy_total,
                slip * 1e3,
                travel * 1e3
            );
        }
    }
}

/// The sliding finger slides the way the plan says: over the last quarter of every
/// interval, the slip velocity measured from the plan's joints points along the planned
/// sliding velocity of that interval's end (the diagnostics' `sliding_velocity_obj_m_s`,
/// from V), on the demo and the tilt scenes; the diagnostics report the same figures.
#[test]
fn sliding_contacts_slip_along_the_planned_direction() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    for name in ["sphere-rotate", "sphere-tilt", "cylinder-tilt"] {
        let scene = Scene::load(std::path::Path::new(&format!("{dir}/{name}.toml"))).unwrap();
        let out = plan_scene(&scene, &PlanOptions::default(), &mut |_| {}).expect("plans");
        let ivs = &out.diagnostics.intervals;
        let slides = planned_slides(ivs);
        // One slide per interval: every interval has its sliding finger, and only it.
        assert_eq!(slides.len(), ivs.len(), "{name}");
        for (sl, iv) in slides.iter().zip(ivs) {
            assert_eq!(Some(sl.finger), iv.sliding_finger, "{name}");
        }
        let a = slide_agreement(&scene, &out.plan, &slides).expect("slides");
        println!(
            "{name}: {} samples, angle between measured slip and planned sliding velocity at most {:.1} deg, speed / planned {:.3} .. {:.3}",
            a.samples, a.max_angle_deg, a.speed_ratio_min, a.speed_ratio_max
        );
        assert_eq!(out.diagnostics.sliding, Some(a));
        assert_eq!(a.samples, 10 * slides.len());
        // Measured: within 1.5 deg; the speed 1.2 to 1.4 times the planned one, because
        // the sliding fingertip's orientation is left to its joints (section 5) and its
        // turning relative to the object adds to the slip of its material point.
        assert!(a.max_angle_deg < 5.0, "{name}: {a:?}");
        assert!(
            a.speed_ratio_min > 0.7 && a.speed_ratio_max < 1.7,
            "{name}: {a:?}"
        );
    }
}
