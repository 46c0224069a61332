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

    /// Navigate to `page`; a page open before must have behaved (it is checked here, and
    /// its events are dropped).
    fn open(&mut self, page: &Path) {
        if !self.page_url.is_empty() {
            self.assert_clean();
            self.events.clear();
        }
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
        self.screenshot_png(name).0
    }

    /// Save a screenshot of the viewport as `name.png`; returns its path and the PNG in
    /// base64.
    fn screenshot_png(&mut self, name: &str) -> (PathBuf, String) {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let data = r["data"].as_str().unwrap().to_string();
        let png = base64::engine::general_purpose::STANDARD
            .decode(&data)
            .unwrap();
        assert!(png.starts_with(b"\x89PNG"), "the screenshot is not a PNG");
        let p = artefacts().join(format!("{name}.png"));
        std::fs::write(&p, png).unwrap();
        (p, data)
    }

    /// Take a screenshot (saved as `name.png`) and measure it where `regions` say: per
    /// region, the pixels of the polygon (viewport CSS pixels) shrunk by a quarter towards
    /// its centre, outlines (dark pixels) left out. The browser decodes the PNG itself.
    fn measure_screenshot(&mut self, name: &str, regions: &[Region]) -> Vec<Measured> {
        let (path, png) = self.screenshot_png(name);
        eprintln!("screenshot: {}", path.display());
        let arg = serde_json::to_string(
            &regions
                .iter()
                .map(|r| json!({"poly": r.poly, "target": r.target}))
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let v = self.eval(&format!(
            "(async () => {{
               const img = new Image();
               img.src = 'data:image/png;base64,{png}';
               await img.decode();
               const c = new OffscreenCanvas(img.naturalWidth, img.naturalHeight);
               const g = c.getContext('2d');
               g.drawImage(img, 0, 0);
               const d = g.getImageData(0, 0, c.width, c.height).data;
               const hue = (r, gr, b) => {{
                 const mx = Math.max(r, gr, b), mn = Math.min(r, gr, b);
                 if (mx === mn) return [0, 0];
                 let h = mx === r ? (gr - b) / (mx - mn) : mx === gr ? 2 + (b - r) / (mx - mn) : 4 + (r - gr) / (mx - mn);
                 return [(h * 60 + 360) % 360, (mx - mn) / mx];
               }};
               return {arg}.map((reg) => {{
                 const p = reg.poly;
                 const cx = p.reduce((a, q) => a + q[0], 0) / p.length;
                 const cy = p.reduce((a, q) => a + q[1], 0) / p.length;
                 const s = p.map((q) => [cx + 0.75 * (q[0] - cx), cy + 0.75 * (q[1] - cy)]);
                 const inside = (x, y) => {{
                   let hit = false;
                   for (let i = 0, j = s.length - 1; i < s.length; j = i++) {{
                     const [xi, yi] = s[i], [xj, yj] = s[j];
                     if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) hit = !hit;
                   }}
                   return hit;
                 }};
                 const th = hue(...reg.target)[0];
                 let n = 0, near = 0; const sum = [0, 0, 0];
                 const xs = s.map((q) => q[0]), ys = s.map((q) => q[1]);
                 for (let y = Math.max(0, Math.floor(Math.min(...ys))); y <= Math.min(c.height - 1, Math.ceil(Math.max(...ys))); y++) {{
                   for (let x = Math.max(0, Math.floor(Math.min(...xs))); x <= Math.min(c.width - 1, Math.ceil(Math.max(...xs))); x++) {{
                     if (!inside(x + 0.5, y + 0.5)) continue;
                     const i = 4 * (y * c.width + x);
                     if (Math.max(d[i], d[i + 1], d[i + 2]) < 90) continue;
                     n++;
                     for (let k = 0; k < 3; k++) sum[k] += d[i + k];
                     const [h, sat] = hue(d[i], d[i + 1], d[i + 2]);
                     if (sat > 0.15 && Math.abs(((h - th + 540) % 360) - 180) < 25) near++;
                   }}
                 }}
                 return {{ mean: sum.map((v) => v / Math.max(n, 1)), pixels: n, near: near / Math.max(n, 1) }};
               }});
             }})()"
        ));
        v.as_array()
            .unwrap()
            .iter()
            .map(|m| Measured {
                mean: f64s(&m["mean"]).try_into().unwrap(),
                pixels: m["pixels"].as_u64().unwrap() as usize,
                near: m["near"].as_f64().unwrap(),
            })
            .collect()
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

