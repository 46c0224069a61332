//! CLI tests: exit codes, outputs and error messages for bad input.

mod common;
use common::{dmbd, run_world_text, tmpdir, world_text};
use std::process::Output;

#[test]
fn world_command_writes_report_and_svg_and_exits_zero_on_success() {
    let d = tmpdir("ok");
    let o = dmbd(&[
        "world",
        "circ_swap_2.ron",
        "--samples",
        "128",
        "--steps",
        "60",
        "--out",
        d.to_str().unwrap(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("SUCCESS") && out.contains("report.json"),
        "{out}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    for key in [
        "world",
        "planner",
        "seed",
        "robots",
        "horizon",
        "denoising_steps",
        "samples_per_robot",
        "planning_time_s",
        "success",
        "goal_reached",
        "collisions",
        "rollouts",
        "threads",
        "backend",
        "trajectories",
    ] {
        assert!(r.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(r["robots"], 2);
    assert_eq!(r["denoising_steps"], 59);
    assert_eq!(r["rollouts"], 2 * 128 * 59);
    assert_eq!(r["collisions"]["robot_robot"], 0);
    assert_eq!(
        r["trajectories"][0]["states"].as_array().unwrap().len(),
        201
    );
    assert_eq!(
        r["trajectories"][0]["controls"].as_array().unwrap().len(),
        200
    );
    let svg = std::fs::read_to_string(d.join("plan.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("r0") && svg.contains("class=\"footprint\""));
    let csv = std::fs::read_to_string(d.join("trajectories.csv")).unwrap();
    assert!(csv.starts_with(dmbd::report::csv::HEADER), "{csv:.200}");
    // the summary leads with what a robotics user asks, of the executed trajectories
    assert_eq!(r["motion_source"], "executed");
    let ex_poses = &r["execution"]["poses"];
    for k in 0..2 {
        let m = &r["motion"][k];
        let t = m["time_to_goal_s"].as_f64().unwrap();
        assert!(t > 0.0 && t <= 20.0, "{m}");
        // the path is at least the straight line between start and goal (35 m)
        assert!(m["path_length_m"].as_f64().unwrap() > 34.0, "{m}");
        assert!(
            m["closest_robot"]["clearance_m"].as_f64().unwrap() > 0.0,
            "{m}"
        );
        assert!(m["closest_obstacle"].is_null(), "no obstacles: {m}");
        let p = ex_poses[k].as_array().unwrap();
        assert_eq!(p.len(), 201);
    }
    let makespan = r["makespan_s"].as_f64().unwrap();
    assert!(
        makespan
            >= r["motion"][0]["time_to_goal_s"]
                .as_f64()
                .unwrap()
                .max(r["motion"][1]["time_to_goal_s"].as_f64().unwrap())
    );
    assert!(out.contains("makespan"), "{out}");
    assert!(
        !out.contains("thread-s") && !out.contains("kernel"),
        "internals without -v: {out}"
    );
    // the roofline: counted flops over the plan's wall time against the measured peak of
    // the build that ran
    let t = &r["throughput"];
    let gflops = t["gflops"].as_f64().unwrap();
    let peak = t["machine_peak"]["gflops"].as_f64().unwrap();
    let flops = r["work"]["flops"].as_f64().unwrap();
    let time = r["planning_time_s"].as_f64().unwrap();
    assert!(gflops > 0.0 && peak > 0.0, "{t}");
    assert!((gflops - flops / time / 1e9).abs() < 1e-6 * gflops, "{t}");
    assert!((t["fraction_of_machine_peak"].as_f64().unwrap() - gflops / peak).abs() < 1e-9);
    assert_eq!(t["machine_peak"]["simd"], r["cpu_simd"]);
}

#[test]
fn roofline_command_measures_every_build_this_cpu_has() {
    let o = dmbd(&[
        "roofline",
        "--seconds",
        "0.05",
        "--bandwidth-mb",
        "8",
        "--threads",
        "1",
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let builds: Vec<&str> = v["peaks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            assert!(p["gflops"].as_f64().unwrap() > 0.0, "{p}");
            assert_eq!(p["threads"], 1);
            p["simd"].as_str().unwrap()
        })
        .collect();
    let want: Vec<&str> = dmbd::backend::supported_simd()
        .iter()
        .rev()
        .map(|s| s.name())
        .collect();
    assert_eq!(builds, want);
    assert!(v["bandwidth_gb_s"].as_f64().unwrap() > 0.0);
    // bad values exit 2 naming the flag
    let o = dmbd(&["roofline", "--seconds", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seconds"));
}

#[test]
fn json_flag_prints_the_report_and_failed_plan_exits_one() {
    // 2 steps of 2 samples cannot solve the swap: validation fails -> exit 1
    let o = dmbd(&[
        "world",
        "worlds/circ_swap_2.ron",
        "--samples",
        "2",
        "--steps",
        "2",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["success"], false);
    assert_eq!(r["goal_reached"][0], false);
}

#[test]
fn usage_errors_exit_two() {
    assert_eq!(dmbd(&["world"]).status.code(), Some(2));
    assert_eq!(dmbd(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(
        dmbd(&["world", "circ_swap_2.ron", "--planner", "nope"])
            .status
            .code(),
        Some(2)
    );
    let o = dmbd(&["world", "no_such_world.ron"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no_such_world.ron"));
    let o = dmbd(&["world", "circ_swap_2.ron", "--samples", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("samples"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = dmbd(&["world", "circ_swap_2.ron", "--steps", "1"]);
    assert_eq!(o.status.code(), Some(2));
    // a horizon whose candidates cannot fit in memory is refused, not an abort
    let o = dmbd(&["world", "circ_swap_2.ron", "--horizon", "1000000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("GiB"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn malformed_ron_names_file_line_and_column() {
    let text = world_text("circ_swap_2.ron").replacen("horizon:", "horizon: ,", 1);
    let (code, err) = run_world_text("malformed", &text);
    assert_eq!(code, 2);
    assert!(
        err.contains("w.ron:") && err.matches(':').count() >= 3,
        "{err}"
    );
}

#[test]
fn unknown_field_is_an_error_naming_it() {
    let text = world_text("circ_swap_2.ron").replacen("horizon:", "horizn: 3,\n  horizon:", 1);
    let (code, err) = run_world_text("unknown", &text);
    assert_eq!(code, 2);
    assert!(
        after_file(&err).starts_with(":6:3: Unexpected field named `horizn` in `World`"),
        "{err}"
    );
}

/// The part of an error after `w.ron` (the scratch file's name): `:LINE:COL: PATH: message`
/// for a value the world's checks refuse (at the field), `:LINE:COL: message` for what RON
/// itself refuses.
fn after_file(err: &str) -> &str {
    err.split_once("w.ron")
        .map_or(err, |(_, rest)| rest)
        .trim_end()
}

#[test]
fn impossible_values_are_rejected_with_the_field() {
    let base = world_text("rect_swap_2.ron");
    // (edited text, what follows the file name in the error)
    let cases: Vec<(String, &str)> = vec![
        (
            base.replacen("dt: 0.25", "dt: -0.25", 1),
            ":5:3: dt: must be a finite number > 0, got -0.25",
        ),
        (
            base.replacen("dt: 0.25", "dt: NaN", 1),
            ":5:3: dt: must be a finite number > 0, got NaN",
        ),
        (
            base.replacen("horizon: 200", "horizon: 0", 1),
            ":6:3: horizon: must be in 1..=1000000, got 0",
        ),
        (
            base.replacen("temperature: ", "temperature: -", 1),
            ":25:7: robots[0].temperature: must be a finite number > 0, got -",
        ),
        (
            base.replacen("wheelbase: 3.0", "wheelbase: inf", 1),
            ":13:25: robots[0].dynamics.wheelbase: must be a finite number > 0, got inf",
        ),
        (
            base.replacen("Bicycle(", "Unicycle(", 1),
            ":13:17: Unexpected variant named `Unicycle` in enum `Dynamics`",
        ),
        (
            base.replacen("attempts: 3", "attempts: 0", 1),
            ":46:3: attempts: must be at least 1",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        assert_ne!(text, &base, "case {i} did not change the text");
        let (code, err) = run_world_text(&format!("bad{i}"), text);
        assert_eq!(code, 2, "case {i}: {err}");
        assert!(after_file(&err).starts_with(want), "case {i}: {err}");
    }
}

#[test]
fn wrong_state_dimension_is_rejected() {
    let base = world_text("rect_swap_2.ron");
    let start = base.find("start: [").unwrap();
    let end = start + base[start..].find(']').unwrap();
    let text = format!("{}start: [1.0, 2.0{}", &base[..start], &base[end..]);
    let (code, err) = run_world_text("dims", &text);
    assert_eq!(code, 2);
    assert_eq!(
        after_file(&err),
        ":15:7: robots[0].start: Bicycle has 4 state entries (x, y, theta, v), got 2",
        "{err}"
    );
}

#[test]
fn unreachable_goal_floor_and_bad_zone_are_rejected() {
    let base = world_text("multi_floor_2.ron");
    // the ground robot (Bicycle, no elevator) asked to end on floor 5
    let idx = base.rfind("goal: [").unwrap();
    let end = idx + base[idx..].find(']').unwrap();
    let text = format!("{}goal: [0.0, 0.0, 5.0{}", &base[..idx], &base[end..]);
    let (code, err) = run_world_text("floor", &text);
    assert_eq!(code, 2);
    assert!(
        after_file(&err).starts_with(":48:7: robots[1].goal: goal floor z = 5 differs"),
        "{err}"
    );
    // a zone with min > max
    let zones = base.find("elevators:").unwrap();
    let text = format!(
        "{}{}",
        &base[..zones],
        base[zones..].replacen("x_min: -20.0", "x_min: 30.0", 1)
    );
    assert_ne!(text, base);
    let (code, err) = run_world_text("zone", &text);
    assert_eq!(code, 2);
    assert_eq!(
        after_file(&err),
        ":19:5: elevators[0]: min must not exceed max",
        "{err}"
    );
}

#[test]
fn check_command_summarises_a_world() {
    let o = dmbd(&["check", "parking.ron", "--seed", "1"]);
    assert_eq!(o.status.code(), Some(0));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("parking: 2 robots") && out.contains("blue"),
        "{out}"
    );
}

#[test]
fn view_regenerates_the_page_from_the_saved_report() {
    let d = tmpdir("view");
    let o = dmbd(&[
        "world",
        "multi_floor_2.ron",
        "--samples",
        "8",
        "--steps",
        "6",
        "--history",
        "2",
        "--out",
        d.to_str().unwrap(),
        "--gif",
        d.join("plan.gif").to_str().unwrap(),
    ]);
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let page = std::fs::read_to_string(d.join("index.html")).unwrap();
    assert!(page.contains("Content-Security-Policy"));
    let gif = std::fs::read(d.join("plan.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"), "not a GIF");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["history"]["every"], 2);
    assert_eq!(r["scene"]["floors"].as_array().unwrap().len(), 2);
    std::fs::remove_file(d.join("index.html")).unwrap();
    for arg in [d.clone(), d.join("report.json")] {
        let o = dmbd(&["view", arg.to_str().unwrap()]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(
            std::fs::read_to_string(d.join("index.html")).unwrap(),
            page,
            "view of {} differs from the page world wrote",
            arg.display()
        );
        // no graphical session in the tests: the page's URL to open by hand
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains("open file:///") && out.contains("index.html"),
            "{out}"
        );
    }
}

#[test]
fn worlds_lists_every_shipped_world_with_its_description() {
    let o = dmbd(&["worlds"]);
    assert_eq!(o.status.code(), Some(0));
    let out = String::from_utf8_lossy(&o.stdout);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "ron") {
            let stem = p.file_stem().unwrap().to_string_lossy().to_string();
            let w = dmbd::world::parse(&std::fs::read_to_string(&p).unwrap(), "w").unwrap();
            let line = out
                .lines()
                .find(|l| l.split_whitespace().next() == Some(stem.as_str()))
                .unwrap_or_else(|| panic!("{stem} missing from:\n{out}"));
            assert!(line.contains(&w.description), "{line}");
            assert!(
                line.contains(&format!("{} robots", w.robots.len())),
                "{line}"
            );
            n += 1;
        }
    }
    assert!(n >= 30, "{n} worlds");
    // team sizes in numeric order: circ_swap_8 before circ_swap_10
    let pos = |s: &str| out.find(&format!("  {s} ")).unwrap();
    assert!(pos("circ_swap_8") < pos("circ_swap_10"));
}

#[test]
fn an_unknown_world_says_where_it_was_looked_for_once() {
    let o = dmbd(&["world", "no_such_world"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("world `no_such_world` not found"), "{err}");
    assert!(err.contains("worlds/no_such_world.ron"), "{err}");
    assert!(err.contains("dmbd worlds"), "{err}");
    assert!(!err.contains("os error"), "{err}");
    let o = dmbd(&["check", "no_such_world"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn history_before_the_world_gets_a_hint() {
    let o = dmbd(&["world", "--history", "parking"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("dmbd world parking --history"), "{err}");
}

#[test]
fn view_of_missing_or_bad_reports_exits_2_naming_the_file() {
    let d = tmpdir("view-bad");
    let o = dmbd(&["view", d.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("report.json"), "{err}");
    let f = d.join("report.json");
    std::fs::write(&f, "{\"world\": ").unwrap();
    let o = dmbd(&["view", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(f.to_str().unwrap()) && err.contains("not a dmbd report"),
        "{err}"
    );
    std::fs::write(&f, "{\"world\": \"w\", \"planner\": \"dmbd\"}").unwrap();
    let o = dmbd(&["view", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no `scene` section"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn history_needs_dmbd() {
    let o = dmbd(&[
        "world",
        "circ_swap_2.ron",
        "--planner",
        "mbd",
        "--history",
        "--samples",
        "4",
        "--steps",
        "3",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--history"), "{err}");
}

/// `dmbd world circ_swap_2.ron` with these sizes and attempts, no execution.
fn swap_2_attempts(samples: usize, steps: usize, attempts: usize, json: bool) -> Output {
    let (samples, steps, attempts) = (samples.to_string(), steps.to_string(), attempts.to_string());
    let mut args = vec![
        "world",
        "circ_swap_2.ron",
        "--samples",
        &samples,
        "--steps",
        &steps,
        "--attempts",
        &attempts,
        "--execute",
        "none",
        // the paper's algorithm: its work per attempt is Σ_k S_k · (M − 1) rollouts
        "--dmbd",
        "(profile: paper)",
    ];
    if json {
        args.push("--json");
    }
    dmbd(&args)
}

#[test]
fn attempts_restart_a_failed_plan_and_are_reported() {
    // four samples and three steps never solve the swap: every attempt is made
    let o = swap_2_attempts(4, 3, 3, true);
    assert_eq!(o.status.code(), Some(1));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["attempts"], 3);
    assert_eq!(r["seed"], 0);
    assert_eq!(
        r["planner_seed"].as_u64().unwrap(),
        dmbd::experiment::attempt_seed(0, 2)
    );
    // three attempts' work: Σ_k S_k · (M − 1) rollouts each
    assert_eq!(r["rollouts"], 3 * 2 * 4 * 2);
    // each attempt's own time, which the total covers
    let times: Vec<f64> = r["attempt_times_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert_eq!(times.len(), 3);
    assert!(times.iter().all(|&t| t > 0.0));
    assert!(times.iter().sum::<f64>() <= r["planning_time_s"].as_f64().unwrap() + 1e-9);
    let text = String::from_utf8_lossy(&swap_2_attempts(4, 3, 2, false).stdout).to_string();
    assert!(text.contains("attempts   2"), "{text}");
    // a plan that passes on the first attempt stops there
    let o = swap_2_attempts(128, 60, 3, true);
    assert_eq!(o.status.code(), Some(0));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["attempts"], 1);
    assert_eq!(r["planner_seed"], 0);
    let o = dmbd(&["world", "circ_swap_2.ron", "--attempts", "0"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn check_prints_readable_values_and_warns_about_goals_in_obstacles() {
    // circ_swap_2 with an obstacle on robot 0's goal (−17.5, 0)
    let text = world_text("circ_swap_2.ron").replacen(
        "obstacles: [],",
        "obstacles: [Obstacle(x: -17.0, y: 0.5, z: 0.0, radius: 1.0)],",
        1,
    );
    let d = tmpdir("lint");
    let f = d.join("w.ron");
    std::fs::write(&f, text).unwrap();
    let o = dmbd(&["check", f.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "a warning does not stop a run: {out}"
    );
    assert!(
        out.contains("warning: robots[0] (r0): the goal (-17.5, 0) m overlaps obstacle[0]"),
        "{out}"
    );
    assert!(!out.contains("Some("), "Rust debug output: {out}");
    assert!(out.contains("goal (17.5, 0) m"), "{out}");
    // a clean world has no warning
    let o = dmbd(&["check", "parking"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!out.contains("warning"), "{out}");
    assert!(out.contains("heading -90°"), "{out}");
}

/// Run `dmbd ARGS` under `script` (a pseudo-terminal, as a user's shell) and return all it
/// drew; `None` where util-linux's `script` is missing.
fn on_a_terminal(args: &str) -> Option<String> {
    let log = tmpdir("tty").join("typescript");
    let cmd = format!("{} {args}", env!("CARGO_BIN_EXE_dmbd"));
    let o = std::process::Command::new("script")
        .args(["-qec", &cmd, log.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(std::process::Stdio::null())
        .output()
        .ok()?;
    o.status.code()?;
    std::fs::read_to_string(&log).ok()
}

#[test]
fn a_terminal_shows_planning_progress_and_json_or_a_pipe_does_not() {
    let Some(tty) = on_a_terminal("world circ_swap_2 --samples 64 --steps 30 --attempts 1") else {
        eprintln!("skipped: no `script` to make a pseudo-terminal");
        return;
    };
    assert!(
        tty.contains("denoising steps") && tty.contains("ETA"),
        "{tty}"
    );
    assert!(tty.contains("measuring the kernel"), "{tty}");
    let gif = tmpdir("tty-gif").join("p.gif");
    let tty = on_a_terminal(&format!(
        "world circ_swap_2 --samples 16 --steps 5 --attempts 1 --execute none --gif {}",
        gif.display()
    ))
    .unwrap();
    assert!(
        tty.contains("rendering the GIF") && tty.contains("frames"),
        "{tty}"
    );
    let json =
        on_a_terminal("world circ_swap_2 --samples 64 --steps 30 --attempts 1 --json").unwrap();
    assert!(!json.contains("denoising steps"), "{json}");
    // piped stderr (the other tests): no bar
    let o = dmbd(&["world", "circ_swap_2", "--samples", "64", "--steps", "30"]);
    assert!(String::from_utf8_lossy(&o.stderr).trim().is_empty());
}

#[test]
fn a_misspelt_field_inside_target_ess_is_refused() {
    let o = dmbd(&[
        "check",
        "circ_swap_2",
        "--dmbd",
        "(temperature: TargetEss(ess: 5.0, flor: true))",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("flor"));
}

#[test]
fn positional_obstacles_get_a_hint_about_named_fields() {
    let text = world_text("circ_swap_2.ron").replacen(
        "obstacles: [],",
        "obstacles: [(-7.0, 2.0, 0.0, 1.5)],",
        1,
    );
    let (code, err) = run_world_text("positional", &text);
    assert_eq!(code, 2);
    assert!(err.contains(":8:") && err.contains("named fields"), "{err}");
}

#[test]
fn a_plan_that_physics_contradicts_makes_the_next_attempt() {
    // r0 stands still in the execution from 2 s for 20 s (a disturbance the plan check
    // cannot see): every plan passes the check and fails in rapier2d, so each attempt
    // runs; the plan check sees between-step contacts itself, so without a disturbance
    // plans that physics contradicts are now rare (results/execution.md: none in 120)
    let run = |attempts: &str| {
        let o = dmbd(&[
            "world",
            "circ_swap_2",
            "--attempts",
            attempts,
            "--stop",
            "r0:2:20",
            "--json",
        ]);
        assert_eq!(o.status.code(), Some(1));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["success"], true, "the plan check passed");
        assert_eq!(r["execution"]["success"], false, "the execution failed");
        r["attempts"].as_u64().unwrap()
    };
    assert_eq!(run("1"), 1);
    assert_eq!(run("3"), 3, "every attempt was made");
    let o = dmbd(&[
        "world",
        "circ_swap_2",
        "--attempts",
        "2",
        "--stop",
        "r0:2:20",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("FAILED: the plan check passed, the execution in rapier2d failed"),
        "{out}"
    );
}
