//! SVG top views of a plan (`plan.svg`) and of its execution (`execution.svg`).
//!
//! One panel per floor, side by side as in the viewer, each with axes in metres, a faint
//! grid and a scale bar: elevator zones (on every floor), obstacles labelled with the ids
//! the summary uses (`obstacle[2]`), each robot's path in its colour, its footprint at the
//! start, at T/4, T/2, 3T/4 and at the end, its goal with the tolerance circle, and a red
//! ring at every contact labelled with what touched what. A robot between two floors (in
//! an elevator) is drawn dashed on both.

use svg::node::element::{Circle, Element, Group, Line, Polygon, Polyline, Rectangle, Text, Title};
use svg::{Document, Node};

use crate::geometry::Placed;
use crate::math::{Pose, Real};
use crate::sim::Execution;
use crate::validation::{Validation, walls};
use crate::viewer::colour::robot_colour;
use crate::viewer::scene::{floors_at, nearest_floor, scenario_floors};
use crate::world::Scenario;

/// Width of a one-floor drawing (px).
const PANEL_W: f32 = 900.0;
/// Width all panels of a multi-floor drawing share (px).
const PANELS_W: f32 = 1160.0;
/// Room left of the panels for the y tick labels (px).
const LEFT: f32 = 50.0;
/// Room above the panels for the title and the floor names (px).
const TOP: f32 = 44.0;
/// Between two panels (px).
const GAP: f32 = 30.0;
/// Room below the panels for the x tick labels and the axis name (px).
const AXIS_H: f32 = 40.0;
/// Contact labels drawn at most; the other rings keep their tooltips.
const MAX_LABELS: usize = 40;

/// Panels, scale and the world → picture transform.
struct Layout {
    x0: Real,
    x1: Real,
    y0: Real,
    y1: Real,
    scale: f32,
    pw: f32,
    ph: f32,
    floors: Vec<Real>,
}

impl Layout {
    /// Top-left corner of panel `i` (px).
    fn origin(&self, i: usize) -> (f32, f32) {
        (LEFT + i as f32 * (self.pw + GAP), TOP)
    }

    /// World `(x, y)` on panel `i` (px).
    fn p(&self, i: usize, x: Real, y: Real) -> (f32, f32) {
        let (l, t) = self.origin(i);
        (
            l + (x - self.x0) * self.scale,
            t + (self.y1 - y) * self.scale,
        )
    }

    fn width(&self) -> f32 {
        LEFT + self.floors.len() as f32 * (self.pw + GAP) - GAP + 16.0
    }
}

/// A ring on the picture: where a contact happened, with a short label and a tooltip.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// World x (m).
    pub x: Real,
    /// World y (m).
    pub y: Real,
    /// Height of the first robot when it happened (m): picks the panel.
    pub z: Real,
    /// What touched what (`red × obstacle[2]`), drawn next to the ring.
    pub text: String,
    /// Tooltip.
    pub label: String,
    /// Seen by rapier (dashed ring) rather than by the model check (solid ring).
    pub rapier: bool,
}

fn validation_markers(sc: &Scenario, poses: &[Vec<Pose>], v: &Validation) -> Vec<Marker> {
    let at = |name: &str, step: usize| {
        let k = sc.robots.iter().position(|r| r.name == name)?;
        poses[k].get(step).copied()
    };
    v.collisions
        .contacts
        .iter()
        .filter_map(|c| {
            let pa = at(&c.a, c.first_step)?;
            let obstacle =
                c.b.strip_prefix("obstacle[")
                    .and_then(|r| r.strip_suffix(']'))
                    .and_then(|i| i.parse::<usize>().ok())
                    .and_then(|i| sc.obstacles.get(i));
            // between the two robots, or on the obstacle's rim facing the robot
            let (x, y) = match (at(&c.b, c.first_step), obstacle) {
                (Some(pb), _) => (0.5 * (pa.x + pb.x), 0.5 * (pa.y + pb.y)),
                (None, Some(o)) => {
                    let (dx, dy) = (pa.x - o.x, pa.y - o.y);
                    let d = dx.hypot(dy).max(1e-6);
                    (o.x + dx / d * o.radius, o.y + dy / d * o.radius)
                }
                _ => (pa.x, pa.y),
            };
            Some(Marker {
                x,
                y,
                z: pa.z,
                text: format!("{} × {} · step {}", c.a, c.b, c.first_step),
                label: format!(
                    "model contact {} × {} from step {} for {} steps",
                    c.a, c.b, c.first_step, c.steps
                ),
                rapier: false,
            })
        })
        .collect()
}

