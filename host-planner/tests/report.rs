//! `host-planner plan` then `host-planner report` on every example scene, as a user runs
//! them: the 3-D views, one motion sequence per segment and a self-contained
//! `report.html` whose player has a frame per shown plan step; the output names the
//! files and says what the plan does in words.

mod common;

use std::path::{Path, PathBuf};

use common::host_planner_ok;

fn scenes() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("examples/scenes")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    scenes.sort();
    scenes
}

/// The `"segments": N` of a plan's diagnostics.
fn segments_in_diagnostics(diag: &Path) -> usize {
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(diag).expect("diagnostics")).expect("JSON");
    v["segments"].as_array().expect("segments").len()
}

/// Frame `k` of the page's player.
fn frame(html: &str, k: usize) -> &str {
    let start = html
        .find(&format!("id=\"frame-{k}\""))
        .unwrap_or_else(|| panic!("frame {k}"));
    let rest = &html[start..];
    let rest = &rest[rest.find('>').map_or(0, |i| i + 1)..];
    &rest[..rest.find("</div>").unwrap_or(rest.len())]
}

/// An SVG without its texts (the captions name the time).
fn drawing(svg: &str) -> String {
    let mut out = String::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        out.push_str(&rest[..i]);
        rest = rest[i..].find("</text>").map_or("", |j| &rest[i + j + 7..]);
    }
    out.push_str(rest);
    out
}

#[test]
fn every_example_scene_gets_3d_views_sequences_and_a_self_contained_page() {
    let dir = std::env::temp_dir().join(format!("host-planner-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scenes = scenes();
    assert!(scenes.len() >= 10, "{scenes:?}");
    for scene in &scenes {
        let name = scene
            .file_stem()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        let plan = dir.join(format!("{name}.plan"));
        let plan_s = plan.to_str().expect("utf-8 path");
        host_planner_ok(&["plan", scene.to_str().expect("utf-8 path"), "-o", plan_s]);
        let out = host_planner_ok(&["report", plan_s]);
        let report = dir.join(format!("{name}.plan.report"));
        assert!(!out.contains("ReportFiles"), "{out}");
        assert!(out.contains(&format!("{name}: ")), "names the scene: {out}");
        assert!(out.contains("report.html"), "{out}");
        for view in ["view-workcell", "view-hand-side", "view-hand-top"] {
            let svg = std::fs::read_to_string(report.join(format!("{view}.svg")))
                .unwrap_or_else(|e| panic!("{name} {view}: {e}"));
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
            assert!(
                svg.matches("<polygon").count() > 100,
                "{name} {view}: meshes"
            );
            assert!(out.contains(&format!("{view}.svg")), "{out}");
        }
        let segments = segments_in_diagnostics(&dir.join(format!("{name}.plan.diag.json")));
        for s in 1..=segments {
            let svg = std::fs::read_to_string(report.join(format!("sequence-seg{s}.svg")))
                .unwrap_or_else(|e| panic!("{name} segment {s}: {e}"));
            assert!(
                svg.contains(&format!("segment {s} of {segments}")),
                "{name}"
            );
        }
        assert!(
            !report
                .join(format!("sequence-seg{}.svg", segments + 1))
                .exists()
        );

        let html = std::fs::read_to_string(report.join("report.html")).expect("report.html");
        for id in [
            "player",
            "slider",
            "play",
            "frame-label",
            "frame-0",
            "frame-1",
        ] {
            assert!(html.contains(&format!("id=\"{id}\"")), "{name}: #{id}");
        }
        // Self-contained: nothing is fetched (the only URLs are SVG namespaces).
        for fetch in [" src=", " href=", "<link", "@import", "url("] {
            assert!(!html.contains(fetch), "{name}: {fetch} in report.html");
        }
        let frames = html.matches("class=\"frame\"").count();
        let last = html
            .split("id=\"slider\"")
            .nth(1)
            .and_then(|s| s.split("max=\"").nth(1))
            .and_then(|s| s.split('"').next())
            .and_then(|s| s.parse::<usize>().ok())
            .expect("the slider's max");
        assert_eq!(last + 1, frames, "{name}: the slider spans the frames");
        assert_ne!(
            drawing(frame(&html, 0)),
            drawing(frame(&html, last)),
            "{name}: the first and the last frame draw the same"
        );
        assert_eq!(
            html.matches("<figure id=\"sequence-").count(),
            segments,
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
