//! Reports of a planning run: SVG plots (plotters, SVG backend, no fonts needed) and a
//! markdown summary.
//!
//! Files written to `out_dir`:
//! * `energy.svg`: current and best energy per evaluation of every segment's best run;
//! * `forces.svg`: contact force magnitude per contact and the LP objective per interval;
//! * `trajectories.svg`: object centre and fingertip centres over time (world x, y, z);
//! * `motion.svg`: a figure like the paper's Fig. 3: the motion sequence, one panel per
//!   interval end, projected on the world x-y plane: object outline (convex hull of the
//!   projected [`outline_samples`], see [`projected_outline`]) with its x axis as a
//!   radial line, fingertips as circles, contact force arrows;
//! * `summary.md`: the figures as tables.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use protocol::plan::Plan;

use crate::contact::Shape;
use crate::pipeline::Diagnostics;

/// Report failures.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system.
    #[error("report i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The plan or its diagnostics cannot be read.
    #[error("{0}")]
    Input(String),
    /// Drawing.
    #[error("plot {file}: {message}")]
    Plot {
        /// Which file.
        file: String,
        /// What failed.
        message: String,
    },
}

/// The files written.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// Energy plot.
    pub energy_svg: PathBuf,
    /// Force plot.
    pub forces_svg: PathBuf,
    /// Trajectory plot.
    pub trajectories_svg: PathBuf,
    /// Motion sequence (Fig. 3).
    pub motion_svg: PathBuf,
    /// Summary tables.
    pub summary_md: PathBuf,
}

impl ReportFiles {
    /// All paths.
    pub fn all(&self) -> [&Path; 5] {
        [
            &self.energy_svg,
            &self.forces_svg,
            &self.trajectories_svg,
            &self.motion_svg,
            &self.summary_md,
        ]
    }
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(80, 80, 80),
];

/// Fraction of the data range to add above the curves so that a legend of `entries` lines
/// (about 14 px each, plus its frame and offset) fits above them in a plot of
/// `area_px` height (`used_px` of it taken by caption, x labels and margins).
fn legend_headroom(area_px: u32, used_px: u32, entries: usize) -> f64 {
    let plot = area_px.saturating_sub(used_px) as f64;
    let legend = 14.0 * entries as f64 + 18.0;
    legend / (plot - legend).max(0.25 * plot).max(1.0)
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

fn plot_err(file: &Path) -> impl Fn(String) -> ReportError + '_ {
    move |message| ReportError::Plot {
        file: file.display().to_string(),
        message,
    }
}

fn energy_svg(d: &Diagnostics, path: &Path) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let xmax = d
        .segments
        .iter()
        .flat_map(|s| s.energy_trace.iter().map(|t| t.0 as f64))
        .fold(1.0, f64::max);
    let (ylo, yhi) = range(
        d.segments
            .iter()
            .flat_map(|s| s.energy_trace.iter().map(|t| t.2)),
    );
    // Penalties (100 per inadmissible interval) dwarf the admissible energies (~10):
    // a log axis shows both. Current energy can spike far above the best (infeasible
    // moves): clip the axis at twice the best's maximum.
    let best_min = d
        .segments
        .iter()
        .flat_map(|s| s.energy_trace.iter().map(|t| t.2))
        .filter(|e| *e > 0.0)
        .fold(f64::INFINITY, f64::min);
    let ylo = if best_min.is_finite() {
        0.8 * best_min
    } else {
        ylo.max(1e-3)
    };
    let yhi = (2.0 * yhi).max(ylo * 10.0);
    // Legend above the curves: extra decades on the log axis (current energies are
    // clipped at `yhi`, below the legend).
    let h = legend_headroom(root.dim_in_pixel().1, 36 + 24 + 24, d.segments.len());
    let ytop = yhi * (yhi / ylo).powf(h);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Energy per evaluation (best run of each segment)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..xmax, (ylo..ytop).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("energy evaluations")
        .y_desc("energy E(V), log scale")
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in d.segments.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                s.energy_trace
                    .iter()
                    .map(|t| (t.0 as f64, t.1.clamp(ylo, yhi))),
                c.mix(0.35),
            ))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                s.energy_trace
                    .iter()
                    .map(|t| (t.0 as f64, t.2.clamp(ylo, yhi))),
                c.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("segment {} best (light: current)", s.index))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