fn execution_markers(sc: &Scenario, ex: &Execution) -> Vec<Marker> {
    ex.contacts
        .iter()
        .map(|c| Marker {
            x: c.position[0],
            y: c.position[1],
            z: sc
                .robots
                .iter()
                .position(|r| r.name == c.a)
                .and_then(|k| ex.poses.get(k)?.get(c.first_step))
                .map_or(0.0, |p| p[3]),
            text: format!("{} × {} · {:.2} s", c.a, c.b, c.first_time_s),
            label: format!(
                "rapier contact {} × {} at {:.2} s (step {}), {:.2} s long, depth {:.3} m",
                c.a, c.b, c.first_time_s, c.first_step, c.duration_s, c.max_depth
            ),
            rapier: true,
        })
        .collect()
}

/// Executed poses of an [`Execution`] as [`Pose`]s.
pub fn executed_poses(ex: &Execution) -> Vec<Vec<Pose>> {
    ex.poses
        .iter()
        .map(|p| {
            p.iter()
                .map(|q| Pose {
                    x: q[0],
                    y: q[1],
                    theta: q[2],
                    z: q[3],
                })
                .collect()
        })
        .collect()
}

/// Render the plan as an SVG document (text): red rings at the model's contacts, and
/// dashed ones at rapier's contacts when an execution is given.
pub fn plan_svg(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    v: &Validation,
    ex: Option<&Execution>,
) -> String {
    let mut markers = validation_markers(sc, poses, v);
    if let Some(ex) = ex {
        markers.extend(execution_markers(sc, ex));
    }
    let status = if v.success { "success" } else { "FAILED" };
    render(sc, poses, None, &markers, status)
}

/// Render an execution: executed paths and footprints in the robots' colours over the
/// planned paths in grey, rings where rapier saw contacts.
pub fn execution_svg(sc: &Scenario, planned: &[Vec<Pose>], ex: &Execution) -> String {
    let executed = executed_poses(ex);
    let status = format!(
        "{} execution {} (grey: plan)",
        ex.mode,
        if ex.success { "success" } else { "FAILED" }
    );
    render(
        sc,
        &executed,
        Some(planned),
        &execution_markers(sc, ex),
        &status,
    )
}

/// A tick spacing of 1, 2 or 5 × 10^k that puts about `count` ticks on `extent`.
fn nice_step(extent: Real, count: Real) -> Real {
    let raw = (extent / count.max(1.0)).max(1e-6);
    let p = 10f32.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|f| f * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

/// A length of 1, 2 or 5 × 10^k, the largest not over `m`.
fn nice_length(m: Real) -> Real {
    let p = 10f32.powf(m.max(1e-6).log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|f| f * p)
        .find(|l| *l <= m)
        .unwrap_or(p)
}

/// `v` metres as a tick label with as many decimals as `step` needs (no `-0`).
fn metres(v: Real, step: Real) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s.replace('-', "−")
    }
}

/// Multiples of `step` within `[lo, hi]`.
fn ticks(lo: Real, hi: Real, step: Real) -> impl Iterator<Item = Real> {
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(move |i| i as Real * step)
}

fn text(s: impl Into<String>, x: f32, y: f32) -> Text {
    Text::new(s.into()).set("x", x).set("y", y)
}

fn points(pts: impl Iterator<Item = (f32, f32)>) -> String {
    let mut s = String::new();
    for (x, y) in pts {
        if !s.is_empty() {
            s.push(' ');
        }
        s.push_str(&format!("{x:.1},{y:.1}"));
    }
    s
}

