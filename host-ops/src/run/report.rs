//! The run report: what each board did, planned vs achieved joint and fingertip paths
//! from the boards' telemetry, tensions, overruns, bus load; markdown and JSON.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use firmware_arc::ctc::JointReference;
use firmware_arc::player::PlanPlayer;
use host_link::{LinkStats, Received};
use protocol::Message;
use protocol::messages::{ExecState, Faults, Heartbeat, Telemetry};
use protocol::plan::Plan;
use serde::{Serialize, Serializer};

use super::fault::Outcome;
use super::fault::{fault_list, serialize_faults};
use super::options::{RunOptions, SAFE_DEADLINE_US};
use super::timeline::{self, BUS_BITRATE_BPS, BoardEvent, LoadSample};
use crate::upload::BoardResult;

/// Per-board result of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoardRun {
    /// Node id.
    pub node: u8,
    /// What it is.
    pub name: String,
    /// Upload retransmissions.
    pub upload_retries: u32,
    /// Execution states reported, in order (repeats collapsed).
    #[serde(serialize_with = "serialize_states")]
    pub exec_states: Vec<ExecState>,
    /// Sync tick of its first `Running` report (the common start tick when it started
    /// in lockstep).
    pub started_at_tick: Option<u32>,
    /// Heartbeats received.
    pub heartbeats: usize,
    /// Faults reported at any time.
    #[serde(serialize_with = "serialize_faults")]
    pub faults_seen: Faults,
    /// Whether it went silent.
    pub lost: bool,
    /// After a stop: time until its heartbeat showed a safe drive state, ms.
    pub safe_after_ms: Option<f64>,
    /// Largest loop-overrun count any of its tasks reported.
    pub loop_overruns: u32,
    /// Worst task execution time reported, us.
    pub max_exec_us: u32,
}

/// Execution states by name (`["Armed", "Running", "Done"]`).
fn serialize_states<S: Serializer>(states: &[ExecState], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(states.iter().map(|st| format!("{st:?}")))
}

/// Tracking of one joint or fingertip.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tracking {
    /// Joint index (0..6) or finger index (0..3).
    pub index: usize,
    /// Samples compared.
    pub samples: usize,
    /// RMS error, rad or m.
    pub rms: f64,
    /// Largest error, rad or m.
    pub max: f64,
}

/// One telemetry sample against the plan: plan time, planned and achieved value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathSample {
    /// Plan time, s.
    pub t_s: f64,
    /// Planned (the boards' interpolated reference) at the time the achieved value was
    /// taken.
    pub planned: Vec<f64>,
    /// Achieved (telemetry).
    pub achieved: Vec<f64>,
}

/// The four tendon tensions of one finger at a plan time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TensionSample {
    /// Plan time, s.
    pub t_s: f64,
    /// Finger index (0..3).
    pub finger: usize,
    /// Tensions, N.
    pub tension_n: [f64; 4],
}

/// The run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunReport {
    /// How it ended.
    pub outcome: Outcome,
    /// Plan duration, s.
    pub plan_duration_s: f64,
    /// Sync tick of plan time 0 (0 if never started).
    pub start_tick: u32,
    /// Per board.
    pub boards: Vec<BoardRun>,
    /// Arm joints (world-frame PUMA joint angles), rad.
    pub joints: Vec<Tracking>,
    /// Fingertip centres (palm frame), m.
    pub fingertips: Vec<Tracking>,
    /// Host/board clock offsets used for the comparison, ms, per board in roster
    /// order ([`topology::BOARDS`]: ARC board 1, ARC board 2, tendon controller).
    pub clock_offsets_ms: Vec<f64>,
    /// Smallest and largest tendon tension reported, N.
    pub tension_range_n: Option<(f64, f64)>,
    /// Tendon tension reports.
    pub tension_samples: usize,
    /// Frames on the bus during the run (seen by the host, its own included).
    pub bus_frames: u64,
    /// Bus load at 1 Mbit/s over the run, percent (exact stuffed frame lengths).
    pub bus_load_percent: f64,
    /// Run duration, s (board time).
    pub duration_s: f64,
    /// Boards that never showed drives off and pre-operational after a completed run.
    pub not_at_rest: Vec<u8>,
    /// Joint paths: (plan time, planned 6 joints, achieved 6 joints), 10 ms apart.
    pub joint_path: Vec<PathSample>,
    /// Fingertip paths: (plan time, planned 9 coordinates, achieved 9), m.
    pub fingertip_path: Vec<PathSample>,
    /// Tendon tension reports during the plan.
    pub tension_path: Vec<TensionSample>,
    /// Bus load per sampling window over the whole run.
    pub bus_load_path: Vec<LoadSample>,
    /// Heartbeats, drive and execution state changes and new faults of every board,
    /// over the whole run.
    pub events: Vec<BoardEvent>,
}

