//! `host-planner kin <puma|finger> <op>`: scriptable kinematics/dynamics queries on the
//! `robot-model` crate, one JSON object per line on stdin, one JSON line answered per query.
//!
//! Blank lines are skipped. A line that cannot be answered (bad JSON, missing or
//! malformed field) gets `{"error":"line N: ..."}` naming the line and the field; the
//! stream goes on. All numbers are SI: metres, radians, seconds, newtons, N m.
//!
//! # `kin puma <op>` (PUMA 560, `Puma560::standard()`, identity base and tool)
//!
//! | op    | input fields | output |
//! |-------|--------------|--------|
//! | `fk`  | `q`: 6 joint angles, rad | `T`: 4x4 row-major homogeneous tool pose in the base frame (m) |
//! | `ik`  | `T`: 4x4 row-major tool pose in the base frame; optional `q4`: q4 to use at the wrist singularity (rad, default 0) | `solutions`: list of 6-vectors (rad) within the joint limits; `wrist_singular`: one bool per solution; when there is none, `solutions: []` and `reason` |
//! | `rne` | `q`, `qd`, `qdd`: 6 each (rad, rad/s, rad/s^2); optional `drive`: bool (default false) | `tau`: 6 joint torques, N m, gravity (0,0,-9.81) m/s^2 in the base frame; `drive: true` adds reflected motor inertia and friction |
//!
//! # `kin finger <op>` (one TUB-PC finger, `HandParams::default()`)
//!
//! | op        | input fields | output |
//! |-----------|--------------|--------|
//! | `fk`      | `q`: 3 joint angles, rad; optional `finger`: 0, 1 or 2 | `p`: fingertip-centre position (m) in the finger base frame, or in the palm frame when `finger` is given; `frame`: `"finger_base"` or `"palm"` |
//! | `ik`      | `p`: 3 (m), finger base frame, or palm frame with `finger` | `solutions`: list of 3-vectors (rad) within the limits; empty list plus `reason` when unreachable |
//! | `tension` | `tau`: 3 joint torques, N m | `f`: 4 tendon tensions (N) in `[t_min, t_max]` with minimal pretension, and `alpha` (N); infeasible torques give `{"error": ...}` naming the conflicting tendons |
//!
//! Example: `echo '{"q":[0,0,0,0,0,0]}' | host-planner kin puma fk`.

use std::io::{self, BufRead, Write};
use std::process::ExitCode;

use robot_model::hand::{FINGERS, Hand, HandParams};
use robot_model::pose::{Pose, Vec3};
use robot_model::puma560::{DriveTerms, Puma560};
use serde_json::{Map, Value, json};

use crate::error::CliError;
use crate::json_lines;

/// Which model `kin` queries, and the operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::Subcommand)]
pub enum KinModel {
    /// The PUMA 560 arm.
    Puma {
        /// Operation.
        #[arg(value_enum)]
        op: PumaOp,
    },
    /// One finger of the TUB-PC hand.
    Finger {
        /// Operation.
        #[arg(value_enum)]
        op: FingerOp,
    },
}

/// Queries of the PUMA 560 model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PumaOp {
    /// Forward kinematics.
    Fk,
    /// Inverse kinematics (every branch within the limits).
    Ik,
    /// Inverse dynamics (recursive Newton-Euler).
    Rne,
}

/// Queries of the finger model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FingerOp {
    /// Forward kinematics.
    Fk,
    /// Inverse kinematics.
    Ik,
    /// Tendon tensions for joint torques.
    Tension,
}

/// `host-planner kin` on stdin and stdout.
pub fn run_stdio(model: KinModel) -> Result<ExitCode, CliError> {
    run(model, io::stdin().lock(), io::stdout().lock()).map_err(CliError::Kin)?;
    Ok(ExitCode::SUCCESS)
}

/// Runs the query loop: reads JSON lines from `input`, writes one JSON line per
/// non-blank input line to `output`; only I/O errors of the streams end it early.
pub fn run(model: KinModel, input: impl BufRead, output: impl Write) -> io::Result<()> {
    let puma = Puma560::standard();
    let hand = Hand::new(HandParams::default())
        .map_err(|e| io::Error::other(format!("default hand parameters rejected: {e}")))?;
    json_lines::serve(input, output, |line| {
        let obj = json_lines::object(line)?;
        match model {
            KinModel::Puma { op } => puma_query(&puma, op, &obj),
            KinModel::Finger { op } => finger_query(&hand, op, &obj),
        }
    })
}

type Obj = Map<String, Value>;

fn number(v: &Value, what: &str) -> Result<f64, String> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{what}: expected a finite number, got {v}")),
    }
}

fn array<const K: usize>(obj: &Obj, field: &str) -> Result<[f64; K], String> {
    let v = obj
        .get(field)
        .ok_or_else(|| format!("missing field {field:?}"))?;
    let items = v
        .as_array()
        .ok_or_else(|| format!("field {field:?}: expected an array of {K} numbers"))?;
    if items.len() != K {
        return Err(format!(
            "field {field:?}: expected {K} numbers, got {}",
            items.len()
        ));
    }
    let mut out = [0.0; K];
    for (i, item) in items.iter().enumerate() {
        out[i] = number(item, &format!("field {field:?}[{i}]"))?;
    }
    Ok(out)
}

