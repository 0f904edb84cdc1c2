//! The bulk sessions, sender against receiver, with lost and corrupted requests.

use super::*;
use crate::crc::CRC32;
use crate::messages::{BulkStage, BulkTarget, NackReason};

fn accept(_: &[u8]) -> Result<(), NackReason> {
    Ok(())
}

fn run(
    content: &[u8],
    rx: &mut BulkReceiver<'_>,
    lose_every: usize,
) -> Result<BulkStats, BulkError> {
    let mut tx = BulkSender::new(BulkTarget::Plan, content, 100)?.with_retry(10, 5);
    run_in_process(&mut tx, |req| rx.handle(req), lose_every, 100_000)
}

#[test]
fn upload_commits_and_survives_lost_acks() {
    let (mut a, mut b) = ([0u8; 1000], [0u8; 1000]);
    let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
    let content: Vec<u8> = (0..777u32).map(|i| (i * 31) as u8).collect();
    run(&content, &mut rx, 0).unwrap();
    assert_eq!(rx.current(), Some(&content[..]));
    let second: Vec<u8> = (0..555u32).map(|i| (i * 7) as u8).collect();
    let stats = run(&second, &mut rx, 3).unwrap();
    assert!(stats.retries > 0);
    assert_eq!(rx.current(), Some(&second[..]));
}

/// Drive a sender against a scripted node until it finishes or gives up.
fn against(node: impl Fn(&BulkRequest<'_>) -> BulkResponse) -> (Result<(), BulkError>, u32) {
    let content = [7u8; 300];
    let mut tx = BulkSender::new(BulkTarget::Plan, &content, 100)
        .unwrap()
        .with_retry(10, 5);
    for t in 0..100_000 {
        let step = match tx.poll_request(t) {
            Ok(Some(req)) => tx.on_response(node(&req)),
            Ok(None) if tx.is_done() => return (Ok(()), tx.stats().requests),
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        };
        if let Err(e) = step {
            return (Err(e), tx.stats().requests);
        }
    }
    panic!("the sender neither finished nor gave up");
}

#[test]
fn a_node_that_acks_without_progress_exhausts_the_retries() {
    let (result, requests) = against(|req| match req {
        BulkRequest::Begin { .. } => BulkResponse::Ack {
            stage: BulkStage::Begun,
            next_offset: 0,
        },
        _ => BulkResponse::Ack {
            stage: BulkStage::Receiving,
            next_offset: 0,
        },
    });
    assert_eq!(result, Err(BulkError::RetriesExhausted));
    // Begin, then the first chunk and its 5 retransmissions.
    assert_eq!(requests, 1 + 1 + 5);
}

#[test]
fn a_commit_that_always_fails_gives_up_after_the_restart_limit() {
    let (result, requests) = against(|req| match req {
        BulkRequest::Begin { .. } => BulkResponse::Ack {
            stage: BulkStage::Begun,
            next_offset: 0,
        },
        BulkRequest::Chunk { offset, data } => BulkResponse::Ack {
            stage: BulkStage::Receiving,
            next_offset: offset + data.len() as u32,
        },
        BulkRequest::Commit => BulkResponse::Nack {
            reason: NackReason::CrcMismatch,
            next_offset: 0,
        },
        BulkRequest::Activate | BulkRequest::Abort => unreachable!(),
    });
    assert_eq!(result, Err(BulkError::RetriesExhausted));
    // Each attempt is Begin + 3 chunks + Commit; the fourth failed commit gives up.
    assert_eq!(requests, (MAX_RESTARTS + 1) * 5);
}

#[test]
fn corrupted_upload_keeps_previous_content() {
    let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
    let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
    let first = [1u8; 40];
    run(&first, &mut rx, 0).unwrap();
    // Begin announces a CRC that the content does not have.
    let r = rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 4,
        crc32: 0,
    });
    assert!(matches!(
        r,
        BulkResponse::Ack {
            stage: BulkStage::Begun,
            ..
        }
    ));
    rx.handle(&BulkRequest::Chunk {
        offset: 0,
        data: &[9, 9, 9, 9],
    });
    let r = rx.handle(&BulkRequest::Commit);
    assert_eq!(
        r,
        BulkResponse::Nack {
            reason: NackReason::CrcMismatch,
            next_offset: 0
        }
    );
    assert_eq!(rx.current(), Some(&first[..]));
    // Truncated: commit before all bytes.
    let crc = CRC32.checksum(&[5, 5, 5, 5]);
    rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 4,
        crc32: crc,
    });
    rx.handle(&BulkRequest::Chunk {
        offset: 0,
        data: &[5, 5],
    });
    let r = rx.handle(&BulkRequest::Commit);
    assert_eq!(
        r,
        BulkResponse::Nack {
            reason: NackReason::Incomplete,
            next_offset: 2
        }
    );
    assert_eq!(rx.current(), Some(&first[..]));
    // The incomplete transfer stays open (the sender may continue from 2): another
    // Begin is refused until it is aborted.
    let r = rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 3,
        crc32: 0,
    });
    assert!(matches!(
        r,
        BulkResponse::Nack {
            reason: NackReason::Busy,
            ..
        }
    ));
    rx.handle(&BulkRequest::Abort);
    // Too large, wrong target, chunk past the end.
    let r = rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 65,
        crc32: 0,
    });
    assert!(matches!(
        r,
        BulkResponse::Nack {
            reason: NackReason::TooLarge,
            ..
        }
    ));
    let r = rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Firmware,
        total_len: 4,
        crc32: 0,
    });
    assert!(matches!(
        r,
        BulkResponse::Nack {
            reason: NackReason::BadTarget,
            ..
        }
    ));
    assert_eq!(rx.current(), Some(&first[..]));
}

