//! The outer test of each integration-test binary: run the binary's own `#[ignore]`d
//! scenario tests where SocketCAN works, inside one VM session if the host has no AF_CAN.

use crate::vm::{self, VmConfig, VmOutcome, sh_quote};
use crate::{Error, Result, paths};
use std::process::Command;
use std::time::{Duration, Instant};

/// Set by the suite for the inner run.
pub const INNER_ENV: &str = "QEMU_TESTS_INNER";
/// Opt-in for the QEMU suites (`cargo xtask test` sets it).
pub const ENABLE_ENV: &str = "QEMU_TESTS";
/// Interface the firmware nodes are bridged to.
pub const VCAN: &str = "vcan0";

/// Outcome of a suite.
#[derive(Debug, Clone)]
pub struct SuiteReport {
    /// Inner tests passed.
    pub passed: usize,
    /// Inner tests failed.
    pub failed: usize,
    /// Where it ran.
    pub mode: &'static str,
    /// Wall time.
    pub wall: Duration,
    /// VM boot time (QEMU start to init ready), when a VM was used.
    pub vm_ready: Option<Duration>,
    /// Combined output.
    pub output: String,
}

/// True when the suites should run (`QEMU_TESTS=1`).
pub fn enabled() -> bool {
    std::env::var(ENABLE_ENV).is_ok_and(|v| v == "1")
}

/// Parses libtest's `test result: ok. N passed; M failed` lines (summed).
pub fn parse_libtest(output: &str) -> (usize, usize) {
    let mut passed = 0;
    let mut failed = 0;
    for line in output.lines() {
        let Some(rest) = line.split("test result:").nth(1) else {
            continue;
        };
        for part in rest.split(';') {
            let mut words = part.split_whitespace().rev();
            let (Some(kind), Some(n)) = (words.next(), words.next()) else {
                continue;
            };
            let n: usize = n
                .trim_start_matches("ok.")
                .trim_start_matches("FAILED.")
                .parse()
                .unwrap_or(0);
            match kind {
                "passed" => passed += n,
                "failed" => failed += n,
                _ => {}
            }
        }
    }
    (passed, failed)
}

/// Runs this test binary's ignored tests (the scenarios) with `--test-threads=1`:
/// directly when the host has AF_CAN and `vcan0`, else in the Linux VM.
/// `QEMU_TESTS_FILTER` narrows the scenarios (libtest filter).
pub fn run_suite(required_images: &[&str], timeout: Duration) -> Result<SuiteReport> {
    for img in required_images {
        let p = paths::image(img);
        if !p.exists() {
            return Err(Error::Missing {
                what: p.display().to_string(),
                hint: "cargo xtask image all".into(),
            });
        }
    }
    let exe = std::env::current_exe().map_err(Error::io("current_exe"))?;
    let filter = std::env::var("QEMU_TESTS_FILTER").unwrap_or_default();
    let start = Instant::now();
    if crate::af_can_available() && crate::interface_exists(VCAN) {
        let mut cmd = Command::new(&exe);
        cmd.args(["--ignored", "--test-threads=1", "--nocapture"])
            .env(INNER_ENV, "1")
            .env("QEMU_TESTS_TARGET_DIR", paths::target_dir())
            .env("QEMU_TESTS_IMAGE_DIR", paths::image_dir());
        if !filter.is_empty() {
            cmd.arg(&filter);
        }
        let mut child = crate::proc::GroupChild::spawn("inner tests", &mut cmd)?;
        let st = child.wait_timeout(timeout)?;
        // Output went straight to our stdout; count from the status only.
        let ok = st.success();
        return Ok(SuiteReport {
            passed: usize::from(ok),
            failed: usize::from(!ok),
            mode: "host vcan0",
            wall: start.elapsed(),
            vm_ready: None,
            output: String::new(),
        });
    }
    let assets = crate::assets::prepare(&paths::vm_dir())?;
    let target = paths::target_dir();
    let script = format!(
        "#!/bin/sh\nexport PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root\n\
         export {INNER_ENV}=1 QEMU_TESTS_TARGET_DIR={} QEMU_TESTS_IMAGE_DIR={} RUST_BACKTRACE=1\n\
         cd {}\nexec {} --ignored --test-threads=1 --nocapture {}\n",
        sh_quote(&target.display().to_string()),
        sh_quote(&paths::image_dir().display().to_string()),
        sh_quote(&paths::workspace_root().display().to_string()),
        sh_quote(&exe.display().to_string()),
        if filter.is_empty() {
            String::new()
        } else {
            sh_quote(&filter)
        },
    );
    let config = VmConfig::new(&target, timeout);
    let run = vm::run_script(&assets, &config, &script)?;
    let (passed, failed) = parse_libtest(&run.console);
    match run.outcome {
        VmOutcome::Exited(0) => {}
        VmOutcome::Exited(n) => {
            return Err(Error::Failed(format!(
                "inner tests failed in the VM (status {n}), {passed} passed, {failed} failed; \
                 the failures:\n{}",
                failure_lines(&run.console)
            )));
        }
        VmOutcome::NoResult(code) => {
            return Err(Error::Failed(format!(
                "VM gave no result (QEMU status {code}): guest panic or crash"
            )));
        }
    }
    Ok(SuiteReport {
        passed,
        failed,
        mode: "linux vm (tcg)",
        wall: run.wall,
        vm_ready: run.ready_after,
        output: run.console,
    })
}

