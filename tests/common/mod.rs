//! Helpers shared by the CLI test files: run the `dmbd` binary, make a scratch directory.

use std::path::PathBuf;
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
