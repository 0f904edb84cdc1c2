//! Scene files: the examples load, validation errors carry file, line and field, and an
//! interval of the demo scene evaluates.

use planner::mechanics::contact::RelativeMotion;
use planner::mechanics::forces::ForceOutcome;
use planner::mechanics::interval::{IntervalOptions, Mechanics};
use planner::scene::{DEMO_SCENE, Scene};

fn examples_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes")
}

#[test]
fn example_scenes_load() {
    let mut names = Vec::new();
    for e in std::fs::read_dir(examples_dir()).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s = Scene::load(&p).unwrap_or_else(|e| panic!("{e}"));
            names.push(s.name.clone());
            // The initial grasp holds the object (paper's LP with the inscribed pyramid).
            let m = Mechanics::new(&s);
            let g = m.initial_state();
            let r = m.evaluate_interval(&g, &[], &s.object.pose_world, &IntervalOptions::default());
            assert!(r.workspace.is_empty(), "{}: {:?}", s.name, r.workspace);
            assert!(r.collisions.is_empty(), "{}: {:?}", s.name, r.collisions);
            assert!(
                matches!(r.forces, Ok(ForceOutcome::Optimal(_))),
                "{}: {:?}",
                s.name,
                r.forces
            );
        }
    }
    names.sort();
    for n in [
        "box-lift",
        "cylinder-turn",
        "ellipsoid-regrasp",
        "polyhedron",
        "sphere-rotate",
        "sphere-turn-120",
        "sphere-tilt",
        "cylinder-tilt",
        "sphere-over-wall",
        "sphere-around-post",
        "sphere-up-a-step",
    ] {
        assert!(names.iter().any(|x| x == n), "missing example {n}");
    }
}

fn err_of(text: &str) -> planner::scene::SceneError {
    let e = Scene::parse("test.toml", text).expect_err("must be rejected");
    eprintln!("{e}");
    e
}

/// Line (1-based) of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).expect("needle")]
        .matches('\n')
        .count()
        + 1
}

#[test]
fn validation_errors_name_file_line_and_field() {
    let demo = DEMO_SCENE;
    // Unknown key / wrong unit.
    let t = demo.replace("radius_m = 0.03", "radius_mm = 30");
    let e = err_of(&t);
    assert_eq!(e.file, "test.toml");
    assert_eq!(e.line, line_of(&t, "radius_mm"));
    assert!(
        e.message.contains("radius_mm") && e.message.contains("metres"),
        "{e}"
    );
    assert!(e.field.contains("object.shape"), "{e}");
    // Wrong type.
    let t = demo.replace("mass_kg = 0.1", "mass_kg = \"heavy\"");
    let e = err_of(&t);
    assert_eq!(e.line, line_of(&t, "mass_kg"), "{e}");
    // A shape that is not a table names what the scene format expects there.
    let e = err_of("name = \"x\"\n[object]\nshape = 3\n");
    assert_eq!(
        (e.line, e.column, e.field.as_str()),
        (3, 9, "object.shape"),
        "{e}"
    );
    assert_eq!(
        e.message,
        "invalid type: integer `3`, expected internally tagged enum ShapeSpec"
    );
    // Impossible mass.
    let t = demo.replace("mass_kg = 0.1", "mass_kg = -1.0");
    let e = err_of(&t);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&t, "mass_kg"), "object.mass_kg"),
        "{e}"
    );
    // Contact point not on the surface.
    let t = demo.replace(
        "point_m = [0.028191, 0.0, -0.010261]",
        "point_m = [0.02, 0.0, -0.010261]",
    );
    let e = err_of(&t);
    assert_eq!(e.line, line_of(&t, "point_m = [0.02,"), "{e}");
    assert_eq!(e.field, "grasp.contacts[0].point_m");
    assert!(e.message.contains("not on the object surface"), "{e}");
    // Unreachable by the finger: contact on the top of the ball (towards the palm is
    // fine, but the opposite side of finger 0 is behind the other fingers).
    let t = demo.replace(
        "point_m = [0.028191, 0.0, -0.010261]",
        "point_m = [-0.03, 0.0, 0.0]",
    );
    let e = err_of(&t);
    assert_eq!(e.line, line_of(&t, "point_m = [-0.03,"), "{e}");
    assert!(e.message.contains("not reachable by finger 0"), "{e}");
    // Object not in the hand workspace.
    let t = demo.replace(
        "position_m = [0.5, 0.1, 0.42], rpy_deg = [0.0, 0.0, 0.0] }",
        "position_m = [0.5, 0.1, 0.2], rpy_deg = [0.0, 0.0, 0.0] }",
    );
    let e = err_of(&t);
    assert_eq!(
        (e.line, e.field.as_str()),
        (
            line_of(&t, "pose = { position_m = [0.5, 0.1, 0.2]"),
            "object.pose"
        ),
        "{e}"
    );
    assert!(e.message.contains("not in the hand workspace"), "{e}");
    // Palm pose out of the arm's reach.
    let t = demo.replace(
        "position_m = [0.5, 0.1, 0.5]",
        "position_m = [2.5, 0.1, 0.5]",
    );
    let e = err_of(&t);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&t, "palm = "), "hand.palm"),
        "{e}"
    );
    // Finger index twice, slide out of range, syntax error.
    let t = demo.replace("finger = 2", "finger = 1");
    let e = err_of(&t);
    assert!(e.message.contains("used twice"), "{e}");
    let t = demo.replace(
        "slide_m = [0.01, 0.01, 0.01]",
        "slide_m = [0.01, 0.05, 0.01]",
    );
    let e = err_of(&t);
    assert_eq!(e.line, line_of(&t, "slide_m"), "{e}");
    let t = demo.replace("[friction]", "[friction");
    let e = err_of(&t);
    assert_eq!(e.line, line_of(&t, "[friction"), "{e}");
    // Display form.
    assert!(e.to_string().starts_with(&format!("test.toml:{}:", e.line)));
}

