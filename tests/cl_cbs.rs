//! CL-CBS instances (issue 16): the import's mapping field by field on a hand-made
//! instance, malformed instances (exit 2 naming the field), the goal-heading term (reference
//! path against the lane kernel) and heading tolerance, and every sample instance importing
//! and loading: the copies in tests/data/cl_cbs/ always, the whole development sample under
//! /work/shared/benchmarks/cl_cbs when it is there.

use std::path::{Path, PathBuf};
use std::process::Command;

use dmbd::backend::lanes::{L, lane_costs};
use dmbd::cost::Term;
use dmbd::dynamics::Dynamics;
use dmbd::geometry::Footprint;
use dmbd::import::cl_cbs::{self, HEADING_TOLERANCE, Rule};
use dmbd::math::Pose;
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::validation::goal_checks;
use dmbd::world::{self, Overrides, Scenario};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

const HAND_MADE: &str = "\
agents:
  - start: [5, 5, 0]
    name: car_a
    goal: [25, 5, 1.57]
  - start: [5, 15, 3.14]
    name: car_b
    goal: [5, 25, -1.57]
map:
  dimensions: [30, 40]
  obstacles:
    - [15.5, 20.25]
    - [-1, -1]
";

fn tmp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmbd_cl_cbs_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn dmbd(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn hand_made_instance_maps_every_field_as_documented() {
    let p = tmp("hand_made.yaml", HAND_MADE);
    let w = cl_cbs::import(&p).unwrap();
    assert_eq!(w.name, "hand_made");
    let rule = Rule::default();
    assert_eq!(w.dt, 0.25);
    // longest start–goal distance: car_a 20 m → (20 / 2 + 10) / 0.25 = 80 steps
    assert_eq!(w.horizon, 80);
    assert_eq!(w.horizon, rule.horizon(20.0));
    assert_eq!(w.diffusion, rule.diffusion);
    // the placeholder outside the map is dropped, the other is a 0.8 m circle
    assert_eq!(w.obstacles.len(), 1);
    let o = w.obstacles[0];
    assert_eq!((o.x, o.y, o.z, o.radius), (15.5, 20.25, 0.0, 0.8));
    assert!(w.elevators.is_empty());
    assert_eq!(w.success.goal_tolerance, 1.0);
    assert_eq!(w.success.heading_tolerance, Some(HEADING_TOLERANCE));
    assert_eq!(w.robots.len(), 2);
    let a = &w.robots[0];
    assert_eq!(a.name, "car_a");
    let Dynamics::Bicycle {
        wheelbase,
        max_accel,
        max_steer,
        max_speed,
    } = a.dynamics
    else {
        panic!("{:?}", a.dynamics)
    };
    // minimum turning radius wheelbase / tan(max_steer) = 3 m
    assert!((wheelbase / max_steer.tan() - 3.0).abs() < 1e-5);
    assert_eq!((max_accel, max_speed), (1.0, 5.0));
    let Footprint::Rect {
        length,
        width,
        rear,
        height,
    } = a.footprint
    else {
        panic!("{:?}", a.footprint)
    };
    assert_eq!((length, width, height), (3.0, 2.0, 0.0));
    // 1 m behind the rear axle, 2 m ahead
    assert!((rear * length - 1.0).abs() < 1e-6);
    assert!(((1.0 - rear) * length - 2.0).abs() < 1e-6);
    assert_eq!(a.start, vec![5.0, 5.0, 0.0, 0.0]);
    assert_eq!(a.goal, Some(vec![25.0, 5.0]));
    assert_eq!(a.goal_heading, Some(1.57));
    assert_eq!(w.robots[1].goal_heading, Some(-1.57));
    assert_eq!(a.samples, 500);
    let bounds = a.costs.iter().find_map(|t| match t {
        Term::Boundary {
            x_min,
            x_max,
            y_min,
            y_max,
            body,
            ..
        } => Some((*x_min, *x_max, *y_min, *y_max, *body)),
        _ => None,
    });
    assert_eq!(
        bounds,
        Some((
            Some(0.0),
            Some(30.0),
            Some(0.0),
            Some(40.0),
            cl_cbs::BODY_BOUNDARY
        ))
    );
    assert_eq!(w.attempts, Some(3));
    // the default profile's repair phase, deepening after 2 rounds in a row, written out
    // so that an imported world keeps its settings when the default moves
    let repair = w.dmbd.and_then(|d| d.repair).unwrap();
    assert_eq!(repair.deepen, 2);
    assert_eq!(repair, dmbd::settings::DmbdSettings::default().repair);
    assert!(
        a.costs
            .iter()
            .any(|t| matches!(t, Term::GoalHeading { last: Some(25), .. }))
    );
    // the RON world reads back as the same world, and loads
    let text = world::to_ron(&w);
    assert_eq!(world::parse(&text, "x.ron").unwrap(), w);
    let sc = world::build(w, &p, 0).unwrap();
    assert_eq!(sc.robots[0].goal_heading, Some(1.57));
    assert_eq!(sc.settings.repair.deepen, 2);
}

/// Final poses of the hand-made instance's cars at their goals, car_a's heading `da` off.
fn at_goals(sc: &Scenario, da: f32) -> Vec<Pose> {
    sc.robots
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let g = r.goal.unwrap();
            Pose {
                x: g[0],
                y: g[1],
                theta: r.goal_heading.unwrap() + if k == 0 { da } else { 0.0 },
                z: 0.0,
            }
        })
        .collect()
}

