//! A minimal integration on any SocketCAN interface, following PROTOCOL.md: discover
//! the boards from their heartbeats, read a parameter, bring one board to Operational
//! while sending Sync (the host's obligation once a board is operational), watch its
//! heartbeat, and leave it pre-operational again.
//!
//! ```text
//! cargo run -p host-link --example bring_up -- vcan0 [NODE]
//! ```
//!
//! NODE (decimal or 0x hex) defaults to the first board heard. Discovery lasts about
//! two heartbeat periods (every board sends one per period: it ends with the first
//! board's third heartbeat), so it suits boards whose clocks run slow too (the
//! emulated boards of `cargo xtask boards`). Retries: parameter reads 3 tries of 1 s
//! (as the host's tools), NMT commands 5 tries of 1 s, each confirmed by a heartbeat
//! in the state it leads to (PROTOCOL.md, "Node behaviour").

use std::collections::BTreeMap;
use std::process::ExitCode;

use host_link::client::{self, Polled, Retry};
use host_link::{Clock, HostLink};
use protocol::endpoint::NmtConfirm;
use protocol::messages::{Heartbeat, NmtCommand, NodeState, ParamId, Sync};
use protocol::{Message, MessageClass, NodeId};

/// Parameter reads: resent after 1 s, three times.
const PARAM_READ: Retry = Retry {
    tries: 3,
    timeout_us: 1_000_000,
};
/// NMT commands: resent after 1 s, five times (a board answers each with a
/// heartbeat at once; the margin is for emulated boards on a loaded host).
const NMT: Retry = Retry {
    tries: 5,
    timeout_us: 1_000_000,
};
/// The longest wait for a heartbeat, us: no board on the bus after this.
const SILENCE_US: u64 = 60_000_000;
/// Heartbeats to watch while the board is operational.
const WATCHED: u32 = 3;
/// Sync period while the board is operational, us.
const SYNC_PERIOD_US: u64 = 10_000;

fn parse_node(text: &str) -> Option<NodeId> {
    let raw = match text.strip_prefix("0x") {
        Some(hex) => u8::from_str_radix(hex, 16).ok()?,
        None => text.parse().ok()?,
    };
    NodeId::new(raw).filter(|n| !n.is_broadcast())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (iface, wanted) = match args.as_slice() {
        [iface] => (iface.clone(), None),
        [iface, node] => match parse_node(node) {
            Some(n) => (iface.clone(), Some(n)),
            None => {
                eprintln!("bring_up: NODE {node:?}: expected 1..=127, decimal or 0x hex");
                return ExitCode::from(2);
            }
        },
        _ => {
            eprintln!("usage: bring_up IFACE [NODE]");
            return ExitCode::from(2);
        }
    };
    let socket = match host_link::socket::open(&iface) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("bring_up: cannot open CAN interface {iface}: {e}");
            return ExitCode::FAILURE;
        }
    };
    host_link::socket::in_real_time(socket, |host, clock, mut idle| {
        match bring_up(host, clock, &mut idle, wanted) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("bring_up: {e}");
                ExitCode::FAILURE
            }
        }
    })
}

