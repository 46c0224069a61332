//! CL-CBS instances (the car-like conflict-based search benchmark's YAML files) as world
//! files.
//!
//! An instance is `map.dimensions: [W, H]`, `map.obstacles: [[x, y], …]` (circle centres)
//! and `agents: [{name, start: [x, y, yaw], goal: [x, y, yaw]}]`. The mapping, one rule for
//! every instance (README, "CL-CBS instances"):
//!
//! - the map `[0, W] × [0, H]` becomes a [`Term::Boundary`] with the map's edges as
//!   bounds, on every robot's reference point (the rear axle) and, with its `body` part
//!   ([`BODY_BOUNDARY`]), on its whole body: the edges are walls, which the success check
//!   and the repair phase keep every body inside;
//! - each obstacle a circle of the benchmark's `obsRadius` ([`OBSTACLE_RADIUS`]); discs
//!   entirely outside the map are dropped (the benchmark writes `[-1, -1]` as a placeholder
//!   in obstacle-free instances);
//! - each agent a [`Dynamics::Bicycle`] with the benchmark's body, a `Rect` 3 m long and
//!   2 m wide with the rear axle 1 m from the back (`rear: 1/3`), a wheelbase of
//!   [`WHEELBASE`] and the steering limit `atan(wheelbase / R_min)` of the 3 m minimum
//!   turning radius; reversing is allowed (the speed clip is symmetric);
//! - start `[x, y, yaw]` becomes the state `[x, y, yaw, 0]`, goal `[x, y, yaw]` the goal
//!   `[x, y]` with `goal_heading: yaw`, and the success check tests headings to
//!   [`HEADING_TOLERANCE`].
//!
//! Time and sizes ([`Rule`]): `dt` 0.25 s, the horizon
//! `ceil((D_max / CRUISE_SPEED + SLACK_S) / dt)` with `D_max` the longest straight
//! start–goal distance, the shipped bicycle worlds' speed and acceleration limits, schedule
//! and per-robot sample count and cost weights, the shipped worlds' 3 attempts, and the
//! default repair phase with `deepen` ([`Rule::deepen`]).

use std::path::Path;

use serde::Deserialize;

use crate::cost::Term;
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, Obstacle};
use crate::math::Real;
use crate::settings::{DmbdFile, DmbdSettings, Repair};
use crate::world::{
    self, DiffusionParams, Overrides, RobotFile, Scenario, SuccessCriteria, WorldError, WorldFile,
};

/// The benchmark's obstacle radius (`obsRadius` of its `config.yaml`, m).
pub const OBSTACLE_RADIUS: Real = 0.8;
/// The benchmark's minimum turning radius (`r`, m).
pub const MIN_TURNING_RADIUS: Real = 3.0;
/// Car width (`carWidth`, m).
pub const CAR_WIDTH: Real = 2.0;
/// Rear axle to the front end (`LF`, m).
pub const CAR_FRONT: Real = 2.0;
/// Rear axle to the back end (`LB`, m).
pub const CAR_BACK: Real = 1.0;
/// The bicycle's wheelbase (m). Only `tan(steer) / wheelbase` enters the kinematic model,
/// so every wheelbase with `tan(max_steer) = wheelbase / R_min` reaches the same curvature;
/// 1.5 m keeps `max_steer` = atan(0.5) ≈ 0.464 rad below the lane kernel's polynomial
/// tangent limit ([`crate::backend::lanes::TAN_SMALL_MAX`]).
pub const WHEELBASE: Real = 1.5;
/// Straight-line speed the horizon is sized for (m/s).
pub const CRUISE_SPEED: Real = 2.0;
/// Time added to the longest drive at [`CRUISE_SPEED`] (s): starting, turning, waiting.
pub const SLACK_S: Real = 10.0;
/// The map edges' cost per metre a car's body reaches beyond them, per step
/// ([`Term::Boundary`]'s `body`): about the obstacle-clearance weight, so that 0.1 m of
/// overhang costs as much per step as ending 0.5 m farther from the goal in the goal
/// window (40.86 per metre and step).
pub const BODY_BOUNDARY: Real = 200.0;
/// Success: planar goal tolerance (m), half the car's width.
pub const GOAL_TOLERANCE: Real = 1.0;
/// Success: heading tolerance at the goal (rad), 15°.
pub const HEADING_TOLERANCE: Real = std::f32::consts::PI / 12.0;

/// The parameters an instance does not give, chosen by one rule for all instances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rule {
    /// Integration step (s): the shipped bicycle worlds' 0.25 s.
    pub dt: Real,
    /// Speed clip (m/s, both directions): the shipped bicycle worlds' 5 m/s.
    pub max_speed: Real,
    /// Acceleration limit (m/s²): the shipped bicycle worlds' 1 m/s².
    pub max_accel: Real,
    /// Samples per robot and denoising step: `rect_swap`'s 500.
    pub samples: usize,
    /// Softmax temperature: `rect_swap`'s.
    pub temperature: Real,
    /// Diffusion schedule: the shipped worlds' (150 steps, β from 1e-5 to 0.01).
    pub diffusion: DiffusionParams,
    /// Planning attempts: the shipped worlds' 3 (plan again, with the next derived seed,
    /// while the plan fails validation).
    pub attempts: usize,
    /// The repair phase's [`crate::settings::Repair::deepen`] (the rest of the default
    /// profile's repair unchanged): a car that must repair 2 rounds in a row restarts from
    /// twice the noise level, so that a car that has to go round an obstacle pair it cannot
    /// pass between can find the detour (measured on the development sample,
    /// `results/cl_cbs.md`; the default profile's value since, written out so that an
    /// imported world keeps it when the default moves).
    pub deepen: usize,
}

