//! A dense two-phase tableau simplex with Bland's rule for `min 1^T x s.t. A x = b,
//! x >= 0`: the edge LP of the contact forces (a few dozen columns, six rows).

use nalgebra::DMatrix;

/// Reduced costs and pivots below this count as zero.
const EPS: f64 = 1e-11;

/// `min 1^T x  s.t.  A x = b, x >= 0` by a dense two-phase tableau simplex with Bland's
/// rule (no cycling). Rows of `A` are scaled to unit max norm first. Returns `None` if
/// infeasible. The objective is bounded below by 0, so there is no unbounded case.
pub fn simplex_min_sum(a: &DMatrix<f64>, b: &[f64]) -> Option<Vec<f64>> {
    let mut t = Tableau::new(a, b);
    t.phase1_objective();
    let (n, m) = (t.n, t.m);
    t.run(n + m);
    // Phase-1 optimum is -t[m][rhs].
    let infeas = -t.t[t.idx(m, t.w - 1)];
    if infeas > 1e-9 {
        return None;
    }
    t.drive_out_artificials();
    // Phase 2: costs 1 on originals; artificial columns may not enter (ncols = n).
    t.phase2_objective();
    t.run(n);
    Some(t.solution())
}

/// The tableau: `m` constraint rows and the objective row; columns: `n` originals, `m`
/// artificials, the right-hand side.
struct Tableau {
    m: usize,
    n: usize,
    /// Row width, `n + m + 1`.
    w: usize,
    /// Row-major entries, `(m + 1) * w`.
    t: Vec<f64>,
    /// Basic column of every constraint row.
    basis: Vec<usize>,
}

impl Tableau {
    /// The scaled rows `sign * A / scale | I | sign * b / scale` (each row's sign makes
    /// its right-hand side non-negative), the artificials basic.
    fn new(a: &DMatrix<f64>, b: &[f64]) -> Self {
        let m = a.nrows();
        let n = a.ncols();
        let w = n + m + 1;
        let mut t = vec![0.0; (m + 1) * w];
        let idx = |r: usize, c: usize| r * w + c;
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
        Self {
            m,
            n,
            w,
            t,
            basis: (n..n + m).collect(),
        }
    }

    fn idx(&self, r: usize, c: usize) -> usize {
        r * self.w + c
    }

    /// Phase 1 objective: minimise the sum of the artificials; reduced costs = -sum of
    /// the rows.
    fn phase1_objective(&mut self) {
        let (m, n) = (self.m, self.n);
        for c in 0..self.w {
            let mut s = 0.0;
            for r in 0..m {
                s += self.t[self.idx(r, c)];
            }
            let i = self.idx(m, c);
            self.t[i] = if (n..n + m).contains(&c) { 0.0 } else { -s };
        }
    }

    /// Phase 2 objective: costs 1 on the originals, reduced by the basic rows.
    fn phase2_objective(&mut self) {
        let (m, n, w) = (self.m, self.n, self.w);
        for c in 0..w {
            let i = self.idx(m, c);
            self.t[i] = if c < n { 1.0 } else { 0.0 };
        }
        for r in 0..m {
            let bc = self.basis[r];
            let cost = if bc < n { 1.0 } else { 0.0 };
            if cost != 0.0 {
                for c in 0..w {
                    let (o, s) = (self.idx(m, c), self.idx(r, c));
                    self.t[o] -= cost * self.t[s];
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