#[test]
fn heading_tolerance_decides_the_goal_check() {
    let p = tmp("tolerance.yaml", HAND_MADE);
    let sc = cl_cbs::load(&p, 0, &Overrides::default()).unwrap();
    let tol = HEADING_TOLERANCE;
    let (ok, _, _) = goal_checks(&sc, &at_goals(&sc, 0.9 * tol));
    assert_eq!(ok, vec![Some(true), Some(true)]);
    let (ok, _, _) = goal_checks(&sc, &at_goals(&sc, -1.1 * tol));
    assert_eq!(ok, vec![Some(false), Some(true)]);
    // wrapped: a full turn more is the same heading
    let (ok, _, _) = goal_checks(&sc, &at_goals(&sc, 2.0 * std::f32::consts::PI + 0.5 * tol));
    assert_eq!(ok, vec![Some(true), Some(true)]);
    // without a tolerance, headings are not checked
    let mut sc2 = sc.clone();
    sc2.success.heading_tolerance = None;
    let (ok, _, _) = goal_checks(&sc2, &at_goals(&sc2, 3.0));
    assert_eq!(ok, vec![Some(true), Some(true)]);
}

#[test]
fn malformed_instances_exit_2_naming_the_field() {
    let cases: [(&str, String, &str); 5] = [
        (
            "short_goal.yaml",
            HAND_MADE.replace("goal: [5, 25, -1.57]", "goal: [5, 25]"),
            "agents[1].goal",
        ),
        (
            "no_agents.yaml",
            "map:\n  dimensions: [10, 10]\n".into(),
            "missing field `agents`",
        ),
        (
            "text.yaml",
            HAND_MADE.replace("start: [5, 5, 0]", "start: [5, five, 0]"),
            "agents[0].start[1]",
        ),
        (
            "unknown.yaml",
            HAND_MADE.replace("    name: car_a\n", "    name: car_a\n    colour: red\n"),
            "unknown field `colour`",
        ),
        (
            "bad_map.yaml",
            HAND_MADE.replace("dimensions: [30, 40]", "dimensions: [30, -40]"),
            "map.dimensions",
        ),
    ];
    for (name, text, want) in cases {
        let p = tmp(name, &text);
        let f = p.to_str().unwrap();
        for args in [vec!["import", "cl-cbs", f], vec!["world", f]] {
            let (code, _, err) = dmbd(&args);
            assert_eq!(code, 2, "{args:?}: {err}");
            assert!(err.contains(want), "{args:?}: want {want:?} in {err}");
            assert!(err.contains(name), "{args:?}: the file is named: {err}");
        }
    }
    // the YAML parser's position: line and column of the short goal
    let p = tmp(
        "position.yaml",
        &HAND_MADE.replace("goal: [5, 25, -1.57]", "goal: [5, 25]"),
    );
    let e = cl_cbs::import(&p).unwrap_err().to_string();
    assert!(e.contains("position.yaml:7:11: agents[1].goal"), "{e}");
}

