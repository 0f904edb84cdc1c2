//! Contact forces of one interval (Vass, Payandeh and Lantos 2000, eq. 1).
//!
//! The paper's LP: minimise the sum of the normal components of the contact forces
//! subject to the equilibrium of the object (quasi-static: contact forces balance gravity
//! and the external wrench) and the friction constraints of each contact:
//!
//! * rolling, stationary or spinning contact ([`ContactMode::Fixed`]): the force lies in
//!   the friction cone, linearised as a pyramid ([`Friction::Pyramid4`],
//!   [`Friction::Inscribed`]) or exact ([`Friction::Cone`], an SOCP);
//! * sliding contact ([`ContactMode::Sliding`]): the force lies on the boundary of the
//!   Coulomb cone, its tangential part along the sliding direction of the finger relative
//!   to the object (paper: "same direction and sign"), `f = f_n (n + mu d)`.
//!
//! All vectors are in the **object frame**, metres and newtons; `n` is the inward unit
//! normal of the object surface (the direction a pushing finger applies force).
//!
//! Solvers: [`Solver::Clarabel`] (interior point, LP and SOCP, the reference) and
//! [`Solver::Simplex`] (a dense two-phase simplex with Bland's rule over the pyramid edge
//! generators, for the polyhedral models only; a test compares it with clarabel, and
//! with microlp on the same edge LP built from [`edge_generators`] and
//! [`wrench_column`], on thousands of random grasps).

pub mod conic;
pub mod model;
pub mod simplex;

use nalgebra::DMatrix;

pub use model::{
    ContactMode, ForceContact, ForceError, ForceLimit, ForceOutcome, ForceSolution, Friction,
    Solver, Vec3, edge_generators, equilibrium_residual, gravity_wrench, torque_scale,
    wrench_column,
};
pub use simplex::{simplex_min, simplex_min_sum};

/// Solves the paper's LP (or the SOCP for [`Friction::Cone`]): minimise `sum_i f_i . n_i`
/// subject to `sum_i [f_i; p_i x f_i] + wrench = 0` and the friction constraint of each
/// contact. `wrench` is the external wrench on the object about the object-frame origin.
pub fn solve(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    friction: Friction,
    solver: Solver,
) -> Result<ForceOutcome, ForceError> {
    solve_limited(contacts, &[], wrench, friction, solver)
}

/// [`solve`] with the linear limits `limits` on the contacts' forces as further rows
/// (the paper's step 3 inside the LP: what the fingers' joints and tendons can exert,
/// [`super::finger_load`]).
pub fn solve_limited(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
    solver: Solver,
) -> Result<ForceOutcome, ForceError> {
    check_inputs(contacts, wrench)?;
    check_limits(contacts, limits)?;
    match solver {
        Solver::Simplex => {
            let out = solve_simplex_rows_on_demand(contacts, limits, wrench, friction)?;
            // The dense simplex can end on a basis that does not balance the load
            // (rounding in a degenerate pivot sequence); such an answer is not a
            // solution: the interior point method decides instead.
            match &out {
                ForceOutcome::Optimal(sol)
                    if equilibrium_residual(contacts, &sol.f_n, wrench) > balance_tol(wrench) =>
                {
                    solve_limited(contacts, limits, wrench, friction, Solver::Clarabel)
                }
                _ => Ok(out),
            }
        }
        Solver::Clarabel => match conic::solve(contacts, limits, wrench, friction, false) {
            Ok(r) => Ok(r.0),
            // clarabel sometimes stalls on infeasible problems without a certificate:
            // decide with the (always feasible) elastic problem.
            Err(ForceError::Solver(msg)) => {
                let tol = balance_tol(wrench);
                match equilibrium_gap_limited(contacts, limits, wrench, friction) {
                    Ok(gap) if gap > tol => Ok(ForceOutcome::Infeasible),
                    _ => Err(ForceError::Solver(msg)),
                }
            }
            Err(e) => Err(e),
        },
    }
}

/// The largest equilibrium residual a solution of `wrench` may have, N or N m.
fn balance_tol(wrench: &[f64; 6]) -> f64 {
    1e-6 * (1.0 + wrench.iter().fold(0.0f64, |m, x| m.max(x.abs())))
}

/// The checks [`solve`] makes before any solver runs: a finite wrench and every friction
/// coefficient finite and `>= 0`.
pub fn check_inputs(contacts: &[ForceContact], wrench: &[f64; 6]) -> Result<(), ForceError> {
    if !wrench.iter().all(|x| x.is_finite()) {
        return Err(ForceError::BadWrench);
    }
    for (i, c) in contacts.iter().enumerate() {
        if !(c.mu.is_finite() && c.mu >= 0.0) {
            return Err(ForceError::BadMu(i));
        }
    }
    Ok(())
}

