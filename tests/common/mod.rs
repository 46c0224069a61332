//! Helpers shared by the CLI test files: run the `dmbd` binary, make a scratch directory,
//! read a shipped world and run an edited one.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the `dmbd` binary from the crate root with `args`.
pub fn dmbd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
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
