//! Request/response on top of [`HostLink`]: a request is resent until its answer
//! comes ([`Retry`]), answers are matched as [`protocol::endpoint`] pairs them, and
//! NMT commands count as done when a heartbeat shows the state they lead to.
//!
//! The functions work on any [`Exchange`]: [`Polled`] is a [`HostLink`] with a clock
//! and an idle step (what uploads and firmware updates use); a host that keeps a
//! schedule of its own while it waits (the sync ticks and the reception log of a run)
//! implements [`Exchange`] over that schedule.

use protocol::endpoint::{Endpoint, NmtConfirm, ParamAccess};
use protocol::messages::{ParamError, ParamId, ParamRequest, ParamValue};
use protocol::{Message, NodeId};

use crate::{Clock, HostLink, LinkError, Received};

/// How a request is retried: sent up to `tries` times, each time waiting up to
/// `timeout_us` (in the exchange's time) for the answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Retry {
    /// Sends at most.
    pub tries: u32,
    /// Wait for the answer after each send, us.
    pub timeout_us: u64,
}

/// A host's conversation with the nodes: send, and let time pass until a message
/// arrives.
pub trait Exchange {
    /// Send `message` to `node` (broadcast for node 0).
    fn send(&mut self, node: NodeId, message: &Message<'_>) -> Result<(), LinkError>;

    /// Let up to `timeout_us` pass; the first message received meanwhile that
    /// satisfies `pred`, if any.
    fn wait_message(
        &mut self,
        timeout_us: u64,
        pred: &mut dyn FnMut(&Received) -> bool,
    ) -> Result<Option<Received>, LinkError>;
}

/// A [`HostLink`] driven by a clock and an idle step (on a simulated bus the idle step
/// runs the simulated nodes).
pub struct Polled<'a, C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> {
    /// The link.
    pub host: &'a mut HostLink<C>,
    /// Its time.
    pub clock: &'a mut K,
    /// What runs while it waits.
    pub idle: &'a mut I,
}

impl<C: embedded_can::nb::Can, K: Clock, I: FnMut(u64)> Exchange for Polled<'_, C, K, I> {
    fn send(&mut self, node: NodeId, message: &Message<'_>) -> Result<(), LinkError> {
        self.host.send(node, message)
    }

    fn wait_message(
        &mut self,
        timeout_us: u64,
        pred: &mut dyn FnMut(&Received) -> bool,
    ) -> Result<Option<Received>, LinkError> {
        Ok(self.host.wait_for(self.clock, timeout_us, self.idle, pred))
    }
}

/// Send `request` to `node` until the answer [`Endpoint::answer`] recognises comes;
/// `None` when every try went unanswered.
pub fn request<E: Endpoint>(
    x: &mut (impl Exchange + ?Sized),
    node: NodeId,
    request: E::Request,
    retry: Retry,
) -> Result<Option<E::Response>, LinkError> {
    let message = E::message(&request);
    for _ in 0..retry.tries {
        x.send(node, &message)?;
        let mut answer = None;
        x.wait_message(retry.timeout_us, &mut |r| {
            if r.node != node || r.class != E::RESPONSE {
                return false;
            }
            answer = r.message().ok().and_then(|m| E::answer(&request, &m));
            answer.is_some()
        })?;
        if answer.is_some() {
            return Ok(answer);
        }
    }
    Ok(None)
}

/// Read parameter `id` of `node`: its value or the node's refusal; `None` when no
/// answer came.
pub fn read_param(
    x: &mut (impl Exchange + ?Sized),
    node: NodeId,
    id: ParamId,
    retry: Retry,
) -> Result<Option<Result<ParamValue, ParamError>>, LinkError> {
    Ok(request::<ParamAccess>(x, node, ParamRequest::Read(id), retry)?.map(|p| p.result))
}

/// Read the u32 parameter `id` of `node`; `None` when no answer came or the answer is
/// not a u32 value.
pub fn read_u32(
    x: &mut (impl Exchange + ?Sized),
    node: NodeId,
    id: ParamId,
    retry: Retry,
) -> Result<Option<u32>, LinkError> {
    Ok(match read_param(x, node, id, retry)? {
        Some(Ok(ParamValue::U32(v))) => Some(v),
        _ => None,
    })
}

/// Write `value` to parameter `id` of `node`: the value the node reports back or its
/// refusal; `None` when no answer came.
pub fn write_param(
    x: &mut (impl Exchange + ?Sized),
    node: NodeId,
    id: ParamId,
    value: ParamValue,
    retry: Retry,
) -> Result<Option<Result<ParamValue, ParamError>>, LinkError> {
    let req = ParamRequest::Write(id, value);
    Ok(request::<ParamAccess>(x, node, req, retry)?.map(|p| p.result))
}

/// Send `nmt.commands` to `node` until one of its heartbeats confirms them (NMT
/// commands are idempotent); false when no heartbeat did within the tries.
pub fn nmt_until(
    x: &mut (impl Exchange + ?Sized),
    node: NodeId,
    nmt: NmtConfirm<'_>,
    retry: Retry,
) -> Result<bool, LinkError> {
    for _ in 0..retry.tries {
        for &c in nmt.commands {
            x.send(node, &Message::Nmt(c))?;
        }
        let seen = x.wait_message(retry.timeout_us, &mut |r| {
            r.node == node && r.message().is_ok_and(|m| nmt.confirmed_by(&m))
        })?;
        if seen.is_some() {
            return Ok(true);
        }
    }
    Ok(false)
}
