//! The built binary against bad input, table driven: scene files, plan files, keys,
//! logs, JSON lines and command-line options. Every case must end with its exit
//! status (1 for a refused input, 2 for a command line clap refuses, 0 where the
//! command answers per line), no panic, one line naming the problem (clap's own
//! usage text aside) and no output file left behind.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const SCENE: &str = include_str!("../../examples/scenes/sphere-rotate.toml");
const PLAN: &[u8] = include_bytes!("../../examples/plans/sphere-rotate.plan");

fn host_planner(args: &[&str], stdin: &[u8], cwd: &Path) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_host-planner"))
        .args(args)
        .current_dir(cwd)
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    // The command may exit before it reads its input (a refused option).
    let _ = child.stdin.take().expect("stdin").write_all(stdin);
    child.wait_with_output().expect("the binary ends")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-planner-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The files in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("listing")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// One refused input: what must hold of the run.
struct Case {
    name: String,
    args: Vec<String>,
    stdin: Vec<u8>,
    /// Files written into the case's directory before the run.
    files: Vec<(String, Vec<u8>)>,
    code: i32,
    /// Text the error line must contain (our errors), or clap's usage error.
    says: String,
}

impl Case {
    fn new(name: impl Into<String>, args: &[&str], code: i32, says: &str) -> Self {
        Case {
            name: name.into(),
            args: args.iter().map(|a| a.to_string()).collect(),
            stdin: Vec::new(),
            files: Vec::new(),
            code,
            says: says.into(),
        }
    }

    fn file(mut self, name: &str, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((name.into(), bytes.into()));
        self
    }

    fn stdin(mut self, bytes: impl Into<Vec<u8>>) -> Self {
        self.stdin = bytes.into();
        self
    }
}

