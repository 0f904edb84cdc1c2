//! # topology: the one roster of the system
//!
//! Which boards exist on the bus, their node ids, what they are called, which firmware
//! they run, which part of a plan each is uploaded and which PUMA 560 joints each ARC
//! board drives. The host (upload, run, the simulated system, reports), the firmware
//! images and the QEMU tests all read it here, so no second copy can drift.
//!
//! ```text
//! node 0x11  ARC board 1        joints 1-4 (indices 0..4)   arm trajectory VARM
//! node 0x12  ARC board 2        joints 5-6 (indices 4..6)   arm trajectory VARM
//! node 0x20  tendon controller  the hand                    hand trajectory VHND
//! ```
//!
//! [`limits`] checks a board's part of a plan against the joint limits (robot-model's)
//! as that board will play it: the planner, the host's upload and every board's commit
//! check use it, so they refuse the same plans.
//!
//! `#![no_std]`, no allocation: the roster is `const` data and lookups are linear
//! scans over three entries.
#![cfg_attr(not(any(test, feature = "std")), no_std)]

pub mod limits;

use protocol::NodeId;
use protocol::messages::NodeKind;
use protocol::plan::ARM_JOINTS;
use protocol::trajectory::{ARM_AXES_MAX, BoardPart};

/// The PUMA 560 joints one ARC board drives: `count` consecutive joints from `first`
/// (0-based joint indices), on its axis channels 0.. in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArmJoints {
    first: u8,
    count: u8,
}

impl ArmJoints {
    /// Joints `first .. first + count`; `None` unless `1 <= count <= ARM_AXES_MAX` and
    /// the span lies within the arm's [`ARM_JOINTS`] joints.
    pub const fn new(first: u8, count: u8) -> Option<Self> {
        if count == 0
            || count as usize > ARM_AXES_MAX
            || first as usize + count as usize > ARM_JOINTS
        {
            return None;
        }
        Some(ArmJoints { first, count })
    }

    /// First arm joint index, the joint of axis channel 0.
    pub const fn first_joint(self) -> usize {
        self.first as usize
    }

    /// Number of axis channels in use.
    pub const fn axes(self) -> usize {
        self.count as usize
    }

    /// Whether arm joint `joint` (0-based) is one of these.
    pub const fn owns(self, joint: usize) -> bool {
        joint >= self.first_joint() && joint < self.first_joint() + self.axes()
    }

    /// The arm joint (0-based) that axis channel `axis` drives.
    pub const fn joint_of_axis(self, axis: usize) -> Option<usize> {
        if axis < self.axes() {
            Some(self.first_joint() + axis)
        } else {
            None
        }
    }

    /// The part of a plan a board with these joints executes: their arm trajectory.
    pub const fn part(self) -> BoardPart {
        BoardPart::Arm {
            first_joint: self.first,
            joint_count: self.count,
        }
    }
}

/// What a board drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// An ARC axis board driving these arm joints.
    Arm(ArmJoints),
    /// The tendon controller of the hand.
    Hand,
}

/// One board of the system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Board {
    /// Its node id on the bus.
    pub node: NodeId,
    /// What it is, for people (reports, progress bars).
    pub name: &'static str,
    /// A short name for table headers.
    pub label: &'static str,
    /// What it drives.
    pub role: Role,
}

impl Board {
    /// The firmware it runs (what its `Boot` message announces).
    pub const fn kind(&self) -> NodeKind {
        match self.role {
            Role::Arm(_) => NodeKind::ArcAxes,
            Role::Hand => NodeKind::TendonHand,
        }
    }

    /// The part of a plan it is uploaded and executes (`Plan::split`).
    pub const fn part(&self) -> BoardPart {
        match self.role {
            Role::Arm(joints) => joints.part(),
            Role::Hand => BoardPart::Hand,
        }
    }

    /// The arm joints it drives, if it is an ARC board.
    pub const fn arm_joints(&self) -> Option<ArmJoints> {
        match self.role {
            Role::Arm(joints) => Some(joints),
            Role::Hand => None,
        }
    }

    /// The arm joint (0-based) its axis channel `axis` drives.
    pub const fn joint_of_axis(&self, axis: usize) -> Option<usize> {
        match self.role {
            Role::Arm(joints) => joints.joint_of_axis(axis),
            Role::Hand => None,
        }
    }
}

const fn node(raw: u8) -> NodeId {
    match NodeId::new(raw) {
        Some(id) => id,
        None => panic!("roster node ids are 1..=127"),
    }
}