/// The answers that are the RAM receiver's own: a chunk that neither continues
/// the content nor fits it is `Overrun`, and a repeated commit is acked with
/// offset 0.
#[test]
fn the_ram_receiver_checks_the_length_first_and_acks_a_repeated_commit_at_zero() {
    let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
    let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
    let content = [3u8; 10];
    rx.handle(&BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: 10,
        crc32: CRC32.checksum(&content),
    });
    rx.handle(&BulkRequest::Chunk {
        offset: 0,
        data: &content[..4],
    });
    let r = rx.handle(&BulkRequest::Chunk {
        offset: 6,
        data: &[3; 8],
    });
    assert_eq!(
        r,
        BulkResponse::Nack {
            reason: NackReason::Overrun,
            next_offset: 4
        }
    );
    let r = rx.handle(&BulkRequest::Chunk {
        offset: 6,
        data: &[3; 2],
    });
    assert_eq!(
        r,
        BulkResponse::Nack {
            reason: NackReason::BadOffset,
            next_offset: 4
        }
    );
    rx.handle(&BulkRequest::Chunk {
        offset: 4,
        data: &content[4..],
    });
    let committed = BulkResponse::Ack {
        stage: BulkStage::Committed,
        next_offset: 10,
    };
    assert_eq!(rx.handle(&BulkRequest::Commit), committed);
    let repeated = BulkResponse::Ack {
        stage: BulkStage::Committed,
        next_offset: 0,
    };
    assert_eq!(rx.handle(&BulkRequest::Commit), repeated);
    assert_eq!(rx.handle(&BulkRequest::Commit), repeated);
    // Any other request in between ends the repetition.
    rx.handle(&BulkRequest::Abort);
    assert!(matches!(
        rx.handle(&BulkRequest::Commit),
        BulkResponse::Nack {
            reason: NackReason::NoTransfer,
            ..
        }
    ));
}

#[test]
fn validator_rejection_is_fatal_for_the_sender() {
    fn reject(_: &[u8]) -> Result<(), NackReason> {
        Err(NackReason::Invalid)
    }
    let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
    let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, reject);
    assert_eq!(
        run(&[1, 2, 3], &mut rx, 0),
        Err(BulkError::Rejected(NackReason::Invalid))
    );
    assert_eq!(rx.current(), None);
}

fn send_all(rx: &mut BulkReceiver<'_>, content: &[u8]) {
    let begin = BulkRequest::Begin {
        target: BulkTarget::Plan,
        total_len: content.len() as u32,
        crc32: CRC32.checksum(content),
    };
    assert!(matches!(rx.handle(&begin), BulkResponse::Ack { .. }));
    let chunk = BulkRequest::Chunk {
        offset: 0,
        data: content,
    };
    assert!(matches!(rx.handle(&chunk), BulkResponse::Ack { .. }));
}

#[test]
fn a_check_can_strip_a_trailer_and_refuse_without_touching_the_current() {
    let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
    let mut rx = BulkReceiver::new(BulkTarget::Plan, &mut a, &mut b, accept);
    send_all(&mut rx, b"payloadTRAILER");
    let r = rx.handle_with(&BulkRequest::Commit, |c| Ok(c.len() - 7));
    assert!(matches!(
        r,
        BulkResponse::Ack {
            stage: BulkStage::Committed,
            next_offset: 14
        }
    ));
    assert_eq!(rx.current(), Some(&b"payload"[..]));
    assert_eq!(rx.current_content(), Some(&b"payloadTRAILER"[..]));
    let committed = rx.committed().unwrap();
    assert_eq!((committed.len, committed.payload_len), (14, 7));
    assert_eq!(committed.crc32, crate::crc::crc32(b"payloadTRAILER"));
    // Refused by the check, or a payload length past the content: nothing changes.
    for refuse in [Err(NackReason::Replayed), Ok(99)] {
        send_all(&mut rx, b"second upload");
        let r = rx.handle_with(&BulkRequest::Commit, |_| refuse);
        let expected = refuse.err().unwrap_or(NackReason::Invalid);
        assert!(matches!(r, BulkResponse::Nack { reason, .. } if reason == expected));
        assert_eq!(rx.committed(), Some(committed));
        assert_eq!(rx.current_content(), Some(&b"payloadTRAILER"[..]));
        assert!(!rx.in_progress());
    }
}