/// Runs every case in a directory of its own; returns the failures.
fn check(cases: &[Case]) -> Vec<String> {
    let root = scratch("cases");
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let dir = root.join(format!("{i:03}"));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, bytes) in &case.files {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        let before = listing(&dir);
        let args: Vec<&str> = case.args.iter().map(String::as_str).collect();
        let out = host_planner(&args, &case.stdin, &dir);
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        // The development key notice is a warning line of its own.
        let lines: Vec<&str> = lines
            .into_iter()
            .filter(|l| !l.contains("the development key"))
            .collect();
        let mut wrong = Vec::new();
        if out.status.code() != Some(case.code) {
            wrong.push(format!(
                "exit {:?}, wanted {}",
                out.status.code(),
                case.code
            ));
        }
        if err.contains("panicked") {
            wrong.push("panicked".into());
        }
        match case.code {
            2 if !err.starts_with("error: ") => wrong.push("not a usage error".into()),
            1 => {
                let cmd = format!("host-planner {}: ", case.args[0]);
                if lines.len() != 1 || !lines[0].starts_with(&cmd) {
                    wrong.push(format!("not one `{cmd}...` line"));
                }
            }
            _ => {}
        }
        let all = format!("{err}{}", String::from_utf8_lossy(&out.stdout));
        if !all.contains(&case.says) {
            wrong.push(format!("does not say {:?}", case.says));
        }
        let after = listing(&dir);
        if after != before {
            wrong.push(format!("left files: {before:?} -> {after:?}"));
        }
        if !wrong.is_empty() {
            failures.push(format!(
                "{}: {}\n    stderr: {}",
                case.name,
                wrong.join("; "),
                err.trim()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    failures
}

/// The example scene with the first `from` replaced by `to`.
fn scene_with(from: &str, to: &str) -> String {
    assert!(SCENE.contains(from), "the example scene has {from:?}");
    SCENE.replacen(from, to, 1)
}

/// `plan` of a scene that fails validation at `field`.
fn scene_case(name: &str, text: impl Into<Vec<u8>>, field: &str) -> Case {
    Case::new(
        format!("scene {name}"),
        &["plan", "s.toml", "-o", "out.plan"],
        1,
        field,
    )
    .file("s.toml", text)
}

fn scene_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    let values = ["nan", "inf", "-1.0", "0.0", "1e300", "\"x\"", "[]"];
    for v in values {
        cases.push(scene_case(
            &format!("mass {v}"),
            scene_with("mass_kg = 0.1", &format!("mass_kg = {v}")),
            "object.mass_kg",
        ));
        cases.push(scene_case(
            &format!("radius {v}"),
            scene_with("radius_m = 0.03", &format!("radius_m = {v}")),
            "object.shape",
        ));
        cases.push(scene_case(
            &format!("friction {v}"),
            scene_with("finger_object = 0.6", &format!("finger_object = {v}")),
            "friction",
        ));
    }
    let vectors = [
        "[nan, 0.0, 0.0]",
        "[1e300, 0.0, 0.0]",
        "[0.0, 0.0]",
        "\"x\"",
        "[11.0, 0.0, 0.0]",
    ];
    let poses = [
        (
            "object.pose",
            "position_m = [0.5, 0.1, 0.42], rpy_deg = [0.0, 0.0, 0.0] }",
        ),
        (
            "object.goal",
            "position_m = [0.5, 0.1, 0.42], rpy_deg = [0.0, 0.0, 30.0] }",
        ),
        (
            "hand.palm",
            "position_m = [0.5, 0.1, 0.5], rpy_deg = [180.0, 0.0, 0.0] }",
        ),
        ("arm.base", "base = { position_m = [0.0, 0.0, 0.0]"),
        ("world.table", "position_m = [0.5, 0.1, 0.2]"),
    ];
    for (field, text) in poses {
        for v in vectors {
            let bad = text.replacen(
                &text[text.find('[').unwrap()..=text.find(']').unwrap()],
                v,
                1,
            );
            cases.push(scene_case(
                &format!("{field} position {v}"),
                scene_with(text, &bad),
                field,
            ));
        }
    }
    for v in ["[1e9, 0.0, 0.0]", "[nan, 0.0, 0.0]"] {
        cases.push(scene_case(
            &format!("goal angle {v}"),
            scene_with("rpy_deg = [0.0, 0.0, 30.0]", &format!("rpy_deg = {v}")),
            "object.goal",
        ));
    }
    for v in vectors {
        cases.push(scene_case(
            &format!("contact point {v}"),
            scene_with(
                "point_m = [0.028191, 0.0, -0.010261]",
                &format!("point_m = {v}"),
            ),
            "grasp.contacts[0].point_m",
        ));
    }
    for v in ["[0.0, 0.0, 1e300]", "[nan, 0.0, -9.81]"] {
        cases.push(scene_case(
            &format!("gravity {v}"),
            scene_with(
                "gravity_m_s2 = [0.0, 0.0, -9.81]",
                &format!("gravity_m_s2 = {v}"),
            ),
            "world.gravity_m_s2",
        ));
    }
    for v in ["[1e300, 0.3]", "[0.0, 0.3]", "[-1.0, 0.3]", "[0.3]"] {
        cases.push(scene_case(
            &format!("table size {v}"),
            scene_with(
                "half_extents_m = [0.3, 0.3]",
                &format!("half_extents_m = {v}"),
            ),
            "world.table",
        ));
    }
    for (name, from, to, field) in [
        (
            "finger 7",
            "finger = 0",
            "finger = 7",
            "grasp.contacts[0].finger",
        ),
        (
            "finger -1",
            "finger = 0",
            "finger = -1",
            "grasp.contacts[0].finger",
        ),
        (
            "finger twice",
            "finger = 1",
            "finger = 0",
            "grasp.contacts[1].finger",
        ),
        (
            "shape cube",
            "type = \"sphere\"",
            "type = \"cube\"",
            "object.shape.type",
        ),
        ("no mass", "mass_kg = 0.1\n", "", "mass_kg"),
        ("no goal", "goal = {", "goal_typo = {", "goal"),
        ("unknown key", "mass_kg = 0.1", "mass_g = 100.0", "mass_g"),
        (
            "slide 1e300",
            "slide_m = [0.01, 0.01, 0.01]",
            "slide_m = [1e300, 0.01, 0.01]",
            "hand",
        ),
        (
            "duplicate key",
            "mass_kg = 0.1",
            "mass_kg = 0.1\nmass_kg = 0.2",
            "mass_kg",
        ),
    ] {
        cases.push(scene_case(name, scene_with(from, to), field));
    }
    cases.push(scene_case("empty file", "", "missing field"));
    cases.push(scene_case("binary", vec![0u8, 0xFF, 0xFE, 0x80], "s.toml"));
    cases.push(scene_case(
        "half a file",
        &SCENE[..SCENE.len() / 2],
        "s.toml",
    ));
    cases.push(scene_case("not toml", "this is not a scene", "s.toml"));
    cases.push(Case::new(
        "scene missing",
        &["plan", "none.toml"],
        1,
        "none.toml",
    ));
    cases.push(Case::new(
        "scene is a directory",
        &["plan", "."],
        1,
        "cannot read",
    ));
    cases
}

fn plan_file_cases() -> Vec<Case> {
    let truncated = PLAN[..PLAN.len() / 2].to_vec();
    let mut flipped = PLAN.to_vec();
    flipped[0] ^= 0xFF;
    let bad_plans: [(&str, Vec<u8>); 5] = [
        ("empty", Vec::new()),
        ("truncated", truncated),
        ("bad magic", flipped),
        ("a scene", SCENE.as_bytes().to_vec()),
        (
            "random",
            (0..3000u32)
                .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
                .collect(),
        ),
    ];
    let mut cases = Vec::new();
    for (name, bytes) in &bad_plans {
        for cmd in ["report", "upload", "run"] {
            cases.push(
                Case::new(
                    format!("{cmd} of a plan file: {name}"),
                    &[cmd, "p.plan"],
                    1,
                    "p.plan",
                )
                .file("p.plan", bytes.clone()),
            );
        }
    }
    for cmd in ["report", "upload", "run"] {
        cases.push(Case::new(
            format!("{cmd} of a missing plan"),
            &[cmd, "none.plan"],
            1,
            "none.plan",
        ));
        cases.push(Case::new(
            format!("{cmd} of a directory"),
            &[cmd, "."],
            1,
            "Is a directory",
        ));
    }
    // A valid plan with bad diagnostics: the report names them and writes nothing.
    for (name, diag) in [
        ("missing", None),
        ("empty", Some(Vec::new())),
        ("not json", Some(b"not json".to_vec())),
        ("non-UTF-8", Some(vec![0xFF, 0xFE])),
        ("wrong shape", Some(br#"{"scene": 3}"#.to_vec())),
    ] {
        let mut case = Case::new(
            format!("report with diagnostics {name}"),
            &["report", "p.plan"],
            1,
            "p.plan.diag.json",
        )
        .file("p.plan", PLAN);
        if let Some(d) = diag {
            case = case.file("p.plan.diag.json", d);
        }
        cases.push(case);
    }
    cases
}

fn key_and_option_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for (name, key) in [
        ("short", b"abcd".to_vec()),
        ("zero seed", vec![b'0'; 64]),
        ("not hex", vec![b'z'; 64]),
        ("non-UTF-8", vec![0xFF; 64]),
        ("empty", Vec::new()),
    ] {
        for cmd in ["upload", "run"] {
            cases.push(
                Case::new(
                    format!("{cmd} --key {name}"),
                    &[cmd, "p.plan", "--key", "k.hex"],
                    1,
                    "signing key k.hex",
                )
                .file("p.plan", PLAN)
                .file("k.hex", key.clone()),
            );
        }
    }
    cases.push(
        Case::new(
            "upload --key missing",
            &["upload", "p.plan", "--key", "none.hex"],
            1,
            "none.hex",
        )
        .file("p.plan", PLAN),
    );
    for cmd in ["upload", "run"] {
        let no_key: &[&str] = &[cmd, "p.plan", "--iface", "vcan0"];
        cases.push(
            Case::new(
                format!("{cmd} --iface without a key"),
                no_key,
                1,
                "--key FILE, or --dev-key",
            )
            .file("p.plan", PLAN),
        );
        let both: &[&str] = &[cmd, "p.plan", "--key", "k", "--dev-key"];
        cases.push(
            Case::new(
                format!("{cmd} --key with --dev-key"),
                both,
                2,
                "cannot be used with",
            )
            .file("p.plan", PLAN),
        );
    }
    let flash_no_key: &[&str] = &[
        "flash", "--node", "0x11", "--wrap", "1.0.0", "p.plan", "--iface", "vcan0",
    ];
    cases.push(
        Case::new(
            "flash --iface without a key",
            flash_no_key,
            1,
            "--key FILE, or --dev-key",
        )
        .file("p.plan", PLAN),
    );
    // A damaged record of sealed counters is named and left as it was.
    for (cmd, extra) in [
        ("upload", &["p.plan"][..]),
        ("run", &["p.plan"][..]),
        (
            "flash",
            &["--node", "0x11", "--wrap", "1.0.0", "p.plan"][..],
        ),
    ] {
        for (what, text) in [
            ("truncated", &b"{\"counters\": ["[..]),
            (
                "a bad target",
                &br#"{"counters":[{"key":"d75a9801","node":17,"target":"x","counter":1}]}"#[..],
            ),
        ] {
            let mut args = vec![cmd];
            args.extend_from_slice(extra);
            args.extend_from_slice(&["--iface", "vcan0", "--dev-key", "--counters", "c.json"]);
            cases.push(
                Case::new(
                    format!("{cmd} --counters {what}"),
                    &args,
                    1,
                    "counter record c.json",
                )
                .file("p.plan", PLAN)
                .file("c.json", text),
            );
        }
    }
    let run_options: [(&[&str], i32, &str); 18] = [
        (&["--time-scale", "0"], 1, "--time-scale"),
        (&["--time-scale", "18446744073709551615"], 1, "--time-scale"),
        (&["--time-scale", "x"], 2, "--time-scale"),
        (&["--stop-at", "NaN"], 1, "--stop-at"),
        (&["--stop-at", "inf"], 1, "--stop-at"),
        (&["--from", "NaN"], 1, "--from"),
        (&["--from", "5"], 1, "--from"),
        (&["--fault-rate", "2"], 1, "--fault-rate"),
        (&["--fault-rate", "NaN"], 1, "--fault-rate"),
        (&["--kill", "x"], 1, "--kill"),
        (&["--kill", "0x99@1"], 1, "--kill"),
        (&["--kill", "0x11@NaN"], 1, "--kill"),
        (&["--kill", "0x13@1.0"], 1, "0x13"),
        (&["--host-stall", "1"], 1, "--host-stall"),
        (&["--host-stall", "1,NaN"], 1, "--host-stall"),
        (&["--host-stall", "a,b"], 1, "--host-stall"),
        (
            &["--kill", "0x12@1", "--iface", "vcan0"],
            1,
            "simulated system",
        ),
        (&["--bogus"], 2, "--bogus"),
    ];
    for (opts, code, says) in run_options {
        let mut args = vec!["run", "p.plan"];
        args.extend_from_slice(opts);
        cases.push(
            Case::new(format!("run {}", opts.join(" ")), &args, code, says).file("p.plan", PLAN),
        );
    }
    let other: [(&[&str], i32, &str); 16] = [
        (
            &["flash", "--node", "0", "p.plan"],
            2,
            "node ids are 1..=127",
        ),
        (
            &["flash", "--node", "200", "p.plan"],
            2,
            "node ids are 1..=127",
        ),
        (&["flash", "--node", "x", "p.plan"], 2, "--node"),
        (
            &["flash", "--node", "0x11", "p.plan"],
            1,
            "not a firmware image",
        ),
        (&["flash", "--node", "0x11", "none.bin"], 1, "none.bin"),
        (
            &["flash", "--node", "0x11", "--wrap", "1.2", "p.plan"],
            1,
            "--wrap",
        ),
        (
            &[
                "flash",
                "--node",
                "0x11",
                "--health-window-ms",
                "18446744073709551615",
                "p.plan",
            ],
            2,
            "--health-window-ms",
        ),
        (
            &[
                "flash",
                "--node",
                "0x11",
                "--boot-timeout-ms",
                "-1",
                "p.plan",
            ],
            2,
            "-1",
        ),
        (&["bench", "--seeds", "0"], 2, "--seeds"),
        (&["demo", "--chunk", "0"], 1, "chunk size"),
        (&["demo", "--chunk", "5000"], 1, "chunk size"),
        (&["demo", "--fault-rate", "1"], 1, "fault rate"),
        (&["demo", "--synthetic", "0"], 2, "--synthetic"),
        (&["demo", "--synthetic", "100000000"], 2, "--synthetic"),
        (&["monitor"], 2, "--iface"),
        (&["kin", "puma", "tension"], 2, "tension"),
    ];
    for (args, code, says) in other {
        cases.push(Case::new(args.join(" "), args, code, says).file("p.plan", PLAN));
    }
    cases
}

/// Commands that answer per input line: every bad line gets an error answer naming its
/// line, the good ones still their result, and the command succeeds.
fn per_line_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    let bad_lines: [(&str, &[u8]); 7] = [
        ("not json", b"not json"),
        ("open brace", b"{"),
        ("null", b"null"),
        ("array", b"[1, 2]"),
        ("non-UTF-8", &[0xFF, 0xFE, 0x7B]),
        ("huge number", b"{\"q\": [1e400, 0, 0, 0, 0, 0]}"),
        ("unknown field", b"{\"nope\": 1}"),
    ];
    for cmd in [
        &["forces"][..],
        &["kin", "puma", "fk"],
        &["kin", "puma", "ik"],
        &["kin", "finger", "fk"],
    ] {
        for (name, line) in bad_lines {
            let mut input = line.to_vec();
            input.push(b'\n');
            cases.push(
                Case::new(format!("{} line: {name}", cmd.join(" ")), cmd, 0, "line 1:")
                    .stdin(input),
            );
        }
    }
    // candump logs: bad lines are skipped and counted, the rest decoded.
    let bad_logs: [(&str, &[u8]); 7] = [
        ("not hex", b"(1.0) can0 123#ZZ\n"),
        ("no hash", b"(1.0) can0 123\n"),
        ("id too large", b"(1.0) can0 FFFFFFFFF#00\n"),
        ("nine bytes", b"(1.0) can0 123#000000000000000000\n"),
        ("non-UTF-8", &[0x28, 0xFF, 0x29, 0x0A]),
        ("multibyte", "(1.0) can0 123#\u{c4}\u{d6}\n".as_bytes()),
        ("bad time", b"(x) can0 123#00\n"),
    ];
    for (name, log) in bad_logs {
        cases.push(
            Case::new(
                format!("decode: {name}"),
                &["decode", "c.log"],
                0,
                "skipped",
            )
            .file("c.log", log),
        );
    }
    cases
}

#[test]
fn every_bad_input_gets_one_clear_line_and_leaves_nothing_behind() {
    let mut cases = scene_cases();
    cases.extend(plan_file_cases());
    cases.extend(key_and_option_cases());
    cases.extend(per_line_cases());
    println!("{} bad inputs", cases.len());
    assert!(cases.len() >= 100, "{}", cases.len());
    let failures = check(&cases);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
