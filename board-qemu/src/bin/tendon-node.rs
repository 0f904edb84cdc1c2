//! Tendon node image: board init, then the application loop.
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, node_runtime};
use protocol::messages::NodeKind;

board_qemu::entry!(main);

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "tendon-node",
        default_node_id: 0x20,
    });
    // The control application arrives with the firmware crate's integration; until then
    // the node shell runs alone.
    node_runtime::run(
        board,
        NodeKind::TendonHand,
        node_shell::ShellOnly::default(),
    )
}
