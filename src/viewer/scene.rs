//! What `report.json` keeps for the viewer: the drawable world ([`Scene`]) with the planned
//! poses, and the denoising [`History`]. Both round lengths to millimetres (and headings to
//! milliradians) so the saved report stays small and diffs stay quiet.

use serde::{Deserialize, Serialize};

use super::colour::robot_colour;
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, Obstacle, Zone};
use crate::math::{Pose, Real};
use crate::validation::{rollout_team, team_poses};
use crate::world::Scenario;

/// Floors closer than this are the same floor (m).
pub const FLOOR_EPS: Real = 1e-3;

/// Round to three decimals (millimetres for lengths, milliradians for angles).
#[inline]
pub fn mm(v: Real) -> Real {
    if v.is_finite() {
        (v * 1000.0).round() / 1000.0
    } else {
        v
    }
}

/// A robot's shape as the viewer draws it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum SceneFootprint {
    /// A disc centred on the reference point.
    Circle {
        /// Radius (m).
        radius: Real,
    },
    /// A rectangle spanning `[-rear·length, (1 − rear)·length]` along the heading and
    /// `±width/2` across it.
    Rect {
        /// Length along the heading (m).
        length: Real,
        /// Width across the heading (m).
        width: Real,
        /// Fraction of the length behind the reference point.
        rear: Real,
    },
}

impl From<Footprint> for SceneFootprint {
    fn from(f: Footprint) -> Self {
        match f {
            Footprint::Circle { radius } => SceneFootprint::Circle { radius },
            Footprint::Rect {
                length,
                width,
                rear,
                ..
            } => SceneFootprint::Rect {
                length,
                width,
                rear,
            },
        }
    }
}

impl SceneFootprint {
    /// Radius of the smallest disc around the reference point that holds the shape (m).
    pub fn reach(&self) -> Real {
        match *self {
            SceneFootprint::Circle { radius } => radius,
            SceneFootprint::Rect {
                length,
                width,
                rear,
            } => {
                let l = (rear.max(1.0 - rear)) * length;
                (l * l + 0.25 * width * width).sqrt()
            }
        }
    }
}

/// One robot of the scene: public, drawable facts only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneRobot {
    /// Name.
    pub name: String,
    /// CSS colour (the same as in `plan.svg`).
    pub colour: String,
    /// Shape.
    pub footprint: SceneFootprint,
    /// Goal `[x, y, z]` (null: no goal).
    pub goal: Option<[Real; 3]>,
    /// Whether the goal's z (floor) counts.
    pub goal_has_floor: bool,
}

/// The drawable world of a run plus its planned poses: everything `dmbd view` needs to
/// draw the plan again from `report.json` alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Time step of the poses (s).
    pub dt: Real,
    /// Drawing bounds `[x_min, y_min, x_max, y_max]` (m): obstacles, elevator zones, goals
    /// and the planned poses, plus a 5 % margin.
    pub bounds: [Real; 4],
    /// Goal tolerance of the success criteria (m).
    pub goal_tolerance: Real,
    /// Floor heights in increasing order (m); one entry for flat worlds.
    pub floors: Vec<Real>,
    /// Spherical obstacles (centre height `z` picks the floor).
    pub obstacles: Vec<Obstacle>,
    /// Elevator zones (on every floor).
    pub elevators: Vec<Zone>,
    /// Robots, in id order.
    pub robots: Vec<SceneRobot>,
    /// Planned poses `x(0) … x(T)` per robot as `[x, y, theta, z]` (m, rad), rounded to
    /// millimetres / milliradians.
    pub poses: Vec<Vec<[Real; 4]>>,
    /// Moving obstacles at their announced positions (empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moving: Vec<SceneMoving>,
    /// Walls the bodies stay inside (`Boundary` terms with a body part):
    /// `[x_min, x_max, y_min, y_max]` (m), `null` for an open side (empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub walls: Vec<[Option<Real>; 4]>,
}

/// A moving obstacle as the plan saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneMoving {
    /// Its name.
    pub name: String,
    /// Disc radius (m).
    pub radius: Real,
    /// Floor height (m).
    pub z: Real,
    /// Announced position `[x, y]` at every control step `0 … T` (m, rounded to mm).
    pub positions: Vec<[Real; 2]>,
}

/// `[x, y, theta, z]` of a pose, rounded.
pub fn pose_row(p: &Pose) -> [Real; 4] {
    [mm(p.x), mm(p.y), mm(p.theta), mm(p.z)]
}

/// Bounds of points with radii, with a 5 % margin (at least 1 m of extent).
pub(crate) struct Bounds {
    x0: Real,
    y0: Real,
    x1: Real,
    y1: Real,
}

impl Bounds {
    pub(crate) fn new() -> Self {
        Bounds {
            x0: Real::INFINITY,
            y0: Real::INFINITY,
            x1: Real::NEG_INFINITY,
            y1: Real::NEG_INFINITY,
        }
    }

