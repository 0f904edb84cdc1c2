//! Tendon node image: board init, then the application loop.
#![no_std]
#![no_main]

use board_qemu::{Board, ImageInfo, bringup};

board_qemu::entry!(main);

fn main() -> ! {
    let board = Board::init_or_exit(ImageInfo {
        name: "tendon-node",
        default_node_id: 0x20,
    });
    bringup::run(board)
}
