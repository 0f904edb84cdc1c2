//! The measured workload of the hand controller, shared by the criterion benchmark and
//! the instruction-count example: the controller tracking fingertip targets on small
//! circles around the start, so the IK runs every tick.

use firmware_tendon::control::{ControlParams, DriveMode, HandController};
use firmware_tendon::hw::{AnalogInput, FixedIo};
use firmware_tendon::plant::{HandPlant, PlantParams};

/// One fingertip target per finger (palm frame, m), `None` to hold.
pub type Targets = [Option<[f64; 3]>; 3];

/// The plant at rest, the controller tracking from its readings (through `FixedIo`),
/// and 1000 fingertip targets.
pub fn tracking() -> (HandPlant, HandController, FixedIo, Vec<Targets>) {
    let q0 = [[0.1, 0.6, 0.7]; 3];
    let mut plant = HandPlant::new(PlantParams::default(), q0).unwrap();
    let mut counts = [0u16; 16];
    plant.read_all(&mut counts);
    let mut io = FixedIo::new(counts);
    let mut ctrl = HandController::new(ControlParams::default()).unwrap();
    ctrl.control(&mut io);
    ctrl.set_mode(DriveMode::Track);
    ctrl.control(&mut io);
    let hand = *ctrl.hand();
    let targets = (0..1000)
        .map(|k| {
            let a = k as f64 * 0.00628;
            core::array::from_fn(|f| {
                let p = hand
                    .tip_palm_m(f, &[0.1 + 0.05 * a.sin(), 0.6 + 0.05 * a.cos(), 0.7])
                    .unwrap();
                Some([p.x, p.y, p.z])
            })
        })
        .collect();
    (plant, ctrl, io, targets)
}
