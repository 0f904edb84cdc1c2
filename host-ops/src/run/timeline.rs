//! What happened over a run, on the plan's time axis: the bus load per sampling window
//! and every board's heartbeats, drive and execution state changes and new faults (the
//! run report's time series beside its joint, fingertip and tension paths).

use std::collections::BTreeMap;

use host_link::Received;
use protocol::Message;
use protocol::messages::Faults;
use serde::Serialize;

use super::fault::fault_list;

/// The bitrate bus loads are given at, bit/s.
pub const BUS_BITRATE_BPS: u32 = 1_000_000;

/// The bus load over one sampling window ending at a plan time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoadSample {
    /// Plan time at the window's end, s (negative before the start).
    pub t_s: f64,
    /// Load at 1 Mbit/s over the window, percent (exact stuffed frame lengths).
    pub load_percent: f64,
}

/// What a board's event says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EventKind {
    /// A heartbeat arrived.
    Heartbeat,
    /// Its drive state changed (the new state in `what`).
    Drive,
    /// It reported faults it had not reported before (their names in `what`).
    Fault,
    /// Its execution state changed (the new state in `what`).
    Exec,
}

/// Something a board reported, at the plan time the host received it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoardEvent {
    /// Plan time, s (negative before the start).
    pub t_s: f64,
    /// Node id.
    pub node: u8,
    /// What kind of event.
    pub kind: EventKind,
    /// The new state or the faults; empty for a heartbeat.
    pub what: String,
}

/// The bus load between consecutive bit-count samples (host times, `scale` host us per
/// board us), at 1 Mbit/s.
pub(super) fn bus_load_path(
    samples: &[(u64, u64)],
    scale: f64,
    plan_s: impl Fn(u64) -> f64,
) -> Vec<LoadSample> {
    samples
        .windows(2)
        .filter(|w| w[1].0 > w[0].0)
        .map(|w| {
            let board_s = (w[1].0 - w[0].0) as f64 * 1e-6 / scale;
            let bits = w[1].1.saturating_sub(w[0].1);
            LoadSample {
                t_s: plan_s(w[1].0),
                load_percent: 100.0 * protocol::bittiming::bus_time_s(bits, BUS_BITRATE_BPS)
                    / board_s,
            }
        })
        .collect()
}

/// Every board's heartbeats, drive and execution state changes and new faults.
pub(super) fn events(log: &[Received], plan_s: impl Fn(u64) -> f64) -> Vec<BoardEvent> {
    let mut drive = BTreeMap::new();
    let mut exec = BTreeMap::new();
    let mut faults: BTreeMap<u8, Faults> = BTreeMap::new();
    let mut out = Vec::new();
    for r in log {
        let node = r.node.raw();
        let mut push = |kind, what: String| {
            out.push(BoardEvent {
                t_s: plan_s(r.at_us),
                node,
                kind,
                what,
            });
        };
        match r.message() {
            Ok(Message::Heartbeat(h)) => {
                push(EventKind::Heartbeat, String::new());
                if drive.insert(node, h.drive) != Some(h.drive) {
                    push(EventKind::Drive, format!("{:?}", h.drive));
                }
                let seen = faults.entry(node).or_insert(Faults::NONE);
                let new = Faults(h.faults.0 & !seen.0);
                if new != Faults::NONE {
                    seen.insert(new);
                    push(EventKind::Fault, fault_list(new));
                }
            }
            Ok(Message::ExecStatus(st)) if exec.insert(node, st.state) != Some(st.state) => {
                push(EventKind::Exec, format!("{:?}", st.state));
            }
            _ => {}
        }
    }
    out
}
