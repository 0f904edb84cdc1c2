//! Plan uploads into the node's double-buffered plan store, through protocol's upload
//! session ([`protocol::bulk::BulkReceiver`]), and the routing of firmware transfers
//! to the application. No upload while executing with drives on or while stopped, and
//! none without an upload key; a commit checks the signature, then the application's
//! content check, has the application record the counter, and only then makes the
//! staging slot current.

use embedded_can::Frame;
use protocol::BulkRequest;
use protocol::NodeId;
use protocol::auth::KeyRing;
use protocol::messages::{BulkResponse, BulkTarget, DriveState, NackReason, NodeState};

use crate::{Application, Node};

/// An open upload with no progress (no acked `Begin` or chunk) for this long, board
/// time, is dropped when another `Begin` comes: its host is gone. Three times a
/// host's whole retry budget for one request (host-link: 20 tries of 500 ms), so a
/// live upload is never taken over.
pub const UPLOAD_IDLE_TIMEOUT_US: u64 = 30_000_000;

/// The commit check of plan uploads: the signature with the key the trailer names,
/// then the content inside (`check`, the application's). Returns the payload length
/// and the counter to record.
fn check_plan_upload(
    keys: &KeyRing,
    node: NodeId,
    last_counter: u32,
    content: &[u8],
    check: impl FnOnce(&[u8]) -> Result<(), NackReason>,
) -> Result<(usize, u32), NackReason> {
    let opened = keys.open(BulkTarget::Plan, node, last_counter, content)?;
    check(opened.payload)?;
    Ok((opened.payload.len(), opened.counter))
}

impl<'s, A: Application, F: Frame> Node<'s, A, F> {
    /// Where the committed plan is (slot, length, CRC-32).
    pub fn committed_plan(&self) -> Option<protocol::bulk::Committed> {
        self.plan.committed()
    }

    /// The committed plan, if any (without its signature trailer).
    pub fn plan(&self) -> Option<&[u8]> {
        self.plan.current()
    }

    /// The committed plan content as uploaded (signature trailer included).
    pub fn plan_content(&self) -> Option<&[u8]> {
        self.plan.current_content()
    }

    /// Last upload counter accepted for plans (0 when none).
    pub fn upload_counter(&self) -> u32 {
        self.plan_upload_counter
    }

    /// Raise the plan upload counter to `counter` (never lowers it): a board that
    /// keeps the counter in non-volatile storage restores it at boot.
    pub fn restore_upload_counter(&mut self, counter: u32) {
        self.plan_upload_counter = self.plan_upload_counter.max(counter);
    }

    /// The target of the open upload, if any (a firmware one first: it is the one the
    /// bus's chunks go to).
    fn open_upload(&self) -> Option<BulkTarget> {
        if self.firmware_transfer && self.app.firmware_upload_open() {
            Some(BulkTarget::Firmware)
        } else if self.plan.in_progress() {
            Some(BulkTarget::Plan)
        } else {
            None
        }
    }

    /// The rule for a `Begin` while an upload is open (a `Begin` is not
    /// authenticated): an upload idle for [`UPLOAD_IDLE_TIMEOUT_US`] is dropped (its
    /// host is gone); otherwise one of the other target is not interrupted (`Busy`),
    /// and one of the same target only by itself again (the session's rule).
    fn admit_begin(&mut self, target: BulkTarget, now_us: u64) -> Result<(), NackReason> {
        let Some(open) = self.open_upload() else {
            return Ok(());
        };
        if now_us.saturating_sub(self.upload_progress_us) > UPLOAD_IDLE_TIMEOUT_US {
            let _ = self.plan.handle(&BulkRequest::Abort);
            if self.firmware_transfer {
                let _ = self.app.on_firmware_request(&BulkRequest::Abort);
            }
            return Ok(());
        }
        if open != target {
            return Err(NackReason::Busy);
        }
        Ok(())
    }

    pub(crate) fn on_bulk(&mut self, req: &BulkRequest<'_>, now_us: u64) -> BulkResponse {
        let response = self.bulk_request(req, now_us);
        if matches!(req, BulkRequest::Begin { .. } | BulkRequest::Chunk { .. })
            && matches!(response, BulkResponse::Ack { .. })
        {
            self.upload_progress_us = now_us;
        }
        response
    }

    fn bulk_request(&mut self, req: &BulkRequest<'_>, now_us: u64) -> BulkResponse {
        // No uploads while executing with drives on: the plan being run must not change.
        let busy = self.state == NodeState::Operational && self.drive == DriveState::Enabled;
        if busy && !matches!(req, BulkRequest::Abort) || self.state == NodeState::Stopped {
            return self.refuse(NackReason::WrongState);
        }
        if let BulkRequest::Begin { target, .. } = req
            && let Err(reason) = self.admit_begin(*target, now_us)
        {
            return self.refuse(reason);
        }
        let to_firmware = match req {
            BulkRequest::Begin { target, .. } => *target == BulkTarget::Firmware,
            BulkRequest::Activate => true,
            _ => self.firmware_transfer,
        };
        if to_firmware {
            let response = self
                .app
                .on_firmware_request(req)
                .unwrap_or(BulkResponse::Nack {
                    reason: NackReason::BadTarget,
                    next_offset: 0,
                });
            // Only an accepted Begin opens a firmware transfer: a refused one leaves
            // an open plan upload routed to the plan store.
            if matches!(req, BulkRequest::Begin { .. })
                && matches!(response, BulkResponse::Ack { .. })
            {
                self.firmware_transfer = true;
            }
            self.count_refusal(&response);
            return response;
        }
        if matches!(req, BulkRequest::Begin { .. }) {
            self.firmware_transfer = false;
            // Without a key nothing could ever commit: refuse before any transfer.
            if self.config.upload_keys.is_empty() {
                return self.refuse(NackReason::NoKey);
            }
        }
        let keys = self.config.upload_keys;
        let node = self.config.node_id;
        let last = self.plan_upload_counter;
        let mut accepted_counter = None;
        let app = &mut self.app;
        let response = self.plan.handle_with(req, |content| {
            let (payload_len, counter) =
                check_plan_upload(&keys, node, last, content, |p| app.check_plan(p))?;
            // Recorded before the plan becomes current: no reset reopens the board to
            // an upload sealed before this one.
            app.record_plan_counter(counter)?;
            accepted_counter = Some(counter);
            Ok(payload_len)
        });
        match response {
            BulkResponse::Ack {
                stage: protocol::messages::BulkStage::Committed,
                ..
            } if matches!(req, BulkRequest::Commit) => {
                if let Some(counter) = accepted_counter {
                    self.plan_upload_counter = counter;
                }
                if let Some(plan) = self.plan.current() {
                    self.stats.plans_committed += 1;
                    self.app.on_plan_committed(plan);
                }
            }
            BulkResponse::Nack { .. } => self.count_refusal(&response),
            _ => {}
        }
        response
    }

    /// Refuse a request before it reaches a session (nothing of it is kept: offset 0).
    fn refuse(&mut self, reason: NackReason) -> BulkResponse {
        let response = BulkResponse::Nack {
            reason,
            next_offset: 0,
        };
        self.count_refusal(&response);
        response
    }

    fn count_refusal(&mut self, response: &BulkResponse) {
        if let BulkResponse::Nack { reason, .. } = response {
            self.stats.uploads_refused += 1;
            if matches!(
                reason,
                NackReason::Unsigned
                    | NackReason::BadSignature
                    | NackReason::Replayed
                    | NackReason::NoKey
            ) {
                self.stats.uploads_unauthenticated += 1;
            }
        }
    }
}
