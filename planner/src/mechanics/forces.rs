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

use nalgebra::DMatrix;
pub use robot_model::Vec3;

use crate::geometry::chart::any_perpendicular;

/// Relative motion class of a contact, as far as the force constraints are concerned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactMode {
    /// Rolling, spinning or no relative motion: the force lies inside the friction cone.
    Fixed,
    /// The finger slides over the object along `dir` (object frame, tangent, need not be
    /// unit length): the force is `f_n (n + mu dir/|dir|)`.
    Sliding {
        /// Sliding direction of the finger relative to the object, object frame.
        dir: Vec3,
    },
}

/// Friction model for [`ContactMode::Fixed`] contacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Friction {
    /// `|f.t1| <= mu f.n` and `|f.t2| <= mu f.n`: the four-sided pyramid *circumscribing*
    /// the cone (edges `n +- mu t1 +- mu t2`); optimum <= cone optimum.
    Pyramid4,
    /// The `m`-sided pyramid *inscribed* in the cone (edges `n + mu (cos phi_j t1 + sin
    /// phi_j t2)`, `phi_j = 2 pi j / m`, `m >= 3`); optimum >= cone optimum.
    Inscribed(u8),
    /// The exact cone `|f_t| <= mu f_n` (SOCP; clarabel only).
    Cone,
}

/// Which solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Dense two-phase simplex over pyramid edge generators (polyhedral models only).
    Simplex,
    /// clarabel interior point (LP for pyramids, SOCP for the cone).
    Clarabel,
}

/// One point contact with friction, object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceContact {
    /// Contact point, m.
    pub p_m: Vec3,
    /// Inward unit normal.
    pub n: Vec3,
    /// First unit tangent.
    pub t1: Vec3,
    /// Second unit tangent, `t2 = n x t1`.
    pub t2: Vec3,
    /// Coulomb friction coefficient of this contact pair.
    pub mu: f64,
    /// Fixed (rolling/stationary/spin) or sliding.
    pub mode: ContactMode,
}

/// Why a force problem is rejected (not "infeasible": that is a [`ForceOutcome`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ForceError {
    /// A vector contains NaN/inf or the normal has zero length.
    #[error("contact {0}: point or normal not finite or normal of zero length")]
    BadContact(usize),
    /// The given first tangent is parallel to the normal.
    #[error("contact {0}: t1 is parallel to n")]
    BadTangent(usize),
    /// The sliding direction has no component tangent to the surface.
    #[error("contact {0}: sliding direction is not tangent to the surface")]
    BadSlide(usize),
    /// mu is not finite and >= 0.
    #[error("contact {0}: friction coefficient must be finite and >= 0")]
    BadMu(usize),
    /// The wrench contains NaN/inf.
    #[error("wrench not finite")]
    BadWrench,
    /// The simplex does not handle the exact cone, or an inscribed pyramid has < 3 sides.
    #[error("unsupported friction model for this solver: {0}")]
    Unsupported(&'static str),
    /// The solver stopped without a verdict.
    #[error("solver failed: {0}")]
    Solver(String),
}

impl ForceContact {
    /// A fixed contact; `t1` is orthogonalised against `n`, or chosen if `None`.
    pub fn new(p_m: Vec3, n: Vec3, t1: Option<Vec3>, mu: f64) -> Result<Self, ForceError> {
        Self::checked(0, p_m, n, t1, mu)
    }

