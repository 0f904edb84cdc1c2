//! [`SimWorld`]: the simulated system on its in-memory bus in simulated time, with the
//! faults a test or an operator injects into a run ([`Injection`]): a board losing
//! power, the host stalling while the boards run on, bus faults.

use std::cell::Cell;

use host_link::Clock;
use protocol::NodeId;
use protocol::plan::Plan;
use virtual_can::{FaultConfig, VirtualBus, VirtualCan};

use crate::system::{SimError, SystemSim};

/// Simulated time per host step of an in-process run, us.
pub const SIM_STEP_US: u64 = 20;

/// Faults injected into an in-process run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Injection {
    /// Cut the power of board `node` at plan time `t_s`.
    pub kill: Option<(NodeId, f64)>,
    /// The host stalls at plan time `.0` for `.1` seconds: it sends and reads nothing
    /// while the boards run on (heartbeat loss on the boards' side).
    pub host_stall: Option<(f64, f64)>,
    /// Bus faults (drops, duplicates, reordering, bit flips, with their seed) from the
    /// start, upload included.
    pub bus: FaultConfig,
}

impl Default for Injection {
    fn default() -> Self {
        Injection {
            kill: None,
            host_stall: None,
            bus: FaultConfig::NONE,
        }
    }
}

/// A simulated clock that fault injection can move forward (a host stall): every read
/// advances it by one host step.
pub struct SharedClock<'a> {
    now_us: &'a Cell<u64>,
    step_us: u64,
}

impl Clock for SharedClock<'_> {
    fn now_us(&mut self) -> u64 {
        self.now_us.set(self.now_us.get() + self.step_us);
        self.now_us.get()
    }
}

/// The simulated system on its bus, kept between runs: a stopped run can be followed
/// by another from where the boards stopped (their faults still latched). Host and
/// boards share one simulated clock, so telemetry arrives when it was taken.
pub struct SimWorld {
    bus: VirtualBus,
    sim: SystemSim,
    /// Simulated time, us, shared by host and boards.
    time_us: Cell<u64>,
}

impl SimWorld {
    /// The boards at rest at `plan`'s first step, with plan slots of `plan_capacity`
    /// bytes, and the host's port on their bus (attached before the boards', which
    /// fixes the bus's delivery order and so makes runs repeatable).
    pub fn new(plan: &Plan, plan_capacity: usize) -> Result<(Self, VirtualCan), SimError> {
        let bus = VirtualBus::default();
        let host = bus.attach();
        let sim = SystemSim::new(&bus, plan, plan_capacity)?;
        let world = SimWorld {
            bus,
            sim,
            time_us: Cell::new(0),
        };
        Ok((world, host))
    }

    /// Bus faults from now on.
    pub fn set_faults(&self, faults: FaultConfig) {
        self.bus.set_faults(faults);
    }

    /// The host's clock and its idle step for one run with `inject`ed kills and
    /// stalls: the idle step runs the boards; plan times count from the host time in
    /// `started` (the start tick), and nothing is injected before it is set.
    pub fn run_parts<'a>(
        &'a mut self,
        inject: &Injection,
        started: &'a Cell<Option<u64>>,
    ) -> (SharedClock<'a>, impl FnMut(u64) + 'a) {
        let time_us = &self.time_us;
        let sim = &mut self.sim;
        let clock = SharedClock {
            now_us: time_us,
            step_us: SIM_STEP_US,
        };
        let mut stall = inject.host_stall;
        let kill = inject.kill;
        let idle = move |now: u64| {
            let plan_us = |t_s: f64| started.get().map(|t0| t0 + (t_s * 1e6) as u64);
            if let Some((node, t_s)) = kill
                && plan_us(t_s).is_some_and(|t| now >= t)
            {
                sim.kill(node);
            }
            sim.poll(now);
            if let Some((at_s, for_s)) = stall
                && plan_us(at_s).is_some_and(|t| now >= t)
            {
                // The boards run on while the host is away; its clock jumps.
                stall = None;
                let end = now + (for_s * 1e6) as u64;
                let mut t = now;
                while t < end {
                    t += SIM_STEP_US;
                    sim.poll(t);
                }
                time_us.set(end);
            }
        };
        (clock, idle)
    }
}
