//! The static configuration of a node.

use protocol::NodeId;
use protocol::auth::{KeyRing, PublicKey};
use protocol::messages::NodeKind;

/// The host timeouts a node accepts, ms: from 20 ms (two of the host's default
/// 10 ms sync periods) to 2 s, the longest the drives may stay enabled with nobody
/// watching. Writable only while the watchdog is not armed: the node not operational
/// and its drives not enabled.
pub const HOST_TIMEOUT_RANGE_MS: core::ops::RangeInclusive<u32> = 20..=2_000;

/// Static configuration of a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeConfig {
    /// This node's id.
    pub node_id: NodeId,
    /// Firmware kind announced at boot.
    pub kind: NodeKind,
    /// Firmware version.
    pub version: [u8; 3],
    /// Heartbeat period, milliseconds.
    pub heartbeat_period_ms: u32,
    /// Host liveness timeout, milliseconds.
    pub host_timeout_ms: u32,
    /// Flow control window announced for uploads (frames).
    pub upload_window: u8,
    /// The keys plan uploads must be signed with; empty (the default): every upload
    /// is refused with `NackReason::NoKey`.
    pub upload_keys: KeyRing,
}

impl NodeConfig {
    /// Defaults: heartbeat 100 ms, host timeout 500 ms, upload window 8 frames, no
    /// upload key (no upload accepted).
    pub const fn new(node_id: NodeId, kind: NodeKind) -> Self {
        NodeConfig {
            node_id,
            kind,
            version: [0, 1, 0],
            heartbeat_period_ms: 100,
            host_timeout_ms: 500,
            upload_window: 8,
            upload_keys: KeyRing::EMPTY,
        }
    }

    /// The same configuration requiring uploads signed with `key`.
    pub const fn with_upload_key(self, key: PublicKey) -> Self {
        self.with_upload_keys(KeyRing::one(key))
    }

    /// The same configuration requiring uploads signed with a key of `keys`.
    pub const fn with_upload_keys(mut self, keys: KeyRing) -> Self {
        self.upload_keys = keys;
        self
    }
}
