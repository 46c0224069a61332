//! The page: [`PageData`] (the compact JSON embedded in `index.html`) and [`index_html`].
//!
//! Trajectories travel as integer millimetres (milliradians for headings), delta-encoded
//! along time per dimension: `[x0, y0, θ0, z0, x1 − x0, y1 − y0, …]`. Steps are short, so
//! most numbers have two to four digits and the page stays small; `viewer.js` decodes them
//! into `Float32Array`s once at load.

use serde::Serialize;

use super::input::{PageMeta, ViewerInput};
use super::scene::{Bounds, mm};
use crate::math::Real;

const TEMPLATE: &str = include_str!("../../assets/viewer/page.html");
const CSS: &str = include_str!("../../assets/viewer/viewer.css");
const JS: &str = include_str!("../../assets/viewer/viewer.js");

/// The page's Content-Security-Policy: nothing may be loaded from anywhere.
pub const CSP: &str =
    "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data:";

/// Integer millimetres of `v`.
#[inline]
fn imm(v: Real) -> i64 {
    if v.is_finite() {
        (f64::from(v) * 1000.0).round() as i64
    } else {
        0
    }
}

/// Delta-encode rows of `D` values (rounded to integer thousandths) along the rows.
pub fn delta_encode<const D: usize>(rows: &[[Real; D]]) -> Vec<i64> {
    let mut out = Vec::with_capacity(rows.len() * D);
    let mut prev = [0i64; D];
    for r in rows {
        for d in 0..D {
            let v = imm(r[d]);
            out.push(v - prev[d]);
            prev[d] = v;
        }
    }
    out
}

/// Inverse of [`delta_encode`], in thousandths (test helper and documentation of the format).
pub fn delta_decode(enc: &[i64], dims: usize) -> Vec<i64> {
    let mut acc = vec![0i64; dims];
    enc.iter()
        .enumerate()
        .map(|(i, v)| {
            acc[i % dims] += v;
            acc[i % dims]
        })
        .collect()
}

/// A robot as the page draws it.
#[derive(Clone, Debug, Serialize)]
pub struct PageRobot {
    /// Name.
    pub name: String,
    /// CSS colour.
    pub colour: String,
    /// `circle` or `rect`.
    pub shape: &'static str,
    /// Circle radius, or 0 (m).
    pub radius: Real,
    /// Rectangle length, or 0 (m).
    pub length: Real,
    /// Rectangle width, or 0 (m).
    pub width: Real,
    /// Rectangle rear fraction, or 0.
    pub rear: Real,
    /// Reach from the reference point (m), for hit tests.
    pub reach: Real,
    /// Goal `[x, y, z]`.
    pub goal: Option<[Real; 3]>,
    /// Index of the floor the goal is drawn on.
    pub goal_floor: usize,
}

/// A set of trajectories with the per-step numbers the tooltip shows.
#[derive(Clone, Debug, Serialize)]
pub struct PageTrack {
    /// Per robot: delta-encoded `[x, y, θ, z]` thousandths per step.
    pub poses: Vec<Vec<i64>>,
    /// Per robot: speed per step (mm/s), from the displacement over the step that ends
    /// there (step 0 takes the first step's).
    pub speed: Vec<Vec<i64>>,
    /// Per robot: planar distance to the goal per step (mm); empty for robots without one.
    pub goal_dist: Vec<Vec<i64>>,
}

/// A contact marker.
#[derive(Clone, Debug, Serialize)]
pub struct PageContact {
    /// `plan` (model validation) or `execution`.
    pub source: &'static str,
    /// Robot index of the first party.
    pub a: Option<usize>,
    /// Robot index of the other party (none for obstacles).
    pub b: Option<usize>,
    /// What touched what.
    pub label: String,
    /// First step.
    pub step: usize,
    /// Steps it lasted (at least 1).
    pub steps: usize,
    /// Where (m).
    pub x: Real,
    /// Where (m).
    pub y: Real,
    /// Floor index.
    pub floor: usize,
}

/// The execution overlay.
#[derive(Clone, Debug, Serialize)]
pub struct PageExecution {
    /// Execution mode.
    pub mode: String,
    /// The execution's verdict.
    pub success: bool,
    /// Executed trajectories.
    pub track: PageTrack,
}

/// The denoising history.
#[derive(Clone, Debug, Serialize)]
pub struct PageHistory {
    /// Stride of kept iterates.
    pub every: usize,
    /// Reverse steps of the kept iterates.
    pub steps: Vec<usize>,
    /// Per kept iterate, per robot: delta-encoded `[x, y, θ, z]` thousandths per step
    /// (θ from the report's headings, or along the motion for reports without them).
    pub tracks: Vec<Vec<Vec<i64>>>,
    /// Drawing bounds while the iterates are shown `[x_min, y_min, x_max, y_max]` (m): the
    /// plan's bounds grown to hold every iterate, but at most [`HISTORY_REACH`] of the
    /// plan's extent further on each side; the viewer marks bodies beyond them at the edge.
    pub bounds: [Real; 4],
}

