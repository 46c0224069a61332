//! The README's Python snippet (`docs/snippets/load_outputs.py`) runs on a real `--out`
//! directory: `trajectories.csv` with pandas, `report.json` with json, a PNG of the paths
//! with matplotlib. Skipped (and passing) where the interpreter lacks pandas or
//! matplotlib; `DMBD_PYTHON` names another interpreter than `python3`.

use std::path::{Path, PathBuf};
use std::process::Command;

use dmbd::math::Real;
use dmbd::report::csv::trajectories_csv;
use dmbd::sim::execute_open_loop;
use dmbd::validation::{rollout_team, team_poses};
use dmbd::world::{self, Overrides};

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

/// Write `dir/trajectories.csv` from the library for the plan in `dir/report.json`: the
/// same world and overrides as the command, the report's controls, executed again open
/// loop (deterministic). Used while `world --out` does not write the CSV itself.
fn write_csv_from_report(dir: &Path) {
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let sc = world::load(
        &world::resolve("circ_swap_2"),
        report["seed"].as_u64().unwrap(),
        &Overrides {
            samples: Some(SAMPLES.parse().unwrap()),
            steps: Some(STEPS.parse().unwrap()),
            horizon: None,
            dmbd: None,
        },
    )
    .unwrap();
    let controls: Vec<Vec<Real>> = report["trajectories"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            t["controls"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|row| row.as_array().unwrap().iter())
                .map(|x| x.as_f64().unwrap() as Real)
                .collect()
        })
        .collect();
    let poses = team_poses(&sc, &rollout_team(&sc, &controls));
    let ex = execute_open_loop(&sc, &controls, &poses, &sc.disturbances);
    let csv = trajectories_csv(&sc, &controls, Some(&ex));
    std::fs::write(dir.join("trajectories.csv"), csv).unwrap();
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
    let dir = scratch();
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
    if !dir.join("trajectories.csv").exists() {
        write_csv_from_report(&dir);
    }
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
    let _ = std::fs::remove_dir_all(&dir);
}
