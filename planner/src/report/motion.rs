//! The motion sequence figure (the paper's Fig. 3).

use std::path::Path;

use plotters::prelude::*;

use super::plots::COLOURS;
use crate::diagnostics::Diagnostics;

/// The outline of the object at pose (`pos_m`, `quat_wxyz`) projected on the world x-y
/// plane: the convex hull of the projected `samples` (object frame), counter-clockwise,
/// closed (first point repeated). Empty for no samples.
pub fn projected_outline(
    samples: &[[f64; 3]],
    pos_m: [f64; 3],
    quat_wxyz: [f64; 4],
) -> Vec<(f64, f64)> {
    let q = quat_wxyz;
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0], q[1], q[2], q[3],
    ));
    let mut pts: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| {
            let w = rot * nalgebra::Vector3::new(s[0], s[1], s[2]);
            (pos_m[0] + w.x, pos_m[1] + w.y)
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    // Andrew's monotone chain.
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in it {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull.push(hull[0]);
    hull
}

/// Writes `motion.svg`.
pub fn motion_svg(d: &Diagnostics, path: &Path) -> Result<(), String> {
    let n = d.intervals.len().clamp(1, 12);
    let cols = n.min(4);
    let rows = n.div_ceil(cols);
    let root = SVGBackend::new(path, (260 * cols as u32, 280 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((rows, cols));
    // Evenly chosen intervals if there are more than 12.
    let picks: Vec<usize> = (0..n)
        .map(|p| {
            if d.intervals.len() <= 12 {
                p
            } else {
                p * (d.intervals.len() - 1) / (n - 1)
            }
        })
        .collect();
    let half = (d.object_radius_m + 3.0 * d.tip_radius_m).max(1e-3) * 1.3;
    let fmax = d
        .intervals
        .iter()
        .flat_map(|i| {
            i.forces_world_n
                .iter()
                .map(|f| (f[0] * f[0] + f[1] * f[1]).sqrt())
        })
        .fold(1e-9, f64::max);
    let arrow_scale = 0.6 * half / fmax;
    for (panel, &ii) in panels.iter().zip(&picks) {
        let iv = &d.intervals[ii];
        let c = iv.object_world.pos_m;
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "seg {} int {} slide f{}",
                    iv.segment,
                    iv.interval,
                    iv.sliding_finger.map_or("-".into(), |f| f.to_string())
                ),
                ("sans-serif", 13),
            )
            .margin(6)
            .build_cartesian_2d(c[0] - half..c[0] + half, c[1] - half..c[1] + half)
            .map_err(|e| e.to_string())?;
        // Object outline (the bounding circle if the diagnostics have no samples) and
        // its x axis (rotation about world z shows as a radial line).
        let mut outline = projected_outline(
            &d.object_outline_obj_m,
            iv.object_world.pos_m,
            iv.object_world.quat_wxyz,
        );
        if outline.len() < 3 {
            outline = (0..=48)
                .map(|j| {
                    let a = std::f64::consts::TAU * j as f64 / 48.0;
                    (
                        c[0] + d.object_radius_m * a.cos(),
                        c[1] + d.object_radius_m * a.sin(),
                    )
                })
                .collect();
        }
        chart
            .draw_series(std::iter::once(PathElement::new(outline.clone(), BLACK)))
            .map_err(|e| e.to_string())?;
        let q = iv.object_world.quat_wxyz;
        let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[0], q[1], q[2], q[3],
        ));
        // The x axis drawn from the centre to the outline (its support along the axis).
        let xa = rot * nalgebra::Vector3::x();
        let l = xa.x.hypot(xa.y);
        if l > 1e-9 {
            let u = (xa.x / l, xa.y / l);
            let reach = outline
                .iter()
                .map(|p| (p.0 - c[0]) * u.0 + (p.1 - c[1]) * u.1)
                .fold(0.0, f64::max);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(c[0], c[1]), (c[0] + reach * u.0, c[1] + reach * u.1)],
                    BLACK,
                )))
                .map_err(|e| e.to_string())?;
        }
        for (k, tip) in iv.tips_world_m.iter().enumerate() {
            let col = COLOURS[iv.fingers.get(k).copied().unwrap_or(k) % COLOURS.len()];
            let tip_ring: Vec<(f64, f64)> = (0..=24)
                .map(|j| {
                    let a = std::f64::consts::TAU * j as f64 / 24.0;
                    (
                        tip[0] + d.tip_radius_m * a.cos(),
                        tip[1] + d.tip_radius_m * a.sin(),
                    )
                })
                .collect();
            let sliding = iv.sliding_finger == iv.fingers.get(k).copied();
            let style = if sliding {
                col.stroke_width(3)
            } else {
                col.stroke_width(1)
            };
            chart
                .draw_series(std::iter::once(PathElement::new(tip_ring, style)))
                .map_err(|e| e.to_string())?;
            if let (Some(p), Some(f)) = (iv.contact_points_world_m.get(k), iv.forces_world_n.get(k))
            {
                let e = (p[0] + f[0] * arrow_scale, p[1] + f[1] * arrow_scale);
                let (dx, dy) = (e.0 - p[0], e.1 - p[1]);
                let l = (dx * dx + dy * dy).sqrt().max(1e-12);
                let (ux, uy) = (dx / l, dy / l);
                let h = 0.25 * l.min(half * 0.3);
                let head = |s: f64| {
                    (
                        e.0 - h * (ux * 0.87 - s * uy * 0.5),
                        e.1 - h * (uy * 0.87 + s * ux * 0.5),
                    )
                };
                chart
                    .draw_series([
                        PathElement::new(vec![(p[0], p[1]), e], col.stroke_width(2)),
                        PathElement::new(vec![head(1.0), e, head(-1.0)], col.stroke_width(2)),
                    ])
                    .map_err(|e| e.to_string())?;
            }
        }
    }
    root.present().map_err(|e| e.to_string())
}