    /// As [`ForceContact::new`], with the contact index `i` used in errors.
    pub fn checked(
        i: usize,
        p_m: Vec3,
        n: Vec3,
        t1: Option<Vec3>,
        mu: f64,
    ) -> Result<Self, ForceError> {
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        if !finite(&p_m) || !finite(&n) || n.norm() < 1e-12 {
            return Err(ForceError::BadContact(i));
        }
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(ForceError::BadMu(i));
        }
        let n = n.normalize();
        let t1 = match t1 {
            Some(t) => {
                if !finite(&t) {
                    return Err(ForceError::BadTangent(i));
                }
                let t = t - n * n.dot(&t);
                if t.norm() < 1e-9 {
                    return Err(ForceError::BadTangent(i));
                }
                t.normalize()
            }
            None => any_perpendicular(&n),
        };
        let t2 = n.cross(&t1);
        Ok(Self {
            p_m,
            n,
            t1,
            t2,
            mu,
            mode: ContactMode::Fixed,
        })
    }

    /// The same contact, sliding along `dir` (projected onto the tangent plane).
    pub fn sliding(mut self, dir: Vec3) -> Result<Self, ForceError> {
        let d = dir - self.n * self.n.dot(&dir);
        if !d.iter().all(|x| x.is_finite()) || d.norm() < 1e-12 {
            return Err(ForceError::BadSlide(0));
        }
        self.mode = ContactMode::Sliding { dir: d.normalize() };
        Ok(self)
    }

    /// Force generators (edges of the friction polyhedron) of this contact; each has unit
    /// normal component, so the sum of the multipliers is the normal force.
    fn generators(&self, friction: Friction, out: &mut Vec<Vec3>) -> Result<(), ForceError> {
        match self.mode {
            ContactMode::Sliding { dir } => {
                out.push(self.n + dir.normalize() * self.mu);
            }
            ContactMode::Fixed => match friction {
                Friction::Pyramid4 => {
                    for (a, b) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                        out.push(self.n + (self.t1 * a + self.t2 * b) * self.mu);
                    }
                }
                Friction::Inscribed(m) => {
                    if m < 3 {
                        return Err(ForceError::Unsupported(
                            "inscribed pyramid needs >= 3 sides",
                        ));
                    }
                    for j in 0..m {
                        let phi = 2.0 * std::f64::consts::PI * j as f64 / m as f64;
                        out.push(self.n + (self.t1 * phi.cos() + self.t2 * phi.sin()) * self.mu);
                    }
                }
                Friction::Cone => {
                    return Err(ForceError::Unsupported(
                        "the simplex cannot handle the exact cone",
                    ));
                }
            },
        }
        Ok(())
    }
}

/// Optimal contact forces.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSolution {
    /// Force applied by each finger on the object, object frame, N.
    pub f_n: Vec<Vec3>,
    /// Sum of the normal components, N (the LP objective).
    pub sum_fn: f64,
}

/// Result of a force problem.
#[derive(Debug, Clone, PartialEq)]
pub enum ForceOutcome {
    /// The minimum of the sum of normal forces.
    Optimal(ForceSolution),
    /// No contact forces within the friction model balance the wrench.
    Infeasible,
}

impl ForceOutcome {
    /// The solution, if optimal.
    pub fn solution(&self) -> Option<&ForceSolution> {
        match self {
            ForceOutcome::Optimal(s) => Some(s),
            ForceOutcome::Infeasible => None,
        }
    }
}

/// The external wrench `[fx, fy, fz, tx, ty, tz]` (N, N m, about the object-frame
/// origin) of gravity `g_m_s2` (object frame) acting on mass `mass_kg` at `com_m`.
pub fn gravity_wrench(mass_kg: f64, com_m: &Vec3, g_m_s2: &Vec3) -> [f64; 6] {
    let f = g_m_s2 * mass_kg;
    let t = com_m.cross(&f);
    [f.x, f.y, f.z, t.x, t.y, t.z]
}

