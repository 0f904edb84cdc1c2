//! The run report's figures (SVG, plotters), all on the plan's time axis: planned
//! against achieved arm joints and fingertips, the tracking error, the tendon tensions
//! with the hand's tension range, and the bus load above every board's heartbeats,
//! state changes and faults; and the report's files, `run.html` with the figures.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use report_page::plot::{COLOURS, PlotError, draw_legend, legend_line, range, svg};
use robot_model::limits::TENDON_TENSION_RANGE_N;

use super::fault::Outcome;
use super::report::{PathSample, RunReport};
use super::timeline::EventKind;

/// One figure of the run report.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name stem (`joints` for `joints.svg`).
    pub stem: &'static str,
    /// What it shows.
    pub caption: &'static str,
    /// The SVG document.
    pub svg: String,
}

/// The figures of `r` (those with data).
pub fn figures(r: &RunReport) -> Result<Vec<Figure>, PlotError> {
    let mut out = Vec::new();
    if !r.joint_path.is_empty() {
        out.push(Figure {
            stem: "joints",
            caption: "Arm joints, planned (light) and achieved (telemetry), rad.",
            svg: joints_svg(r)?,
        });
    }
    if !r.fingertip_path.is_empty() {
        out.push(Figure {
            stem: "fingertips",
            caption: "Fingertip centres in the palm frame, planned (light) and achieved, mm.",
            svg: fingertips_svg(r)?,
        });
    }
    if !r.joint_path.is_empty() || !r.fingertip_path.is_empty() {
        out.push(Figure {
            stem: "tracking",
            caption: "Tracking error: arm joints (mrad) and fingertips (mm), achieved against planned.",
            svg: tracking_svg(r)?,
        });
    }
    if !r.tension_path.is_empty() {
        out.push(Figure {
            stem: "tensions",
            caption: "Tendon tensions per finger with the hand's tension range (dashed), N.",
            svg: tensions_svg(r)?,
        });
    }
    out.push(Figure {
        stem: "bus",
        caption: "Bus load, and each board's heartbeats (ticks), drive and execution state changes and faults (red); the red line is the stop.",
        svg: bus_svg(r)?,
    });
    Ok(out)
}

/// The plan-time range of the paths.
fn time_range(paths: &[PathSample]) -> (f64, f64) {
    let t1 = paths.last().map_or(1.0, |p| p.t_s).max(1e-3);
    (0.0, t1)
}

/// A line through the finite points of `pts`, broken where they are not.
fn finite_runs(pts: impl Iterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in pts {
        match runs.last_mut() {
            Some(run) if p.1.is_finite() => run.push(p),
            Some(run) if !run.is_empty() => runs.push(Vec::new()),
            _ => {}
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

/// Planned (light, wide) and achieved (thin) series `k` of `paths` in `area`.
fn planned_and_achieved(
    area: &DrawingArea<SVGBackend, Shift>,
    caption: &str,
    y_desc: &str,
    paths: &[PathSample],
    series: &[(usize, &str)],
    scale: f64,
) -> Result<(), PlotError> {
    let (t0, t1) = time_range(paths);
    let values = paths.iter().flat_map(|p| {
        series
            .iter()
            .flat_map(move |&(k, _)| [p.planned.get(k), p.achieved.get(k)])
            .flatten()
            .map(move |v| v * scale)
    });
    let (lo, hi) = range(values);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(52)
        .build_cartesian_2d(t0..t1, lo..hi + (hi - lo) * 0.3 * series.len() as f64 / 3.0)?;
    chart
        .configure_mesh()
        .x_desc("plan time s")
        .y_desc(y_desc)
        .x_labels(5)
        .y_labels(5)
        .draw()?;
    for (n, &(k, label)) in series.iter().enumerate() {
        let c = COLOURS[n % COLOURS.len()];
        chart.draw_series(LineSeries::new(
            paths
                .iter()
                .filter_map(|p| Some((p.t_s, p.planned.get(k)? * scale))),
            c.mix(0.35).stroke_width(4),
        ))?;
        let runs = finite_runs(
            paths
                .iter()
                .map(|p| (p.t_s, p.achieved.get(k).map_or(f64::NAN, |v| v * scale))),
        );
        for (i, run) in runs.into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(run, c.stroke_width(1)))?;
            if i == 0 {
                s.label(label).legend(legend_line(c.stroke_width(2)));
            }
        }
    }
    draw_legend(&mut chart)
}

fn joints_svg(r: &RunReport) -> Result<String, PlotError> {
    svg((960, 520), |root| {
        for (j, area) in root.split_evenly((2, 3)).iter().enumerate() {
            let label = format!("joint {}", j + 1);
            planned_and_achieved(
                area,
                &format!("PUMA joint {}", j + 1),
                "rad",
                &r.joint_path,
                &[(j, &label)],
                1.0,
            )?;
        }
        Ok(())
    })
}

fn fingertips_svg(r: &RunReport) -> Result<String, PlotError> {
    svg((960, 300), |root| {
        for (f, area) in root.split_evenly((1, 3)).iter().enumerate() {
            planned_and_achieved(
                area,
                &format!("finger {}", f + 1),
                "palm frame mm",
                &r.fingertip_path,
                &[(3 * f, "x"), (3 * f + 1, "y"), (3 * f + 2, "z")],
                1e3,
            )?;
        }
        Ok(())
    })
}

/// |achieved - planned| of series `ks` (one norm over them) per sample, scaled.
fn errors(paths: &[PathSample], ks: &[usize], scale: f64) -> Vec<(f64, f64)> {
    paths
        .iter()
        .map(|p| {
            let e2: f64 = ks
                .iter()
                .map(|&k| match (p.planned.get(k), p.achieved.get(k)) {
                    (Some(a), Some(b)) => (b - a).powi(2),
                    _ => f64::NAN,
                })
                .sum();
            (p.t_s, e2.sqrt() * scale)
        })
        .collect()
}

fn error_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    caption: &str,
    y_desc: &str,
    t_range: (f64, f64),
    series: Vec<(String, Vec<(f64, f64)>)>,
) -> Result<(), PlotError> {
    let (_, hi) = range(series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(52)
        .build_cartesian_2d(t_range.0..t_range.1, 0.0..hi.max(1e-6) * 1.5)?;
    chart
        .configure_mesh()
        .x_desc("plan time s")
        .y_desc(y_desc)
        .draw()?;
    for (n, (label, pts)) in series.into_iter().enumerate() {
        let c = COLOURS[n % COLOURS.len()];
        for (i, run) in finite_runs(pts.into_iter()).into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(run, c.stroke_width(1)))?;
            if i == 0 {
                s.label(label.clone())
                    .legend(legend_line(c.stroke_width(2)));
            }
        }
    }
    draw_legend(&mut chart)
}