impl RunReport {
    /// The run in one sentence, for the command line and the page.
    pub fn headline(&self) -> String {
        let how = match &self.outcome {
            Outcome::Completed => format!(
                "completed: {} boards ran the {:.2} s plan from sync tick {}",
                self.boards.len(),
                self.plan_duration_s,
                self.start_tick
            ),
            Outcome::Stopped {
                fault,
                at_plan_s,
                all_safe_in_time,
            } => format!(
                "stopped at plan time {at_plan_s:.3} s ({fault}); the remaining boards {} safe within {} ms",
                if *all_safe_in_time {
                    "were"
                } else {
                    "were NOT all"
                },
                SAFE_DEADLINE_US / 1000
            ),
        };
        let tensions = self.tension_range_n.map_or(String::new(), |(lo, hi)| {
            format!(", tendon tensions {lo:.1} to {hi:.1} N")
        });
        format!(
            "{how}; worst joint error {:.2e} rad, worst fingertip error {:.3} mm{tensions}; bus load {:.1} % over {:.2} s",
            self.max_joint_error_rad(),
            self.max_fingertip_error_m() * 1e3,
            self.bus_load_percent,
            self.duration_s
        )
    }

    /// Worst joint error, rad.
    pub fn max_joint_error_rad(&self) -> f64 {
        self.joints.iter().map(|t| t.max).fold(0.0, f64::max)
    }

    /// Worst fingertip error, m.
    pub fn max_fingertip_error_m(&self) -> f64 {
        self.fingertips.iter().map(|t| t.max).fold(0.0, f64::max)
    }

    /// Frames and load on the bus between the host's counters `before` and `after`,
    /// over `run_s` seconds.
    pub(super) fn add_bus_load(&mut self, before: LinkStats, after: LinkStats, run_s: f64) {
        let bits = (after.rx_bits + after.tx_bits) - (before.rx_bits + before.tx_bits);
        self.bus_frames =
            (after.rx_frames + after.tx_frames) - (before.rx_frames + before.tx_frames);
        self.bus_load_percent = if run_s > 0.0 {
            protocol::bittiming::bus_time_s(bits, BUS_BITRATE_BPS) / run_s * 100.0
        } else {
            0.0
        };
    }