/// A polygon of the screenshot to measure, and the colour it should have.
struct Region {
    /// Corners in viewport CSS pixels.
    poly: Vec<[f64; 2]>,
    /// The expected colour (RGB): its hue is what [`Measured::near`] compares with.
    target: [u8; 3],
}

/// What [`Browser::measure_screenshot`] found in a region.
#[derive(Debug)]
struct Measured {
    /// Mean RGB of the region's pixels.
    mean: [f64; 3],
    /// Pixels measured.
    pixels: usize,
    /// Fraction of them within 25° of the target's hue (and not grey).
    near: f64,
}

/// Hue (degrees) and saturation of an RGB colour.
fn hue(c: [f64; 3]) -> (f64, f64) {
    let (mx, mn) = (c[0].max(c[1]).max(c[2]), c[0].min(c[1]).min(c[2]));
    if mx - mn < 1e-9 {
        return (0.0, 0.0);
    }
    let h = if mx == c[0] {
        (c[1] - c[2]) / (mx - mn)
    } else if mx == c[1] {
        2.0 + (c[2] - c[0]) / (mx - mn)
    } else {
        4.0 + (c[0] - c[1]) / (mx - mn)
    };
    ((h * 60.0 + 360.0) % 360.0, (mx - mn) / mx)
}

