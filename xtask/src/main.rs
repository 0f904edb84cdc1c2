//! `cargo xtask`: build automation for the images, the Linux test VM and the test suite.
//!
//! Commands: `image`, `boards`, `vm-assets`, `vm-run`, `test`, `figures`, `slot-image`. Respects
//! `CARGO_TARGET_DIR` (else the workspace `target/`).

mod boards;
mod elf;
mod image;
mod test;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use std::time::Duration;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "Build, image and test automation")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Build firmware images (`--profile firmware`) and print their sizes. Without
    /// --key or --dev-key the images accept uploads only with a key provisioned on the
    /// board (fw_cfg opt/upload_key).
    Image {
        /// arc-node, tendon-node, selftest or all.
        #[arg(default_value = "all")]
        which: String,
        /// Public keys compiled into the images: up to two (a rotation), 64 hex
        /// digits each, comma separated.
        #[arg(long, value_name = "HEX[,HEX]", conflicts_with = "dev_key")]
        key: Option<String>,
        /// Trust the public development key when no key is provisioned (the QEMU
        /// tests' images; never for production).
        #[arg(long)]
        dev_key: bool,
    },
    /// Start the system's emulated boards (both ARC boards, the hand controller) on a
    /// SocketCAN interface until Ctrl-C or until COMMAND ends; without SocketCAN (or
    /// without --iface), inside the test VM on its vcan0, next to COMMAND.
    Boards {
        /// The interface (e.g. vcan0, can0); omitted: the test VM's vcan0.
        #[arg(long)]
        iface: Option<String>,
        /// Board clocks this many times slower than real time (three boards under TCG
        /// on a few cores cannot hold the control rates in real time).
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=1000))]
        time_scale: u32,
        /// How long the test VM may run, seconds (VM mode).
        #[arg(long, default_value_t = 1800)]
        timeout_s: u64,
        /// Use the firmware images as built (by default they are built first to
        /// trust the development key, as `image --dev-key`).
        #[arg(long)]
        no_build: bool,
        /// The simulated arm and hand rest where this plan starts (a plan file as
        /// `host-planner plan` writes it); without it, at the images' own rest pose,
        /// where no example plan starts (the boards refuse such a plan).
        #[arg(long, value_name = "PLAN")]
        start_of: Option<std::path::PathBuf>,
        /// Run next to the boards (after `--`), then stop them.
        #[arg(last = true)]
        command: Vec<String>,
    },
    /// Prepare the Linux VM assets (vmlinux, initramfs) in <target>/vm.
    VmAssets,
    /// Run a shell command inside the Linux VM (debugging aid).
    VmRun {
        /// Command line, run by /bin/sh in the VM's chroot of the host `/`.
        command: Vec<String>,
        /// Timeout in seconds.
        #[arg(long, default_value_t = 300)]
        timeout_s: u64,
    },
    /// The project's test command: packages, host tests, no_std proofs, images, QEMU tests.
    Test {
        /// Rewrite golden files instead of comparing.
        #[arg(long)]
        bless: bool,
        /// Skip the host `cargo test` and no_std steps (QEMU part only).
        #[arg(long)]
        qemu_only: bool,
    },
    /// Measure image sizes, boot-to-heartbeat time and vcan/echo throughput.
    Figures,
    /// Write a slot image (image info + stripped ELF) of a built image, unsigned
    /// (`host-planner flash` seals it), and optionally a board flash file holding it
    /// as the confirmed factory image (sealed with the development key, counter 1).
    SlotImage {
        /// Built image name (e.g. flash-node, arc-node).
        image: String,
        /// Version X.Y.Z announced by the image.
        #[arg(long, default_value = "0.1.0")]
        version: String,
        /// Output file of the slot image.
        #[arg(short, long)]
        output: std::path::PathBuf,
        /// Also write this flash file (1 MiB, for `boot-stage` with ivshmem).
        #[arg(long)]
        flash: Option<std::path::PathBuf>,
        /// Board node id of the flash file.
        #[arg(long, default_value_t = 0x11)]
        node: u8,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Image {
            which,
            key,
            dev_key,
        } => {
            let trust = image::Trust {
                keys: key,
                development: dev_key,
            };
            let images = image::build(&which, &trust)?;
            image::print_sizes(&images)?;
        }
        Cmd::Boards {
            iface,
            time_scale,
            timeout_s,
            no_build,
            start_of,
            command,
        } => {
            let code = boards::run(&boards::Boards {
                iface,
                time_scale,
                timeout_s,
                command,
                no_build,
                start_of,
            })?;
            if code != 0 {
                std::process::exit(code);
            }
        }
        Cmd::VmAssets => {
            let a = qemu_tests::assets::prepare(&qemu_tests::paths::vm_dir())?;
            println!("kernel  {} ({})", a.kernel.display(), a.kernel_release);
            println!("initrd  {}", a.initrd.display());
        }
        Cmd::VmRun { command, timeout_s } => {
            if command.is_empty() {
                bail!("vm-run needs a command");
            }
            image::build_vm_tools()?;
            let assets = qemu_tests::assets::prepare(&qemu_tests::paths::vm_dir())?;
            let script = format!(
                "#!/bin/sh\nexport PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root\ncd {}\n{}\n",
                qemu_tests::vm::sh_quote(
                    &qemu_tests::paths::workspace_root().display().to_string()
                ),
                command.join(" ")
            );
            let target = qemu_tests::paths::target_dir();
            let cfg = qemu_tests::vm::VmConfig::new(&target, Duration::from_secs(timeout_s));
            let run = qemu_tests::vm::run_script(&assets, &cfg, &script).context("VM run")?;
            println!(
                "vm-run: {:?} in {:.1} s",
                run.outcome,
                run.wall.as_secs_f64()
            );
            match run.outcome {
                qemu_tests::vm::VmOutcome::Exited(0) => {}
                other => bail!("vm-run: {other:?}"),
            }
        }
        Cmd::Test { bless, qemu_only } => test::run(bless, qemu_only)?,
        Cmd::Figures => test::figures()?,
        Cmd::SlotImage {
            image,
            version,
            output,
            flash,
            node,
        } => {
            let mut v = [0u8; 3];
            let parts: Vec<&str> = version.split('.').collect();
            if parts.len() != 3 {
                bail!("version {version:?}: expected X.Y.Z");
            }
            for (d, p) in v.iter_mut().zip(parts) {
                *d = p.parse().with_context(|| format!("version {version:?}"))?;
            }
            let img = qemu_tests::firmware::slot_image(&image, v)?;
            std::fs::write(&output, &img).with_context(|| format!("write {}", output.display()))?;
            println!(
                "{}: {} bytes ({image} v{version})",
                output.display(),
                img.len()
            );
            if let Some(path) = flash {
                let node = protocol::NodeId::new(node).context("node id 1..=127")?;
                let key = protocol::auth::SigningKey::dev();
                qemu_tests::firmware::provision(&path, node, &img, &key)?;
                println!(
                    "{}: factory image for node 0x{:02x}",
                    path.display(),
                    node.raw()
                );
            }
        }
    }
    Ok(())
}
