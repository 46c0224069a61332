//! SVG top views of a plan: obstacles, elevator zones, each robot's path in its own colour,
//! footprints at the start, at a few intermediate times and at the end, goals with their
//! tolerance, and the first step of every contact. Upper-floor path segments are dashed.

use svg::Document;
use svg::node::element::{Circle, Group, Line, Polygon, Rectangle, Text, Title};

use crate::math::{Pose, Real};
use crate::sim::Execution;
use crate::validation::Validation;
use crate::viewer::colour::robot_colour;
use crate::world::Scenario;

struct Frame {
    x0: Real,
    y1: Real,
    scale: Real,
}

impl Frame {
    fn p(&self, x: Real, y: Real) -> (f32, f32) {
        ((x - self.x0) * self.scale, (self.y1 - y) * self.scale)
    }
}

/// A red ring on the picture: where a contact happened, with a tooltip.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// World x (m).
    pub x: Real,
    /// World y (m).
    pub y: Real,
    /// Tooltip.
    pub label: String,
}

fn validation_markers(sc: &Scenario, poses: &[Vec<Pose>], v: &Validation) -> Vec<Marker> {
    v.collisions
        .contacts
        .iter()
        .filter_map(|c| {
            let k = sc.robots.iter().position(|r| r.name == c.a)?;
            let p = poses[k].get(c.first_step)?;
            Some(Marker {
                x: p.x,
                y: p.y,
                label: format!(
                    "model contact {} × {} from step {} for {} steps",
                    c.a, c.b, c.first_step, c.steps
                ),
            })
        })
        .collect()
}

