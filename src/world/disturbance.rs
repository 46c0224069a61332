//! Disturbances of execution (the world file's optional `disturbances` section and the
//! CLI's disturbance flags): actuation noise, model mismatch, initial-state perturbation
//! and robots that stop for a while. Plain data, checked against a scenario before use;
//! [`crate::sim`] applies them.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::dynamics::Dynamics;
use crate::math::Real;
use crate::world::Scenario;

/// A disturbance parameter that cannot be used.
#[derive(Debug, Error, PartialEq)]
pub enum DisturbanceError {
    /// A number is negative, zero where it must be positive, or not finite.
    #[error("{parameter}: {value} is not allowed ({why})")]
    Value {
        /// The parameter.
        parameter: String,
        /// Its value.
        value: Real,
        /// What it must be.
        why: &'static str,
    },
    /// A disturbance names a robot the world does not have.
    #[error("{parameter}: the world has no robot named {robot:?} (robots: {known})")]
    UnknownRobot {
        /// The parameter.
        parameter: String,
        /// The name given.
        robot: String,
        /// The robots the world has.
        known: String,
    },
    /// A mismatch names a parameter the robot's model does not have.
    #[error("{parameter}: robot {robot} ({model}) has no parameter {name:?} (it has: {known})")]
    UnknownParameter {
        /// The CLI / file parameter.
        parameter: String,
        /// Robot.
        robot: String,
        /// Its model.
        model: &'static str,
        /// The model parameter given.
        name: String,
        /// The model's parameters.
        known: String,
    },
    /// An obstacle path names a moving obstacle the world does not have.
    #[error(
        "obstacle_paths: the world has no moving obstacle named {obstacle:?} (moving obstacles: {known})"
    )]
    UnknownObstacle {
        /// The name given.
        obstacle: String,
        /// The moving obstacles the world has.
        known: String,
    },
    /// An obstacle path is malformed.
    #[error("{field}: {message}")]
    Path {
        /// Where.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A disturbance spec does not parse.
    #[error("{parameter}: cannot parse {text:?}; expected {expected}")]
    Syntax {
        /// The parameter.
        parameter: String,
        /// The text.
        text: String,
        /// The expected form.
        expected: &'static str,
    },
}

/// A model parameter of one robot (or every robot: `*`) scaled by a factor in the plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mismatch {
    /// Robot name, or `*` for every robot.
    pub robot: String,
    /// Model parameter (e.g. `wheelbase`, `max_accel`).
    pub parameter: String,
    /// Factor applied to it in the plant (the planner keeps the nominal value).
    pub factor: Real,
}

/// A robot that stops (zero speed, controls ignored) for a while.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stop {
    /// Robot name.
    pub robot: String,
    /// Start time (s).
    pub at_s: Real,
    /// Duration (s).
    pub duration_s: Real,
}

/// All disturbances of one execution.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbances {
    /// Standard deviation of Gaussian noise added to every applied control entry (in the
    /// control's units: m/s², rad).
    #[serde(default)]
    pub actuation_noise: Real,
    /// Model mismatches of the plants.
    #[serde(default)]
    pub mismatch: Vec<Mismatch>,
    /// Standard deviation of a Gaussian offset of every robot's start position (m, per
    /// axis).
    #[serde(default)]
    pub initial_perturbation: Real,
    /// Robots that stop.
    #[serde(default)]
    pub stops: Vec<Stop>,
    /// Seed of the noise (per robot and step streams).
    #[serde(default)]
    pub seed: u64,
    /// Moving obstacles that move otherwise than their world path announces (the planner
    /// keeps the announced path; the execution follows this one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacle_paths: Vec<ObstaclePath>,
}

/// What a moving obstacle really does (written `ObstaclePath(...)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstaclePath {
    /// The moving obstacle's name.
    pub obstacle: String,
    /// Its real path (as [`crate::world::moving::MovingObstacle::path`]).
    pub path: Vec<crate::world::moving::Waypoint>,
}

fn non_negative(parameter: &str, v: Real) -> Result<(), DisturbanceError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(DisturbanceError::Value {
            parameter: parameter.into(),
            value: v,
            why: "it must be a finite number ≥ 0",
        })
    }
}

fn positive(parameter: &str, v: Real) -> Result<(), DisturbanceError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(DisturbanceError::Value {
            parameter: parameter.into(),
            value: v,
            why: "it must be a finite number > 0",
        })
    }
}

