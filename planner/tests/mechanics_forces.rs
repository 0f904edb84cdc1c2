//! Contact force LP/SOCP: analytic optima, infeasibility, simplex against clarabel,
//! and pyramid against cone.

#[path = "support/microlp.rs"]
mod microlp;

use planner::mechanics::forces::{
    ForceContact, ForceError, ForceLimit, ForceOutcome, Friction, Solver, Vec3, equilibrium_gap,
    equilibrium_residual, gravity_wrench, solve_limited,
};

/// The solvers compared: the crate's two and microlp on the simplex's edge LP.
#[derive(Debug, Clone, Copy, PartialEq)]
enum By {
    Simplex,
    Clarabel,
    Microlp,
}

fn solve(
    c: &[ForceContact],
    w: &[f64; 6],
    fr: Friction,
    by: By,
) -> Result<ForceOutcome, ForceError> {
    match by {
        By::Simplex => planner::mechanics::forces::solve(c, w, fr, Solver::Simplex),
        By::Clarabel => planner::mechanics::forces::solve(c, w, fr, Solver::Clarabel),
        By::Microlp => microlp::solve(c, w, fr),
    }
}

/// Symmetric three-finger grasp of a sphere at latitude -beta with tangent `t1` rotated
/// by `tilt` from the upward meridian.
fn sym_grasp(radius: f64, beta: f64, mu: f64, tilt: f64) -> Vec<ForceContact> {
    (0..3)
        .map(|i| {
            let th = 2.0 * std::f64::consts::PI / 3.0 * i as f64;
            let p = Vec3::new(beta.cos() * th.cos(), beta.cos() * th.sin(), -beta.sin()) * radius;
            let up = Vec3::new(beta.sin() * th.cos(), beta.sin() * th.sin(), beta.cos());
            let side = Vec3::new(-th.sin(), th.cos(), 0.0);
            let t1 = up * tilt.cos() + side * tilt.sin();
            ForceContact::new(p, -p, Some(t1), mu).unwrap()
        })
        .collect()
}

#[test]
fn symmetric_sphere_grasp_known_optimum() {
    let (m, g, mu, beta) = (0.2, 9.81, 0.5, 0.3f64);
    let w = gravity_wrench(m, &Vec3::zeros(), &Vec3::new(0.0, 0.0, -g));
    // By hand: 3 (fn sin beta + mu fn cos beta) = m g.
    let exact = m * g / (beta.sin() + mu * beta.cos());
    let c = sym_grasp(0.03, beta, mu, 0.0);
    for (fr, solver) in [
        (Friction::Pyramid4, By::Simplex),
        (Friction::Pyramid4, By::Microlp),
        (Friction::Pyramid4, By::Clarabel),
        (Friction::Inscribed(4), By::Simplex),
        (Friction::Inscribed(4), By::Clarabel),
        (Friction::Cone, By::Clarabel),
    ] {
        let s = solve(&c, &w, fr, solver).unwrap();
        let s = s
            .solution()
            .unwrap_or_else(|| panic!("{fr:?} {solver:?} infeasible"));
        assert!(
            (s.sum_fn - exact).abs() < 1e-6 * exact,
            "{fr:?} {solver:?}: {} vs {exact}",
            s.sum_fn
        );
        assert!(equilibrium_residual(&c, &s.f_n, &w) < 1e-7);
    }
    // Tangents at 45 deg: the circumscribed pyramid allows sqrt(2) mu along the meridian.
    let c = sym_grasp(0.03, beta, mu, std::f64::consts::FRAC_PI_4);
    let exact45 = m * g / (beta.sin() + 2f64.sqrt() * mu * beta.cos());
    let s = solve(&c, &w, Friction::Pyramid4, By::Simplex).unwrap();
    assert!((s.solution().unwrap().sum_fn - exact45).abs() < 1e-6 * exact45);
    let s = solve(&c, &w, Friction::Cone, By::Clarabel).unwrap();
    assert!((s.solution().unwrap().sum_fn - exact).abs() < 1e-6 * exact);
}

