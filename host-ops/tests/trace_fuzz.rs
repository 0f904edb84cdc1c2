//! The candump decoder against arbitrary input: it never panics, and every non-empty
//! line is either decoded as a frame or reported as skipped (none is lost silently).

use host_ops::trace::{Decoder, decode_log, parse_candump_line};
use proptest::prelude::*;

/// A well-formed `candump -L` line with any standard or extended id and 0..=8 bytes.
fn frame_line() -> impl Strategy<Value = String> {
    (
        0u32..2_000_000_000,
        prop_oneof![
            (0u32..0x800).prop_map(|id| format!("{id:03X}")),
            (0u32..0x2000_0000).prop_map(|id| format!("{id:08X}"))
        ],
        proptest::collection::vec(any::<u8>(), 0..=8),
        any::<bool>(),
    )
        .prop_map(|(t, id, data, remote)| {
            let body = if remote {
                "R".to_string()
            } else {
                data.iter().map(|b| format!("{b:02X}")).collect()
            };
            format!("({t}.{:06}) can0 {id}#{body}", t % 1_000_000)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn arbitrary_bytes_are_decoded_or_skipped_line_by_line(
        lines in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..40), 0..30)
    ) {
        let lines: Vec<Vec<u8>> = lines
            .into_iter()
            .map(|l| l.into_iter().filter(|b| *b != b'\n').collect())
            .collect();
        let input = lines.join(&b'\n');
        let mut out = Vec::new();
        let (frames, bad) = decode_log(&input[..], &mut out).unwrap();
        let non_empty = lines
            .iter()
            .filter(|l| match std::str::from_utf8(l) {
                Ok(s) => !s.strip_suffix('\r').unwrap_or(s).trim().is_empty(),
                Err(_) => true,
            })
            .count();
        prop_assert_eq!(frames + bad, non_empty);
    }

    #[test]
    fn any_well_formed_frame_parses_and_decodes(lines in proptest::collection::vec(frame_line(), 1..40)) {
        let mut decoder = Decoder::default();
        for (i, line) in lines.iter().enumerate() {
            let frame = parse_candump_line(line, i + 1);
            prop_assert!(frame.is_ok(), "{line}: {frame:?}");
            let _ = decoder.decode(&frame.unwrap());
        }
    }
}
