//! [`execute`]: a whole run over any bus, from discovery to the report, and the same
//! over SocketCAN.

use host_link::{Clock, HostLink};
use protocol::plan::Plan;
use virtual_can::{FaultConfig, FaultyCan};

use super::error::RunError;
use super::event::{Phase, RunEvent};
use super::fault::{Outcome, RunFault};
use super::options::RunOptions;
use super::phases;
use super::report::{self, RunReport};
use super::session::Session;
use crate::sealer::Sealer;
use crate::upload::{UploadError, upload_sealed};

/// Run `plan` on the boards of [`topology::BOARDS`] over `host`: each board is
/// uploaded its part, sealed by `sealer`, then driven through every [`Phase`].
pub fn execute<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    plan: &Plan,
    sealer: &mut Sealer,
    opts: &RunOptions,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    if opts.time_scale == 0 || opts.sync_period_us == 0 {
        return Err(RunError::Option(
            "time scale and sync period must be positive".into(),
        ));
    }
    let parts = crate::upload::split_plan(plan)?;
    let nodes = topology::nodes().collect::<Vec<_>>();
    on_event(&RunEvent::Phase(Phase::Discovery));
    for (node, trust) in phases::discover(host, clock, idle, &nodes, opts)? {
        on_event(&RunEvent::Trust { node, trust });
    }
    on_event(&RunEvent::Phase(Phase::Upload));
    // Boards whose clocks run `time_scale` times slow answer flow control and chunks
    // that much later: the host waits longer before it resends (at most ten times its
    // timeouts, so a dead board is still given up on within minutes); the run itself
    // keeps the link's own timeouts.
    let timeouts = host.stretch_timeouts(opts.time_scale);
    let uploads = upload_sealed(host, &parts, sealer, clock, idle, |n, done, total| {
        on_event(&RunEvent::UploadProgress {
            node: n.raw(),
            done,
            total,
        })
    });
    (host.flow_timeout_us, host.response_timeout_us) = timeouts;
    let uploads = uploads?;
    for u in &uploads {
        on_event(&RunEvent::Uploaded {
            node: u.node,
            bytes: u.bytes,
        });
    }
    let stats_before = host.stats();
    let t_begin = clock.now_us();
    let mut s = Session::new(host, clock, idle, *opts, nodes, t_begin);
    let duration_s = f64::from(plan.header.duration_s);
    let fault = s.drive(duration_s, on_event)?;
    let stop_us = s.now_us;
    let ending = conclude(&mut s, fault, on_event)?;
    let stats = s.host.stats();
    let run_s = s.now_us.saturating_sub(t_begin) as f64 * 1e-6 / opts.time_scale as f64;
    let outcome = match ending.fault {
        None => Outcome::Completed,
        Some(fault) => Outcome::Stopped {
            at_plan_s: s.start_us.map_or(-1.0, |t0| {
                (stop_us as f64 - t0 as f64) * 1e-6 / opts.time_scale as f64
            }),
            all_safe_in_time: ending.all_safe,
            fault,
        },
    };
    let mut report = report::analyse(
        plan,
        &report::RunLog {
            log: &s.log,
            gaps: &s.gaps,
            concluded_us: ending.completed_at_us,
            start_us: s.start_us,
            start_tick: s.start_tick,
            safe_after: &ending.safe_after,
            uploads: &uploads,
            bus_samples: &s.bus_samples,
        },
        opts,
        outcome,
    );
    report.duration_s = run_s;
    report.not_at_rest = ending.not_at_rest;
    report.add_bus_load(stats_before, stats, run_s);
    Ok(report)
}

/// How the boards were left after the run's phases.
struct Ending {
    /// The fault that stopped the run.
    fault: Option<RunFault>,
    /// After a stop: per board, host us from the first stop frame to safe.
    safe_after: std::collections::BTreeMap<u8, u64>,
    /// After a stop: whether every remaining board was safe within the deadline.
    all_safe: bool,
    /// After a completed run: host time it completed at.
    completed_at_us: Option<u64>,
    /// After a completed run: boards that never confirmed drives off and
    /// pre-operational.
    not_at_rest: Vec<u8>,
}

/// After the phases: on a fault, stop every board and time how fast each was safe;
/// after a completed run, leave the system at rest (drives off, configuration state,
/// each board's heartbeat shows it; commands resent when lost).
fn conclude<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)>(
    s: &mut Session<'_, C, K, I>,
    fault: Option<RunFault>,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<Ending, RunError> {
    let mut ending = Ending {
        fault: None,
        safe_after: Default::default(),
        all_safe: true,
        completed_at_us: None,
        not_at_rest: Vec::new(),
    };
    if let Some(f) = fault {
        on_event(&RunEvent::Fault(f.clone()));
        let stop_from = s.log.len();
        ending.safe_after = s.stop_all(&f)?;
        // An abort's reason may arrive only with the safe reports.
        let f = match f {
            RunFault::Aborted { node } => s.abort_reason(node, stop_from).unwrap_or(f),
            f => f,
        };
        let lost = f.lost_node();
        let deadline = s.host_us(s.opts.safe_deadline_us);
        ending.all_safe = s.nodes.iter().all(|n| {
            Some(n.raw()) == lost
                || ending
                    .safe_after
                    .get(&n.raw())
                    .is_some_and(|&t| t <= deadline)
        });
        ending.fault = Some(f);
    } else {
        ending.completed_at_us = Some(s.now_us);
        for n in s.nodes.clone() {
            if !s.rest(n)? {
                ending.not_at_rest.push(n.raw());
            }
        }
    }
    Ok(ending)
}

/// Run `plan` on the boards on SocketCAN interface `iface`; `host_faults` drops and
/// duplicates frames at the host side (both directions; [`FaultConfig::NONE`] for a
/// plain run). Between steps the host sleeps [`host_link::socket::nap_for`] the run's
/// time scale ([`host_link::socket::in_scaled_time`]).
pub fn run_socketcan(
    iface: &str,
    plan: &Plan,
    sealer: &mut Sealer,
    opts: &RunOptions,
    host_faults: FaultConfig,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    let sock = host_link::socket::open(iface).map_err(|source| {
        RunError::Upload(UploadError::Open {
            iface: iface.to_string(),
            source,
        })
    })?;
    let can = FaultyCan::new(sock, host_faults);
    host_link::socket::in_scaled_time(can, opts.time_scale, |host, clock, mut idle| {
        execute(host, clock, &mut idle, plan, sealer, opts, on_event)
    })
}
