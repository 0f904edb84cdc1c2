//! `host-planner demo`: the end-to-end demonstration run.
//!
//! 1. Plan the built-in demo scene ([`planner::Scene::demo`]) with the global and
//!    local planners ([`planner::plan_scene`]).
//! 2. Split the plan into the boards' parts ([`topology::BOARDS`], [`Plan::split`]: the ARC
//!    boards' arm joint trajectories, the hand trajectory) and upload each to its
//!    simulated board over the in-memory CAN bus with fault injection on, sealed per
//!    board with the development key (the host reads each board's upload counter and
//!    signs part, board and counter + 1); each board reassembles, CRC-checks, verifies
//!    the signature, checks that the content is its part and validates it, and the
//!    host verifies the stored bytes.
//! 3. Report frames, bytes, efficiency and bus time at 1 Mbit/s from the frames that
//!    really crossed the bus.
//! 4. Execute the plan on the simulated system ([`host_ops::run::run_in_process`]: the
//!    ARC and tendon applications on simulated plants, the same faulty bus) and print
//!    the run report: tracking errors, tensions, bus load.
//!
//! With `--synthetic STEPS` a smooth synthetic plan of that many steps is uploaded
//! instead of the planned one (500 steps make a 64 KiB plan, split into parts of
//! 10, 6.5 and 38 KiB).

use std::fmt;

use embedded_can::Frame;
use host_link::{HostLink, LinkError, SimClock, Upload, UploadReport};
use protocol::bittiming::{bus_time_s, frame_bits_exact, frame_bits_worst_case};
use protocol::messages::BulkTarget;
use protocol::plan::{Plan, PlanError, PlanStep, Pose};
use protocol::{FrameId, MessageClass};
use virtual_can::{BusStats, FaultConfig, VirtualBus};

use system_sim::SimBoard;