/// Every limit names a contact of `contacts` and has finite rows.
fn check_limits(contacts: &[ForceContact], limits: &[ForceLimit]) -> Result<(), ForceError> {
    for (k, l) in limits.iter().enumerate() {
        let finite = l
            .rows
            .iter()
            .all(|(a, b)| a.iter().all(|x| x.is_finite()) && b.is_finite());
        if l.contact >= contacts.len() || !finite {
            return Err(ForceError::BadLimit(k));
        }
    }
    Ok(())
}

/// Equilibrium gap: the least `|r|_1` over contact forces within the friction model,
/// `r = sum_i [f_i; p_i x f_i / L] + [wrench_f; wrench_t / L]` with `L` the largest
/// contact distance from the origin (so the gap is in newtons). Zero (to solver
/// tolerance) iff the LP/SOCP is feasible; always solvable, so it is also the graded
/// "no equilibrium" penalty a planner can use, and an independent infeasibility
/// certificate for [`solve`]. clarabel.
pub fn equilibrium_gap(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<f64, ForceError> {
    equilibrium_gap_limited(contacts, &[], wrench, friction)
}

/// [`equilibrium_gap`] with the force limits `limits` kept exactly (they admit `f = 0`
/// whenever their bounds are non-negative, so the problem stays solvable).
pub fn equilibrium_gap_limited(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<f64, ForceError> {
    if !wrench.iter().all(|x| x.is_finite()) {
        return Err(ForceError::BadWrench);
    }
    check_limits(contacts, limits)?;
    match conic::solve(contacts, limits, wrench, friction, true)? {
        (_, Some(gap)) => Ok(gap),
        _ => Err(ForceError::Solver("elastic problem not solved".into())),
    }
}

/// Force limits keep the optimum below this much over a row, N.
const LIMIT_TOL_N: f64 = 1e-9;

/// The simplex with the limit rows added as they are needed (row generation): solve
/// with the rows found violated so far, add every row the optimum violates, repeat. Each
/// round solves a relaxation of the whole problem, so an optimum that keeps every row is
/// the whole problem's optimum, and an infeasible relaxation proves the whole problem
/// infeasible. Most grasps need no limit row at all, and the simplex's cost grows with
/// its rows.
fn solve_simplex_rows_on_demand(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<ForceOutcome, ForceError> {
    let mut active: Vec<ForceLimit> = limits.iter().map(|l| ForceLimit::new(l.contact)).collect();
    loop {
        let out = solve_simplex(contacts, &active, wrench, friction)?;
        let ForceOutcome::Optimal(sol) = &out else {
            return Ok(out);
        };
        let mut added = false;
        for (l, a) in limits.iter().zip(&mut active) {
            let f = &sol.f_n[l.contact];
            for row in &l.rows {
                if row.0.dot(f) > row.1 + LIMIT_TOL_N && !a.rows.contains(row) {
                    a.rows.push(*row);
                    added = true;
                }
            }
        }
        if !added {
            return Ok(out);
        }
    }
}

fn solve_simplex(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<ForceOutcome, ForceError> {
    let (gens, owner) = edge_generators(contacts, friction)?;
    let n = gens.len();
    let mut a = DMatrix::<f64>::zeros(6, n);
    for (j, g) in gens.iter().enumerate() {
        let col = wrench_column(&contacts[owner[j]].p_m, g);
        for r in 0..6 {
            a[(r, j)] = col[r];
        }
    }
    let b: [f64; 6] = core::array::from_fn(|r| -wrench[r]);
    // A limit row `a . f_i <= b` over the generators of contact i.
    let rows: Vec<(usize, &(Vec3, f64))> = limits
        .iter()
        .flat_map(|l| l.rows.iter().map(move |r| (l.contact, r)))
        .collect();
    let mut g = DMatrix::<f64>::zeros(rows.len(), n);
    let mut h = Vec::with_capacity(rows.len());
    for (k, (contact, (dir, bound))) in rows.iter().enumerate() {
        for j in (0..n).filter(|&j| owner[j] == *contact) {
            g[(k, j)] = dir.dot(&gens[j]);
        }
        h.push(*bound);
    }
    match simplex_min(&a, &b, &g, &h, &vec![1.0; n]) {
        None => Ok(ForceOutcome::Infeasible),
        Some(lambda) => {
            let mut f = vec![Vec3::zeros(); contacts.len()];
            let mut sum_fn = 0.0;
            for j in 0..n {
                f[owner[j]] += gens[j] * lambda[j];
                sum_fn += lambda[j];
            }
            Ok(ForceOutcome::Optimal(ForceSolution { f_n: f, sum_fn }))
        }
    }
}
