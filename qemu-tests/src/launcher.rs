//! The test VM's board launcher: on a host without `AF_CAN` the firmware boards run on
//! the host, one level of emulation deep instead of nested in the VM, and the tests in
//! the VM start, watch and stop them through this launcher.
//!
//! ```text
//!  host                                          test VM (Linux, TCG)
//!  board QEMU ─ can-host-socketcan ─┐
//!  board QEMU ─ (can-preload) ──────┼─ hub ◄── TCP ── slirp ── bridge ─ vcan0 ─ tests
//!  board QEMU ──────────────────────┘
//!  launcher (127.0.0.1:port) ◄────────── TCP ── slirp 10.0.2.2:port ◄── Node::start
//! ```
//!
//! The boards' CAN controllers are datagram members of one [`crate::hub`]; the VM's
//! [`crate::bridge`] is a stream member and carries every frame to and from `vcan0`,
//! where the tests and tools listen ([`crate::assets::init_script`]). The VM reaches
//! the hub and the launcher over QEMU's user-mode network (guest `10.0.2.2` is the
//! host's loopback); the launcher's address is in [`LAUNCHER_ENV`].
//!
//! One TCP connection per board, one text line per request and answer:
//! `start {"spec":NodeSpec,"log":path}` (then `ok` or `error: ...`), `running`
//! (`yes`/`no`), `estop` (press the emergency-stop button: `ok` or `error: ...`),
//! `stop` (`ok`). The board is killed when its connection closes, so a test that dies
//! leaves no board behind. Serial logs and flash files are under the target dir, which
//! the VM shares with the host at the same path.

use crate::node::{Bus, Node, NodeSpec};
use crate::service::{Service, loopback_listener};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The environment variable (set in the test VM) with the launcher's `host:port`.
pub const LAUNCHER_ENV: &str = "QEMU_TESTS_LAUNCHER";

/// The launcher's address as the VM sees it, for [`LAUNCHER_ENV`].
pub fn guest_address(port: u16) -> String {
    format!("10.0.2.2:{port}")
}

/// The launcher to start boards through, when this process runs in the test VM.
pub fn address() -> Option<String> {
    std::env::var(LAUNCHER_ENV).ok().filter(|a| !a.is_empty())
}

/// How long a request to the launcher may take (a QMP command, a process spawn).
const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// What `start` carries.
#[derive(Debug, Serialize, Deserialize)]
struct StartRequest {
    spec: NodeSpec,
    log: PathBuf,
}

/// A running launcher on the host's loopback; stops accepting on drop (the boards go
/// with their connections).
#[derive(Debug)]
pub struct Launcher {
    port: u16,
    _acceptor: Service,
}

impl Launcher {
    /// Listens on a free loopback port; boards it starts join the hub at `hub`.
    pub fn start(hub: &Path) -> Result<Launcher> {
        let (listener, port) = loopback_listener("the board launcher")?;
        let hub = hub.to_path_buf();
        Ok(Launcher {
            port,
            _acceptor: Service::spawn(move |stop| accept(&listener, &hub, stop)),
        })
    }

    /// The loopback port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }
}

fn accept(listener: &TcpListener, hub: &Path, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let hub = hub.to_path_buf();
                std::thread::spawn(move || serve(stream, &hub));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// One board's connection: start it, answer requests, kill it when the connection
/// ends.
fn serve(stream: TcpStream, hub: &Path) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_nodelay(true);
    let Ok(read_half) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(read_half);
    let mut writer = stream;
    let mut line = String::new();
    if reader.read_line(&mut line).unwrap_or(0) == 0 {
        return;
    }
    let started = line
        .trim_end()
        .strip_prefix("start ")
        .ok_or_else(|| Error::Failed(format!("expected start, got {line:?}")))
        .and_then(|json| {
            serde_json::from_str::<StartRequest>(json)
                .map_err(|e| Error::Failed(format!("bad start request: {e}")))
        })
        .and_then(|req| Node::spawn(&req.spec, &Bus::Hub(hub.to_path_buf()), &req.log));
    let mut node = match started {
        Ok(node) => {
            let _ = writeln!(writer, "ok");
            node
        }
        Err(e) => {
            let _ = writeln!(writer, "error: {}", one_line(&e.to_string()));
            return;
        }
    };
    loop {
        line.clear();
        if reader.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        let answer = match line.trim_end() {
            "running" => if node.is_running() { "yes" } else { "no" }.to_string(),
            "estop" => match node.press_estop_button() {
                Ok(()) => "ok".to_string(),
                Err(e) => format!("error: {}", one_line(&e.to_string())),
            },
            "stop" => {
                node.stop();
                let _ = writeln!(writer, "ok");
                break;
            }
            other => format!("error: unknown request {other:?}"),
        };
        if writeln!(writer, "{answer}").is_err() {
            break;
        }
    }
    node.stop();
}

