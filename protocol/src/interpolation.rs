//! How a board moves between the steps of its trajectory: part of what a trajectory
//! means, so the host's and the boards' limit checks evaluate exactly what is played.
//!
//! * **Arm trajectories** are played as a cubic Hermite spline through the steps
//!   (`firmware-arc`'s player). The rate at an inner step is the Catmull-Rom rate
//!   [`knot_rate`] `(q_{i+1} - q_{i-1}) / (t_{i+1} - t_{i-1})`, zero at the first and
//!   last step: a trajectory starts and ends at rest. Angle and rate are continuous, the
//!   acceleration is linear within a segment, so a segment's extremes are at its ends
//!   or at the roots of a quadratic ([`segment_extremes`]).
//! * **Hand trajectories** are played by linear interpolation of the steps (the tendon
//!   controller's reference shaper smooths the corners).

/// Angle, rate and acceleration on a cubic Hermite segment from `(qa, va)` to
/// `(qb, vb)` of duration `h_s` (> 0) at `s` in [0, 1] (`t = t_a + s h_s`).
pub fn hermite(qa: f64, va: f64, qb: f64, vb: f64, h_s: f64, s: f64) -> (f64, f64, f64) {
    let h = h_s;
    let (s2, s3) = (s * s, s * s * s);
    let q = (2.0 * s3 - 3.0 * s2 + 1.0) * qa
        + (s3 - 2.0 * s2 + s) * h * va
        + (-2.0 * s3 + 3.0 * s2) * qb
        + (s3 - s2) * h * vb;
    let qd = ((6.0 * s2 - 6.0 * s) * qa
        + (3.0 * s2 - 4.0 * s + 1.0) * h * va
        + (-6.0 * s2 + 6.0 * s) * qb
        + (3.0 * s2 - 2.0 * s) * h * vb)
        / h;
    let qdd = ((12.0 * s - 6.0) * qa
        + (6.0 * s - 4.0) * h * va
        + (-12.0 * s + 6.0) * qb
        + (6.0 * s - 2.0) * h * vb)
        / (h * h);
    (q, qd, qdd)
}

/// The spline's rate at an inner step between `(t_prev_s, q_prev)` and
/// `(t_next_s, q_next)` (Catmull-Rom). First and last steps have rate 0.
pub fn knot_rate(t_prev_s: f64, q_prev: f64, t_next_s: f64, q_next: f64) -> f64 {
    (q_next - q_prev) / (t_next_s - t_prev_s)
}

/// Where a value is largest in magnitude on a segment: the value and the segment
/// parameter `s` in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    /// The signed value at `s`.
    pub value: f64,
    /// Segment parameter of the peak.
    pub s: f64,
}

impl Peak {
    fn of(candidates: impl IntoIterator<Item = (f64, f64)>) -> Peak {
        let mut best = Peak { value: 0.0, s: 0.0 };
        let mut first = true;
        for (s, value) in candidates {
            // NaN is the largest of all: a non-finite segment is never in bounds.
            if first || value.is_nan() || libm::fabs(value) > libm::fabs(best.value) {
                best = Peak { value, s };
                first = false;
            }
        }
        best
    }
}

/// Extremes of a Hermite segment ([`hermite`]'s arguments without `s`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentExtremes {
    /// Lowest angle and where.
    pub q_min: Peak,
    /// Highest angle and where.
    pub q_max: Peak,
    /// Largest |rate|.
    pub qd: Peak,
    /// Largest |acceleration| (at an end: it is linear in `s`).
    pub qdd: Peak,
}

/// Exact extremes of a Hermite segment: the angle at the ends and where the rate
/// vanishes, the rate at the ends and where the acceleration vanishes, the
/// acceleration at the ends.
pub fn segment_extremes(qa: f64, va: f64, qb: f64, vb: f64, h_s: f64) -> SegmentExtremes {
    let at = |s: f64| hermite(qa, va, qb, vb, h_s, s);
    // h * qd(s) = a s^2 + b s + c.
    let h = h_s;
    let a = 6.0 * qa + 3.0 * h * va - 6.0 * qb + 3.0 * h * vb;
    let b = -6.0 * qa - 4.0 * h * va + 6.0 * qb - 2.0 * h * vb;
    let c = h * va;
    let inside = |s: f64| s > 0.0 && s < 1.0;
    let mut stationary = [f64::NAN; 2];
    if a != 0.0 {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let r = libm::sqrt(disc);
            stationary = [(-b - r) / (2.0 * a), (-b + r) / (2.0 * a)];
        }
    } else if b != 0.0 {
        stationary[0] = -c / b;
    }
    let q_points = [0.0, 1.0, stationary[0], stationary[1]];
    let qs = q_points
        .iter()
        .filter(|s| *s == &0.0 || *s == &1.0 || inside(**s));
    let mut q_min = Peak {
        value: f64::INFINITY,
        s: 0.0,
    };
    let mut q_max = Peak {
        value: f64::NEG_INFINITY,
        s: 0.0,
    };
    for &s in qs {
        let q = at(s).0;
        if q.is_nan() || q < q_min.value {
            q_min = Peak { value: q, s };
        }
        if q.is_nan() || q > q_max.value {
            q_max = Peak { value: q, s };
        }
    }
    let vertex = if a != 0.0 { -b / (2.0 * a) } else { f64::NAN };
    let qd = Peak::of(
        [0.0, 1.0, vertex]
            .into_iter()
            .filter(|s| *s == 0.0 || *s == 1.0 || inside(*s))
            .map(|s| (s, at(s).1)),
    );
    let qdd = Peak::of([0.0, 1.0].into_iter().map(|s| (s, at(s).2)));
    SegmentExtremes {
        q_min,
        q_max,
        qd,
        qdd,
    }
}
