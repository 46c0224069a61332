//! CLI tests of execution and replanning: report sections, exit codes, bad parameters.

use std::path::PathBuf;
use std::process::Output;

mod common;
use common::{dmbd, run_world_text, tmpdir, world_text};

const QUICK: [&str; 4] = ["--samples", "32", "--steps", "6"];

fn quick_world(extra: &[&str]) -> Output {
    let mut args = vec!["world", "rect_swap_2.ron"];
    args.extend(QUICK);
    args.extend(extra);
    dmbd(&args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn world_reports_open_loop_execution_and_exit_code_follows_it() {
    let d = tmpdir("open");
    let o = quick_world(&["--out", d.to_str().unwrap()]);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    let ex = &r["execution"];
    assert_eq!(ex["mode"], "open-loop");
    assert!(ex["substeps"].as_u64().unwrap() >= 1);
    assert!(ex["contacts"].is_array());
    assert_eq!(ex["poses"].as_array().unwrap().len(), 2);
    assert_eq!(ex["poses"][0].as_array().unwrap().len(), 201);
    let ok = r["success"].as_bool().unwrap() && ex["success"].as_bool().unwrap();
    assert_eq!(o.status.code(), Some(if ok { 0 } else { 1 }));
    assert!(d.join("execution.svg").exists());
    let text = String::from_utf8_lossy(&quick_world(&[]).stdout).into_owned();
    assert!(text.contains("execution  open-loop in rapier2d"), "{text}");
}

#[test]
fn execute_none_leaves_the_section_out() {
    let o = quick_world(&["--execute", "none", "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r.get("execution").is_none());
}

#[test]
fn closed_loop_reports_replanning_cycles() {
    let o = quick_world(&[
        "--execute",
        "closed-loop",
        "--every",
        "50",
        "--replan-steps",
        "3",
        "--json",
    ]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["execution"]["mode"], "closed-loop");
    let cycles = r["replanning"]["cycles"].as_array().unwrap();
    // T = 200: replans at t = 50, 100, 150 (at least 5 steps left each time).
    let starts: Vec<u64> = cycles
        .iter()
        .map(|c| c["start_step"].as_u64().unwrap())
        .collect();
    assert_eq!(starts, [50, 100, 150]);
    assert_eq!(
        cycles[0]["poses"][0].as_array().unwrap().len(),
        151,
        "the first replan covers steps 50 … 200"
    );
}

#[test]
fn bad_execution_parameters_exit_2_naming_the_parameter() {
    for (args, needle) in [
        (vec!["--every", "0"], "--every"),
        (vec!["--replan-steps", "1"], "--replan-steps"),
        (vec!["--noise", "-0.5"], "noise"),
        (vec!["--perturb", "-1"], "perturb"),
        (vec!["--mismatch", "r9:wheelbase=1.1"], "r9"),
        (vec!["--mismatch", "r0:gravity=1.1"], "gravity"),
        (vec!["--mismatch", "r0:wheelbase=0"], "mismatch factor"),
        (vec!["--mismatch", "r0-wheelbase"], "ROBOT:PARAMETER=FACTOR"),
        (vec!["--stop", "r7:1:2"], "r7"),
        (vec!["--stop", "r0:1:-2"], "stop duration"),
        (vec!["--execute", "sideways"], "sideways"),
        (vec!["--swept", "65"], "--swept"),
        (vec!["--replan-margin", "-1"], "--replan-margin"),
        (vec!["--extend-horizon", "2000000"], "--extend-horizon"),
    ] {
        let o = quick_world(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
    let o = dmbd(&["replan", "rect_swap_2.ron", "--every", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--every"), "{}", stderr(&o));
}

fn world_file(tag: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let f = tmpdir(tag).join("w.ron");
    std::fs::write(&f, edit(world_text("rect_swap_2.ron"))).unwrap();
    f
}

#[test]
fn world_file_disturbances_are_checked_at_load() {
    let add = |section: &'static str| {
        move |t: String| {
            let i = t.rfind(')').unwrap();
            format!("{}  disturbances: {section},\n{}", &t[..i], &t[i..])
        }
    };
    let f = world_file("gust", add("Disturbances(gusts: 3.0)"));
    let o = dmbd(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("gusts"), "{}", stderr(&o));
    assert!(stderr(&o).contains("w.ron:"), "{}", stderr(&o));
    let f = world_file(
        "stopper",
        add("Disturbances(stops: [Stop(robot: \"ghost\", at_s: 1.0, duration_s: 2.0)])"),
    );
    let o = dmbd(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("ghost"), "{}", stderr(&o));
    let f = world_file("noisy", add("Disturbances(actuation_noise: 0.2)"));
    let o = dmbd(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn robots_overlapping_at_the_start_are_reported_before_planning() {
    // Put r1 where r0 starts.
    let text = world_text("rect_swap_2.ron").replacen(
        "start: [-25.0, -2.1855694e-6,",
        "start: [25.0, 0.5,",
        1,
    );
    assert!(text.contains("start: [25.0, 0.5,"), "the edit applies");
    let (code, err) = run_world_text("overlap", &text);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("overlap at t = 0"), "{err}");
    assert!(err.contains("r0 × r1"), "{err}");
}

#[test]
fn replan_writes_trials_and_a_summary() {
    let d = tmpdir("replan");
    let mut args = vec![
        "replan",
        "rect_swap_2.ron",
        "--trials",
        "2",
        "--every",
        "40",
        // the run ends at T (these small plans do not reach the goals, so an extension
        // would go on replanning past T)
        "--extend-horizon",
        "0",
    ];
    args.extend([
        "--replan-steps",
        "3",
        "--noise",
        "0.2",
        "--out",
        d.to_str().unwrap(),
    ]);
    args.extend(QUICK);
    let o = dmbd(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(d.join("trials.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["seed"], 1);
    assert!(lines[0]["open_loop"]["success"].is_boolean());
    assert_eq!(lines[0]["replan_cycles"], 4);
    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(md.contains("closed loop (rapier)"), "{md}");
    assert!(d.join("trial0_closed_loop.svg").exists());
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_backend_refuses_swept_collision_checks() {
    let f = world_file("swept-gpu", |t| {
        t.replace("per_robot: {})", "per_robot: {}, swept: 2)")
    });
    assert!(std::fs::read_to_string(&f).unwrap().contains("swept: 2"));
    let o = dmbd(&[
        "world",
        f.to_str().unwrap(),
        "--backend",
        "gpu",
        "--samples",
        "8",
        "--steps",
        "3",
        "--dmbd",
        "(profile: paper)",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("swept"), "{}", stderr(&o));
    // the CPU plans it
    let o = dmbd(&[
        "world",
        f.to_str().unwrap(),
        "--samples",
        "8",
        "--steps",
        "3",
        "--json",
    ]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
}
