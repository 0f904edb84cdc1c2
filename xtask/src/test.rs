//! `cargo xtask test` (the project's test command) and `cargo xtask figures`.

use crate::image::{self, cargo};
use anyhow::{Context, Result, bail};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Debian packages the QEMU and browser tests need. `iproute2` (`/usr/sbin/ip`, used by
/// the VM's init to create `vcan0` and set CAN bitrates) and `xz-utils` (to decompress
/// the kernel) are on most Debian systems already, but not guaranteed in minimal images;
/// `chromium` and `chromium-driver` open the planner's report page in the browser test.
pub const PACKAGES: [&str; 8] = [
    "qemu-system-x86",
    "linux-image-amd64",
    "busybox-static",
    "can-utils",
    "iproute2",
    "xz-utils",
    "chromium",
    "chromium-driver",
];

/// Crates whose `--no-default-features` build proves they are no_std.
pub const NO_STD_CRATES: [&str; 7] = [
    "protocol",
    "robot-model",
    "topology",
    "node-shell",
    "bootloader",
    "firmware-arc",
    "firmware-tendon",
];

/// Bare-metal target checked when installed.
pub const BARE_METAL_TARGET: &str = "thumbv7em-none-eabihf";

#[derive(Debug)]
enum Outcome {
    Pass,
    Fail(String),
    Skip(String),
}

struct Step {
    name: String,
    outcome: Outcome,
    wall: Duration,
    /// Wall time the step is expected to stay under; past it the summary warns.
    budget: Option<Duration>,
}

/// One QEMU test binary and its wall-time budget.
struct QemuSuite {
    name: &'static str,
    budget_s: u64,
}

/// The QEMU test binaries in the order the test command runs them, each with a budget
/// of about 1.5 times its wall time on a clean clone of the 2-core CI machine; a suite
/// past its budget is a warning in the summary, not a failure (a loaded host is slow,
/// a suite that grew is worth a look).
const QEMU_SUITES: [QemuSuite; 7] = [
    QemuSuite {
        name: "selftest",
        budget_s: 45,
    },
    QemuSuite {
        name: "can",
        budget_s: 40,
    },
    QemuSuite {
        name: "node",
        budget_s: 60,
    },
    QemuSuite {
        name: "flash",
        budget_s: 170,
    },
    QemuSuite {
        name: "execution",
        budget_s: 90,
    },
    QemuSuite {
        name: "run",
        budget_s: 250,
    },
    QemuSuite {
        name: "figures",
        budget_s: 30,
    },
];

#[derive(Default)]
struct Summary {
    steps: Vec<Step>,
    tests_passed: usize,
    tests_failed: usize,
}

impl Summary {
    fn record(&mut self, name: &str, start: Instant, outcome: Outcome) {
        match &outcome {
            Outcome::Pass => println!(
                "xtask: [ok]   {name} ({:.1} s)",
                start.elapsed().as_secs_f64()
            ),
            Outcome::Fail(e) => println!("xtask: [FAIL] {name}: {e}"),
            Outcome::Skip(why) => println!("xtask: [skip] {name}: {why}"),
        }
        self.steps.push(Step {
            name: name.to_string(),
            outcome,
            wall: start.elapsed(),
            budget: None,
        });
    }
}

/// Runs a command, echoing stdout and returning it; stderr is inherited.
fn run_tee(cmd: &mut Command) -> Result<(bool, String)> {
    cmd.stdout(Stdio::piped());
    let mut child = cmd
        .spawn()
        .with_context(|| format!("spawn {:?}", cmd.get_program()))?;
    let mut out = String::new();
    if let Some(stdout) = child.stdout.take() {
        for line in BufReader::new(stdout).lines() {
            let line = line.unwrap_or_default();
            println!("{line}");
            out.push_str(&line);
            out.push('\n');
        }
    }
    let st = child.wait()?;
    Ok((st.success(), out))
}

fn missing_packages() -> Vec<&'static str> {
    PACKAGES
        .into_iter()
        .filter(|p| {
            Command::new("dpkg-query")
                .args(["-W", "-f=${Status}", p])
                .output()
                .map(|o| !String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
                .unwrap_or(true)
        })
        .collect()
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// (a) Debian packages: installed when missing and running as root.
pub fn ensure_packages() -> Result<()> {
    let missing = missing_packages();
    if missing.is_empty() {
        return Ok(());
    }
    let install = format!(
        "apt-get update && apt-get install -y --no-install-recommends {}",
        missing.join(" ")
    );
    if !is_root() {
        bail!("missing Debian packages {missing:?}; run as root:\n  {install}");
    }
    println!("xtask: installing {missing:?}");
    let st = Command::new("sh")
        .args(["-c", &install])
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()?;
    if !st.success() {
        bail!("`{install}` failed ({st})");
    }
    Ok(())
}

fn cargo_step(
    summary: &mut Summary,
    name: &str,
    args: &[&str],
    envs: &[(&str, &str)],
    count_tests: bool,
) {
    let start = Instant::now();
    println!("\nxtask: == {name}: cargo {}", args.join(" "));
    let mut cmd = cargo();
    cmd.args(args)
        .env_remove("QEMU_TESTS")
        .env_remove("QEMU_TESTS_BLESS")
        .env_remove("BROWSER_TESTS");
    for (k, v) in envs {
        cmd.env(k, v);
    }
    match run_tee(&mut cmd) {
        Ok((ok, out)) => {
            if count_tests {
                let (p, f) = qemu_tests::suite::parse_libtest(&out);
                summary.tests_passed += p;
                summary.tests_failed += f;
            }
            summary.record(
                name,
                start,
                if ok {
                    Outcome::Pass
                } else {
                    Outcome::Fail("cargo failed".into())
                },
            );
        }
        Err(e) => summary.record(name, start, Outcome::Fail(format!("{e:#}"))),
    }
}

fn installed_targets() -> Vec<String> {
    Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

/// `cargo xtask test`.
pub fn run(bless: bool, qemu_only: bool) -> Result<()> {
    let t0 = Instant::now();
    let mut s = Summary::default();

    let start = Instant::now();
    match ensure_packages() {
        Ok(()) => s.record("debian packages", start, Outcome::Pass),
        Err(e) => {
            s.record("debian packages", start, Outcome::Fail(format!("{e:#}")));
            return finish(&s, t0);
        }
    }

    if !qemu_only {
        host_steps(&mut s);
    }

    let start = Instant::now();
    println!("\nxtask: == firmware images");
    match image::build("all", &image::Trust::DEVELOPMENT).and_then(|imgs| image::print_sizes(&imgs))
    {
        Ok(_) => s.record("firmware images", start, Outcome::Pass),
        Err(e) => {
            s.record("firmware images", start, Outcome::Fail(format!("{e:#}")));
            return finish(&s, t0);
        }
    }

    let start = Instant::now();
    match qemu_tests::assets::prepare(&qemu_tests::paths::vm_dir()) {
        Ok(a) => s.record(
            &format!("vm assets ({})", a.kernel_release),
            start,
            Outcome::Pass,
        ),
        Err(e) => s.record("vm assets", start, Outcome::Fail(e.to_string())),
    }

    // The node and run suites run `cargo xtask boards` (this binary) with the
    // integration example and with `host-planner run` next to it; the test VM runs
    // qemu-tests' vcan bridge, and the boards on the host load can-preload (a cdylib,
    // hence `--lib`). Built as the host tests build (the whole workspace's bins,
    // examples and tests: the same units with the same features, dev-dependencies
    // included), so after the host tests nothing is built again; a narrower selection
    // resolves other features and rebuilt clarabel, the planner and host-planner
    // (53-72 s in clean-clone runs).
    cargo_step(
        &mut s,
        "host tools for the QEMU suites",
        &[
            "build",
            "--workspace",
            "--exclude",
            "board-qemu",
            "--lib",
            "--bins",
            "--examples",
            "--tests",
        ],
        &[],
        false,
    );
    let mut envs = vec![("QEMU_TESTS", "1")];
    if bless {
        envs.push(("QEMU_TESTS_BLESS", "1"));
    }
    for suite in QEMU_SUITES {
        let name = format!("qemu {}", suite.name);
        cargo_step(
            &mut s,
            &name,
            &[
                "test",
                "-p",
                "qemu-tests",
                "--test",
                suite.name,
                "--",
                "--test-threads=1",
                "--nocapture",
            ],
            &envs,
            true,
        );
        if let Some(step) = s.steps.last_mut() {
            step.budget = Some(Duration::from_secs(suite.budget_s));
        }
    }
    finish(&s, t0)
}

/// The steps before the images: host tests, board-qemu's unit tests, the no_std
/// builds (and on the bare-metal target when it is installed).
fn host_steps(s: &mut Summary) {
    cargo_step(
        s,
        "host tests",
        &["test", "--workspace", "--exclude", "board-qemu"],
        &[],
        true,
    );
    // The host tests built it and passed it without a browser; counted there. The
    // same package selection as theirs resolves the same features: nothing is rebuilt
    // (`-p host-planner` rebuilt the planner and host-planner, 60 s).
    cargo_step(
        s,
        "browser test: report.html in headless Chromium",
        &[
            "test",
            "--workspace",
            "--exclude",
            "board-qemu",
            "--test",
            "report_browser",
            "--",
            "--nocapture",
        ],
        &[("BROWSER_TESTS", "1")],
        false,
    );
    cargo_step(
        s,
        "board-qemu unit tests",
        &["test", "-p", "board-qemu", "--lib"],
        &[],
        true,
    );
    for krate in NO_STD_CRATES {
        cargo_step(
            s,
            &format!("no_std {krate}"),
            &["build", "-p", krate, "--no-default-features"],
            &[],
            false,
        );
    }
    if installed_targets().iter().any(|t| t == BARE_METAL_TARGET) {
        for krate in NO_STD_CRATES {
            cargo_step(
                s,
                &format!("no_std {krate} ({BARE_METAL_TARGET})"),
                &[
                    "build",
                    "-p",
                    krate,
                    "--no-default-features",
                    "--target",
                    BARE_METAL_TARGET,
                ],
                &[],
                false,
            );
        }
    } else {
        let start = Instant::now();
        s.record(
            &format!("no_std on {BARE_METAL_TARGET}"),
            start,
            Outcome::Skip(format!(
                "target not installed (rustup target add {BARE_METAL_TARGET})"
            )),
        );
    }
}

fn finish(s: &Summary, t0: Instant) -> Result<()> {
    println!(
        "\nxtask test summary ({:.0} s):",
        t0.elapsed().as_secs_f64()
    );
    let mut failed_steps = 0;
    let mut over_budget = Vec::new();
    for st in &s.steps {
        let (tag, note) = match &st.outcome {
            Outcome::Pass => ("ok  ", String::new()),
            Outcome::Fail(e) => {
                failed_steps += 1;
                ("FAIL", format!(" - {}", e.lines().next().unwrap_or("")))
            }
            Outcome::Skip(w) => ("skip", format!(" - {w}")),
        };
        let budget = match st.budget {
            Some(b) if st.wall > b => {
                over_budget.push(format!(
                    "{} took {:.0} s, over its budget of {} s",
                    st.name,
                    st.wall.as_secs_f64(),
                    b.as_secs()
                ));
                format!("  (budget {} s: OVER)", b.as_secs())
            }
            Some(b) => format!("  (budget {} s)", b.as_secs()),
            None => String::new(),
        };
        println!(
            "  [{tag}] {:<48} {:>6.1} s{note}{budget}",
            st.name,
            st.wall.as_secs_f64()
        );
    }
    for w in &over_budget {
        println!("xtask test: warning: {w}");
    }
    println!(
        "xtask test: {} passed, {} failed ({} steps, {} failed)",
        s.tests_passed,
        s.tests_failed,
        s.steps.len(),
        failed_steps
    );
    if failed_steps > 0 || s.tests_failed > 0 {
        bail!("xtask test failed");
    }
    Ok(())
}

/// `cargo xtask figures`.
pub fn figures() -> Result<()> {
    let imgs = image::build("all", &image::Trust::DEVELOPMENT)?;
    let sizes = image::print_sizes(&imgs)?;
    let mut cmd = cargo();
    cmd.args([
        "test",
        "-p",
        "qemu-tests",
        "--test",
        "figures",
        "--",
        "--nocapture",
        "--test-threads=1",
    ])
    .env("QEMU_TESTS", "1")
    .env("QEMU_TESTS_FIGURES", "1");
    let (ok, out) = run_tee(&mut cmd)?;
    if !ok {
        bail!("figures run failed");
    }
    println!("\n| figure | value | unit |\n|---|---:|---|");
    for (name, file, s) in &sizes {
        println!(
            "| image {name}: text / data / bss | {} / {} / {} | bytes |",
            s.text, s.data, s.bss
        );
        println!("| image {name}: ELF file | {file} | bytes |");
    }
    for line in out.lines() {
        if let Some(rest) = line.find("FIGURE|").map(|i| &line[i + "FIGURE|".len()..]) {
            let parts: Vec<&str> = rest.split('|').collect();
            if let [name, value, unit] = parts[..] {
                let v: f64 = value.parse().unwrap_or(f64::NAN);
                let shown = if v.abs() >= 100.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                };
                println!("| {name} | {shown} | {unit} |");
            }
        }
    }
    println!("\n(measured with `cargo xtask figures`, QEMU TCG, Linux VM on this host)");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::QEMU_SUITES;

    /// Every test binary of qemu-tests runs in the test command, and only those: a new
    /// suite left out of `QEMU_SUITES` would silently never run.
    #[test]
    fn the_qemu_suites_are_the_test_binaries_of_qemu_tests() {
        let manifest = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../qemu-tests/Cargo.toml"),
        )
        .expect("qemu-tests/Cargo.toml");
        let mut declared: Vec<&str> = manifest
            .split("[[test]]")
            .skip(1)
            .filter_map(|section| {
                let line = section
                    .lines()
                    .find(|l| l.trim_start().starts_with("name"))?;
                line.split('"').nth(1)
            })
            .collect();
        let mut run: Vec<&str> = QEMU_SUITES.iter().map(|s| s.name).collect();
        declared.sort_unstable();
        run.sort_unstable();
        assert_eq!(declared, run);
    }
}