impl Default for Rule {
    fn default() -> Self {
        Rule {
            dt: 0.25,
            max_speed: 5.0,
            max_accel: 1.0,
            samples: 500,
            temperature: 0.003_119_931_8,
            diffusion: DiffusionParams {
                steps: 150,
                beta0: 1e-5,
                beta_t: 0.01,
            },
            attempts: 3,
            deepen: 2,
        }
    }
}

impl Rule {
    /// The imported world's `dmbd` block: the default profile's repair phase with
    /// [`Rule::deepen`].
    pub fn dmbd(&self) -> DmbdFile {
        let repair = DmbdSettings::default().repair;
        DmbdFile {
            repair: Some(Repair {
                deepen: self.deepen,
                ..repair
            }),
            ..DmbdFile::default()
        }
    }

    /// The horizon for the longest straight start–goal distance `d_max` (m):
    /// `ceil((d_max / CRUISE_SPEED + SLACK_S) / dt)` control steps.
    pub fn horizon(&self, d_max: Real) -> usize {
        ((d_max / CRUISE_SPEED + SLACK_S) / self.dt).ceil() as usize
    }

    /// A robot's cost terms: `rect_swap`'s weights (speed 2, goal distance 40.86 over the
    /// last 25 steps, robot collision 200, control effort 2.37), `parking`'s obstacle
    /// clearance (189.88) and boundary (10 per violated bound per step), and a goal-heading
    /// term over the last 25 steps weighted so that a 90° heading error costs as much as
    /// being one minimum turning radius (3 m) off the goal.
    pub fn costs(&self, w: Real, h: Real) -> Vec<Term> {
        const GOAL_DISTANCE: Real = 40.858_498;
        vec![
            Term::Speed {
                weight: 2.0,
                last: None,
            },
            Term::GoalDistance {
                weight: GOAL_DISTANCE,
                last: Some(25),
                axes: None,
            },
            Term::GoalHeading {
                weight: GOAL_DISTANCE * MIN_TURNING_RADIUS,
                last: Some(25),
            },
            Term::RobotCollision {
                weight: 200.0,
                buffer: 0.0,
                per_robot: Default::default(),
                swept: 0,
            },
            Term::ControlEffort {
                weight: 2.373_730_4,
            },
            Term::ObstacleClearance {
                weight: 189.882_05,
                swept: 0,
            },
            Term::Boundary {
                weight: 10.0,
                body: BODY_BOUNDARY,
                x_min: Some(0.0),
                x_max: Some(w),
                y_min: Some(0.0),
                y_max: Some(h),
            },
        ]
    }
}

/// An instance file as written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instance {
    /// The cars.
    pub agents: Vec<Agent>,
    /// The map.
    pub map: Map,
}

/// One car.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Agent {
    /// Unique name.
    pub name: String,
    /// `[x, y, yaw]` (m, m, rad) of the rear axle.
    pub start: [Real; 3],
    /// `[x, y, yaw]` (m, m, rad) of the rear axle.
    pub goal: [Real; 3],
}

/// The map.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Map {
    /// `[W, H]` (m): the map is `[0, W] × [0, H]`.
    pub dimensions: [Real; 2],
    /// Obstacle centres `[x, y]` (m); absent or empty: none.
    #[serde(default)]
    pub obstacles: Option<Vec<[Real; 2]>>,
}

/// Parse an instance's YAML text; `file` names the source in errors.
pub fn parse(text: &str, file: &str) -> Result<Instance, WorldError> {
    serde_yaml_ng::from_str(text).map_err(|e| {
        let (line, col) = e.location().map_or((0, 0), |l| (l.line(), l.column()));
        let mut message = e.to_string();
        // the position is in the prefix already
        if let Some(i) = message.rfind(" at line ") {
            message.truncate(i);
        }
        WorldError::Parse {
            file: file.to_string(),
            line,
            col,
            message,
        }
    })
}