    /// The report as markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# Run report\n");
        self.outcome_markdown(&mut s);
        let labels: Vec<&str> = topology::BOARDS.iter().map(|b| b.label).collect();
        let offsets: Vec<String> = self
            .clock_offsets_ms
            .iter()
            .map(|ms| format!("{ms:.1}"))
            .collect();
        let _ = writeln!(
            s,
            "Plan {:.2} s, start tick {}, run {:.2} s, {} frames, bus load {:.1} % at 1 Mbit/s, clock offsets ({}) {} ms.\n",
            self.plan_duration_s,
            self.start_tick,
            self.duration_s,
            self.bus_frames,
            self.bus_load_percent,
            labels.join(", "),
            offsets.join(" / ")
        );
        self.boards_markdown(&mut s);
        self.tracking_markdown(&mut s);
        if let Some((lo, hi)) = self.tension_range_n {
            let _ = writeln!(
                s,
                "\nTendon tensions: {lo:.2} to {hi:.2} N ({} reports).",
                self.tension_samples
            );
        }
        s
    }

    fn outcome_markdown(&self, s: &mut String) {
        match &self.outcome {
            Outcome::Completed => {
                let _ = writeln!(s, "Outcome: **completed** (every board reported done).\n");
                if !self.not_at_rest.is_empty() {
                    let _ = writeln!(
                        s,
                        "**Warning**: boards {:02x?} did not confirm drives off and pre-operational after the run.\n",
                        self.not_at_rest
                    );
                }
            }
            Outcome::Stopped {
                fault,
                at_plan_s,
                all_safe_in_time,
            } => {
                let _ = writeln!(
                    s,
                    "Outcome: **stopped** at plan time {at_plan_s:.3} s: {fault}. Remaining boards safe within {} ms: {}.\n",
                    SAFE_DEADLINE_US / 1000,
                    if *all_safe_in_time { "yes" } else { "**no**" }
                );
            }
        }
    }

    fn boards_markdown(&self, s: &mut String) {
        let _ = writeln!(
            s,
            "| board | node | execution | heartbeats | faults | lost | safe after | overruns | max exec |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---|:-:|---:|---:|---:|");
        for b in &self.boards {
            let states: Vec<String> = b.exec_states.iter().map(|st| format!("{st:?}")).collect();
            let _ = writeln!(
                s,
                "| {} | {:#04x} | {} | {} | {} | {} | {} | {} | {} us |",
                b.name,
                b.node,
                states.join(" > "),
                b.heartbeats,
                if b.faults_seen.is_empty() {
                    "none".to_string()
                } else {
                    fault_list(b.faults_seen)
                },
                if b.lost { "yes" } else { "no" },
                b.safe_after_ms
                    .map_or("-".to_string(), |ms| format!("{ms:.1} ms")),
                b.loop_overruns,
                b.max_exec_us
            );
        }
    }

    fn tracking_markdown(&self, s: &mut String) {
        let _ = writeln!(s, "\n| tracked | samples | RMS | max |");
        let _ = writeln!(s, "|---|---:|---:|---:|");
        for t in &self.joints {
            let _ = writeln!(
                s,
                "| joint {} | {} | {:.2e} rad | {:.2e} rad |",
                t.index + 1,
                t.samples,
                t.rms,
                t.max
            );
        }
        for t in &self.fingertips {
            let _ = writeln!(
                s,
                "| fingertip {} | {} | {:.3} mm | {:.3} mm |",
                t.index + 1,
                t.samples,
                t.rms * 1e3,
                t.max * 1e3
            );
        }
    }
}

/// The planned arm reference the ARC boards interpolate, sampled every millisecond:
/// each roster ARC board's part of `plan` played by the boards' own player, the joints
/// of all parts together (joints no board carries stay 0).
fn arm_reference(plan: &Plan) -> Vec<[f64; 6]> {
    let n = (f64::from(plan.header.duration_s) * 1000.0).ceil() as usize + 1;
    let mut out = vec![[0.0; 6]; n];
    for (board, joints) in topology::arm_boards() {
        let Ok(bytes) = plan.split(board.part()) else {
            return Vec::new();
        };
        let mut player = PlanPlayer::default();
        if player.load(&bytes).is_err() || player.arm(&bytes, 0, None).is_err() {
            return Vec::new();
        }
        let mut r = JointReference::default();
        for (k, q) in out.iter_mut().enumerate() {
            let now_us = k as u64 * 1000;
            player.sample(Some(&bytes), now_us, Some((0, 0)), 10_000, &mut r);
            let own = joints.first_joint()..joints.first_joint() + joints.axes();
            q[own.clone()].copy_from_slice(&r.q_rad[own]);
        }
    }
    out
}

/// The planned fingertip centre of `finger` at plan time `t_s` (palm frame, m): the
/// plan's steps linearly interpolated, as the tendon controller's player does.
pub fn planned_tip_m(plan: &Plan, finger: usize, t_s: f64) -> [f64; 3] {
    let s = &plan.steps;
    let at = |k: usize| s[k].fingertip_palm_m[finger].map(f64::from);
    if s.is_empty() {
        return [0.0; 3];
    }
    if t_s <= f64::from(s[0].t_s) {
        return at(0);
    }
    for k in 1..s.len() {
        let (t0, t1) = (f64::from(s[k - 1].t_s), f64::from(s[k].t_s));
        if t_s <= t1 {
            let u = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 1.0 };
            let (a, b) = (at(k - 1), at(k));
            return core::array::from_fn(|i| a[i] + u * (b[i] - a[i]));
        }
    }
    at(s.len() - 1)
}

