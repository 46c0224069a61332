//! The viewer page in a real browser: headless Chromium driven over the DevTools protocol
//! on a pipe (`--remote-debugging-pipe`: NUL-separated JSON on file descriptors 3 and 4, so
//! no port and no WebSocket). Every test fails on a console error, an uncaught exception, a
//! failed load or any request other than the page itself, and saves a screenshot under
//! `target/tmp/browser/`.
//!
//! Chromium must be installed (`apt-get install chromium`; `.ci/run` does it). Without it
//! these tests fail and say so; set `DMBD_CHROMIUM` to use another binary.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};

/// One browser at a time: the machine is small and the frame timing is measured.
static BROWSER: Mutex<()> = Mutex::new(());

fn chromium() -> PathBuf {
    if let Ok(p) = std::env::var("DMBD_CHROMIUM") {
        return PathBuf::from(p);
    }
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        if let Some(p) = std::env::var_os("PATH")
            .iter()
            .flat_map(std::env::split_paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
        {
            return p;
        }
    }
    panic!(
        "headless Chromium is needed for the viewer's browser tests but none was found on PATH \
         (looked for chromium, chromium-browser, google-chrome). Install it with \
         `apt-get update && apt-get install -y chromium` (.ci/run does) or set DMBD_CHROMIUM."
    );
}

fn artefacts() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run `dmbd world …` into a fresh directory; returns the directory.
fn world_page(tag: &str, args: &[&str]) -> PathBuf {
    let d = artefacts().join(tag);
    let _ = std::fs::remove_dir_all(&d);
    let o = Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .arg("world")
        .args(args)
        .arg("--out")
        .arg(&d)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let code = o.status.code();
    assert!(
        code == Some(0) || code == Some(1),
        "dmbd world {args:?} exited {code:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        d.join("index.html").is_file(),
        "no index.html in {}",
        d.display()
    );
    d
}

/// What went wrong on a page, as the browser reported it.
#[derive(Debug, Default)]
struct Problems {
    console_errors: Vec<String>,
    exceptions: Vec<String>,
    log_errors: Vec<String>,
    requests: Vec<String>,
}

impl Problems {
    fn is_empty(&self) -> bool {
        self.console_errors.is_empty()
            && self.exceptions.is_empty()
            && self.log_errors.is_empty()
            && self.requests.is_empty()
    }
}

struct Browser {
    child: Child,
    to: ChildStdin,
    from: Receiver<Value>,
    next: u64,
    session: String,
    page_url: String,
    events: Vec<Value>,
    profile: PathBuf,
}

const TIMEOUT: Duration = Duration::from_secs(60);

