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
            no_arrive: false,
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
    // the last kept iterate is the plan itself, headings included
    let last = h.steps.last().unwrap();
    for (k, poses) in kept.report.scene.poses.iter().enumerate() {
        assert_eq!(last.poses[k].len(), poses.len());
        assert_eq!(last.headings[k].len(), poses.len());
        for ((a, th), b) in last.poses[k].iter().zip(&last.headings[k]).zip(poses) {
            assert_eq!([a[0], a[1], *th, a[2]], *b);
        }
    }
}

/// The page's denoising iterates: `[x, y, θ, z]` per step (θ kept, or along the motion
/// for reports without headings), and bounds that grow to hold the iterates up to
/// `HISTORY_REACH` of the plan's extent.
#[test]
fn page_history_carries_headings_and_bounds_that_hold_the_iterates() {
    use dmbd::viewer::page::HISTORY_REACH;
    let o = run("multi_floor_2.ron", 3);
    let mut input = o.report.viewer_input();
    let plan = PageData::new(&input).bounds;
    let h = input.history.as_ref().unwrap();
    let data = PageData::new(&input);
    let ph = data.history.as_ref().unwrap();
    assert_eq!(ph.tracks.len(), h.steps.len());
    for (track, step) in ph.tracks.iter().zip(&h.steps) {
        for (k, enc) in track.iter().enumerate() {
            let rows = delta_decode(enc, 4);
            for (t, r) in rows.chunks_exact(4).enumerate() {
                let want = [
                    step.poses[k][t][0],
                    step.poses[k][t][1],
                    step.headings[k][t],
                    step.poses[k][t][2],
                ]
                .map(|v| (v * 1000.0).round() as i64);
                assert_eq!(r, want, "step {} robot {k} t {t}", step.step);
            }
        }
    }
    // the view holds every iterate it can: a point outside the plan's bounds is inside
    for step in &h.steps {
        for p in step.poses.iter().flatten() {
            let inside =
                |b: &[f32; 4]| (b[0]..=b[2]).contains(&p[0]) && (b[1]..=b[3]).contains(&p[1]);
            let capped = p[0] < plan[0] - HISTORY_REACH * (plan[2] - plan[0])
                || p[0] > plan[2] + HISTORY_REACH * (plan[2] - plan[0])
                || p[1] < plan[1] - HISTORY_REACH * (plan[3] - plan[1])
                || p[1] > plan[3] + HISTORY_REACH * (plan[3] - plan[1]);
            assert!(
                inside(&ph.bounds) || capped,
                "{p:?} outside {:?}",
                ph.bounds
            );
        }
    }
    // a far excursion stops at the reach; the other sides stay as they were
    let far = plan[2] + 1000.0;
    {
        let h = input.history.as_mut().unwrap();
        h.steps[0].poses[0][3][0] = far;
        // an older report: no headings; the page points bodies along their motion
        for s in &mut h.steps {
            s.headings.clear();
        }
        let p = &mut h.steps[1].poses[1];
        p[0] = [0.0, 0.0, 0.0];
        p[1] = [0.0, 1.0, 0.0];
        p[2] = [0.0, 1.0, 0.0];
    }
    let data = PageData::new(&input);
    let ph = data.history.as_ref().unwrap();
    let reach = plan[2] + HISTORY_REACH * (plan[2] - plan[0]);
    assert!(
        (ph.bounds[2] - reach).abs() < 2e-3,
        "{:?} vs {reach}",
        ph.bounds
    );
    let th: Vec<i64> = delta_decode(&ph.tracks[1][1], 4)
        .chunks_exact(4)
        .map(|r| r[2])
        .take(2)
        .collect();
    // north (π/2) while moving north (step 0 → 1), and still north standing (1 → 2)
    assert_eq!(th, [1571, 1571]);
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
        moving_obstacles: Vec::new(),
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

/// Every frame of a GIF, composited, as RGBA rows of `w` pixels.
fn gif_frames(bytes: &[u8]) -> (usize, usize, Vec<Vec<u8>>) {
    let mut d = gif::DecodeOptions::new();
    d.set_color_output(gif::ColorOutput::RGBA);
    let mut dec = d.read_info(bytes).unwrap();
    let (w, h) = (dec.width() as usize, dec.height() as usize);
    let mut canvas = vec![0u8; 4 * w * h];
    let mut out = Vec::new();
    while let Some(f) = dec.read_next_frame().unwrap() {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let s = 4 * (y * f.width as usize + x);
                if f.buffer[s + 3] != 0 {
                    let t = 4 * ((y + f.top as usize) * w + x + f.left as usize);
                    canvas[t..t + 4].copy_from_slice(&f.buffer[s..s + 4]);
                }
            }
        }
        out.push(canvas.clone());
    }
    (w, h, out)
}

