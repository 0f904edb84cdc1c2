//! The markdown summary of a plan.

use std::fmt::Write as _;

use protocol::plan::Plan;

use crate::diagnostics::Diagnostics;

/// The markdown summary. Segments, intervals and fingers are numbered from 1, as on the
/// report's pictures.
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
            g.index + 1,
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
            iv.segment + 1,
            iv.interval + 1,
            iv.t_end_s,
            iv.sliding_finger
                .map_or("-".into(), |f| (f + 1).to_string()),
            v,
            iv.sum_fn_n,
            iv.equilibrium_residual,
            if iv.admissible { "yes" } else { "NO" }
        );
    }
    if !d.slip.is_empty() {
        let _ = writeln!(
            s,
            "\nContact slip measured from the plan's joints alone (forward kinematics of arm and fingers, the boards' linear interpolation between steps, 1 ms samples); rolling = while another finger slides:\n"
        );
        let _ = writeln!(
            s,
            "| finger | rolling: slip mm | travel mm | slip / travel | RMS mm/s | max mm/s | sliding: slip mm | travel mm | largest gap mm |"
        );
        let _ = writeln!(s, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        for f in &d.slip {
            let (r, g) = (&f.rolling, &f.sliding);
            let ratio = if r.travel_m > 0.0 {
                format!("{:.1} %", 100.0 * r.slip_m / r.travel_m)
            } else {
                "-".into()
            };
            let _ = writeln!(
                s,
                "| {} | {:.3} | {:.3} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                f.finger + 1,
                r.slip_m * 1e3,
                r.travel_m * 1e3,
                ratio,
                r.slip_rms_m_s * 1e3,
                r.slip_max_m_s * 1e3,
                g.slip_m * 1e3,
                g.travel_m * 1e3,
                r.gap_max_m.max(g.gap_max_m) * 1e3
            );
        }
    }
    if let Some(a) = &d.sliding {
        let _ = writeln!(
            s,
            "\nSliding contacts against the plan ({} samples over the last quarter of every sliding interval): the measured slip velocity is at most {:.1} deg off the planned sliding velocity; measured / planned speed {:.2} to {:.2}.",
            a.samples, a.max_angle_deg, a.speed_ratio_min, a.speed_ratio_max
        );
    }
    s
}

/// The plan in one sentence, for the command line: segments, time, energy, how the
/// fingers move and whether every interval's forces were admissible.
pub fn headline(plan: &Plan, d: &Diagnostics) -> String {
    let segments = d.segments.len();
    let intervals = d.intervals.len();
    let sliding = d
        .intervals
        .iter()
        .filter(|iv| iv.sliding_finger.is_some())
        .count();
    let admissible = d.intervals.iter().filter(|iv| iv.admissible).count();
    let plural =
        |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
    format!(
        "{}: {} in {}, {:.2} s of motion in {} steps, total energy {:.3}; {} with a sliding finger, the others rolling; {}",
        d.scene,
        plural(intervals, "interval", "intervals"),
        plural(segments, "segment", "segments"),
        plan.header.duration_s,
        plan.steps.len(),
        d.energy_total,
        plural(sliding, "interval", "intervals"),
        if admissible == intervals {
            "the contact forces of every interval are admissible".to_string()
        } else {
            format!(
                "the contact forces of {} of {intervals} intervals are NOT admissible",
                intervals - admissible
            )
        }
    )
}