impl Browser {
    fn launch(tag: &str) -> Browser {
        let bin = chromium();
        let profile = artefacts().join(format!("profile-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&profile);
        // The shell moves our pipes to the descriptors the protocol uses: Chromium reads
        // commands on 3 and writes replies on 4.
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(r#"exec "$0" "$@" 3<&0 4>&1 0</dev/null 1>&2"#)
            .arg(&bin)
            .args([
                "--headless",
                "--remote-debugging-pipe",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--metrics-recording-only",
                "--mute-audio",
                "--hide-scrollbars",
                "--window-size=1280,900",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", bin.display()));
        let to = child.stdin.take().unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match out.read_until(0, &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        if buf.last() == Some(&0) {
                            buf.pop();
                        }
                        if let Ok(v) = serde_json::from_slice::<Value>(&buf)
                            && tx.send(v).is_err()
                        {
                            break;
                        }
                    }
                }
            }
        });
        let mut b = Browser {
            child,
            to,
            from: rx,
            next: 0,
            session: String::new(),
            page_url: String::new(),
            events: Vec::new(),
            profile,
        };
        let targets = b.call_browser("Target.getTargets", json!({}));
        let target = targets["targetInfos"]
            .as_array()
            .and_then(|ts| ts.iter().find(|t| t["type"] == "page"))
            .map(|t| t["targetId"].as_str().unwrap().to_string());
        let target = match target {
            Some(t) => t,
            None => {
                b.call_browser("Target.createTarget", json!({"url": "about:blank"}))["targetId"]
                    .as_str()
                    .unwrap()
                    .to_string()
            }
        };
        let att = b.call_browser(
            "Target.attachToTarget",
            json!({"targetId": target, "flatten": true}),
        );
        b.session = att["sessionId"].as_str().unwrap().to_string();
        for m in [
            "Runtime.enable",
            "Log.enable",
            "Network.enable",
            "Page.enable",
        ] {
            b.call(m, json!({}));
        }
        b
    }

    fn send(&mut self, method: &str, params: Value, session: bool) -> u64 {
        self.next += 1;
        let mut msg = json!({"id": self.next, "method": method, "params": params});
        if session {
            msg["sessionId"] = Value::String(self.session.clone());
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        // A closed pipe shows up as "Chromium closed" when the reply is awaited.
        let _ = self.to.write_all(&bytes).and_then(|()| self.to.flush());
        self.next
    }

    /// Wait for the reply to `id`, keeping every event seen meanwhile.
    fn reply(&mut self, id: u64, what: &str) -> Value {
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.from.recv_timeout(left) {
                Ok(v) if v["id"].as_u64() == Some(id) => {
                    if let Some(e) = v.get("error") {
                        panic!("DevTools error for {what}: {e}");
                    }
                    return v["result"].clone();
                }
                Ok(v) => self.events.push(v),
                Err(RecvTimeoutError::Timeout) => panic!("no reply to {what} within {TIMEOUT:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("Chromium closed during {what}"),
            }
        }
    }

    fn call_browser(&mut self, method: &str, params: Value) -> Value {
        let id = self.send(method, params, false);
        self.reply(id, method)
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.send(method, params, true);
        self.reply(id, method)
    }

    /// Wait for an event of `method` (or fail after the timeout).
    fn event(&mut self, method: &str) -> Value {
        if let Some(i) = self.events.iter().position(|e| e["method"] == method) {
            return self.events[i].clone();
        }
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.from.recv_timeout(left) {
                Ok(v) => {
                    let hit = v["method"] == method;
                    self.events.push(v.clone());
                    if hit {
                        return v;
                    }
                }
                Err(_) => panic!("no {method} event within {TIMEOUT:?}"),
            }
        }
    }

    fn open(&mut self, page: &Path) {
        let url = format!("file://{}", page.canonicalize().unwrap().display());
        self.page_url = url.clone();
        self.call("Page.navigate", json!({"url": url}));
        self.event("Page.loadEventFired");
    }

    /// Evaluate `expr` in the page (promises awaited) and return its value.
    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
        );
        if let Some(e) = r.get("exceptionDetails") {
            panic!("evaluating `{expr}` threw: {e}");
        }
        r["result"]["value"].clone()
    }

    /// Let the page draw a couple of frames.
    fn frames(&mut self) {
        self.eval(
            "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))",
        );
    }

    fn screenshot(&mut self, name: &str) -> PathBuf {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().unwrap())
            .unwrap();
        assert!(png.starts_with(b"\x89PNG"), "the screenshot is not a PNG");
        let p = artefacts().join(format!("{name}.png"));
        std::fs::write(&p, png).unwrap();
        p
    }

    /// Everything the page did wrong so far.
    fn problems(&mut self) -> Problems {
        // drain what has arrived
        while let Ok(v) = self.from.try_recv() {
            self.events.push(v);
        }
        let mut p = Problems::default();
        for e in &self.events {
            let params = &e["params"];
            match e["method"].as_str().unwrap_or("") {
                "Runtime.exceptionThrown" => p.exceptions.push(
                    params["exceptionDetails"]["exception"]["description"]
                        .as_str()
                        .unwrap_or_else(|| {
                            params["exceptionDetails"]["text"].as_str().unwrap_or("?")
                        })
                        .to_string(),
                ),
                "Runtime.consoleAPICalled"
                    if matches!(params["type"].as_str(), Some("error" | "assert")) =>
                {
                    p.console_errors.push(params["args"].to_string());
                }
                "Log.entryAdded" if params["entry"]["level"] == "error" => {
                    p.log_errors
                        .push(params["entry"]["text"].as_str().unwrap_or("?").to_string());
                }
                "Network.requestWillBeSent" => {
                    let url = params["request"]["url"].as_str().unwrap_or("");
                    if url != self.page_url && !url.starts_with("data:") {
                        p.requests.push(url.to_string());
                    }
                }
                "Network.loadingFailed" => {
                    p.log_errors.push(format!(
                        "loading failed: {} {}",
                        params["errorText"].as_str().unwrap_or(""),
                        params["blockedReason"].as_str().unwrap_or("")
                    ));
                }
                _ => {}
            }
        }
        p
    }

    fn assert_clean(&mut self) {
        let p = self.problems();
        assert!(p.is_empty(), "the page misbehaved: {p:#?}");
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // Ask politely, then insist; the profile goes once every process has let go of it.
        let _ = self.send("Browser.close", json!({}), false);
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline && matches!(self.child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        for _ in 0..20 {
            if std::fs::remove_dir_all(&self.profile).is_ok() || !self.profile.exists() {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn lock() -> std::sync::MutexGuard<'static, ()> {
    BROWSER.lock().unwrap_or_else(|e| e.into_inner())
}

/// Move the page's time slider as a person would (value + input event).
fn slide(b: &mut Browser, id: &str, value: usize) {
    b.eval(&format!(
        "(() => {{ const s = document.getElementById('{id}'); s.value = '{value}'; \
         s.dispatchEvent(new Event('input', {{bubbles: true}})); return s.value; }})()"
    ));
    b.frames();
}

fn positions(b: &mut Browser) -> Vec<Option<Vec<f64>>> {
    b.eval("__dmbd.positions()")
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (!p.is_null()).then(|| f64s(p)))
        .collect()
}

fn moved(a: &[Option<Vec<f64>>], b: &[Option<Vec<f64>>]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(x, y)| match (x, y) {
            (Some(x), Some(y)) => (x[0] - y[0]).abs() + (x[1] - y[1]).abs() > 1e-3,
            _ => false,
        })
        .count()
}

#[test]
fn parking_page_draws_both_robots_and_the_time_slider_moves_them() {
    let _g = lock();
    let dir = world_page(
        "parking",
        &["parking.ron", "--samples", "64", "--steps", "20"],
    );
    let mut b = Browser::launch("parking");
    b.open(&dir.join("index.html"));
    assert_eq!(
        b.eval("typeof window.__dmbd"),
        "object",
        "the page did not start"
    );
    assert_eq!(b.eval("__dmbd.robots"), 2);
    assert_eq!(b.eval("__dmbd.floors"), 1);
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 2, "both robots are drawn");
    // each robot's body covers the canvas at its reference point
    for k in 0..2 {
        let xy = f64s(&b.eval(&format!("__dmbd.screen({k})")));
        let px = f64s(&b.eval(&format!("__dmbd.pixel({}, {})", xy[0], xy[1])));
        assert!(
            (px[0] - 251.0).abs() + (px[1] - 251.0).abs() + (px[2] - 248.0).abs() > 30.0,
            "robot {k} is not drawn at {xy:?}: pixel {px:?}"
        );
    }
    // hovering a robot names it, with its speed and goal distance
    let at = f64s(&b.eval(
        "(() => { const r = document.getElementById('view').getBoundingClientRect(); \
         const s = __dmbd.screen(1); return [r.left + s[0], r.top + s[1]]; })()",
    ));
    b.call(
        "Input.dispatchMouseEvent",
        json!({"type": "mouseMoved", "x": at[0], "y": at[1]}),
    );
    b.frames();
    let tip = b.eval(
        "(() => { const t = document.getElementById('tip'); return t.hidden ? null : t.textContent; })()",
    );
    let tip = tip
        .as_str()
        .unwrap_or_else(|| panic!("no tooltip at {at:?}"));
    assert!(
        tip.starts_with("blue") && tip.contains("m/s") && tip.contains("goal"),
        "{tip}"
    );
    let start = positions(&mut b);
    let steps = b.eval("__dmbd.steps").as_u64().unwrap() as usize;
    slide(&mut b, "time", steps / 2);
    assert_eq!(b.eval("__dmbd.time()"), (steps / 2) as u64);
    let mid = positions(&mut b);
    assert_eq!(moved(&start, &mid), 2, "{start:?} → {mid:?}");
    // hiding a robot takes it off the canvas
    let before = b.eval("__dmbd.checksum()");
    b.eval("document.getElementById('robot-0').click()");
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 1);
    assert_ne!(b.eval("__dmbd.checksum()"), before);
    b.eval("document.getElementById('robot-0').click()");
    // the play button plays
    slide(&mut b, "time", 0);
    b.eval("document.getElementById('play').click()");
    b.eval("new Promise(r => setTimeout(() => r(true), 600))");
    assert!(
        b.eval("__dmbd.time()").as_f64().unwrap() > 0.5,
        "play did not advance time"
    );
    b.eval("document.getElementById('play').click()");
    b.frames();
    let shot = b.screenshot("parking");
    eprintln!("screenshot: {}", shot.display());
    b.assert_clean();
}

