//! `host-planner demo`: the end-to-end demonstration run.
//!
//! 1. Plan the built-in demo scene ([`planner::Scene::demo`]) with the global and
//!    local planners ([`planner::plan_scene`]).
//! 2. Split the plan into the boards' parts ([`topology::BOARDS`], [`Plan::split`]: the ARC
//!    boards' arm joint trajectories, the hand trajectory) and upload each to its
//!    simulated board over the in-memory CAN bus with fault injection on, sealed per
//!    board with the development key (the host reads each board's upload counter and
//!    signs part, board and counter + 1); each board reassembles, CRC-checks, verifies
//!    the signature, checks that the content is its part and validates it, and the
//!    host verifies the stored bytes.
//! 3. Report frames, bytes, efficiency and bus time at 1 Mbit/s from the frames that
//!    really crossed the bus.
//! 4. Execute the plan on the simulated system ([`host_ops::run::run_in_process`]: the
//!    ARC and tendon applications on simulated plants, the same faulty bus) and print
//!    the run report: tracking errors, tensions, bus load.
//!
//! With `--synthetic STEPS` a smooth synthetic plan of that many steps is uploaded
//! instead of the planned one (500 steps make a 64 KiB plan, split into parts of
//! 10, 6.5 and 38 KiB).

mod report;
mod synthetic;
mod upload;

use host_link::LinkError;
use protocol::plan::{Plan, PlanError};
use virtual_can::FaultConfig;

pub use report::{BoardUpload, DemoReport, PlanningSummary, Traffic};
pub use synthetic::demo_plan;
pub use upload::upload_plan;