/// How far the denoising view may reach beyond the plan's bounds, as a fraction of the
/// plan's extent per side: early iterates (the initial noise rolled out) can wander far,
/// and a view that holds them all would shrink the world to a speck.
pub const HISTORY_REACH: Real = 0.25;

/// Headings `θ(0) … θ(T)` of an iterate's positions: the kept ones when they fit, else the
/// direction of motion of each step (the previous step's when standing still).
fn history_headings(poses: &[[Real; 3]], kept: Option<&Vec<Real>>) -> Vec<Real> {
    if let Some(h) = kept.filter(|h| h.len() == poses.len()) {
        return h.clone();
    }
    let mut out = Vec::with_capacity(poses.len());
    let mut last = 0.0;
    for i in 0..poses.len() {
        let (a, b) = if i + 1 < poses.len() {
            (poses[i], poses[i + 1])
        } else if i > 0 {
            (poses[i - 1], poses[i])
        } else {
            (poses[i], poses[i])
        };
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        if dx.hypot(dy) > 1e-4 {
            last = mm(dy.atan2(dx));
        }
        out.push(last);
    }
    out
}

/// The denoising view's bounds: `plan` grown where an iterate's body (position and reach)
/// leaves it, with the plan's 5 % margin beyond, capped at [`HISTORY_REACH`] of `plan`'s
/// extent further out.
fn history_bounds(input: &ViewerInput, plan: [Real; 4]) -> [Real; 4] {
    let Some(h) = &input.history else {
        return plan;
    };
    let (w, ht) = (plan[2] - plan[0], plan[3] - plan[1]);
    let margin = 0.05 * w.max(ht).max(1.0);
    let mut b = plan;
    for s in &h.steps {
        for (k, traj) in s.poses.iter().enumerate() {
            let r = input
                .scene
                .robots
                .get(k)
                .map_or(0.0, |r| r.footprint.reach());
            for p in traj.iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
                if p[0] - r < plan[0] {
                    b[0] = b[0].min(p[0] - r - margin);
                }
                if p[1] - r < plan[1] {
                    b[1] = b[1].min(p[1] - r - margin);
                }
                if p[0] + r > plan[2] {
                    b[2] = b[2].max(p[0] + r + margin);
                }
                if p[1] + r > plan[3] {
                    b[3] = b[3].max(p[1] + r + margin);
                }
            }
        }
    }
    let (cx, cy) = (HISTORY_REACH * w, HISTORY_REACH * ht);
    [
        mm(b[0].max(plan[0] - cx)),
        mm(b[1].max(plan[1] - cy)),
        mm(b[2].min(plan[2] + cx)),
        mm(b[3].min(plan[3] + cy)),
    ]
}

/// One replanning cycle.
#[derive(Clone, Debug, Serialize)]
pub struct PageCycle {
    /// Control step the cycle's plan starts at.
    pub start: usize,
    /// Per robot: delta-encoded `[x, y, θ, z]` thousandths.
    pub poses: Vec<Vec<i64>>,
}

/// Everything embedded in the page.
#[derive(Clone, Debug, Serialize)]
pub struct PageData {
    /// Headline.
    pub meta: PageMeta,
    /// Time step (s).
    pub dt: Real,
    /// Poses per trajectory (`T + 1`).
    pub steps: usize,
    /// `[x_min, y_min, x_max, y_max]` (m).
    pub bounds: [Real; 4],
    /// Floor heights (m).
    pub floors: Vec<Real>,
    /// Goal tolerance (m).
    pub goal_tolerance: Real,
    /// Obstacles `[x, y, radius, floor index]`.
    pub obstacles: Vec<[Real; 4]>,
    /// Elevator zones `[x_min, y_min, x_max, y_max]`.
    pub elevators: Vec<[Real; 4]>,
    /// Robots.
    pub robots: Vec<PageRobot>,
    /// The plan.
    pub plan: PageTrack,
    /// Contact markers (plan and execution).
    pub contacts: Vec<PageContact>,
    /// Execution overlay.
    pub execution: Option<PageExecution>,
    /// Denoising history.
    pub history: Option<PageHistory>,
    /// Replanning cycles.
    pub cycles: Vec<PageCycle>,
    /// Moving obstacles.
    pub moving: Vec<PageMoving>,
    /// Walls `[x_min, x_max, y_min, y_max]`, `null` for an open side.
    pub walls: Vec<[Option<Real>; 4]>,
}

