//! Firmware nodes: each image in its own QEMU, its kvaser_pci on a private `can-bus`
//! bridged by `can-host-socketcan` to a SocketCAN interface (a host with `AF_CAN`) or to
//! the CAN hub of the test VM's boards (a host without, see [`crate::launcher`]).

use crate::proc::GroupChild;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What to start.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NodeSpec {
    /// Image name (`arc-node`, `tendon-node`, ...).
    pub image: String,
    /// Node id passed as fw_cfg `opt/node_id`.
    pub node_id: u8,
    /// Board clock slow-down (fw_cfg `opt/time_scale`, 1 = real time).
    pub time_scale: u32,
    /// Run the image's control application (fw_cfg `opt/application`); without it
    /// the node shell runs alone.
    pub application: bool,
    /// Where the simulated robot rests at boot (fw_cfg `opt/start_pose`): the six PUMA
    /// joints, then the fingers' joints, rad; `None`: the image's built-in rest pose.
    pub start_pose_rad: Option<[f64; 15]>,
    /// The board's flash file (ivshmem over a `memory-backend-file`, see
    /// [`crate::firmware`]). Such a board is restarted when it resets (QEMU exits
    /// with status 0 under `-no-reboot`): a power-on reset on the same flash file.
    pub flash: Option<PathBuf>,
}

impl NodeSpec {
    /// A node of `image` with `node_id`.
    pub fn new(image: &str, node_id: u8) -> Self {
        NodeSpec {
            image: image.to_string(),
            node_id,
            time_scale: 1,
            application: false,
            start_pose_rad: None,
            flash: None,
        }
    }

    /// The image that runs roster board `board`'s firmware, with its node id.
    pub fn for_board(board: &topology::Board) -> Self {
        let image = match board.role {
            topology::Role::Arm(_) => "arc-node",
            topology::Role::Hand => "tendon-node",
        };
        Self::new(image, board.node.raw())
    }

    /// Every board of the system roster ([`topology::BOARDS`]), in roster order.
    pub fn system() -> Vec<Self> {
        topology::BOARDS.iter().map(Self::for_board).collect()
    }

    /// A board with the flash file `path` (a power-of-two size, usually
    /// [`crate::firmware::FLASH_SIZE`]), restarted by the harness when it resets.
    pub fn with_flash(mut self, path: &Path) -> Self {
        self.flash = Some(path.to_path_buf());
        self
    }

    /// The simulated arm and hand start at rest where `step` puts them (a plan's first
    /// step: the boards refuse a plan that starts away from where their axes are).
    pub fn with_start_step(mut self, step: &protocol::plan::PlanStep) -> Self {
        let mut pose_rad = [0.0; 15];
        for (q, planned) in pose_rad.iter_mut().zip(
            step.arm_joints_rad
                .iter()
                .chain(step.finger_joints_rad.iter().flatten()),
        ) {
            *q = f64::from(*planned);
        }
        self.start_pose_rad = Some(pose_rad);
        self
    }

    /// Run the image's control application on its simulated plant, with the board's
    /// clock `time_scale` times slower than real time: under TCG, several boards and
    /// the test VM sharing a few cores cannot hold the control rates in real time.
    /// Without this the node shell runs alone (bus behaviour only), in real time.
    pub fn with_application(mut self, time_scale: u32) -> Self {
        self.application = true;
        self.time_scale = time_scale.max(1);
        self
    }
}

/// Where a board's CAN controller is connected.
#[derive(Debug, Clone)]
pub enum Bus {
    /// A SocketCAN interface of this host (which has `AF_CAN`).
    SocketCan(String),
    /// A [`crate::hub`] socket, through the `can-preload` library (a host without
    /// `AF_CAN`).
    Hub(PathBuf),
}

/// The QEMU of one board: TCG, 32 MiB, its serial log (appended across restarts when
/// it has a flash), its flash file (ivshmem), a kvaser_pci on a private `can-bus`
/// bridged to `bus`, and the node's fw_cfg settings.
fn qemu_command(
    spec: &NodeSpec,
    bus: &Bus,
    image: &Path,
    log: &Path,
    qmp: &Path,
) -> Result<Command> {
    let mut cmd = Command::new("qemu-system-x86_64");
    cmd.args([
        "-accel",
        "tcg",
        "-m",
        "32",
        "-nodefaults",
        "-display",
        "none",
        "-monitor",
        "none",
    ])
    // The machine's control socket: the emergency-stop button is its power button.
    .arg("-qmp")
    .arg(format!("unix:{},server=on,wait=off", qmp.display()))
    .args([
        "-no-reboot",
        "-device",
        "isa-debug-exit,iobase=0xf4,iosize=0x04",
    ]);
    match &spec.flash {
        // The serial log survives the restarts (append).
        Some(_) => cmd
            .arg("-chardev")
            .arg(format!("file,id=serial0,path={},append=on", log.display()))
            .args(["-serial", "chardev:serial0"]),
        None => cmd.arg("-serial").arg(format!("file:{}", log.display())),
    };
    if let Some(path) = &spec.flash {
        let size = std::fs::metadata(path)
            .map_err(Error::io(format!("flash file {}", path.display())))?
            .len();
        cmd.arg("-object")
            .arg(format!(
                "memory-backend-file,id=flash,share=on,mem-path={},size={size}",
                path.display()
            ))
            .args(["-device", "ivshmem-plain,memdev=flash"]);
    }
    let iface = match bus {
        Bus::SocketCan(iface) => iface.as_str(),
        Bus::Hub(path) => {
            crate::hub::preload(&mut cmd, path)?;
            crate::hub::PRELOAD_IFACE
        }
    };
    cmd.args(["-object", "can-bus,id=cbus"])
        .arg("-object")
        .arg(format!("can-host-socketcan,id=host,if={iface},canbus=cbus"))
        .args(["-device", "kvaser_pci,canbus=cbus"])
        .args(fw_cfg(spec))
        .arg("-kernel")
        .arg(image)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    Ok(cmd)
}

