//! `host-planner forces`: minimal contact forces, JSON lines in, JSON lines out.
//!
//! Input, one problem per line (object frame, metres and newtons):
//!
//! ```text
//! {"contacts":[{"p":[x,y,z],"n":[nx,ny,nz],"t1":[..],"mu":0.5}],
//!  "wrench":[fx,fy,fz,tx,ty,tz],"friction":"pyramid4"|"cone"}
//! ```
//!
//! `n` is the inward normal, `t1` (optional) the first tangent (orthogonalised against
//! `n`; chosen if absent), `t2 = n x t1`; `pyramid4` means `|f.t1| <= mu f.n` and
//! `|f.t2| <= mu f.n`, `cone` the exact cone `|f_t| <= mu f.n`. Extensions: a contact may
//! carry `"slide":[dx,dy,dz]` (the finger slides along that direction, the force is on the
//! cone boundary: `f = f_n (n + mu d)`), and `"friction"` also accepts `"inscribed<m>"`
//! (e.g. `"inscribed8"`). `wrench` is the external wrench about the origin; the contact
//! forces balance it: `sum [f_i; p_i x f_i] + wrench = 0`. Empty lines are skipped.
//!
//! Output per problem: `{"status":"optimal","f":[[fx,fy,fz],..],"sum_fn":..}` or
//! `{"status":"infeasible"}`; a bad line gives `{"error":"line N: ..."}` and the stream
//! goes on. `pyramid4` and `inscribed<m>` are solved by the simplex of
//! [`planner::forces`], `cone` by clarabel (SOCP).

use std::io::{self, BufRead, Write};
use std::process::ExitCode;

use serde::Deserialize;

use planner::forces::{self, ForceContact, ForceOutcome, Friction, Solver, Vec3};

use crate::error::CliError;
use crate::json_lines;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactIn {
    p: [f64; 3],
    n: [f64; 3],
    #[serde(default)]
    t1: Option<[f64; 3]>,
    mu: f64,
    #[serde(default)]
    slide: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProblemIn {
    contacts: Vec<ContactIn>,
    wrench: [f64; 6],
    friction: String,
}

fn parse_friction(s: &str) -> Result<Friction, String> {
    match s {
        "pyramid4" => Ok(Friction::Pyramid4),
        "cone" => Ok(Friction::Cone),
        _ => s
            .strip_prefix("inscribed")
            .and_then(|m| m.parse::<u8>().ok())
            .filter(|m| *m >= 3)
            .map(Friction::Inscribed)
            .ok_or_else(|| {
                format!("unknown friction model {s:?} (pyramid4, cone or inscribed<m>, m >= 3)")
            }),
    }
}

/// Solves one JSON problem line; `Err` is the message for the error object.
fn solve_line(line: &str) -> Result<serde_json::Value, String> {
    let p: ProblemIn = serde_json::from_str(line).map_err(|e| e.to_string())?;
    let friction = parse_friction(&p.friction)?;
    let mut contacts = Vec::with_capacity(p.contacts.len());
    for (i, c) in p.contacts.iter().enumerate() {
        let mut fc = ForceContact::checked(
            i,
            Vec3::from(c.p),
            Vec3::from(c.n),
            c.t1.map(Vec3::from),
            c.mu,
        )
        .map_err(|e| e.to_string())?;
        if let Some(d) = c.slide {
            fc = fc
                .sliding(Vec3::from(d))
                .map_err(|_| format!("contact {i}: sliding direction is not tangent"))?;
        }
        contacts.push(fc);
    }
    let solver = match friction {
        Friction::Cone => Solver::Clarabel,
        _ => Solver::Simplex,
    };
    let out = forces::solve(&contacts, &p.wrench, friction, solver).map_err(|e| e.to_string())?;
    Ok(match out {
        ForceOutcome::Optimal(s) => serde_json::json!({
            "status": "optimal",
            "f": s.f_n.iter().map(|f| [f.x, f.y, f.z]).collect::<Vec<_>>(),
            "sum_fn": s.sum_fn,
        }),
        ForceOutcome::Infeasible => serde_json::json!({"status": "infeasible"}),
    })
}

/// Answer a stream of problems (see the module docs).
pub fn serve(input: impl BufRead, output: impl Write) -> io::Result<()> {
    json_lines::serve(input, output, solve_line)
}

/// `host-planner forces` on stdin and stdout.
pub fn run() -> Result<ExitCode, CliError> {
    serve(io::stdin().lock(), io::stdout().lock()).map_err(CliError::Stream)?;
    Ok(ExitCode::SUCCESS)
}
