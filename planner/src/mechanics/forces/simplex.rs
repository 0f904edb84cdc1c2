//! A dense two-phase tableau simplex with Bland's rule for
//! `min c^T x s.t. A x = b, G x <= h, x >= 0`: the edge LP of the contact forces (a few
//! dozen columns, six equality rows, and the rows of the fingers' force limits).

use nalgebra::DMatrix;

/// Reduced costs and pivots below this count as zero.
const EPS: f64 = 1e-11;

/// `min 1^T x  s.t.  A x = b, x >= 0`: [`simplex_min`] without inequality rows and with
/// unit costs.
pub fn simplex_min_sum(a: &DMatrix<f64>, b: &[f64]) -> Option<Vec<f64>> {
    let g = DMatrix::<f64>::zeros(0, a.ncols());
    simplex_min(a, b, &g, &[], &vec![1.0; a.ncols()])
}

/// `min c^T x  s.t.  A x = b, G x <= h, x >= 0` with `c >= 0` by a dense two-phase
/// tableau simplex with Bland's rule (no cycling). Every row is scaled to unit max norm;
/// an inequality row gets a slack column, which starts in the basis where `h >= 0`, the
/// other rows an artificial one. Returns `None` if infeasible. The objective is bounded
/// below by 0 for `c >= 0`, so there is no unbounded case.
pub fn simplex_min(
    a: &DMatrix<f64>,
    b: &[f64],
    g: &DMatrix<f64>,
    h: &[f64],
    c: &[f64],
) -> Option<Vec<f64>> {
    let n = a.ncols();
    let mut t = Tableau::new(a, b, g, h);
    t.phase1_objective();
    t.run(t.n + t.artificials);
    // Phase-1 optimum is -t[m][rhs].
    let infeas = -t.t[t.idx(t.m, t.w - 1)];
    if infeas > 1e-9 {
        return None;
    }
    t.drive_out_artificials();
    // Phase 2: the costs on the originals (slacks cost 0); artificial columns may not
    // enter.
    t.phase2_objective(c);
    t.run(t.n);
    let mut x = t.solution();
    x.truncate(n);
    Some(x)
}

/// The tableau: `m` constraint rows and the objective row; columns: `n` originals (the
/// variables, then the slacks of the inequality rows), `artificials` artificials, the
/// right-hand side.
struct Tableau {
    m: usize,
    n: usize,
    artificials: usize,
    /// Row width, `n + artificials + 1`.
    w: usize,
    /// Row-major entries, `(m + 1) * w`.
    t: Vec<f64>,
    /// Basic column of every constraint row.
    basis: Vec<usize>,
}

impl Tableau {
    /// The rows `[A 0; G I] | [b; h]`, each scaled to unit max norm and signed so that
    /// its right-hand side is non-negative; an inequality row whose slack keeps a `+1`
    /// starts with the slack basic, every other row with an artificial.
    fn new(a: &DMatrix<f64>, b: &[f64], g: &DMatrix<f64>, h: &[f64]) -> Self {
        let (me, mi, nx) = (a.nrows(), g.nrows(), a.ncols());
        let m = me + mi;
        let n = nx + mi;
        let needs_artificial = |r: usize| r < me || h[r - me] < 0.0;
        let artificials = (0..m).filter(|&r| needs_artificial(r)).count();
        let w = n + artificials + 1;
        let mut t = vec![0.0; (m + 1) * w];
        let mut basis = vec![0; m];
        let mut next_artificial = n;
        for r in 0..m {
            let (row, rhs): (Vec<f64>, f64) = if r < me {
                ((0..nx).map(|c| a[(r, c)]).collect(), b[r])
            } else {
                ((0..nx).map(|c| g[(r - me, c)]).collect(), h[r - me])
            };
            let scale = row.iter().fold(rhs.abs(), |s, v| s.max(v.abs()));
            let scale = if scale > 0.0 { 1.0 / scale } else { 1.0 };
            let sign = if rhs < 0.0 { -1.0 } else { 1.0 };
            for (c, v) in row.iter().enumerate() {
                t[r * w + c] = sign * scale * v;
            }
            t[r * w + w - 1] = sign * scale * rhs;
            if r >= me {
                // The slack's own scale is free: keep its coefficient at +-1.
                t[r * w + nx + r - me] = sign;
            }
            if needs_artificial(r) {
                t[r * w + next_artificial] = 1.0;
                basis[r] = next_artificial;
                next_artificial += 1;
            } else {
                basis[r] = nx + r - me;
            }
        }
        Self {
            m,
            n,
            artificials,
            w,
            t,
            basis,
        }
    }