#[test]
fn sliding_contact_force_on_cone_boundary() {
    let (m, g, mu, beta) = (0.2, 9.81, 0.5, 0.3f64);
    let w = gravity_wrench(m, &Vec3::zeros(), &Vec3::new(0.0, 0.0, -g));
    let mut c = sym_grasp(0.03, beta, mu, 0.0);
    // Finger 0 slides upwards (drags the object up): f0 = fn (n + mu up).
    let up = c[0].t1;
    c[0] = c[0].sliding(up).unwrap();
    for solver in [By::Simplex, By::Microlp, By::Clarabel] {
        let s = solve(&c, &w, Friction::Cone, solver);
        let s = match solver {
            By::Simplex | By::Microlp => {
                assert!(s.is_err(), "simplex must refuse the cone");
                solve(&c, &w, Friction::Pyramid4, solver).unwrap()
            }
            By::Clarabel => s.unwrap(),
        };
        let s = s.solution().unwrap().clone();
        let f0 = s.f_n[0];
        let fn0 = f0.dot(&c[0].n);
        assert!((f0 - (c[0].n + up * mu) * fn0).norm() < 1e-6);
        assert!(equilibrium_residual(&c, &s.f_n, &w) < 1e-7);
    }
}

#[test]
fn one_hemisphere_against_gravity_is_infeasible() {
    // All contacts above the equator pushing down; gravity pulls down; mu small.
    let (m, g) = (0.2, 9.81);
    let w = gravity_wrench(m, &Vec3::zeros(), &Vec3::new(0.0, 0.0, -g));
    let c = sym_grasp(0.03, -1.0, 0.1, 0.0);
    for (fr, solver) in [
        (Friction::Pyramid4, By::Simplex),
        (Friction::Pyramid4, By::Clarabel),
        (Friction::Cone, By::Clarabel),
    ] {
        assert_eq!(
            solve(&c, &w, fr, solver).unwrap(),
            ForceOutcome::Infeasible,
            "{fr:?} {solver:?}"
        );
    }
    // Two contacts cannot resist a torque about the line through them.
    let c2 = vec![
        ForceContact::new(
            Vec3::new(0.03, 0.0, 0.0),
            Vec3::new(-1.0, 0.0, 0.0),
            None,
            0.5,
        )
        .unwrap(),
        ForceContact::new(
            Vec3::new(-0.03, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            None,
            0.5,
        )
        .unwrap(),
    ];
    let torque = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
    assert_eq!(
        solve(&c2, &torque, Friction::Pyramid4, By::Simplex).unwrap(),
        ForceOutcome::Infeasible
    );
    // ...but they can squeeze-hold against a small force along their line? No: against
    // gravity along y with mu 0.5 they can.
    let gy = [0.0, -1.0, 0.0, 0.0, 0.0, 0.0];
    let s = solve(&c2, &gy, Friction::Pyramid4, By::Simplex).unwrap();
    assert!((s.solution().unwrap().sum_fn - 2.0).abs() < 1e-9);
}

/// Small deterministic generator (xorshift64*).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.next() * 2.0 - 1.0,
                self.next() * 2.0 - 1.0,
                self.next() * 2.0 - 1.0,
            );
            if v.norm() > 0.1 && v.norm() < 1.0 {
                return v.normalize();
            }
        }
    }
}

fn random_grasp(rng: &mut Rng) -> (Vec<ForceContact>, [f64; 6]) {
    let k = 2 + (rng.next() * 3.0) as usize; // 2..4 contacts
    let r = 0.02 + 0.03 * rng.next();
    let c = (0..k)
        .map(|_| {
            let p = rng.unit() * r;
            let t = rng.unit();
            ForceContact::new(p, -p, Some(t), 0.2 + 0.8 * rng.next()).unwrap()
        })
        .collect();
    let f = rng.unit() * (0.5 + 3.0 * rng.next());
    let com = rng.unit() * (0.3 * r * rng.next());
    let t = com.cross(&f);
    (c, [f.x, f.y, f.z, t.x, t.y, t.z])
}

/// The friction model of random case `i`: the 4-sided and the inscribed 6-sided
/// pyramid in turn.
fn case_friction(i: usize) -> Friction {
    if i.is_multiple_of(2) {
        Friction::Pyramid4
    } else {
        Friction::Inscribed(6)
    }
}

