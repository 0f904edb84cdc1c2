//! Parameter read and write: the shell's own parameters (plan CRC and length,
//! upload counter, heartbeat period, host timeout, firmware version), the rest from
//! the application after the type and read-only checks.

use embedded_can::Frame;
use protocol::messages::{
    BulkTarget, ParamError, ParamId, ParamRequest, ParamResponse, ParamValue,
};

use crate::{Application, HOST_TIMEOUT_RANGE_MS, Node, NodeConfig};

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    pub(crate) fn on_param(&mut self, req: &ParamRequest) -> ParamResponse {
        let committed = self.plan.committed();
        let upload_counter = self.plan_upload_counter;
        let shell_value = |id: ParamId, cfg: &NodeConfig| -> Option<ParamValue> {
            Some(ParamValue::U32(match id {
                ParamId::PlanCrc32 => committed.map_or(0, |c| c.crc32),
                ParamId::PlanLength => committed.map_or(0, |c| c.len as u32),
                ParamId::UploadCounter(BulkTarget::Plan) => upload_counter,
                ParamId::HeartbeatPeriodMs => cfg.heartbeat_period_ms,
                ParamId::HostTimeoutMs => cfg.host_timeout_ms,
                ParamId::FirmwareVersion => {
                    u32::from_be_bytes([0, cfg.version[0], cfg.version[1], cfg.version[2]])
                }
                _ => return None,
            }))
        };
        match *req {
            ParamRequest::Read(id) => ParamResponse {
                id,
                result: shell_value(id, &self.config).map_or_else(|| self.app.read_param(id), Ok),
            },
            ParamRequest::Write(id, value) => {
                let result = if id.read_only() {
                    Err(ParamError::ReadOnly)
                } else if id.value_type() != value.value_type() {
                    Err(ParamError::WrongType)
                } else {
                    match (id, value) {
                        (ParamId::HeartbeatPeriodMs, ParamValue::U32(v)) => {
                            if (10..=10_000).contains(&v) {
                                self.config.heartbeat_period_ms = v;
                                Ok(value)
                            } else {
                                Err(ParamError::OutOfRange)
                            }
                        }
                        (ParamId::HostTimeoutMs, ParamValue::U32(v)) => {
                            if !HOST_TIMEOUT_RANGE_MS.contains(&v) {
                                Err(ParamError::OutOfRange)
                            } else if self.watchdog_armed() {
                                // Supervision is not loosened while it is in force.
                                Err(ParamError::WrongState)
                            } else {
                                self.config.host_timeout_ms = v;
                                Ok(value)
                            }
                        }
                        _ => self
                            .app
                            .write_param(id, value, self.state)
                            .and_then(|()| self.app.read_param(id)),
                    }
                };
                ParamResponse { id, result }
            }
        }
    }
}
