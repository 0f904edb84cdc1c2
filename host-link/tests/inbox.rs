//! A flood of node messages does not grow the host without bound: the inbox keeps the
//! newest `INBOX_CAPACITY` messages and counts the ones it dropped.

use embedded_can::nb::Can;
use host_link::{HostLink, INBOX_CAPACITY};
use protocol::NodeId;
use protocol::id::{FrameId, MessageClass};
use protocol::transport::{Mode, Segmenter};
use virtual_can::{FaultConfig, VirtualBus, VirtualFrame};

#[test]
fn a_flood_keeps_the_newest_messages_and_counts_the_dropped() {
    let bus = VirtualBus::new(FaultConfig::NONE);
    let extra = 100;
    let total = INBOX_CAPACITY + extra;
    let mut host = HostLink::new(bus.attach_with_depth(total + 10));
    let mut flooder = bus.attach();
    let id = FrameId::new(MessageClass::Heartbeat, NodeId::new(0x11).unwrap()).id();
    for i in 0..total as u32 {
        let payload = i.to_le_bytes();
        let data = Segmenter::new(&payload, Mode::Stream)
            .unwrap()
            .poll_frame(0)
            .unwrap()
            .unwrap();
        let frame: VirtualFrame = data.to_frame(id).unwrap();
        flooder.transmit(&frame).unwrap();
        if i % 1000 == 999 {
            host.pump(u64::from(i));
        }
    }
    host.pump(total as u64);
    assert_eq!(host.stats().rx_dropped, extra as u64);
    let first = host.recv().expect("a message");
    assert_eq!(
        first.bytes,
        (extra as u32).to_le_bytes(),
        "the oldest were dropped"
    );
    let mut kept = 1;
    let mut last = first;
    while let Some(m) = host.recv() {
        kept += 1;
        last = m;
    }
    assert_eq!(kept, INBOX_CAPACITY);
    assert_eq!(last.bytes, (total as u32 - 1).to_le_bytes());
}