#[test]
fn multi_floor_page_shows_both_floors_ten_robots_and_the_denoising_slider() {
    let _g = lock();
    let dir = world_page(
        "multi_floor",
        &[
            "multi_floor.ron",
            "--samples",
            "32",
            "--steps",
            "30",
            "--history",
        ],
    );
    let page = dir.join("index.html");
    let size = std::fs::metadata(&page).unwrap().len();
    eprintln!("multi_floor index.html (--samples 32 --steps 30 --history): {size} bytes");
    let mut b = Browser::launch("multi_floor");
    b.open(&page);
    assert_eq!(b.eval("__dmbd.robots"), 10);
    assert_eq!(b.eval("__dmbd.floors"), 2, "both floors side by side");
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 10);
    let steps = b.eval("__dmbd.steps").as_u64().unwrap() as usize;
    let start = positions(&mut b);
    slide(&mut b, "time", steps - 1);
    let end = positions(&mut b);
    assert!(moved(&start, &end) >= 8, "{start:?} → {end:?}");
    let climbed = start
        .iter()
        .zip(&end)
        .filter(|(a, b)| {
            let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
            (a[2] - b[2]).abs() > 1.0
        })
        .count();
    assert!(climbed > 0, "no robot changed floors (elevator transition)");

    // the denoising slider shows the kept iterates
    let iterations = b.eval("__dmbd.iterations").as_u64().unwrap() as usize;
    assert!(iterations >= 3, "only {iterations} iterates kept");
    assert_eq!(b.eval("document.getElementById('histrow').hidden"), false);
    slide(&mut b, "time", steps / 2);
    slide(&mut b, "iter", 0);
    assert_eq!(b.eval("__dmbd.iteration()"), 0);
    assert_eq!(
        b.eval("document.getElementById('showhist').checked"),
        true,
        "moving the slider shows the history"
    );
    let noise = positions(&mut b);
    let noise_sum = b.eval("__dmbd.checksum()");
    assert_eq!(b.eval("__dmbd.drawn()"), 10);
    slide(&mut b, "iter", iterations - 1);
    assert_eq!(b.eval("__dmbd.iteration()"), (iterations - 1) as u64);
    let last = positions(&mut b);
    assert!(moved(&noise, &last) >= 8, "{noise:?} → {last:?}");
    assert_ne!(b.eval("__dmbd.checksum()"), noise_sum);
    b.screenshot("multi_floor_denoising");

    // playback: 10 robots × 351 steps, per-frame draw time within a 60 fps budget
    b.eval("__dmbd.showHistory(false)");
    b.eval("__dmbd.setSpeed(8); __dmbd.setTime(0); __dmbd.resetStats(); __dmbd.play(); true");
    b.eval("new Promise(r => setTimeout(() => r(true), 3000))");
    let fs = b.eval("__dmbd.pause(); __dmbd.frameStats()");
    eprintln!("multi_floor playback frame stats: {fs}");
    let frames = fs["frames"].as_f64().unwrap();
    let draw_mean = fs["drawMeanMs"].as_f64().unwrap();
    assert!(frames >= 30.0, "only {frames} frames in 3 s: {fs}");
    assert!(
        draw_mean < 1000.0 / 60.0,
        "a frame takes {draw_mean:.2} ms to draw, over the 60 fps budget: {fs}"
    );
    b.eval("__dmbd.setTime(__dmbd.steps * 0.6)");
    b.screenshot("multi_floor");
    b.assert_clean();
}