/// The drawing bounds: everything drawn, with a 5 % margin.
fn bounds(sc: &Scenario, poses: &[Vec<Pose>], ghost: &[Vec<Pose>]) -> [Real; 4] {
    let mut b = [
        Real::INFINITY,
        Real::INFINITY,
        Real::NEG_INFINITY,
        Real::NEG_INFINITY,
    ];
    let mut grow = |x: Real, y: Real, r: Real| {
        if x.is_finite() && y.is_finite() {
            b = [
                b[0].min(x - r),
                b[1].min(y - r),
                b[2].max(x + r),
                b[3].max(y + r),
            ];
        }
    };
    for set in [poses, ghost] {
        for (k, traj) in set.iter().enumerate() {
            let r = sc
                .robots
                .get(k)
                .map_or(0.0, |r| r.footprint.bounding_radius());
            for p in traj {
                grow(p.x, p.y, r);
            }
        }
    }
    for r in &sc.robots {
        if let Some(g) = r.goal {
            grow(g[0], g[1], sc.success.goal_tolerance);
        }
    }
    for o in &sc.obstacles {
        grow(o.x, o.y, o.radius);
    }
    for m in &sc.moving_obstacles {
        for w in &m.path {
            grow(w.x, w.y, m.radius);
        }
    }
    for z in &sc.elevators {
        grow(z.x_min, z.y_min, 0.0);
        grow(z.x_max, z.y_max, 0.0);
    }
    // a closed wall rectangle is shown whole (a CL-CBS map)
    for w in walls(sc) {
        grow(w[0], w[2], 0.0);
        grow(w[1], w[3], 0.0);
    }
    if !b[0].is_finite() {
        return [-1.0, -1.0, 1.0, 1.0];
    }
    let margin = 0.05 * (b[2] - b[0]).max(b[3] - b[1]).max(1.0);
    [b[0] - margin, b[1] - margin, b[2] + margin, b[3] + margin]
}

/// The segments of a wall's closed sides within the drawing bounds `[x0, x1] × [y0, y1]`,
/// each `((x, y), (x, y))`.
fn wall_sides(w: &[Real; 4], lay: &Layout) -> Vec<((Real, Real), (Real, Real))> {
    let or = |v: Real, d: Real| if v.is_finite() { v } else { d };
    let (xa, xb) = (or(w[0], lay.x0).max(lay.x0), or(w[1], lay.x1).min(lay.x1));
    let (ya, yb) = (or(w[2], lay.y0).max(lay.y0), or(w[3], lay.y1).min(lay.y1));
    let mut out = Vec::new();
    for x in [w[0], w[1]] {
        if x.is_finite() && x >= lay.x0 && x <= lay.x1 {
            out.push(((x, ya), (x, yb)));
        }
    }
    for y in [w[2], w[3]] {
        if y.is_finite() && y >= lay.y0 && y <= lay.y1 {
            out.push(((xa, y), (xb, y)));
        }
    }
    out
}

fn layout(sc: &Scenario, poses: &[Vec<Pose>], ghost: &[Vec<Pose>]) -> Layout {
    let [x0, y0, x1, y1] = bounds(sc, poses, ghost);
    let floors = scenario_floors(sc);
    let nf = floors.len() as f32;
    let pw = if floors.len() == 1 {
        PANEL_W
    } else {
        (PANELS_W - GAP * (nf - 1.0)) / nf
    };
    let scale = pw / (x1 - x0);
    Layout {
        x0,
        x1,
        y0,
        y1,
        scale,
        pw,
        ph: (y1 - y0) * scale,
        floors,
    }
}

