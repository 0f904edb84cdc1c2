//! The motion sequence figure (the paper's Fig. 3).

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::plots::PlotError;
use crate::diagnostics::{Diagnostics, IntervalRecord, PoseRecord};
use crate::geometry::Vec3;
use report_page::plot::{COLOURS, svg};

/// The outline of the object at `pose` (world) projected on the world x-y plane: the
/// convex hull of the projected `samples` (object frame), counter-clockwise, closed
/// (first point repeated). Empty for no samples.
pub fn projected_outline(samples: &[[f64; 3]], pose: &PoseRecord) -> Vec<(f64, f64)> {
    let (pos_m, rot) = (pose.pos_m, pose.rotation());
    let mut pts: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| {
            let w = rot * Vec3::new(s[0], s[1], s[2]);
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

/// The chart of one panel: world x-y around the object centre.
type Panel<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// `motion.svg`: the motion as a top-down schematic, one panel per interval end (12
/// evenly chosen ones at most), projected on the world x-y plane: the object outline
/// with its x axis as a radial line, fingertips as circles (thick: the sliding finger),
/// contact force arrows.
pub fn motion_svg(d: &Diagnostics) -> Result<String, PlotError> {
    let shown = d.intervals.len().min(12);
    let n = shown.max(1);
    let cols = n.min(4);
    let rows = n.div_ceil(cols);
    svg((260 * cols as u32, 280 * rows as u32), |root| {
        let panels = root.split_evenly((rows, cols));
        // Evenly chosen intervals if there are more than 12.
        let picks: Vec<usize> = (0..shown)
            .map(|p| {
                if d.intervals.len() <= 12 {
                    p
                } else {
                    p * (d.intervals.len() - 1) / (shown - 1)
                }
            })
            .collect();
        if picks.is_empty() {
            root.draw(&Text::new(
                "no intervals in the diagnostics",
                (20, 20),
                ("sans-serif", 14),
            ))?;
        }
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
                .build_cartesian_2d(c[0] - half..c[0] + half, c[1] - half..c[1] + half)?;
            draw_object(&mut chart, d, iv)?;
            for k in 0..iv.tips_world_m.len() {
                draw_finger(&mut chart, d, iv, k, half, arrow_scale)?;
            }
        }
        Ok(())
    })
}

/// The object outline (the bounding circle if the diagnostics have no samples) and its
/// x axis from the centre to the outline (rotation about world z shows as a radial
/// line).
fn draw_object(chart: &mut Panel, d: &Diagnostics, iv: &IntervalRecord) -> Result<(), PlotError> {
    let c = iv.object_world.pos_m;
    let mut outline = projected_outline(&d.object_outline_obj_m, &iv.object_world);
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
    chart.draw_series(std::iter::once(PathElement::new(outline.clone(), BLACK)))?;
    let xa = iv.object_world.rotation() * Vec3::x();
    let l = xa.x.hypot(xa.y);
    if l > 1e-9 {
        let u = (xa.x / l, xa.y / l);
        let reach = outline
            .iter()
            .map(|p| (p.0 - c[0]) * u.0 + (p.1 - c[1]) * u.1)
            .fold(0.0, f64::max);
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(c[0], c[1]), (c[0] + reach * u.0, c[1] + reach * u.1)],
            BLACK,
        )))?;
    }
    Ok(())
}

/// Fingertip `k` as a circle (thick if its finger slides) and its contact force as an
/// arrow from the contact point.
fn draw_finger(
    chart: &mut Panel,
    d: &Diagnostics,
    iv: &IntervalRecord,
    k: usize,
    half: f64,
    arrow_scale: f64,
) -> Result<(), PlotError> {
    let tip = &iv.tips_world_m[k];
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
    chart.draw_series(std::iter::once(PathElement::new(tip_ring, style)))?;
    if let (Some(p), Some(f)) = (iv.contact_points_world_m.get(k), iv.forces_world_n.get(k)) {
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
        chart.draw_series([
            PathElement::new(vec![(p[0], p[1]), e], col.stroke_width(2)),
            PathElement::new(vec![head(1.0), e, head(-1.0)], col.stroke_width(2)),
        ])?;
    }
    Ok(())
}
