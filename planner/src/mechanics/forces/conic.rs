//! The contact-force LP (pyramids) and SOCP (the exact cone) for clarabel's interior point
//! method, and the elastic problem whose optimum is the equilibrium gap.
//!
//! Variables: per fixed contact `(f_n, f_t1, f_t2)` in its contact frame, per sliding
//! contact `f_n` (its force is `f_n (n + mu d)`); the elastic problem adds a slack pair
//! `s+, s-` per equilibrium row. Rows: the six equilibrium rows (the structure matrix of
//! the contacts' wrench columns, torque rows scaled by the grasp size), then the
//! non-negative friction rows, then the second-order cones.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::model::{
    ContactMode, ForceContact, ForceError, ForceLimit, ForceOutcome, ForceSolution, Friction, Vec3,
    torque_scale, wrench_column,
};

/// The minimal sum of normal forces (or, `elastic`, the least equilibrium residual
/// `|s+ + s-|_1`, returned as the gap) within the friction model and the force limits.
pub fn solve(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    wrench: &[f64; 6],
    friction: Friction,
    elastic: bool,
) -> Result<(ForceOutcome, Option<f64>), ForceError> {
    let vars = Variables::new(contacts, elastic);
    let (mut rows, mut b) = equilibrium_rows(contacts, wrench, &vars, elastic);
    let mut cones = vec![SupportedConeT::ZeroConeT(6)];
    let (mut lin, socs) = friction_rows(contacts, friction, &vars)?;
    if elastic {
        for k in 0..12 {
            let mut r = vec![0.0; vars.nv];
            r[vars.nf + k] = -1.0;
            lin.push(r);
        }
    }
    b.extend(std::iter::repeat_n(0.0, lin.len()));
    let (limit_rows, limit_b) = limit_rows(contacts, limits, &vars);
    lin.extend(limit_rows);
    b.extend(limit_b);
    if !lin.is_empty() {
        cones.push(SupportedConeT::NonnegativeConeT(lin.len()));
    }
    rows.extend(lin);
    for s in socs {
        cones.push(SupportedConeT::SecondOrderConeT(3));
        b.extend([0.0; 3]);
        rows.extend(s);
    }
    let m = rows.len();
    let dense: Vec<f64> = rows.into_iter().flatten().collect();
    let a = csc(m, vars.nv, &dense);
    let p = CscMatrix::<f64>::zeros((vars.nv, vars.nv));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| ForceError::Solver(format!("{e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &vars.q, &a, &b, &cones, settings)
        .map_err(|e| ForceError::Solver(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            let (f, sum_fn) = contact_forces(contacts, &vars, x);
            let gap = elastic.then(|| x[vars.nf..].iter().sum::<f64>());
            Ok((ForceOutcome::Optimal(ForceSolution { f_n: f, sum_fn }), gap))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Ok((ForceOutcome::Infeasible, None))
        }
        s => Err(ForceError::Solver(format!("{s:?}"))),
    }
}

/// The variables and the objective.
struct Variables {
    /// First variable of every contact.
    off: Vec<usize>,
    /// Force variables (the slacks follow).
    nf: usize,
    /// All variables.
    nv: usize,
    /// Objective: the normal forces, or the slacks of the elastic problem.
    q: Vec<f64>,
}

impl Variables {
    fn new(contacts: &[ForceContact], elastic: bool) -> Self {
        let mut off = Vec::with_capacity(contacts.len());
        let mut nv = 0;
        for c in contacts {
            off.push(nv);
            nv += match c.mode {
                ContactMode::Fixed => 3,
                ContactMode::Sliding { .. } => 1,
            };
        }
        let nf = nv;
        if elastic {
            nv += 12; // s+ and s- per equilibrium row
        }
        let mut q = vec![0.0; nv];
        if elastic {
            for x in &mut q[nf..] {
                *x = 1.0;
            }
        } else {
            for o in &off {
                q[*o] = 1.0;
            }
        }
        Self { off, nf, nv, q }
    }
}

/// The six equilibrium rows `sum_i [f_i; p_i x f_i] = -wrench` (torque rows scaled by the
/// grasp size, for the conditioning of the interior point method) and their right-hand
/// sides.
fn equilibrium_rows(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    vars: &Variables,
    elastic: bool,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (off, nf, nv) = (&vars.off, vars.nf, vars.nv);
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    let len = torque_scale(contacts);
    for r in 0..6 {
        let sc = if r < 3 { 1.0 } else { 1.0 / len };
        let mut row = vec![0.0; nv];
        for (i, c) in contacts.iter().enumerate() {
            match c.mode {
                ContactMode::Fixed => {
                    for (k, d) in [c.n, c.t1, c.t2].iter().enumerate() {
                        row[off[i] + k] = sc * wrench_column(&c.p_m, d)[r];
                    }
                }
                ContactMode::Sliding { dir } => {
                    row[off[i]] = sc * wrench_column(&c.p_m, &(c.n + dir.normalize() * c.mu))[r];
                }
            }
        }
        if elastic {
            row[nf + r] = -1.0;
            row[nf + 6 + r] = 1.0;
        }
        rows.push(row);
        b.push(-wrench[r] * sc);
    }
    (rows, b)
}

/// Non-negative rows `a` (clarabel's `s = b - A x >= 0` with `b = 0`, i.e. `a . x <= 0`)
/// and second-order cone blocks of the friction model of every contact.
#[allow(clippy::type_complexity)]
fn friction_rows(
    contacts: &[ForceContact],
    friction: Friction,
    vars: &Variables,
) -> Result<(Vec<Vec<f64>>, Vec<[Vec<f64>; 3]>), ForceError> {
    let nv = vars.nv;
    let mut lin: Vec<Vec<f64>> = Vec::new();
    let mut socs: Vec<[Vec<f64>; 3]> = Vec::new();
    let unit = |o: usize, v: f64| {
        let mut r = vec![0.0; nv];
        r[o] = v;
        r
    };
    for (i, c) in contacts.iter().enumerate() {
        let o = vars.off[i];
        match c.mode {
            ContactMode::Sliding { .. } => lin.push(unit(o, -1.0)), // -fn <= 0
            ContactMode::Fixed => match friction {
                Friction::Pyramid4 => {
                    lin.push(unit(o, -1.0));
                    for (k, s) in [(1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)] {
                        let mut r = unit(o, -c.mu);
                        r[o + k] = s;
                        lin.push(r);
                    }
                }
                Friction::Inscribed(m) => {
                    if m < 3 {
                        return Err(ForceError::Unsupported(
                            "inscribed pyramid needs >= 3 sides",
                        ));
                    }
                    let half = std::f64::consts::PI / m as f64;
                    lin.push(unit(o, -1.0));
                    for j in 0..m {
                        let phi = (2 * j + 1) as f64 * half;
                        let mut r = unit(o, -c.mu * half.cos());
                        r[o + 1] = phi.cos();
                        r[o + 2] = phi.sin();
                        lin.push(r);
                    }
                }
                Friction::Cone => {
                    // s = (mu fn, ft1, ft2) in SOC: A rows = -(mu e_n), -e_t1, -e_t2.
                    socs.push([unit(o, -c.mu), unit(o + 1, -1.0), unit(o + 2, -1.0)]);
                    // fn >= 0 is implied by the cone when mu > 0; add it for mu = 0.
                    lin.push(unit(o, -1.0));
                }
            },
        }
    }
    Ok((lin, socs))
}

/// The force limits as non-negative rows `a . f_i <= b` over contact i's variables, and
/// their right-hand sides.
fn limit_rows(
    contacts: &[ForceContact],
    limits: &[ForceLimit],
    vars: &Variables,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut rows = Vec::new();
    let mut b = Vec::new();
    for l in limits {
        let c = &contacts[l.contact];
        let o = vars.off[l.contact];
        for (a, bound) in &l.rows {
            let mut r = vec![0.0; vars.nv];
            match c.mode {
                ContactMode::Fixed => {
                    for (k, d) in [c.n, c.t1, c.t2].iter().enumerate() {
                        r[o + k] = a.dot(d);
                    }
                }
                ContactMode::Sliding { dir } => {
                    r[o] = a.dot(&(c.n + dir.normalize() * c.mu));
                }
            }
            rows.push(r);
            b.push(*bound);
        }
    }
    (rows, b)
}

/// The contact forces (object frame) and the sum of their normal components at `x`.
fn contact_forces(contacts: &[ForceContact], vars: &Variables, x: &[f64]) -> (Vec<Vec3>, f64) {
    let mut f = Vec::with_capacity(contacts.len());
    let mut sum_fn = 0.0;
    for (i, c) in contacts.iter().enumerate() {
        let o = vars.off[i];
        match c.mode {
            ContactMode::Fixed => {
                f.push(c.n * x[o] + c.t1 * x[o + 1] + c.t2 * x[o + 2]);
            }
            ContactMode::Sliding { dir } => {
                f.push((c.n + dir.normalize() * c.mu) * x[o]);
            }
        }
        sum_fn += x[o];
    }
    (f, sum_fn)
}

/// Dense (row-major) to clarabel CSC.
fn csc(m: usize, n: usize, dense: &[f64]) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in 0..n {
        for r in 0..m {
            let v = dense[r * n + c];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}
