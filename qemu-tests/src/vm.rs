//! The throw-away Linux VM: QEMU TCG, uncompressed kernel via PVH, busybox initramfs,
//! host `/` over 9p read-only (tmpfs overlay), one host directory read-write, `vcan0`
//! bridged to the CAN hub of the boards the VM's tests start on the host through the
//! board launcher ([`crate::launcher`], both over QEMU's user-mode network), and two
//! kvaser_pci on one QEMU `can-bus` (`can0`, `can1` with the kernel's SJA1000 driver).

use crate::assets::VmAssets;
use crate::proc::GroupChild;
use crate::{Error, Result};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How a VM run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VmOutcome {
    /// The guest command exited with this status (QEMU status `2N+1`).
    Exited(u8),
    /// QEMU exited with an even status (guest panic, triple fault, poweroff): no result.
    NoResult(i32),
}

/// Result of one VM run.
#[derive(Debug, Clone)]
pub struct VmRun {
    /// Outcome.
    pub outcome: VmOutcome,
    /// Everything the guest printed on its console.
    pub console: String,
    /// Wall time from QEMU start to exit.
    pub wall: Duration,
    /// Wall time from QEMU start to the init's `init: ready` line (VM boot time).
    pub ready_after: Option<Duration>,
}

/// VM options.
#[derive(Debug, Clone)]
pub struct VmConfig {
    /// Guest RAM in MiB.
    pub memory_mib: u32,
    /// Virtual CPUs.
    pub cpus: u32,
    /// Directory mounted read-write at the same path in the guest.
    pub rw_dir: PathBuf,
    /// Overall timeout.
    pub timeout: Duration,
    /// Use KVM instead of TCG (explicit opt-in only: `QEMU_TESTS_KVM=1`).
    pub kvm: bool,
    /// Echo the console live to stdout (prefixed `vm| `).
    pub echo: bool,
}

impl VmConfig {
    /// Defaults: 1 GiB, 2 CPUs, TCG unless `QEMU_TESTS_KVM=1`, echo on.
    pub fn new(rw_dir: &Path, timeout: Duration) -> Self {
        VmConfig {
            memory_mib: 1024,
            cpus: 2,
            rw_dir: rw_dir.to_path_buf(),
            timeout,
            kvm: std::env::var("QEMU_TESTS_KVM").is_ok_and(|v| v == "1"),
            echo: true,
        }
    }
}

/// Runs `script` (a `/bin/sh` script, run in the guest's chroot of the host `/`) in a
/// fresh VM and returns its outcome and console output.
pub fn run_script(assets: &VmAssets, config: &VmConfig, script: &str) -> Result<VmRun> {
    let qemu = crate::proc::which("qemu-system-x86_64").ok_or_else(|| Error::Missing {
        what: "qemu-system-x86_64".into(),
        hint: "apt-get install -y qemu-system-x86".into(),
    })?;
    let script_dir = config.rw_dir.join("vm-run");
    std::fs::create_dir_all(&script_dir).map_err(Error::io("create vm-run dir"))?;
    let script_path = script_dir.join(format!("run-{}-{}.sh", std::process::id(), unique()));
    std::fs::write(&script_path, script).map_err(Error::io("write VM script"))?;
    let rw = config
        .rw_dir
        .canonicalize()
        .map_err(Error::io("canonicalize rw dir"))?;
    let bridge = crate::paths::target_dir().join("debug/qemu-tests-bridge");
    if !bridge.exists() {
        return Err(Error::Missing {
            what: bridge.display().to_string(),
            hint: "cargo build -p qemu-tests --bins".into(),
        });
    }
    // The boards' bus and their launcher live as long as the VM.
    let hub_path = std::env::temp_dir().join(format!(
        "qemu-tests-hub-{}-{}.sock",
        std::process::id(),
        unique()
    ));
    let hub = crate::hub::Hub::start(&hub_path)?;
    let launcher = crate::launcher::Launcher::start(hub.path())?;
    let ports = Ports {
        launcher: launcher.port(),
        hub: hub.stream_port(),
    };
    let mut cmd = vm_command(&qemu, assets, config, &script_path, &rw, &bridge, ports);
    let start = Instant::now();
    let mut child = GroupChild::spawn("vm", &mut cmd)?;
    let console = Console::attach(&mut child, start, config.echo);
    let status = child.wait_timeout(config.timeout);
    let (console, ready_after) = console.join();
    drop(launcher);
    drop(hub);
    let _ = std::fs::remove_file(&script_path);
    let status = match status {
        Ok(s) => s,
        // A hung scenario: say where it hung (CI shows only the end of the output).
        Err(Error::Timeout(after, what)) => {
            return Err(Error::Timeout(
                after,
                format!("{what}; last console lines:\n{}", tail(&console, 60)),
            ));
        }
        Err(e) => return Err(e),
    };
    Ok(VmRun {
        outcome: outcome_of(status.code().unwrap_or(-1)),
        console,
        wall: start.elapsed(),
        ready_after,
    })
}

