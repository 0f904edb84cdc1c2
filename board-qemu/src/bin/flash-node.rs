//! Small application image for the flashing tests: the node shell alone, with the
//! board's firmware updates (started by the boot stage it confirms a trial boot
//! once healthy). Its kind is `ArcAxes`, like the shell-only ARC image.
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, node_runtime};
use protocol::messages::NodeKind;

board_qemu::entry!(main);

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "flash-node",
        default_node_id: 0x11,
    });
    node_runtime::run(board, NodeKind::ArcAxes, node_shell::ShellOnly::default())
}
