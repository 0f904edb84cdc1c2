//! Runs on the simulated system in this process ([`system_sim::SimWorld`]): the same
//! [`execute`](super::execute) as on a real bus, on simulated time, with fault
//! injection.

use std::cell::Cell;

use host_link::HostLink;
use protocol::plan::Plan;
use system_sim::{Injection, SimWorld};
use virtual_can::FaultConfig;

use super::error::RunError;
use super::event::RunEvent;
use super::execute::execute;
use super::options::RunOptions;
use super::report::RunReport;
use crate::sealer::Sealer;

/// Run `plan` on the simulated system ([`system_sim::SystemSim`]) on the in-process
/// bus, with `inject`ed faults. Simulated time advances [`system_sim::SIM_STEP_US`]
/// per host step.
pub fn run_in_process(
    plan: &Plan,
    sealer: &mut Sealer,
    opts: &RunOptions,
    inject: &Injection,
    on_event: &mut dyn FnMut(&RunEvent),
) -> Result<RunReport, RunError> {
    InProcessSystem::new(plan)?.run(plan, sealer, opts, inject, on_event)
}

/// The in-process system of [`run_in_process`] and the host's port on its bus, kept
/// between runs: a stopped run can be followed by another from where the boards
/// stopped (their faults still latched).
pub struct InProcessSystem {
    world: SimWorld,
    host: HostLink<virtual_can::VirtualCan>,
}

impl InProcessSystem {
    /// The boards at rest at `plan`'s first step, with plan slots large enough for it.
    pub fn new(plan: &Plan) -> Result<Self, RunError> {
        let largest = crate::upload::split_plan(plan)?
            .iter()
            .map(|p| p.bytes.len())
            .max()
            .unwrap_or(0);
        // Room for the largest part and its signature trailer.
        let capacity = (largest + protocol::auth::TRAILER_LEN).max(1024);
        let (world, port) = SimWorld::new(plan, capacity)?;
        Ok(InProcessSystem {
            world,
            host: HostLink::new(port),
        })
    }

    /// Run `plan` with `inject`ed faults (the bus faults for this run only).
    pub fn run(
        &mut self,
        plan: &Plan,
        sealer: &mut Sealer,
        opts: &RunOptions,
        inject: &Injection,
        on_event: &mut dyn FnMut(&RunEvent),
    ) -> Result<RunReport, RunError> {
        self.world.set_faults(inject.bus);
        let started = Cell::new(None::<u64>);
        let mut events = |e: &RunEvent| {
            if let RunEvent::Started { at_us } = e {
                started.set(Some(*at_us));
            }
            on_event(e);
        };
        // One simulated clock for host and boards: telemetry arrives when it was taken.
        let opts = RunOptions {
            max_clock_offset_us: 0,
            ..*opts
        };
        let report = {
            let (mut clock, mut idle) = self.world.run_parts(inject, &started);
            execute(
                &mut self.host,
                &mut clock,
                &mut idle,
                plan,
                sealer,
                &opts,
                &mut events,
            )
        };
        self.world.set_faults(FaultConfig::NONE);
        report
    }
}
