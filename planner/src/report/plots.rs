//! The energy, force and trajectory plots (colours, legends and axis ranges are
//! [`report_page::plot`]'s, shared with the run report).

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use protocol::plan::Plan;

use crate::diagnostics::Diagnostics;

pub use report_page::plot::PlotError;
use report_page::plot::{COLOURS, draw_legend, legend_headroom, legend_line, range, svg};

/// `energy.svg`: current and best energy per evaluation of every segment's best
/// run, on a log axis.
pub fn energy_svg(d: &Diagnostics) -> Result<String, PlotError> {
    svg((900, 500), |root| {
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
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Energy per evaluation (best run of each segment)",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..xmax, (ylo..ytop).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("energy evaluations")
            .y_desc("energy E(V), log scale")
            .draw()?;
        for (i, s) in d.segments.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            chart.draw_series(LineSeries::new(
                s.energy_trace
                    .iter()
                    .map(|t| (t.0 as f64, t.1.clamp(ylo, yhi))),
                c.mix(0.35),
            ))?;
            chart
                .draw_series(LineSeries::new(
                    s.energy_trace
                        .iter()
                        .map(|t| (t.0 as f64, t.2.clamp(ylo, yhi))),
                    c.stroke_width(2),
                ))?
                .label(format!("segment {} best (light: current)", s.index))
                .legend(legend_line(c.stroke_width(2)));
        }
        draw_legend(&mut chart)?;
        Ok(())
    })
}

/// `forces.svg`: the contact force magnitude per contact (dots where its finger
/// slides) and the LP objective per interval.
pub fn forces_svg(d: &Diagnostics) -> Result<String, PlotError> {
    svg((900, 500), |root| {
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
        let mut chart = ChartBuilder::on(root)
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
            )?;
        chart
            .configure_mesh()
            .x_desc("interval (all segments)")
            .y_desc("force, N")
            .draw()?;
        for c in 0..k {
            draw_contact_forces(&mut chart, d, c)?;
        }
        let grey = COLOURS[5];
        chart
            .draw_series(LineSeries::new(
                d.intervals
                    .iter()
                    .enumerate()
                    .map(|(x, i)| (x as f64 + 1.0, i.sum_fn_n)),
                grey.stroke_width(1),
            ))?
            .label("sum of normal forces (dots: sliding finger)")
            .legend(legend_line(grey.into()));
        draw_legend(&mut chart)?;
        Ok(())
    })
}

fn norm(f: &[f64; 3]) -> f64 {
    (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()
}

/// The force magnitude of contact `c` per interval, with a dot where its finger slides.
fn draw_contact_forces(
    chart: &mut ChartContext<'_, SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    d: &Diagnostics,
    c: usize,
) -> Result<(), PlotError> {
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
        ))?
        .label(format!("|f| finger {finger}"))
        .legend(legend_line(col.stroke_width(2)));
    chart.draw_series(d.intervals.iter().enumerate().filter_map(|(x, i)| {
        (i.sliding_finger == Some(finger))
            .then(|| {
                i.forces_obj_n
                    .get(c)
                    .map(|f| Circle::new((x as f64 + 1.0, norm(f)), 4, col.filled()))
            })
            .flatten()
    }))?;
    Ok(())
}

/// `trajectories.svg`: the object centre (from the plan) and the fingertip
/// centres (world, from the initial grasp and the interval ends) over time, one panel
/// per world axis.
pub fn trajectories_svg(plan: &Plan, d: &Diagnostics) -> Result<String, PlotError> {
    svg((900, 700), |root| {
        let panels = root.split_evenly((3, 1));
        let tmax = plan.steps.last().map_or(1.0, |s| s.t_s as f64).max(1e-3);
        for (axis, area) in panels.iter().enumerate() {
            trajectory_panel(plan, d, area, axis, tmax)?;
        }
        Ok(())
    })
}

/// The panel of world axis `axis` (0, 1, 2: x, y, z).
fn trajectory_panel(
    plan: &Plan,
    d: &Diagnostics,
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    axis: usize,
    tmax: f64,
) -> Result<(), PlotError> {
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
        )?;
    chart
        .configure_mesh()
        .x_desc("t, s")
        .y_desc(format!("{name}, m"))
        .draw()?;
    let black = COLOURS[5];
    chart
        .draw_series(LineSeries::new(obj, black.stroke_width(2)))?
        .label("object")
        .legend(legend_line(black.stroke_width(2)));
    for (c, t) in tips.into_iter().enumerate() {
        let col = COLOURS[c % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(t, col))?
            .label(format!("tip {c}"))
            .legend(legend_line(col.into()));
    }
    draw_legend(&mut chart)
}
