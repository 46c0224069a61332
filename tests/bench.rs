//! `dmbd bench`: outputs, summary counts, resume after truncation or a kill, the memory
//! budget, and exit code 2 on bad input. Tiny settings keep every run well under a second.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn dmbd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dmbd"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn run(args: &[&str]) -> Output {
    dmbd().args(args).output().unwrap()
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dmbd-bench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

/// (world, planner, seed) of every line; panics on a line that is not a JSON object.
fn keys(lines: &[String]) -> Vec<(String, String, u64)> {
    lines
        .iter()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            (
                v["world"].as_str().unwrap().to_string(),
                v["planner"].as_str().unwrap().to_string(),
                v["seed"].as_u64().unwrap(),
            )
        })
        .collect()
}

fn assert_each_once(lines: &[String], expected: usize) {
    let k = keys(lines);
    let unique: HashSet<_> = k.iter().cloned().collect();
    assert_eq!(k.len(), expected, "{lines:#?}");
    assert_eq!(unique.len(), expected, "a trial appears twice: {k:?}");
}

fn ok(o: &Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

const TINY: [&str; 4] = ["--samples", "8", "--steps", "3"];

#[test]
fn bench_writes_trials_summaries_and_plots_with_correct_counts() {
    let d = tmpdir("outputs");
    let out = d.to_str().unwrap();
    let mut args = vec![
        "bench",
        "circ_swap",
        "--n",
        "2,4",
        "--planners",
        "dmbd,mbd",
        "--trials",
        "3",
        "--samples-central",
        "64",
        "--out",
        out,
        // the paper's schedule alone (M − 1 = 2 denoising steps per plan)
        "--dmbd",
        "(profile: paper)",
    ];
    args.extend(TINY);
    let o = run(&args);
    ok(&o);

    let l = lines(&d.join("trials.jsonl"));
    assert_each_once(&l, 2 * 2 * 3);
    for line in &l {
        let v: Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["family"], "circ_swap");
        assert_eq!(v["overrides"]["samples"], 8);
        assert_eq!(v["overrides"]["steps"], 3);
        assert_eq!(v["overrides"]["dmbd"], "(profile:paper)");
        let n = v["n"].as_u64().unwrap();
        assert!(n == 2 || n == 4);
        assert_eq!(v["world"], format!("circ_swap_{n}"));
        match v["status"].as_str().unwrap() {
            "ok" => {
                assert!(v["success"].is_boolean());
                assert!(v["planning_time_s"].as_f64().unwrap() > 0.0);
                assert!(v["peak_rss_mb"].is_null() || v["peak_rss_mb"].as_f64().unwrap() > 0.0);
                assert_eq!(v["goal_distance"].as_array().unwrap().len(), n as usize);
                assert_eq!(v["final_cost"].as_array().unwrap().len(), n as usize);
                assert!(v["collisions"]["robot_robot"].is_u64());
                assert_eq!(v["denoising_steps"], 2);
            }
            // Baselines that do not apply yet are recorded, not crashed on.
            "skipped" => {
                assert_eq!(v["planner"], "mbd");
                assert!(v["skipped"].is_string());
            }
            s => panic!("unexpected status {s}: {line}"),
        }
    }
    // DMBD always applies to the swaps.
    assert!(
        l.iter()
            .filter(|x| x.contains("\"planner\":\"dmbd\""))
            .all(|x| x.contains("\"status\":\"ok\""))
    );

    let csv = std::fs::read_to_string(d.join("summary.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = rows.map(|r| r.split(',').collect()).collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for r in &rows {
        assert_eq!(r[col("trials")], "3");
        let run: u64 = r[col("run")].parse().unwrap();
        let skipped: u64 = r[col("skipped")].parse().unwrap();
        let successes: u64 = r[col("successes")].parse().unwrap();
        assert_eq!(run + skipped, 3);
        assert!(successes <= run);
        if run > 0 {
            let lo: f64 = r[col("ci95_low")].parse().unwrap();
            let hi: f64 = r[col("ci95_high")].parse().unwrap();
            let p: f64 = r[col("success_rate")].parse().unwrap();
            assert!(lo <= p && p <= hi && hi <= 1.0);
            let (tmin, tmed, tmax): (f64, f64, f64) = (
                r[col("time_min_s")].parse().unwrap(),
                r[col("time_median_s")].parse().unwrap(),
                r[col("time_max_s")].parse().unwrap(),
            );
            assert!(tmin <= tmed && tmed <= tmax);
        }
    }
    assert_eq!(
        rows.iter()
            .map(|r| (r[col("n")], r[col("planner")]))
            .collect::<Vec<_>>(),
        vec![("2", "dmbd"), ("2", "mbd"), ("4", "dmbd"), ("4", "mbd")]
    );

    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(
        md.contains("bench circ_swap --n 2,4 --planners dmbd,mbd"),
        "{md}"
    );
    assert!(
        md.contains("- machine: ") && md.contains(" cores · "),
        "{md}"
    );
    assert!(md.contains("backend cpu"), "{md}");
    assert!(md.contains("| 2 | dmbd | 3 |"), "{md}");
    assert!(md.contains("| 4 | mbd | 3 |"), "{md}");
    for svg in ["success.svg", "time.svg"] {
        let s = std::fs::read_to_string(d.join(svg)).unwrap();
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        assert!(s.contains("dmbd") && s.contains("mbd"), "{svg}");
        assert!(
            s.contains("<polyline"),
            "{svg} has a line per planner that ran"
        );
    }
    let page = std::fs::read_to_string(d.join("index.html")).unwrap();
    assert!(
        page.contains("Content-Security-Policy") && page.matches("<svg").count() >= 2,
        "index.html holds both plots inline"
    );
    assert!(page.contains("<td>dmbd</td>") && page.contains("<td>mbd</td>"));
    let _ = std::fs::remove_dir_all(&d);
}

fn resume_args(out: &str) -> Vec<&str> {
    let mut a = vec![
        "bench",
        "circ_swap",
        "--n",
        "2,4",
        "--planners",
        "dmbd",
        "--trials",
        "4",
        "--out",
        out,
    ];
    a.extend(TINY);
    a
}

#[test]
fn bench_resume_keeps_finished_trials_and_redoes_only_lost_ones() {
    let d = tmpdir("resume");
    let out = d.to_str().unwrap();
    let path = d.join("trials.jsonl");
    ok(&run(&resume_args(out)));
    let first = lines(&path);
    assert_each_once(&first, 8);

    // A kill in the middle of writing line 4: three whole lines and half a line.
    let cut = format!(
        "{}\n{}",
        first[..3].join("\n"),
        &first[3][..first[3].len() / 2]
    );
    std::fs::write(&path, cut).unwrap();
    let o = run(&resume_args(out));
    ok(&o);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("8 trials: 3 resumed, 5 run now"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let second = lines(&path);
    assert_eq!(second[..3], first[..3], "finished trials were recomputed");
    assert_each_once(&second, 8);

    // A deleted middle line is redone; every other line stays byte for byte.
    let mut kept = second.clone();
    let gone = kept.remove(5);
    std::fs::write(&path, kept.join("\n") + "\n").unwrap();
    ok(&run(&resume_args(out)));
    let third = lines(&path);
    assert_eq!(third[..7], kept[..], "finished trials were recomputed");
    assert_each_once(&third, 8);
    assert_eq!(keys(&third[7..]), keys(std::slice::from_ref(&gone)));

    // Nothing left to do: the file is untouched and the summaries are rebuilt.
    std::fs::remove_file(d.join("summary.md")).unwrap();
    ok(&run(&resume_args(out)));
    assert_eq!(lines(&path), third);
    assert!(d.join("summary.md").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bench_killed_mid_sweep_loses_no_finished_trial() {
    let d = tmpdir("kill");
    let out = d.to_str().unwrap();
    let path = d.join("trials.jsonl");
    let args = [
        "bench",
        "circ_swap",
        "--n",
        "2",
        "--planners",
        "dmbd",
        "--trials",
        "100",
        "--samples",
        "128",
        "--steps",
        "30",
        "--out",
        out,
    ];
    let mut child = dmbd()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(&path)
        .map(|t| t.lines().count() < 3)
        .unwrap_or(true)
        && t0.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL: harsher than Ctrl-C
    child.wait().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // Only whole lines count as finished.
    let finished: Vec<String> = text
        .split_inclusive('\n')
        .filter(|l| l.ends_with('\n'))
        .map(|l| l.trim_end().to_string())
        .collect();
    assert!(finished.len() >= 3);
    assert!(finished.len() < 100, "the sweep ended before the kill");

    let o = run(&args);
    ok(&o);
    let after = lines(&path);
    assert_eq!(
        after[..finished.len()],
        finished[..],
        "finished trials were recomputed"
    );
    assert_each_once(&after, 100);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bench_over_budget_configurations_are_recorded_as_skipped_then_run_when_allowed() {
    let d = tmpdir("budget");
    let out = d.to_str().unwrap();
    let path = d.join("trials.jsonl");
    let mut args = vec![
        "bench",
        "circ_swap",
        "--n",
        "2",
        "--planners",
        "dmbd",
        "--trials",
        "2",
        "--out",
        out,
    ];
    args.extend(TINY);
    let mut tight = args.clone();
    tight.extend(["--budget-mb", "10"]);
    ok(&run(&tight));
    let l = lines(&path);
    assert_each_once(&l, 2);
    for line in &l {
        let v: Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["status"], "skipped");
        assert!(
            v["skipped"]
                .as_str()
                .unwrap()
                .starts_with("over memory budget"),
            "{line}"
        );
        assert!(v["estimated_mb"].as_f64().unwrap() > 10.0);
    }
    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(md.contains("2 skipped: over memory budget"), "{md}");

    // With room, the skipped trials are decided again and run, each exactly once.
    ok(&run(&args));
    let l = lines(&path);
    assert_each_once(&l, 2);
    assert!(l.iter().all(|x| x.contains("\"status\":\"ok\"")), "{l:#?}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bench_bad_input_exits_2_before_writing_anything() {
    let d = tmpdir("bad");
    let out = d.join("never");
    let out = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["no_such_family"], "unknown world family"),
        (vec!["circ_swap", "--n", "2.."], "bad --n"),
        (vec!["circ_swap", "--n", "two"], "bad --n"),
        (vec!["circ_swap", "--n", "1"], "N ≥ 2"),
        (vec!["multi_floor", "--n", "2,3"], "even N"),
        (vec!["parking", "--n", "3"], "single world"),
        (vec!["circ_swap", "--planners", "dmbd,nope"], "nope"),
        (vec!["circ_swap", "--trials", "0"], "trials"),
        (vec!["circ_swap", "--n", "2", "--samples", "0"], "samples"),
        (vec!["circ_swap", "--budget-mb", "-1"], ""),
    ] {
        let mut a = vec!["bench"];
        a.extend(args.iter().copied());
        a.extend(["--out", out]);
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: {err}");
        assert!(!Path::new(out).exists(), "{a:?} wrote output");
    }
    let _ = std::fs::remove_dir_all(&d);
}
