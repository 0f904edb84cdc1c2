//! What the demo measured ([`DemoReport`]) and how it prints.

use std::fmt;

use host_link::UploadReport;
use protocol::bittiming::{bus_time_s, frame_bits_exact, frame_bits_worst_case};
use virtual_can::BusStats;

use super::DemoOptions;

/// Per-board result.
#[derive(Clone, Debug)]
pub struct BoardUpload {
    /// Board description.
    pub name: &'static str,
    /// Node id.
    pub node: u8,
    /// Bytes of its part of the plan (without the signature trailer).
    pub bytes: usize,
    /// Upload counters.
    pub report: UploadReport,
}

/// What planning the demo scene produced.
#[derive(Clone, Debug)]
pub struct PlanningSummary {
    /// Scene name.
    pub scene: String,
    /// Local planner segments (subgoals).
    pub segments: usize,
    /// Total energy of the local plans.
    pub energy_total: f64,
    /// Planning wall time, s.
    pub time_s: f64,
    /// Plan duration, s.
    pub duration_s: f32,
}

/// Traffic of one class group on the bus.
#[derive(Clone, Copy, Debug, Default)]
pub struct Traffic {
    /// Frames.
    pub frames: u64,
    /// Data bytes.
    pub data_bytes: u64,
    /// Exact bits (stuffing of the real frames).
    pub bits_exact: u64,
    /// Worst-case bits for the same frames' ID length and DLC.
    pub bits_worst: u64,
}

impl Traffic {
    pub(super) fn add(&mut self, id: embedded_can::Id, data: &[u8]) {
        self.frames += 1;
        self.data_bytes += data.len() as u64;
        self.bits_exact += frame_bits_exact(id, data) as u64;
        self.bits_worst +=
            frame_bits_worst_case(matches!(id, embedded_can::Id::Extended(_)), data.len()) as u64;
    }
}

/// What the demo measured.
#[derive(Clone, Debug)]
pub struct DemoReport {
    /// Options used.
    pub options: DemoOptions,
    /// Planning figures, when the scene was planned.
    pub planning: Option<PlanningSummary>,
    /// Plan steps.
    pub steps: usize,
    /// Encoded whole-plan bytes (the file; not uploaded as such).
    pub plan_bytes: usize,
    /// CRC-32 of the whole plan.
    pub crc32: u32,
    /// Bytes of all boards' parts together (what the uploads deliver).
    pub part_bytes: usize,
    /// Per-board results.
    pub boards: Vec<BoardUpload>,
    /// Host-to-node bulk frames (the plan chunks).
    pub bulk_to_nodes: Traffic,
    /// Node-to-host bulk frames (flow control and acks).
    pub bulk_from_nodes: Traffic,
    /// Everything else (boot, heartbeats).
    pub other: Traffic,
    /// Fault injection counters.
    pub faults: BusStats,
    /// Data bytes the chunks of all boards' uploads take without any fault.
    pub fault_free_data_bytes: u64,
    /// The planned plan executed on the simulated system (not for synthetic plans).
    pub execution: Option<host_ops::run::RunReport>,
}

impl DemoReport {
    /// Part bytes delivered / data bytes of the plan-carrying frames.
    pub fn efficiency(&self) -> f64 {
        self.part_bytes as f64 / self.bulk_to_nodes.data_bytes as f64
    }

    /// Part bytes / chunk frame data bytes of the uploads without faults.
    pub fn fault_free_efficiency(&self) -> f64 {
        self.part_bytes as f64 / self.fault_free_data_bytes as f64
    }

    /// Part bytes delivered / data bytes of every upload frame, both directions.
    pub fn efficiency_with_reverse(&self) -> f64 {
        self.part_bytes as f64
            / (self.bulk_to_nodes.data_bytes + self.bulk_from_nodes.data_bytes) as f64
    }
}

impl fmt::Display for DemoReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.fmt_plan(f)?;
        writeln!(f)?;
        self.fmt_boards(f)?;
        writeln!(f)?;
        self.fmt_traffic(f)?;
        if let Some(run) = &self.execution {
            writeln!(f, "\n")?;
            writeln!(
                f,
                "execution on the simulated system (ARC applications on one simulated PUMA 560, tendon application on the simulated hand, same faulty bus):"
            )?;
            write!(f, "{}", run.to_markdown().trim_end())?;
        }
        Ok(())
    }
}

impl DemoReport {
    /// The plan, its parts, the bus and the faults injected.
    fn fmt_plan(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let o = &self.options;
        match &self.planning {
            Some(p) => writeln!(
                f,
                "planned scene {:?}: {} segments, total energy {:.3}, {:.2} s of motion, planned in {:.3} s",
                p.scene, p.segments, p.energy_total, p.duration_s, p.time_s
            )?,
            None => writeln!(f, "synthetic plan (--synthetic): no planning")?,
        }
        writeln!(
            f,
            "plan: {} steps, {} bytes encoded, CRC-32 {:#010x}; split into the boards' parts, {} bytes together",
            self.steps, self.plan_bytes, self.crc32, self.part_bytes
        )?;
        writeln!(
            f,
            "bus: in-memory, faults seed {} rate {} per kind (drop/duplicate/reorder/bit flip); chunks {} B, window {} frames",
            o.seed, o.fault_rate, o.chunk_len, o.window
        )?;
        writeln!(
            f,
            "faults injected: {} dropped, {} duplicated, {} reordered, {} bit flips",
            self.faults.dropped,
            self.faults.duplicated,
            self.faults.reordered,
            self.faults.bit_flips
        )
    }

    /// The per-board upload table.
    fn fmt_boards(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<32} {:>5} {:>7} {:>9} {:>8} {:>9} {:>9}",
            "board", "node", "part B", "requests", "retries", "restarts", "transfer"
        )?;
        for b in &self.boards {
            writeln!(
                f,
                "{:<32} {:>#5x} {:>7} {:>9} {:>8} {:>9} {:>9}",
                b.name,
                b.node,
                b.bytes,
                b.report.bulk.requests,
                b.report.bulk.retries,
                b.report.bulk.restarts,
                b.report.transport_failures
            )?;
        }
        writeln!(
            f,
            "every board verified: its own part (arm joint or hand trajectory), sealed per board ({} B Ed25519 trailer, development key), signature, CRC, kind and schema checked on the board, stored bytes identical",
            protocol::auth::TRAILER_LEN
        )
    }

    /// The traffic table and the efficiencies.
    fn fmt_traffic(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<30} {:>8} {:>10} {:>14} {:>14}",
            "traffic", "frames", "data B", "ms @1Mbit/s", "worst-case ms"
        )?;
        for (name, t) in [
            ("plan chunks (host -> boards)", &self.bulk_to_nodes),
            ("flow control + acks", &self.bulk_from_nodes),
            ("boot + heartbeats", &self.other),
        ] {
            writeln!(
                f,
                "{:<30} {:>8} {:>10} {:>14.1} {:>14.1}",
                name,
                t.frames,
                t.data_bytes,
                bus_time_s(t.bits_exact, 1_000_000) * 1e3,
                bus_time_s(t.bits_worst, 1_000_000) * 1e3
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "efficiency (part bytes / CAN data bytes): {:.3} of the chunk frames, {:.3} counting flow control and acks",
            self.efficiency(),
            self.efficiency_with_reverse()
        )?;
        write!(
            f,
            "without faults the three uploads take {} data bytes in chunk frames: efficiency {:.3}",
            self.fault_free_data_bytes,
            self.fault_free_efficiency()
        )
    }
}