/// Knobs of the demo run.
#[derive(Clone, Copy, Debug)]
pub struct DemoOptions {
    /// Seed of the bus fault generator.
    pub seed: u64,
    /// Probability of each fault kind per frame copy (drop, duplicate, reorder, bit flip).
    pub fault_rate: f64,
    /// Upload chunk size, bytes.
    pub chunk_len: usize,
    /// Flow control window the boards announce, frames.
    pub window: u8,
    /// Upload a synthetic plan of this many steps instead of planning the scene
    /// (500 steps make about 64 KiB).
    pub synthetic_steps: Option<usize>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            seed: 2000,
            fault_rate: 0.0002,
            chunk_len: 1024,
            window: 32,
            synthetic_steps: None,
        }
    }
}

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Planning the demo scene failed.
    #[error("planning the demo scene failed: {0}")]
    Planning(#[from] planner::PlanError),
    /// The plan could not be encoded.
    #[error("plan encoding failed: {0}")]
    Plan(#[from] PlanError),
    /// The upload failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Reading a board's upload counter or sealing the plan failed.
    #[error(transparent)]
    Seal(#[from] host_ops::upload::UploadError),
    /// A board stored something else than what was sent.
    #[error("board {node}: stored plan differs from the uploaded one ({detail})")]
    Mismatch {
        /// Board node id.
        node: u8,
        /// What differs.
        detail: String,
    },
    /// Executing the plan on the simulated system failed to start.
    #[error("executing the plan failed: {0}")]
    Run(#[from] host_ops::run::RunError),
    /// Bad option.
    #[error("invalid option: {0}")]
    Option(String),
}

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
    fn add(&mut self, id: embedded_can::Id, data: &[u8]) {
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

/// The synthetic demo plan: `steps` steps 10 ms apart.
pub fn demo_plan(steps: usize) -> Plan {
    let n = steps.max(2);
    let plan_steps = (0..n)
        .map(|i| {
            let s = i as f32 / (n - 1) as f32;
            // Smooth 0 -> 1 profile (zero velocity at both ends).
            let u = s * s * (3.0 - 2.0 * s);
            let yaw = core::f32::consts::FRAC_PI_2 * u;
            let (sy, cy) = (yaw / 2.0).sin_cos();
            let mut tips = [[0.0; 3]; 3];
            for (k, tip) in tips.iter_mut().enumerate() {
                let a = yaw + k as f32 * 2.0 * core::f32::consts::PI / 3.0;
                *tip = [0.035 * a.cos(), 0.035 * a.sin(), 0.09];
            }
            PlanStep {
                t_s: i as f32 * 0.01,
                object_pose_world: Pose {
                    pos_m: [0.55, 0.0, 0.35 + 0.05 * u],
                    quat_wxyz: [cy, 0.0, 0.0, sy],
                },
                sliding_finger: (i * 3 / n) as u8,
                fingertip_palm_m: tips,
                finger_joints_rad: [[0.2 * u, 0.6 + 0.2 * u, 0.4 - 0.1 * u]; 3],
                arm_joints_rad: [0.1 * u, -0.6, 0.9 + 0.05 * u, 0.0, 0.8, yaw],
            }
        })
        .collect();
    Plan::new(plan_steps)
}

/// Data bytes of the frames that carry `content` in `chunk_len` chunks, with no
/// retransmission: the exact frames the transport builds.
fn fault_free_data_bytes(content: &[u8], chunk_len: usize) -> u64 {
    let mut buf = vec![0u8; chunk_len + protocol::messages::CHUNK_OVERHEAD];
    let mut total = 0;
    for (i, part) in content.chunks(chunk_len).enumerate() {
        let m = protocol::Message::BulkRequest(protocol::BulkRequest::Chunk {
            offset: (i * chunk_len) as u32,
            data: part,
        });
        let Ok(encoded) = m.encode(&mut buf) else {
            continue;
        };
        let Ok(mut seg) =
            protocol::transport::Segmenter::new(encoded, protocol::transport::Mode::Stream)
        else {
            continue;
        };
        while let Ok(Some(f)) = seg.poll_frame(0) {
            total += f.as_slice().len() as u64;
        }
    }
    total
}

/// Plan the built-in demo scene.
pub fn plan_demo_scene(
    progress: &mut dyn FnMut(planner::Progress),
) -> Result<(Plan, PlanningSummary), DemoError> {
    let scene = planner::Scene::demo();
    let out = planner::plan_scene(&scene, &planner::PlanOptions::default(), progress)?;
    let d = &out.diagnostics;
    let summary = PlanningSummary {
        scene: d.scene.clone(),
        segments: d.segments.len(),
        energy_total: d.energy_total,
        time_s: d.time_s,
        duration_s: out.plan.header.duration_s,
    };
    Ok((out.plan, summary))
}

/// Run the demo: plan the scene (or take the synthetic plan), then upload and verify.
pub fn run(
    options: DemoOptions,
    mut progress: impl FnMut(&'static str, usize, usize),
) -> Result<DemoReport, DemoError> {
    if !(0.0..=0.2).contains(&options.fault_rate) {
        return Err(DemoError::Option(format!(
            "fault rate {} outside [0, 0.2]",
            options.fault_rate
        )));
    }
    if options.chunk_len == 0 || options.chunk_len > node_shell::CHUNK_MAX {
        return Err(DemoError::Option(format!(
            "chunk size {} outside 1..={}",
            options.chunk_len,
            node_shell::CHUNK_MAX
        )));
    }
    let (plan, planning) = match options.synthetic_steps {
        Some(steps) => (demo_plan(steps), None),
        None => {
            let (plan, summary) = plan_demo_scene(&mut |_| {})?;
            (plan, Some(summary))
        }
    };
    let mut report = upload_plan(options, &plan, planning, &mut progress)?;
    if options.synthetic_steps.is_none() {
        // 4. Execute it: the firmware applications on the simulated robot, the same
        //    faulty bus (`host-planner run` without `--iface`).
        let inject = host_ops::run::Injection {
            bus: FaultConfig::uniform(options.seed, options.fault_rate),
            ..host_ops::run::Injection::default()
        };
        let mut on_event = |e: &host_ops::run::RunEvent| {
            if let host_ops::run::RunEvent::Progress { t_s, duration_s } = e {
                progress(
                    "executing (plan ms)",
                    (t_s * 1e3) as usize,
                    (duration_s * 1e3) as usize,
                );
            }
        };
        let run = host_ops::run::run_in_process(
            &plan,
            &host_ops::upload::dev_signing_key(),
            &host_ops::run::RunOptions::default(),
            &inject,
            &mut on_event,
        )?;
        report.execution = Some(run);
    }
    Ok(report)
}

/// Split `plan` into the boards' parts, upload each to its simulated board over the
/// faulty bus and verify it.
pub fn upload_plan(
    options: DemoOptions,
    plan: &Plan,
    planning: Option<PlanningSummary>,
    progress: &mut dyn FnMut(&'static str, usize, usize),
) -> Result<DemoReport, DemoError> {
    let bytes = plan.encode()?;
    let parts = topology::BOARDS
        .iter()
        .map(|b| plan.split(b.part()))
        .collect::<Result<Vec<_>, _>>()?;
    let key = host_ops::upload::dev_signing_key();
    let bus = VirtualBus::new(FaultConfig::uniform(options.seed, options.fault_rate));
    bus.record();
    let mut host = HostLink::new(bus.attach());
    let capacity = parts.iter().map(Vec::len).max().unwrap_or(0).max(1024);
    let mut boards: Vec<SimBoard> = topology::BOARDS
        .iter()
        .map(|b| {
            SimBoard::for_board(
                b,
                capacity + protocol::auth::TRAILER_LEN,
                options.window,
                bus.attach(),
            )
        })
        .collect();
    // 1 Mbit/s: one 8-byte frame takes about 110-135 us; the host polls every 20 us.
    let mut clock = SimClock {
        now_us: 0,
        step_us: 20,
    };
    let mut uploads = Vec::new();
    let mut fault_free = 0;
    for (i, part) in parts.iter().enumerate() {
        let board = &topology::BOARDS[i];
        let node = board.node;
        let mut idle = |now: u64| {
            for b in boards.iter_mut() {
                b.poll(now);
            }
        };
        let counter = host_ops::upload::next_counter(&mut host, node, &mut clock, &mut idle)?;
        let sealed = host_ops::upload::seal_for(&key, node, counter, part)?;
        let upload = Upload {
            node,
            target: BulkTarget::Plan,
            content: &sealed,
            chunk_len: options.chunk_len,
        };
        let report = host.upload(upload, &mut clock, &mut idle, |done| {
            progress(board.name, done, sealed.len())
        })?;
        if boards[i].node.plan_content() != Some(&sealed[..]) {
            return Err(DemoError::Mismatch {
                node: node.raw(),
                detail: "stored content differs from the sealed upload".into(),
            });
        }
        match boards[i].node.plan() {
            Some(s) if s == &part[..] => {}
            Some(s) => {
                return Err(DemoError::Mismatch {
                    node: node.raw(),
                    detail: format!("{} bytes stored, {} sent", s.len(), part.len()),
                });
            }
            None => {
                return Err(DemoError::Mismatch {
                    node: node.raw(),
                    detail: "nothing committed".into(),
                });
            }
        }
        fault_free += fault_free_data_bytes(&sealed, options.chunk_len);
        uploads.push(BoardUpload {
            name: board.name,
            node: node.raw(),
            bytes: part.len(),
            report,
        });
    }
    let mut bulk_to_nodes = Traffic::default();
    let mut bulk_from_nodes = Traffic::default();
    let mut other = Traffic::default();
    for f in bus.take_log() {
        let group = match FrameId::parse(f.id()).map(|id| id.class) {
            Some(MessageClass::BulkToNode) => &mut bulk_to_nodes,
            Some(MessageClass::BulkFromNode) => &mut bulk_from_nodes,
            _ => &mut other,
        };
        group.add(f.id(), f.data());
    }
    Ok(DemoReport {
        options,
        planning,
        steps: plan.steps.len(),
        plan_bytes: bytes.len(),
        crc32: protocol::crc::crc32(&bytes),
        part_bytes: parts.iter().map(Vec::len).sum(),
        boards: uploads,
        bulk_to_nodes,
        bulk_from_nodes,
        other,
        faults: bus.stats(),
        fault_free_data_bytes: fault_free,
        execution: None,
    })
}

impl fmt::Display for DemoReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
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
        )?;
        writeln!(f)?;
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
        )?;
        writeln!(f)?;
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
        )?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_uploads_verified_plans_under_faults() {
        let report = run(
            DemoOptions {
                synthetic_steps: Some(120),
                ..DemoOptions::default()
            },
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(report.boards.len(), 3);
        // Transport efficiency: payload / data bytes is bounded by 7/8 for consecutive
        // frames; chunking, CRC and the 78-byte signature trailer (which weighs more
        // on the small parts: 2.6, 1.6 and 9.3 kB) cost a little; retransmissions cost
        // more.
        let e = report.efficiency();
        let clean = report.fault_free_efficiency();
        println!("efficiency {e:.3}, without faults {clean:.3}");
        assert!(e > 0.75 && e < clean && clean < 0.875, "{e} {clean}");
        assert!(report.faults.dropped + report.faults.bit_flips > 0);
    }

    #[test]
    fn planned_demo_scene_is_uploaded_and_verified() {
        let report = run(DemoOptions::default(), |_, _, _| {}).unwrap();
        let planning = report.planning.as_ref().expect("the scene was planned");
        assert!(planning.segments >= 1);
        assert!(report.steps >= 2);
        assert_eq!(report.boards.len(), 3);
    }

    #[test]
    fn default_demo_plan_is_about_64_kib_and_valid() {
        let plan = demo_plan(500);
        let bytes = plan.encode().unwrap();
        assert!((60_000..70_000).contains(&bytes.len()), "{}", bytes.len());
        assert_eq!(Plan::decode(&bytes).unwrap(), plan);
    }

    #[test]
    fn bad_options_are_refused() {
        let o = DemoOptions {
            fault_rate: 0.5,
            ..DemoOptions::default()
        };
        assert!(matches!(run(o, |_, _, _| {}), Err(DemoError::Option(_))));
        let o = DemoOptions {
            chunk_len: 0,
            ..DemoOptions::default()
        };
        assert!(matches!(run(o, |_, _, _| {}), Err(DemoError::Option(_))));
    }
}
