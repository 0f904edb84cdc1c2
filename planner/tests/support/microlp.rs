//! The edge LP of the contact forces (`planner::mechanics::forces`, the simplex's
//! problem) solved by microlp: a second LP solver to cross-check the simplex with, in the
//! force tests and the mechanics bench (`#[path]`-included by both).

use microlp::{ComparisonOp, OptimizationDirection, Problem};
use planner::mechanics::forces::{
    self, ForceContact, ForceError, ForceLimit, ForceOutcome, ForceSolution, Friction, Vec3,
};

/// The minimal sum of normal forces over the edge generators of `friction` (polyhedral
/// models only: the exact cone is refused as by the simplex), with the input checks of
/// `forces::solve`; a returned point off equilibrium is an error.
#[allow(dead_code)]
pub fn solve(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<ForceOutcome, ForceError> {
    solve_limited(contacts, &[], wrench, friction)
}

/// [`solve`] with the rows of `limits` (`a . f_i <= b` on contact i's force) as
/// inequality constraints over that contact's generators.
pub fn solve_limited(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
) -> Result<ForceOutcome, ForceError> {
    forces::check_inputs(contacts, wrench)?;
    let (gens, owner) = forces::edge_generators(contacts, friction)?;
    let mut p = Problem::new(OptimizationDirection::Minimize);
    let vars: Vec<_> = gens
        .iter()
        .map(|_| p.add_var(1.0, (0.0, f64::INFINITY)))
        .collect();
    let cols: Vec<[f64; 6]> = gens
        .iter()
        .zip(&owner)
        .map(|(g, &i)| forces::wrench_column(&contacts[i].p_m, g))
        .collect();
    // Torque rows scaled by the grasp size, as for clarabel.
    let len = forces::torque_scale(contacts);
    for r in 0..6 {
        let sc = if r < 3 { 1.0 } else { 1.0 / len };
        let terms: Vec<_> = vars
            .iter()
            .zip(&cols)
            .filter(|(_, c)| c[r] != 0.0)
            .map(|(v, c)| (*v, sc * c[r]))
            .collect();
        p.add_constraint(terms.as_slice(), ComparisonOp::Eq, -sc * wrench[r]);
    }
    for l in limits {
        for (a, b) in &l.rows {
            let terms: Vec<_> = vars
                .iter()
                .zip(gens.iter().zip(&owner))
                .filter(|(_, (_, i))| **i == l.contact)
                .map(|(v, (g, _))| (*v, a.dot(g)))
                .collect();
            p.add_constraint(terms.as_slice(), ComparisonOp::Le, *b);
        }
    }
    match p.solve() {
        Ok(out) => {
            let sol = out
                .into_solution()
                .map_err(|_| ForceError::Solver("microlp interrupted".into()))?;
            let mut f = vec![Vec3::zeros(); contacts.len()];
            let mut sum_fn = 0.0;
            for (j, v) in vars.iter().enumerate() {
                let l = sol.var_value(*v).max(0.0);
                f[owner[j]] += gens[j] * l;
                sum_fn += l;
            }
            // microlp can return a "solution" far off on near-degenerate problems.
            let scale = 1.0 + wrench.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if forces::equilibrium_residual(contacts, &f, wrench) > 1e-6 * scale {
                return Err(ForceError::Solver(
                    "microlp: returned point violates equilibrium".into(),
                ));
            }
            Ok(ForceOutcome::Optimal(ForceSolution { f_n: f, sum_fn }))
        }
        Err(microlp::Error::Infeasible) => Ok(ForceOutcome::Infeasible),
        Err(e) => Err(ForceError::Solver(format!("microlp: {e:?}"))),
    }
}
