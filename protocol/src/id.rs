//! 11-bit CAN identifiers: message class in the top four bits, node id in the low seven.
//!
//! `id = class << 7 | node`. A lower identifier wins CAN arbitration, so the class
//! order below *is* the bus priority: emergency stop beats sync, sync beats NMT and
//! heartbeat, and bulk transfer (plan and firmware upload) yields to everything else.
//! Node id 0 in a host-to-node class addresses every node (broadcast); node ids
//! 1..=127 name the boards. The host has no node id: it is the only sender of the
//! host-to-node classes and the only consumer of the node-to-host classes.

#[cfg(feature = "can")]
use embedded_can::{Id, StandardId};
use serde::{Deserialize, Serialize};

/// Identifiers the protocol leaves to board diagnostics (classes 0xC and 0xD): no
/// message uses them. The QEMU board's echo diagnostic answers a frame on
/// `0x600 + node` with the same data on `0x680 + node`.
pub const DIAGNOSTIC_IDS: core::ops::RangeInclusive<u16> = 0x600..=0x6FF;

/// Identifiers left to tools and tests (class 0xF): no message and no board uses them.
pub const TOOL_IDS: core::ops::RangeInclusive<u16> = 0x780..=0x7FF;

/// Number of bits of the node id inside an identifier.
pub const NODE_BITS: u16 = 7;

/// A board's node id, 1..=127 (0 is the broadcast address, see [`NodeId::BROADCAST`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct NodeId(u8);

impl NodeId {
    /// Address of every node (only valid as a destination).
    pub const BROADCAST: NodeId = NodeId(0);

    /// A node id, or `None` when `raw > 127`.
    pub const fn new(raw: u8) -> Option<Self> {
        if raw < (1 << NODE_BITS) {
            Some(NodeId(raw))
        } else {
            None
        }
    }

    /// The raw 7-bit value.
    pub const fn raw(self) -> u8 {
        self.0
    }

    /// Whether this is the broadcast address.
    pub const fn is_broadcast(self) -> bool {
        self.0 == 0
    }
}

/// Who sends frames of a [`MessageClass`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Sent by the host (node field = destination, 0 = all nodes).
    HostToNode,
    /// Sent by a node (node field = source).
    NodeToHost,
    /// Sent by either side (node field = the node concerned).
    Both,
}