/// Angle between two hues (degrees).
fn hue_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// `#rrggbb` → RGB.
fn rgb(css: &str) -> [u8; 3] {
    let v = u32::from_str_radix(css.trim_start_matches('#'), 16).unwrap();
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

/// The colour a robot named `name` must be drawn in (the named-colour rule).
fn named(name: &str) -> [u8; 3] {
    rgb(dmbd::viewer::colour::named_colour(name)
        .unwrap_or_else(|| panic!("{name} is not a colour word")))
}

/// A region of `target` colour looks like it: it has pixels, its mean colour has the
/// target's hue (within 15°) and most of its pixels do.
fn assert_coloured(what: &str, m: &Measured, target: [u8; 3], mostly: f64) {
    let t = target.map(f64::from);
    let (h, sat) = hue(m.mean);
    let (th, _) = hue(t);
    assert!(m.pixels > 50, "{what}: only {} pixels measured", m.pixels);
    assert!(
        sat > 0.1 && hue_gap(h, th) < 15.0,
        "{what}: mean colour {:?} (hue {h:.0}°, saturation {sat:.2}) is not the hue of {target:?} ({th:.0}°)",
        m.mean
    );
    assert!(
        m.near >= mostly,
        "{what}: only {:.0} % of the pixels have the robot's hue: {m:?}",
        100.0 * m.near
    );
}

/// The viewer's drawn bodies of robots `ks` as viewport polygons (rectangles, or discs as
/// 16-gons).
fn body_polygons(b: &mut Browser, ks: &[usize]) -> Vec<Vec<[f64; 2]>> {
    let at = f64s(&b.eval(
        "(() => { const r = document.getElementById('view').getBoundingClientRect(); \
         return [r.left, r.top]; })()",
    ));
    ks.iter()
        .map(|k| {
            let o = b.eval(&format!("__dmbd.outline({k})"));
            if let Some(c) = o.get("corners") {
                c.as_array()
                    .unwrap()
                    .iter()
                    .map(|p| {
                        let p = f64s(p);
                        [at[0] + p[0], at[1] + p[1]]
                    })
                    .collect()
            } else if let Some(c) = o.get("circle") {
                let c = f64s(c);
                (0..16)
                    .map(|i| {
                        let a = i as f64 * std::f64::consts::TAU / 16.0;
                        [at[0] + c[0] + c[2] * a.cos(), at[1] + c[1] + c[2] * a.sin()]
                    })
                    .collect()
            } else {
                panic!("robot {k} has no body on the canvas: {o}")
            }
        })
        .collect()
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
    assert_eq!(
        b.eval("document.getElementById('floorhint').hidden"),
        true,
        "a flat world has no 'between floors' hint"
    );
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 2, "both robots are drawn");
    assert_scale_bars(&mut b, 1);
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
    assert_eq!(b.eval("document.getElementById('floorhint').hidden"), false);
    b.frames();
    assert_eq!(b.eval("__dmbd.drawn()"), 10);
    assert_scale_bars(&mut b, 2);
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

/// One scale bar per panel, drawn (dark pixels along it), a round number of metres long,
/// and as long as that many metres between two robots on the canvas.
fn assert_scale_bars(b: &mut Browser, panels: usize) {
    let bars = b.eval("__dmbd.scaleBars()");
    let bars = bars.as_array().unwrap();
    assert_eq!(bars.len(), panels, "{bars:?}");
    // pixels per metre as the robots are drawn: two robots' screen and world distances
    let pos = positions(b);
    let (w0, w1) = (pos[0].clone().unwrap(), pos[1].clone().unwrap());
    let s0 = f64s(&b.eval("__dmbd.screen(0)"));
    let s1 = f64s(&b.eval("__dmbd.screen(1)"));
    let world = (w0[0] - w1[0]).hypot(w0[1] - w1[1]);
    let screen = (s0[0] - s1[0]).hypot(s0[1] - s1[1]);
    assert!(
        world > 1.0,
        "robots too close to measure the scale: {w0:?} {w1:?}"
    );
    for bar in bars {
        let (x, y, w, m) = (
            bar["x"].as_f64().unwrap(),
            bar["y"].as_f64().unwrap(),
            bar["w"].as_f64().unwrap(),
            bar["metres"].as_f64().unwrap(),
        );
        let mantissa = m / 10f64.powf(m.log10().floor());
        assert!(
            [1.0, 2.0, 5.0].iter().any(|f| (mantissa - f).abs() < 1e-9),
            "a scale bar of {m} m"
        );
        assert!(
            (w / m - screen / world).abs() < 0.01 * screen / world,
            "the bar says {} px/m, the robots {} px/m",
            w / m,
            screen / world
        );
        for f in [0.1, 0.5, 0.9] {
            let px = f64s(&b.eval(&format!("__dmbd.pixel({}, {})", x + f * w, y - 1.5)));
            assert!(
                px[..3].iter().all(|c| *c < 90.0),
                "the scale bar is not drawn at {f} of its length: {px:?}"
            );
        }
    }
}

/// The colour rule in the rendered pictures: parking's `red` and `blue` are red and blue
/// in the viewer's screenshot and in plan.svg's.
#[test]
fn robots_named_after_colours_are_drawn_in_them_in_the_viewer_and_plan_svg() {
    let _g = lock();
    let dir = world_page(
        "colours",
        &["parking.ron", "--samples", "64", "--steps", "20"],
    );
    let mut b = Browser::launch("colours");
    b.open(&dir.join("index.html"));
    b.eval("__dmbd.setTime(0)");
    b.frames();
    let names: Vec<String> = b
        .eval("Array.from(document.querySelectorAll('#robots label')).map(l => l.textContent.split(' ')[0])")
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, ["red", "blue"]);
    let regions: Vec<Region> = body_polygons(&mut b, &[0, 1])
        .into_iter()
        .zip(&names)
        .map(|(poly, n)| Region {
            poly,
            target: named(n),
        })
        .collect();
    let got = b.measure_screenshot("colours_viewer", &regions);
    for (m, n) in got.iter().zip(&names) {
        assert_coloured(&format!("viewer: {n}"), m, named(n), 0.8);
    }
    b.assert_clean();

    // plan.svg: each robot's filled start footprint, the picture fitted to the window (its
    // natural height follows the plan's extent, which the footprints need not be inside)
    b.open(&dir.join("plan.svg"));
    b.eval(
        "(() => { const s = document.documentElement; \
           s.setAttribute('width', innerWidth); s.setAttribute('height', innerHeight); \
           return true; })()",
    );
    b.frames();
    let polys = b.eval(
        "['red', 'blue'].map((n) => { \
           const e = document.querySelector(`g.robot[data-robot=\"${n}\"] .footprint[data-step=\"0\"]`); \
           const m = e.getScreenCTM(); \
           return Array.from(e.points).map((p) => { \
             const q = new DOMPoint(p.x, p.y).matrixTransform(m); return [q.x, q.y]; }); })",
    );
    let regions: Vec<Region> = polys
        .as_array()
        .unwrap()
        .iter()
        .zip(&names)
        .map(|(p, n)| Region {
            poly: p
                .as_array()
                .unwrap()
                .iter()
                .map(|q| f64s(q).try_into().unwrap())
                .collect(),
            target: named(n),
        })
        .collect();
    for r in &regions {
        assert!(
            r.poly
                .iter()
                .all(|p| (0.0..1280.0).contains(&p[0]) && (0.0..900.0).contains(&p[1])),
            "a start footprint lies outside the screenshot: {:?}",
            r.poly
        );
    }
    let got = b.measure_screenshot("colours_plan_svg", &regions);
    for (m, n) in got.iter().zip(&names) {
        // the start footprint is filled at 35 % over the floor, crossed by the path
        assert_coloured(&format!("plan.svg: {n}"), m, named(n), 0.8);
    }
    b.assert_clean();
}

