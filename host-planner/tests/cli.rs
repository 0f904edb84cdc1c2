//! The command line as a user meets it: the built binary run with real arguments and
//! stdin, its output, its error messages and exit statuses.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn host_planner(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_host-planner"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("stdin written");
    child.wait_with_output().expect("the binary ends")
}

fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8(out.stdout.clone())
        .expect("utf-8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("host-planner-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn forces_answers_json_lines_and_names_bad_lines() {
    let input = concat!(
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5},{"p":[-0.03,0,0],"n":[1,0,0],"t1":[0,1,0],"mu":0.5}],"wrench":[0,-1,0,0,0,0],"friction":"pyramid4"}"#,
        "\n\nnot json\n",
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5}],"wrench":[0,0,-1,0,0,0],"friction":"cone"}"#,
        "\n",
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5}],"wrench":[0,0,-1,0,0,0],"friction":"pyramid9"}"#,
        "\n",
    );
    let out = host_planner(&["forces"], input);
    assert!(out.status.success(), "{}", stderr(&out));
    let lines = json_lines(&out);
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["status"], "optimal");
    // Two opposing contacts hold a 1 N load by friction alone: mu 0.5 needs 1 N each.
    assert!((lines[0]["sum_fn"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(lines[0]["f"].as_array().unwrap().len(), 2);
    assert!(lines[1]["error"].as_str().unwrap().starts_with("line 3:"));
    assert_eq!(lines[2]["status"], "infeasible");
    assert!(lines[3]["error"].as_str().unwrap().starts_with("line 5:"));
}

#[test]
fn kin_puma_fk_then_ik_round_trips_through_the_binary() {
    let q = [0.3, 0.4, -0.9, 0.5, 0.7, -0.4];
    let fk = host_planner(&["kin", "puma", "fk"], &format!("{{\"q\":{q:?}}}\n"));
    assert!(fk.status.success(), "{}", stderr(&fk));
    let t = &json_lines(&fk)[0]["T"];
    let ik = host_planner(&["kin", "puma", "ik"], &format!("{{\"T\":{t}}}\n"));
    let sols = json_lines(&ik)[0]["solutions"].as_array().unwrap().clone();
    assert!(
        sols.iter()
            .any(|s| (0..6).all(|i| (s[i].as_f64().unwrap() - q[i]).abs() < 1e-9)),
        "{sols:?}"
    );
}

#[test]
fn kin_rejects_an_operation_of_the_other_model() {
    let out = host_planner(&["kin", "puma", "tension"], "");
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("'tension'") && err.contains("fk, ik, rne"),
        "{err}"
    );
}

#[test]
fn plan_errors_name_the_file_and_fail() {
    let dir = temp_dir("plan");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\n[object]\nshape = 3\n").unwrap();
    let out = host_planner(&["plan", bad.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.starts_with("host-planner plan: ") && err.contains("bad.toml:3:9: object.shape"),
        "{err}"
    );
    let out = host_planner(&["plan", "x.toml", "--algorithm", "annealing"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("accelerated-sa"), "{}", stderr(&out));
}

#[test]
fn run_refuses_bad_fault_injection_before_anything_runs() {
    let dir = temp_dir("run");
    let plan = dir.join("demo.plan");
    std::fs::copy(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/plans/sphere-rotate.plan"
        ),
        &plan,
    )
    .unwrap();
    for (args, says) in [
        (vec!["--kill", "zz"], "expected NODE@SECONDS"),
        (vec!["--kill", "0x80@1"], "node id must be 1..=127"),
        (vec!["--host-stall", "1.0"], "expected AT,SECONDS"),
        (vec!["--fault-rate", "0.7"], "must be in [0, 0.5)"),
        (vec!["--time-scale", "0"], "at least 1"),
        (
            vec!["--time-scale", "18446744073709551615"],
            "at most 10000",
        ),
        (
            vec!["--stop-at", "NaN"],
            "--stop-at NaN: must be a plan time",
        ),
        (vec!["--stop-at=-1"], "--stop-at -1: must be a plan time"),
        (vec!["--from", "9"], "--from 9: "),
    ] {
        let mut all = vec!["run", plan.to_str().unwrap()];
        all.extend(&args);
        let out = host_planner(&all, "");
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = stderr(&out);
        assert!(
            err.starts_with("host-planner run: ") && err.contains(says),
            "{args:?}: {err}"
        );
    }
    assert!(
        !dir.join("demo.plan.run").exists(),
        "no report for a refused run"
    );
}

#[test]
fn upload_refuses_a_file_that_is_not_a_plan() {
    let dir = temp_dir("upload");
    let not_plan = dir.join("scene.toml");
    std::fs::write(&not_plan, "name = \"x\"\n").unwrap();
    let out = host_planner(&["upload", not_plan.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("is not a valid plan"),
        "{}",
        stderr(&out)
    );
}

/// A plan file outside the joint limits (1e30 rad from step 12 on) is refused by
/// `upload` and `run` before anything is sent, naming board, step and joint.
#[test]
fn upload_and_run_refuse_a_plan_outside_the_joint_limits() {
    let dir = temp_dir("limits");
    let demo = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/plans/sphere-rotate.plan"
    ))
    .unwrap();
    let mut plan = protocol::plan::Plan::decode(&demo).unwrap();
    for s in &mut plan.steps[12..] {
        s.arm_joints_rad[2] = 1e30;
    }
    let bad = dir.join("bad.plan");
    std::fs::write(&bad, plan.encode().unwrap()).unwrap();
    for command in ["upload", "run"] {
        let out = host_planner(&[command, bad.to_str().unwrap()], "");
        assert_eq!(out.status.code(), Some(1), "{command}");
        let err = stderr(&out);
        assert!(
            err.contains("board 0x11: its part is outside the joint limits, nothing was sent: step 12: arm joint 3: position 1.000e30 rad is above"),
            "{command}: {err}"
        );
    }
    assert!(
        !dir.join("bad.plan.run").exists(),
        "no report for a refused run"
    );
}

/// A scene whose straight path a wall blocks is planned over the wall and executed in
/// process by the simulated boards to the end, without a fault.
#[test]
fn the_wall_scene_plans_and_runs_to_the_end() {
    let dir = temp_dir("wall");
    let plan = dir.join("wall.plan");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/sphere-over-wall.toml"
    );
    let out = host_planner(&["plan", scene, "-o", plan.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let out = host_planner(&["run", plan.to_str().unwrap()], "");
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let summary = std::fs::read_to_string(dir.join("wall.plan.run/summary.md")).unwrap();
    assert!(summary.contains("Outcome: **completed**"), "{summary}");
    assert_eq!(
        summary.matches("| Armed > Running > Done | ").count(),
        3,
        "{summary}"
    );
    assert_eq!(summary.matches(" | none | no | ").count(), 3, "{summary}");
}

#[test]
fn plan_with_the_palm_realised_writes_a_plan_that_differs_from_following_the_object() {
    let dir = temp_dir("palm");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/sphere-rotate.toml"
    );
    let plan = |palm: &str| {
        let out_path = dir.join(format!("{palm}.plan"));
        let out = host_planner(
            &[
                "plan",
                scene,
                "-o",
                out_path.to_str().unwrap(),
                "--palm",
                palm,
            ],
            "",
        );
        assert!(out.status.success(), "{palm}: {}", stderr(&out));
        std::fs::read(out_path).expect("the plan file")
    };
    let (follow, coordinated) = (plan("follow-object"), plan("coordinated"));
    // Same steps and timing, different arm and finger joints.
    assert_eq!(follow.len(), coordinated.len());
    assert_ne!(follow, coordinated);
    // Without --palm the scene's mode applies: coordinated when the file names none.
    let default_path = dir.join("default.plan");
    let out = host_planner(&["plan", scene, "-o", default_path.to_str().unwrap()], "");
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        std::fs::read(default_path).expect("the plan file"),
        coordinated
    );
    let out = host_planner(&["plan", scene, "--palm", "floating"], "");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("coordinated, follow-object, fixed"),
        "{}",
        stderr(&out)
    );
}
