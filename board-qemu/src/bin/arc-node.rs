//! ARC axis board image: board init, then the node runtime with the ARC application
//! driving a simulated PUMA 560 (the plant stands in for the encoders, index pulses,
//! potentiometers, brakes and the current-loop references, and follows the board's
//! time; the joints of the other ARC board are held by the plant's stand-in).
//!
//! The emergency-stop chain input is the machine's ACPI power button
//! ([`board_qemu::estop`]): every main-loop iteration copies it into the simulated
//! board's chain line, which the application reads every axis sample.
//!
//! The board drives the arm joints the system roster gives its node id
//! ([`topology::board`]); a node id that is not an ARC board of the roster (the image's
//! default, the protocol tests' ids) drives those of ARC board 1. Under single-level QEMU TCG the board keeps its 10 kHz axis rate;
//! nested in the test VM it runs with a slowed board clock (fw_cfg `opt/time_scale`).
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, node_runtime};
use firmware_arc::app::{ArcApp, ArcConfig};
use firmware_arc::drive::PUMA_NOMINAL_Q_RAD;
use firmware_arc::plant::SimBoard;
use protocol::messages::NodeKind;

board_qemu::entry!(main);

/// Most plant time simulated per main-loop iteration, us: the simulated arm pauses
/// while the emulator is descheduled instead of spending ever longer catching up.
const MAX_CATCH_UP_US: u64 = 2_000;
/// Skipped 100 us samples that count as a loop fault under emulation (real hardware
/// uses the library default of 10).
const EMULATION_OVERRUN_FAULT_SAMPLES: u32 = 500;

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "arc-node",
        default_node_id: topology::ARC_1.node.raw(),
    });
    if !node_runtime::application_enabled() {
        node_runtime::run(board, NodeKind::ArcAxes, node_shell::ShellOnly::default())
    }
    let joints = topology::board_raw(board.node_id)
        .and_then(|b| b.arm_joints())
        .unwrap_or(topology::ARC_1_JOINTS);
    // The simulated arm rests where the test puts it (fw_cfg `opt/start_pose`).
    let q0_rad = board_qemu::fw_cfg::read_start_pose().map_or(PUMA_NOMINAL_Q_RAD, |(arm, _)| arm);
    let mut hw = SimBoard::new(joints, q0_rad);
    hw.plant.mass_update_every = firmware_arc::plant::EMULATION_MASS_UPDATE_EVERY;
    hw.plant.bias_update_every = firmware_arc::plant::EMULATION_BIAS_UPDATE_EVERY;
    hw.set_time_us(board.clock.now_us());
    let mut config = ArcConfig::new(joints);
    config.foreign_q_rad = q0_rad;
    config.overrun_fault_samples = EMULATION_OVERRUN_FAULT_SAMPLES;
    let app = ArcApp::new(hw, config);
    let mut estop = board_qemu::estop::EstopButton::init();
    node_runtime::run_with(board, NodeKind::ArcAxes, app, move |app, now_us| {
        let hw = app.hw_mut();
        if now_us > hw.time_us() + MAX_CATCH_UP_US {
            hw.set_time_us(now_us - MAX_CATCH_UP_US);
        }
        if let Some(button) = &mut estop {
            hw.lines.estop_chain_closed.high = node_shell::lines::closed(button);
        }
    })
}