/// The guest's exit code from QEMU's: `isa-debug-exit` turns code N into 2N + 1, so an
/// even status (a panic, `poweroff -f`) is no result.
fn outcome_of(code: i32) -> VmOutcome {
    if code > 0 && code % 2 == 1 {
        VmOutcome::Exited(u8::try_from((code - 1) / 2).unwrap_or(u8::MAX))
    } else {
        VmOutcome::NoResult(code)
    }
}

/// The host loopback ports the VM reaches over its user-mode network.
#[derive(Debug, Clone, Copy)]
struct Ports {
    /// The board launcher.
    launcher: u16,
    /// The boards' CAN hub (stream members).
    hub: u16,
}

/// The QEMU command of the test VM: TCG (or KVM on request), the host `/` read-only
/// and `rw` read-write over 9p, two kvaser_pci CAN controllers on one bus, a user-mode
/// network to the host's loopback `ports`, the kernel and initrd of `assets`, and as
/// kernel parameters the script to run, the bridge to run beside it and the ports.
fn vm_command(
    qemu: &Path,
    assets: &VmAssets,
    config: &VmConfig,
    script_path: &Path,
    rw: &Path,
    bridge: &Path,
    ports: Ports,
) -> Command {
    let mut cmd = Command::new(qemu);
    cmd.args(["-accel", if config.kvm { "kvm" } else { "tcg" }])
        .args([
            "-cpu",
            "max",
            "-nodefaults",
            "-display",
            "none",
            "-monitor",
            "none",
        ])
        .args(["-serial", "stdio", "-no-reboot"])
        .args([
            "-m",
            &config.memory_mib.to_string(),
            "-smp",
            &config.cpus.to_string(),
        ])
        .args(["-device", "isa-debug-exit,iobase=0xf4,iosize=0x04"])
        .args([
            "-fsdev",
            "local,id=hostfs,path=/,readonly=on,security_model=none,multidevs=remap",
        ])
        .args(["-device", "virtio-9p-pci,fsdev=hostfs,mount_tag=host"])
        .arg("-fsdev")
        .arg(format!(
            "local,id=rwfs,path={},security_model=none,multidevs=remap",
            rw.display()
        ))
        .args(["-device", "virtio-9p-pci,fsdev=rwfs,mount_tag=rw"])
        .args(["-object", "can-bus,id=cbus"])
        .args([
            "-device",
            "kvaser_pci,canbus=cbus",
            "-device",
            "kvaser_pci,canbus=cbus",
        ])
        .args(["-netdev", "user,id=net0"])
        .args(["-device", "virtio-net-pci,netdev=net0,romfile="])
        .arg("-kernel")
        .arg(&assets.kernel)
        .arg("-initrd")
        .arg(&assets.initrd)
        .arg("-append")
        .arg(format!(
            "console=ttyS0 panic=-1 quiet loglevel=3 qt_run={} qt_rw={} qt_launcher={} qt_bridge={} qt_hub={}",
            script_path.display(),
            rw.display(),
            crate::launcher::guest_address(ports.launcher),
            bridge.display(),
            crate::launcher::guest_address(ports.hub),
        ))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// The VM's console, read from its stdout and stderr by one thread each: every line
/// kept (and echoed when asked), and when the guest's init said it was ready.
struct Console {
    text: Arc<Mutex<String>>,
    ready: Arc<Mutex<Option<Duration>>>,
    readers: Vec<std::thread::JoinHandle<()>>,
}

impl Console {
    fn attach(child: &mut GroupChild, start: Instant, echo: bool) -> Console {
        let mut console = Console {
            text: Arc::new(Mutex::new(String::new())),
            ready: Arc::new(Mutex::new(None)),
            readers: Vec::new(),
        };
        let Some(c) = child.child_mut() else {
            return console;
        };
        let pipes: Vec<Box<dyn std::io::Read + Send>> = [
            c.stdout
                .take()
                .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
            c.stderr
                .take()
                .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
        ]
        .into_iter()
        .flatten()
        .collect();
        for pipe in pipes {
            let text = Arc::clone(&console.text);
            let ready = Arc::clone(&console.ready);
            console.readers.push(std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines() {
                    let Ok(line) = line else { break };
                    let line = line.trim_end_matches('\r').to_string();
                    if line.starts_with("init: ready")
                        && let Ok(mut r) = ready.lock()
                    {
                        r.get_or_insert(start.elapsed());
                    }
                    if echo {
                        println!("vm| {line}");
                    }
                    if let Ok(mut c) = text.lock() {
                        c.push_str(&line);
                        c.push('\n');
                    }
                }
            }));
        }
        console
    }

    /// Wait for the readers (the pipes closed) and return the text and the ready time.
    fn join(self) -> (String, Option<Duration>) {
        for r in self.readers {
            let _ = r.join();
        }
        let text = self.text.lock().map(|c| c.clone()).unwrap_or_default();
        let ready = self.ready.lock().ok().and_then(|r| *r);
        (text, ready)
    }
}

/// The last `n` lines of `text`.
fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}

/// Quotes a string for `/bin/sh`.
pub fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}
