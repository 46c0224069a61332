//! Warnings about a valid world that will most likely not plan as meant: goals inside
//! obstacles or outside the robot's own boundary, starts in the same places. `dmbd check`
//! prints them; they never stop a run (a user may want to see such a plan fail).

use crate::geometry::{Footprint, Obstacle};
use crate::math::{Real, num};

use super::Scenario;

/// The planar radius of obstacle `o` (a sphere of its radius around `(x, y, z)`) at height
/// `z`, or `None` where the sphere does not reach that height.
fn radius_at(o: &Obstacle, z: Real) -> Option<Real> {
    let dz = z - o.z;
    (dz.abs() < o.radius).then(|| (o.radius * o.radius - dz * dz).sqrt())
}

/// How far the body reaches around the reference point in every direction (m): a disc's
/// radius; 0 for a rectangle, whose reference point may sit on its edge (`rear`).
fn reach(f: &Footprint) -> Real {
    match f {
        Footprint::Circle { radius } => *radius,
        _ => 0.0,
    }
}

/// What is wrong with the point `(x, y, z)` of a robot with footprint `f` and cost terms
/// `costs`: the obstacles its body cannot avoid there, and the boundary sides it is beyond.
fn point_problems(
    sc: &Scenario,
    f: &Footprint,
    costs: &[crate::cost::Term],
    (x, y, z): (Real, Real, Real),
) -> Vec<String> {
    let mut out = Vec::new();
    for (i, o) in sc.obstacles.iter().enumerate() {
        if let Some(r) = radius_at(o, z) {
            let d = ((x - o.x).powi(2) + (y - o.y).powi(2)).sqrt();
            if d < r + reach(f) {
                out.push(format!(
                    "overlaps obstacle[{i}] (centre ({}, {}) m, radius {} m; {} m from its centre)",
                    num(o.x),
                    num(o.y),
                    num(o.radius),
                    num(d)
                ));
            }
        }
    }
    for t in costs {
        if let Some([x0, x1, y0, y1]) = t.boundary_limits() {
            let sides = [
                (x < x0, format!("x < x_min = {} m", num(x0))),
                (x > x1, format!("x > x_max = {} m", num(x1))),
                (y < y0, format!("y < y_min = {} m", num(y0))),
                (y > y1, format!("y > y_max = {} m", num(y1))),
            ];
            for (bad, what) in sides {
                if bad {
                    out.push(format!("lies outside its Boundary ({what})"));
                }
            }
        }
    }
    out
}

/// Every warning about `sc`, one line each, naming the robot and the field.
pub fn warnings(sc: &Scenario) -> Vec<String> {
    let mut out = Vec::new();
    for (k, r) in sc.robots.iter().enumerate() {
        let start = r.dynamics.pose(&r.start, r.floor);
        for p in point_problems(sc, &r.footprint, &r.costs, (start.x, start.y, start.z)) {
            out.push(format!(
                "robots[{k}] ({}): the start ({}, {}) m {p}",
                r.name,
                num(start.x),
                num(start.y)
            ));
        }
        if let Some(g) = r.goal {
            for p in point_problems(sc, &r.footprint, &r.costs, (g[0], g[1], g[2])) {
                out.push(format!(
                    "robots[{k}] ({}): the goal ({}, {}) m {p}",
                    r.name,
                    num(g[0]),
                    num(g[1])
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Scenario {
        let dir = std::env::temp_dir().join(format!("dmbd-lint-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("w.ron");
        std::fs::write(&f, text).unwrap();
        super::super::load(&f, 0, &Default::default()).unwrap()
    }

    #[test]
    fn a_goal_beyond_the_robots_boundary_is_named_with_the_side() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/parking.ron");
        let text = std::fs::read_to_string(path).unwrap();
        assert!(warnings(&load(&text)).is_empty());
        // blue's goal (−5, 5) moved past x_max = 15
        let moved = text.replacen("goal: [-5.0, 5.0]", "goal: [16.0, 5.0]", 1);
        assert_ne!(moved, text);
        let w = warnings(&load(&moved));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains(
                "(blue): the goal (16, 5) m lies outside its Boundary (x > x_max = 15 m)"
            ),
            "{w:?}"
        );
    }
}
