//! What the command-line tests share: the built binary run to success.

use std::process::Command;

/// `host-planner ARGS`, which must succeed; its stdout.
pub fn host_planner_ok(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_host-planner"))
        .args(args)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "host-planner {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}
