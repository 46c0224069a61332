//! dmbd's plans, executions and worlds as ROS 2 messages, under REP-103 / REP-105: one
//! fixed frame `map` (x east, y north, z up, metres), a frame `<robot>/base_link` per robot
//! at its reference point, yaw counter-clockwise from +x and wrapped to (−π, π].
//!
//! The functions here are pure: the MCAP writer ([`super::mcap`]) and the live DDS node
//! ([`super::live`]) publish what they return.

use super::msgs::{
    ColorRgba, Header, Marker, MarkerArray, Path, Point, Pose, PoseStamped, Quaternion, Time,
    TransformStamped, Vector3,
};
use crate::geometry::Footprint;
use crate::math::{Real, wrap_pi};
use crate::world::Scenario;

/// The fixed frame every pose is expressed in.
pub const MAP: &str = "map";

/// Height of the footprint markers of flat robots (m): drawing only.
pub const FLAT_MARKER_HEIGHT: f64 = 0.2;

/// Robot names as ROS name tokens, in id order: every character that is not an ASCII
/// letter, digit or `_` becomes `_`, a leading digit (or an empty name) gets an `r` in
/// front, and a name that would repeat an earlier one gets `_<id>` appended. `r0` stays
/// `r0`; `blue car` becomes `blue_car`.
pub fn ros_names(names: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(names.len());
    for (k, n) in names.iter().enumerate() {
        let mut s: String = n
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
            s.insert(0, 'r');
        }
        if out.contains(&s) {
            s = format!("{s}_{k}");
        }
        out.push(s);
    }
    out
}

/// The frame of robot `name` (a [`ros_names`] token).
pub fn base_link(name: &str) -> String {
    format!("{name}/base_link")
}

/// Nanoseconds of step `k` after the start: `k · dt` with dt as its shortest decimal
/// (`0.1`, not the `f32` 0.100000001…), rounded to the nanosecond.
pub fn step_nanos(k: usize, dt: Real) -> u64 {
    let dt = crate::math::shortest_decimal(dt);
    (k as f64 * dt * 1e9).round().max(0.0) as u64
}

/// The pose of `[x, y, θ, z]` in `map`.
pub fn pose(p: &[Real; 4]) -> Pose {
    Pose {
        position: Point {
            x: f64::from(p[0]),
            y: f64::from(p[1]),
            z: f64::from(p[3]),
        },
        orientation: Quaternion::from_yaw(wrap_pi(f64::from(p[2]))),
    }
}

/// A header in `frame` at `ns` nanoseconds.
pub fn header(frame: &str, ns: u64) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: frame.to_string(),
    }
}

/// Poses `[x, y, θ, z]` at steps `first, first + 1, …` as a path in `map`, pose k stamped
/// `start_ns` + its step's time; the path's own stamp is its first pose's.
pub fn path(poses: &[[Real; 4]], first: usize, start_ns: u64, dt: Real) -> Path {
    let stamp = start_ns + step_nanos(first, dt);
    Path {
        header: header(MAP, stamp),
        poses: poses
            .iter()
            .enumerate()
            .map(|(i, p)| pose_stamped(p, start_ns + step_nanos(first + i, dt)))
            .collect(),
    }
}

/// One pose in `map` at `ns`.
pub fn pose_stamped(p: &[Real; 4], ns: u64) -> PoseStamped {
    PoseStamped {
        header: header(MAP, ns),
        pose: pose(p),
    }
}

/// `map → <robot>/base_link` at `ns`.
pub fn transform(robot: &str, p: &[Real; 4], ns: u64) -> TransformStamped {
    let q = pose(p);
    TransformStamped {
        header: header(MAP, ns),
        child_frame_id: base_link(robot),
        transform: super::msgs::Transform {
            translation: Vector3 {
                x: q.position.x,
                y: q.position.y,
                z: q.position.z,
            },
            rotation: q.orientation,
        },
    }
}

/// A CSS colour (`#rrggbb` or `hsl(…)`) at opacity `a`.
fn colour(css: &str, a: f32) -> ColorRgba {
    let [r, g, b] = crate::viewer::gif::parse_colour(css);
    ColorRgba {
        r: f32::from(r) / 255.0,
        g: f32::from(g) / 255.0,
        b: f32::from(b) / 255.0,
        a,
    }
}

fn marker(ns: &str, id: usize, kind: i32, frame: &str, stamp: u64) -> Marker {
    Marker {
        header: header(frame, stamp),
        ns: ns.to_string(),
        id: i32::try_from(id).unwrap_or(i32::MAX),
        kind,
        action: Marker::ADD,
        ..Marker::default()
    }
}