/// The node's fw_cfg settings as QEMU arguments: node id, time scale, application, and
/// the start pose in micro-radians (QEMU's option syntax escapes a comma as two).
fn fw_cfg(spec: &NodeSpec) -> Vec<String> {
    let mut args = vec![
        "-fw_cfg".to_string(),
        format!("name=opt/node_id,string={}", spec.node_id),
        "-fw_cfg".to_string(),
        format!("name=opt/time_scale,string={}", spec.time_scale),
        "-fw_cfg".to_string(),
        format!("name=opt/application,string={}", u8::from(spec.application)),
    ];
    if let Some(pose) = &spec.start_pose_rad {
        let urad: Vec<String> = pose
            .iter()
            .map(|q| ((q * 1e6).round() as i32).to_string())
            .collect();
        args.push("-fw_cfg".to_string());
        args.push(format!("name=opt/start_pose,string={}", urad.join(",,")));
    }
    args
}

/// `qemu` run again whenever it exits with status 0: a board reset (`-no-reboot`) is a
/// power-on reset on the same flash file. QEMU 7.2's own warm reset is not used: after
/// it the SJA1000 model hands the firmware garbled frames (wrong ids and lengths).
fn restarting(qemu: &Command) -> Command {
    let qemu_args: Vec<std::ffi::OsString> = qemu.get_args().map(|a| a.to_os_string()).collect();
    let mut cmd = Command::new("sh");
    // The environment too (can-preload and its hub).
    for (key, value) in qemu.get_envs() {
        match value {
            Some(v) => cmd.env(key, v),
            None => cmd.env_remove(key),
        };
    }
    cmd.arg("-c")
        .arg(r#"while :; do "$@"; st=$?; [ "$st" -eq 0 ] || exit "$st"; done"#)
        .arg("sh")
        .arg("qemu-system-x86_64")
        .args(qemu_args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    cmd
}

/// A running firmware node; its QEMU process group is killed on drop.
#[derive(Debug)]
pub struct Node {
    /// What was started.
    pub spec: NodeSpec,
    /// Serial log file.
    pub log: PathBuf,
    /// When QEMU was spawned.
    pub started: Instant,
    /// Short name for messages (`<image>-<id>`).
    name: String,
    process: Process,
}

/// Where a node's QEMU runs.
#[derive(Debug)]
enum Process {
    /// A child of this process, with its QMP socket.
    Local { child: GroupChild, qmp: PathBuf },
    /// A child of the test VM's board launcher on the host.
    Remote(crate::launcher::RemoteNode),
}

impl Node {
    /// Starts `spec` with its CAN controller on `iface`, logging serial output to
    /// `log_dir/<image>-<id>.log`. In the test VM of a host without `AF_CAN` the board
    /// runs on the host, started by the VM's board launcher, on the bus the VM reaches
    /// as [`crate::suite::VCAN`] ([`crate::launcher`]); elsewhere `iface` must exist and
    /// be up.
    pub fn start(spec: &NodeSpec, iface: &str, log_dir: &Path) -> Result<Node> {
        std::fs::create_dir_all(log_dir).map_err(Error::io("create log dir"))?;
        let log = log_dir.join(format!("{}-{:02x}.log", spec.image, spec.node_id));
        let _ = std::fs::remove_file(&log);
        if let Some(launcher) = crate::launcher::address() {
            if iface != crate::suite::VCAN {
                return Err(Error::Failed(format!(
                    "in the test VM the boards are on {}, not {iface}",
                    crate::suite::VCAN
                )));
            }
            let remote = crate::launcher::RemoteNode::start(&launcher, spec, &log)?;
            return Ok(Node {
                spec: spec.clone(),
                log,
                started: Instant::now(),
                name: name_of(spec),
                process: Process::Remote(remote),
            });
        }
        if !crate::interface_exists(iface) {
            return Err(Error::Missing {
                what: format!("interface {iface}"),
                hint: "ip link add dev vcan0 type vcan && ip link set vcan0 up".into(),
            });
        }
        Node::spawn(spec, &Bus::SocketCan(iface.to_string()), &log)
    }

    /// Spawns `spec`'s QEMU as a child of this process, on `bus`, its serial output
    /// in `log` (whose directory exists) and its QMP socket beside it.
    pub fn spawn(spec: &NodeSpec, bus: &Bus, log: &Path) -> Result<Node> {
        let image = image_of(spec)?;
        let qmp = log.with_extension("qmp");
        let _ = std::fs::remove_file(&qmp);
        let mut cmd = qemu_command(spec, bus, &image, log, &qmp)?;
        if spec.flash.is_some() {
            cmd = restarting(&cmd);
        }
        let name = name_of(spec);
        let child = GroupChild::spawn(&name, &mut cmd)?;
        Ok(Node {
            spec: spec.clone(),
            log: log.to_path_buf(),
            started: Instant::now(),
            name,
            process: Process::Local { child, qmp },
        })
    }

    /// Press the board's emergency-stop button (the machine's ACPI power button,
    /// `board_qemu::estop`, through QMP `system_powerdown`): the first press opens
    /// the chain, the next closes it. Returns when QEMU has taken the command.
    pub fn press_estop_button(&mut self) -> Result<()> {
        match &mut self.process {
            Process::Local { qmp, .. } => press_power_button(qmp, &self.name),
            Process::Remote(r) => r.press_estop_button(),
        }
    }

    /// The serial log so far.
    pub fn serial(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// True while QEMU runs.
    pub fn is_running(&mut self) -> bool {
        match &mut self.process {
            Process::Local { child, .. } => matches!(child.try_wait(), Ok(None)),
            Process::Remote(r) => r.is_running(),
        }
    }

    /// Waits until the serial log contains `needle`.
    pub fn wait_serial(&mut self, needle: &str, timeout: Duration) -> Result<String> {
        let start = Instant::now();
        loop {
            let s = self.serial();
            if s.contains(needle) {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                return Err(Error::Timeout(
                    timeout,
                    format!("{:?} not in serial log of {}", needle, self.name),
                ));
            }
            if !self.is_running() {
                return Err(Error::Failed(format!("{} exited; serial:\n{s}", self.name)));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops the node.
    pub fn stop(&mut self) {
        match &mut self.process {
            Process::Local { child, .. } => child.kill(),
            Process::Remote(r) => r.stop(),
        }
    }
}

/// A node's short name for messages: `<image>-<id>`.
fn name_of(spec: &NodeSpec) -> String {
    format!("{}-{:02x}", spec.image, spec.node_id)
}

/// The image file `spec` boots, which must exist.
fn image_of(spec: &NodeSpec) -> Result<PathBuf> {
    let image = crate::paths::image(&spec.image);
    if !image.exists() {
        return Err(Error::Missing {
            what: image.display().to_string(),
            hint: "cargo xtask image all".into(),
        });
    }
    Ok(image)
}

/// Presses the power button of the QEMU whose QMP socket is `qmp` (`name` for
/// messages).
fn press_power_button(qmp: &Path, name: &str) -> Result<()> {
    use std::io::{BufRead, BufReader, Write};
    let what = || format!("QMP of {name}");
    let stream = std::os::unix::net::UnixStream::connect(qmp).map_err(Error::io(what()))?;
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .map_err(Error::io(what()))?;
    let mut reader = BufReader::new(stream.try_clone().map_err(Error::io(what()))?);
    let mut writer = stream;
    let mut line = String::new();
    // Greeting, then the capabilities handshake, then the command.
    reader.read_line(&mut line).map_err(Error::io(what()))?;
    for command in ["qmp_capabilities", "system_powerdown"] {
        writeln!(writer, "{{\"execute\": \"{command}\"}}").map_err(Error::io(what()))?;
        loop {
            line.clear();
            if reader.read_line(&mut line).map_err(Error::io(what()))? == 0 {
                return Err(Error::Failed(format!("{}: closed", what())));
            }
            if line.contains("\"return\"") {
                break;
            }
            if line.contains("\"error\"") {
                return Err(Error::Failed(format!("{}: {command}: {line}", what())));
            }
        }
    }
    Ok(())
}

/// A set of nodes; on drop during a panic every node's serial log is printed.
#[derive(Debug)]
pub struct Cluster {
    /// The nodes, in start order.
    pub nodes: Vec<Node>,
    /// Log directory.
    pub log_dir: PathBuf,
}

impl Cluster {
    /// Starts all `specs` on `iface`.
    pub fn start(specs: &[NodeSpec], iface: &str, test_name: &str) -> Result<Cluster> {
        let log_dir = crate::paths::scratch_dir(test_name)?;
        let mut nodes = Vec::new();
        for s in specs {
            nodes.push(Node::start(s, iface, &log_dir)?);
        }
        Ok(Cluster { nodes, log_dir })
    }

    /// Prints every node's serial log.
    pub fn dump_logs(&self) {
        for n in &self.nodes {
            println!(
                "----- serial log {} (node 0x{:02x}) -----\n{}",
                n.spec.image,
                n.spec.node_id,
                n.serial()
            );
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for n in &mut self.nodes {
            n.stop();
        }
        if std::thread::panicking() {
            self.dump_logs();
        }
    }
}