fn forces_svg(d: &Diagnostics, path: &Path) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let norm = |f: &[f64; 3]| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    let xmax = d.intervals.len().max(1) as f64;
    let (_, yhi) = range(
        d.intervals
            .iter()
            .flat_map(|i| i.forces_obj_n.iter().map(norm).chain([i.sum_fn_n])),
    );
    let k = d
        .intervals
        .iter()
        .map(|i| i.forces_obj_n.len())
        .max()
        .unwrap_or(0);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Contact forces per interval (LP, eq. 1)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(
            0.0..xmax,
            0.0..yhi * (1.0 + legend_headroom(root.dim_in_pixel().1, 36 + 24 + 24, k + 1)),
        )
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("interval (all segments)")
        .y_desc("force, N")
        .draw()
        .map_err(|e| e.to_string())?;
    for c in 0..k {
        let col = COLOURS[c % COLOURS.len()];
        let finger = d
            .intervals
            .first()
            .and_then(|i| i.fingers.get(c))
            .copied()
            .unwrap_or(c);
        chart
            .draw_series(LineSeries::new(
                d.intervals
                    .iter()
                    .enumerate()
                    .filter_map(|(x, i)| i.forces_obj_n.get(c).map(|f| (x as f64 + 1.0, norm(f)))),
                col.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("|f| finger {finger}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        // Sliding intervals of this finger marked with a dot.
        chart
            .draw_series(d.intervals.iter().enumerate().filter_map(|(x, i)| {
                (i.sliding_finger == Some(finger))
                    .then(|| {
                        i.forces_obj_n
                            .get(c)
                            .map(|f| Circle::new((x as f64 + 1.0, norm(f)), 4, col.filled()))
                    })
                    .flatten()
            }))
            .map_err(|e| e.to_string())?;
    }
    let grey = COLOURS[5];
    chart
        .draw_series(LineSeries::new(
            d.intervals
                .iter()
                .enumerate()
                .map(|(x, i)| (x as f64 + 1.0, i.sum_fn_n)),
            grey.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("sum of normal forces (dots: sliding finger)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

fn trajectories_svg(plan: &Plan, d: &Diagnostics, path: &Path) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((3, 1));
    let tmax = plan.steps.last().map_or(1.0, |s| s.t_s as f64).max(1e-3);
    for (axis, area) in panels.iter().enumerate() {
        let name = ["x", "y", "z"][axis];
        // Object centre from the plan; fingertips (world) from the interval ends.
        let obj: Vec<(f64, f64)> = plan
            .steps
            .iter()
            .map(|s| (s.t_s as f64, s.object_pose_world.pos_m[axis] as f64))
            .collect();
        let k = d
            .intervals
            .iter()
            .map(|i| i.tips_world_m.len())
            .max()
            .unwrap_or(0);
        // From the initial grasp (t = 0) through every interval end.
        let tips: Vec<Vec<(f64, f64)>> = (0..k)
            .map(|c| {
                d.initial_tips_world_m
                    .get(c)
                    .map(|p| (0.0, p[axis]))
                    .into_iter()
                    .chain(
                        d.intervals
                            .iter()
                            .filter_map(|i| i.tips_world_m.get(c).map(|p| (i.t_end_s, p[axis]))),
                    )
                    .collect()
            })
            .collect();
        let (lo, hi) = range(
            obj.iter()
                .map(|p| p.1)
                .chain(tips.iter().flat_map(|t| t.iter().map(|p| p.1))),
        );
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("world {name} of object centre and fingertip centres"),
                ("sans-serif", 14),
            )
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(60)
            // Headroom above the curves for the legend.
            .build_cartesian_2d(
                0.0..tmax,
                lo..hi + legend_headroom(area.dim_in_pixel().1, 28 + 16 + 18, k + 1) * (hi - lo),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("t, s")
            .y_desc(format!("{name}, m"))
            .draw()
            .map_err(|e| e.to_string())?;
        let black = COLOURS[5];
        chart
            .draw_series(LineSeries::new(obj, black.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("object")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], black.stroke_width(2))
            });
        for (c, t) in tips.into_iter().enumerate() {
            let col = COLOURS[c % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(t, col))
                .map_err(|e| e.to_string())?
                .label(format!("tip {c}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Unit directions every 15 degrees of latitude and longitude (poles once).
fn sphere_directions() -> Vec<[f64; 3]> {
    let mut d = vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
    for lat in -5..=5 {
        let b = (lat as f64 * 15.0).to_radians();
        for lon in 0..24 {
            let a = (lon as f64 * 15.0).to_radians();
            d.push([b.cos() * a.cos(), b.cos() * a.sin(), b.sin()]);
        }
    }
    d
}

/// Surface points of `shape` (its frame, m) whose convex hull is the shape (exactly for
/// polyhedra and up to the 15 degree sampling of curved parts otherwise), so that the hull
/// of their projection is the projected outline. Empty for the plane.
pub fn outline_samples(shape: &Shape) -> Vec<[f64; 3]> {
    match shape {
        Shape::Sphere { radius_m } => sphere_directions()
            .into_iter()
            .map(|d| d.map(|x| x * radius_m))
            .collect(),
        Shape::Ellipsoid { semi_axes_m: a } => sphere_directions()
            .into_iter()
            .map(|d| [d[0] * a[0], d[1] * a[1], d[2] * a[2]])
            .collect(),
        Shape::Cylinder {
            radius_m,
            half_height_m,
        } => (0..48)
            .flat_map(|j| {
                let a = std::f64::consts::TAU * j as f64 / 48.0;
                let (x, y) = (radius_m * a.cos(), radius_m * a.sin());
                [[x, y, *half_height_m], [x, y, -half_height_m]]
            })
            .collect(),
        Shape::RoundedBox {
            half_extents_m: h,
            edge_radius_m: r,
        } => {
            // Every inner corner swept by the ball; only the directions of its octant can
            // lie on the hull.
            let dirs = sphere_directions();
            let mut pts = Vec::new();
            for corner in 0..8 {
                let s = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { 1.0 } else { -1.0 });
                for d in &dirs {
                    if (0..3).all(|k| d[k] * s[k] >= -1e-12) {
                        pts.push([0, 1, 2].map(|k| s[k] * (h[k] - r) + r * d[k]));
                    }
                }
            }
            pts
        }
        Shape::Polyhedron(p) => p.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
        Shape::Plane => Vec::new(),
    }
}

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

fn motion_svg(d: &Diagnostics, path: &Path) -> Result<(), String> {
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

/// The markdown summary.
pub fn summary_markdown(plan: &Plan, d: &Diagnostics) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Plan report: {}\n", d.scene);
    let _ = writeln!(
        s,
        "Seed {}, optimiser {}, {} intervals per segment; {} plan steps over {:.2} s; total energy {:.3}; planning time {:.1} ms.\n",
        d.seed,
        d.algorithm,
        d.intervals_per_segment,
        plan.steps.len(),
        plan.header.duration_s,
        d.energy_total,
        d.time_s * 1e3
    );
    let _ = writeln!(
        s,
        "Global planner: {} lattice poses, cost {:.4}, {} nodes expanded, {:.1} ms; {} subgoals.\n",
        d.global.path_len,
        d.global.cost,
        d.global.expanded,
        d.global.time_s * 1e3,
        d.subgoals.len()
    );
    let _ = writeln!(
        s,
        "| segment | energy | evaluations | intervals simulated | time ms | reheats (minimum / memory) |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|---:|");
    for g in &d.segments {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {} | {:.1} | {} / {} |",
            g.index,
            g.energy,
            g.evaluations,
            g.simulated,
            g.time_s * 1e3,
            g.reheats[0],
            g.reheats[1]
        );
    }
    let _ = writeln!(
        s,
        "\n| segment | interval | t end s | sliding finger | motions V | sum f_n N | equilibrium residual | admissible |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---|---:|---:|:-:|");
    for iv in &d.intervals {
        let v = d
            .segments
            .get(iv.segment)
            .and_then(|g| g.v.get(iv.interval))
            .map(|r| r.join(" "))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {} | {} | {:.3} | {:.1e} | {} |",
            iv.segment,
            iv.interval,
            iv.t_end_s,
            iv.sliding_finger.map_or("-".into(), |f| f.to_string()),
            v,
            iv.sum_fn_n,
            iv.equilibrium_residual,
            if iv.admissible { "yes" } else { "NO" }
        );
    }
    s
}

/// Writes the report files into `out_dir` (created if missing).
pub fn write_report(
    plan: &Plan,
    diagnostics: &Diagnostics,
    out_dir: &Path,
) -> Result<ReportFiles, ReportError> {
    std::fs::create_dir_all(out_dir)?;
    let files = ReportFiles {
        energy_svg: out_dir.join("energy.svg"),
        forces_svg: out_dir.join("forces.svg"),
        trajectories_svg: out_dir.join("trajectories.svg"),
        motion_svg: out_dir.join("motion.svg"),
        summary_md: out_dir.join("summary.md"),
    };
    energy_svg(diagnostics, &files.energy_svg).map_err(plot_err(&files.energy_svg))?;
    forces_svg(diagnostics, &files.forces_svg).map_err(plot_err(&files.forces_svg))?;
    trajectories_svg(plan, diagnostics, &files.trajectories_svg)
        .map_err(plot_err(&files.trajectories_svg))?;
    motion_svg(diagnostics, &files.motion_svg).map_err(plot_err(&files.motion_svg))?;
    std::fs::write(&files.summary_md, summary_markdown(plan, diagnostics))?;
    Ok(files)
}

/// Writes the diagnostics as JSON (for `host-planner report PLAN`: the planner writes
/// `PLAN.diag.json` next to the plan).
pub fn write_diagnostics(diagnostics: &Diagnostics, path: &Path) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(diagnostics).map_err(std::io::Error::other)?;
    crate::pipeline::write_atomic(path, &json)
}

/// Reads diagnostics JSON.
pub fn read_diagnostics(path: &Path) -> std::io::Result<Diagnostics> {
    let bytes = std::fs::read(path)?;
    serde_json::from_slice(&bytes).map_err(std::io::Error::other)
}

/// `host-planner report PLAN`: reads the postcard plan at `plan_path` and its diagnostics
/// (`PLAN.diag.json`, written by `planner::write_outputs`) and writes the report into
/// `out_dir` (default `PLAN.report/`).
pub fn report_plan_file(
    plan_path: &Path,
    out_dir: Option<&Path>,
) -> Result<ReportFiles, ReportError> {
    let bytes = std::fs::read(plan_path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", plan_path.display())))?;
    let plan = Plan::decode(&bytes).map_err(|e| {
        ReportError::Input(format!("{}: not a valid plan: {e:?}", plan_path.display()))
    })?;
    let diag_path = crate::pipeline::diagnostics_path(plan_path);
    let diagnostics = read_diagnostics(&diag_path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", diag_path.display())))?;
    let dir = out_dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| crate::pipeline::with_suffix(plan_path, ".report"));
    write_report(&plan, &diagnostics, &dir)
}
