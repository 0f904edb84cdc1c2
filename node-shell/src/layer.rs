//! Applications built on another one: a [`Layer`] changes a few [`Application`] calls
//! of an inner application (a firmware receiver added to a control application, a
//! content check added to the shell alone) and every other call reaches the inner one
//! unchanged, through the blanket `impl<L: Layer> Application for L`. A method added to
//! [`Application`] is forwarded by a default here, so a layer cannot drop it.

use protocol::BulkRequest;
use protocol::messages::{
    BulkResponse, ExecCommand, ExecStatus, Faults, NackReason, NodeState, ParamError, ParamId,
    ParamValue, Setpoint,
};

use crate::{AppContext, Application, TimeBase};

/// An application that wraps [`Layer::Inner`]: override the calls the layer changes;
/// the defaults forward to the inner application.
pub trait Layer {
    /// The wrapped application.
    type Inner: Application;
    /// The wrapped application.
    fn inner(&self) -> &Self::Inner;
    /// The wrapped application, mutably.
    fn inner_mut(&mut self) -> &mut Self::Inner;

    /// [`Application::read_param`].
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        self.inner().read_param(id)
    }
    /// [`Application::write_param`].
    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        state: NodeState,
    ) -> Result<(), ParamError> {
        self.inner_mut().write_param(id, value, state)
    }
    /// [`Application::enter_safe_state`].
    fn enter_safe_state(&mut self, faults: Faults) {
        self.inner_mut().enter_safe_state(faults)
    }
    /// [`Application::enable_drives`].
    fn enable_drives(&mut self) -> Result<(), Faults> {
        self.inner_mut().enable_drives()
    }
    /// [`Application::on_setpoint`].
    fn on_setpoint(&mut self, setpoint: &Setpoint) {
        self.inner_mut().on_setpoint(setpoint)
    }
    /// [`Application::on_exec`].
    fn on_exec(&mut self, command: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        self.inner_mut().on_exec(command, plan)
    }
    /// [`Application::on_plan_committed`].
    fn on_plan_committed(&mut self, plan: &[u8]) {
        self.inner_mut().on_plan_committed(plan)
    }
    /// [`Application::check_plan`].
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        self.inner().check_plan(payload)
    }
    /// [`Application::record_plan_counter`].
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        self.inner_mut().record_plan_counter(counter)
    }
    /// [`Application::faults`].
    fn faults(&self) -> Faults {
        self.inner().faults()
    }
    /// [`Application::firmware_upload_open`].
    fn firmware_upload_open(&self) -> bool {
        self.inner().firmware_upload_open()
    }
    /// [`Application::on_firmware_request`].
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        self.inner_mut().on_firmware_request(request)
    }
    /// [`Application::poll`].
    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        self.inner_mut().poll(now_us, ctx)
    }
    /// [`Application::next_work_us`].
    fn next_work_us(&self) -> Option<u64> {
        self.inner().next_work_us()
    }
    /// [`Application::time_base`].
    fn time_base(&self) -> TimeBase {
        self.inner().time_base()
    }
}

impl<L: Layer> Application for L {
    fn read_param(&self, id: ParamId) -> Result<ParamValue, ParamError> {
        Layer::read_param(self, id)
    }
    fn write_param(
        &mut self,
        id: ParamId,
        value: ParamValue,
        state: NodeState,
    ) -> Result<(), ParamError> {
        Layer::write_param(self, id, value, state)
    }
    fn enter_safe_state(&mut self, faults: Faults) {
        Layer::enter_safe_state(self, faults)
    }
    fn enable_drives(&mut self) -> Result<(), Faults> {
        Layer::enable_drives(self)
    }
    fn on_setpoint(&mut self, setpoint: &Setpoint) {
        Layer::on_setpoint(self, setpoint)
    }
    fn on_exec(&mut self, command: &ExecCommand, plan: Option<&[u8]>) -> ExecStatus {
        Layer::on_exec(self, command, plan)
    }
    fn on_plan_committed(&mut self, plan: &[u8]) {
        Layer::on_plan_committed(self, plan)
    }
    fn check_plan(&self, payload: &[u8]) -> Result<(), NackReason> {
        Layer::check_plan(self, payload)
    }
    fn record_plan_counter(&mut self, counter: u32) -> Result<(), NackReason> {
        Layer::record_plan_counter(self, counter)
    }
    fn faults(&self) -> Faults {
        Layer::faults(self)
    }
    fn on_firmware_request(&mut self, request: &BulkRequest<'_>) -> Option<BulkResponse> {
        Layer::on_firmware_request(self, request)
    }
    fn firmware_upload_open(&self) -> bool {
        Layer::firmware_upload_open(self)
    }
    fn poll(&mut self, now_us: u64, ctx: &mut AppContext<'_>) {
        Layer::poll(self, now_us, ctx)
    }
    fn next_work_us(&self) -> Option<u64> {
        Layer::next_work_us(self)
    }
    fn time_base(&self) -> TimeBase {
        Layer::time_base(self)
    }
}