fn tracking_svg(r: &RunReport) -> Result<String, PlotError> {
    let t = time_range(if r.joint_path.is_empty() {
        &r.fingertip_path
    } else {
        &r.joint_path
    });
    svg((960, 320), |root| {
        let areas = root.split_evenly((1, 2));
        error_panel(
            &areas[0],
            "arm joints",
            "error mrad",
            t,
            (0..6)
                .map(|j| (format!("joint {}", j + 1), errors(&r.joint_path, &[j], 1e3)))
                .collect(),
        )?;
        error_panel(
            &areas[1],
            "fingertips",
            "error mm",
            t,
            (0..3)
                .map(|f| {
                    let ks = [3 * f, 3 * f + 1, 3 * f + 2];
                    (
                        format!("finger {}", f + 1),
                        errors(&r.fingertip_path, &ks, 1e3),
                    )
                })
                .collect(),
        )
    })
}

fn tensions_svg(r: &RunReport) -> Result<String, PlotError> {
    let (lo_n, hi_n) = TENDON_TENSION_RANGE_N;
    let t1 = r.tension_path.iter().map(|s| s.t_s).fold(1e-3, f64::max);
    let (_, top) = range(r.tension_path.iter().flat_map(|s| s.tension_n));
    // The upper bound is far above working tensions: shown when they come near it.
    let y1 = if top > 0.5 * hi_n {
        hi_n * 1.1
    } else {
        top * 1.3
    };
    svg((960, 300), |root| {
        for (f, area) in root.split_evenly((1, 3)).iter().enumerate() {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("finger {}", f + 1), ("sans-serif", 14))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(44)
                .build_cartesian_2d(0.0..t1, 0.0..y1)?;
            chart
                .configure_mesh()
                .x_desc("plan time s")
                .y_desc("tension N")
                .draw()?;
            for bound in [lo_n, hi_n].into_iter().filter(|b| *b <= y1) {
                chart.draw_series(DashedLineSeries::new(
                    [(0.0, bound), (t1, bound)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))?;
            }
            for (tendon, &c) in COLOURS.iter().take(4).enumerate() {
                chart
                    .draw_series(LineSeries::new(
                        r.tension_path
                            .iter()
                            .filter(|s| s.finger == f)
                            .map(|s| (s.t_s, s.tension_n[tendon])),
                        c.stroke_width(1),
                    ))?
                    .label(format!("tendon {}", tendon + 1))
                    .legend(legend_line(c.stroke_width(2)));
            }
            draw_legend(&mut chart)?;
        }
        Ok(())
    })
}