fn one_line(s: &str) -> String {
    s.replace('\n', " / ")
}

/// A board started through the launcher, seen from the test VM.
#[derive(Debug)]
pub struct RemoteNode {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    stopped: bool,
}

impl RemoteNode {
    /// Asks the launcher at `address` to start `spec`, its serial output in `log` (a
    /// path the host shares).
    pub fn start(address: &str, spec: &NodeSpec, log: &Path) -> Result<RemoteNode> {
        let what = || format!("board launcher at {address} ({LAUNCHER_ENV})");
        let stream = TcpStream::connect(address).map_err(Error::io(what()))?;
        stream
            .set_read_timeout(Some(REQUEST_TIMEOUT))
            .map_err(Error::io(what()))?;
        let _ = stream.set_nodelay(true);
        let reader = BufReader::new(stream.try_clone().map_err(Error::io(what()))?);
        let mut node = RemoteNode {
            reader,
            writer: stream,
            stopped: false,
        };
        let request = serde_json::to_string(&StartRequest {
            spec: spec.clone(),
            log: log.to_path_buf(),
        })
        .map_err(|e| Error::Failed(format!("encode the start request: {e}")))?;
        let answer = node.call(&format!("start {request}"))?;
        if answer != "ok" {
            return Err(Error::Failed(format!(
                "{}: starting {} 0x{:02x}: {answer}",
                what(),
                spec.image,
                spec.node_id
            )));
        }
        Ok(node)
    }

    fn call(&mut self, request: &str) -> Result<String> {
        writeln!(self.writer, "{request}").map_err(Error::io("board launcher request"))?;
        let mut line = String::new();
        if self
            .reader
            .read_line(&mut line)
            .map_err(Error::io("board launcher answer"))?
            == 0
        {
            return Err(Error::Failed("board launcher closed the connection".into()));
        }
        Ok(line.trim_end().to_string())
    }

    /// True while the board's QEMU runs.
    pub fn is_running(&mut self) -> bool {
        !self.stopped && self.call("running").is_ok_and(|a| a == "yes")
    }

    /// Presses the board's emergency-stop button.
    pub fn press_estop_button(&mut self) -> Result<()> {
        match self.call("estop")?.as_str() {
            "ok" => Ok(()),
            other => Err(Error::Failed(other.to_string())),
        }
    }

    /// Stops the board (and returns when it is gone).
    pub fn stop(&mut self) {
        if !self.stopped {
            self.stopped = true;
            let _ = self.call("stop");
            let _ = self.writer.shutdown(std::net::Shutdown::Both);
        }
    }
}

impl Drop for RemoteNode {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A start the launcher cannot carry out comes back to the VM side as an error
    /// that names the cause (here the image), and the launcher keeps serving.
    #[test]
    fn a_refused_start_names_its_cause_and_the_launcher_keeps_serving() {
        let launcher = Launcher::start(Path::new("/nonexistent/hub.sock")).expect("launcher");
        let address = format!("127.0.0.1:{}", launcher.port());
        let log = std::env::temp_dir().join("qemu-tests-launcher-test.log");
        for _ in 0..2 {
            let err = RemoteNode::start(&address, &NodeSpec::new("no-such-image", 0x11), &log)
                .expect_err("no such image");
            let text = err.to_string();
            assert!(
                text.contains("no-such-image") && text.contains("0x11"),
                "{text}"
            );
        }
    }
}
