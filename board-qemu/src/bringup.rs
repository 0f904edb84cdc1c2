//! Bring-up application (to be replaced by `node_shell`): boot frame, 100 ms heartbeat,
//! echo, counters on serial. No control logic.
//!
//! Wire behaviour (CANopen-style, node id `n`):
//! - boot-up: id `0x700 + n`, data `[0x00]`, once after init;
//! - heartbeat: id `0x700 + n`, data `[0x05]` (operational), every 100 ms;
//! - echo: a frame on `0x600 + n` is sent back on `0x580 + n` with the same data (RTR
//!   frames are echoed as RTR with the same DLC);
//! - every second a `stats` line on serial, preceded by an `overrun` line when RX
//!   overruns happened in that second.

use crate::board::Board;
use crate::frame::CanFrame;
use crate::println;
use crate::sja1000::Error;
use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};
use heapless::Deque;

/// Heartbeat period.
pub const HEARTBEAT_PERIOD_US: u64 = 100_000;
/// Frames drained per loop iteration at most.
pub const MAX_RX_PER_ITERATION: usize = 16;
/// Stats line period.
pub const STATS_PERIOD_US: u64 = 1_000_000;

/// Runs the bring-up loop forever.
pub fn run(mut board: Board) -> ! {
    let node = u16::from(board.node_id);
    let hb_id = 0x700 + node;
    let rx_id = 0x600 + node;
    let echo_id = 0x580 + node;
    let rx_sid = StandardId::new(rx_id);
    let echo_sid = StandardId::new(echo_id);
    let mut queue: Deque<CanFrame, 32> = Deque::new();
    let mut echoed: u32 = 0;
    let mut heartbeats: u32 = 0;
    let mut queue_full: u32 = 0;
    let mut overrun_pending = false;

    if let Some(f) = CanFrame::new_standard(hb_id, &[0x00]) {
        let _ = queue.push_back(f);
    }
    println!(
        "{} up: boot frame 0x{:03x}, echo 0x{:03x} -> 0x{:03x}",
        board.info.name, hb_id, rx_id, echo_id
    );

    let mut next_hb = board.clock.now_us() + HEARTBEAT_PERIOD_US;
    let mut next_stats = board.clock.now_us() + STATS_PERIOD_US;
    loop {
        // Drain the receiver first (the QEMU SJA1000 FIFO is only 64 bytes), bounded so
        // that a continuous flood cannot starve the heartbeat.
        for _ in 0..MAX_RX_PER_ITERATION {
            match board.can.receive() {
                Ok(f) => {
                    if rx_sid.is_some_and(|sid| f.id() == Id::Standard(sid)) {
                        let reply = match (f.is_remote_frame(), echo_sid) {
                            (true, Some(sid)) => CanFrame::new_remote(sid, f.dlc()),
                            (false, Some(sid)) => CanFrame::new(sid, f.data()),
                            (_, None) => None,
                        };
                        if let Some(r) = reply {
                            if queue.push_back(r).is_err() {
                                queue_full = queue_full.wrapping_add(1);
                            } else {
                                echoed = echoed.wrapping_add(1);
                            }
                        }
                    }
                }
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(Error::Overrun)) => {
                    // Reported at most once per stats period: printing is slow and
                    // would make the overrun worse.
                    overrun_pending = true;
                }
                Err(nb::Error::Other(e)) => {
                    println!("can rx error: {:?}", e);
                    break;
                }
            }
        }
        let now = board.clock.now_us();
        if now >= next_hb {
            next_hb += HEARTBEAT_PERIOD_US;
            if next_hb <= now {
                next_hb = now + HEARTBEAT_PERIOD_US;
            }
            if let Some(f) = CanFrame::new_standard(hb_id, &[0x05]) {
                // Heartbeat goes first so a flood of echo requests cannot starve it.
                if queue.push_front(f).is_err() {
                    queue_full = queue_full.wrapping_add(1);
                } else {
                    heartbeats = heartbeats.wrapping_add(1);
                }
            }
        }
        if let Some(f) = queue.front() {
            match board.can.transmit(f) {
                Ok(_) => {
                    let _ = queue.pop_front();
                }
                Err(nb::Error::WouldBlock) => {}
                Err(nb::Error::Other(e)) => {
                    println!("can tx error: {:?}", e);
                    let _ = queue.pop_front();
                }
            }
        }
        if now >= next_stats {
            next_stats = now + STATS_PERIOD_US;
            if overrun_pending {
                overrun_pending = false;
                let c = board.can.counters();
                println!("overrun: total {}", c.rx_overruns);
            }
            let s = board.can.status();
            println!(
                "stats t_ms={} tx={} rx={} echo={} hb={} overruns={} queue_full={} txerr={} rxerr={}",
                now / 1000,
                s.tx_frames,
                s.rx_frames,
                echoed,
                heartbeats,
                s.rx_overruns,
                queue_full,
                s.tx_error_counter,
                s.rx_error_counter
            );
        }
    }
}
