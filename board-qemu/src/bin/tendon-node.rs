//! Tendon hand controller image: board init, then the node runtime with the tendon
//! application driving a simulated hand (the plant stands in for the motors, tendons
//! and position pots, and follows the board's real time).
//!
//! Under single-level QEMU TCG the board keeps its 1 kHz control rate. Nested inside
//! the test VM (two levels of emulation) it cannot: the plant pauses (see
//! `MAX_CATCH_UP_US`), control frames are missed and the board reports
//! `LOOP_OVERRUN`, but it stays responsive on the bus.
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, node_runtime, println};
use firmware_tendon::app::TendonApp;
use protocol::messages::NodeKind;

board_qemu::entry!(main);

/// The board clock in the unit the tendon firmware wants.
struct BoardClock;

impl firmware_tendon::hw::Clock for BoardClock {
    fn now_ns(&mut self) -> u64 {
        board_qemu::now_us() * 1000
    }
}

/// Consecutive missed 1 ms control frames that count as a loop fault under QEMU.
const EMULATION_MISSED_FRAMES_FAULT: u32 = 50;

/// Most plant time simulated per main-loop iteration, us.
const MAX_CATCH_UP_US: u64 = 2_000;

/// Joint angles of the simulated fingers at power-up, rad.
const Q0_RAD: [[f64; 3]; 3] = [[0.0, 0.5, 0.6]; 3];

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "tendon-node",
        default_node_id: topology::HAND.node.raw(),
    });
    if !node_runtime::application_enabled() {
        node_runtime::run(
            board,
            NodeKind::TendonHand,
            node_shell::ShellOnly::default(),
        )
    }
    // The simulated hand rests where the test puts it (fw_cfg `opt/start_pose`).
    let q0_rad = board_qemu::fw_cfg::read_start_pose().map_or(Q0_RAD, |(_, fingers)| fingers);
    let app = match TendonApp::simulated(BoardClock, q0_rad, board.clock.now_us()) {
        Ok(mut app) => {
            // The emulator's host deschedules this CPU for a few milliseconds now and
            // then (measured: 4 ms stalls on a loaded 2-core host); only a stall of
            // 50 control frames is a loop fault here.
            app.executive_mut()
                .set_missed_frames_fault(EMULATION_MISSED_FRAMES_FAULT);
            app
        }
        Err(e) => {
            println!("tendon application rejected its configuration: {:?}", e);
            board_qemu::exit(3)
        }
    };
    let mut estop = board_qemu::estop::EstopButton::init();
    node_runtime::run_with(board, NodeKind::TendonHand, app, move |app, now_us| {
        let plant = app.io_mut();
        if let Some(button) = &mut estop {
            plant.lines.estop_chain_closed.high = node_shell::lines::closed(button);
        }
        // The simulated world pauses while the emulator is descheduled or too slow:
        // never simulate more than MAX_CATCH_UP_US of plant time per loop iteration,
        // or a slow host would spend ever longer catching up (and never poll the bus).
        if now_us > plant.time_us() + MAX_CATCH_UP_US {
            plant.set_time_us(now_us - MAX_CATCH_UP_US);
        }
        plant.advance_to_us(now_us)
    })
}
