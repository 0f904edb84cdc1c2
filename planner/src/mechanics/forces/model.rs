//! The force problem: point contacts with friction (object frame), the friction models,
//! the wrench columns of the equilibrium rows (the structure matrix) and the outcomes.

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
    /// A force limit names no contact of the problem, or has a row that is not finite.
    #[error("force limit {0}: no such contact, or a row not finite")]
    BadLimit(usize),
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

/// Linear limits on the force of one contact, from what the finger exerting it can
/// do: rows `a . f <= b` with `f` the contact's force on the object (object frame, N).
/// [`ForceLimit::row`] stores every row with `|a| = 1`, so that `b` is in newtons and
/// all rows are conditioned alike.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceLimit {
    /// Index of the contact in the contact list.
    pub contact: usize,
    /// The rows `(a, b)`.
    pub rows: Vec<(Vec3, f64)>,
}

impl ForceLimit {
    /// No rows yet, for contact `contact`.
    pub fn new(contact: usize) -> Self {
        Self {
            contact,
            rows: Vec::new(),
        }
    }

    /// Adds `a . f <= b` (normalised; a row with `a = 0` is kept as `0 <= b`).
    pub fn row(&mut self, a: Vec3, b: f64) {
        let norm = a.norm();
        if norm > 1e-12 {
            self.rows.push((a / norm, b / norm));
        } else {
            self.rows.push((Vec3::zeros(), b));
        }
    }

    /// Whether force `f` keeps every row (to `tol_n` newtons).
    pub fn admits(&self, f: &Vec3, tol_n: f64) -> bool {
        self.rows.iter().all(|(a, b)| a.dot(f) <= b + tol_n)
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

/// Wrench column `[g; p x g]` of a force `g` at `p`: a column of the structure matrix of
/// the equilibrium rows.
pub fn wrench_column(p: &Vec3, g: &Vec3) -> [f64; 6] {
    let t = p.cross(g);
    [g.x, g.y, g.z, t.x, t.y, t.z]
}

/// The grasp size `L`: the largest contact distance from the object-frame origin (at
/// least 1e-6 m). Solvers divide the torque rows of the equilibrium by it, so that all
/// six rows are in newtons.
pub fn torque_scale(contacts: &[ForceContact]) -> f64 {
    contacts
        .iter()
        .fold(0.0f64, |s, c| s.max(c.p_m.norm()))
        .max(1e-6)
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