fn bring_up<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    wanted: Option<NodeId>,
) -> Result<(), String> {
    // Discovery: every board sends a heartbeat once per period, whatever its state, so
    // between the first board's second and third heartbeats (a whole period apart)
    // every board is heard. One period from the first heartbeat is not enough: a
    // board whose heartbeat falls just before the first board's next one can arrive
    // after it when the boards' clocks jitter (emulated boards under load do).
    let mut boards: BTreeMap<u8, Heartbeat> = BTreeMap::new();
    let mut first = None;
    let mut first_heard = 0;
    while let Some(r) = host.wait_for(clock, SILENCE_US, idle, |m| {
        m.class == MessageClass::Heartbeat
    }) {
        let first = *first.get_or_insert(r.node);
        if r.node == first {
            first_heard += 1;
            if first_heard == 3 {
                break;
            }
        }
        if let Ok(Message::Heartbeat(h)) = r.message() {
            boards.insert(r.node.raw(), h);
        }
    }
    if boards.is_empty() {
        return Err("no heartbeat heard: no board on the bus".into());
    }
    for (node, h) in &boards {
        let faults: Vec<&str> = h.faults.names().collect();
        println!(
            "board {node:#04x}: {:?}, drives {:?}, faults [{}], uploads {}",
            h.state,
            h.drive,
            faults.join(", "),
            h.trust.name()
        );
    }
    let node = match wanted {
        Some(n) if boards.contains_key(&n.raw()) => n,
        Some(n) => return Err(format!("board {:#04x} was not heard", n.raw())),
        None => NodeId::new(*boards.keys().next().expect("not empty")).expect("a node id"),
    };
    let mut x = Polled { host, clock, idle };
    let version = client::read_u32(&mut x, node, ParamId::FirmwareVersion, PARAM_READ)
        .map_err(|e| e.to_string())?
        .ok_or(format!(
            "board {:#04x} did not answer a parameter read",
            node.raw()
        ))?;
    let [_, major, minor, patch] = version.to_be_bytes();
    println!(
        "board {:#04x}: firmware {major}.{minor}.{patch}",
        node.raw()
    );

    // Operational: a latched fault refuses it; the heartbeat that answers the
    // command then still shows the faults.
    let operational = NmtConfirm {
        commands: &[NmtCommand::EnterOperational],
        reached: |h| h.state == NodeState::Operational,
    };
    if !client::nmt_until(&mut x, node, operational, NMT).map_err(|e| e.to_string())? {
        let last = x
            .host
            .take_matching(|m| m.node == node && m.class == MessageClass::Heartbeat);
        let seen = match last.as_ref().map(|r| r.message()) {
            Some(Ok(Message::Heartbeat(h))) => format!(
                "last heartbeat {:?}, drives {:?}, faults [{}]",
                h.state,
                h.drive,
                h.faults.names().collect::<Vec<_>>().join(", ")
            ),
            _ => "no heartbeat since".into(),
        };
        return Err(format!(
            "board {:#04x} did not become operational ({seen}; latched faults refuse it: clear them with ClearFaults)",
            node.raw()
        ));
    }
    // The watchdog is armed now: keep sending Sync, and watch the heartbeat. The
    // confirmation was taken out of the inbox, but heartbeats the board sent before
    // it took the command may still wait there (the link keeps what a wait did not
    // match): only heartbeats received from now on describe the new state.
    let (host, clock, idle) = (x.host, x.clock, x.idle);
    let confirmed_us = clock.now_us();
    while host
        .take_matching(|r| r.node == node && r.at_us <= confirmed_us)
        .is_some()
    {}
    let end = clock.now_us() + SILENCE_US;
    let mut tick = 0u32;
    let mut next_sync = clock.now_us();
    let mut beats = 0;
    while beats < WATCHED {
        if clock.now_us() > end {
            return Err(format!("board {:#04x} fell silent", node.raw()));
        }
        let now = clock.now_us();
        if now >= next_sync {
            tick += 1;
            host.send(NodeId::BROADCAST, &Message::Sync(Sync { tick }))
                .map_err(|e| e.to_string())?;
            next_sync = now + SYNC_PERIOD_US;
        }
        host.pump(now);
        while let Some(r) = host.recv() {
            if let (true, Ok(Message::Heartbeat(h))) = (r.node == node, r.message()) {
                beats += 1;
                if h.state != NodeState::Operational {
                    return Err(format!(
                        "board {:#04x} left operational: {:?}, faults [{}]",
                        node.raw(),
                        h.state,
                        h.faults.names().collect::<Vec<_>>().join(", ")
                    ));
                }
                println!(
                    "board {:#04x}: {:?}, drives {:?}, up {} s",
                    node.raw(),
                    h.state,
                    h.drive,
                    h.uptime_s
                );
            }
        }
        idle(now);
    }
    let mut x = Polled { host, clock, idle };
    let back = NmtConfirm {
        commands: &[NmtCommand::EnterPreOperational],
        reached: |h| h.state == NodeState::PreOperational,
    };
    if !client::nmt_until(&mut x, node, back, NMT).map_err(|e| e.to_string())? {
        return Err(format!(
            "board {:#04x} did not go back to pre-operational",
            node.raw()
        ));
    }
    println!(
        "board {:#04x}: {beats} heartbeats while operational, back to pre-operational",
        node.raw()
    );
    Ok(())
}