/// The harness itself must see what it is meant to catch.
#[test]
fn browser_harness_catches_errors_exceptions_and_requests() {
    let _g = lock();
    let d = artefacts().join("bad");
    std::fs::create_dir_all(&d).unwrap();
    let page = d.join("bad.html");
    std::fs::write(
        &page,
        "<!DOCTYPE html><html><body><img src=\"http://127.0.0.1:9/x.png\">\
         <script>console.error('boom'); setTimeout(() => { throw new Error('uncaught'); }, 0);\
         </script></body></html>",
    )
    .unwrap();
    let mut b = Browser::launch("bad");
    b.open(&page);
    b.eval("new Promise(r => setTimeout(() => r(true), 300))");
    let p = b.problems();
    assert!(
        p.console_errors.iter().any(|e| e.contains("boom")),
        "{p:#?}"
    );
    assert!(
        p.exceptions.iter().any(|e| e.contains("uncaught")),
        "{p:#?}"
    );
    assert!(
        p.requests
            .iter()
            .any(|u| u.starts_with("http://127.0.0.1:9/")),
        "{p:#?}"
    );
}

/// A page whose own script fetches is stopped by the Content-Security-Policy, and the
/// harness reports it.
#[test]
fn viewer_csp_blocks_requests_and_the_harness_reports_them() {
    let _g = lock();
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        world_page(
            "csp",
            &["circ_swap_2.ron", "--samples", "16", "--steps", "5"],
        )
    });
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    let bad = html.replacen(
        "</body>",
        "<img src=\"http://127.0.0.1:9/y.png\"></body>",
        1,
    );
    let page = dir.join("csp.html");
    std::fs::write(&page, bad).unwrap();
    let mut b = Browser::launch("csp");
    b.open(&page);
    b.eval("new Promise(r => setTimeout(() => r(true), 300))");
    let p = b.problems();
    assert!(!p.is_empty(), "a blocked image went unnoticed");
    assert!(
        p.log_errors
            .iter()
            .chain(&p.console_errors)
            .any(|e| e.contains("Content Security Policy") || e.contains("csp")),
        "{p:#?}"
    );
}

