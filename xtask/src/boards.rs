//! `cargo xtask boards`: the system's emulated boards (the roster: both ARC boards
//! and the hand controller, with their applications) on a SocketCAN interface, for
//! `host-planner run --iface`, `candump` or an integrator's own tool.
//!
//! With `--iface IFACE` on a host with SocketCAN and that interface, the boards run
//! here until Ctrl-C, or until COMMAND (after `--`) ends. Without SocketCAN (or
//! without `--iface`) they run inside the test VM on its `vcan0`, next to COMMAND,
//! which then is required (the VM has no terminal). The boards' serial logs stay in
//! the log directory printed at start.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use protocol::plan::{Plan, PlanStep};
use qemu_tests::node::{Cluster, NodeSpec};

/// What `cargo xtask boards` was asked for.
#[derive(Clone, Debug)]
pub struct Boards {
    /// The interface; `None`: the test VM's `vcan0`.
    pub iface: Option<String>,
    /// Board clock slow-down (fw_cfg `opt/time_scale`).
    pub time_scale: u32,
    /// How long the VM may run, s (VM mode only).
    pub timeout_s: u64,
    /// Run next to the boards, then stop them.
    pub command: Vec<String>,
    /// Use the images as built (the caller built them to trust the development key).
    pub no_build: bool,
    /// The plan whose first step the simulated robot rests at; `None`: the images'
    /// own rest pose.
    pub start_of: Option<PathBuf>,
}

/// The interface the boards run on inside the VM.
const VM_IFACE: &str = "vcan0";
/// Boot to the first `up:` line on serial, per board (nested emulation is slow).
const BOOT_TIMEOUT: Duration = Duration::from_secs(60);

/// Run (see the module docs); the exit status to leave with. The images are built
/// first to trust the development key (`cargo xtask image --dev-key`), the key the
/// printed `host-planner` commands sign with, unless `no_build`.
pub fn run(b: &Boards) -> Result<i32> {
    // Checked before anything is built or booted: a bad plan file is named at once.
    let start = b.start_of.as_deref().map(first_step).transpose()?;
    if !b.no_build {
        crate::image::build("all", &crate::image::Trust::DEVELOPMENT)?;
        crate::image::build_vm_tools()?;
    }
    match &b.iface {
        Some(iface) if qemu_tests::af_can_available() => {
            if !qemu_tests::interface_exists(iface) {
                bail!(
                    "no interface {iface}: create it (ip link add dev {iface} type vcan && ip link set up {iface}) or omit --iface to run in the test VM"
                );
            }
            here(b, iface, start.as_ref())
        }
        _ => in_vm(b),
    }
}

/// The first step of the plan file `path`.
fn first_step(path: &Path) -> Result<PlanStep> {
    let bytes =
        std::fs::read(path).with_context(|| format!("read --start-of {}", path.display()))?;
    let plan = Plan::decode(&bytes)
        .map_err(|e| anyhow!("--start-of {}: not a plan file: {e}", path.display()))?;
    plan.steps
        .first()
        .cloned()
        .ok_or_else(|| anyhow!("--start-of {}: the plan has no steps", path.display()))
}

