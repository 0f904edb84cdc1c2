//! The phases of a run, one function each, in the order [`Phase`] lists them. A phase
//! either completes or ends the run with the fault that stopped it ([`Halt`]).

use host_link::client::{self, Retry};
use host_link::{Clock, HostLink, LinkError, Received};
use protocol::endpoint::NmtConfirm;
use protocol::messages::{
    DriveState, ExecCommand, ExecState, NmtCommand, NodeState, ParamId, UploadTrust,
};
use protocol::{Message, MessageClass, NodeId};

use super::error::{LatchedBoard, RunError};
use super::event::{Phase, RunEvent};
use super::fault::{ArmFailure, RunFault};
use super::options::RunOptions;
use super::session::Session;

/// Why a phase did not complete: a fault (the run is stopped and reported) or an error
/// (the run cannot go on at all).
pub(super) enum Halt {
    Fault(RunFault),
    Error(RunError),
}

impl From<LinkError> for Halt {
    fn from(e: LinkError) -> Self {
        Halt::Error(RunError::Link(e))
    }
}

/// NMT commands are resent every 300 ms of board time, up to 5 times.
const NMT_RETRY: Retry = Retry {
    tries: 5,
    timeout_us: 300_000,
};
/// Parameter reads during a run: resent every 200 ms of board time, up to 5 times.
const PARAM_RETRY: Retry = Retry {
    tries: 5,
    timeout_us: 200_000,
};
/// `StartAtTick` is resent when no `Armed` came within 30 ms (board time), 3 tries.
const ARM_RETRY: Retry = Retry {
    tries: 3,
    timeout_us: 30_000,
};
/// A board not yet ready for motion is asked again after this long, board us.
const READY_POLL_US: u64 = 100_000;

/// [`Phase::Discovery`]: a heartbeat from every board (which shows its latched
/// faults and who can upload to it) before anything is sent to any of them. Each
/// board's upload trust, in `nodes` order.
pub(super) fn discover<C: embedded_can::nb::Can>(
    host: &mut HostLink<C>,
    clock: &mut impl Clock,
    idle: &mut impl FnMut(u64),
    nodes: &[NodeId],
    opts: &RunOptions,
) -> Result<Vec<(u8, UploadTrust)>, RunError> {
    let mut missing = Vec::new();
    let mut latched = Vec::new();
    let mut trust = Vec::new();
    let start = clock.now_us();
    let limit = opts.discovery_timeout_us * opts.time_scale;
    for &n in nodes {
        let left = limit.saturating_sub(clock.now_us() - start);
        let heartbeat = host.wait_for(clock, left, idle, |m| {
            m.node == n && m.class == MessageClass::Heartbeat
        });
        match heartbeat.as_ref().map(Received::message) {
            None => missing.push(n.raw()),
            Some(Ok(Message::Heartbeat(h))) => {
                trust.push((n.raw(), h.trust));
                if !opts.clear_faults && (!h.faults.is_empty() || h.drive == DriveState::Fault) {
                    latched.push(LatchedBoard {
                        node: n.raw(),
                        faults: h.faults,
                    });
                }
            }
            Some(_) => {}
        }
    }
    if !missing.is_empty() {
        return Err(RunError::Missing(missing));
    }
    if !latched.is_empty() {
        return Err(RunError::LatchedFaults(latched));
    }
    Ok(trust)
}