/// Knobs of the demo run.
#[derive(Clone, Copy, Debug)]
pub struct DemoOptions {
    /// Seed of the bus fault generator.
    pub seed: u64,
    /// Probability of each fault kind per frame copy (drop, duplicate, reorder, bit flip).
    pub fault_rate: f64,
    /// Upload chunk size, bytes.
    pub chunk_len: usize,
    /// Flow control window the boards announce, frames.
    pub window: u8,
    /// Upload a synthetic plan of this many steps instead of planning the scene
    /// (500 steps make about 64 KiB).
    pub synthetic_steps: Option<usize>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            seed: 2000,
            fault_rate: 0.0002,
            chunk_len: 1024,
            window: 32,
            synthetic_steps: None,
        }
    }
}

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Planning the demo scene failed.
    #[error("planning the demo scene failed: {0}")]
    Planning(#[from] planner::PlanError),
    /// The plan could not be encoded.
    #[error("plan encoding failed: {0}")]
    Plan(#[from] PlanError),
    /// The upload failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Splitting the plan (a part outside the joint limits), reading a board's upload
    /// counter or sealing the plan failed.
    #[error(transparent)]
    Seal(#[from] host_ops::upload::UploadError),
    /// A board stored something else than what was sent.
    #[error("board {node}: stored plan differs from the uploaded one ({detail})")]
    Mismatch {
        /// Board node id.
        node: u8,
        /// What differs.
        detail: String,
    },
    /// Executing the plan on the simulated system failed to start.
    #[error("executing the plan failed: {0}")]
    Run(#[from] host_ops::run::RunError),
    /// Bad option.
    #[error("invalid option: {0}")]
    Option(String),
}

impl DemoOptions {
    /// The options checked: fault rate and chunk size in range.
    fn check(&self) -> Result<(), DemoError> {
        if !(0.0..=0.2).contains(&self.fault_rate) {
            return Err(DemoError::Option(format!(
                "fault rate {} outside [0, 0.2]",
                self.fault_rate
            )));
        }
        if self.chunk_len == 0 || self.chunk_len > node_shell::CHUNK_MAX {
            return Err(DemoError::Option(format!(
                "chunk size {} outside 1..={}",
                self.chunk_len,
                node_shell::CHUNK_MAX
            )));
        }
        Ok(())
    }
}

/// Plan the built-in demo scene.
pub fn plan_demo_scene(
    progress: &mut dyn FnMut(planner::Progress),
) -> Result<(Plan, PlanningSummary), DemoError> {
    let scene = planner::Scene::demo();
    let out = planner::plan_scene(&scene, &planner::PlanOptions::default(), progress)?;
    let d = &out.diagnostics;
    let summary = PlanningSummary {
        scene: d.scene.clone(),
        segments: d.segments.len(),
        energy_total: d.energy_total,
        time_s: d.time_s,
        duration_s: out.plan.header.duration_s,
    };
    Ok((out.plan, summary))
}

/// Run the demo: plan the scene (or take the synthetic plan), then upload and verify.
pub fn run(
    options: DemoOptions,
    mut progress: impl FnMut(&'static str, usize, usize),
) -> Result<DemoReport, DemoError> {
    options.check()?;
    let (plan, planning) = match options.synthetic_steps {
        Some(steps) => (demo_plan(steps), None),
        None => {
            let (plan, summary) = plan_demo_scene(&mut |_| {})?;
            (plan, Some(summary))
        }
    };
    let mut report = upload_plan(options, &plan, planning, &mut progress)?;
    if options.synthetic_steps.is_none() {
        // 4. Execute it: the firmware applications on the simulated robot, the same
        //    faulty bus (`host-planner run` without `--iface`).
        let inject = host_ops::run::Injection {
            bus: FaultConfig::uniform(options.seed, options.fault_rate),
            ..host_ops::run::Injection::default()
        };
        let mut on_event = |e: &host_ops::run::RunEvent| {
            if let host_ops::run::RunEvent::Progress { t_s, duration_s } = e {
                progress(
                    "executing (plan ms)",
                    (t_s * 1e3) as usize,
                    (duration_s * 1e3) as usize,
                );
            }
        };
        let run = host_ops::run::run_in_process(
            &plan,
            &mut host_ops::sealer::Sealer::new(host_ops::upload::dev_signing_key()),
            &host_ops::run::RunOptions::default(),
            &inject,
            &mut on_event,
        )?;
        report.execution = Some(run);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_uploads_verified_plans_under_faults() {
        let report = run(
            DemoOptions {
                synthetic_steps: Some(120),
                ..DemoOptions::default()
            },
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(report.boards.len(), 3);
        // Transport efficiency: payload / data bytes is bounded by 7/8 for consecutive
        // frames; chunking, CRC and the 78-byte signature trailer (which weighs more
        // on the small parts: 2.6, 1.6 and 9.3 kB) cost a little; retransmissions cost
        // more.
        let e = report.efficiency();
        let clean = report.fault_free_efficiency();
        println!("efficiency {e:.3}, without faults {clean:.3}");
        assert!(e > 0.75 && e < clean && clean < 0.875, "{e} {clean}");
        assert!(report.faults.dropped + report.faults.bit_flips > 0);
    }

    #[test]
    fn planned_demo_scene_is_uploaded_and_verified() {
        let report = run(DemoOptions::default(), |_, _, _| {}).unwrap();
        let planning = report.planning.as_ref().expect("the scene was planned");
        assert!(planning.segments >= 1);
        assert!(report.steps >= 2);
        assert_eq!(report.boards.len(), 3);
    }

    #[test]
    fn default_demo_plan_is_about_64_kib_and_valid() {
        let plan = demo_plan(500);
        let bytes = plan.encode().unwrap();
        assert!((60_000..70_000).contains(&bytes.len()), "{}", bytes.len());
        assert_eq!(Plan::decode(&bytes).unwrap(), plan);
    }

    /// Any length, down to two steps, is a plan the boards accept.
    #[test]
    fn synthetic_plans_of_any_length_are_within_the_joint_limits() {
        for steps in [2, 3, 10, 200, 201, 500, 5000] {
            let plan = demo_plan(steps);
            assert_eq!(topology::limits::check_plan(&plan), Ok(()), "{steps} steps");
            assert!(plan.header.duration_s >= 2.0 - 1e-4, "{steps} steps");
        }
    }

    #[test]
    fn bad_options_are_refused() {
        let o = DemoOptions {
            fault_rate: 0.5,
            ..DemoOptions::default()
        };
        assert!(matches!(run(o, |_, _, _| {}), Err(DemoError::Option(_))));
        let o = DemoOptions {
            chunk_len: 0,
            ..DemoOptions::default()
        };
        assert!(matches!(run(o, |_, _, _| {}), Err(DemoError::Option(_))));
    }
}
