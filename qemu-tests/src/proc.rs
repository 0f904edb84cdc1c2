//! Child processes in their own process group, killed with the group on drop, and waits
//! bounded by timeouts.

use crate::{Error, Result};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// A child process leader of its own process group; the whole group is killed on drop.
#[derive(Debug)]
pub struct GroupChild {
    child: Option<Child>,
    /// Short name for messages.
    pub name: String,
}

impl GroupChild {
    /// Spawns `cmd` as the leader of a new process group.
    pub fn spawn(name: &str, cmd: &mut Command) -> Result<GroupChild> {
        cmd.process_group(0);
        let child = cmd
            .spawn()
            .map_err(Error::io(format!("spawn {name} ({:?})", cmd.get_program())))?;
        Ok(GroupChild {
            child: Some(child),
            name: name.to_string(),
        })
    }

    /// The child, e.g. to take its pipes.
    pub fn child_mut(&mut self) -> Option<&mut Child> {
        self.child.as_mut()
    }

    /// Exit status if it has exited.
    pub fn try_wait(&mut self) -> Result<Option<ExitStatus>> {
        match self.child.as_mut() {
            Some(c) => c
                .try_wait()
                .map_err(Error::io(format!("wait {}", self.name))),
            None => Ok(None),
        }
    }

    /// Waits at most `timeout`; on timeout kills the group and returns `Error::Timeout`.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(st) = self.try_wait()? {
                return Ok(st);
            }
            if start.elapsed() >= timeout {
                self.kill();
                return Err(Error::Timeout(
                    timeout,
                    format!("{} still running", self.name),
                ));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Kills the process group (SIGKILL) and reaps the leader.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            if let Ok(pid) = i32::try_from(c.id()) {
                // SAFETY: kill(2) on the process group this struct created.
                unsafe {
                    libc::kill(-pid, libc::SIGKILL);
                }
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for GroupChild {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Finds an executable on `PATH` (or an absolute path that exists).
pub fn which(program: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(program);
    if p.is_absolute() {
        return p.exists().then(|| p.to_path_buf());
    }
    let path = std::env::var_os("PATH").unwrap_or_else(|| "/usr/sbin:/usr/bin:/sbin:/bin".into());
    std::env::split_paths(&path)
        .map(|d| d.join(program))
        .find(|c| c.is_file())
}