/// RMS and largest error per index `0..n` of `(index, error)` samples (indices
/// without samples are left out).
fn tracking(n: usize, errors: impl Iterator<Item = (usize, f64)> + Clone) -> Vec<Tracking> {
    (0..n)
        .filter_map(|index| {
            let e: Vec<f64> = errors
                .clone()
                .filter(|(i, _)| *i == index)
                .map(|(_, e)| e)
                .collect();
            (!e.is_empty()).then(|| {
                let (rms, max) = rms_max(&e);
                Tracking {
                    index,
                    samples: e.len(),
                    rms,
                    max,
                }
            })
        })
        .collect()
}

fn rms_max(e: &[f64]) -> (f64, f64) {
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt();
    (rms, e.iter().copied().fold(0.0, f64::max))
}

/// What a run left for the analysis: the host's log and when things happened.
pub(super) struct RunLog<'a> {
    /// Everything received during the run, in order.
    pub log: &'a [Received],
    /// Host times after a host pause: messages stamped then are left out.
    pub gaps: &'a [u64],
    /// Host time a completed run completed at (statuses after it are not the run's).
    pub concluded_us: Option<u64>,
    /// Host time of plan time 0.
    pub start_us: Option<u64>,
    /// The common start tick.
    pub start_tick: u32,
    /// After a stop: per board, host us from the stop to safe.
    pub safe_after: &'a BTreeMap<u8, u64>,
    /// The uploads before the run.
    pub uploads: &'a [BoardResult],
    /// (host time, bits on the bus so far), sampled through the run.
    pub bus_samples: &'a [(u64, u64)],
}

/// Telemetry samples during the plan (and before any stop), in plan time.
#[derive(Default)]
struct Samples {
    /// (plan time s, arm joint, angle rad).
    axis: Vec<(f64, usize, f64)>,
    /// (plan time s, finger, tip in the palm frame m).
    tips: Vec<(f64, usize, [f64; 3])>,
    /// Tendon tension reports.
    tensions: Vec<TensionSample>,
}

/// The samples in `run`'s log between plan time 0 and `end_s`.
fn samples(run: &RunLog<'_>, scale: f64, end_s: f64) -> Samples {
    let plan_t = |at_us: u64| {
        run.start_us
            .map(|t0| (at_us as f64 - t0 as f64) * 1e-6 / scale)
    };
    let mut out = Samples::default();
    for r in run.log {
        let Ok(Message::Telemetry(t)) = r.message() else {
            continue;
        };
        if run.gaps.contains(&r.at_us) {
            continue;
        }
        let Some(ts) = plan_t(r.at_us) else { continue };
        match t {
            _ if ts < 0.0 || ts > end_s => {}
            Telemetry::Tendons { finger, tension_cn } => {
                out.tensions.push(TensionSample {
                    t_s: ts,
                    finger: usize::from(finger),
                    tension_n: tension_cn.map(|c| f64::from(c) * 0.01),
                });
            }
            Telemetry::Axis {
                axis: a,
                position_urad,
                ..
            } => {
                if let Some(j) =
                    topology::board(r.node).and_then(|b| b.joint_of_axis(usize::from(a)))
                {
                    out.axis.push((ts, j, f64::from(position_urad) * 1e-6));
                }
            }
            Telemetry::Fingertip {
                finger,
                tip_palm_um,
            } if usize::from(finger) < 3 => {
                out.tips.push((
                    ts,
                    usize::from(finger),
                    tip_palm_um.map(|v| f64::from(v) * 1e-6),
                ));
            }
            _ => {}
        }
    }
    out
}

/// The planned arm reference of [`arm_reference`], looked up by plan time.
struct ArmReference(Vec<[f64; 6]>);

impl ArmReference {
    /// Joint `j`'s reference at plan time `t` s (the nearest millisecond).
    fn at(&self, t: f64, j: usize) -> f64 {
        if self.0.is_empty() {
            return 0.0;
        }
        let k = ((t * 1000.0).round().max(0.0) as usize).min(self.0.len() - 1);
        self.0[k][j]
    }

    /// Error of an arm sample read at clock offset `off` s.
    fn error(&self, off: f64, &(t, j, q): &(f64, usize, f64)) -> f64 {
        (q - self.at(t - off, j)).abs()
    }
}

