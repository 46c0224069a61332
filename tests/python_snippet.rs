//! The README's Python snippets (its excerpt and the whole `docs/snippets/load_outputs.py`)
//! run on a real `--out` directory: `trajectories.csv` with pandas, `report.json` with json, a PNG of the paths
//! with matplotlib. Skipped (and passing) where the interpreter lacks pandas or
//! matplotlib; `DMBD_PYTHON` names another interpreter than `python3`.

use std::path::{Path, PathBuf};
use std::process::Command;

const SAMPLES: &str = "64";
const STEPS: &str = "20";

fn python() -> String {
    std::env::var("DMBD_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("dmbd-python-snippet-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The README's ```python block (it reads `out/trajectories.csv` and `out/report.json`).
fn readme_snippet() -> String {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme
        .find("```python\n")
        .expect("README has a python block")
        + 10;
    let end = start + readme[start..].find("```").unwrap();
    readme[start..end].to_string()
}

#[test]
fn python_snippet_loads_the_outputs_and_plots_the_paths() {
    let py = python();
    let has = Command::new(&py)
        .args(["-c", "import pandas, matplotlib"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        println!("skipped: `{py}` cannot import pandas and matplotlib (set DMBD_PYTHON)");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let work = scratch();
    let dir = work.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args([
            "world",
            "circ_swap_2",
            "--samples",
            SAMPLES,
            "--steps",
            STEPS,
        ])
        .args(["--threads", "2", "--out"])
        .arg(&dir)
        .current_dir(root)
        .output()
        .unwrap();
    // 0: the plan passed validation, 1: it did not; both wrote the outputs
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        dir.join("trajectories.csv").exists(),
        "--out writes the CSV"
    );
    let png = dir.join("paths.png");
    let o = Command::new(&py)
        .arg(root.join("docs/snippets/load_outputs.py"))
        .arg(&dir)
        .env("MPLBACKEND", "Agg")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    println!("{stdout}");
    assert!(
        stdout.contains("circ_swap_2") && stdout.contains("r0") && stdout.contains("r1"),
        "{stdout}"
    );
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 1000);
    // the README's own excerpt, run from the directory that holds `out/`
    let snippet = work.join("readme_snippet.py");
    std::fs::write(&snippet, readme_snippet()).unwrap();
    let o = Command::new(&py)
        .arg(&snippet)
        .current_dir(&work)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("r0 path") && stdout.contains("makespan"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&work);
}
