//! The planned demo scene end to end: a plan the hardware can execute.

use nalgebra::{Quaternion, UnitQuaternion};
use planner::diagnostics::{self, PoseRecord};
use planner::geometry::Vec3;
use planner::geometry::pose::rotation_angle;
use planner::global;
use planner::global::SceneSpace;
use planner::mechanics::collision::ARM_BRANCH_JUMP_RAD;
use planner::mechanics::collision::{CollisionModel, HandConfig};
use planner::pipeline::{self, PlanError, PlanOptions, plan_scene};
use planner::report;
use planner::scene::Scene;
use protocol::plan::{NO_SLIDING_FINGER, Plan};
use robot_model::Pose;

fn pose_of(p: &protocol::plan::Pose) -> Pose {
    let q = p.quat_wxyz.map(|x| x as f64);
    let r = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    Pose::new(
        *r.to_rotation_matrix().matrix(),
        Vec3::new(p.pos_m[0] as f64, p.pos_m[1] as f64, p.pos_m[2] as f64),
    )
}

#[test]
fn demo_plan_is_executable() {
    let scene = Scene::demo();
    let mut events = Vec::new();
    let out = plan_scene(&scene, &PlanOptions::default(), &mut |p| events.push(p)).unwrap();
    let plan = &out.plan;
    let d = &out.diagnostics;
    assert!(!events.is_empty());
    assert_eq!(plan.header.step_count as usize, plan.steps.len());
    let n = d.intervals_per_segment;
    assert_eq!(d.intervals.len(), n * d.segments.len());
    let model = CollisionModel::new(&scene);
    let used: Vec<usize> = scene.contacts.iter().map(|c| c.finger).collect();
    for (si, step) in plan.steps.iter().enumerate() {
        // One finger slides in every interval (the first step is the initial grasp).
        if si == 0 {
            assert_eq!(step.sliding_finger, NO_SLIDING_FINGER);
        } else {
            assert!(used.contains(&(step.sliding_finger as usize)), "step {si}");
        }
        // Fingertip targets are reachable and the joint targets realise them.
        let mut fq = [None; 3];
        for &f in &used {
            let tip = step.fingertip_palm_m[f].map(|x| x as f64);
            let tip = Vec3::from(tip);
            assert!(scene.hand.ik_palm(f, &tip).is_ok(), "step {si} finger {f}");
            let q = step.finger_joints_rad[f].map(|x| x as f64);
            let fk = scene.hand.tip_palm_m(f, &q).unwrap();
            assert!(
                (fk - tip).norm() < 1e-4,
                "step {si} finger {f}: {}",
                (fk - tip).norm()
            );
            fq[f] = Some(q);
        }
        // Arm joints place the palm; no collisions with that palm and those fingers.
        let q_arm = step.arm_joints_rad.map(|x| x as f64);
        let palm = scene.arm_base_world.compose(&scene.arm.fk(&q_arm));
        let obj = pose_of(&step.object_pose_world);
        let hand = HandConfig {
            palm_world: palm,
            finger_q_rad: fq,
            arm_q_rad: Some(q_arm),
        };
        let coll = model.check(&scene, &obj, &hand);
        assert!(coll.is_empty(), "step {si}: {coll:?}");
        // The fingertips touch the object: |tip - object surface| = tip radius.
        for &f in &used {
            let tip_w = palm.transform_point(&scene.hand.tip_palm_m(f, &fq[f].unwrap()).unwrap());
            let sd = scene
                .object
                .shape
                .signed_distance(&obj.inverse().transform_point(&tip_w));
            assert!(
                (sd - scene.tip_radius_m()).abs() < 2e-4,
                "step {si} finger {f}: {sd}"
            );
        }
    }
    // Forces in equilibrium within tolerance and inside the friction cone.
    let mu = scene.friction.finger_object;
    for iv in &d.intervals {
        assert!(iv.admissible);
        let mut r = iv.load_wrench_obj;
        for (k, f) in iv.forces_obj_n.iter().enumerate() {
            let f = Vec3::from(*f);
            let p = Vec3::from(iv.contact_points_obj_m[k]);
            let t = p.cross(&f);
            for a in 0..3 {
                r[a] += f[a];
                r[a + 3] += t[a];
            }
            let nrm = Vec3::from(iv.normals_obj[k]);
            let fnorm = f.dot(&nrm);
            let ft = (f - nrm * fnorm).norm();
            assert!(
                fnorm >= -1e-9 && ft <= mu * fnorm + 1e-6,
                "cone: {fnorm} {ft}"
            );
        }
        let resid = r.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if resid > 1e-6 {
            eprintln!(
                "rec resid {} r {:?} iv {:?}",
                iv.equilibrium_residual, r, iv
            );
        }
        assert!(resid < 1e-6, "equilibrium residual {resid}");
        assert!(iv.sliding_finger.is_some());
    }
    // The object is at the global planner's subgoals at the segment ends.
    let g = global::plan(
        &scene.object.pose_world,
        &scene.object.goal_world,
        &SceneSpace::new(&scene),
        &global::global_options(&scene),
    )
    .unwrap();
    assert_eq!(g.subgoals.len(), d.segments.len());
    let per_segment = (plan.steps.len() - 1) / d.segments.len();
    for (s, sub) in g.subgoals.iter().enumerate() {
        let step = &plan.steps[(s + 1) * per_segment];
        let p = pose_of(&step.object_pose_world);
        assert!((p.pos_m - sub.pos_m).norm() < 1e-6, "segment {s}");
        assert!(rotation_angle(&p, sub) < 1e-5, "segment {s}");
    }
    let last = pose_of(&plan.steps.last().unwrap().object_pose_world);
    let goal = scene.object.goal_world;
    assert!((last.pos_m - goal.pos_m).norm() < 1e-6 && rotation_angle(&last, &goal) < 1e-5);
    // Time increases.
    assert!(plan.steps.windows(2).all(|w| w[1].t_s > w[0].t_s));

    // Plan files: postcard + JSON, decodable; report files.
    let dir = std::env::temp_dir().join(format!("planner-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("demo.plan");
    pipeline::write_plan(plan, &path).unwrap();
    let back = Plan::decode(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(back.steps.len(), plan.steps.len());
    let json: Plan =
        serde_json::from_slice(&std::fs::read(dir.join("demo.plan.json")).unwrap()).unwrap();
    assert_eq!(&json, plan);
    let files = report::write_report(plan, d, &dir.join("report")).unwrap();
    for f in files.all() {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(text.len() > 100, "{}", f.display());
    }
    assert!(
        std::fs::read_to_string(&files.motion_svg)
            .unwrap()
            .contains("<svg")
    );
    // The plan's measured slip, in the diagnostics and the summary: the rolling
    // contacts roll (slip a small part of their travel).
    assert_eq!(d.slip.len(), 3);
    for f in &d.slip {
        assert!(f.rolling.slip_m < 0.05 * f.rolling.travel_m, "{f:?}");
    }
    let summary = std::fs::read_to_string(&files.summary_md).unwrap();
    assert!(summary.contains("Contact slip measured from the plan's joints"));
    diagnostics::write_diagnostics(d, &dir.join("demo.diag.json")).unwrap();
    assert_eq!(
        &diagnostics::read_diagnostics(&dir.join("demo.diag.json")).unwrap(),
        d
    );
    // The CLI path: plan + JSON + diagnostics, then the report from the plan file.
    let cli = dir.join("cli.plan");
    pipeline::write_outputs(&out, &cli).unwrap();
    let files = report::report_plan_file(&cli, None).unwrap();
    assert!(files.summary_md.starts_with(dir.join("cli.plan.report")));
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .path()
            .to_string_lossy()
            .ends_with(".tmp"))
    );
    assert!(report::report_plan_file(&dir.join("missing.plan"), None).is_err());
    // PLANNER_REPORT_DIR keeps a copy of the report for a look.
    if let Some(keep) = std::env::var_os("PLANNER_REPORT_DIR") {
        report::write_report(plan, d, std::path::Path::new(&keep)).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn goal_inside_the_table_is_an_infeasible_task() {
    let text = planner::scene::DEMO_SCENE.replace(
        "goal = { position_m = [0.5, 0.1, 0.42]",
        "goal = { position_m = [0.5, 0.1, 0.21]",
    );
    let scene = Scene::parse("goal-in-table.toml", &text).unwrap();
    let err = plan_scene(&scene, &PlanOptions::default(), &mut |_| {}).unwrap_err();
    assert!(matches!(err, PlanError::InfeasibleTask(_)), "{err}");
}

#[test]
fn the_arm_starts_on_a_branch_that_follows_the_task() {
    // A downward palm at (0.45, -0.02, 0.498) m: the IK solution nearest zero there is an
    // over-the-shoulder pose with joint 1 at 2.758 rad, 35 mrad from its limit, and the
    // goal 0.1 m towards +y would turn joint 1 past it.
    let text = planner::scene::DEMO_SCENE
        .replace(
            "pose = { position_m = [0.5, 0.1, 0.42], rpy_deg = [0.0, 0.0, 0.0] }",
            "pose = { position_m = [0.45, -0.02, 0.418], rpy_deg = [0.0, 0.0, 0.0] }",
        )
        .replace(
            "goal = { position_m = [0.5, 0.1, 0.42], rpy_deg = [0.0, 0.0, 30.0] }",
            "goal = { position_m = [0.45, 0.08, 0.418], rpy_deg = [0.0, 0.0, 0.0] }",
        )
        .replace(
            "palm = { position_m = [0.5, 0.1, 0.5]",
            "palm = { position_m = [0.45, -0.02, 0.498]",
        );
    let scene = Scene::parse("branch.toml", &text).unwrap();
    let arm = &scene.arm;
    let tool = scene.arm_base_world.inverse().compose(&scene.palm_world);
    let sols = arm.ik(&tool, 0.0).unwrap();
    let norm = |q: &[f64; 6]| q.iter().map(|x| x * x).sum::<f64>();
    let nearest_zero = sols
        .iter()
        .map(|s| s.q_rad)
        .min_by(|a, b| norm(a).total_cmp(&norm(b)))
        .unwrap();
    assert!(
        arm.q_max_rad[0] - nearest_zero[0] < 0.04,
        "{nearest_zero:?}"
    );
    // The scene starts elsewhere, on a branch with room.
    assert!(scene.arm_q_rad[0].abs() < 1.0, "{:?}", scene.arm_q_rad);
    assert!((arm.fk(&scene.arm_q_rad).pos_m - tool.pos_m).norm() < 1e-9);
    let out = plan_scene(&scene, &PlanOptions::default(), &mut |_| {}).expect("plans");
    let mut margin = f64::INFINITY;
    for (k, pair) in out.plan.steps.windows(2).enumerate() {
        let q = pair[1].arm_joints_rad.map(f64::from);
        margin = margin.min(arm.limit_margin_rad(&q));
        for (j, (now, before)) in q.iter().zip(pair[0].arm_joints_rad).enumerate() {
            let d = (now - f64::from(before)).abs();
            assert!(
                d <= ARM_BRANCH_JUMP_RAD,
                "step {k}: joint {} moves {d}",
                j + 1
            );
        }
    }
    // Joint 1 stays far inside its limits (it moves from 0.30 to 0.51 rad).
    let q1 = out
        .plan
        .steps
        .iter()
        .map(|s| f64::from(s.arm_joints_rad[0]));
    let (lo, hi) = q1.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    println!("joint 1 from {lo:.3} to {hi:.3} rad, smallest limit margin {margin:.3} rad");
    assert!(lo > arm.q_min_rad[0] + 1.0 && hi < arm.q_max_rad[0] - 1.0);
    assert!(margin > 0.1, "{margin}");
}

/// The global free space keeps the arm on its start branch and 5 deg from its
/// singularities: tilting the demo ball (and the palm carried with it) until the
/// wrist's q5 nears 0 leaves the free space, with the reason (the same pose's IK,
/// computed here with robot-model alone, is that close to singular), and so do tilts
/// that only another branch reaches.
#[test]
fn the_free_space_keeps_the_arm_away_from_its_singularities() {
    let scene = Scene::demo();
    let space = SceneSpace::new(&scene);
    let start_margin = scene.arm.singularity_margin_rad(&scene.arm_q_rad);
    assert!(start_margin > 0.25, "{start_margin}");
    let tilted = |ax_deg: f64, ay_deg: f64| {
        let r =
            nalgebra::Rotation3::from_euler_angles(ax_deg.to_radians(), ay_deg.to_radians(), 0.0);
        let mut pose = scene.object.pose_world;
        pose.rot = *r.matrix() * pose.rot;
        pose
    };
    let mut found = None;
    let mut off_branch = None;
    for ax in -20..=20 {
        for ay in -30..=0 {
            let pose = tilted(ax as f64, ay as f64);
            match space.blocked(&pose) {
                Some(why) if why.contains("from a singular configuration") => {
                    found.get_or_insert((pose, why));
                }
                Some(why) if why.contains("not reachable on its start branch") => {
                    off_branch.get_or_insert(why);
                }
                _ => {}
            }
        }
    }
    // Farther on, the start branch (its wrist flipped) leaves joint 4's or 6's range:
    // the free space ends there rather than letting the arm change branch.
    let off_branch = off_branch.expect("the start branch ends");
    println!("{off_branch}");
    let (pose, why) = found.expect("a tilt that brings the wrist near q5 = 0");
    println!("{why}");
    let palm = space.palm_at(&pose);
    let tool = scene.arm_base_world.inverse().compose(&palm);
    let sols = scene.arm.ik(&tool, scene.arm_q_rad[3]).expect("reachable");
    let nearest = sols
        .iter()
        .map(|s| s.q_rad)
        .min_by(|a, b| {
            let d = |q: &[f64; 6]| {
                (0..6)
                    .map(|i| (q[i] - scene.arm_q_rad[i]).abs())
                    .fold(0.0, f64::max)
            };
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    assert!(
        nearest[4].abs() < 5f64.to_radians() + 1e-9,
        "q5 = {}",
        nearest[4]
    );
}

#[test]
fn a_table_through_the_arms_column_is_refused_naming_the_link() {
    // The demo's table stretched back over the arm's base: the column (radius 8 cm
    // about the base's z axis) stands in it, hand and object stay clear of it.
    let text = planner::scene::DEMO_SCENE.replace(
        "pose = { position_m = [0.5, 0.1, 0.2], rpy_deg = [0.0, 0.0, 0.0] }\nhalf_extents_m = [0.3, 0.3]",
        "pose = { position_m = [0.3, 0.1, 0.2], rpy_deg = [0.0, 0.0, 0.0] }\nhalf_extents_m = [0.5, 0.3]",
    );
    assert_ne!(text, planner::scene::DEMO_SCENE);
    let scene = Scene::parse("table-over-base.toml", &text).unwrap();
    let err = plan_scene(&scene, &PlanOptions::default(), &mut |_| {}).unwrap_err();
    let message = err.to_string();
    assert!(matches!(err, PlanError::InfeasibleTask(_)), "{message}");
    assert!(
        message.contains("the start pose is not free: ArmLink { link: 1 } collides with Table"),
        "{message}"
    );
}

#[test]
fn frictionless_grasp_that_cannot_hold_is_an_infeasible_task() {
    // Contacts on the equator of a frictionless ball cannot carry its weight.
    let text = planner::scene::DEMO_SCENE
        .replace("finger_object = 0.6", "finger_object = 0.0")
        .replace("-0.010261]", "0.0]")
        .replace("[0.028191, 0.0,", "[0.03, 0.0,")
        .replace("[-0.014095, -0.024414,", "[-0.015, -0.0259808,")
        .replace("[-0.014095, 0.024414,", "[-0.015, 0.0259808,");
    let scene = Scene::parse("frictionless.toml", &text).unwrap();
    let err = plan_scene(&scene, &PlanOptions::default(), &mut |_| {}).unwrap_err();
    assert!(matches!(err, PlanError::InfeasibleTask(_)), "{err}");
}

#[test]
fn a_hand_too_weak_to_hold_the_object_is_an_infeasible_task() {
    // 2 mN m per joint cannot press hard enough to carry 0.1 kg by friction.
    let mut options = PlanOptions::default();
    options.local.finger_load.tau_max_nm = 0.002;
    let err = plan_scene(&Scene::demo(), &options, &mut |_| {}).unwrap_err();
    let PlanError::InfeasibleTask(why) = &err else {
        panic!("{err}")
    };
    assert!(why.contains("joint torque and tendon limits"), "{err}");
}

#[test]
fn a_finger_too_weak_for_the_task_is_named_in_the_refusal() {
    // The tilt needs more of finger 0 than 26 mN m per joint allow, though the initial
    // grasp holds with it (measured: 28 mN m plan, 21 mN m refuses all three fingers).
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    let scene = Scene::load(std::path::Path::new(&format!("{dir}/sphere-tilt.toml"))).unwrap();
    let mut options = PlanOptions::default();
    options.local.finger_load.tau_max_nm = 0.026;
    let err = plan_scene(&scene, &options, &mut |_| {}).unwrap_err();
    let PlanError::LocalFailure { reason, .. } = &err else {
        panic!("{err}")
    };
    assert!(
        reason.starts_with("finger 0: its joint torque and tendon limits (0.026 N m per joint"),
        "{err}"
    );
}

/// The demo's 30 deg turn in 1 s instead of 2: the wrist (joint 6) starts from rest
/// with four times the acceleration, above its 60 rad/s^2, so the plan is refused with
/// the board, step and joint, and 1.2 s is enough (measured: 1 s refused, 1.2 s plans).
#[test]
fn a_plan_too_fast_for_the_joint_limits_is_refused_naming_board_step_and_joint() {
    let scene = Scene::demo();
    let mut options = PlanOptions::default();
    options.local.segment_duration_s = Some(1.0);
    let err = plan_scene(&scene, &options, &mut |_| {}).unwrap_err();
    let PlanError::OutOfLimits { error, .. } = &err else {
        panic!("{err}")
    };
    assert_eq!(error.board.node.raw(), 0x12, "{err}");
    let topology::limits::TrajectoryError::Limit(v) = error.error else {
        panic!("{err}")
    };
    assert_eq!(v.joint, topology::limits::JointId::Arm(5), "{err}");
    assert_eq!(v.kind, protocol::messages::LimitKind::Acceleration, "{err}");
    assert!(v.value.abs() > 60.0 && v.limit == 60.0, "{err}");
    assert!(
        err.to_string()
            .contains("a longer segment duration (now 1 s)"),
        "{err}"
    );
    options.local.segment_duration_s = Some(1.2);
    let out = plan_scene(&scene, &options, &mut |_| {}).unwrap();
    assert_eq!(topology::limits::check_plan(&out.plan), Ok(()));
}

#[test]
fn a_goal_the_fingers_cannot_reach_without_the_arm_is_refused_naming_finger_and_reason() {
    // Lifted 4 cm with the palm fixed: the fingers alone would have to carry the ball
    // out of their workspace.
    let text = planner::scene::DEMO_SCENE
        .replace(
            "goal = { position_m = [0.5, 0.1, 0.42]",
            "goal = { position_m = [0.5, 0.1, 0.46]",
        )
        .replace(
            "rpy_deg = [0.0, 0.0, 30.0] }",
            "rpy_deg = [0.0, 0.0, 0.0] }",
        );
    let text = format!("{text}\n[plan]\npalm = \"fixed\"\n");
    let scene = Scene::parse("lift-fixed-palm.toml", &text).unwrap();
    assert_eq!(scene.palm_mode, planner::PalmMode::Fixed);
    let mut options = PlanOptions::default();
    options.local.budget = 60;
    options.local.max_budget = 60;
    options.local.retry_restarts = 0;
    let err = plan_scene(&scene, &options, &mut |_| {}).unwrap_err();
    let PlanError::LocalFailure {
        segment,
        t_s,
        reason,
        ..
    } = &err
    else {
        panic!("{err}")
    };
    let message = err.to_string();
    println!("{message}");
    assert_eq!(*segment, 0);
    assert!(*t_s > 0.0 && *t_s <= 2.0 + 1e-9, "{message}");
    assert!(reason.starts_with("finger "), "{message}");
    assert!(message.contains("first at t = "), "{message}");
    // The same scene with the arm moving the palm plans.
    options.local.palm = Some(planner::PalmMode::Coordinated.into());
    assert!(plan_scene(&scene, &options, &mut |_| {}).is_ok());
}

#[test]
fn the_scene_file_chooses_the_palm_mode_and_names_a_bad_one() {
    assert_eq!(Scene::demo().palm_mode, planner::PalmMode::Coordinated);
    for (name, mode) in [
        ("coordinated", planner::PalmMode::Coordinated),
        ("follow-object", planner::PalmMode::FollowObject),
        ("fixed", planner::PalmMode::Fixed),
    ] {
        let text = format!(
            "{}\n[plan]\npalm = \"{name}\"\n",
            planner::scene::DEMO_SCENE
        );
        assert_eq!(Scene::parse("s.toml", &text).unwrap().palm_mode, mode);
        assert_eq!(mode.name(), name);
    }
    let text = format!(
        "{}\n[plan]\npalm = \"wobbly\"\n",
        planner::scene::DEMO_SCENE
    );
    let err = Scene::parse("bad-palm.toml", &text)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("bad-palm.toml:"), "{err}");
    assert!(
        err.contains("wobbly") && err.contains("follow-object"),
        "{err}"
    );
}

#[test]
fn the_scene_file_sets_the_check_spacing_and_names_a_bad_one() {
    let demo = Scene::demo().check_spacing;
    assert_eq!(demo.distance_m, 0.005);
    assert!((demo.angle_rad - 3f64.to_radians()).abs() < 1e-15);
    let with = |extra: &str| format!("{}\n[plan]\n{extra}\n", planner::scene::DEMO_SCENE);
    let s = Scene::parse(
        "s.toml",
        &with("check_spacing_m = 0.002\ncheck_spacing_deg = 1.5"),
    )
    .unwrap();
    assert_eq!(s.check_spacing.distance_m, 0.002);
    assert!((s.check_spacing.angle_rad - 1.5f64.to_radians()).abs() < 1e-15);
    for (extra, field) in [
        ("check_spacing_m = 0.0", "plan.check_spacing_m"),
        ("check_spacing_m = nan", "plan.check_spacing_m"),
        ("check_spacing_deg = 45.0", "plan.check_spacing_deg"),
    ] {
        let err = Scene::parse("bad.toml", &with(extra))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("bad.toml:") && err.contains(field),
            "{extra}: {err}"
        );
    }
}

/// `[plan] segment_duration_s` paces the plan unless the options set a duration; bad
/// values are named.
#[test]
fn the_scene_file_sets_the_segment_duration_the_options_override_it() {
    let with = |extra: &str| format!("{}\n[plan]\n{extra}\n", planner::scene::DEMO_SCENE);
    assert_eq!(Scene::demo().segment_duration_s, None);
    let scene = Scene::parse("s.toml", &with("segment_duration_s = 1.2")).unwrap();
    assert_eq!(scene.segment_duration_s, Some(1.2));
    let options = PlanOptions::default();
    let out = plan_scene(&scene, &options, &mut |_| {}).unwrap();
    let segments = out.diagnostics.segments.len() as f64;
    let last = out.plan.steps.last().unwrap().t_s;
    assert!((f64::from(last) - 1.2 * segments).abs() < 1e-5, "{last}");
    // Planned in 1 s by the options, the demo's wrist is too fast (see above).
    let mut faster = options.clone();
    faster.local.segment_duration_s = Some(1.0);
    let err = plan_scene(&scene, &faster, &mut |_| {}).unwrap_err();
    assert!(
        matches!(err, PlanError::OutOfLimits { segment_duration_s, .. } if segment_duration_s == 1.0),
        "{err}"
    );
    for extra in [
        "segment_duration_s = 0.0",
        "segment_duration_s = 100.0",
        "segment_duration_s = nan",
    ] {
        let err = Scene::parse("bad.toml", &with(extra))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("bad.toml:") && err.contains("plan.segment_duration_s"),
            "{extra}: {err}"
        );
    }
}

/// x-y extent `(min x, max x, min y, max y)` of a polygon.
fn extent(poly: &[(f64, f64)]) -> [f64; 4] {
    poly.iter().fold(
        [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ],
        |e, p| [e[0].min(p.0), e[1].max(p.0), e[2].min(p.1), e[3].max(p.1)],
    )
}

#[test]
fn motion_figure_outline_is_the_projected_shape() {
    use planner::geometry::Shape;
    let close = |a: [f64; 4], b: [f64; 4]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9);
    // Rounded box 60 x 40 x 20 mm, edge radius 5 mm, turned 30 degrees about z, centre
    // (0.1, 0.2, 0.3). Half width along world x: (hx - r) cos 30 + (hy - r) sin 30 + r.
    let boxed = Shape::RoundedBox {
        half_extents_m: [0.03, 0.02, 0.01],
        edge_radius_m: 0.005,
    };
    let a = 30f64.to_radians();
    let q = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
    let poly = report::projected_outline(
        &boxed.outline_samples(),
        &PoseRecord {
            pos_m: [0.1, 0.2, 0.3],
            quat_wxyz: q,
        },
    );
    let wx = 0.025 * a.cos() + 0.015 * a.sin() + 0.005;
    let wy = 0.025 * a.sin() + 0.015 * a.cos() + 0.005;
    assert!(close(
        extent(&poly),
        [0.1 - wx, 0.1 + wx, 0.2 - wy, 0.2 + wy]
    ));
    assert_eq!(poly.first(), poly.last(), "closed");
    // Counter-clockwise (positive shoelace area), and smaller than the bounding box of
    // the extent (the corners are cut: a rotated rectangle, not its axis-aligned box).
    let area: f64 = poly
        .windows(2)
        .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
        .sum::<f64>()
        / 2.0;
    let rect = 4.0 * (0.025 * 0.015) + 2.0 * 0.005 * 2.0 * (0.025 + 0.015);
    let rounded = rect + std::f64::consts::PI * 0.005 * 0.005;
    assert!(
        area > 0.0 && (area - rounded).abs() < 0.01 * rounded,
        "area {area}"
    );
    // A cylinder (r 25 mm, half height 30 mm) lying on its side (90 degrees about x): a
    // 50 x 60 mm rectangle.
    let cyl = Shape::Cylinder {
        radius_m: 0.025,
        half_height_m: 0.03,
    };
    let b = 90f64.to_radians();
    let q = [(b / 2.0).cos(), (b / 2.0).sin(), 0.0, 0.0];
    let poly = report::projected_outline(
        &cyl.outline_samples(),
        &PoseRecord {
            pos_m: [0.0; 3],
            quat_wxyz: q,
        },
    );
    assert!(close(extent(&poly), [-0.025, 0.025, -0.03, 0.03]));
    // A tetrahedron's outline from above is the triangle of its base.
    let tet = planner::geometry::Polyhedron::from_vertices(vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.04, 0.0, 0.0),
        Vec3::new(0.0, 0.03, 0.0),
        Vec3::new(0.01, 0.01, 0.02),
    ])
    .unwrap();
    let poly = report::projected_outline(
        &Shape::Polyhedron(tet).outline_samples(),
        &PoseRecord {
            pos_m: [0.0; 3],
            quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        },
    );
    assert_eq!(poly, vec![(0.0, 0.0), (0.04, 0.0), (0.0, 0.03), (0.0, 0.0)]);
}