/// The boards on `iface` in this process's care, at rest at `start` if given.
fn here(b: &Boards, iface: &str, start: Option<&PlanStep>) -> Result<i32> {
    let specs: Vec<NodeSpec> = NodeSpec::system()
        .into_iter()
        .map(|s| {
            let s = s.with_application(b.time_scale);
            match start {
                Some(step) => s.with_start_step(step),
                None => s,
            }
        })
        .collect();
    let mut cluster = Cluster::start(&specs, iface, "boards").context("start the boards")?;
    for node in &mut cluster.nodes {
        node.wait_serial(" up: ", BOOT_TIMEOUT).with_context(|| {
            format!(
                "{} (0x{:02x}) did not come up",
                node.spec.image, node.spec.node_id
            )
        })?;
    }
    println!(
        "boards on {iface}, clocks {}x slowed, serial logs in {}:",
        b.time_scale,
        cluster.log_dir.display()
    );
    for (spec, board) in specs.iter().zip(topology::BOARDS) {
        println!(
            "  0x{:02x}  {:<36} {}",
            spec.node_id, board.label, spec.image
        );
    }
    let node = topology::ARC_1.node.raw();
    println!("try:");
    println!("  candump {iface}");
    println!("  cargo run -p host-link --example bring_up -- {iface} 0x{node:02x}");
    match &b.start_of {
        Some(plan) => println!(
            "  host-planner run --iface {iface} --dev-key --time-scale {} {}",
            b.time_scale,
            plan.display()
        ),
        None => println!(
            "  (a plan runs on boards started where it begins: cargo xtask boards --start-of examples/plans/sphere-rotate.plan ...)"
        ),
    }
    if !b.command.is_empty() {
        let status = Command::new(&b.command[0])
            .args(&b.command[1..])
            .status()
            .with_context(|| format!("run {:?}", b.command))?;
        println!(
            "boards: {:?} ended ({status}); stopping the boards",
            b.command
        );
        return Ok(status.code().unwrap_or(1));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("install the Ctrl-C handler")?;
    println!("Ctrl-C stops the boards");
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(200));
        if let Some(dead) = cluster.nodes.iter_mut().find_map(|n| {
            let running = n.is_running();
            (!running).then_some(n)
        }) {
            println!(
                "{} (0x{:02x}) stopped on its own; its log: {}",
                dead.spec.image,
                dead.spec.node_id,
                dead.log.display()
            );
            return Ok(1);
        }
    }
    println!(
        "stopping the boards; serial logs in {}",
        cluster.log_dir.display()
    );
    Ok(0)
}

/// This command again inside the test VM, on its `vcan0`, with the command.
fn in_vm(b: &Boards) -> Result<i32> {
    if b.command.is_empty() {
        bail!(
            "this host has no SocketCAN{}: the boards run in the test VM, so give the command to run next to them after `--` (e.g. cargo xtask boards -- candump -n 20 vcan0)",
            b.iface
                .as_deref()
                .map(|i| format!(" (for {i})"))
                .unwrap_or_default()
        );
    }
    let exe: PathBuf = std::env::current_exe().context("current_exe")?;
    let q = |s: &str| qemu_tests::vm::sh_quote(s);
    let command: Vec<String> = b.command.iter().map(|a| q(a)).collect();
    // The VM sees the host's files at the same paths; it starts in the workspace.
    let start_of = match &b.start_of {
        Some(plan) => {
            let plan = std::fs::canonicalize(plan)
                .with_context(|| format!("--start-of {}", plan.display()))?;
            format!(" --start-of {}", q(&plan.display().to_string()))
        }
        None => String::new(),
    };
    let script = format!(
        "#!/bin/sh\nexport PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root\n\
         export QEMU_TESTS_TARGET_DIR={} QEMU_TESTS_IMAGE_DIR={}\n\
         cd {}\nexec {} boards --no-build --iface {VM_IFACE} --time-scale {}{start_of} -- {}\n",
        q(&qemu_tests::paths::target_dir().display().to_string()),
        q(&qemu_tests::paths::image_dir().display().to_string()),
        q(&qemu_tests::paths::workspace_root().display().to_string()),
        q(&exe.display().to_string()),
        b.time_scale,
        command.join(" ")
    );
    let assets = qemu_tests::assets::prepare(&qemu_tests::paths::vm_dir())?;
    let target = qemu_tests::paths::target_dir();
    let cfg = qemu_tests::vm::VmConfig::new(&target, Duration::from_secs(b.timeout_s));
    println!(
        "boards: in the test VM on its {VM_IFACE}, next to {:?}",
        b.command
    );
    let run = qemu_tests::vm::run_script(&assets, &cfg, &script).context("VM run")?;
    Ok(match run.outcome {
        qemu_tests::vm::VmOutcome::Exited(n) => n.into(),
        other => bail!("boards: the VM gave no result: {other:?}"),
    })
}
