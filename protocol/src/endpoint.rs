//! Which message answers which request: the protocol's request/response pairs, next
//! to the messages, so every client matches answers the same way.
//!
//! | request (host -> node)        | answer (node -> host)                         |
//! |-------------------------------|-----------------------------------------------|
//! | `ParamRequest::Read(id)`      | `ParamResponse` with the same `id`            |
//! | `ParamRequest::Write(id, v)`  | `ParamResponse` with the same `id`            |
//! | `BulkRequest` (begin, chunk, commit, abort) | `BulkResponse` ([`crate::bulk`]) |
//! | `NmtCommand`                  | none: the node's next `Heartbeat` shows the state it reached ([`NmtConfirm`]) |
//!
//! A request may be resent when its answer is lost: parameter reads are idempotent,
//! parameter writes of the same value too, and so are the NMT commands a host resends
//! until a heartbeat confirms them (a resent `EnableDrives` on an enabled ARC board
//! enables its axes again, which aborts a plan in progress: send it before arming).

use crate::MessageClass;
use crate::messages::{Heartbeat, Message, NmtCommand, ParamId, ParamRequest, ParamResponse};

/// A request the host sends to one node, and the message that answers it.
pub trait Endpoint {
    /// What the host sends.
    type Request: Copy;
    /// What the node answers.
    type Response: Copy;
    /// The class the answer comes in.
    const RESPONSE: MessageClass;
    /// The message that carries `request`.
    fn message(request: &Self::Request) -> Message<'static>;
    /// The answer to `request` in `message`, if `message` is one.
    fn answer(request: &Self::Request, message: &Message<'_>) -> Option<Self::Response>;
}

/// A parameter read or write, answered by the node's `ParamResponse` for that id.
#[derive(Clone, Copy, Debug)]
pub struct ParamAccess;

impl Endpoint for ParamAccess {
    type Request = ParamRequest;
    type Response = ParamResponse;
    const RESPONSE: MessageClass = MessageClass::ParamResponse;

    fn message(request: &ParamRequest) -> Message<'static> {
        Message::ParamRequest(*request)
    }

    fn answer(request: &ParamRequest, message: &Message<'_>) -> Option<ParamResponse> {
        let id = param_id(request);
        match message {
            Message::ParamResponse(p) if p.id == id => Some(*p),
            _ => None,
        }
    }
}

/// The parameter a request accesses.
pub const fn param_id(request: &ParamRequest) -> ParamId {
    match *request {
        ParamRequest::Read(id) | ParamRequest::Write(id, _) => id,
    }
}

/// NMT commands and the heartbeat that confirms them: the node does not answer an NMT
/// command (it may refuse one silently, e.g. `EnterOperational` with faults latched);
/// its heartbeats show the state it is in, and a heartbeat that `reached` accepts is
/// the confirmation.
#[derive(Clone, Copy, Debug)]
pub struct NmtConfirm<'a> {
    /// The commands, sent in order.
    pub commands: &'a [NmtCommand],
    /// Whether a heartbeat shows the state the commands lead to.
    pub reached: fn(&Heartbeat) -> bool,
}

impl NmtConfirm<'_> {
    /// Whether `message` is a heartbeat that confirms the commands.
    pub fn confirmed_by(&self, message: &Message<'_>) -> bool {
        matches!(message, Message::Heartbeat(h) if (self.reached)(h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{DriveState, Faults, NodeState, ParamValue};

    #[test]
    fn a_param_response_answers_only_its_own_id() {
        let req = ParamRequest::Read(ParamId::PlanCrc32);
        let right = Message::ParamResponse(ParamResponse {
            id: ParamId::PlanCrc32,
            result: Ok(ParamValue::U32(7)),
        });
        let wrong = Message::ParamResponse(ParamResponse {
            id: ParamId::PlanLength,
            result: Ok(ParamValue::U32(7)),
        });
        assert_eq!(
            ParamAccess::answer(&req, &right).map(|p| p.result),
            Some(Ok(ParamValue::U32(7)))
        );
        assert_eq!(ParamAccess::answer(&req, &wrong), None);
        let write = ParamRequest::Write(ParamId::PlanLength, ParamValue::U32(1));
        assert!(ParamAccess::answer(&write, &wrong).is_some());
        assert_eq!(ParamAccess::message(&req), Message::ParamRequest(req));
    }

    #[test]
    fn nmt_is_confirmed_by_a_heartbeat_in_the_state() {
        let up = NmtConfirm {
            commands: &[NmtCommand::EnterOperational, NmtCommand::EnableDrives],
            reached: |h| h.state == NodeState::Operational && h.drive == DriveState::Enabled,
        };
        let hb = |state, drive| {
            Message::Heartbeat(Heartbeat {
                state,
                drive,
                uptime_s: 1,
                faults: Faults::NONE,
                trust: crate::messages::UploadTrust::Provisioned,
            })
        };
        assert!(up.confirmed_by(&hb(NodeState::Operational, DriveState::Enabled)));
        assert!(!up.confirmed_by(&hb(NodeState::Operational, DriveState::Disabled)));
        assert!(!up.confirmed_by(&Message::Nmt(NmtCommand::EnterOperational)));
    }
}
