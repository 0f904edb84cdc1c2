//! The `forces` command's JSON-lines engine: answers, errors naming the line.

#[test]
fn forces_command_json_lines() {
    let input = concat!(
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5},{"p":[-0.03,0,0],"n":[1,0,0],"t1":[0,1,0],"mu":0.5}],"wrench":[0,-1,0,0,0,0],"friction":"pyramid4"}"#,
        "\n\nnot json\n",
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5}],"wrench":[0,0,-1,0,0,0],"friction":"cone"}"#,
        "\n",
        r#"{"contacts":[{"p":[0.03,0,0],"n":[-1,0,0],"mu":0.5}],"wrench":[0,0,-1,0,0,0],"friction":"pyramid9"}"#,
        "\n",
    );
    let mut out = Vec::new();
    host_planner::mechanics_cli::run_forces(input.as_bytes(), &mut out).unwrap();
    let lines: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["status"], "optimal");
    assert!((lines[0]["sum_fn"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(lines[0]["f"].as_array().unwrap().len(), 2);
    assert!(lines[1]["error"].as_str().unwrap().starts_with("line 3:"));
    assert_eq!(lines[2]["status"], "infeasible");
    assert!(lines[3]["error"].as_str().unwrap().starts_with("line 5:"));
}