/// The world as markers, all at `stamp` and kept until replaced:
///
/// | namespace | shape | frame | what |
/// |---|---|---|---|
/// | `obstacles` | `SPHERE` | `map` | obstacle `i` (id `i`): centre `(x, y, z)`, diameter 2r |
/// | `elevators` | `CUBE` | `map` | zone `i` on floor `f` (id `i · floors + f`), 5 cm thick |
/// | `goals` | `CYLINDER` | `map` | robot `k`'s goal (id `k`): a 2 cm disc of the goal tolerance's radius, robot colour |
/// | `footprints` | `CUBE` / `CYLINDER` | `<robot>/base_link`, frame-locked | robot `k`'s body (id `k`), robot colour |
/// | `names` | `TEXT_VIEW_FACING` | `<robot>/base_link`, frame-locked | robot `k`'s name (id `k`), 0.6 m tall |
///
/// A `Rect` footprint's box is centred `(0.5 − rear) · length` ahead of `base_link`;
/// its height is the footprint's `height`, [`FLAT_MARKER_HEIGHT`] when that is 0, and it
/// sits on the floor (base at the robot's z). A `Circle` is a cylinder of its radius.
pub fn world_markers(sc: &Scenario, names: &[String], stamp: u64) -> MarkerArray {
    let mut m = Vec::new();
    let grey = ColorRgba {
        r: 0.45,
        g: 0.45,
        b: 0.45,
        a: 0.8,
    };
    for (i, o) in sc.obstacles.iter().enumerate() {
        let d = 2.0 * f64::from(o.radius);
        let mut k = marker("obstacles", i, Marker::SPHERE, MAP, stamp);
        k.pose = pose(&[o.x, o.y, 0.0, o.z]);
        k.scale = Vector3 { x: d, y: d, z: d };
        k.color = grey;
        m.push(k);
    }
    let floors = floors(sc);
    for (i, z) in sc.elevators.iter().enumerate() {
        for (f, h) in floors.iter().enumerate() {
            let mut k = marker("elevators", i * floors.len() + f, Marker::CUBE, MAP, stamp);
            k.pose = pose(&[
                0.5 * (z.x_min + z.x_max),
                0.5 * (z.y_min + z.y_max),
                0.0,
                *h,
            ]);
            k.scale = Vector3 {
                x: f64::from(z.x_max - z.x_min),
                y: f64::from(z.y_max - z.y_min),
                z: 0.05,
            };
            k.color = ColorRgba {
                r: 0.95,
                g: 0.75,
                b: 0.2,
                a: 0.35,
            };
            m.push(k);
        }
    }
    let n = sc.robots.len();
    for (k, (r, name)) in sc.robots.iter().zip(names).enumerate() {
        let css = crate::viewer::colour::robot_colour(&r.name, k, n);
        if let Some(g) = r.goal {
            let z = if r.goal_has_floor { g[2] } else { r.floor };
            let d = 2.0 * f64::from(sc.success.goal_tolerance);
            let mut mk = marker("goals", k, Marker::CYLINDER, MAP, stamp);
            mk.pose = pose(&[g[0], g[1], r.goal_heading.unwrap_or(0.0), z]);
            mk.scale = Vector3 {
                x: d,
                y: d,
                z: 0.02,
            };
            mk.color = colour(&css, 0.35);
            m.push(mk);
        }
        let frame = base_link(name);
        let (kind, dx, scale) = match r.footprint {
            Footprint::Circle { radius } => {
                let d = 2.0 * f64::from(radius);
                (
                    Marker::CYLINDER,
                    0.0,
                    Vector3 {
                        x: d,
                        y: d,
                        z: FLAT_MARKER_HEIGHT,
                    },
                )
            }
            Footprint::Rect {
                length,
                width,
                rear,
                height,
            } => (
                Marker::CUBE,
                f64::from((0.5 - rear) * length),
                Vector3 {
                    x: f64::from(length),
                    y: f64::from(width),
                    z: if height > 0.0 {
                        f64::from(height)
                    } else {
                        FLAT_MARKER_HEIGHT
                    },
                },
            ),
        };
        let mut body = marker("footprints", k, kind, &frame, stamp);
        body.pose.position = Point {
            x: dx,
            y: 0.0,
            z: scale.z / 2.0,
        };
        body.scale = scale;
        body.color = colour(&css, 0.9);
        body.frame_locked = true;
        m.push(body);
        let mut label = marker("names", k, Marker::TEXT_VIEW_FACING, &frame, stamp);
        label.pose.position.z = scale.z + 0.5;
        label.scale.z = 0.6;
        label.color = colour(&css, 1.0);
        label.text = r.name.clone();
        label.frame_locked = true;
        m.push(label);
    }
    MarkerArray { markers: m }
}

/// The world's floor heights, increasing: the floors report.json's `scene.floors` and
/// the pictures use (robots' start, fixed and goal floors, elevator tops).
pub fn floors(sc: &Scenario) -> Vec<Real> {
    crate::viewer::scene::scenario_floors(sc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_ros_tokens_without_clashes() {
        let n = ros_names(&[
            "r0".into(),
            "blue car".into(),
            "blue-car".into(),
            "7up".into(),
            String::new(),
        ]);
        assert_eq!(n, ["r0", "blue_car", "blue_car_2", "r7up", "r"]);
    }

    #[test]
    fn steps_are_decimal_multiples_of_dt() {
        assert_eq!(step_nanos(198, 0.1), 19_800_000_000);
        assert_eq!(step_nanos(3, 0.05), 150_000_000);
    }

    #[test]
    fn yaw_is_wrapped_into_the_half_open_interval() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-3.5) - (-3.5 + 2.0 * PI)).abs() < 1e-12);
        assert_eq!(wrap_pi(0.25), 0.25);
        let p = pose(&[1.0, 2.0, 7.0, 3.0]);
        assert!((p.orientation.yaw() - wrap_pi(7.0_f32 as f64)).abs() < 1e-9);
        assert_eq!(p.position.z, 3.0);
    }
}