fn execution_markers(ex: &Execution) -> Vec<Marker> {
    ex.contacts
        .iter()
        .map(|c| Marker {
            x: c.position[0],
            y: c.position[1],
            label: format!(
                "rapier contact {} × {} at {:.2} s (step {}), {:.2} s long, depth {:.3} m",
                c.a, c.b, c.first_time_s, c.first_step, c.duration_s, c.max_depth
            ),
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

/// Render the plan as an SVG document (text): red rings at the model's contacts, and at
/// rapier's contacts when an execution is given.
pub fn plan_svg(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    v: &Validation,
    ex: Option<&Execution>,
) -> String {
    let mut markers = validation_markers(sc, poses, v);
    if let Some(ex) = ex {
        markers.extend(execution_markers(ex));
    }
    let status = if v.success { "success" } else { "FAILED" };
    render(sc, poses, None, &markers, status)
}

/// Render an execution: executed paths and footprints in the robots' colours over the
/// planned paths in grey, red rings where rapier saw contacts.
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
        &execution_markers(ex),
        &status,
    )
}

fn render(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    ghost: Option<&[Vec<Pose>]>,
    markers: &[Marker],
    status: &str,
) -> String {
    // bounds
    let (mut x0, mut x1, mut y0, mut y1) = (
        Real::INFINITY,
        Real::NEG_INFINITY,
        Real::INFINITY,
        Real::NEG_INFINITY,
    );
    let mut grow = |x: Real, y: Real, r: Real| {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x - r);
            x1 = x1.max(x + r);
            y0 = y0.min(y - r);
            y1 = y1.max(y + r);
        }
    };
    for (k, traj) in poses.iter().enumerate() {
        let r = sc.robots[k].footprint.bounding_radius() * 1.2;
        for p in traj {
            grow(p.x, p.y, r);
        }
        if let Some(g) = sc.robots[k].goal {
            grow(g[0], g[1], sc.success.goal_tolerance);
        }
    }
    for o in &sc.obstacles {
        grow(o.x, o.y, o.radius);
    }
    for z in &sc.elevators {
        grow(z.x_min, z.y_min, 0.0);
        grow(z.x_max, z.y_max, 0.0);
    }
    let margin = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
    let (x0, x1, y0, y1) = (x0 - margin, x1 + margin, y0 - margin, y1 + margin);
    let width_px = 900.0;
    let scale = width_px / (x1 - x0);
    let height_px = (y1 - y0) * scale;
    let f = Frame { x0, y1, scale };
    let legend_h = 22.0 * (1 + sc.robots.len().div_ceil(6)) as f32;
    let mut doc = Document::new()
        .set("viewBox", (0.0, 0.0, width_px, height_px + legend_h))
        .set("width", width_px)
        .set("height", height_px + legend_h)
        .set("font-family", "sans-serif")
        .set("font-size", 12);
    doc = doc.add(
        Rectangle::new()
            .set("width", width_px)
            .set("height", height_px)
            .set("fill", "#fbfbf8")
            .set("stroke", "#ccc"),
    );
    for z in &sc.elevators {
        let (a, b) = f.p(z.x_min, z.y_max);
        let (c, d) = f.p(z.x_max, z.y_min);
        doc = doc.add(
            Rectangle::new()
                .set("x", a)
                .set("y", b)
                .set("width", c - a)
                .set("height", d - b)
                .set("fill", "#f6e7a8")
                .set("stroke", "#c9a227")
                .add(Title::new("elevator zone")),
        );
        doc = doc.add(
            Text::new("elevator")
                .set("x", a + 3.0)
                .set("y", b + 13.0)
                .set("fill", "#8a6d00"),
        );
    }
    for (i, o) in sc.obstacles.iter().enumerate() {
        let (cx, cy) = f.p(o.x, o.y);
        let fill = if o.z > 0.0 { "#d9d9e8" } else { "#9a9a9a" };
        let mut c = Circle::new()
            .set("cx", cx)
            .set("cy", cy)
            .set("r", o.radius * scale)
            .set("fill", fill)
            .set("stroke", "#555");
        if o.z > 0.0 {
            c = c.set("stroke-dasharray", "3,2");
        }
        doc = doc.add(c.add(Title::new(format!("obstacle[{i}] z = {}", o.z))));
    }
    let n = sc.robots.len();
    let t_max = poses.first().map_or(0, |p| p.len().saturating_sub(1));
    let marks: Vec<usize> = if t_max >= 4 {
        vec![0, t_max / 4, t_max / 2, 3 * t_max / 4, t_max]
    } else {
        (0..=t_max).collect()
    };
    let ground = sc
        .robots
        .iter()
        .map(|r| r.start_z())
        .fold(Real::INFINITY, Real::min);
    for traj in ghost.unwrap_or(&[]) {
        let pts: Vec<String> = traj
            .iter()
            .map(|p| f.p(p.x, p.y))
            .map(|(x, y)| format!("{x:.1},{y:.1}"))
            .collect();
        doc = doc.add(
            svg::node::element::Polyline::new()
                .set("points", pts.join(" "))
                .set("fill", "none")
                .set("stroke", "#9a9a9a")
                .set("stroke-width", 1.5)
                .set("stroke-dasharray", "2,2"),
        );
    }
    for (k, traj) in poses.iter().enumerate() {
        let robot = &sc.robots[k];
        let colour = robot_colour(&robot.name, k, n);
        let mut g = Group::new()
            .set("stroke", colour.as_str())
            .set("fill", "none");
        if let Some(goal) = robot.goal {
            let (gx, gy) = f.p(goal[0], goal[1]);
            g = g.add(
                Circle::new()
                    .set("cx", gx)
                    .set("cy", gy)
                    .set("r", sc.success.goal_tolerance * scale)
                    .set("stroke-dasharray", "4,3")
                    .set("stroke-width", 1)
                    .add(Title::new(format!("goal of {}", robot.name))),
            );
            let s = 5.0;
            g = g.add(
                Line::new()
                    .set("x1", gx - s)
                    .set("y1", gy - s)
                    .set("x2", gx + s)
                    .set("y2", gy + s)
                    .set("stroke-width", 2),
            );
            g = g.add(
                Line::new()
                    .set("x1", gx - s)
                    .set("y1", gy + s)
                    .set("x2", gx + s)
                    .set("y2", gy - s)
                    .set("stroke-width", 2),
            );
        }
        for w in traj.windows(2) {
            let (a, b) = (f.p(w[0].x, w[0].y), f.p(w[1].x, w[1].y));
            let mut l = Line::new()
                .set("x1", a.0)
                .set("y1", a.1)
                .set("x2", b.0)
                .set("y2", b.1)
                .set("stroke-width", 2);
            if w[1].z > ground + 1e-3 {
                l = l.set("stroke-dasharray", "6,3");
            }
            g = g.add(l);
        }
        for (mi, &t) in marks.iter().enumerate() {
            let Some(p) = traj.get(t) else { continue };
            let pts: Vec<String> = robot
                .footprint
                .corners(p)
                .iter()
                .map(|&(x, y)| f.p(x, y))
                .map(|(x, y)| format!("{x:.1},{y:.1}"))
                .collect();
            let start_or_end = mi == 0 || t == t_max;
            let mut poly = Polygon::new()
                .set("points", pts.join(" "))
                .set("stroke-width", if start_or_end { 2 } else { 1 })
                .set("fill", colour.as_str())
                .set(
                    "fill-opacity",
                    if mi == 0 {
                        0.35
                    } else if t == t_max {
                        0.15
                    } else {
                        0.05
                    },
                )
                .add(Title::new(format!(
                    "{} at step {t} (z = {:.2})",
                    robot.name, p.z
                )));
            if p.z > ground + 1e-3 {
                poly = poly.set("stroke-dasharray", "4,2");
            }
            g = g.add(poly);
        }
        doc = doc.add(g);
    }
    // contacts: a red ring at each marker
    for m in markers {
        let (cx, cy) = f.p(m.x, m.y);
        doc = doc.add(
            Circle::new()
                .set("cx", cx)
                .set("cy", cy)
                .set("r", 7)
                .set("fill", "none")
                .set("stroke", "#e00000")
                .set("stroke-width", 2.5)
                .add(Title::new(m.label.clone())),
        );
    }
    // legend
    for (k, r) in sc.robots.iter().enumerate() {
        let (col, row) = (k % 6, k / 6);
        let x = 10.0 + col as f32 * 148.0;
        let y = height_px + 16.0 + row as f32 * 20.0;
        doc = doc.add(
            Rectangle::new()
                .set("x", x)
                .set("y", y - 9.0)
                .set("width", 14)
                .set("height", 10)
                .set("fill", robot_colour(&r.name, k, n)),
        );
        doc = doc.add(Text::new(r.name.clone()).set("x", x + 18.0).set("y", y));
    }
    let y = height_px + 16.0 + sc.robots.len().div_ceil(6) as f32 * 20.0;
    let note = format!(
        "{} · seed {} · {} · filled: start, faint: t = T/4, T/2, 3T/4, end · dashed: upper floor · red rings: contacts",
        sc.name, sc.seed, status
    );
    doc = doc.add(Text::new(note).set("x", 10).set("y", y).set("fill", "#444"));
    doc.to_string()
}
