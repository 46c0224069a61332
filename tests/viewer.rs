//! The viewer's data path: `report.json`'s `scene` and `history`, the page built from a run
//! or read back by `dmbd view`, the optional execution and replanning inputs, and the GIF.

use std::path::Path;
use std::sync::Arc;

use dmbd::backend::cpu::{CpuBackend, Kernel};
use dmbd::experiment::{Outcome, RunOptions, plan_world, plan_world_with};
use dmbd::planner::PlannerKind;
use dmbd::settings::DmbdSettings;
use dmbd::viewer::gif::{GifOptions, render_gif};
use dmbd::viewer::page::{PageData, delta_decode, delta_encode};
use dmbd::viewer::{
    ExecutionContact, ViewerCycle, ViewerError, ViewerExecution, ViewerInput, index_html,
};
use dmbd::world::{self, Overrides, Scenario};

fn scenario(name: &str, samples: usize, steps: usize) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    world::load(
        &path,
        0,
        &Overrides {
            samples: Some(samples),
            steps: Some(steps),
            horizon: None,
            dmbd: None,
        },
    )
    .unwrap()
}

fn backend() -> Arc<CpuBackend> {
    Arc::new(CpuBackend::with_kernel(2, Kernel::Lanes).unwrap())
}

fn run(name: &str, history_every: usize) -> Outcome {
    plan_world_with(
        &scenario(name, 16, 10),
        PlannerKind::Dmbd,
        backend(),
        RunOptions { history_every },
    )
    .unwrap()
}

/// The page's embedded data, parsed back.
fn embedded(html: &str) -> serde_json::Value {
    let start = html.find("id=\"dmbd-data\">").unwrap() + "id=\"dmbd-data\">".len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end]).unwrap()
}

#[test]
fn keeping_the_history_leaves_the_plan_bit_identical() {
    // the paper's schedule alone, and the default settings with their repair phase
    for paper in [true, false] {
        let mut sc = scenario("multi_floor_2.ron", 16, 10);
        if paper {
            sc.settings = DmbdSettings::paper();
        }
        history_is_a_side_channel(&sc);
    }
}

