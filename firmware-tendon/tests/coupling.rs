//! Coordinated mapping: four tendons drive three joints; commanding one joint must
//! move the other two by no more than the documented coupling error.

use firmware_tendon::control::{ControlParams, DriveMode, HandController};
use firmware_tendon::plant::{HandPlant, PlantParams};
use robot_model::Tendons;
use robot_model::tendon::TendonParams;

/// Documented bound: largest excursion of an uncommanded joint (plant truth) while
/// another joint of the same finger moves by 0.4 rad at up to 3 rad/s, rad.
const COUPLING_MAX_RAD: f64 = 5e-3;
/// Documented bound: steady-state error of the commanded joint 200 ms after the
/// reference arrived, rad.
const SETTLE_ERR_RAD: f64 = 3e-3;

fn run(
    ctrl: &mut HandController,
    plant: &mut HandPlant,
    t_us: &mut u64,
    ms: u32,
    mut each: impl FnMut(&HandPlant),
) {
    for _ in 0..ms {
        for f in 0..3 {
            ctrl.kinematics(f, None, None).unwrap();
        }
        ctrl.control(plant);
        *t_us += 1000;
        plant.advance_to_us(*t_us);
        each(plant);
    }
}

#[test]
fn one_joint_moves_the_others_stay() {
    let q0 = [0.0, 0.6, 0.6];
    let tendons = Tendons::new(&TendonParams::default()).unwrap();
    let n = tendons.null_vector();
    let mut worst = 0.0f64;
    for f in 0..3 {
        for j in 0..3 {
            let mut plant = HandPlant::new(PlantParams::default(), [q0; 3]).unwrap();
            let mut ctrl = HandController::new(ControlParams::default()).unwrap();
            let mut t = 0;
            run(&mut ctrl, &mut plant, &mut t, 2, |_| {});
            ctrl.set_mode(DriveMode::Track);
            run(&mut ctrl, &mut plant, &mut t, 200, |_| {});
            let q_start = plant.q_rad(f);
            let x_start = ctrl.finger(f).x_ref_m;
            let q_ref_start = ctrl.finger(f).q_ref_rad;
            let mut target = ctrl.finger(f).q_ref_rad;
            target[j] += if j == 0 { 0.3 } else { 0.4 };
            ctrl.set_joint_target(f, target);
            let mut dev = 0.0f64;
            run(&mut ctrl, &mut plant, &mut t, 400, |p| {
                let q = p.q_rad(f);
                for k in (0..3).filter(|k| *k != j) {
                    dev = dev.max((q[k] - q_start[k]).abs());
                }
            });
            worst = worst.max(dev);
            let q = plant.q_rad(f);
            assert!(
                (q[j] - target[j]).abs() < SETTLE_ERR_RAD,
                "finger {f} joint {j}: {} vs {}",
                q[j],
                target[j]
            );
            assert!(
                dev < COUPLING_MAX_RAD,
                "finger {f} joint {j}: coupling {dev} rad"
            );
            // The tendon references moved by A^T dq plus a pure pretension change
            // along the null vector n (structure matrix from robot-model).
            let q_ref_end = ctrl.finger(f).q_ref_rad;
            let dq_ref: [f64; 3] = core::array::from_fn(|k| q_ref_end[k] - q_ref_start[k]);
            let ax = tendons.excursions_m(&dq_ref);
            let x_end = ctrl.finger(f).x_ref_m;
            let resid: [f64; 4] = core::array::from_fn(|t| x_end[t] - x_start[t] - ax[t]);
            let along: f64 = (0..4).map(|t| resid[t] * n[t]).sum();
            let off: f64 = (0..4)
                .map(|t| (resid[t] - along * n[t]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                off < 20e-6,
                "finger {f} joint {j}: non-null residual {off} m"
            );
        }
    }
    println!("worst coupling {worst:.5} rad");
}