/// Panel `i`'s frame, grid, tick labels and scale bar.
fn panel_frame(doc: Document, lay: &Layout, i: usize) -> Document {
    let (l, t) = lay.origin(i);
    let (r, b) = (l + lay.pw, t + lay.ph);
    let step = nice_step(lay.x1 - lay.x0, lay.pw / 60.0)
        .max(nice_step(lay.y1 - lay.y0, (lay.ph / 60.0).max(2.0)));
    let mut grid = Group::new().set("stroke", "#ebebe6").set("stroke-width", 1);
    let mut axis = Group::new().set("stroke", "#555").set("stroke-width", 1);
    let mut labels = Group::new().set("fill", "#444").set("font-size", 11);
    for x in ticks(lay.x0, lay.x1, step) {
        let (px, _) = lay.p(i, x, 0.0);
        grid = grid.add(
            Line::new()
                .set("x1", px)
                .set("x2", px)
                .set("y1", t)
                .set("y2", b),
        );
        axis = axis.add(
            Line::new()
                .set("x1", px)
                .set("x2", px)
                .set("y1", b)
                .set("y2", b + 5.0),
        );
        labels = labels.add(text(metres(x, step), px, b + 17.0).set("text-anchor", "middle"));
    }
    for y in ticks(lay.y0, lay.y1, step) {
        let (_, py) = lay.p(i, 0.0, y);
        grid = grid.add(
            Line::new()
                .set("x1", l)
                .set("x2", r)
                .set("y1", py)
                .set("y2", py),
        );
        axis = axis.add(
            Line::new()
                .set("x1", l - 5.0)
                .set("x2", l)
                .set("y1", py)
                .set("y2", py),
        );
        if i == 0 {
            labels = labels.add(text(metres(y, step), l - 8.0, py + 4.0).set("text-anchor", "end"));
        }
    }
    labels = labels.add(
        text("x (m)", (l + r) / 2.0, b + 33.0)
            .set("text-anchor", "middle")
            .set("font-size", 12),
    );
    if i == 0 {
        let (lx, ly) = (14.0, (t + b) / 2.0);
        labels = labels.add(
            text("y (m)", lx, ly)
                .set("text-anchor", "middle")
                .set("font-size", 12)
                .set("transform", format!("rotate(-90 {lx} {ly})")),
        );
    }
    // the scale bar, bottom left inside the panel
    let len = nice_length((0.22 * lay.pw).clamp(80.0, 180.0) / lay.scale);
    let w = len * lay.scale;
    let (sx, sy) = (l + 12.0, b - 12.0);
    let bar = Group::new()
        .set("class", "scale-bar")
        .add(
            Rectangle::new()
                .set("x", sx - 6.0)
                .set("y", sy - 24.0)
                .set("width", w + 12.0)
                .set("height", 30)
                .set("fill", "white")
                .set("fill-opacity", 0.85),
        )
        .add(
            Polyline::new()
                .set(
                    "points",
                    format!(
                        "{sx},{} {sx},{sy} {},{sy} {},{}",
                        sy - 6.0,
                        sx + w,
                        sx + w,
                        sy - 6.0
                    ),
                )
                .set("fill", "none")
                .set("stroke", "#222")
                .set("stroke-width", 2),
        )
        .add(text(format!("{} m", metres(len, len)), sx, sy - 10.0).set("fill", "#222"));
    doc.add(
        Rectangle::new()
            .set("x", l)
            .set("y", t)
            .set("width", lay.pw)
            .set("height", lay.ph)
            .set("fill", "#fbfbf8"),
    )
    .add(grid)
    .add(
        Rectangle::new()
            .set("x", l)
            .set("y", t)
            .set("width", lay.pw)
            .set("height", lay.ph)
            .set("fill", "none")
            .set("stroke", "#999"),
    )
    .add(axis)
    .add(labels)
    .add(bar)
}

/// The robot's footprint at `p` on panel `i`.
fn footprint(lay: &Layout, i: usize, sc: &Scenario, k: usize, p: &Pose) -> Element {
    match sc.robots[k].footprint.place(p) {
        Placed::Circle(c) => {
            let (cx, cy) = lay.p(i, c.x, c.y);
            Circle::new()
                .set("cx", cx)
                .set("cy", cy)
                .set("r", c.r * lay.scale)
                .into()
        }
        Placed::Rect(b) => Polygon::new()
            .set(
                "points",
                points(b.corners().iter().map(|&(x, y)| lay.p(i, x, y))),
            )
            .into(),
    }
}

/// Polylines of `traj` on panel `i`: runs of steps on that floor, dashed where a step
/// ends or starts between floors.
fn paths_on(lay: &Layout, i: usize, traj: &[Pose]) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    let mut run: Vec<(f32, f32)> = Vec::new();
    let mut run_dashed = false;
    let flush = |run: &mut Vec<(f32, f32)>, dashed: bool, out: &mut Vec<(String, bool)>| {
        if run.len() > 1 {
            out.push((points(run.iter().copied()), dashed));
        }
        run.clear();
    };
    for w in traj.windows(2) {
        let (a, b) = (
            floors_at(&lay.floors, w[0].z),
            floors_at(&lay.floors, w[1].z),
        );
        let here = a.iter().any(|f| f == i) && b.iter().any(|f| f == i);
        let dashed = a.between || b.between;
        if !here || dashed != run_dashed {
            let last = run.last().copied();
            flush(&mut run, run_dashed, &mut out);
            // a change of style continues from the same point
            if here && let Some(p) = last {
                run.push(p);
            }
        }
        if here {
            if run.is_empty() {
                run.push(lay.p(i, w[0].x, w[0].y));
            }
            run.push(lay.p(i, w[1].x, w[1].y));
            run_dashed = dashed;
        }
    }
    flush(&mut run, run_dashed, &mut out);
    out
}

