//! A deliberately unhealthy image for the rollback test: `flash-node`, except that
//! it never confirms a trial boot, so the board resets at the trial deadline and the
//! boot stage rolls back to the previous slot.
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, node_runtime};
use protocol::messages::NodeKind;

board_qemu::entry!(main);

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "flash-node-unhealthy",
        default_node_id: 0x11,
    });
    node_runtime::run_with_options(
        board,
        NodeKind::ArcAxes,
        node_shell::ShellOnly::default(),
        node_runtime::Options {
            confirm_trial: false,
        },
        |_, _| {},
    )
}