/// Error of a fingertip sample read at clock offset `off` s.
fn tip_error(plan: &Plan, off: f64, (t, f, p): &(f64, usize, [f64; 3])) -> f64 {
    let q = planned_tip_m(plan, *f, t - off);
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

/// The index, among the roster's ARC boards, of the board that drives arm joint `j`.
fn arm_board_index(j: usize) -> usize {
    topology::arm_boards()
        .position(|(_, joints)| joints.owns(j))
        .unwrap_or(0)
}

/// One constant host/board clock offset per board, s (the host knows plan time from
/// when it sent the start tick, each board from when the tick arrived there; its
/// reports arrive a little after they were taken): the best within
/// +-`max_clock_offset_us`, in 0.5 ms steps.
struct Offsets {
    /// Per ARC board, in roster order.
    arm_s: Vec<f64>,
    /// The tendon controller's.
    tips_s: f64,
}

impl Offsets {
    fn fit(plan: &Plan, reference: &ArmReference, samples: &Samples, opts: &RunOptions) -> Self {
        let steps = (opts.max_clock_offset_us / 500) as i32;
        let best = |err: &dyn Fn(f64) -> Vec<f64>| -> f64 {
            let candidates: Vec<(f64, f64)> = (-steps..=steps)
                .map(|k| f64::from(k) * 0.5e-3)
                .map(|off| (off, rms_max(&err(off)).0))
                .collect();
            candidates
                .iter()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0.0, |c| c.0)
        };
        let arm_s = (0..topology::arm_boards().count())
            .map(|b| {
                let mine: Vec<_> = samples
                    .axis
                    .iter()
                    .filter(|s| arm_board_index(s.1) == b)
                    .collect();
                if mine.is_empty() {
                    0.0
                } else {
                    best(&|off| mine.iter().map(|s| reference.error(off, s)).collect())
                }
            })
            .collect();
        let tips_s = if samples.tips.is_empty() {
            0.0
        } else {
            best(&|off| {
                samples
                    .tips
                    .iter()
                    .map(|s| tip_error(plan, off, s))
                    .collect()
            })
        };
        Offsets { arm_s, tips_s }
    }

    /// The offset of the board driving arm joint `j`.
    fn joint(&self, j: usize) -> f64 {
        self.arm_s[arm_board_index(j)]
    }

    /// Per roster board, ms.
    fn per_board_ms(&self) -> Vec<f64> {
        let mut arm = self.arm_s.iter();
        topology::BOARDS
            .iter()
            .map(|b| match b.role {
                topology::Role::Arm(_) => arm.next().copied().unwrap_or(0.0) * 1e3,
                topology::Role::Hand => self.tips_s * 1e3,
            })
            .collect()
    }
}

/// Joint and fingertip paths on a 10 ms grid up to `end_s`: the latest sample of each
/// joint / tip up to that time, beside the plan at that sample's own time (so that
/// planned minus achieved is the tracking error, not the lag of the grid's hold).
fn paths(
    plan: &Plan,
    reference: &ArmReference,
    samples: &Samples,
    off: &Offsets,
    end_s: f64,
) -> (Vec<PathSample>, Vec<PathSample>) {
    let (axis, tips) = (&samples.axis, &samples.tips);
    let mut joint_path = Vec::new();
    let mut fingertip_path = Vec::new();
    // Per joint / finger: (plan time of the sample, the sample).
    let mut last_q = [(None, f64::NAN); 6];
    let mut last_tip = [(None, [f64::NAN; 3]); 3];
    let (mut ia, mut it) = (0, 0);
    let mut t = 0.0;
    while t <= end_s + 1e-9 {
        while ia < axis.len() && axis[ia].0 - off.joint(axis[ia].1) <= t {
            let (ts, j, q) = axis[ia];
            last_q[j] = (Some(ts - off.joint(j)), q);
            ia += 1;
        }
        while it < tips.len() && tips[it].0 - off.tips_s <= t {
            let (ts, f, p) = tips[it];
            last_tip[f] = (Some(ts - off.tips_s), p);
            it += 1;
        }
        if !axis.is_empty() {
            joint_path.push(PathSample {
                t_s: t,
                planned: (0..6)
                    .map(|j| reference.at(last_q[j].0.unwrap_or(t), j))
                    .collect(),
                achieved: last_q.iter().map(|s| s.1).collect(),
            });
        }
        if !tips.is_empty() {
            fingertip_path.push(PathSample {
                t_s: t,
                planned: (0..3)
                    .flat_map(|f| planned_tip_m(plan, f, last_tip[f].0.unwrap_or(t)))
                    .collect(),
                achieved: last_tip.iter().flat_map(|s| s.1).collect(),
            });
        }
        t += 0.01;
    }
    (joint_path, fingertip_path)
}