fn matrix4(obj: &Obj, field: &str) -> Result<[[f64; 4]; 4], String> {
    let v = obj
        .get(field)
        .ok_or_else(|| format!("missing field {field:?}"))?;
    let rows = v
        .as_array()
        .filter(|r| r.len() == 4)
        .ok_or_else(|| format!("field {field:?}: expected 4 rows of 4 numbers"))?;
    let mut out = [[0.0; 4]; 4];
    for (r, row) in rows.iter().enumerate() {
        let cols = row
            .as_array()
            .filter(|c| c.len() == 4)
            .ok_or_else(|| format!("field {field:?}[{r}]: expected a row of 4 numbers"))?;
        for (c, x) in cols.iter().enumerate() {
            out[r][c] = number(x, &format!("field {field:?}[{r}][{c}]"))?;
        }
    }
    Ok(out)
}

fn opt_bool(obj: &Obj, field: &str) -> Result<bool, String> {
    match obj.get(field) {
        None | Some(Value::Null) => Ok(false),
        Some(Value::Bool(b)) => Ok(*b),
        Some(v) => Err(format!("field {field:?}: expected true or false, got {v}")),
    }
}

fn opt_number(obj: &Obj, field: &str, default: f64) -> Result<f64, String> {
    match obj.get(field) {
        None | Some(Value::Null) => Ok(default),
        Some(v) => number(v, &format!("field {field:?}")),
    }
}

fn opt_finger(obj: &Obj) -> Result<Option<usize>, String> {
    match obj.get("finger") {
        None | Some(Value::Null) => Ok(None),
        Some(v) => match v.as_u64() {
            Some(i) if (i as usize) < FINGERS => Ok(Some(i as usize)),
            _ => Err(format!("field \"finger\": expected 0, 1 or 2, got {v}")),
        },
    }
}

fn puma_query(puma: &Puma560, op: PumaOp, obj: &Obj) -> Result<Value, String> {
    match op {
        PumaOp::Fk => {
            let q = array::<6>(obj, "q")?;
            Ok(json!({ "T": puma.fk(&q).to_rows() }))
        }
        PumaOp::Ik => {
            let rows = matrix4(obj, "T")?;
            let pose = Pose::from_rows(&rows)
                .map_err(|e| format!("field \"T\": not a rigid transform: {e}"))?;
            let q4 = opt_number(obj, "q4", 0.0)?;
            Ok(match puma.ik(&pose, q4) {
                Ok(sols) => json!({
                    "solutions": sols.iter().map(|s| s.q_rad.to_vec()).collect::<Vec<_>>(),
                    "wrist_singular": sols.iter().map(|s| s.wrist_singular).collect::<Vec<_>>(),
                }),
                Err(e) => json!({ "solutions": [], "reason": e.to_string() }),
            })
        }
        PumaOp::Rne => {
            let q = array::<6>(obj, "q")?;
            let qd = array::<6>(obj, "qd")?;
            let qdd = array::<6>(obj, "qdd")?;
            let drive = if opt_bool(obj, "drive")? {
                DriveTerms::FULL
            } else {
                DriveTerms::RIGID
            };
            Ok(json!({ "tau": puma.inverse_dynamics(&q, &qd, &qdd, drive).to_vec() }))
        }
    }
}