/// Scrubbing the denoising iterates of a car world draws every car as its rectangle (not a
/// dot), at its heading, in its colour; the denoising view holds the plan's bounds, and a
/// car beyond the view is marked at its edge.
#[test]
fn denoising_iterates_of_cars_keep_their_rectangles() {
    let _g = lock();
    let dir = world_page(
        "denoising_cars",
        // the plan this test's far-car case was written against: parking without its stop
        &[
            "parking.ron",
            "--samples",
            "64",
            "--steps",
            "20",
            "--no-arrive",
            "--history",
        ],
    );
    let mut b = Browser::launch("denoising_cars");
    b.open(&dir.join("index.html"));
    let plan_view = f64s(&b.eval("__dmbd.view()"));
    let iterations = b.eval("__dmbd.iterations").as_u64().unwrap() as usize;
    assert!(iterations >= 3, "only {iterations} iterates kept");
    let steps = b.eval("__dmbd.steps").as_u64().unwrap() as usize;
    let colours = [named("red"), named("blue")];
    for (i, t) in [(1, 4), (iterations / 2, 4), (iterations - 1, steps / 2)] {
        slide(&mut b, "iter", i);
        b.eval(&format!("__dmbd.setTime({t})"));
        assert_eq!(b.eval("__dmbd.iteration()"), i as u64);
        let view = f64s(&b.eval("__dmbd.view()"));
        assert!(
            view[0] <= plan_view[0]
                && view[1] <= plan_view[1]
                && view[2] >= plan_view[2]
                && view[3] >= plan_view[3],
            "the denoising view {view:?} cuts the plan's {plan_view:?}"
        );
        let polys = body_polygons(&mut b, &[0, 1]);
        let bar = &b.eval("__dmbd.scaleBars()")[0];
        let px_per_m = bar["w"].as_f64().unwrap() / bar["metres"].as_f64().unwrap();
        for (k, p) in polys.iter().enumerate() {
            assert_eq!(p.len(), 4, "robot {k} is not a rectangle at iterate {i}");
            let side = |a: usize, b: usize| (p[a][0] - p[b][0]).hypot(p[a][1] - p[b][1]);
            // parking's cars are 5 m × 3 m
            assert!(
                (side(0, 1) / px_per_m - 5.0).abs() < 0.05
                    && (side(1, 2) / px_per_m - 3.0).abs() < 0.05,
                "robot {k} at iterate {i}: sides {} and {} px at {px_per_m} px/m",
                side(0, 1),
                side(1, 2)
            );
        }
        let regions: Vec<Region> = polys
            .into_iter()
            .zip(colours)
            .map(|(poly, target)| Region { poly, target })
            .collect();
        let got = b.measure_screenshot(&format!("denoising_cars_{i}"), &regions);
        for (k, m) in got.iter().enumerate() {
            // the whole rectangle is filled (a dot would leave most of it floor)
            assert_coloured(&format!("iterate {i}, robot {k}"), m, colours[k], 0.75);
        }
    }
    // kept iterates at a few times: a body inside the view is a rectangle, one beyond it
    // a marker on the view's edge; returns the robots beyond the view
    let check = |b: &mut Browser, i: usize, t: usize| -> Vec<usize> {
        b.eval(&format!("__dmbd.setIteration({i}); __dmbd.setTime({t})"));
        let view = f64s(&b.eval("__dmbd.view()"));
        let mut beyond = Vec::new();
        for (k, q) in positions(b).iter().enumerate() {
            let q = q.as_ref().unwrap();
            let inside = (view[0]..=view[2]).contains(&q[0]) && (view[1]..=view[3]).contains(&q[1]);
            let o = b.eval(&format!("__dmbd.outline({k})"));
            if inside {
                assert!(
                    o.get("corners").is_some(),
                    "iterate {i}, t {t}, robot {k}: {o}"
                );
                continue;
            }
            beyond.push(k);
            let e = f64s(&o["edge"]);
            let c = f64s(&b.eval(
                "(() => { const r = document.getElementById('view'); \
                 return [r.clientWidth, r.clientHeight]; })()",
            ));
            assert!(
                (0.0..c[0]).contains(&e[0]) && (0.0..c[1]).contains(&e[1]),
                "iterate {i}, t {t}, robot {k} at {q:?}: its marker {e:?} is off the canvas"
            );
        }
        beyond
    };
    for i in (0..iterations).step_by(iterations.div_ceil(8)) {
        for t in [0, steps / 2, steps - 1] {
            check(&mut b, i, t);
        }
    }
    b.assert_clean();

    // the same run with an initial iterate whose red car drives far off: past the view's
    // reach it is marked at the edge, the view stops at its limit
    let (mut input, _) = dmbd::viewer::load_report(&dir.join("report.json")).unwrap();
    let h = input.history.as_mut().unwrap();
    for (t, p) in h.steps[0].poses[0].iter_mut().enumerate() {
        p[0] += 10.0 * t as f32;
    }
    let far = artefacts().join("denoising_far");
    std::fs::create_dir_all(&far).unwrap();
    let page = dmbd::viewer::write_index(&far, &input).unwrap();
    b.open(&page);
    slide(&mut b, "iter", 0);
    let view = f64s(&b.eval("__dmbd.view()"));
    let plan_w = plan_view[2] - plan_view[0];
    assert!(
        (view[2] - (plan_view[2] + dmbd::viewer::page::HISTORY_REACH as f64 * plan_w)).abs() < 0.01,
        "the view {view:?} does not stop at its reach beyond the plan's {plan_view:?}"
    );
    // the far car is beyond the view and marked on its edge (`check`); the other car's
    // first iterate (pure noise) may lie beyond it too, so only the red car is named
    let beyond = check(&mut b, 0, steps - 1);
    assert!(beyond.contains(&0), "the far car is not marked: {beyond:?}");
    b.screenshot("denoising_far");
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
            no_arrive: false,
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
        moving_obstacles: Vec::new(),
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

#[test]
fn a_moving_obstacle_is_drawn_without_errors_in_the_viewer_and_plan_svg() {
    let _g = lock();
    let dir = world_page(
        "crosswalk",
        &["crosswalk.ron", "--samples", "64", "--steps", "20"],
    );
    let mut b = Browser::launch("crosswalk");
    b.open(&dir.join("index.html"));
    let n = b.eval("document.getElementById('dmbd-data') ? JSON.parse(document.getElementById('dmbd-data').textContent).moving.length : -1");
    assert_eq!(n.as_i64(), Some(1), "{n}");
    for t in [0, 60, 120] {
        b.eval(&format!("__dmbd.setTime({t})"));
        b.frames();
    }
    b.assert_clean();
    b.open(&dir.join("plan.svg"));
    let label = b.eval(
        "Array.from(document.querySelectorAll('text')).some((t) => t.textContent.trim() === 'pedestrian')",
    );
    assert_eq!(label.as_bool(), Some(true));
    b.assert_clean();
}

/// A CL-CBS map's walls (its edges, a `Boundary` with a body part) on the page and in
/// plan.svg, without errors.
#[test]
fn walls_are_drawn_without_errors_in_the_viewer_and_plan_svg() {
    let _g = lock();
    let dir = world_page(
        "walls",
        &[
            "tests/data/cl_cbs/map_50by50_obst0_agents10_ex1.yaml",
            "--samples",
            "16",
            "--steps",
            "5",
            "--attempts",
            "1",
            "--execute",
            "none",
        ],
    );
    let mut b = Browser::launch("walls");
    b.open(&dir.join("index.html"));
    let n = b.eval("JSON.parse(document.getElementById('dmbd-data').textContent).walls.length");
    assert_eq!(n.as_i64(), Some(1), "{n}");
    for t in [0, 40, 80] {
        b.eval(&format!("__dmbd.setTime({t})"));
        b.frames();
    }
    b.assert_clean();
    b.open(&dir.join("plan.svg"));
    let walls = b.eval("document.querySelectorAll('line.wall').length");
    assert_eq!(walls.as_i64(), Some(4), "{walls}");
    b.assert_clean();
}