/// What each roster board did, from its messages in the log.
fn board_runs(run: &RunLog<'_>, lost: Option<u8>, scale: f64) -> Vec<BoardRun> {
    topology::BOARDS
        .iter()
        .map(|&topology::Board { node, name, .. }| {
            let id = node.raw();
            let mut b = BoardRun {
                node: id,
                name: name.to_string(),
                upload_retries: run
                    .uploads
                    .iter()
                    .find(|u| u.node == id)
                    .map_or(0, |u| u.retries),
                exec_states: Vec::new(),
                started_at_tick: None,
                heartbeats: 0,
                faults_seen: Faults::NONE,
                lost: lost == Some(id),
                safe_after_ms: run
                    .safe_after
                    .get(&id)
                    .map(|&us| us as f64 / scale / 1000.0),
                loop_overruns: 0,
                max_exec_us: 0,
            };
            for r in run.log.iter().filter(|r| r.node == node) {
                b.note(r, run.concluded_us);
            }
            b
        })
        .collect()
}

impl BoardRun {
    /// Take one of the board's messages into account.
    fn note(&mut self, r: &Received, concluded_us: Option<u64>) {
        match r.message() {
            // After a completed run the host disables the drives: what the players
            // report then is not part of the run.
            Ok(Message::ExecStatus(_)) if concluded_us.is_some_and(|t| r.at_us > t) => {}
            Ok(Message::ExecStatus(st)) => {
                if st.state == ExecState::Running && self.started_at_tick.is_none() {
                    self.started_at_tick = Some(st.tick);
                }
                if self.exec_states.last() != Some(&st.state) {
                    self.exec_states.push(st.state);
                }
            }
            Ok(Message::Heartbeat(Heartbeat { faults, .. })) => {
                self.heartbeats += 1;
                self.faults_seen.insert(faults);
            }
            Ok(Message::Telemetry(Telemetry::Timing {
                max_exec_us,
                overruns,
                ..
            })) => {
                self.loop_overruns = self.loop_overruns.max(overruns);
                self.max_exec_us = self.max_exec_us.max(max_exec_us);
            }
            _ => {}
        }
    }
}