/// Solves the paper's LP (or the SOCP for [`Friction::Cone`]): minimise `sum_i f_i . n_i`
/// subject to `sum_i [f_i; p_i x f_i] + wrench = 0` and the friction constraint of each
/// contact. `wrench` is the external wrench on the object about the object-frame origin.
pub fn solve(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    friction: Friction,
    solver: Solver,
) -> Result<ForceOutcome, ForceError> {
    check_inputs(contacts, wrench)?;
    match solver {
        Solver::Simplex => solve_simplex(contacts, wrench, friction),
        Solver::Clarabel => match solve_clarabel(contacts, wrench, friction, false) {
            Ok(r) => Ok(r.0),
            // clarabel sometimes stalls on infeasible problems without a certificate:
            // decide with the (always feasible) elastic problem.
            Err(ForceError::Solver(msg)) => {
                let tol = 1e-6 * (1.0 + wrench.iter().fold(0.0f64, |m, x| m.max(x.abs())));
                match equilibrium_gap(contacts, wrench, friction) {
                    Ok(gap) if gap > tol => Ok(ForceOutcome::Infeasible),
                    _ => Err(ForceError::Solver(msg)),
                }
            }
            Err(e) => Err(e),
        },
    }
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
    if !wrench.iter().all(|x| x.is_finite()) {
        return Err(ForceError::BadWrench);
    }
    match solve_clarabel(contacts, wrench, friction, true)? {
        (_, Some(gap)) => Ok(gap),
        _ => Err(ForceError::Solver("elastic problem not solved".into())),
    }
}

/// Wrench column `[g; p x g]` of a force `g` at `p`: a column of the structure matrix of
/// the equilibrium rows.
pub fn wrench_column(p: &Vec3, g: &Vec3) -> [f64; 6] {
    let t = p.cross(g);
    [g.x, g.y, g.z, t.x, t.y, t.z]
}

/// Edge generators of all contacts (each with unit normal component, see
/// [`ForceContact`]'s friction models) and the contact owning each: the columns of the
/// edge LP `min sum lambda s.t. sum_j lambda_j [g_j; p_j x g_j] + wrench = 0, lambda >= 0`
/// the simplex solves.
pub fn edge_generators(
    contacts: &[ForceContact],
    friction: Friction,
) -> Result<(Vec<Vec3>, Vec<usize>), ForceError> {
    let mut gens = Vec::new();
    let mut owner = Vec::new();
    for (i, c) in contacts.iter().enumerate() {
        let before = gens.len();
        c.generators(friction, &mut gens)?;
        owner.extend(std::iter::repeat_n(i, gens.len() - before));
    }
    Ok((gens, owner))
}

