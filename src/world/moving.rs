//! Moving obstacles: discs that follow a path given in the world file (waypoints with
//! times), which no robot controls.
//!
//! The planner sees a moving obstacle as a scripted entry of the broadcast, after the
//! robots: its poses at the control steps, scored by each robot's own `RobotCollision`
//! term like another robot that never yields (weight: the term's `per_robot` entry of the
//! obstacle's name, else the largest collision weight the robot gives any robot). The plan
//! check tests every robot against each obstacle at the steps and between them (positions
//! linear between the steps' positions, as the robots' poses are), and the execution in
//! rapier2d moves a kinematic ball along the same positions. In a closed loop the obstacle
//! may move otherwise than announced (the disturbances' `obstacle_paths`, e.g. a pedestrian
//! who stops); robots then replan against a constant-velocity prediction from the last two
//! observed positions.

use serde::{Deserialize, Serialize};

use crate::geometry::Obstacle;
use crate::math::{Pose, Real};

/// A point of a moving obstacle's path: where it is at time `t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time from the start (s).
    pub t: Real,
    /// Position (m).
    pub x: Real,
    /// Position (m).
    pub y: Real,
}

/// A disc that follows `path` (written `MovingObstacle(...)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MovingObstacle {
    /// Name used in reports and in robots' `per_robot` weights (unique among robots and
    /// moving obstacles).
    pub name: String,
    /// Radius (m, > 0).
    pub radius: Real,
    /// Floor height (m).
    #[serde(default)]
    pub z: Real,
    /// Waypoints in increasing time (at least one): linear in between, standing at the
    /// first before its time and at the last after it.
    pub path: Vec<Waypoint>,
}

/// Where a path is at time `time` (linear between waypoints, held before the first and
/// after the last). An empty path is at the origin.
pub fn path_position(path: &[Waypoint], time: Real) -> [Real; 2] {
    let Some(first) = path.first() else {
        return [0.0, 0.0];
    };
    if time <= first.t {
        return [first.x, first.y];
    }
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        if time <= b.t {
            let f = if b.t > a.t {
                (time - a.t) / (b.t - a.t)
            } else {
                1.0
            };
            return [a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)];
        }
    }
    let last = path[path.len() - 1];
    [last.x, last.y]
}

impl MovingObstacle {
    /// Its position at time `time` (s).
    pub fn position(&self, time: Real) -> [Real; 2] {
        path_position(&self.path, time)
    }

    /// Its poses at control steps `from + 1 ..= from + n` of period `dt` (heading 0).
    pub fn step_poses(&self, dt: Real, from: usize, n: usize) -> Vec<Pose> {
        (from + 1..=from + n)
            .map(|t| self.pose_at(t as Real * dt))
            .collect()
    }

    /// Its pose at time `time`.
    pub fn pose_at(&self, time: Real) -> Pose {
        let [x, y] = self.position(time);
        Pose {
            x,
            y,
            theta: 0.0,
            z: self.z,
        }
    }

    /// The static obstacle it is at pose `p`.
    pub fn at(&self, p: &Pose) -> Obstacle {
        Obstacle {
            x: p.x,
            y: p.y,
            z: self.z,
            radius: self.radius,
        }
    }

    /// Check the fields: `Err((field, message))`, the field relative to the obstacle.
    pub fn check(&self) -> Result<(), (String, String)> {
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err((
                "radius".into(),
                format!("must be a finite number > 0, got {}", self.radius),
            ));
        }
        if !self.z.is_finite() {
            return Err(("z".into(), format!("must be finite, got {}", self.z)));
        }
        check_path(&self.path).map_err(|(f, m)| (format!("path{f}"), m))
    }
}

/// Check a path: at least one waypoint, finite values, times increasing. `Err((field,
/// message))` with the field relative to the path (`[2].t`).
pub fn check_path(path: &[Waypoint]) -> Result<(), (String, String)> {
    if path.is_empty() {
        return Err((String::new(), "needs at least one waypoint".into()));
    }
    for (i, w) in path.iter().enumerate() {
        for (n, v) in [("t", w.t), ("x", w.x), ("y", w.y)] {
            if !v.is_finite() {
                return Err((format!("[{i}].{n}"), format!("must be finite, got {v}")));
            }
        }
        if i > 0 && w.t <= path[i - 1].t {
            return Err((
                format!("[{i}].t"),
                format!("times must increase: {} follows {}", w.t, path[i - 1].t),
            ));
        }
    }
    Ok(())
}

/// A constant-velocity prediction from two observed positions `dt` apart (`prev`, then
/// `now` at time `now_t`): a path through `now` at `now_t` that goes on at the observed
/// velocity for `ahead` seconds.
pub fn predict(
    prev: [Real; 2],
    now: [Real; 2],
    now_t: Real,
    dt: Real,
    ahead: Real,
) -> Vec<Waypoint> {
    let v = [(now[0] - prev[0]) / dt, (now[1] - prev[1]) / dt];
    vec![
        Waypoint {
            t: now_t,
            x: now[0],
            y: now[1],
        },
        Waypoint {
            t: now_t + ahead.max(dt),
            x: now[0] + v[0] * ahead.max(dt),
            y: now[1] + v[1] * ahead.max(dt),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(t: Real, x: Real, y: Real) -> Waypoint {
        Waypoint { t, x, y }
    }

    #[test]
    fn positions_are_linear_between_waypoints_and_held_outside() {
        let p = [wp(1.0, 0.0, 0.0), wp(3.0, 4.0, 2.0), wp(4.0, 4.0, 2.0)];
        assert_eq!(path_position(&p, 0.0), [0.0, 0.0]);
        assert_eq!(path_position(&p, 2.0), [2.0, 1.0]);
        assert_eq!(path_position(&p, 3.5), [4.0, 2.0]);
        assert_eq!(path_position(&p, 10.0), [4.0, 2.0]);
    }

    #[test]
    fn paths_must_have_increasing_finite_times() {
        assert!(check_path(&[]).is_err());
        let e = check_path(&[wp(0.0, 0.0, 0.0), wp(0.0, 1.0, 0.0)]).unwrap_err();
        assert_eq!(e.0, "[1].t");
        let e = check_path(&[wp(0.0, Real::NAN, 0.0)]).unwrap_err();
        assert_eq!(e.0, "[0].x");
        assert!(check_path(&[wp(0.0, 0.0, 0.0), wp(0.5, 1.0, 0.0)]).is_ok());
    }

    #[test]
    fn the_prediction_goes_on_at_the_observed_velocity() {
        let p = predict([0.0, 0.0], [0.5, 0.0], 2.0, 0.25, 4.0);
        assert_eq!(path_position(&p, 2.0), [0.5, 0.0]);
        let [x, y] = path_position(&p, 3.0);
        assert!((x - 2.5).abs() < 1e-5 && y == 0.0);
        // a stopped obstacle is predicted to stay
        let p = predict([1.0, 1.0], [1.0, 1.0], 2.0, 0.25, 4.0);
        assert_eq!(path_position(&p, 6.0), [1.0, 1.0]);
    }
}