#[test]
fn demo_interval_rotates_the_ball() {
    let s = Scene::demo();
    let m = Mechanics::new(&s);
    let g = m.initial_state();
    // Turn 10 deg about z: the fingertips must move; they spin/roll relative to the ball.
    let mut goal = s.object.pose_world;
    goal.rot = planner::geometry::pose::rpy_rot(&[0.0, 0.0, 10.0]);
    let opts = IntervalOptions {
        palm: planner::mechanics::interval::PalmMotion::Fixed,
        ..Default::default()
    };
    let r = m.evaluate_interval(
        &g,
        &[
            RelativeMotion::SlideX(0.005),
            RelativeMotion::None,
            RelativeMotion::None,
        ],
        &goal,
        &opts,
    );
    assert_eq!(r.samples.len(), opts.samples);
    assert!(r.workspace.is_empty(), "{:?}", r.workspace);
    let moved =
        (r.samples.last().unwrap().tip_centres_world[1] - r.samples[0].tip_centres_world[1]).norm();
    assert!(
        moved > 1e-3,
        "fixed contact must be carried by the object: {moved}"
    );
    assert!(r.sum_fn().is_some(), "{:?}", r.forces);
}

#[test]
fn sliding_finger_force_follows_the_sliding_direction() {
    let s = Scene::demo();
    let m = Mechanics::new(&s);
    let g = m.initial_state();
    let opts = IntervalOptions {
        friction: planner::mechanics::forces::Friction::Cone,
        solver: planner::mechanics::forces::Solver::Clarabel,
        ..Default::default()
    };
    // Finger 0 slides along the contact-frame y axis (horizontal here): its force is on
    // the cone boundary along that direction, the other two hold the ball.
    let motion = RelativeMotion::SlideY(0.003);
    let r = m.evaluate_interval(
        &g,
        &[motion, RelativeMotion::None, RelativeMotion::None],
        &s.object.pose_world,
        &opts,
    );
    let tr = m
        .kin
        .integrate_trace(&g.contacts[0].state, motion, 1.0, 20, 4);
    let dir = tr.motion_frame_end().1;
    let Ok(ForceOutcome::Optimal(sol)) = &r.forces else {
        panic!("{:?}", r.forces);
    };
    let fr = m.kin.frame(&r.end.contacts[0].state);
    let f0 = sol.f_n[0];
    let fn0 = -f0.dot(&fr.n);
    let ft = f0 - fr.n * f0.dot(&fr.n);
    assert!(fn0 > 0.0);
    assert!(
        (ft - dir * (s.contacts[0].mu * fn0)).norm() < 1e-6 * (1.0 + fn0),
        "{ft:?} vs {dir:?}"
    );
}

#[test]
fn table_carries_the_box_before_the_lift() {
    let s = Scene::load(&examples_dir().join("box-lift.toml")).unwrap();
    let m = Mechanics::new(&s);
    let g = m.initial_state();
    let table = m.table_support_contacts(&s.object.pose_world, 5e-4);
    assert_eq!(table.len(), 4, "four bottom corners of the rounded box");
    let mut fc = m.force_contacts(&g.contacts, &[]).unwrap();
    fc.extend(table);
    let w = m.load_wrench(&s.object.pose_world, &[0.0; 6]);
    let out = planner::mechanics::forces::solve(
        &fc,
        &w,
        planner::mechanics::forces::Friction::Pyramid4,
        planner::mechanics::forces::Solver::Simplex,
    )
    .unwrap();
    let sol = out.solution().unwrap();
    // The cheapest equilibrium lets the table carry the weight, fingers idle.
    assert!(
        (sol.sum_fn - s.object.mass_kg * 9.81).abs() < 1e-9,
        "{}",
        sol.sum_fn
    );
    assert!(sol.f_n[..3].iter().all(|f| f.norm() < 1e-9));
    // Lifted by 1 mm: no table contact.
    let mut up = s.object.pose_world;
    up.pos_m.z += 1e-3;
    assert!(m.table_support_contacts(&up, 5e-4).is_empty());
}