/// A moving obstacle on the page.
#[derive(Clone, Debug, Serialize)]
pub struct PageMoving {
    /// Its name.
    pub name: String,
    /// Disc radius (m).
    pub radius: Real,
    /// Floor index.
    pub floor: usize,
    /// Announced `[x, y]` per control step (what the plan saw).
    pub plan: Vec<[Real; 2]>,
    /// Where it really was per control step in the execution (empty: no execution).
    pub executed: Vec<[Real; 2]>,
}

fn track(input: &ViewerInput, poses: &[Vec<[Real; 4]>]) -> PageTrack {
    let dt = f64::from(input.scene.dt.max(1e-9));
    let speed = poses
        .iter()
        .map(|p| {
            let mut s: Vec<i64> = p
                .windows(2)
                .map(|w| {
                    let d = f64::from(w[1][0] - w[0][0]).hypot(f64::from(w[1][1] - w[0][1]));
                    (1000.0 * d / dt).round() as i64
                })
                .collect();
            let first = s.first().copied().unwrap_or(0);
            s.insert(0, first);
            s
        })
        .collect();
    let goal_dist = poses
        .iter()
        .zip(&input.scene.robots)
        .map(|(p, r)| match r.goal {
            None => Vec::new(),
            Some(g) => p
                .iter()
                .map(|q| imm((q[0] - g[0]).hypot(q[1] - g[1])))
                .collect(),
        })
        .collect();
    PageTrack {
        poses: poses.iter().map(|p| delta_encode(p)).collect(),
        speed,
        goal_dist,
    }
}

fn robot_index(input: &ViewerInput, name: &str) -> Option<usize> {
    input.scene.robots.iter().position(|r| r.name == name)
}

impl PageData {
    /// The page data of `input` (which [`ViewerInput::check`] accepts).
    pub fn new(input: &ViewerInput) -> PageData {
        let sc = &input.scene;
        // a closed loop may run past the plan's T: the time line covers the longer
        let steps = sc.poses.first().map_or(0, |p| p.len()).max(
            input
                .execution
                .as_ref()
                .and_then(|x| x.poses.first())
                .map_or(0, |p| p.len()),
        );
        let mut contacts = Vec::new();
        for c in &input.contacts {
            let a = robot_index(input, &c.a);
            let b = robot_index(input, &c.b);
            let at = |k: Option<usize>| k.and_then(|k| sc.poses[k].get(c.first_step).copied());
            let Some(pa) = at(a) else { continue };
            let (x, y) = match (
                at(b),
                obstacle_index(&c.b).and_then(|i| sc.obstacles.get(i)),
            ) {
                (Some(pb), _) => (0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1])),
                (None, Some(o)) => {
                    let (dx, dy) = (pa[0] - o.x, pa[1] - o.y);
                    let d = dx.hypot(dy).max(1e-6);
                    (o.x + dx / d * o.radius, o.y + dy / d * o.radius)
                }
                _ => (pa[0], pa[1]),
            };
            contacts.push(PageContact {
                source: "plan",
                a,
                b,
                label: format!("{} × {} (plan)", c.a, c.b),
                step: c.first_step,
                steps: c.steps.max(1),
                x: mm(x),
                y: mm(y),
                floor: sc.floor_of(pa[3]),
            });
        }
        let mut bounds = Bounds::new();
        bounds.grow(sc.bounds[0], sc.bounds[1], 0.0);
        bounds.grow(sc.bounds[2], sc.bounds[3], 0.0);
        let execution = input.execution.as_ref().map(|x| {
            for p in x.poses.iter().flatten() {
                bounds.grow(p[0], p[1], 0.0);
            }
            let dt = sc.dt.max(1e-9);
            for c in &x.contacts {
                let a = robot_index(input, &c.a);
                let z = a
                    .and_then(|k| x.poses[k].get(c.first_step))
                    .map_or(0.0, |p| p[3]);
                contacts.push(PageContact {
                    source: "execution",
                    a,
                    b: robot_index(input, &c.b),
                    label: format!(
                        "{} × {} (execution, depth {:.3} m for {:.2} s)",
                        c.a, c.b, c.max_depth, c.duration_s
                    ),
                    step: c.first_step,
                    steps: ((c.duration_s / dt).ceil() as usize).max(1),
                    x: mm(c.position[0]),
                    y: mm(c.position[1]),
                    floor: sc.floor_of(z),
                });
            }
            PageExecution {
                mode: x.mode.clone(),
                success: x.success,
                track: track(input, &x.poses),
            }
        });
        let bounds = if input.execution.is_some() {
            // the margin again around the executed poses
            let b = bounds.finish();
            [
                b[0].min(sc.bounds[0]),
                b[1].min(sc.bounds[1]),
                b[2].max(sc.bounds[2]),
                b[3].max(sc.bounds[3]),
            ]
        } else {
            sc.bounds
        };
        let history = input.history.as_ref().map(|h| PageHistory {
            every: h.every,
            steps: h.steps.iter().map(|s| s.step).collect(),
            tracks: h
                .steps
                .iter()
                .map(|s| {
                    s.poses
                        .iter()
                        .enumerate()
                        .map(|(k, p)| {
                            let th = history_headings(p, s.headings.get(k));
                            let rows: Vec<[Real; 4]> = p
                                .iter()
                                .zip(&th)
                                .map(|(q, t)| [q[0], q[1], *t, q[2]])
                                .collect();
                            delta_encode(&rows)
                        })
                        .collect()
                })
                .collect(),
            bounds: history_bounds(input, bounds),
        });
        let floors = sc.floors.clone();
        PageData {
            meta: input.meta.clone(),
            dt: sc.dt,
            steps,
            bounds,
            goal_tolerance: sc.goal_tolerance,
            obstacles: sc
                .obstacles
                .iter()
                .map(|o| [o.x, o.y, o.radius, sc.floor_of(o.z) as Real])
                .collect(),
            elevators: sc
                .elevators
                .iter()
                .map(|z| [z.x_min, z.y_min, z.x_max, z.y_max])
                .collect(),
            walls: sc.walls.clone(),
            robots: sc
                .robots
                .iter()
                .enumerate()
                .map(|(k, r)| {
                    let (shape, radius, length, width, rear) = match r.footprint {
                        super::SceneFootprint::Circle { radius } => {
                            ("circle", radius, 0.0, 0.0, 0.0)
                        }
                        super::SceneFootprint::Rect {
                            length,
                            width,
                            rear,
                        } => ("rect", 0.0, length, width, rear),
                    };
                    let last_z = sc.poses[k].last().map_or(0.0, |p| p[3]);
                    let goal_floor = match r.goal {
                        Some(g) if r.goal_has_floor => sc.floor_of(g[2]),
                        _ => sc.floor_of(last_z),
                    };
                    PageRobot {
                        name: r.name.clone(),
                        colour: r.colour.clone(),
                        shape,
                        radius,
                        length,
                        width,
                        rear,
                        reach: mm(r.footprint.reach()),
                        goal: r.goal,
                        goal_floor,
                    }
                })
                .collect(),
            plan: track(input, &sc.poses),
            contacts,
            execution,
            history,
            cycles: input
                .cycles
                .iter()
                .map(|c| PageCycle {
                    start: c.start_step,
                    poses: c.poses.iter().map(|p| delta_encode(p)).collect(),
                })
                .collect(),
            moving: sc
                .moving
                .iter()
                .enumerate()
                .map(|(i, m)| PageMoving {
                    name: m.name.clone(),
                    radius: m.radius,
                    floor: sc.floor_of(m.z),
                    plan: m.positions.clone(),
                    executed: input
                        .execution
                        .as_ref()
                        .and_then(|x| x.moving_obstacles.get(i).cloned())
                        .unwrap_or_default(),
                })
                .collect(),
            floors: if floors.is_empty() { vec![0.0] } else { floors },
        }
    }
}

