//! Boot stage: QEMU boots it (`-kernel boot-stage`, PVH, at 1 MiB). It opens the
//! board's flash (ivshmem) as A/B slots, takes `boot_decision()` (a trial boot is
//! recorded in flash first), copies the chosen slot's ELF image into RAM (4 MiB and
//! up) and jumps to its 64-bit entry with the handoff (slot, trial). With no
//! bootable image, or one whose ELF does not load, it stays a bootloader node
//! (`NodeKind::Bootloader`, version 0.0.0) that receives an image over CAN;
//! `Activate` resets the board and the decision is taken again.
#![no_std]
#![no_main]

use board_qemu::handoff::Handoff;
use board_qemu::{Board, ImageInfo, loader, node_runtime, println};
use bootloader::{BootDecision, BootMode, IMAGE_INFO_LEN};

board_qemu::entry!(main);

unsafe extern "C" {
    /// End of this image (link.ld): applications load above it.
    static __image_end: u8;
}

const INFO: ImageInfo = ImageInfo {
    name: "boot-stage",
    default_node_id: 0x11,
};

fn main() -> ! {
    // Serial and timers only: the CAN controller stays in reset (as the power-on
    // reset left it) unless this stage runs the bootloader node, so it collects no
    // frames while the slot is verified; the application configures it.
    let (_serial, _) = board_qemu::board::init_basic();
    let clock = board_qemu::Clock;
    let node = node_runtime::checked_node_id(board_qemu::board::node_id_or(INFO.default_node_id));
    println!("boot-stage node_id=0x{:02x}", node.raw());
    let keys = node_runtime::upload_keys_or_exit();
    let Ok(mut slots) = node_runtime::open_slots(node, keys) else {
        println!("boot-stage: no usable flash");
        board_qemu::exit(3)
    };
    let t0 = clock.now_us();
    let decision = match slots.boot_decision() {
        Ok(d) => d,
        Err(e) => {
            println!("boot-stage: boot decision failed: {}", e);
            board_qemu::exit(3)
        }
    };
    println!(
        "boot-stage: state {:?} (decided in {} us)",
        slots.state(),
        clock.now_us() - t0
    );
    if let BootDecision::Boot { slot, header, mode } = decision {
        let v = header.version;
        println!(
            "boot-stage: slot {:?} v{}.{}.{} {:?}, {} bytes",
            slot, v[0], v[1], v[2], mode, header.content_len
        );
        let base = slots.layout().content_offset(slot) + IMAGE_INFO_LEN as u32;
        let len = header
            .content_len
            .saturating_sub((IMAGE_INFO_LEN + protocol::auth::TRAILER_LEN) as u32);
        let lowest = &raw const __image_end as u64;
        let planned = loader::plan(slots.flash_mut(), base, len, lowest);
        match planned {
            Ok(plan) => {
                // SAFETY: the plan keeps every segment in the load window above
                // this image, which holds nothing in use.
                let loaded = unsafe { loader::load(slots.flash_mut(), base, &plan) };
                match loaded {
                    Ok(()) => {
                        let handoff = Handoff {
                            slot,
                            trial: matches!(mode, BootMode::Trial { .. }),
                        };
                        println!(
                            "boot-stage: loaded in {} us, jump to 0x{:x}",
                            clock.now_us() - t0,
                            plan.entry
                        );
                        // SAFETY: the image was just loaded from a verified slot.
                        unsafe { loader::jump(plan.entry, handoff) }
                    }
                    Err(e) => println!("boot-stage: load failed: {:?}", e),
                }
            }
            Err(e) => println!("boot-stage: image does not load: {:?}", e),
        }
    } else {
        println!("boot-stage: no bootable image");
    }
    println!("boot-stage: waiting for an image over CAN");
    node_runtime::run_bootloader(Board::init_or_exit(INFO), slots)
}
