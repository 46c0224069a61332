//! Helpers shared by the CLI test files: run the `dmbd` binary, make a scratch directory,
//! read a shipped world and run an edited one.

// each test binary uses a part of these helpers
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the `dmbd` binary from the crate root with `args`, without a graphical session (so
/// `dmbd view` never opens a browser from a test).
pub fn dmbd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap()
}

/// A fresh, empty scratch directory unique to this test binary, process and `name`.
pub fn tmpdir(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.file_stem().unwrap().to_string_lossy().into_owned();
    let d = std::env::temp_dir().join(format!("dmbd-{bin}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The text of a shipped world file.
pub fn world_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name),
    )
    .unwrap()
}

/// Write `text` to a file and run `dmbd world FILE --samples 4 --steps 3`; returns
/// (code, stderr).
pub fn run_world_text(tag: &str, text: &str) -> (i32, String) {
    let d = tmpdir(tag);
    let f = d.join("w.ron");
    std::fs::write(&f, text).unwrap();
    let o = dmbd(&[
        "world",
        f.to_str().unwrap(),
        "--samples",
        "4",
        "--steps",
        "3",
    ]);
    (
        o.status.code().unwrap(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// What [`dmbd_measured`] saw of one run.
pub struct Measured {
    /// Exit code (None: killed, e.g. at the time limit).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error, without the peak-memory line.
    pub stderr: String,
    /// Peak resident set size of the process (MB), as it printed it (`DMBD_PEAK_RSS`).
    pub peak_mb: f64,
    /// Whether it was killed at the time limit.
    pub timed_out: bool,
}

/// Run the `dmbd` binary from the crate root with `args`, killed after `limit`, and read
/// its own peak memory (`DMBD_PEAK_RSS`: the process prints its `VmHWM` as it exits; a
/// parent's `wait4` figure would include the parent's memory at the fork).
pub fn dmbd_measured(args: &[&str], limit: std::time::Duration) -> Measured {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("DMBD_PEAK_RSS", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = r.read_to_string(&mut s);
            s
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let t0 = std::time::Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if !timed_out && t0.elapsed() > limit {
            let _ = child.kill();
            timed_out = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let err = err.join().unwrap();
    let mut peak_mb = f64::NAN;
    let mut stderr = String::new();
    for line in err.lines() {
        match line.strip_prefix("dmbd: peak RSS ") {
            Some(v) => peak_mb = v.trim_end_matches(" MB").parse().unwrap(),
            None => {
                stderr.push_str(line);
                stderr.push('\n');
            }
        }
    }
    Measured {
        code: status.code(),
        stdout: out.join().unwrap(),
        stderr,
        peak_mb,
        timed_out,
    }
}