fn solve_simplex(
    contacts: &[ForceContact],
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
    match simplex_min_sum(&a, &b) {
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

/// `min 1^T x  s.t.  A x = b, x >= 0` by a dense two-phase tableau simplex with Bland's
/// rule (no cycling). Rows of `A` are scaled to unit max norm first. Returns `None` if
/// infeasible. The objective is bounded below by 0, so there is no unbounded case.
pub fn simplex_min_sum(a: &DMatrix<f64>, b: &[f64]) -> Option<Vec<f64>> {
    let m = a.nrows();
    let n = a.ncols();
    // Tableau: m constraint rows + 1 objective row; columns: n originals, m artificials, rhs.
    let w = n + m + 1;
    let mut t = vec![0.0; (m + 1) * w];
    let idx = |r: usize, c: usize| r * w + c;
    let bnorm = b.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    for r in 0..m {
        let mut scale = b[r].abs();
        for c in 0..n {
            scale = scale.max(a[(r, c)].abs());
        }
        let scale = if scale > 0.0 { 1.0 / scale } else { 1.0 };
        let sign = if b[r] < 0.0 { -1.0 } else { 1.0 };
        for c in 0..n {
            t[idx(r, c)] = sign * scale * a[(r, c)];
        }
        t[idx(r, n + r)] = 1.0;
        t[idx(r, w - 1)] = sign * scale * b[r];
    }
    let mut basis: Vec<usize> = (n..n + m).collect();
    const EPS: f64 = 1e-11;
    // Phase 1 objective: minimise sum of artificials; reduced costs = -sum of rows.
    for c in 0..w {
        let mut s = 0.0;
        for r in 0..m {
            s += t[idx(r, c)];
        }
        t[idx(m, c)] = if (n..n + m).contains(&c) { 0.0 } else { -s };
    }
    let pivot = |t: &mut Vec<f64>, basis: &mut Vec<usize>, pr: usize, pc: usize| {
        let pv = t[idx(pr, pc)];
        for c in 0..w {
            t[idx(pr, c)] /= pv;
        }
        for r in 0..=m {
            if r != pr {
                let f = t[idx(r, pc)];
                if f != 0.0 {
                    for c in 0..w {
                        t[idx(r, c)] -= f * t[idx(pr, c)];
                    }
                }
            }
        }
        basis[pr] = pc;
    };
    let run = |t: &mut Vec<f64>, basis: &mut Vec<usize>, ncols: usize| {
        for _ in 0..10_000 {
            // Bland: first column with negative reduced cost.
            let Some(pc) = (0..ncols).find(|&c| t[idx(m, c)] < -EPS) else {
                return;
            };
            let mut best: Option<(usize, f64)> = None;
            for r in 0..m {
                let arc = t[idx(r, pc)];
                if arc > EPS {
                    let ratio = t[idx(r, w - 1)] / arc;
                    match best {
                        None => best = Some((r, ratio)),
                        Some((br, bratio)) => {
                            if ratio < bratio - 1e-14
                                || (ratio <= bratio + 1e-14 && basis[r] < basis[br])
                            {
                                best = Some((r, ratio));
                            }
                        }
                    }
                }
            }
            let Some((pr, _)) = best else {
                return; // unbounded: cannot happen for these objectives
            };
            pivot(t, basis, pr, pc);
        }
    };
    run(&mut t, &mut basis, n + m);
    // Phase-1 optimum is -t[m][rhs].
    let infeas = -t[idx(m, w - 1)];
    let _ = bnorm;
    if infeas > 1e-9 {
        return None;
    }
    // Drive artificials out of the basis where possible.
    for r in 0..m {
        if basis[r] >= n
            && let Some(c) = (0..n).find(|&c| t[idx(r, c)].abs() > 1e-9)
        {
            pivot(&mut t, &mut basis, r, c);
        }
    }
    // Phase 2: costs 1 on originals; artificial columns may not enter (ncols = n).
    for c in 0..w {
        t[idx(m, c)] = if c < n { 1.0 } else { 0.0 };
    }
    for r in 0..m {
        let bc = basis[r];
        let cost = if bc < n { 1.0 } else { 0.0 };
        if cost != 0.0 {
            for c in 0..w {
                t[idx(m, c)] -= cost * t[idx(r, c)];
            }
        }
    }
    run(&mut t, &mut basis, n);
    let mut x = vec![0.0; n];
    for r in 0..m {
        if basis[r] < n {
            x[basis[r]] = t[idx(r, w - 1)].max(0.0);
        }
    }
    Some(x)
}

/// Dense (row-major) to clarabel CSC.
fn csc(m: usize, n: usize, dense: &[f64]) -> clarabel::algebra::CscMatrix<f64> {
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
    clarabel::algebra::CscMatrix::new(m, n, colptr, rowval, nzval)
}

fn solve_clarabel(
    contacts: &[ForceContact],
    wrench: &[f64; 6],
    friction: Friction,
    elastic: bool,
) -> Result<(ForceOutcome, Option<f64>), ForceError> {
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };
    // Variables: fixed contact -> (fn, ft1, ft2) in its contact frame; sliding -> fn.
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
    // Constraint rows: 6 equalities, then nonneg rows, then SOC blocks.
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    // Torque rows scaled by the grasp size (conditioning of the interior point method).
    let len = contacts
        .iter()
        .fold(0.0f64, |s, c| s.max(c.p_m.norm()))
        .max(1e-6);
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
    let mut cones = vec![SupportedConeT::ZeroConeT(6)];
    // s = b - A x >= 0 rows: write each as (coefficients a, s = -a.x >= 0 means a.x <= 0).
    let mut lin: Vec<Vec<f64>> = Vec::new();
    let mut socs: Vec<[Vec<f64>; 3]> = Vec::new();
    for (i, c) in contacts.iter().enumerate() {
        let o = off[i];
        match c.mode {
            ContactMode::Sliding { .. } => {
                let mut r = vec![0.0; nv];
                r[o] = -1.0; // -fn <= 0
                lin.push(r);
            }
            ContactMode::Fixed => match friction {
                Friction::Pyramid4 => {
                    let mut r = vec![0.0; nv];
                    r[o] = -1.0;
                    lin.push(r);
                    for (k, s) in [(1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)] {
                        let mut r = vec![0.0; nv];
                        r[o] = -c.mu;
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
                    let mut r = vec![0.0; nv];
                    r[o] = -1.0;
                    lin.push(r);
                    for j in 0..m {
                        let phi = (2 * j + 1) as f64 * half;
                        let mut r = vec![0.0; nv];
                        r[o] = -c.mu * half.cos();
                        r[o + 1] = phi.cos();
                        r[o + 2] = phi.sin();
                        lin.push(r);
                    }
                }
                Friction::Cone => {
                    // s = (mu fn, ft1, ft2) in SOC: A rows = -(mu e_n), -e_t1, -e_t2.
                    let mut r0 = vec![0.0; nv];
                    r0[o] = -c.mu;
                    let mut r1 = vec![0.0; nv];
                    r1[o + 1] = -1.0;
                    let mut r2 = vec![0.0; nv];
                    r2[o + 2] = -1.0;
                    socs.push([r0, r1, r2]);
                    // fn >= 0 is implied by the cone when mu > 0; add it for mu = 0.
                    let mut r = vec![0.0; nv];
                    r[o] = -1.0;
                    lin.push(r);
                }
            },
        }
    }
    if elastic {
        for k in 0..12 {
            let mut r = vec![0.0; nv];
            r[nf + k] = -1.0;
            lin.push(r);
        }
    }
    if !lin.is_empty() {
        cones.push(SupportedConeT::NonnegativeConeT(lin.len()));
    }
    b.extend(std::iter::repeat_n(0.0, lin.len()));
    rows.extend(lin);
    for s in socs {
        cones.push(SupportedConeT::SecondOrderConeT(3));
        b.extend([0.0; 3]);
        rows.extend(s);
    }
    let m = rows.len();
    let dense: Vec<f64> = rows.into_iter().flatten().collect();
    let a = csc(m, nv, &dense);
    let p = clarabel::algebra::CscMatrix::<f64>::zeros((nv, nv));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| ForceError::Solver(format!("{e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| ForceError::Solver(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            let mut f = Vec::with_capacity(contacts.len());
            let mut sum_fn = 0.0;
            for (i, c) in contacts.iter().enumerate() {
                let o = off[i];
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
            let gap = elastic.then(|| x[nf..].iter().sum::<f64>());
            Ok((ForceOutcome::Optimal(ForceSolution { f_n: f, sum_fn }), gap))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Ok((ForceOutcome::Infeasible, None))
        }
        s => Err(ForceError::Solver(format!("{s:?}"))),
    }
}

/// Residual `|sum_i [f_i; p_i x f_i] + wrench|_inf` of a solution (N, N m).
pub fn equilibrium_residual(contacts: &[ForceContact], f: &[Vec3], wrench: &[f64; 6]) -> f64 {
    let mut r = *wrench;
    for (c, fi) in contacts.iter().zip(f) {
        let col = wrench_column(&c.p_m, fi);
        for k in 0..6 {
            r[k] += col[k];
        }
    }
    r.iter().fold(0.0, |s, x| s.max(x.abs()))
}