/// The run report of `plan` from what the run left: tracking against the plan, what
/// each board did, tensions. Bus figures, duration and boards left not at rest are
/// the caller's to fill in.
pub(super) fn analyse(
    plan: &Plan,
    run: &RunLog<'_>,
    opts: &RunOptions,
    outcome: Outcome,
) -> RunReport {
    let scale = opts.time_scale.max(1) as f64;
    let duration_s = f64::from(plan.header.duration_s);
    let (lost, end_s) = match &outcome {
        Outcome::Stopped {
            fault, at_plan_s, ..
        } => (fault.lost_node(), at_plan_s.min(duration_s)),
        Outcome::Completed => (None, duration_s),
    };
    let samples = samples(run, scale, end_s);
    let reference = ArmReference(arm_reference(plan));
    let off = Offsets::fit(plan, &reference, &samples, opts);
    let je: Vec<f64> = samples
        .axis
        .iter()
        .map(|s| reference.error(off.joint(s.1), s))
        .collect();
    let te: Vec<f64> = samples
        .tips
        .iter()
        .map(|s| tip_error(plan, off.tips_s, s))
        .collect();
    let joints = tracking(6, samples.axis.iter().map(|s| s.1).zip(je));
    let fingertips = tracking(3, samples.tips.iter().map(|s| s.1).zip(te));
    let (joint_path, fingertip_path) = paths(plan, &reference, &samples, &off, end_s);
    let tensions: Vec<f64> = samples.tensions.iter().flat_map(|t| t.tension_n).collect();
    let tension_range_n = (!tensions.is_empty()).then(|| {
        (
            tensions.iter().copied().fold(f64::INFINITY, f64::min),
            tensions.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    });
    let plan_s = |at_us: u64| {
        let t0 = run
            .start_us
            .or(run.bus_samples.first().map(|s| s.0))
            .unwrap_or(0);
        (at_us as f64 - t0 as f64) * 1e-6 / scale
    };
    RunReport {
        outcome,
        plan_duration_s: duration_s,
        start_tick: run.start_tick,
        boards: board_runs(run, lost, scale),
        joints,
        fingertips,
        clock_offsets_ms: off.per_board_ms(),
        tension_range_n,
        tension_samples: tensions.len(),
        bus_frames: 0,
        bus_load_percent: 0.0,
        duration_s: 0.0,
        not_at_rest: Vec::new(),
        joint_path,
        fingertip_path,
        tension_path: samples.tensions,
        bus_load_path: timeline::bus_load_path(run.bus_samples, scale, plan_s),
        events: timeline::events(run.log, plan_s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::plan::{PlanStep, Pose};
    use protocol::{MessageClass, NodeId};

    /// Joint 1 sweeps 0.6 rad in 1 s (steps every 50 ms), everything else at rest.
    fn sweep_plan() -> Plan {
        Plan::new(
            (0..=20)
                .map(|i| {
                    let t = i as f32 * 0.05;
                    let mut arm = [0.0, -0.5, 0.5, 0.0, 0.3, 0.0];
                    arm[0] = 0.3 * (1.0 - (std::f32::consts::PI * t).cos());
                    PlanStep {
                        t_s: t,
                        object_pose_world: Pose::IDENTITY,
                        sliding_finger: protocol::plan::NO_SLIDING_FINGER,
                        fingertip_palm_m: [[0.05, 0.0, 0.1]; 3],
                        finger_joints_rad: [[0.0, 0.5, 0.6]; 3],
                        arm_joints_rad: arm,
                    }
                })
                .collect(),
        )
    }

    fn axis_report(at_us: u64, axis: u8, q_rad: f64) -> Received {
        let m = Message::Telemetry(Telemetry::Axis {
            axis,
            position_urad: (q_rad * 1e6).round() as i32,
            velocity_urad_s: 0,
            current_ma: 0,
        });
        let mut buf = [0u8; 32];
        Received {
            node: NodeId::new(0x11).unwrap(),
            class: MessageClass::Telemetry,
            bytes: m.encode(&mut buf).unwrap().to_vec(),
            at_us,
        }
    }

    /// Telemetry that is exactly the boards' reference, arriving 6 ms after it was
    /// taken: the fit finds the 6 ms and the errors vanish (to the telemetry's 1 urad
    /// quantisation); without the fit the lag shows as error of the joint's speed x
    /// 6 ms.
    #[test]
    fn the_clock_offset_fit_recovers_a_constant_telemetry_delay() {
        let plan = sweep_plan();
        let reference = arm_reference(&plan);
        let t0_us = 1_000_000;
        let delay_us = 6_000;
        let log: Vec<Received> = (0..1000)
            .step_by(5)
            .map(|ms| axis_report(t0_us + ms * 1000 + delay_us, 0, reference[ms as usize][0]))
            .collect();
        let analyse_with = |max_offset_us| {
            let opts = RunOptions {
                max_clock_offset_us: max_offset_us,
                ..RunOptions::default()
            };
            let run = RunLog {
                log: &log,
                gaps: &[],
                concluded_us: None,
                start_us: Some(t0_us),
                start_tick: 0,
                safe_after: &BTreeMap::new(),
                uploads: &[],
                bus_samples: &[],
            };
            analyse(&plan, &run, &opts, Outcome::Completed)
        };
        let fitted = analyse_with(20_000);
        assert!(
            (fitted.clock_offsets_ms[0] - 6.0).abs() < 1e-9,
            "{:?}",
            fitted.clock_offsets_ms
        );
        assert!(fitted.joints[0].max < 2e-6, "{:?}", fitted.joints);
        // Peak speed 0.3 pi rad/s: about 5.7e-3 rad in 6 ms.
        let raw = analyse_with(0);
        assert_eq!(raw.clock_offsets_ms[0], 0.0);
        assert!(
            raw.joints[0].max > 4e-3 && raw.joints[0].max < 6e-3,
            "{:?}",
            raw.joints
        );
    }
}
