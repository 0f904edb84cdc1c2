//! The plan's JSON says, per step, everything a validator needs: read back from the
//! written file and checked against forward kinematics of the plan's own joints, the
//! geometry of a spherical fingertip on the object, and the equilibrium and friction
//! cones of the recorded forces.

use planner::diagnostics::StepRecord;
use planner::geometry::{Mat3, Pose, Vec3};
use planner::mechanics::contact::MotionKind;
use planner::mechanics::coordinated::ACCEPT_M;
use planner::pipeline::write_outputs;
use planner::{PlanOptions, Scene, plan_scene};
use protocol::plan::{NO_SLIDING_FINGER, PlanStep};

fn v(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn pose(p: &planner::diagnostics::PoseRecord) -> Pose {
    Pose {
        rot: p.rotation().to_rotation_matrix().into_inner(),
        pos_m: v(p.pos_m),
    }
}

fn angle_rad(a: &Mat3, b: &Mat3) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) * 0.5;
    c.clamp(-1.0, 1.0).acos()
}

/// The plan file's steps and step records, as a validator reads them.
fn written(scene: &Scene, name: &str) -> (Vec<PlanStep>, Vec<StepRecord>) {
    let out = plan_scene(scene, &PlanOptions::default(), &mut |_| {}).expect("plans");
    let dir = std::env::temp_dir().join(format!("planner-step-records-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.bin"));
    write_outputs(&out, &path).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(format!("{name}.bin.json"))).unwrap())
            .unwrap();
    let steps: Vec<PlanStep> = serde_json::from_value(json["steps"].clone()).unwrap();
    let records: Vec<StepRecord> = serde_json::from_value(json["step_records"].clone()).unwrap();
    assert_eq!(
        records, out.diagnostics.steps,
        "{name}: plan JSON and diagnostics"
    );
    let _ = std::fs::remove_dir_all(&dir);
    (steps, records)
}

#[test]
fn every_step_record_agrees_with_the_plans_joints_and_holds_the_object() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenes");
    for name in ["sphere-rotate", "cylinder-tilt"] {
        let scene = Scene::load(std::path::Path::new(&format!("{dir}/{name}.toml"))).unwrap();
        let (steps, records) = written(&scene, name);
        assert_eq!(steps.len(), records.len(), "{name}: one record per step");
        let r_tip = scene.tip_radius_m();
        let mass_g_world = scene.gravity_world_m_s2 * scene.object.mass_kg;
        let (mut palm_err, mut palm_rot_err, mut tip_err) = (0.0f64, 0.0f64, 0.0f64);
        let (mut mount_err, mut eq_err) = (0.0f64, 0.0f64);
        let mut previous_mounting: Vec<Option<Mat3>> = vec![None; 3];
        for (k, (st, rec)) in steps.iter().zip(&records).enumerate() {
            let at = format!("{name}, step {k}");
            assert!((f64::from(st.t_s) - rec.t_s).abs() < 1e-5, "{at}: time");
            let obj = pose(&rec.object_world);
            let plan_obj = v(st.object_pose_world.pos_m.map(f64::from));
            assert!((plan_obj - obj.pos_m).norm() < 1e-6, "{at}: object pose");
            // The palm the arm joints put there.
            let arm = st.arm_joints_rad.map(f64::from);
            let palm_fk = scene.arm_base_world.compose(&scene.arm.fk(&arm));
            let palm = pose(&rec.palm_world);
            palm_err = palm_err.max((palm_fk.pos_m - palm.pos_m).norm());
            palm_rot_err = palm_rot_err.max(angle_rad(&palm_fk.rot, &palm.rot));
            // Gravity on the object, object frame, about its origin.
            let g_obj = obj.rot.transpose() * mass_g_world;
            let mut wrench = [g_obj, scene.object.com_m.cross(&g_obj)];
            for c in &rec.contacts {
                let p_obj = v(c.point_obj_m);
                let n_obj = v(c.normal_obj);
                let p_world = v(c.point_world_m);
                let tip = pose(&c.tip_frame_world);
                // A spherical fingertip touching the surface: the point in all three
                // frames, on the fingertip's sphere, the centre along the normal.
                assert!(
                    (obj.transform_point(&p_obj) - p_world).norm() < 1e-9,
                    "{at}"
                );
                assert!(
                    (tip.transform_point(&v(c.point_tip_m)) - p_world).norm() < 1e-9,
                    "{at}"
                );
                assert!((v(c.point_tip_m).norm() - r_tip).abs() < 1e-9, "{at}");
                assert!((n_obj.norm() - 1.0).abs() < 1e-9, "{at}");
                assert!(
                    (tip.pos_m - (p_world - obj.rot * n_obj * r_tip)).norm() < 1e-9,
                    "{at}: fingertip centre off the normal"
                );
                // The finger joints put the fingertip there from the arm's palm.
                let f = c.finger;
                let q = st.finger_joints_rad[f].map(f64::from);
                let distal = scene.hand.distal_pose(f, &palm_fk, &q).unwrap();
                tip_err = tip_err.max((distal.pos_m - tip.pos_m).norm());
                // A finger that does not slide realises the fingertip frame too: the
                // frame stays fixed on the distal link (its mounting) from step to step.
                let mounting = distal.rot.transpose() * tip.rot;
                let sliding = c.motion == MotionKind::Sliding;
                assert_eq!(
                    sliding,
                    usize::from(st.sliding_finger) == f && st.sliding_finger != NO_SLIDING_FINGER,
                    "{at}: finger {f} slides in the record iff the plan says so"
                );
                if let (false, Some(m)) = (sliding, previous_mounting[f]) {
                    mount_err = mount_err.max(angle_rad(&m, &mounting));
                }
                previous_mounting[f] = Some(mounting);
                // The force pushes into the object within its friction cone.
                let force = v(c.force_obj_n.unwrap_or_else(|| panic!("{at}: no forces")));
                let f_n = force.dot(&n_obj);
                let mu = scene.contacts.iter().find(|g| g.finger == f).unwrap().mu;
                assert!(f_n >= -1e-9, "{at}: finger {f} pulls");
                assert!(
                    (force - n_obj * f_n).norm() <= mu * f_n + 1e-9,
                    "{at}: outside the cone"
                );
                assert!(
                    (obj.rot * force - v(c.force_world_n.unwrap())).norm() < 1e-9,
                    "{at}"
                );
                wrench[0] += force;
                wrench[1] += p_obj.cross(&force);
            }
            eq_err = eq_err.max(wrench[0].norm()).max(wrench[1].norm());
            if k > 0 {
                let r = rec.realisation_residual_m.expect("coordinated");
                assert!(r <= ACCEPT_M, "{at}: residual {r}");
            }
        }
        println!(
            "{name}: {} steps; palm vs arm FK {:.2e} m, {:.2e} rad; fingertip centre vs finger FK {:.2e} m; \
             mounting drift of non-sliding fingers {:.2e} rad; equilibrium residual {:.2e}",
            steps.len(),
            palm_err,
            palm_rot_err,
            tip_err,
            mount_err,
            eq_err
        );
        assert!(
            palm_err < 1e-5 && palm_rot_err < 1e-5,
            "{name}: palm {palm_err} {palm_rot_err}"
        );
        assert!(tip_err < 2.0 * ACCEPT_M, "{name}: fingertip {tip_err}");
        assert!(
            mount_err < 2.0 * ACCEPT_M / r_tip,
            "{name}: mounting {mount_err}"
        );
        // The simplex's tolerance: measured up to 4e-6 N on weights of a few newtons.
        assert!(eq_err < 1e-4, "{name}: equilibrium {eq_err}");
    }
}
