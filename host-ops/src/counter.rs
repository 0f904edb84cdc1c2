//! The upload counter the host seals with. A board reports the last counter it
//! accepted (`ParamId::UploadCounter`), and the next sealed upload must carry a
//! higher one. The report comes over an unauthenticated bus, so the host does not
//! take it on trust: a counter past [`COUNTER_CEILING`] is refused instead of signed.
//! Signing `u32::MAX` (a spoofed report of `u32::MAX - 1`) would make the board refuse
//! every later upload for good; at one upload a second, a real board takes 68 years
//! to reach the ceiling.

/// The highest counter a board may plausibly report, and the highest the host signs.
pub const COUNTER_CEILING: u32 = 1 << 31;

/// Why the host will not seal with the board's counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "the board reports upload counter {reported}, past the plausible {COUNTER_CEILING}: \
     a spoofed or corrupted answer, nothing sealed"
)]
pub struct ImplausibleCounter {
    /// The counter the board reported.
    pub reported: u32,
}

/// The counter to seal the next upload with, given the board's last accepted one.
pub fn next_after(reported: u32) -> Result<u32, ImplausibleCounter> {
    if reported >= COUNTER_CEILING {
        Err(ImplausibleCounter { reported })
    } else {
        Ok(reported + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_never_signs_past_the_ceiling() {
        assert_eq!(next_after(0), Ok(1));
        assert_eq!(next_after(COUNTER_CEILING - 1), Ok(COUNTER_CEILING));
        for reported in [COUNTER_CEILING, u32::MAX - 1, u32::MAX] {
            assert_eq!(next_after(reported), Err(ImplausibleCounter { reported }));
        }
    }
}
