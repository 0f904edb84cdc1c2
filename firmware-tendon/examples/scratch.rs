use firmware_tendon::control::{ControlParams, DriveMode, HandController};
use firmware_tendon::plant::{HandPlant, PlantParams};

fn main() {
    let q0 = [[0.0, 0.5, 0.5]; 3];
    let mut plant = HandPlant::new(PlantParams::default(), q0).unwrap();
    let mut c = HandController::new(ControlParams::default()).unwrap();
    let mut t_us = 0u64;
    for k in 0..3000 {
        if k == 5 {
            c.set_mode(DriveMode::Track);
        }
        let tgt = if k > 500 { [0.2, 0.8, 0.3] } else { [0.0, 0.5, 0.5] };
        c.set_joint_target(0, tgt);
        let _ = c.kinematics(0, None);
        let _ = c.kinematics(1, None);
        let _ = c.kinematics(2, None);
        c.control(&mut plant);
        t_us += 1000;
        plant.advance_to_us(t_us);
        if k % 50 == 0 || (k > 495 && k < 700 && k % 10 == 0) {
            let fcs = c.finger(0);
            let q = plant.q_rad(0);
            println!(
                "{k:5} q=[{:.4} {:.4} {:.4}] qref=[{:.4} {:.4} {:.4}] qest=[{:.4} {:.4} {:.4}] T={:?} Test={:?} Tref={:?} i={:?}",
                q[0], q[1], q[2], fcs.q_ref_rad[0], fcs.q_ref_rad[1], fcs.q_ref_rad[2],
                fcs.q_est_rad[0], fcs.q_est_rad[1], fcs.q_est_rad[2],
                plant.tension_n(0).map(|v| (v * 10.0).round() / 10.0),
                fcs.tension_est_n.map(|v| (v * 10.0).round() / 10.0),
                fcs.tension_ref_n.map(|v| (v * 10.0).round() / 10.0),
                fcs.current_a.map(|v| (v * 100.0).round() / 100.0),
            );
        }
    }
}
