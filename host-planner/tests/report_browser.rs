//! `report.html` in a real browser: headless Chromium, driven over WebDriver by
//! chromedriver (Debian packages `chromium` and `chromium-driver`), opens the page of a
//! planned example scene from disk. The page must render (a screenshot that is not
//! blank, with the object's colour in it), have its player's elements, show one frame
//! at a time, and show another frame with another picture when the slider is moved
//! (clicked, then the arrow key) or the player plays.
//!
//! Runs when `BROWSER_TESTS=1` (the test command sets it after installing the
//! packages); otherwise it says so and passes.

mod common;

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use common::host_planner_ok;
use serde_json::{Value, json};

/// The W3C WebDriver key of an element reference.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";
/// The WebDriver key code of the right arrow key.
const ARROW_RIGHT: &str = "\u{E014}";

/// A chromedriver process on a free loopback port, killed on drop.
struct Driver {
    child: Child,
    base: String,
}

impl Driver {
    fn start() -> Driver {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let child = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts (Debian package chromium-driver)");
        let driver = Driver {
            child,
            base: format!("http://127.0.0.1:{port}"),
        };
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let ready = ureq::get(&format!("{}/status", driver.base))
                .call()
                .ok()
                .and_then(|r| r.into_json::<Value>().ok())
                .is_some_and(|v| v["value"]["ready"] == json!(true));
            if ready {
                return driver;
            }
            assert!(Instant::now() < deadline, "chromedriver not ready in 30 s");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn answer(path: &str, r: Result<ureq::Response, ureq::Error>) -> Value {
        match r {
            Ok(r) => r.into_json::<Value>().expect("a JSON answer")["value"].take(),
            Err(ureq::Error::Status(code, r)) => {
                panic!(
                    "WebDriver {path}: {code} {}",
                    r.into_string().unwrap_or_default()
                )
            }
            Err(e) => panic!("WebDriver {path}: {e}"),
        }
    }

    fn post(&self, path: &str, body: Value) -> Value {
        Self::answer(
            path,
            ureq::post(&format!("{}{path}", self.base))
                .timeout(Duration::from_secs(120))
                .send_json(body),
        )
    }

    fn get(&self, path: &str) -> Value {
        Self::answer(
            path,
            ureq::get(&format!("{}{path}", self.base))
                .timeout(Duration::from_secs(120))
                .call(),
        )
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A browser session, closed on drop.
struct Session<'d> {
    driver: &'d Driver,
    id: String,
}

impl<'d> Session<'d> {
    fn open(driver: &'d Driver) -> Session<'d> {
        let binary = ["/usr/lib/chromium/chromium", "/usr/bin/chromium"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .expect("chromium installed (Debian package chromium)");
        let v = driver.post(
            "/session",
            json!({"capabilities": {"alwaysMatch": {
                "browserName": "chrome",
                "goog:chromeOptions": {
                    "binary": binary,
                    "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                             "--disable-dev-shm-usage", "--window-size=1280,1200"]
                }
            }}}),
        );
        let id = v["sessionId"].as_str().expect("a session id").to_string();
        let session = Session { driver, id };
        session.post(
            "timeouts",
            json!({"pageLoad": 120_000, "script": 60_000, "implicit": 0}),
        );
        session
    }

    fn post(&self, what: &str, body: Value) -> Value {
        self.driver
            .post(&format!("/session/{}/{what}", self.id), body)
    }

    fn get(&self, what: &str) -> Value {
        self.driver.get(&format!("/session/{}/{what}", self.id))
    }

    fn script(&self, script: &str) -> Value {
        self.post("execute/sync", json!({"script": script, "args": []}))
    }

    fn element(&self, css: &str) -> String {
        let v = self.post("element", json!({"using": "css selector", "value": css}));
        v[ELEMENT]
            .as_str()
            .unwrap_or_else(|| panic!("no element {css}: {v}"))
            .to_string()
    }

    fn click(&self, element: &str) {
        self.post(&format!("element/{element}/click"), json!({}));
    }

    fn keys(&self, element: &str, text: &str) {
        self.post(&format!("element/{element}/value"), json!({"text": text}));
    }

    /// A screenshot (of one element if given), decoded: width, height, RGBA pixels.
    /// With `BROWSER_TESTS_KEEP=DIR` the PNG is kept as `DIR/NAME.png` for a look.
    fn screenshot(&self, element: Option<&str>, name: &str) -> (u32, u32, Vec<u8>) {
        let what = element.map_or("screenshot".to_string(), |e| {
            format!("element/{e}/screenshot")
        });
        let b64 = self.get(&what);
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b64.as_str().expect("base64"))
            .expect("a base64 PNG");
        if let Some(keep) = std::env::var_os("BROWSER_TESTS_KEEP") {
            let _ = std::fs::create_dir_all(&keep);
            let _ = std::fs::write(Path::new(&keep).join(format!("{name}.png")), &bytes);
        }
        let mut decoder = png::Decoder::new(Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().expect("a PNG");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("a PNG frame");
        buf.truncate(info.buffer_size());
        let rgba = match info.color_type {
            png::ColorType::Rgba => buf,
            png::ColorType::Rgb => buf
                .chunks(3)
                .flat_map(|c| [c[0], c[1], c[2], 255])
                .collect(),
            other => panic!("screenshot colour type {other:?}"),
        };
        (info.width, info.height, rgba)
    }

    /// The id of the frame shown and the label beside the slider.
    fn shown(&self) -> (String, String) {
        let v = self.script(
            "const s=[...document.querySelectorAll('#player .frame')]\
             .filter(f=>getComputedStyle(f).display!=='none');\
             return [s.map(f=>f.id).join(','),document.getElementById('frame-label').textContent];",
        );
        (
            v[0].as_str().unwrap_or_default().to_string(),
            v[1].as_str().unwrap_or_default().to_string(),
        )
    }
}

impl Drop for Session<'_> {
    fn drop(&mut self) {
        let _ = ureq::delete(&format!("{}/session/{}", self.driver.base, self.id)).call();
    }
}

/// The report page of a planned example scene.
fn report_page(dir: &Path) -> PathBuf {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes/sphere-rotate.toml");
    let plan = dir.join("scene.plan");
    let plan_s = plan.to_str().expect("utf-8 path");
    host_planner_ok(&["plan", scene.to_str().expect("utf-8 path"), "-o", plan_s]);
    host_planner_ok(&["report", plan_s]);
    dir.join("scene.plan.report/report.html")
}

/// Pixels that are not near white, and how many of them have the object's hue (orange:
/// red high, blue low).
fn ink(rgba: &[u8]) -> (usize, usize) {
    let mut ink = 0;
    let mut orange = 0;
    for p in rgba.chunks(4) {
        let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
        if r + g + b < 3 * 235 {
            ink += 1;
        }
        if r > 150 && r - b > 90 && g > 60 && g < r {
            orange += 1;
        }
    }
    (ink, orange)
}

/// Pixels that differ between two pictures of one size.
fn changed(a: &[u8], b: &[u8]) -> usize {
    a.chunks(4)
        .zip(b.chunks(4))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 24))
        .count()
}

#[test]
fn the_report_page_renders_in_chromium_and_its_slider_changes_the_frame() {
    if std::env::var_os("BROWSER_TESTS").is_none() {
        eprintln!("skipped: set BROWSER_TESTS=1 (cargo xtask test does) to run it in Chromium");
        return;
    }
    let dir = std::env::temp_dir().join(format!("host-planner-browser-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let page = report_page(&dir);
    let driver = Driver::start();
    let session = Session::open(&driver);
    session.post(
        "url",
        json!({"url": format!("file://{}", page.canonicalize().expect("page").display())}),
    );
    let title = session.get("title");
    assert_eq!(title, json!("Plan report: sphere-rotate"));

    // Rendered: a page of text, tables and drawings, the object's orange among them.
    let (w, h, full) = session.screenshot(None, "page");
    let (drawn, orange) = ink(&full);
    let pixels = (w * h) as usize;
    assert!(
        drawn > pixels / 20,
        "{drawn} of {pixels} pixels drawn: blank page?"
    );
    let counts = session.script(
        "return [document.querySelectorAll('#player .frame').length,\
         Number(document.getElementById('slider').max),\
         document.querySelectorAll('table').length,\
         document.querySelectorAll('figure svg').length];",
    );
    let frames = counts[0].as_u64().expect("frames");
    assert!(frames >= 10, "{counts}");
    assert_eq!(
        counts[1].as_u64(),
        Some(frames - 1),
        "the slider spans the frames"
    );
    assert!(
        counts[2].as_u64() >= Some(2),
        "the summary's tables: {counts}"
    );
    assert!(
        counts[3].as_u64() >= Some(5),
        "sequence and plots: {counts}"
    );

    // One frame at a time, the first at the start; the player's picture has the object.
    assert_eq!(session.shown().0, "frame-0");
    let player = session.element("#player");
    session.script("document.getElementById('player').scrollIntoView();");
    let (_, _, before) = session.screenshot(Some(&player), "player-start");
    let (_, player_orange) = ink(&before);
    assert!(
        player_orange > 500,
        "the object in the player: {player_orange} orange pixels"
    );
    assert!(orange >= player_orange / 2);

    // A click on the slider's middle moves it there; the arrow key one further.
    let slider = session.element("#slider");
    session.click(&slider);
    let (mid, mid_label) = session.shown();
    let k: u64 = mid
        .strip_prefix("frame-")
        .and_then(|k| k.parse().ok())
        .unwrap_or_else(|| panic!("one frame shown, not {mid:?}"));
    assert!(k > 0 && k < frames - 1, "clicked the middle, shown {mid}");
    assert!(mid_label.contains("t = "), "{mid_label}");
    let (_, _, after) = session.screenshot(Some(&player), "player-moved");
    assert_eq!(before.len(), after.len(), "the player keeps its size");
    let moved = changed(&before, &after);
    assert!(
        moved > 1000,
        "{moved} pixels changed between frame 0 and {mid}"
    );
    session.keys(&slider, ARROW_RIGHT);
    assert_eq!(session.shown().0, format!("frame-{}", k + 1));

    // Play shows the next frames by itself; pause stops it.
    let play = session.element("#play");
    session.click(&play);
    std::thread::sleep(Duration::from_millis(1000));
    session.click(&play);
    let (played, _) = session.shown();
    assert_ne!(played, format!("frame-{}", k + 1), "play did not advance");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(session.shown().0, played, "pause did not stop");

    drop(session);
    drop(driver);
    let _ = std::fs::remove_dir_all(&dir);
}