#[test]
fn simplex_agrees_with_clarabel_on_random_grasps() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let (mut feasible, mut mismatch, mut no_verdict) = (0, 0, 0);
    let mut microlp_errors = 0;
    let n = 2000;
    for i in 0..n {
        let (c, w) = random_grasp(&mut rng);
        let fr = case_friction(i);
        let a = solve(&c, &w, fr, By::Simplex).unwrap();
        // microlp on the same edge LP (checked on a subset: it is the slowest here).
        if i % 4 == 0 {
            match solve(&c, &w, fr, By::Microlp) {
                Ok(ForceOutcome::Optimal(m)) => {
                    let Some(s) = a.solution() else {
                        panic!(
                            "case {i}: microlp optimal {} (residual {:e}), simplex infeasible, clarabel {:?}, gap {:?}",
                            m.sum_fn,
                            equilibrium_residual(&c, &m.f_n, &w),
                            solve(&c, &w, fr, By::Clarabel).map(|o| o.solution().map(|s| s.sum_fn)),
                            equilibrium_gap(&c, &w, fr)
                        )
                    };
                    assert!(
                        (m.sum_fn - s.sum_fn).abs() <= 1e-6 * (1.0 + s.sum_fn),
                        "case {i}"
                    );
                }
                Ok(ForceOutcome::Infeasible) => assert!(a.solution().is_none(), "case {i}"),
                Err(_) => {
                    // microlp fails (InternalError, or a point off equilibrium that
                    // solve() rejects) on some infeasible grasps; never on feasible ones.
                    assert!(
                        a.solution().is_none(),
                        "case {i}: microlp failed on a feasible grasp"
                    );
                    microlp_errors += 1
                }
            }
        }
        let b = match solve(&c, &w, fr, By::Clarabel) {
            Ok(b) => b,
            Err(e) => {
                // solve() falls back to the elastic problem when clarabel stalls on
                // an infeasible problem (14 of these 2000 without the fallback).
                eprintln!("case {i}: clarabel {e}");
                no_verdict += 1;
                continue;
            }
        };
        match (&a, &b) {
            (ForceOutcome::Optimal(x), ForceOutcome::Optimal(y)) => {
                feasible += 1;
                assert!(
                    (x.sum_fn - y.sum_fn).abs() <= 1e-5 * (1.0 + y.sum_fn),
                    "case {i}: {} vs {}",
                    x.sum_fn,
                    y.sum_fn
                );
                assert!(equilibrium_residual(&c, &x.f_n, &w) < 1e-8);
            }
            (ForceOutcome::Infeasible, ForceOutcome::Infeasible) => {}
            _ => mismatch += 1,
        }
    }
    assert_eq!(mismatch, 0, "feasibility verdicts differ");
    assert!(
        no_verdict == 0,
        "{no_verdict} cases without a clarabel verdict"
    );
    assert!(
        microlp_errors <= n / 4 / 5,
        "{microlp_errors} microlp failures"
    );
    println!(
        "{n} grasps: {feasible} feasible, clarabel without verdict in {no_verdict}; microlp failed on {microlp_errors} of {}",
        n / 4
    );
    assert!(feasible > n / 10, "only {feasible} feasible cases");
}

/// Random limit rows around the unlimited optimum `f`: per contact two random
/// directions `a` with bound `a . f_i + |f_i| u`, `u` in [-0.3, 1], so that a part of
/// the rows cut the unlimited optimum off and some grasps become infeasible.
fn random_limits(rng: &mut Rng, f: &[Vec3]) -> Vec<ForceLimit> {
    f.iter()
        .enumerate()
        .map(|(i, fi)| {
            let mut l = ForceLimit::new(i);
            for _ in 0..2 {
                let a = rng.unit();
                l.row(a, a.dot(fi) + fi.norm() * (1.3 * rng.next() - 0.3));
            }
            l
        })
        .collect()
}