fn finger_query(hand: &Hand, op: FingerOp, obj: &Obj) -> Result<Value, String> {
    let finger_idx = opt_finger(obj)?;
    let finger = hand
        .finger(finger_idx.unwrap_or(0))
        .ok_or("field \"finger\": no such finger")?;
    match op {
        FingerOp::Fk => {
            let q = array::<3>(obj, "q")?;
            let (p, frame) = match finger_idx {
                Some(i) => (
                    hand.tip_palm_m(i, &q)
                        .ok_or("field \"finger\": no such finger")?,
                    "palm",
                ),
                None => (finger.fk(&q).tip_m, "finger_base"),
            };
            Ok(json!({ "p": [p.x, p.y, p.z], "frame": frame }))
        }
        FingerOp::Ik => {
            let p = Vec3::from(array::<3>(obj, "p")?);
            let res = match finger_idx {
                Some(i) => hand.ik_palm(i, &p),
                None => finger.ik(&p),
            };
            Ok(match res {
                Ok(sols) => json!({
                    "solutions": sols.iter().map(|s| s.q_rad.to_vec()).collect::<Vec<_>>(),
                }),
                Err(e) => json!({ "solutions": [], "reason": e.to_string() }),
            })
        }
        FingerOp::Tension => {
            let tau = array::<3>(obj, "tau")?;
            let sol = hand.tendons().tensions(&tau).map_err(|e| e.to_string())?;
            Ok(json!({ "f": sol.f_n.to_vec(), "alpha": sol.alpha_n }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_str(model: KinModel, input: &str) -> Vec<Value> {
        let mut out = Vec::new();
        run(model, input.as_bytes(), &mut out).unwrap();
        String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    #[test]
    fn puma_fk_reference_and_errors() {
        let out = run_str(
            KinModel::Puma { op: PumaOp::Fk },
            "{\"q\":[0,0,0,0,0,0]}\n\n{\"q\":[0,0]}\nnot json\n{\"x\":1}\r\n  \n{\"q\":[0,0,0,0,\"a\",0]}",
        );
        assert_eq!(out.len(), 5);
        assert!(out[4]["error"].as_str().unwrap().contains("\"q\"[4]"));
        let t = &out[0]["T"];
        assert!((t[0][3].as_f64().unwrap() - 0.4521).abs() < 1e-4);
        assert!((t[1][3].as_f64().unwrap() + 0.15005).abs() < 1e-9);
        assert!((t[2][3].as_f64().unwrap() - 1.1036).abs() < 1e-4);
        let e = out[1]["error"].as_str().unwrap();
        assert!(e.starts_with("line 3:") && e.contains("\"q\""), "{e}");
        assert!(out[2]["error"].as_str().unwrap().starts_with("line 4:"));
        assert!(
            out[3]["error"]
                .as_str()
                .unwrap()
                .contains("missing field \"q\"")
        );
    }

    #[test]
    fn puma_ik_round_trip_and_unreachable() {
        let puma = Puma560::standard();
        let q = [0.3, 0.4, -0.9, 0.5, 0.7, -0.4];
        let t = serde_json::to_string(&puma.fk(&q).to_rows()).unwrap();
        let far = "[[1,0,0,3],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
        let input = format!("{{\"T\":{t}}}\n{{\"T\":{far}}}\n");
        let out = run_str(KinModel::Puma { op: PumaOp::Ik }, &input);
        let sols = out[0]["solutions"].as_array().unwrap();
        assert!(
            sols.iter()
                .any(|s| { (0..6).all(|i| (s[i].as_f64().unwrap() - q[i]).abs() < 1e-9) })
        );
        assert_eq!(out[1]["solutions"].as_array().unwrap().len(), 0);
        assert!(out[1]["reason"].as_str().unwrap().contains("reach"));
    }

    #[test]
    fn puma_rne_gravity_and_drive() {
        let input = "{\"q\":[0,0,0,0,0,0],\"qd\":[0,0,0,0,0,0],\"qdd\":[0,0,0,0,0,0]}\n\
                     {\"q\":[0,0,0,0,0,0],\"qd\":[1,0,0,0,0,0],\"qdd\":[0,0,0,0,0,0],\"drive\":true}\n";
        let out = run_str(KinModel::Puma { op: PumaOp::Rne }, input);
        let puma = Puma560::standard();
        let g = puma.gravity_torque(&[0.0; 6]);
        for i in 0..6 {
            assert!((out[0]["tau"][i].as_f64().unwrap() - g[i]).abs() < 1e-12);
        }
        // Drive friction on joint 1 is positive for positive velocity.
        assert!(out[1]["tau"][0].as_f64().unwrap() > 1.0);
    }

    #[test]
    fn finger_ops() {
        let out = run_str(
            KinModel::Finger { op: FingerOp::Fk },
            "{\"q\":[0,0,0]}\n{\"q\":[0,0,0],\"finger\":1}\n{\"q\":[0,0,0],\"finger\":7}\n",
        );
        let p = &out[0]["p"];
        assert!((p[2].as_f64().unwrap() - 0.105).abs() < 1e-12);
        assert_eq!(out[1]["frame"], "palm");
        assert!(out[2]["error"].as_str().unwrap().contains("finger"));
        let out = run_str(
            KinModel::Finger { op: FingerOp::Ik },
            "{\"p\":[0.01,0,0.105]}\n{\"p\":[1,1,1]}\n",
        );
        assert!(!out[0]["solutions"].as_array().unwrap().is_empty());
        assert!(out[1]["reason"].as_str().is_some());
        let out = run_str(
            KinModel::Finger {
                op: FingerOp::Tension,
            },
            "{\"tau\":[0.01,0.02,-0.01]}\n{\"tau\":[0,0,50]}\n",
        );
        assert_eq!(out[0]["f"].as_array().unwrap().len(), 4);
        assert!(out[1]["error"].as_str().unwrap().contains("tendon"));
    }

    #[test]
    fn invalid_utf8_line_does_not_stop_the_stream() {
        let mut input = b"{\"q\":[0,0,0]}\n".to_vec();
        input.extend_from_slice(&[0xff, 0xfe, b'\n']);
        input.extend_from_slice(b"{\"q\":[0,0,0]}\n");
        let mut out = Vec::new();
        run(KinModel::Finger { op: FingerOp::Fk }, &input[..], &mut out).unwrap();
        let lines: Vec<Value> = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3);
        assert!(
            lines[1]["error"]
                .as_str()
                .unwrap()
                .starts_with("line 2: invalid UTF-8")
        );
        assert!(lines[2]["p"].is_array());
    }
}
