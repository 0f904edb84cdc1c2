//! The fingers' load limits of the force LP against their physics: the joint torques by
//! virtual work (forward kinematics differentiated numerically) and the tendon tensions
//! by robot-model's tension distribution.

use planner::Scene;
use planner::geometry::{Pose, Vec3};
use planner::mechanics::finger_load::{FingerLoad, force_limit, joint_torques};

fn turned(w: Vec3, pos: Vec3) -> Pose {
    Pose {
        rot: nalgebra::Rotation3::new(w).into_inner(),
        pos_m: pos,
    }
}

/// Fingertip centre in world of finger `f` at `q` with the palm at `palm`.
fn tip_world(scene: &Scene, palm: &Pose, f: usize, q: &[f64; 3]) -> Vec3 {
    palm.transform_point(&scene.hand.tip_palm_m(f, q).unwrap())
}

#[test]
fn joint_torques_are_the_virtual_work_of_the_contact_force() {
    let scene = Scene::demo();
    let palm = turned(Vec3::new(0.3, -2.9, 0.2), Vec3::new(0.5, 0.1, 0.5));
    let object = turned(Vec3::new(-0.4, 0.1, 1.0), Vec3::new(0.5, 0.1, 0.4));
    let q = [0.1, 0.6, 0.7];
    let f_object = Vec3::new(0.7, -1.2, 2.0);
    let f_world = object.rot * f_object;
    for finger in 0..3 {
        let tau = joint_torques(&scene, finger, &q, &palm, &object, &f_object).unwrap();
        for k in 0..3 {
            let (mut qp, mut qm) = (q, q);
            qp[k] += 1e-6;
            qm[k] -= 1e-6;
            let d = (tip_world(&scene, &palm, finger, &qp) - tip_world(&scene, &palm, finger, &qm))
                / 2e-6;
            let work = f_world.dot(&d);
            assert!(
                (tau[k] - work).abs() < 1e-8,
                "finger {finger} joint {k}: {} vs {work}",
                tau[k]
            );
        }
    }
}

/// The limit rows accept a force iff its joint torques are within the torque limit and
/// some tendon tensions within the bounds realise them.
#[test]
fn the_limit_rows_accept_exactly_the_forces_the_finger_can_exert() {
    let scene = Scene::demo();
    let palm = turned(Vec3::new(0.1, 3.0, -0.2), Vec3::new(0.45, 0.0, 0.5));
    let object = turned(Vec3::new(0.2, 0.3, -0.1), Vec3::new(0.45, 0.0, 0.4));
    let q = [-0.05, 0.5, 0.9];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for load in [
        FingerLoad::default(),
        FingerLoad {
            tendons: false,
            ..FingerLoad::default()
        },
        FingerLoad {
            tau_max_nm: 0.2,
            ..FingerLoad::default()
        },
    ] {
        let (mut accepted, mut refused) = (0, 0);
        for finger in 0..3 {
            let limit = force_limit(&scene, &load, 1, finger, &q, &palm, &object).unwrap();
            assert_eq!(limit.contact, 1);
            for _ in 0..2000 {
                let f = Vec3::new(next(), next(), next()) * (30.0 * load.tau_max_nm);
                let tau = joint_torques(&scene, finger, &q, &palm, &object, &f).unwrap();
                let torque_ok = tau.iter().all(|t| t.abs() <= load.tau_max_nm);
                let tendons_ok =
                    !load.tendons || scene.hand.tendons().tensions(&tau.into()).is_ok();
                // Away from the boundary, where round-off could decide.
                let near = |tol: f64| limit.admits(&f, tol) != limit.admits(&f, -tol);
                if near(1e-6) {
                    continue;
                }
                let admitted = limit.admits(&f, 0.0);
                assert_eq!(
                    admitted,
                    torque_ok && tendons_ok,
                    "{load:?} finger {finger} f {f:?} tau {tau:?}"
                );
                if admitted {
                    accepted += 1;
                } else {
                    refused += 1;
                }
            }
        }
        assert!(
            accepted > 300 && refused > 300,
            "{load:?}: {accepted} accepted, {refused} refused"
        );
    }
}