/// `obstacle[3]` or `obstacle 3` → 3.
fn obstacle_index(name: &str) -> Option<usize> {
    let rest = name.strip_prefix("obstacle")?;
    rest.trim_matches(|c: char| c == '[' || c == ']' || c.is_whitespace())
        .parse()
        .ok()
}

/// Escape text for HTML element content and attribute values.
pub fn html_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

/// JSON text that is safe inside a `<script>` element (no `<` at all).
pub fn script_json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value)
        .expect("page data always serialises")
        .replace('<', "\\u003c")
}

/// Fill `{{NAME}}` placeholders of `template` in one pass (inserted text is not scanned
/// again). Unknown placeholders are kept as they are.
pub fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out =
        String::with_capacity(template.len() + values.iter().map(|v| v.1.len()).sum::<usize>());
    let mut rest = template;
    while let Some(i) = rest.find("{{") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 2..];
        match after.find("}}") {
            Some(j) => {
                let name = &after[..j];
                match values.iter().find(|v| v.0 == name) {
                    Some(v) => out.push_str(v.1),
                    None => {
                        out.push_str("{{");
                        out.push_str(name);
                        out.push_str("}}");
                    }
                }
                rest = &after[j + 2..];
            }
            None => {
                out.push_str(&rest[i..]);
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}

/// The self-contained `index.html` of `input`.
pub fn index_html(input: &ViewerInput) -> String {
    let data = PageData::new(input);
    let m = &input.meta;
    let title = format!("{} · {} · seed {}", m.world, m.planner, m.seed);
    fill(
        TEMPLATE,
        &[
            ("CSP", CSP),
            ("TITLE", &html_escape(&title)),
            ("CSS", CSS),
            ("DATA", &script_json(&data)),
            ("JS", JS),
        ],
    )
}