impl Disturbances {
    /// Whether nothing disturbs the execution.
    pub fn is_none(&self) -> bool {
        self.actuation_noise == 0.0
            && self.mismatch.is_empty()
            && self.initial_perturbation == 0.0
            && self.stops.is_empty()
            && self.obstacle_paths.is_empty()
    }

    /// The path moving obstacle `i` of `sc` follows in execution: its real path when one
    /// is given, else the announced one.
    pub fn obstacle_path<'a>(
        &'a self,
        sc: &'a Scenario,
        i: usize,
    ) -> &'a [crate::world::moving::Waypoint] {
        let m = &sc.moving_obstacles[i];
        self.obstacle_paths
            .iter()
            .find(|p| p.obstacle == m.name)
            .map_or(m.path.as_slice(), |p| p.path.as_slice())
    }

    /// Check every value and name against `sc`.
    pub fn validate(&self, sc: &Scenario) -> Result<(), DisturbanceError> {
        non_negative("noise", self.actuation_noise)?;
        non_negative("perturb", self.initial_perturbation)?;
        let known = || {
            sc.robots
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        for m in &self.mismatch {
            positive("mismatch factor", m.factor)?;
            let robots: Vec<_> = if m.robot == "*" {
                sc.robots.iter().collect()
            } else {
                sc.robots.iter().filter(|r| r.name == m.robot).collect()
            };
            if robots.is_empty() {
                return Err(DisturbanceError::UnknownRobot {
                    parameter: "mismatch".into(),
                    robot: m.robot.clone(),
                    known: known(),
                });
            }
            for r in robots {
                if scaled(&r.dynamics, &m.parameter, 1.0).is_none() {
                    return Err(DisturbanceError::UnknownParameter {
                        parameter: "mismatch".into(),
                        robot: r.name.clone(),
                        model: r.dynamics.kind(),
                        name: m.parameter.clone(),
                        known: r
                            .dynamics
                            .parameters()
                            .iter()
                            .map(|p| p.0)
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
            }
        }
        for s in &self.stops {
            non_negative("stop time", s.at_s)?;
            positive("stop duration", s.duration_s)?;
            if !sc.robots.iter().any(|r| r.name == s.robot) {
                return Err(DisturbanceError::UnknownRobot {
                    parameter: "stop".into(),
                    robot: s.robot.clone(),
                    known: known(),
                });
            }
        }
        for p in &self.obstacle_paths {
            if !sc.moving_obstacles.iter().any(|m| m.name == p.obstacle) {
                return Err(DisturbanceError::UnknownObstacle {
                    obstacle: p.obstacle.clone(),
                    known: sc
                        .moving_obstacles
                        .iter()
                        .map(|m| m.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
            if let Err((f, m)) = crate::world::moving::check_path(&p.path) {
                return Err(DisturbanceError::Path {
                    field: format!("obstacle_paths[{}].path{f}", p.obstacle),
                    message: m,
                });
            }
        }
        Ok(())
    }

    /// The plant of robot `name`: its model with the mismatches that name it applied.
    pub fn plant(&self, name: &str, model: &Dynamics) -> Dynamics {
        self.mismatch
            .iter()
            .filter(|m| m.robot == "*" || m.robot == name)
            .fold(*model, |d, m| {
                scaled(&d, &m.parameter, m.factor).unwrap_or(d)
            })
    }
}

/// `model` with parameter `name` multiplied by `factor` (None: no such parameter).
pub fn scaled(model: &Dynamics, name: &str, factor: Real) -> Option<Dynamics> {
    let mut d = *model;
    let slot: &mut Real = match (&mut d, name) {
        (
            Dynamics::Bicycle { wheelbase, .. } | Dynamics::ElevatorBicycle { wheelbase, .. },
            "wheelbase",
        ) => wheelbase,
        (
            Dynamics::DoubleIntegrator { max_accel, .. }
            | Dynamics::Bicycle { max_accel, .. }
            | Dynamics::ElevatorBicycle { max_accel, .. }
            | Dynamics::Longitudinal { max_accel, .. },
            "max_accel",
        ) => max_accel,
        (
            Dynamics::DoubleIntegrator { max_speed, .. }
            | Dynamics::Bicycle { max_speed, .. }
            | Dynamics::ElevatorBicycle { max_speed, .. }
            | Dynamics::Longitudinal { max_speed, .. },
            "max_speed",
        ) => max_speed,
        (
            Dynamics::Bicycle { max_steer, .. } | Dynamics::ElevatorBicycle { max_steer, .. },
            "max_steer",
        ) => max_steer,
        (Dynamics::ElevatorBicycle { climb_rate, .. }, "climb_rate") => climb_rate,
        _ => return None,
    };
    *slot *= factor;
    Some(d)
}

/// Parse `ROBOT:PARAMETER=FACTOR` (ROBOT may be `*`).
pub fn parse_mismatch(text: &str) -> Result<Mismatch, DisturbanceError> {
    let err = || DisturbanceError::Syntax {
        parameter: "mismatch".into(),
        text: text.into(),
        expected: "ROBOT:PARAMETER=FACTOR, e.g. r0:wheelbase=1.2 or *:max_accel=0.8",
    };
    let (robot, rest) = text.split_once(':').ok_or_else(err)?;
    let (parameter, factor) = rest.split_once('=').ok_or_else(err)?;
    let factor: Real = factor.trim().parse().map_err(|_| err())?;
    if robot.is_empty() || parameter.is_empty() {
        return Err(err());
    }
    Ok(Mismatch {
        robot: robot.into(),
        parameter: parameter.into(),
        factor,
    })
}

/// Parse `NAME:T,X,Y;T,X,Y;…` (a moving obstacle's real path: waypoints of time in s and
/// position in m).
pub fn parse_obstacle_path(text: &str) -> Result<ObstaclePath, DisturbanceError> {
    let err = || DisturbanceError::Syntax {
        parameter: "obstacle-path".into(),
        text: text.into(),
        expected: "NAME:T,X,Y;T,X,Y;…, e.g. pedestrian:0,-12,2;5,-2,2;9,-2,6",
    };
    let (name, rest) = text.split_once(':').ok_or_else(err)?;
    if name.is_empty() {
        return Err(err());
    }
    let path = rest
        .split(';')
        .map(|w| {
            let v: Vec<Real> = w
                .split(',')
                .map(|x| x.trim().parse::<Real>())
                .collect::<Result<_, _>>()
                .map_err(|_| err())?;
            match v[..] {
                [t, x, y] => Ok(crate::world::moving::Waypoint { t, x, y }),
                _ => Err(err()),
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(ObstaclePath {
        obstacle: name.into(),
        path,
    })
}

/// Parse `NAME:AT_S`: moving obstacle `NAME` of `sc` follows its announced path until
/// `AT_S` seconds and then stays where it is (a pedestrian who stops).
pub fn parse_obstacle_stop(text: &str, sc: &Scenario) -> Result<ObstaclePath, DisturbanceError> {
    let err = || DisturbanceError::Syntax {
        parameter: "obstacle-stop".into(),
        text: text.into(),
        expected: "NAME:AT_S, e.g. pedestrian:4.5",
    };
    let (name, at) = text.split_once(':').ok_or_else(err)?;
    let at: Real = at.trim().parse().map_err(|_| err())?;
    non_negative("obstacle-stop time", at)?;
    let Some(m) = sc.moving_obstacles.iter().find(|m| m.name == name) else {
        return Err(DisturbanceError::UnknownObstacle {
            obstacle: name.into(),
            known: sc
                .moving_obstacles
                .iter()
                .map(|m| m.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        });
    };
    let mut path: Vec<_> = m.path.iter().copied().filter(|w| w.t < at).collect();
    let [x, y] = m.position(at);
    path.push(crate::world::moving::Waypoint { t: at, x, y });
    Ok(ObstaclePath {
        obstacle: name.into(),
        path,
    })
}

/// Parse `ROBOT:AT:DURATION` (seconds).
pub fn parse_stop(text: &str) -> Result<Stop, DisturbanceError> {
    let err = || DisturbanceError::Syntax {
        parameter: "stop".into(),
        text: text.into(),
        expected: "ROBOT:AT_S:DURATION_S, e.g. r1:5:3",
    };
    let mut it = text.split(':');
    let (Some(robot), Some(at), Some(dur), None) = (it.next(), it.next(), it.next(), it.next())
    else {
        return Err(err());
    };
    if robot.is_empty() {
        return Err(err());
    }
    Ok(Stop {
        robot: robot.into(),
        at_s: at.trim().parse().map_err(|_| err())?,
        duration_s: dur.trim().parse().map_err(|_| err())?,
    })
}