fn bus_svg(r: &RunReport) -> Result<String, PlotError> {
    let times = r
        .bus_load_path
        .iter()
        .map(|s| s.t_s)
        .chain(r.events.iter().map(|e| e.t_s))
        .chain([0.0, r.plan_duration_s]);
    let (t0, t1) = range(times);
    let stop_s = match &r.outcome {
        Outcome::Stopped { at_plan_s, .. } => Some(*at_plan_s),
        Outcome::Completed => None,
    };
    let boards: Vec<u8> = topology::BOARDS.iter().map(|b| b.node.raw()).collect();
    svg((960, 460), |root| {
        let (top, bottom) = root.split_vertically(220);
        let (_, load_hi) = range(r.bus_load_path.iter().map(|s| s.load_percent));
        let mut chart = ChartBuilder::on(&top)
            .caption("Bus load at 1 Mbit/s", ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(52)
            .build_cartesian_2d(t0..t1, 0.0..load_hi.max(1.0) * 1.1)?;
        chart
            .configure_mesh()
            .x_desc("plan time s")
            .y_desc("load %")
            .draw()?;
        chart.draw_series(LineSeries::new(
            r.bus_load_path.iter().map(|s| (s.t_s, s.load_percent)),
            COLOURS[1].stroke_width(1),
        ))?;
        if let Some(t) = stop_s {
            chart.draw_series(LineSeries::new(
                [(t, 0.0), (t, load_hi.max(1.0) * 1.1)],
                RED.stroke_width(2),
            ))?;
        }

        let rows = boards.len() as f64;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("Boards", ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(52)
            .build_cartesian_2d(t0..t1, -0.6..rows - 0.4)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(boards.len())
            .y_label_formatter(&|y| {
                let i = y.round();
                boards
                    .get(i as usize)
                    .filter(|_| (y - i).abs() < 1e-6 && i >= 0.0)
                    .map_or(String::new(), |n| format!("{n:#04x}"))
            })
            .x_desc("plan time s")
            .draw()?;
        let font = |c: RGBColor| ("sans-serif", 11).into_font().color(&c);
        // Labels of one row and kind alternate between two heights: changes close in
        // time stay readable.
        let mut labelled: std::collections::BTreeMap<(usize, u8), usize> = Default::default();
        for e in &r.events {
            let Some(row) = boards.iter().position(|&n| n == e.node) else {
                continue;
            };
            let y = row as f64;
            let n = labelled.entry((row, e.kind as u8)).or_default();
            let stagger = if *n % 2 == 1 { 0.14 } else { 0.0 };
            *n += 1;
            match e.kind {
                EventKind::Heartbeat => {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(e.t_s, y - 0.12), (e.t_s, y + 0.12)],
                        COLOURS[5].stroke_width(1),
                    )))?;
                }
                EventKind::Drive => {
                    chart.draw_series([
                        Circle::new((e.t_s, y), 4, COLOURS[1].filled()).into_dyn(),
                        Text::new(e.what.clone(), (e.t_s, y - 0.2 - stagger), font(COLOURS[1]))
                            .into_dyn(),
                    ])?;
                }
                EventKind::Exec => {
                    chart.draw_series([
                        Circle::new((e.t_s, y), 3, COLOURS[2].filled()).into_dyn(),
                        Text::new(
                            e.what.clone(),
                            (e.t_s, y + 0.42 - stagger),
                            font(COLOURS[2]),
                        )
                        .into_dyn(),
                    ])?;
                }
                EventKind::Fault => {
                    chart.draw_series([
                        TriangleMarker::new((e.t_s, y), 6, RED.filled()).into_dyn(),
                        Text::new(e.what.clone(), (e.t_s, y + 0.25 - stagger), font(RED))
                            .into_dyn(),
                    ])?;
                }
            }
        }
        if let Some(t) = stop_s {
            chart.draw_series(LineSeries::new(
                [(t, -0.6), (t, rows - 0.4)],
                RED.stroke_width(2),
            ))?;
        }
        Ok(())
    })
}

/// Write `report` into `dir` (created): `run.json`, `summary.md`, the figures of
/// [`figures`] as SVG files and `run.html` (the report in words, the figures and
/// the tables, self-contained), each through a temporary file and a rename. Returns the
/// files written, the page first.
pub fn write_report(report: &RunReport, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    let markdown = report.to_markdown();
    let figures =
        figures(report).map_err(|e| std::io::Error::other(format!("run report figure: {e}")))?;
    let mut page = report_page::Page::new("Run report");
    page.heading(1, "Run report");
    page.markdown(&format!("{}.", report.headline()));
    for f in &figures {
        page.figure(f.stem, f.caption, &f.svg);
    }
    page.markdown(report_page::without_title(&markdown));
    let mut files = vec![
        ("run.html".to_string(), page.finish()),
        ("summary.md".to_string(), markdown),
        ("run.json".to_string(), json),
    ];
    files.extend(
        figures
            .into_iter()
            .map(|f| (format!("{}.svg", f.stem), f.svg)),
    );
    let mut written = Vec::new();
    for (name, text) in files {
        let tmp = dir.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, dir.join(&name))?;
        written.push(dir.join(name));
    }
    Ok(written)
}