/// Execution overlay and replanning cycles (synthetic inputs, as their producers will fill
/// them): the page draws them without errors and the controls switch between them.
#[test]
fn execution_overlay_and_replanning_cycles_play() {
    use dmbd::viewer::{ExecutionContact, ViewerCycle, ViewerExecution};
    let _g = lock();
    let sc = dmbd::world::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/multi_floor_2.ron"),
        0,
        &dmbd::world::Overrides {
            samples: Some(16),
            steps: Some(10),
            horizon: None,
            dmbd: None,
        },
    )
    .unwrap();
    let backend = std::sync::Arc::new(
        dmbd::backend::cpu::CpuBackend::with_kernel(2, dmbd::backend::cpu::Kernel::Lanes).unwrap(),
    );
    let o = dmbd::experiment::plan_world(&sc, dmbd::planner::PlannerKind::Dmbd, backend).unwrap();
    let mut input = o.report.viewer_input();
    let shifted = |p: &[[f32; 4]]| -> Vec<[f32; 4]> {
        p.iter()
            .map(|q| [q[0] + 1.0, q[1] - 1.0, q[2], q[3]])
            .collect()
    };
    input.execution = Some(ViewerExecution {
        mode: "open_loop".into(),
        success: false,
        poses: input.scene.poses.iter().map(|p| shifted(p)).collect(),
        contacts: vec![ExecutionContact {
            a: input.scene.robots[0].name.clone(),
            b: input.scene.robots[1].name.clone(),
            kind: "robot_robot".into(),
            first_time_s: 0.5,
            first_step: 2,
            duration_s: 1.0,
            max_depth: 0.05,
            position: [0.0, 0.0],
        }],
    });
    input.cycles = vec![ViewerCycle {
        start_step: 10,
        poses: input
            .scene
            .poses
            .iter()
            .map(|p| shifted(&p[10..]))
            .collect(),
    }];
    let dir = artefacts().join("execution");
    std::fs::create_dir_all(&dir).unwrap();
    let page = dmbd::viewer::write_index(&dir, &input).unwrap();
    let mut b = Browser::launch("execution");
    b.open(&page);
    assert_eq!(b.eval("__dmbd.hasExecution"), true);
    assert_eq!(b.eval("document.getElementById('sourcebox').hidden"), false);
    assert_eq!(b.eval("document.getElementById('cyclebox').hidden"), false);
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 2);
    slide(&mut b, "time", 20);
    let executed = positions(&mut b);
    let pick = |b: &mut Browser, id: &str, v: &str| {
        b.eval(&format!(
            "(() => {{ const s = document.getElementById('{id}'); s.value = '{v}'; \
             s.dispatchEvent(new Event('change')); return true; }})()"
        ));
        b.frames();
    };
    pick(&mut b, "source", "plan");
    let planned = positions(&mut b);
    for (e, p) in executed.iter().zip(&planned) {
        let (e, p) = (e.as_ref().unwrap(), p.as_ref().unwrap());
        assert!(
            ((e[0] - p[0]) - 1.0).abs() < 1e-3 && ((e[1] - p[1]) + 1.0).abs() < 1e-3,
            "executed {e:?} vs planned {p:?}"
        );
    }
    let before = b.eval("__dmbd.checksum()");
    pick(&mut b, "cycle", "0");
    assert_ne!(
        b.eval("__dmbd.checksum()"),
        before,
        "the cycle's plan is not drawn"
    );
    pick(&mut b, "source", "execution");
    b.screenshot("execution_overlay");
    b.assert_clean();
}