#[test]
fn import_writes_a_ron_world_that_loads() {
    let p = tmp("cli.yaml", HAND_MADE);
    let out = p.with_extension("ron");
    let (code, _, err) = dmbd(&[
        "import",
        "cl-cbs",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let sc = world::load(&out, 0, &Overrides::default()).unwrap();
    assert_eq!(sc.robots.len(), 2);
    assert_eq!(sc.success.heading_tolerance, Some(HEADING_TOLERANCE));
    let (code, text, _) = dmbd(&["import", "cl-cbs", p.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert_eq!(text, std::fs::read_to_string(&out).unwrap());
    // and `check` takes the YAML directly, with the size overrides
    let (code, text, err) = dmbd(&["check", p.to_str().unwrap(), "--horizon", "40"]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("T = 40"), "{text}");
}

#[test]
fn goal_heading_without_a_goal_heading_is_refused() {
    let p = tmp("refuse.yaml", HAND_MADE);
    let mut w = cl_cbs::import(&p).unwrap();
    w.robots[1].goal_heading = None;
    let e = world::build(w, &p, 0).unwrap_err().to_string();
    assert!(
        e.contains("robots[1].costs[2]") && e.contains("goal_heading"),
        "{e}"
    );
}

/// The reference path and the lane kernel agree on imported worlds, whose robots carry
/// `GoalHeading` terms and walls (`Boundary` with a body part), on the heading term alone,
/// and on walls alone (a box and a disc).
#[test]
fn goal_heading_term_matches_between_reference_and_lanes() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(16);
    let p = tmp("kernels.yaml", HAND_MADE);
    let full = cl_cbs::load(&p, 0, &Overrides::default()).unwrap();
    let mut only = full.clone();
    for r in &mut only.robots {
        r.costs = vec![Term::GoalHeading {
            weight: 3.0,
            last: Some(30),
        }];
    }
    // walls tight enough that random controls reach beyond them, for a box and a disc
    let mut walls = full.clone();
    for r in &mut walls.robots {
        r.costs = vec![Term::Boundary {
            weight: 1.0,
            body: 7.0,
            x_min: Some(4.0),
            x_max: Some(26.0),
            y_min: Some(3.0),
            y_max: None,
        }];
    }
    walls.robots[1].footprint = Footprint::Circle { radius: 0.9 };
    for sc in [&full, &only, &walls] {
        for scale in [0.3f32, 2.0] {
            let entries = (0..sc.robots.len())
                .map(|k| {
                    let lp = LocalProblem::from_scenario(sc, k);
                    let u: Vec<f32> = (0..lp.control_len())
                        .map(|_| rng.random_range(-scale..scale))
                        .collect();
                    BroadcastEntry::new(lp.name.clone(), lp.footprint, lp.rollout_poses(&u))
                })
                .collect();
            let b = Broadcast::new(0, entries);
            for k in 0..sc.robots.len() {
                let lp = LocalProblem::from_scenario(sc, k);
                let others = lp.neighbours(&b);
                let len = lp.control_len();
                let cands: Vec<Vec<f32>> = (0..L)
                    .map(|_| (0..len).map(|_| rng.random_range(-scale..scale)).collect())
                    .collect();
                let mut lanes = vec![0.0; len * L];
                for (l, c) in cands.iter().enumerate() {
                    for (j, &x) in c.iter().enumerate() {
                        lanes[j * L + l] = x;
                    }
                }
                let got = lane_costs(&lp, &lanes, &others, &mut WorkCounts::default());
                if std::ptr::eq(sc, &walls) && scale > 1.0 {
                    assert!(got.iter().any(|&c| c > 0.0), "the walls are reached");
                }
                for (l, c) in cands.iter().enumerate() {
                    let want = lp.candidate_cost(c, &others, &mut WorkCounts::default());
                    assert!(
                        (got[l] - want).abs() <= 1e-5 * (1.0 + want.abs()),
                        "robot {k} lane {l}: {} vs {want}",
                        got[l]
                    );
                }
            }
        }
    }
    // the term's value: zero controls keep the start heading for all 30 window steps
    let lp = LocalProblem::from_scenario(&only, 0);
    let zero = vec![0.0; lp.control_len()];
    let c = lp.candidate_cost(
        &zero,
        &lp.neighbours(&Broadcast::new(0, Vec::new())),
        &mut WorkCounts::default(),
    );
    let want = 3.0 * 30.0 * (1.0 - (0.0f32 - 1.57).cos());
    assert!((c - want).abs() < 1e-4 * want, "{c} vs {want}");
}

fn yaml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            yaml_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "yaml")
            && p.file_name() != Some("config.yaml".as_ref())
        {
            out.push(p);
        }
    }
}