    pub(crate) fn grow(&mut self, x: Real, y: Real, r: Real) {
        if x.is_finite() && y.is_finite() {
            self.x0 = self.x0.min(x - r);
            self.x1 = self.x1.max(x + r);
            self.y0 = self.y0.min(y - r);
            self.y1 = self.y1.max(y + r);
        }
    }

    /// `[x_min, y_min, x_max, y_max]` of what was grown, without a margin (None: nothing).
    pub(crate) fn extent(&self) -> Option<[Real; 4]> {
        (self.x0.is_finite() && self.y0.is_finite()).then_some([self.x0, self.y0, self.x1, self.y1])
    }

    /// The extent with a 5 % margin (at least 1 m of extent), rounded to millimetres;
    /// `[-1, -1, 1, 1]` when nothing was grown.
    pub(crate) fn finish(&self) -> [Real; 4] {
        let Some([x0, y0, x1, y1]) = self.extent() else {
            return [-1.0, -1.0, 1.0, 1.0];
        };
        let margin = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
        [
            mm(x0 - margin),
            mm(y0 - margin),
            mm(x1 + margin),
            mm(y1 + margin),
        ]
    }
}

/// Insert `z` into the sorted floor list unless a floor within [`FLOOR_EPS`] exists.
fn add_floor(floors: &mut Vec<Real>, z: Real) {
    if !z.is_finite() || floors.iter().any(|f| (f - z).abs() < FLOOR_EPS) {
        return;
    }
    floors.push(mm(z));
    floors.sort_by(|a, b| a.total_cmp(b));
}

/// The floor heights of `sc` in increasing order (m), as every picture draws them: each
/// robot's start height, floor, elevator top and 3-D goal height, floors closer than
/// [`FLOOR_EPS`] merged; one floor at 0 when there is none.
pub fn scenario_floors(sc: &Scenario) -> Vec<Real> {
    let mut floors = Vec::new();
    for r in &sc.robots {
        add_floor(&mut floors, r.start_z());
        add_floor(&mut floors, r.floor);
        if let Dynamics::ElevatorBicycle { top, .. } = r.dynamics {
            add_floor(&mut floors, top);
        }
        if r.goal_has_floor
            && let Some(g) = r.goal
        {
            add_floor(&mut floors, g[2]);
        }
    }
    if floors.is_empty() {
        floors.push(0.0);
    }
    floors
}

/// Index of the floor of `floors` nearest to height `z` (0 for an empty list).
pub fn nearest_floor(floors: &[Real], z: Real) -> usize {
    let mut best = 0;
    for (i, f) in floors.iter().enumerate() {
        if (f - z).abs() < (floors[best] - z).abs() {
            best = i;
        }
    }
    best
}

/// The floors a body at height `z` is drawn on: the floor within [`FLOOR_EPS`] of `z`
/// (`between` false), or, in an elevator, the two floors it is between (`between` true);
/// below the lowest or above the highest floor, the nearest.
pub fn floors_at(floors: &[Real], z: Real) -> FloorsAt {
    if let Some(i) = floors.iter().position(|h| (h - z).abs() < FLOOR_EPS) {
        return FloorsAt {
            floors: [i, i],
            between: false,
        };
    }
    match floors.iter().position(|h| *h > z) {
        Some(0) | None => {
            let i = nearest_floor(floors, z);
            FloorsAt {
                floors: [i, i],
                between: false,
            }
        }
        Some(i) => FloorsAt {
            floors: [i - 1, i],
            between: true,
        },
    }
}

/// Where a body is drawn ([`floors_at`]): one floor (both entries equal) or the two it is
/// between.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FloorsAt {
    /// The floor indices (equal unless `between`).
    pub floors: [usize; 2],
    /// Between two floors (in an elevator).
    pub between: bool,
}

impl FloorsAt {
    /// The distinct floor indices.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        let n = if self.between { 2 } else { 1 };
        self.floors.iter().copied().take(n)
    }
}

