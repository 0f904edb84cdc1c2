//! Deterministic `selftest` image under `-icount shift=0,sleep=off`, compared with
//! `golden/selftest.txt`. `QEMU_TESTS_BLESS=1` (or `cargo xtask test --bless`) rewrites it.
//! Needs no CAN, so it runs on the host QEMU directly.

use qemu_tests::{paths, proc::GroupChild};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn selftest_matches_golden() {
    if !qemu_tests::suite::enabled() {
        println!("qemu-tests: skipped (set QEMU_TESTS=1 or run `cargo xtask test`)");
        return;
    }
    let image = paths::image("selftest");
    assert!(
        image.exists(),
        "{} missing: run `cargo xtask image all`",
        image.display()
    );
    let dir = std::env::temp_dir().join(format!("qemu-tests-selftest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let mut runs = Vec::new();
    for i in 0..2 {
        let log = dir.join(format!("serial-{i}.txt"));
        let mut cmd = Command::new("qemu-system-x86_64");
        cmd.args([
            "-accel",
            "tcg",
            "-icount",
            "shift=0,sleep=off",
            "-m",
            "32",
            "-nodefaults",
        ])
        .args(["-display", "none", "-monitor", "none", "-no-reboot"])
        .arg("-serial")
        .arg(format!("file:{}", log.display()))
        .args([
            "-device",
            "isa-debug-exit,iobase=0xf4,iosize=0x04",
            "-kernel",
        ])
        .arg(&image)
        .stdin(Stdio::null());
        let mut child = GroupChild::spawn("selftest", &mut cmd).expect("spawn qemu");
        let st = child
            .wait_timeout(Duration::from_secs(60))
            .expect("selftest finished");
        let out = std::fs::read_to_string(&log)
            .unwrap_or_default()
            .replace('\r', "");
        assert_eq!(
            st.code(),
            Some(1),
            "selftest exit status (1 = exit(0)); serial:\n{out}"
        );
        runs.push(out);
    }
    assert_eq!(runs[0], runs[1], "two -icount runs differ");
    let golden = paths::golden_dir().join("selftest.txt");
    if std::env::var("QEMU_TESTS_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&golden, &runs[0]).expect("write golden");
        println!("blessed {}", golden.display());
        return;
    }
    let want = std::fs::read_to_string(&golden).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (create it with QEMU_TESTS_BLESS=1)",
            golden.display()
        )
    });
    assert_eq!(
        runs[0],
        want,
        "selftest output differs from {} (bless with QEMU_TESTS_BLESS=1)",
        golden.display()
    );
}