#[test]
fn sample_instances_import_and_load() {
    let mut files = Vec::new();
    yaml_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cl_cbs"),
        &mut files,
    );
    assert_eq!(files.len(), 4);
    let shared = Path::new("/work/shared/benchmarks/cl_cbs");
    if shared.is_dir() {
        let before = files.len();
        yaml_files(shared, &mut files);
        assert_eq!(
            files.len() - before,
            23,
            "the development sample has 23 instances"
        );
    }
    for f in &files {
        let sc = cl_cbs::load(f, 0, &Overrides::default())
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(!sc.robots.is_empty(), "{}", f.display());
        assert!(sc.horizon > 40, "{}", f.display());
        assert!(
            dmbd::validation::initial_overlaps(&sc).is_empty(),
            "{}: cars overlap at t = 0",
            f.display()
        );
    }
}

#[test]
fn every_command_that_takes_a_world_takes_an_instance() {
    let inst = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/cl_cbs/map_50by50_obst0_agents10_ex1.yaml");
    let out = std::env::temp_dir().join(format!("dmbd-cl-cbs-replan-{}", std::process::id()));
    let (code, _, err) = dmbd(&[
        "replan",
        inst.to_str().unwrap(),
        "--trials",
        "1",
        "--samples",
        "16",
        "--steps",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.join("summary.md").exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// `--cl-cbs-schedule`: the plan in the CL-CBS solver's output layout, every agent's states
/// equal to the report's planned trajectory, with the statistics the layout names.
#[test]
fn a_plan_exports_in_the_solvers_output_layout() {
    let dir = std::env::temp_dir().join(format!("dmbd-clcbs-schedule-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("output.yaml");
    let inst = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/cl_cbs/map_50by50_obst25_agents10_ex0.yaml");
    let (code, out, err) = dmbd(&[
        "world",
        inst.to_str().unwrap(),
        "--samples",
        "64",
        "--steps",
        "10",
        "--execute",
        "none",
        "--json",
        "--cl-cbs-schedule",
        f.to_str().unwrap(),
    ]);
    assert!(code == 0 || code == 1, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let y: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    let stats = &y["statistics"];
    for k in ["cost", "makespan", "flowtime", "runtime", "dt", "success"] {
        assert!(stats.get(k).is_some(), "statistics.{k}");
    }
    assert_eq!(stats["success"].as_bool(), r["success"].as_bool());
    let horizon = r["horizon"].as_u64().unwrap() as usize;
    for (k, tr) in r["trajectories"].as_array().unwrap().iter().enumerate() {
        let name = tr["name"].as_str().unwrap();
        assert_eq!(name, format!("agent{k}"));
        let states = y["schedule"][name].as_sequence().unwrap();
        assert_eq!(states.len(), horizon + 1);
        for (t, s) in states.iter().enumerate() {
            let st = &tr["states"][t];
            assert_eq!(s["t"].as_u64(), Some(t as u64));
            for (field, i) in [("x", 0), ("y", 1)] {
                let (a, b) = (s[field].as_f64().unwrap(), st[i].as_f64().unwrap());
                assert!(
                    (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                    "{name} t {t} {field}"
                );
            }
            let yaw = s["yaw"].as_f64().unwrap();
            assert!(yaw > -std::f64::consts::PI && yaw <= std::f64::consts::PI);
        }
    }
}

/// `bench DIR`: every instance of a folder tree once, one row per set, resumed on a rerun;
/// flags that do not apply are refused.
#[test]
fn bench_over_a_folder_of_instances_summarises_per_set_and_resumes() {
    let root = std::env::temp_dir().join(format!("dmbd-clcbs-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cl_cbs");
    let tree = root.join("instances");
    for (set, file) in [
        (
            "map50by50/agents10/empty",
            "map_50by50_obst0_agents10_ex1.yaml",
        ),
        (
            "map50by50/agents10/obstacle",
            "map_50by50_obst25_agents10_ex0.yaml",
        ),
        // agent7 starts touching obstacle[22]: infeasible, not a failure
        (
            "map50by50/agents20/obstacle",
            "map_50by50_obst25_agents20_ex0.yaml",
        ),
    ] {
        std::fs::create_dir_all(tree.join(set)).unwrap();
        std::fs::copy(data.join(file), tree.join(set).join(file)).unwrap();
    }
    std::fs::write(tree.join("config.yaml"), "carWidth: 2.0\n").unwrap();
    let out = root.join("out");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = [
            "bench",
            tree.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend(
            ["--samples", "32", "--steps", "5"]
                .iter()
                .map(|s| s.to_string()),
        );
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        dmbd(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (code, stdout, err) = run(&[]);
    assert_eq!(code, 0, "{err}");
    let lines = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 3, "{lines}");
    for l in lines.lines() {
        let t: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(t["status"], "ok", "{l}");
        assert!(t["planning_time_s"].as_f64().unwrap() > 0.0);
        assert!(t["max_attempt_time_s"].as_f64().unwrap() > 0.0);
        assert!(
            t["max_attempt_time_s"].as_f64() <= t["planning_time_s"].as_f64(),
            "{l}"
        );
        assert!(t["inside_map"].is_boolean() && t["plan_valid"].is_boolean());
        let infeasible = t["infeasible"].as_str();
        if t["agents"] == 20 {
            // one attempt: a start that collides fails every attempt the same way
            assert!(infeasible.is_some_and(|s| s.contains("agent7")), "{l}");
            assert_eq!(t["attempts"], 1, "{l}");
        } else {
            assert_eq!(t["agents"], 10);
            assert!(infeasible.is_none(), "{l}");
        }
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("| map50by50/agents10/empty | 10 | 1 |"), "{md}");
    assert!(
        md.contains("| map50by50/agents10/obstacle | 10 | 1 |"),
        "{md}"
    );
    // not counted: no feasible instance in the set, one infeasible
    assert!(
        md.contains("| map50by50/agents20/obstacle | 20 | 1 | 0/0 | — | 0/0 | 1 |"),
        "{md}"
    );
    assert!(md.contains("| infeasible start: "), "{md}");
    assert_eq!(
        stdout,
        md + &format!(
            "outputs: {}, {}, {} (3 instances)\n",
            out.join("trials.jsonl").display(),
            out.join("summary.md").display(),
            out.join("summary.csv").display()
        )
    );
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    // a rerun resumes: nothing planned again
    let (code, _, err) = run(&[]);
    assert_eq!(code, 0);
    assert!(!err.contains("[1/3]"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    for bad in [
        &["--n", "10"][..],
        &["--planners", "mbd"],
        &["--trials", "3"],
    ] {
        let (code, _, err) = run(bad);
        assert_eq!(code, 2, "{bad:?}");
        assert!(
            err.contains("does not apply to a folder of instances"),
            "{err}"
        );
    }
}
