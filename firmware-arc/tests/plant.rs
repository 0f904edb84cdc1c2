//! The simulated PUMA: the sparser dynamics updates of the QEMU image
//! (`plant::EMULATION_*`) against the default plant as the reference.

use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use firmware_arc::plant::{EMULATION_BIAS_UPDATE_EVERY, EMULATION_MASS_UPDATE_EVERY, PumaPlant};

/// Both plants from rest at the nominal pose, driven by the same smooth currents that
/// swing every joint (gravity and the Coriolis terms change along the way).
fn swing(plant: &mut PumaPlant) -> Vec<[f64; 6]> {
    let mut path = Vec::new();
    for k in 1..=5_000u64 {
        let t_s = k as f64 * 1e-4;
        for j in 0..6 {
            let amp_a = 0.5 + 0.1 * j as f64;
            let w_rad_s = 6.0 + 2.0 * j as f64;
            plant.set_current_a(j, amp_a * (w_rad_s * t_s).sin());
        }
        plant.advance_to(k * 100);
        path.push(plant.q_rad);
    }
    path
}

#[test]
fn the_emulated_boards_sparser_dynamics_follow_the_full_plant() {
    let mut full = PumaPlant::new(PUMA_NOMINAL_Q_RAD);
    let mut sparse = PumaPlant::new(PUMA_NOMINAL_Q_RAD);
    sparse.mass_update_every = EMULATION_MASS_UPDATE_EVERY;
    sparse.bias_update_every = EMULATION_BIAS_UPDATE_EVERY;
    let a = swing(&mut full);
    let b = swing(&mut sparse);
    for j in 0..6 {
        let travel = a
            .iter()
            .map(|q| (q[j] - PUMA_NOMINAL_Q_RAD[j]).abs())
            .fold(0.0, f64::max);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x[j] - y[j]).abs())
            .fold(0.0, f64::max);
        assert!(
            travel > 1e-3,
            "joint {}: the swing moves it ({travel} rad)",
            j + 1
        );
        assert!(
            worst < 0.01 * travel,
            "joint {}: {worst:.2e} rad apart over {travel:.2e} rad of travel",
            j + 1
        );
    }
}