    fn idx(&self, r: usize, c: usize) -> usize {
        r * self.w + c
    }

    /// Phase 1 objective: minimise the sum of the artificials; reduced costs = minus the
    /// sum of the rows whose artificial is basic.
    fn phase1_objective(&mut self) {
        let (m, n) = (self.m, self.n);
        for c in 0..self.w {
            let mut s = 0.0;
            for r in 0..m {
                if self.basis[r] >= n {
                    s += self.t[self.idx(r, c)];
                }
            }
            let i = self.idx(m, c);
            self.t[i] = if (n..n + self.artificials).contains(&c) {
                0.0
            } else {
                -s
            };
        }
    }

    /// Phase 2 objective: costs `c` on the variables (0 on the slacks), reduced by the
    /// basic rows.
    fn phase2_objective(&mut self, c: &[f64]) {
        let (m, n, w) = (self.m, self.n, self.w);
        let cost = |col: usize| c.get(col).copied().unwrap_or(0.0);
        for col in 0..w {
            let i = self.idx(m, col);
            self.t[i] = if col < n { cost(col) } else { 0.0 };
        }
        for r in 0..m {
            let bc = self.basis[r];
            let k = if bc < n { cost(bc) } else { 0.0 };
            if k != 0.0 {
                for col in 0..w {
                    let (o, s) = (self.idx(m, col), self.idx(r, col));
                    self.t[o] -= k * self.t[s];
                }
            }
        }
    }

    fn pivot(&mut self, pr: usize, pc: usize) {
        let (m, w) = (self.m, self.w);
        let pv = self.t[self.idx(pr, pc)];
        for c in 0..w {
            let i = self.idx(pr, c);
            self.t[i] /= pv;
        }
        for r in 0..=m {
            if r != pr {
                let f = self.t[self.idx(r, pc)];
                if f != 0.0 {
                    for c in 0..w {
                        let (i, p) = (self.idx(r, c), self.idx(pr, c));
                        self.t[i] -= f * self.t[p];
                    }
                }
            }
        }
        self.basis[pr] = pc;
    }

    /// Pivots until no column among the first `ncols` has a negative reduced cost
    /// (Bland: the first such column enters; ties of the ratio test go to the lowest
    /// basic column).
    fn run(&mut self, ncols: usize) {
        let m = self.m;
        for _ in 0..10_000 {
            let Some(pc) = (0..ncols).find(|&c| self.t[self.idx(m, c)] < -EPS) else {
                return;
            };
            let Some(pr) = self.leaving_row(pc) else {
                return; // unbounded: cannot happen for these objectives
            };
            self.pivot(pr, pc);
        }
    }

    /// The ratio test for entering column `pc`.
    fn leaving_row(&self, pc: usize) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for r in 0..self.m {
            let arc = self.t[self.idx(r, pc)];
            if arc > EPS {
                let ratio = self.t[self.idx(r, self.w - 1)] / arc;
                match best {
                    None => best = Some((r, ratio)),
                    Some((br, bratio)) => {
                        if ratio < bratio - 1e-14
                            || (ratio <= bratio + 1e-14 && self.basis[r] < self.basis[br])
                        {
                            best = Some((r, ratio));
                        }
                    }
                }
            }
        }
        best.map(|(r, _)| r)
    }

    /// Drives artificials out of the basis where a row has an original column to pivot
    /// on.
    fn drive_out_artificials(&mut self) {
        let n = self.n;
        for r in 0..self.m {
            if self.basis[r] >= n
                && let Some(c) = (0..n).find(|&c| self.t[self.idx(r, c)].abs() > 1e-9)
            {
                self.pivot(r, c);
            }
        }
    }

    /// The basic solution over the original columns.
    fn solution(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.n];
        for r in 0..self.m {
            if self.basis[r] < self.n {
                x[self.basis[r]] = self.t[self.idx(r, self.w - 1)].max(0.0);
            }
        }
        x
    }
}