const fn joints(first: u8, count: u8) -> ArmJoints {
    match ArmJoints::new(first, count) {
        Some(j) => j,
        None => panic!("roster joint spans fit the arm and a board"),
    }
}

/// The joints of ARC board 1: PUMA joints 1-4.
pub const ARC_1_JOINTS: ArmJoints = joints(0, 4);
/// The joints of ARC board 2: PUMA joints 5-6.
pub const ARC_2_JOINTS: ArmJoints = joints(4, 2);

/// ARC board 1.
pub const ARC_1: Board = Board {
    node: node(0x11),
    name: "ARC board 1 (PUMA axes 1-4)",
    label: "ARC 1",
    role: Role::Arm(ARC_1_JOINTS),
};
/// ARC board 2.
pub const ARC_2: Board = Board {
    node: node(0x12),
    name: "ARC board 2 (PUMA axes 5-6)",
    label: "ARC 2",
    role: Role::Arm(ARC_2_JOINTS),
};
/// The tendon hand controller.
pub const HAND: Board = Board {
    node: node(0x20),
    name: "tendon hand controller",
    label: "hand",
    role: Role::Hand,
};

/// Every board of the system, in the order reports list them.
pub const BOARDS: [Board; 3] = [ARC_1, ARC_2, HAND];

/// The roster entry of `node`.
pub fn board(node: NodeId) -> Option<&'static Board> {
    BOARDS.iter().find(|b| b.node == node)
}

/// The roster entry of the raw node id `node`.
pub fn board_raw(node: u8) -> Option<&'static Board> {
    BOARDS.iter().find(|b| b.node.raw() == node)
}

/// The node ids of every board, in roster order.
pub fn nodes() -> impl Iterator<Item = NodeId> {
    BOARDS.iter().map(|b| b.node)
}

/// The ARC boards with their joints, in roster order.
pub fn arm_boards() -> impl Iterator<Item = (&'static Board, ArmJoints)> {
    BOARDS
        .iter()
        .filter_map(|b| b.arm_joints().map(|joints| (b, joints)))
}

/// The ARC board that drives arm joint `joint` (0-based), with its axis channel.
pub fn arm_board_of_joint(joint: usize) -> Option<(&'static Board, usize)> {
    arm_boards().find_map(|(b, j)| j.owns(joint).then(|| (b, joint - j.first_joint())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_arm_joint_is_driven_by_exactly_one_axis() {
        for joint in 0..ARM_JOINTS {
            let owners: Vec<_> = arm_boards().filter(|(_, j)| j.owns(joint)).collect();
            assert_eq!(owners.len(), 1, "joint {joint}");
            let (board, axis) = arm_board_of_joint(joint).expect("owned");
            assert_eq!(board.joint_of_axis(axis), Some(joint));
        }
        assert_eq!(arm_board_of_joint(ARM_JOINTS), None);
    }

    #[test]
    fn node_ids_are_unique_unicast_and_found() {
        for (i, a) in BOARDS.iter().enumerate() {
            assert!(!a.node.is_broadcast());
            assert_eq!(board(a.node), Some(a));
            assert_eq!(board_raw(a.node.raw()), Some(a));
            for b in &BOARDS[i + 1..] {
                assert_ne!(a.node, b.node);
                assert_ne!(a.name, b.name);
                assert_ne!(a.label, b.label);
            }
        }
        assert_eq!(board_raw(0x7f), None);
        assert_eq!(nodes().count(), BOARDS.len());
    }

    #[test]
    fn kind_and_part_follow_the_role() {
        assert_eq!(ARC_1.kind(), NodeKind::ArcAxes);
        assert_eq!(
            ARC_2.part(),
            BoardPart::Arm {
                first_joint: 4,
                joint_count: 2
            }
        );
        assert_eq!(HAND.kind(), NodeKind::TendonHand);
        assert_eq!(HAND.part(), BoardPart::Hand);
        assert_eq!(HAND.joint_of_axis(0), None);
        assert_eq!(ARC_2.joint_of_axis(1), Some(5));
        assert_eq!(ARC_2.joint_of_axis(2), None);
    }

    #[test]
    fn joint_spans_are_checked() {
        assert!(ArmJoints::new(0, 0).is_none());
        assert!(ArmJoints::new(0, ARM_AXES_MAX as u8 + 1).is_none());
        assert!(ArmJoints::new(4, 3).is_none());
        let j = ArmJoints::new(2, 4).expect("joints 3-6");
        assert!(!j.owns(1) && j.owns(2) && j.owns(5) && !j.owns(6));
    }
}
