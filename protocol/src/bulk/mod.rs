//! Bulk upload sessions (plans, firmware images) on top of the transport, sans-IO.
//!
//! The host's [`BulkSender`] sends `Begin { total_len, crc32 }`, then `Chunk`s in
//! order, then `Commit`, and waits for an `Ack` after each (stop and wait per chunk;
//! the transport paces the frames inside a chunk). The node's [`BulkReceiver`] writes
//! chunks into a staging slot and makes it current only when `Commit` finds the length,
//! the CRC-32 and the content check right, so a corrupted, truncated or aborted upload
//! never touches the content already stored. Retransmitted requests (after a lost
//! ack) are answered idempotently.
//!
//! The node side is one state machine, [`BulkSession`], over a [`BulkSink`] that
//! says where the bytes go and what commit verifies: [`BulkReceiver`] is the RAM
//! double buffer (plans), the bootloader's `FirmwareReceiver` the inactive flash
//! slot (firmware images).
//!
//! The content check can also strip a suffix: [`BulkReceiver::handle_with`] takes a
//! check that returns the payload length, so a signed upload (`payload || trailer`,
//! see [`crate::auth`]) is verified whole and [`BulkReceiver::current`] then gives
//! the payload alone, while [`Committed`] keeps the length and CRC-32 of the content
//! as uploaded (what the host reads back to verify its upload).

//!
//! Modules: `session` (the node's state machine and its sink), `receiver` (the RAM
//! double buffer), `sender` (the host's side).

mod receiver;
mod sender;
mod session;
#[cfg(test)]
mod tests;

#[cfg(any(test, feature = "std"))]
use crate::messages::{BulkRequest, BulkResponse};

pub use receiver::{BulkReceiver, Committed, Validator};
pub use sender::{BulkError, BulkSender, BulkStats, MAX_RESTARTS};
pub use session::{BulkSession, BulkSink};

/// Run `tx` to the end against a receiver in the same process (`node` answers each
/// request), one tick of time per poll, losing every `lose_every`-th response (0:
/// none): the upload loop of tests and simulations without a bus. Gives up with
/// [`BulkError::RetriesExhausted`] when not done after `max_ticks`.
#[cfg(any(test, feature = "std"))]
pub fn run_in_process(
    tx: &mut BulkSender<'_>,
    mut node: impl FnMut(&BulkRequest<'_>) -> BulkResponse,
    lose_every: usize,
    max_ticks: u64,
) -> Result<BulkStats, BulkError> {
    let (mut t, mut n) = (0, 0);
    while !tx.is_done() {
        t += 1;
        if t >= max_ticks {
            return Err(BulkError::RetriesExhausted);
        }
        if let Some(req) = tx.poll_request(t)? {
            n += 1;
            let resp = node(&req);
            if lose_every == 0 || n % lose_every != 0 {
                tx.on_response(resp)?;
            }
        }
    }
    Ok(tx.stats())
}