/// The time bar is one exact colour over one exact track in every frame (no palette
/// blotches) and grows to the full width; the time stamp changes; the legend shows every
/// robot's exact colour; names and floor titles are written in the header.
#[test]
fn gif_has_a_clean_time_bar_a_time_stamp_and_a_legend() {
    use dmbd::viewer::gif::{BAR, TRACK, parse_colour};
    let o = run("multi_floor_2.ron", 0);
    let input = o.report.viewer_input();
    let opts = GifOptions {
        width: 480,
        max_frames: 25,
        speedup: 4.0,
    };
    let (w, h, frames) = gif_frames(&render_gif(&input, &opts).unwrap());
    let px = |f: &[u8], x: usize, y: usize| -> [u8; 3] {
        let i = 4 * (y * w + x);
        [f[i], f[i + 1], f[i + 2]]
    };
    // the bar: the rows of the last frame that are all bar colour
    let last = frames.last().unwrap();
    let rows: Vec<usize> = (0..h)
        .filter(|&y| (0..w).all(|x| px(last, x, y) == BAR))
        .collect();
    assert_eq!(rows.len(), 4, "bar rows {rows:?}");
    assert!(rows.windows(2).all(|r| r[1] == r[0] + 1));
    let mut filled_before = 0;
    for (i, f) in frames.iter().enumerate() {
        for &y in &rows {
            let filled = (0..w).take_while(|&x| px(f, x, y) == BAR).count();
            assert!(
                (filled..w).all(|x| px(f, x, y) == TRACK),
                "frame {i}, row {y}: the bar is not bar then track: {:?}",
                (0..w).map(|x| px(f, x, y)).collect::<Vec<_>>()
            );
            assert!(filled >= filled_before, "frame {i}: the bar shrank");
            filled_before = filled;
        }
    }
    // the header's right end (the time stamp) changes from frame to frame
    let stamp = |f: &[u8]| -> Vec<[u8; 3]> {
        (2..12)
            .flat_map(|y| (w - 120..w).map(move |x| (x, y)))
            .map(|(x, y)| px(f, x, y))
            .collect()
    };
    assert_ne!(stamp(&frames[0]), stamp(&frames[1]));
    assert!(
        stamp(&frames[0]).iter().any(|c| c[0] < 80),
        "no time stamp written"
    );
    // the floor titles: dark pixels at the left of each panel's header
    for x0 in [2, w / 2 + 4] {
        assert!(
            (2..12).any(|y| (x0..x0 + 60).any(|x| px(&frames[0], x, y)[0] < 80)),
            "no floor title at x = {x0}"
        );
    }
    // the legend under the bar: every robot's own colour, exactly
    for r in &input.scene.robots {
        let c = parse_colour(&r.colour);
        assert!(
            (rows[3] + 1..h).any(|y| (0..w).any(|x| px(last, x, y) == c)),
            "{}'s colour {c:?} is not in the legend",
            r.name
        );
    }
}

#[test]
fn moving_obstacles_reach_the_page_as_announced_and_as_executed() {
    let sc = scenario("crosswalk.ron", 16, 10);
    let mut o = plan_world_with(&sc, PlannerKind::Dmbd, backend(), RunOptions::default()).unwrap();
    let steps = sc.horizon + 1;
    let m = &o.report.scene.moving;
    assert_eq!(m.len(), 1);
    assert_eq!((m[0].name.as_str(), m[0].radius), ("pedestrian", 0.5));
    assert_eq!(m[0].positions.len(), steps);
    // 2 m/s along y = 2 from x = −12: at 6 s in the middle
    let mid = (6.0 / sc.dt).round() as usize;
    assert!((m[0].positions[mid][0]).abs() < 1e-3 && (m[0].positions[mid][1] - 2.0).abs() < 1e-3);
    // an execution where it stood still at its start
    let mut input = o.report.viewer_input();
    let mut x = synthetic_execution(&input);
    x.moving_obstacles = vec![vec![[-12.0, 2.0]; steps]];
    input.execution = Some(x);
    let data = PageData::new(&input);
    assert_eq!(data.moving[0].plan, m[0].positions);
    assert_eq!(data.moving[0].executed[mid], [-12.0, 2.0]);
    // the page embeds it, and report.json keeps it for `dmbd view`
    let page = embedded(&index_html(&input));
    assert_eq!(page["moving"][0]["name"], "pedestrian");
    o.report.planning_time_s = 1.0;
    let (back, _) =
        ViewerInput::from_report_json(&o.report.to_json(), Path::new("out/report.json")).unwrap();
    assert_eq!(back.scene.moving, o.report.scene.moving);
}

#[test]
fn walls_reach_the_scene_and_the_page() {
    // a CL-CBS map: its edges are walls (Boundary with a body part)
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/cl_cbs/map_50by50_obst0_agents10_ex1.yaml");
    let over = Overrides {
        samples: Some(8),
        steps: Some(3),
        ..Default::default()
    };
    let sc = dmbd::import::cl_cbs::load(&path, 0, &over).unwrap();
    let mut o = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
    let s = &o.report.scene;
    assert_eq!(
        s.walls,
        vec![[Some(0.0), Some(50.0), Some(0.0), Some(50.0)]]
    );
    // the whole map is in view
    let [x0, y0, x1, y1] = s.bounds;
    assert!(
        x0 < 0.0 && y0 < 0.0 && x1 > 50.0 && y1 > 50.0,
        "{:?}",
        s.bounds
    );
    let input = o.report.viewer_input();
    let page = embedded(&index_html(&input));
    assert_eq!(page["walls"][0], serde_json::json!([0.0, 50.0, 0.0, 50.0]));
    o.report.planning_time_s = 1.0;
    let (back, _) =
        ViewerInput::from_report_json(&o.report.to_json(), Path::new("out/report.json")).unwrap();
    assert_eq!(back.scene.walls, o.report.scene.walls);
    // a point-only Boundary (parking's) is no wall
    assert!(run("parking.ron", 0).report.scene.walls.is_empty());
}