impl Scene {
    /// The scene of `sc` with the planned poses `x(0) … x(T)` of every robot.
    pub fn new(sc: &Scenario, poses: &[Vec<Pose>]) -> Scene {
        let n = sc.robots.len();
        let floors = scenario_floors(sc);
        let mut b = Bounds::new();
        for (k, traj) in poses.iter().enumerate() {
            let r = sc
                .robots
                .get(k)
                .map_or(0.0, |r| r.footprint.bounding_radius());
            for p in traj {
                b.grow(p.x, p.y, r);
            }
        }
        for r in &sc.robots {
            if let Some(g) = r.goal {
                b.grow(g[0], g[1], sc.success.goal_tolerance);
            }
        }
        for o in &sc.obstacles {
            b.grow(o.x, o.y, o.radius);
        }
        for z in &sc.elevators {
            b.grow(z.x_min, z.y_min, 0.0);
            b.grow(z.x_max, z.y_max, 0.0);
        }
        let walls = crate::validation::walls(sc);
        for w in &walls {
            // a closed rectangle (a CL-CBS map) is shown whole
            if w.iter().all(|v| v.is_finite()) {
                b.grow(w[0], w[2], 0.0);
                b.grow(w[1], w[3], 0.0);
            }
        }
        let steps = poses.first().map_or(0, |p| p.len());
        let moving: Vec<SceneMoving> = sc
            .moving_obstacles
            .iter()
            .zip(crate::validation::announced_positions(sc, steps))
            .map(|(m, at)| {
                for p in &at {
                    b.grow(p[0], p[1], m.radius);
                }
                SceneMoving {
                    name: m.name.clone(),
                    radius: m.radius,
                    z: m.z,
                    positions: at.iter().map(|p| [mm(p[0]), mm(p[1])]).collect(),
                }
            })
            .collect();
        Scene {
            moving,
            walls: walls
                .iter()
                .map(|w| w.map(|v| v.is_finite().then_some(v)))
                .collect(),
            dt: sc.dt,
            bounds: b.finish(),
            goal_tolerance: sc.success.goal_tolerance,
            floors,
            obstacles: sc.obstacles.clone(),
            elevators: sc.elevators.clone(),
            robots: sc
                .robots
                .iter()
                .enumerate()
                .map(|(k, r)| SceneRobot {
                    name: r.name.clone(),
                    colour: robot_colour(&r.name, k, n),
                    footprint: r.footprint.into(),
                    goal: r.goal,
                    goal_has_floor: r.goal_has_floor,
                })
                .collect(),
            poses: poses
                .iter()
                .map(|t| t.iter().map(pose_row).collect())
                .collect(),
        }
    }

    /// Index of the floor nearest to height `z`.
    pub fn floor_of(&self, z: Real) -> usize {
        nearest_floor(&self.floors, z)
    }
}

/// One kept denoising iterate: every robot's positions after `step` reverse steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryStep {
    /// Reverse steps done (0: the initial noise).
    pub step: usize,
    /// Per robot: positions `x(0) … x(T)` as `[x, y, z]` (m, rounded to millimetres) of
    /// the iterate's controls rolled out through the robot's dynamics.
    pub poses: Vec<Vec<[Real; 3]>>,
    /// Per robot: headings `θ(0) … θ(T)` of the same rollout (rad, rounded to
    /// milliradians), so cars keep their shape while the iterates are scrubbed. Empty in
    /// reports written before headings were kept (the viewer then points a body along its
    /// motion).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub headings: Vec<Vec<Real>>,
}

/// The denoising process as kept by `--history`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct History {
    /// Every this many reverse steps an iterate was kept (plus the first and the last).
    pub every: usize,
    /// The kept iterates, in step order.
    pub steps: Vec<HistoryStep>,
}

impl History {
    /// Roll kept controls `(step, per-robot controls)` out through every robot's model.
    pub fn from_controls(sc: &Scenario, every: usize, kept: &[(usize, Vec<Vec<Real>>)]) -> Self {
        History {
            every,
            steps: kept
                .iter()
                .map(|(step, controls)| {
                    let states = rollout_team(sc, controls);
                    let poses = team_poses(sc, &states);
                    HistoryStep {
                        step: *step,
                        poses: poses
                            .iter()
                            .map(|t| t.iter().map(|p| [mm(p.x), mm(p.y), mm(p.z)]).collect())
                            .collect(),
                        headings: poses
                            .iter()
                            .map(|t| t.iter().map(|p| mm(p.theta)).collect())
                            .collect(),
                    }
                })
                .collect(),
        }
    }
}

/// The default `--history` stride for `reverse_steps` denoising steps: at most 24 kept
/// iterates besides the initial noise and the last.
pub fn default_history_every(reverse_steps: usize) -> usize {
    reverse_steps.div_ceil(24).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mm_rounds_to_three_decimals() {
        assert_eq!(mm(1.23456), 1.235);
        assert_eq!(mm(-0.0004), -0.0);
        assert!(mm(Real::NAN).is_nan());
    }

    #[test]
    fn default_history_keeps_at_most_26_iterates() {
        for m in [1, 5, 24, 25, 149, 199, 1000] {
            let k = default_history_every(m);
            let kept = 1 + m / k + usize::from(!m.is_multiple_of(k));
            assert!(kept <= 26, "M − 1 = {m}: every {k} keeps {kept}");
        }
    }

    #[test]
    fn rect_reach_covers_the_far_corner() {
        let f = SceneFootprint::Rect {
            length: 5.0,
            width: 2.0,
            rear: 0.8,
        };
        assert!((f.reach() - (16.0f32 + 1.0).sqrt()).abs() < 1e-5);
    }
}