fn render(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    ghost: Option<&[Vec<Pose>]>,
    markers: &[Marker],
    status: &str,
) -> String {
    let ghost = ghost.unwrap_or(&[]);
    let lay = layout(sc, poses, ghost);
    let n = sc.robots.len();
    let width = lay.width();
    let cols = (((width - 20.0) / 150.0).floor() as usize).max(1);
    let legend_top = TOP + lay.ph + AXIS_H;
    let legend_h = 20.0 * (1 + n.div_ceil(cols)) as f32 + 8.0;
    let height = legend_top + legend_h;
    let multi = lay.floors.len() > 1;
    let mut doc = Document::new()
        .set("viewBox", (0.0, 0.0, width, height))
        .set("width", width)
        .set("height", height)
        .set("font-family", "sans-serif")
        .set("font-size", 12)
        .add(
            Rectangle::new()
                .set("width", width)
                .set("height", height)
                .set("fill", "white"),
        )
        .add(
            text(
                format!("{} · seed {} · {}", sc.name, sc.seed, status),
                LEFT,
                20.0,
            )
            .set("font-size", 15)
            .set("font-weight", "bold")
            .set("fill", "#222"),
        );
    let t_max = poses.first().map_or(0, |p| p.len().saturating_sub(1));
    let marks: Vec<usize> = if t_max >= 4 {
        vec![0, t_max / 4, t_max / 2, 3 * t_max / 4, t_max]
    } else {
        (0..=t_max).collect()
    };
    for i in 0..lay.floors.len() {
        let (l, t) = lay.origin(i);
        doc = panel_frame(doc, &lay, i);
        let mut panel = Group::new()
            .set("class", "panel")
            .set("data-floor", lay.floors[i]);
        if multi {
            panel = panel.add(
                text(format!("floor z = {} m", lay.floors[i]), l, t - 7.0)
                    .set("font-size", 13)
                    .set("fill", "#333"),
            );
        }
        for z in &sc.elevators {
            let (a, b) = lay.p(i, z.x_min, z.y_max);
            let (c, d) = lay.p(i, z.x_max, z.y_min);
            panel = panel
                .add(
                    Rectangle::new()
                        .set("x", a)
                        .set("y", b)
                        .set("width", c - a)
                        .set("height", d - b)
                        .set("fill", "#f6e7a8")
                        .set("stroke", "#c9a227")
                        .add(Title::new("elevator zone")),
                )
                .add(
                    text("elevator", a + 3.0, b + 13.0)
                        .set("fill", "#8a6d00")
                        .set("font-size", 11),
                );
        }
        // walls: every robot's body stays inside them (the plan check's `boundary`)
        for w in walls(sc) {
            for ((xa, ya), (xb, yb)) in wall_sides(&w, &lay) {
                let (a, b) = lay.p(i, xa, ya);
                let (c, d) = lay.p(i, xb, yb);
                panel = panel.add(
                    Line::new()
                        .set("class", "wall")
                        .set("x1", a)
                        .set("y1", b)
                        .set("x2", c)
                        .set("y2", d)
                        .set("stroke", "#333")
                        .set("stroke-width", 3)
                        .add(Title::new("wall: bodies stay on its inner side")),
                );
            }
        }
        for (oi, o) in sc.obstacles.iter().enumerate() {
            if nearest_floor(&lay.floors, o.z) != i {
                continue;
            }
            let (cx, cy) = lay.p(i, o.x, o.y);
            let r = o.radius * lay.scale;
            let id = format!("obstacle[{oi}]");
            // inside when it fits, else beside
            let fit = (1.7 * r / (0.56 * id.len() as f32)).min(10.0);
            let (size, inside) = if fit >= 7.0 {
                (fit, true)
            } else {
                (10.0, false)
            };
            let label = id.clone();
            panel = panel
                .add(
                    Circle::new()
                        .set("cx", cx)
                        .set("cy", cy)
                        .set("r", r)
                        .set("fill", "#a4a4a4")
                        .set("stroke", "#555")
                        .add(Title::new(format!("{id} r = {} m z = {} m", o.radius, o.z))),
                )
                .add(
                    if inside {
                        text(label, cx, cy + 0.35 * size).set("text-anchor", "middle")
                    } else {
                        text(label, cx + r + 2.0, cy + 0.35 * size)
                    }
                    .set("class", "obstacle-id")
                    .set("font-size", format!("{size:.1}"))
                    .set("fill", if inside { "#fff" } else { "#444" }),
                );
        }
        // moving obstacles: the announced path (dashed) from a disc at the start
        for m in &sc.moving_obstacles {
            if nearest_floor(&lay.floors, m.z) != i {
                continue;
            }
            let pts: Vec<String> = m
                .path
                .iter()
                .map(|w| {
                    let (x, y) = lay.p(i, w.x, w.y);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            let Some(w0) = m.path.first() else {
                continue;
            };
            let (cx, cy) = lay.p(i, w0.x, w0.y);
            panel = panel
                .add(
                    Polyline::new()
                        .set("points", pts.join(" "))
                        .set("fill", "none")
                        .set("stroke", "#7a5c3a")
                        .set("stroke-width", 1.5)
                        .set("stroke-dasharray", "6,4"),
                )
                .add(
                    Circle::new()
                        .set("cx", cx)
                        .set("cy", cy)
                        .set("r", m.radius * lay.scale)
                        .set("fill", "#c8a27a")
                        .set("stroke", "#7a5c3a")
                        .add(Title::new(format!(
                            "{} (moving obstacle) r = {} m, announced path from t = {} s",
                            m.name, m.radius, w0.t
                        ))),
                )
                .add(
                    text(m.name.clone(), cx + m.radius * lay.scale + 2.0, cy + 3.5)
                        .set("font-size", 10)
                        .set("fill", "#7a5c3a"),
                );
        }
        for traj in ghost {
            for (pts, dashed) in paths_on(&lay, i, traj) {
                panel = panel.add(
                    Polyline::new()
                        .set("points", pts)
                        .set("fill", "none")
                        .set("stroke", "#9a9a9a")
                        .set("stroke-width", 1.5)
                        .set("stroke-dasharray", if dashed { "5,3" } else { "2,2" }),
                );
            }
        }
        for (k, traj) in poses.iter().enumerate() {
            let robot = &sc.robots[k];
            let colour = robot_colour(&robot.name, k, n);
            let mut g = Group::new()
                .set("class", "robot")
                .set("data-robot", robot.name.as_str())
                .set("stroke", colour.as_str())
                .set("fill", "none");
            if let Some(goal) = robot.goal {
                let last_z = traj.last().map_or(0.0, |p| p.z);
                let gf = nearest_floor(
                    &lay.floors,
                    if robot.goal_has_floor {
                        goal[2]
                    } else {
                        last_z
                    },
                );
                if gf == i {
                    let (gx, gy) = lay.p(i, goal[0], goal[1]);
                    let s = 5.0;
                    g = g
                        .add(
                            Circle::new()
                                .set("cx", gx)
                                .set("cy", gy)
                                .set("r", sc.success.goal_tolerance * lay.scale)
                                .set("stroke-dasharray", "4,3")
                                .set("stroke-width", 1)
                                .add(Title::new(format!("goal of {}", robot.name))),
                        )
                        .add(
                            Polyline::new()
                                .set(
                                    "points",
                                    format!("{},{} {},{}", gx - s, gy - s, gx + s, gy + s),
                                )
                                .set("stroke-width", 2),
                        )
                        .add(
                            Polyline::new()
                                .set(
                                    "points",
                                    format!("{},{} {},{}", gx - s, gy + s, gx + s, gy - s),
                                )
                                .set("stroke-width", 2),
                        );
                }
            }
            for (pts, dashed) in paths_on(&lay, i, traj) {
                let mut l = Polyline::new()
                    .set("points", pts)
                    .set("stroke-width", 2)
                    .set("stroke-linejoin", "round");
                if dashed {
                    l = l.set("stroke-dasharray", "6,3");
                }
                g = g.add(l);
            }
            for (mi, &t) in marks.iter().enumerate() {
                let Some(p) = traj.get(t) else { continue };
                let on = floors_at(&lay.floors, p.z);
                if !on.iter().any(|f| f == i) {
                    continue;
                }
                let opacity = if mi == 0 {
                    0.35
                } else if t == t_max {
                    0.15
                } else {
                    0.05
                };
                let mut shape = footprint(&lay, i, sc, k, p);
                shape.assign("class", "footprint");
                shape.assign("data-step", t);
                shape.assign("stroke-width", if mi == 0 || t == t_max { 2 } else { 1 });
                shape.assign("fill", colour.as_str());
                shape.assign("fill-opacity", opacity);
                if on.between {
                    shape.assign("stroke-dasharray", "4,2");
                }
                shape.append(Title::new(format!(
                    "{} at step {t} (z = {:.2} m)",
                    robot.name, p.z
                )));
                g = g.add(shape);
            }
            panel = panel.add(g);
        }
        doc = doc.add(panel);
    }
    doc = contact_rings(doc, &lay, markers);
    // legend: the robots, the symbols
    for (k, r) in sc.robots.iter().enumerate() {
        let (col, row) = (k % cols, k / cols);
        let x = LEFT + col as f32 * 150.0;
        let y = legend_top + 16.0 + row as f32 * 20.0;
        doc = doc
            .add(
                Rectangle::new()
                    .set("x", x)
                    .set("y", y - 9.0)
                    .set("width", 14)
                    .set("height", 10)
                    .set("fill", robot_colour(&r.name, k, n)),
            )
            .add(text(r.name.clone(), x + 18.0, y));
    }
    let y = legend_top + 16.0 + n.div_ceil(cols) as f32 * 20.0;
    let mut note = String::from(
        "footprints: start (filled), T/4, T/2, 3T/4 (faint), end (bold outline) · ×: goal, dashed circle: its tolerance",
    );
    if multi {
        note.push_str(" · dashed: between floors (elevator)");
    }
    note.push_str(" · red rings: contacts");
    if markers.iter().any(|m| m.rapier) {
        note.push_str(" (dashed: seen by rapier)");
    }
    if markers.len() > MAX_LABELS {
        note.push_str(&format!(" · the first {MAX_LABELS} labelled"));
    }
    doc = doc.add(text(note, LEFT, y).set("fill", "#444"));
    doc.to_string()
}

/// A ring at each marker on its floor's panel, the first [`MAX_LABELS`] labelled; a label
/// that would cover an earlier one moves down.
fn contact_rings(mut doc: Document, lay: &Layout, markers: &[Marker]) -> Document {
    let mut placed: Vec<(f32, f32, f32)> = Vec::new();
    let mut labels = Group::new()
        .set("class", "contact-labels")
        .set("font-size", 11)
        .set("fill", "#b00000")
        .set("stroke", "white")
        .set("stroke-width", 3)
        .set("paint-order", "stroke")
        .set("stroke-linejoin", "round");
    for (mi, m) in markers.iter().enumerate() {
        let i = nearest_floor(&lay.floors, m.z);
        let (cx, cy) = lay.p(i, m.x, m.y);
        let mut ring = Circle::new()
            .set("cx", cx)
            .set("cy", cy)
            .set("r", 7)
            .set("fill", "none")
            .set("stroke", "#e00000")
            .set("stroke-width", 2.5)
            .add(Title::new(m.label.clone()));
        if m.rapier {
            ring = ring.set("stroke-dasharray", "4,2");
        }
        doc = doc.add(ring);
        if mi >= MAX_LABELS {
            continue;
        }
        let w = 6.2 * m.text.chars().count() as f32;
        let (x, mut y) = (cx + 10.0, cy - 8.0);
        for _ in 0..6 {
            let hit = placed
                .iter()
                .any(|&(px, py, pw)| x < px + pw && px < x + w && (y - py).abs() < 13.0);
            if !hit {
                break;
            }
            y += 13.0;
        }
        placed.push((x, y, w));
        labels = labels.add(text(m.text.clone(), x, y));
    }
    doc.add(labels)
}

#[cfg(test)]
#[path = "svg_tests.rs"]
mod tests;