/// The world file of an instance under `rule`; `name` names the world.
pub fn to_world(
    inst: &Instance,
    name: &str,
    file: &str,
    rule: &Rule,
) -> Result<WorldFile, WorldError> {
    let bad = |field: String, message: String| WorldError::Invalid {
        file: file.to_string(),
        field,
        message,
    };
    let [w, h] = inst.map.dimensions;
    if !(w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0) {
        return Err(bad(
            "map.dimensions".into(),
            format!("must be two finite numbers > 0, got [{w}, {h}]"),
        ));
    }
    if inst.agents.is_empty() {
        return Err(bad(
            "agents".into(),
            "an instance needs at least one agent".into(),
        ));
    }
    let mut d_max: Real = 0.0;
    for (i, a) in inst.agents.iter().enumerate() {
        if inst.agents[..i].iter().any(|o| o.name == a.name) {
            return Err(bad(
                format!("agents[{i}].name"),
                format!("duplicate agent name {:?}", a.name),
            ));
        }
        for (part, p) in [("start", &a.start), ("goal", &a.goal)] {
            if let Some(k) = p.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    format!("agents[{i}].{part}[{k}]"),
                    format!("must be finite, got {}", p[k]),
                ));
            }
        }
        d_max = d_max.max((a.goal[0] - a.start[0]).hypot(a.goal[1] - a.start[1]));
    }
    let r = OBSTACLE_RADIUS;
    let mut obstacles = Vec::new();
    for (i, o) in inst.map.obstacles.iter().flatten().enumerate() {
        let [x, y] = *o;
        if !(x.is_finite() && y.is_finite()) {
            return Err(bad(
                format!("map.obstacles[{i}]"),
                format!("must be finite, got [{x}, {y}]"),
            ));
        }
        // a disc entirely outside the map cannot touch a car inside it
        if x + r < 0.0 || y + r < 0.0 || x - r > w || y - r > h {
            continue;
        }
        obstacles.push(Obstacle {
            x,
            y,
            z: 0.0,
            radius: r,
        });
    }
    let dynamics = Dynamics::Bicycle {
        wheelbase: WHEELBASE,
        max_accel: rule.max_accel,
        max_steer: (WHEELBASE / MIN_TURNING_RADIUS).atan(),
        max_speed: rule.max_speed,
    };
    let length = CAR_FRONT + CAR_BACK;
    let footprint = Footprint::Rect {
        length,
        width: CAR_WIDTH,
        rear: CAR_BACK / length,
        height: 0.0,
    };
    let robots = inst
        .agents
        .iter()
        .map(|a| RobotFile {
            name: a.name.clone(),
            dynamics,
            footprint,
            start: vec![a.start[0], a.start[1], a.start[2], 0.0],
            floor: 0.0,
            goal: Some(vec![a.goal[0], a.goal[1]]),
            goal_heading: Some(a.goal[2]),
            costs: rule.costs(w, h),
            samples: rule.samples,
            temperature: rule.temperature,
        })
        .collect();
    Ok(WorldFile {
        name: name.to_string(),
        description: format!(
            "CL-CBS instance {name}: {} cars on a {w} × {h} m map with {} obstacles (imported by `dmbd import cl-cbs`)",
            inst.agents.len(),
            obstacles.len()
        ),
        dt: rule.dt,
        horizon: rule.horizon(d_max),
        diffusion: rule.diffusion,
        obstacles,
        elevators: Vec::new(),
        moving_obstacles: Vec::new(),
        robots,
        success: SuccessCriteria {
            goal_tolerance: GOAL_TOLERANCE,
            floor_tolerance: 0.01,
            heading_tolerance: Some(HEADING_TOLERANCE),
            final_speed_tolerance: None,
        },
        centralised: None,
        randomize: None,
        disturbances: None,
        attempts: Some(rule.attempts),
        dmbd: Some(rule.dmbd()),
        horizon_extension: None,
        arrive: None,
    })
}

/// Read and import an instance file into a world file (the world's name is the file stem).
pub fn import(path: &Path) -> Result<WorldFile, WorldError> {
    let file = path.display().to_string();
    let text = world::read_text(path)?;
    let inst = parse(&text, &file)?;
    let name = path.file_stem().map_or_else(
        || "cl_cbs".to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    to_world(&inst, &name, &file, &Rule::default())
}

/// Import an instance file and load it as a scenario for `seed` with command-line
/// overrides, through the same checks as a RON world ([`world::build`]).
pub fn load(path: &Path, seed: u64, overrides: &Overrides) -> Result<Scenario, WorldError> {
    let mut w = import(path)?;
    world::apply_overrides(&mut w, overrides);
    world::build(w, path, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steering_limit_gives_the_minimum_turning_radius() {
        let Rule { .. } = Rule::default();
        let steer = (WHEELBASE / MIN_TURNING_RADIUS).atan();
        assert!((WHEELBASE / steer.tan() - MIN_TURNING_RADIUS).abs() < 1e-5);
        assert!(steer <= crate::backend::lanes::TAN_SMALL_MAX);
    }

    #[test]
    fn horizon_rule() {
        let r = Rule::default();
        // 50 m at 2 m/s plus 10 s = 35 s = 140 steps of 0.25 s
        assert_eq!(r.horizon(50.0), 140);
    }

    #[test]
    fn two_element_goal_names_its_path() {
        let text = "agents:\n  - name: a\n    start: [1, 2, 0]\n    goal: [3, 4]\nmap:\n  dimensions: [10, 10]\n  obstacles: []\n";
        let e = parse(text, "t.yaml").unwrap_err().to_string();
        assert!(e.contains("agents[0].goal"), "{e}");
        assert!(e.starts_with("t.yaml:4:"), "{e}");
    }
}
