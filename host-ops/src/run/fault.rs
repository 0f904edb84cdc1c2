//! What stops a run ([`RunFault`]) and how a run ended ([`Outcome`]); serialised in
//! `run.json` with fault names as the protocol spells them (`heartbeat-loss`, ...).

use protocol::messages::{ExecState, Faults};
use serde::{Serialize, Serializer};

/// A board's faults, as their protocol names (`["heartbeat-loss", ...]`).
pub(crate) fn serialize_faults<S: Serializer>(faults: &Faults, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(faults.names())
}

/// The faults' names joined with ", ".
pub(crate) fn fault_list(faults: Faults) -> String {
    faults.names().collect::<Vec<_>>().join(", ")
}

/// Why a board did not arm for the start tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmFailure {
    /// It reported this state instead of `Armed`.
    Reported(ExecState),
    /// It did not answer.
    NoAnswer,
    /// Arming the boards took longer than the lead before the start tick.
    LeadTooShort,
}

impl std::fmt::Display for ArmFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArmFailure::Reported(state) => write!(f, "{state:?}"),
            ArmFailure::NoAnswer => f.write_str("no answer"),
            ArmFailure::LeadTooShort => f.write_str("arming took longer than the start lead"),
        }
    }
}

impl Serialize for ArmFailure {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// What stopped a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RunFault {
    /// No heartbeat from a board within the timeout.
    NodeSilent {
        /// Board node id.
        node: u8,
        /// Time since its last frame, ms (board time).
        silent_ms: f64,
    },
    /// A board reported faults (in a heartbeat or its own emergency stop).
    NodeFault {
        /// Board node id.
        node: u8,
        /// The faults it reported.
        #[serde(serialize_with = "serialize_faults")]
        faults: Faults,
    },
    /// A board aborted its execution.
    Aborted {
        /// Board node id.
        node: u8,
    },
    /// A board did not arm for the start tick.
    NotArmed {
        /// Board node id (0 for [`ArmFailure::LeadTooShort`], which is no single
        /// board's).
        node: u8,
        /// What happened instead.
        state: ArmFailure,
    },
    /// A board never became ready for motion.
    NotReady {
        /// Board node id.
        node: u8,
    },
    /// A board never reported operational with drives enabled.
    NoBringUp {
        /// Board node id.
        node: u8,
    },
    /// The operator stopped the run.
    OperatorStop,
    /// The boards did not finish in time.
    Timeout,
}

impl RunFault {
    /// The board that went silent, if that is what stopped the run.
    pub fn lost_node(&self) -> Option<u8> {
        match self {
            RunFault::NodeSilent { node, .. } => Some(*node),
            _ => None,
        }
    }
}

impl std::fmt::Display for RunFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunFault::NodeSilent { node, silent_ms } => {
                write!(f, "board {node:#04x} silent for {silent_ms:.0} ms")
            }
            RunFault::NodeFault { node, faults } => {
                write!(f, "board {node:#04x} reported {}", fault_list(*faults))
            }
            RunFault::Aborted { node } => write!(f, "board {node:#04x} aborted its execution"),
            RunFault::NotArmed { node, state } => {
                write!(f, "board {node:#04x} did not arm ({state})")
            }
            RunFault::NotReady { node } => {
                write!(f, "board {node:#04x} never became ready for motion")
            }
            RunFault::NoBringUp { node } => {
                write!(
                    f,
                    "board {node:#04x} never reported operational with drives enabled"
                )
            }
            RunFault::OperatorStop => f.write_str("operator stop"),
            RunFault::Timeout => f.write_str("the boards did not finish in time"),
        }
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "result", rename_all = "snake_case")]
pub enum Outcome {
    /// Every board executed the plan to its end.
    Completed,
    /// The run was stopped.
    Stopped {
        /// The first fault.
        fault: RunFault,
        /// Plan time of the stop, s (negative: before the start).
        at_plan_s: f64,
        /// Whether every remaining board reported safe within the deadline.
        all_safe_in_time: bool,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `run.json` spells faults and arming failures as the strings operators and
    /// scripts read.
    #[test]
    fn faults_serialise_to_their_protocol_names() {
        let fault = RunFault::NodeFault {
            node: 0x12,
            faults: Faults::HEARTBEAT_LOSS.union(Faults::EMERGENCY_STOP),
        };
        assert_eq!(
            serde_json::to_string(&fault).unwrap(),
            r#"{"kind":"node_fault","node":18,"faults":["heartbeat-loss","emergency-stop"]}"#
        );
        assert_eq!(
            fault.to_string(),
            "board 0x12 reported heartbeat-loss, emergency-stop"
        );
        let not_armed = |state| serde_json::to_string(&RunFault::NotArmed { node: 0x20, state });
        assert_eq!(
            not_armed(ArmFailure::Reported(ExecState::Aborted)).unwrap(),
            r#"{"kind":"not_armed","node":32,"state":"Aborted"}"#
        );
        assert_eq!(
            not_armed(ArmFailure::NoAnswer).unwrap(),
            r#"{"kind":"not_armed","node":32,"state":"no answer"}"#
        );
        assert_eq!(
            RunFault::NotArmed {
                node: 0,
                state: ArmFailure::LeadTooShort
            }
            .to_string(),
            "board 0x00 did not arm (arming took longer than the start lead)"
        );
    }
}