/// The force limits (the fingers' joints and tendons in the planner) as LP rows: the
/// simplex, clarabel and microlp agree on random limited grasps, every optimum keeps the
/// limits, and limiting never lowers the optimum.
#[test]
fn limited_forces_agree_across_solvers() {
    let mut rng = Rng(0x0bad_cafe_1234_5678);
    let (mut binding, mut infeasible, mut feasible) = (0, 0, 0);
    let n = 1200;
    for i in 0..n {
        let (c, w) = random_grasp(&mut rng);
        let fr = case_friction(i);
        let free = solve(&c, &w, fr, By::Simplex).unwrap();
        let Some(unlimited) = free.solution() else {
            continue;
        };
        let limits = random_limits(&mut rng, &unlimited.f_n);
        let a = solve_limited(&c, &limits, &w, fr, Solver::Simplex).unwrap();
        let b = solve_limited(&c, &limits, &w, fr, Solver::Clarabel).unwrap();
        let m = microlp::solve_limited(&c, &limits, &w, fr);
        match (&a, &b) {
            (ForceOutcome::Optimal(x), ForceOutcome::Optimal(y)) => {
                feasible += 1;
                assert!(
                    (x.sum_fn - y.sum_fn).abs() <= 1e-5 * (1.0 + y.sum_fn),
                    "case {i}: simplex {} clarabel {}",
                    x.sum_fn,
                    y.sum_fn
                );
                assert!(equilibrium_residual(&c, &x.f_n, &w) < 1e-8, "case {i}");
                for l in &limits {
                    assert!(l.admits(&x.f_n[l.contact], 1e-8), "case {i}");
                    assert!(l.admits(&y.f_n[l.contact], 1e-5), "case {i}");
                }
                assert!(x.sum_fn >= unlimited.sum_fn - 1e-9, "case {i}");
                if x.sum_fn > unlimited.sum_fn + 1e-6 {
                    binding += 1;
                }
                if let Ok(ForceOutcome::Optimal(z)) = &m {
                    assert!(
                        (z.sum_fn - x.sum_fn).abs() <= 1e-6 * (1.0 + x.sum_fn),
                        "case {i}"
                    );
                } else {
                    panic!("case {i}: microlp {m:?} where the simplex is optimal");
                }
            }
            (ForceOutcome::Infeasible, ForceOutcome::Infeasible) => {
                infeasible += 1;
                assert!(
                    !matches!(m, Ok(ForceOutcome::Optimal(_))),
                    "case {i}: microlp optimal"
                );
            }
            _ => panic!("case {i}: simplex {a:?}, clarabel {b:?}"),
        }
    }
    println!(
        "{n} grasps, limited where they hold: {feasible} feasible ({binding} with a binding limit), {infeasible} infeasible"
    );
    assert!(
        binding > 50 && infeasible > 20,
        "{binding} binding, {infeasible} infeasible"
    );
}

/// A limit naming no contact, or with a row that is not finite, is refused.
#[test]
fn bad_limits_are_refused() {
    let c = sym_grasp(0.03, 0.3, 0.5, 0.0);
    let w = gravity_wrench(0.2, &Vec3::zeros(), &Vec3::new(0.0, 0.0, -9.81));
    let mut far = ForceLimit::new(3);
    far.row(Vec3::x(), 1.0);
    let mut nan = ForceLimit::new(0);
    nan.row(Vec3::x(), f64::NAN);
    for (k, l) in [far, nan].into_iter().enumerate() {
        for solver in [Solver::Simplex, Solver::Clarabel] {
            assert_eq!(
                solve_limited(&c, std::slice::from_ref(&l), &w, Friction::Pyramid4, solver),
                Err(ForceError::BadLimit(0)),
                "limit {k}"
            );
        }
    }
}

#[test]
fn pyramids_bracket_the_cone() {
    let mut rng = Rng(42);
    let mut diffs = Vec::new();
    let mut outer_diffs = Vec::new();
    let mut errors = 0;
    for _ in 0..300 {
        let (mut c, w) = random_grasp(&mut rng);
        c.truncate(3);
        let Ok(cone) = solve(&c, &w, Friction::Cone, By::Clarabel) else {
            errors += 1;
            continue;
        };
        let outer = solve(&c, &w, Friction::Pyramid4, By::Simplex).unwrap();
        let inner = solve(&c, &w, Friction::Inscribed(8), By::Simplex).unwrap();
        if let Some(i) = inner.solution() {
            let co = cone
                .solution()
                .expect("inscribed feasible => cone feasible");
            assert!(co.sum_fn <= i.sum_fn + 1e-6 * (1.0 + i.sum_fn));
            diffs.push((i.sum_fn - co.sum_fn) / co.sum_fn.max(1e-9));
        }
        if let Some(co) = cone.solution() {
            let o = outer
                .solution()
                .expect("cone feasible => circumscribed feasible");
            assert!(o.sum_fn <= co.sum_fn + 1e-6 * (1.0 + co.sum_fn));
            outer_diffs.push((co.sum_fn - o.sum_fn) / co.sum_fn.max(1e-9));
        }
    }
    assert!(errors <= 3, "{errors} clarabel failures");
    assert!(!diffs.is_empty());
    diffs.sort_by(f64::total_cmp);
    println!(
        "inscribed-8 over cone optimum: median {:.4}, max {:.4} ({} cases)",
        diffs[diffs.len() / 2],
        diffs[diffs.len() - 1],
        diffs.len()
    );
    outer_diffs.sort_by(f64::total_cmp);
    println!(
        "cone over circumscribed pyramid4 optimum: median {:.4}, max {:.4} ({} cases)",
        outer_diffs[outer_diffs.len() / 2],
        outer_diffs[outer_diffs.len() - 1],
        outer_diffs.len()
    );
}