/// The console lines that tell which scenarios failed and why (panic messages and
/// libtest's failure list), so they come last in the output CI shows.
fn failure_lines(console: &str) -> String {
    let lines: Vec<&str> = console.lines().collect();
    let mut picked: Vec<&str> = Vec::new();
    for (i, &line) in lines.iter().enumerate() {
        if line.contains("panicked at") {
            // The message follows on the next lines, up to the backtrace.
            picked.extend(
                lines[i..]
                    .iter()
                    .take(6)
                    .take_while(|l| !l.contains("stack backtrace"))
                    .copied(),
            );
        } else if line.starts_with("test ") && line.ends_with("FAILED") {
            picked.push(line);
        }
    }
    picked.join("\n")
}

/// Whether a test that runs outside the VM (an outer test) runs here: the suites are
/// enabled and this is not the test binary's run inside the VM. Says why when not.
pub fn runs_outside_the_vm() -> bool {
    if std::env::var(INNER_ENV).is_ok() {
        return false;
    }
    if !enabled() {
        println!("qemu-tests: skipped (set {ENABLE_ENV}=1 or run `cargo xtask test`)");
        return false;
    }
    true
}

/// The standard body of an outer `#[test]`: skip unless enabled, run, panic on failure,
/// print a one-line summary.
pub fn outer_test(required_images: &[&str], timeout: Duration) {
    if !runs_outside_the_vm() {
        return;
    }
    match run_suite(required_images, timeout) {
        Ok(r) => {
            println!(
                "qemu-tests suite: {} passed, {} failed, mode {}, wall {:.1} s",
                r.passed,
                r.failed,
                r.mode,
                r.wall.as_secs_f64()
            );
            if let Some(t) = r.vm_ready {
                println!("FIGURE|vm boot to init ready|{:.2}|s", t.as_secs_f64());
            }
        }
        Err(e) => panic!("qemu-tests suite failed: {e}"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn parses_libtest_summary() {
        let out = "test result: ok. 5 passed; 0 failed; 1 ignored\nvm| test result: FAILED. 2 passed; 1 failed; 0 ignored";
        assert_eq!(super::parse_libtest(out), (7, 1));
    }

    #[test]
    fn failure_lines_keep_panic_messages_and_failed_tests() {
        let console = "test a ... ok\ntest b ... \nthread 'b' panicked at tests/node.rs:5:9:\ntimed out waiting for boot\nstack backtrace:\n   0: x\ntest b ... FAILED\n";
        assert_eq!(
            super::failure_lines(console),
            "thread 'b' panicked at tests/node.rs:5:9:\ntimed out waiting for boot\ntest b ... FAILED"
        );
    }
}