macro_rules! classes {
    ($( $(#[$doc:meta])* $name:ident = $val:literal, $dir:ident; )*) => {
        /// Message class: the top four bits of the identifier, in arbitration order.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[repr(u8)]
        pub enum MessageClass {
            $( $(#[$doc])* $name = $val, )*
        }

        impl MessageClass {
            /// Every class, in arbitration (priority) order.
            pub const ALL: &'static [MessageClass] = &[$(MessageClass::$name,)*];

            /// The class with this 4-bit code, if any.
            pub const fn from_code(code: u8) -> Option<Self> {
                match code {
                    $( $val => Some(MessageClass::$name), )*
                    _ => None,
                }
            }

            /// Who sends frames of this class.
            pub const fn direction(self) -> Direction {
                match self {
                    $( MessageClass::$name => Direction::$dir, )*
                }
            }
        }
    };
}

classes! {
    /// Emergency stop: from the host (node 0 = all) or raised by a node.
    EmergencyStop = 0x0, Both;
    /// Sync tick and time from the host (node field 0).
    Sync = 0x1, HostToNode;
    /// NMT-like state commands to a node (0 = all).
    Nmt = 0x2, HostToNode;
    /// Node heartbeat: state, uptime, faults.
    Heartbeat = 0x3, NodeToHost;
    /// Setpoints for axes or fingers.
    Setpoint = 0x4, HostToNode;
    /// Telemetry: positions, velocities, currents/tensions, loop timing.
    Telemetry = 0x5, NodeToHost;
    /// Plan execution commands (start at tick, pause, resume, abort).
    ExecCommand = 0x6, HostToNode;
    /// Plan execution progress.
    ExecStatus = 0x7, NodeToHost;
    /// Parameter read/write request.
    ParamRequest = 0x8, HostToNode;
    /// Parameter read/write response.
    ParamResponse = 0x9, NodeToHost;
    /// Bulk transfer host to node: plan and firmware upload requests.
    BulkToNode = 0xA, HostToNode;
    /// Bulk transfer node to host: upload acks/nacks and transport flow control.
    BulkFromNode = 0xB, NodeToHost;
    /// Boot announcement ("I have booted", with firmware kind and version).
    Boot = 0xE, NodeToHost;
}

impl MessageClass {
    /// The 4-bit code of this class.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The 11-bit identifier of this class for `node`, as a number.
    pub const fn raw_id(self, node: NodeId) -> u16 {
        ((self as u16) << NODE_BITS) | node.0 as u16
    }

    /// The identifier of this class for `node`.
    #[cfg(feature = "can")]
    pub const fn id(self, node: NodeId) -> StandardId {
        let raw = self.raw_id(node);
        // Cannot fail: class < 16 and node < 128 give raw <= 0x7FF.
        match StandardId::new(raw) {
            Some(id) => id,
            None => StandardId::MAX,
        }
    }
}

/// A parsed identifier: class and node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FrameId {
    /// The message class.
    pub class: MessageClass,
    /// Destination (host-to-node classes) or source (node-to-host classes).
    pub node: NodeId,
}

impl FrameId {
    /// Build a frame id.
    pub const fn new(class: MessageClass, node: NodeId) -> Self {
        FrameId { class, node }
    }

    /// Parse an 11-bit identifier; `None` for unassigned classes and values above
    /// 0x7FF.
    pub fn parse_raw(raw: u16) -> Option<Self> {
        if raw > 0x7FF {
            return None;
        }
        let class = MessageClass::from_code((raw >> NODE_BITS) as u8)?;
        Some(FrameId {
            class,
            node: NodeId((raw & 0x7F) as u8),
        })
    }

    /// Parse an identifier; `None` for extended ids and unassigned classes.
    #[cfg(feature = "can")]
    pub fn parse(id: Id) -> Option<Self> {
        match id {
            Id::Standard(sid) => Self::parse_raw(sid.as_raw()),
            Id::Extended(_) => None,
        }
    }

    /// The 11-bit identifier.
    #[cfg(feature = "can")]
    pub const fn standard_id(self) -> StandardId {
        self.class.id(self.node)
    }

    /// The identifier as an [`embedded_can::Id`].
    #[cfg(feature = "can")]
    pub fn id(self) -> Id {
        Id::Standard(self.standard_id())
    }
}

#[cfg(all(test, feature = "can"))]
mod tests {
    use super::*;

    #[test]
    fn raw_ids_are_the_embedded_can_ids() {
        for &class in MessageClass::ALL {
            for raw in 0..128u8 {
                let fid = FrameId::new(class, NodeId::new(raw).unwrap());
                assert_eq!(fid.class.raw_id(fid.node), fid.standard_id().as_raw());
                assert_eq!(FrameId::parse_raw(fid.class.raw_id(fid.node)), Some(fid));
            }
        }
        assert_eq!(FrameId::parse_raw(0x800), None);
    }

    #[test]
    fn ids_round_trip_for_every_class_and_node() {
        for &class in MessageClass::ALL {
            for raw in 0..128u8 {
                let node = NodeId::new(raw).unwrap();
                let fid = FrameId::new(class, node);
                assert_eq!(FrameId::parse(fid.id()), Some(fid));
            }
        }
    }

    #[test]
    fn priority_order_is_estop_sync_nmt_heartbeat_before_bulk() {
        let n = NodeId::new(127).unwrap();
        let z = NodeId::new(1).unwrap();
        // The worst-placed safety frame beats the best-placed bulk frame.
        for safety in [
            MessageClass::EmergencyStop,
            MessageClass::Sync,
            MessageClass::Nmt,
            MessageClass::Heartbeat,
        ] {
            assert!(safety.id(n).as_raw() < MessageClass::BulkToNode.id(z).as_raw());
            assert!(safety.id(n).as_raw() < MessageClass::BulkFromNode.id(z).as_raw());
        }
        assert!(MessageClass::EmergencyStop.id(n).as_raw() < MessageClass::Sync.id(z).as_raw());
    }

    #[test]
    fn known_identifiers() {
        // The table in the crate docs.
        let n5 = NodeId::new(5).unwrap();
        assert_eq!(
            MessageClass::EmergencyStop.id(NodeId::BROADCAST).as_raw(),
            0x000
        );
        assert_eq!(MessageClass::Sync.id(NodeId::BROADCAST).as_raw(), 0x080);
        assert_eq!(MessageClass::Heartbeat.id(n5).as_raw(), 0x185);
        assert_eq!(MessageClass::BulkToNode.id(n5).as_raw(), 0x505);
        assert_eq!(MessageClass::BulkFromNode.id(n5).as_raw(), 0x585);
        assert_eq!(MessageClass::Boot.id(n5).as_raw(), 0x705);
    }

    #[test]
    fn unassigned_and_extended_ids_are_rejected() {
        assert_eq!(
            FrameId::parse(Id::Standard(StandardId::new(0x600).unwrap())),
            None
        );
        assert_eq!(FrameId::parse(Id::Standard(StandardId::MAX)), None);
        let ext = embedded_can::ExtendedId::new(0x185).unwrap();
        assert_eq!(FrameId::parse(Id::Extended(ext)), None);
        assert_eq!(NodeId::new(128), None);
    }
}