fn history_is_a_side_channel(sc: &Scenario) {
    let plain = plan_world(sc, PlannerKind::Dmbd, backend()).unwrap();
    let kept = plan_world_with(
        sc,
        PlannerKind::Dmbd,
        backend(),
        RunOptions { history_every: 3 },
    )
    .unwrap();
    let traj = |o: &Outcome| {
        o.report
            .trajectories
            .iter()
            .map(|t| (t.controls.clone(), t.states.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(traj(&plain), traj(&kept));
    assert_eq!(plain.report.scene, kept.report.scene);
    assert!(plain.report.history.is_none());
    let h = kept.report.history.as_ref().unwrap();
    assert_eq!(h.every, 3);
    // the initial noise, every third step, the schedule's last (9 reverse steps) and the
    // plan's (after the repair phase, if one ran)
    let steps: Vec<usize> = h.steps.iter().map(|s| s.step).collect();
    let n = kept.report.denoising_steps;
    let mut want: Vec<usize> = (0..=n).step_by(3).chain([9, n]).collect();
    want.sort_unstable();
    want.dedup();
    assert_eq!(steps, want);
    // the last kept iterate is the plan itself
    let last = h.steps.last().unwrap();
    for (k, poses) in kept.report.scene.poses.iter().enumerate() {
        assert_eq!(last.poses[k].len(), poses.len());
        for (a, b) in last.poses[k].iter().zip(poses) {
            assert_eq!([a[0], a[1], a[2]], [b[0], b[1], b[3]]);
        }
    }
}

#[test]
fn scene_holds_floors_zones_and_millimetre_poses() {
    let o = run("multi_floor_2.ron", 0);
    let s = &o.report.scene;
    assert_eq!(s.floors, vec![0.0, 5.0]);
    assert_eq!(s.elevators.len(), 4);
    assert_eq!(s.robots.len(), 2);
    assert_eq!(s.poses[0].len(), o.report.horizon + 1);
    for p in s.poses.iter().flatten() {
        for v in p {
            assert!(
                ((v * 1000.0).round() / 1000.0 - v).abs() < 1e-6,
                "{v} is not rounded"
            );
        }
    }
    let [x0, y0, x1, y1] = s.bounds;
    for o in &s.obstacles {
        assert!(o.x - o.radius >= x0 && o.x + o.radius <= x1 && o.y >= y0 && o.y <= y1);
    }
}

#[test]
fn report_round_trips_through_view() {
    let mut o = run("multi_floor_2.ron", 4);
    // A timing whose shortest spelling serde_json's fast float parser reads back one ulp
    // off (it needs the `float_roundtrip` feature); the measured time would hit such a value
    // in about one run in nine.
    o.report.planning_time_s = 1.866_303_776_497_885_4;
    let json = o.report.to_json();
    let (input, warnings) =
        ViewerInput::from_report_json(&json, Path::new("out/report.json")).unwrap();
    assert!(warnings.is_empty());
    assert_eq!(input, o.report.viewer_input());
    assert_eq!(index_html(&input), index_html(&o.report.viewer_input()));
}

#[test]
fn report_keeps_numeric_rows_on_one_line() {
    let o = run("circ_swap_2.ron", 0);
    let json = o.report.to_json();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["robots"], 2);
    // one line per pose row, not per number
    let lines = json.lines().count();
    assert!(lines < 200, "{lines} lines");
    let names = serde_json::to_string(&o.report.robot_names).unwrap();
    assert!(
        json.contains(&format!("\"robot_names\": {names}")),
        "{names} is not on one line"
    );
}

#[test]
fn bad_reports_are_named_errors() {
    let p = Path::new("some/report.json");
    let e = ViewerInput::from_report_json("{not json", p).unwrap_err();
    assert!(matches!(e, ViewerError::Json { .. }));
    assert!(e.to_string().contains("some/report.json"), "{e}");
    let e = ViewerInput::from_report_json(r#"{"world": "w", "planner": "dmbd"}"#, p).unwrap_err();
    assert!(matches!(e, ViewerError::NoScene { .. }), "{e}");
    assert!(e.to_string().contains("scene"), "{e}");
    // an execution of another shape is left out with a warning
    let o = run("circ_swap_2.ron", 0);
    let mut v: serde_json::Value = serde_json::from_str(&o.report.to_json()).unwrap();
    v["execution"] = serde_json::json!({"mode": "x", "poses": "nope"});
    let (input, warnings) = ViewerInput::from_report_json(&v.to_string(), p).unwrap();
    assert!(input.execution.is_none());
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    // robots and trajectories that disagree
    v["execution"] = serde_json::Value::Null;
    v["scene"]["poses"] = serde_json::json!([]);
    let e = ViewerInput::from_report_json(&v.to_string(), p).unwrap_err();
    assert!(matches!(e, ViewerError::Inconsistent { .. }), "{e}");
}

#[test]
fn delta_encoding_round_trips_in_thousandths() {
    let rows = [
        [1.0f32, -2.5, 0.0005],
        [1.25, -2.0, 0.0],
        [-3.333, 0.0, 5.0],
    ];
    let enc = delta_encode(&rows);
    assert_eq!(&enc[..3], &[1000, -2500, 1]);
    assert_eq!(
        delta_decode(&enc, 3),
        vec![1000, -2500, 1, 1250, -2000, 0, -3333, 0, 5000]
    );
}

fn synthetic_execution(input: &ViewerInput) -> ViewerExecution {
    ViewerExecution {
        mode: "open_loop".into(),
        success: false,
        poses: input
            .scene
            .poses
            .iter()
            .map(|p| {
                p.iter()
                    .map(|q| [q[0] + 0.5, q[1] - 0.25, q[2], q[3]])
                    .collect()
            })
            .collect(),
        contacts: vec![ExecutionContact {
            a: input.scene.robots[0].name.clone(),
            b: "obstacle 3".into(),
            kind: "robot_obstacle".into(),
            first_time_s: 1.0,
            first_step: 4,
            duration_s: 0.75,
            max_depth: 0.02,
            position: [100.0, -100.0],
        }],
    }
}

#[test]
fn execution_and_replanning_cycles_reach_the_page() {
    let o = run("circ_swap_2.ron", 0);
    let mut input = o.report.viewer_input();
    input.execution = Some(synthetic_execution(&input));
    input.cycles = vec![ViewerCycle {
        start_step: 5,
        poses: input.scene.poses.iter().map(|p| p[5..].to_vec()).collect(),
    }];
    input.check().unwrap();
    let data = PageData::new(&input);
    let x = data.execution.as_ref().unwrap();
    assert_eq!(x.mode, "open_loop");
    let decoded = delta_decode(&x.track.poses[0], 4);
    assert_eq!(
        decoded[0],
        ((o.report.scene.poses[0][0][0] + 0.5) * 1000.0).round() as i64
    );
    let c = data
        .contacts
        .iter()
        .find(|c| c.source == "execution")
        .unwrap();
    let steps = (0.75 / o.report.dt).ceil() as usize;
    assert_eq!((c.step, c.steps, c.a, c.b), (4, steps, Some(0), None));
    // the far-away contact position does not move the bounds, the executed poses do
    assert!(data.bounds[2] >= o.report.scene.bounds[2]);
    assert_eq!(data.cycles.len(), 1);
    assert_eq!(data.cycles[0].start, 5);
    let html = index_html(&input);
    let v = embedded(&html);
    assert_eq!(v["execution"]["success"], false);
    assert_eq!(v["cycles"][0]["start"], 5);
    // inconsistent execution input is refused
    input.execution.as_mut().unwrap().poses.pop();
    assert!(input.check().is_err());
}

#[test]
fn page_is_self_contained_and_script_safe() {
    let o = run("circ_swap_2.ron", 0);
    let mut input = o.report.viewer_input();
    input.scene.robots[0].name = "</script><script>alert(1)</script>".into();
    input.meta.world = "<b>w</b>".into();
    let html = index_html(&input);
    assert!(html.contains(dmbd::viewer::CSP));
    assert_eq!(
        html.matches("</script>").count(),
        2,
        "data broke out of its script"
    );
    assert!(!html.contains("<b>w</b>"));
    for bad in ["http://", "https://", " src=", "@import", "url("] {
        assert!(!html.contains(bad), "the page mentions {bad}");
    }
    let v = embedded(&html);
    assert_eq!(v["robots"][0]["name"], "</script><script>alert(1)</script>");
    assert_eq!(v["robots"].as_array().unwrap().len(), 2);
    assert_eq!(v["steps"], o.report.horizon + 1);
}

#[test]
fn gif_frames_composite_to_the_animation() {
    let o = run("multi_floor_2.ron", 0);
    let input = o.report.viewer_input();
    let opts = GifOptions {
        width: 320,
        max_frames: 20,
        speedup: 4.0,
    };
    let bytes = render_gif(&input, &opts).unwrap();
    let mut d = gif::DecodeOptions::new();
    d.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = d.read_info(bytes.as_slice()).unwrap();
    let (w, h) = (dec.width() as usize, dec.height() as usize);
    assert_eq!(w, 320);
    let mut canvas = vec![0u8; 4 * w * h];
    let mut frames = 0;
    let mut first = None;
    while let Some(f) = dec.read_next_frame().unwrap() {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let s = 4 * (y * f.width as usize + x);
                if f.buffer[s + 3] == 0 {
                    continue;
                }
                let t = 4 * ((y + f.top as usize) * w + x + f.left as usize);
                canvas[t..t + 4].copy_from_slice(&f.buffer[s..s + 4]);
            }
        }
        frames += 1;
        if first.is_none() {
            first = Some(canvas.clone());
        }
    }
    assert!((20..=21).contains(&frames), "{frames} frames");
    let first = first.unwrap();
    let changed = canvas
        .chunks_exact(4)
        .zip(first.chunks_exact(4))
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        changed > 100,
        "the robots did not move ({changed} pixels changed)"
    );
    assert!(
        canvas.chunks_exact(4).all(|p| p[3] == 255),
        "holes in the picture"
    );
}