impl<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> Session<'_, C, K, I> {
    /// Every phase from clearing faults to the end of the motion; the first fault.
    pub fn drive(
        &mut self,
        duration_s: f64,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<Option<RunFault>, RunError> {
        let result = self.phases(duration_s, on_event);
        match result {
            Ok(()) => Ok(None),
            Err(Halt::Fault(f)) => Ok(Some(f)),
            Err(Halt::Error(e)) => Err(e),
        }
    }

    fn phases(&mut self, duration_s: f64, on_event: &mut dyn FnMut(&RunEvent)) -> Result<(), Halt> {
        if self.opts.clear_faults {
            on_event(&RunEvent::Phase(Phase::ClearingFaults));
            self.for_each_node(|s, n| s.confirm(n, CLEAR))?;
        }
        // Faults reported from here on stop the run (the ones just cleared do not).
        let fresh = self.log.len();
        on_event(&RunEvent::Phase(Phase::BringUp));
        self.for_each_node(|s, n| s.confirm(n, BRING_UP))?;
        on_event(&RunEvent::Phase(Phase::Homing));
        self.for_each_node(|s, n| s.wait_ready(n, fresh))?;
        on_event(&RunEvent::Phase(Phase::Arming));
        let arm_from = self.arm_all()?;
        let t0_us = self.wait_for_start(arm_from)?;
        on_event(&RunEvent::Started { at_us: t0_us });
        on_event(&RunEvent::Phase(Phase::Executing));
        self.monitor_motion(t0_us, duration_s, on_event)
    }

    fn for_each_node(
        &mut self,
        mut f: impl FnMut(&mut Self, NodeId) -> Result<(), Halt>,
    ) -> Result<(), Halt> {
        for n in self.nodes.clone() {
            f(self, n)?;
        }
        Ok(())
    }

    /// Send `nmt`'s commands to `node` until a heartbeat confirms them.
    fn confirm(&mut self, node: NodeId, nmt: NmtConfirm<'_>) -> Result<(), Halt> {
        if client::nmt_until(self, node, nmt, NMT_RETRY)? {
            Ok(())
        } else {
            Err(Halt::Fault(RunFault::NoBringUp { node: node.raw() }))
        }
    }

    /// Drives disabled and pre-operational, seen in a heartbeat; false if the board
    /// never showed it.
    pub fn rest(&mut self, node: NodeId) -> Result<bool, LinkError> {
        client::nmt_until(self, node, REST, NMT_RETRY)
    }

    /// [`Phase::Homing`]: ask `node` for `ReadyForMotion` until it says 1, watching
    /// for faults reported since `log[fresh]`.
    fn wait_ready(&mut self, node: NodeId, fresh: usize) -> Result<(), Halt> {
        let end = self.clock.now_us() + self.host_us(self.opts.ready_timeout_us);
        loop {
            if client::read_u32(self, node, ParamId::ReadyForMotion, PARAM_RETRY)? == Some(1) {
                return Ok(());
            }
            if let Some(f) = self.check(fresh) {
                return Err(Halt::Fault(f));
            }
            if self.now_us >= end {
                return Err(Halt::Fault(RunFault::NotReady { node: node.raw() }));
            }
            let from = self.log.len();
            self.run_until(READY_POLL_US, from, |_| false)?;
        }
    }

    /// [`Phase::Arming`]: `StartAtTick` on one common tick to every board, each
    /// confirmed by its `Armed` status; the log index arming began at.
    fn arm_all(&mut self) -> Result<usize, Halt> {
        self.start_tick = self.sync.tick() + self.opts.start_lead_ticks;
        let arm_from = self.log.len();
        let start = Message::ExecCommand(ExecCommand::StartAtTick {
            tick: self.start_tick,
        });
        for n in self.nodes.clone() {
            let mut armed = false;
            for _ in 0..ARM_RETRY.tries {
                let from = self.log.len();
                client::Exchange::send(self, n, &start)?;
                let is_armed = |log: &[Received]| {
                    log.iter().any(|r| {
                        r.node == n
                            && matches!(r.message(), Ok(Message::ExecStatus(st)) if st.state == ExecState::Armed)
                    })
                };
                if self.run_until(ARM_RETRY.timeout_us, from, is_armed)? {
                    armed = true;
                    break;
                }
            }
            if !armed {
                let state = self.last_status(n, arm_from);
                return Err(Halt::Fault(RunFault::NotArmed {
                    node: n.raw(),
                    state: state.map_or(ArmFailure::NoAnswer, ArmFailure::Reported),
                }));
            }
        }
        Ok(arm_from)
    }

    /// The last execution state `node` reported from `log[from]` on.
    fn last_status(&self, node: NodeId, from: usize) -> Option<ExecState> {
        self.log[from..]
            .iter()
            .rev()
            .find_map(|r| match r.message() {
                Ok(Message::ExecStatus(st)) if r.node == node => Some(st.state),
                _ => None,
            })
    }

    /// Until the start tick goes out, watching for faults; the host time it went out
    /// at, plan time 0 (the boards start on its arrival).
    fn wait_for_start(&mut self, arm_from: usize) -> Result<u64, Halt> {
        if self.sync.tick() >= self.start_tick {
            return Err(Halt::Fault(RunFault::NotArmed {
                node: 0,
                state: ArmFailure::LeadTooShort,
            }));
        }
        while self.sync.tick() < self.start_tick {
            self.step()?;
            if let Some(f) = self.check(arm_from) {
                return Err(Halt::Fault(f));
            }
        }
        let t0 = self.sync.sent_at_us(self.start_tick).unwrap_or(self.now_us);
        self.start_us = Some(t0);
        Ok(t0)
    }

    /// [`Phase::Executing`]: until every board reports `Done` (or a fault, or the
    /// plan's duration and the finish margin passed), with progress every 0.1 s of
    /// plan time.
    fn monitor_motion(
        &mut self,
        t0_us: u64,
        duration_s: f64,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<(), Halt> {
        let end = t0_us + self.host_us((duration_s * 1e6) as u64 + self.opts.finish_margin_us);
        let mut checked = self.log.len();
        let mut done: Vec<NodeId> = Vec::new();
        let mut last_progress = 0.0;
        loop {
            self.step()?;
            if let Some(f) = self.check(checked) {
                return Err(Halt::Fault(f));
            }
            for r in &self.log[checked..] {
                if let Ok(Message::ExecStatus(st)) = r.message()
                    && st.state == ExecState::Done
                    && !done.contains(&r.node)
                {
                    done.push(r.node);
                }
            }
            checked = self.log.len();
            if self.nodes.iter().all(|n| done.contains(n)) {
                return Ok(());
            }
            if self.now_us >= end {
                return Err(Halt::Fault(RunFault::Timeout));
            }
            let t = self.board_s(self.now_us.saturating_sub(t0_us));
            if t >= last_progress + 0.1 {
                last_progress = t;
                on_event(&RunEvent::Progress {
                    t_s: t.min(duration_s),
                    duration_s,
                });
            }
        }
    }
}

/// Latched faults cleared.
const CLEAR: NmtConfirm<'static> = NmtConfirm {
    commands: &[NmtCommand::ClearFaults],
    reached: |h| h.faults.is_empty() && h.drive != DriveState::Fault,
};
/// Operational with drives enabled.
const BRING_UP: NmtConfirm<'static> = NmtConfirm {
    commands: &[NmtCommand::EnterOperational, NmtCommand::EnableDrives],
    reached: |h| h.state == NodeState::Operational && h.drive == DriveState::Enabled,
};
/// Drives disabled and pre-operational.
const REST: NmtConfirm<'static> = NmtConfirm {
    commands: &[NmtCommand::DisableDrives, NmtCommand::EnterPreOperational],
    reached: |h| h.state == NodeState::PreOperational && h.drive != DriveState::Enabled,
};
