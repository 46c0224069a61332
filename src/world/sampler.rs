//! Seeded initial conditions: applies a world's [`Randomize`] rule to a scenario.
//!
//! The two samplers consume the same random streams as the reference generators (JAX
//! threefry for parking / rush hour, numpy PCG64 for multi-floor), so seed `s` gives the
//! reference's own initial conditions for seed `s` (checked against
//! `initial_conditions.json` in the tests).

use super::Scenario;
use super::reference_rng::{JaxKey, Pcg64};
use super::schema::{Draw, DrawField, Randomize, Redraw, ScatterGoals, ScatterStarts};
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, collide_obstacle, collide_placed};
use crate::math::Real;

/// Why sampling failed.
#[derive(Debug)]
pub struct SampleError {
    /// Field path inside `randomize`.
    pub field: String,
    /// What went wrong.
    pub message: String,
}

fn err(field: &str, message: String) -> SampleError {
    SampleError {
        field: field.to_string(),
        message,
    }
}

/// State index of the start x, y and heading for a model.
fn start_index(d: &Dynamics, f: DrawField) -> Option<usize> {
    match (d, f) {
        (_, DrawField::StartX) => Some(0),
        (_, DrawField::StartY) => Some(1),
        (Dynamics::DoubleIntegrator { .. }, DrawField::StartTheta) => None,
        (Dynamics::ElevatorBicycle { .. }, DrawField::StartTheta) => Some(3),
        (_, DrawField::StartTheta) => Some(2),
        _ => None,
    }
}

fn set(sc: &mut Scenario, draw: &Draw, value: Real, path: &str) -> Result<(), SampleError> {
    let robot = sc
        .robots
        .iter_mut()
        .find(|r| r.name == draw.robot)
        .ok_or_else(|| err(path, format!("no robot named {:?}", draw.robot)))?;
    match draw.field {
        DrawField::GoalX | DrawField::GoalY => {
            let g = robot
                .goal
                .as_mut()
                .ok_or_else(|| err(path, format!("robot {:?} has no goal to draw", draw.robot)))?;
            g[if draw.field == DrawField::GoalX { 0 } else { 1 }] = value;
        }
        f => {
            let i = start_index(&robot.dynamics, f).ok_or_else(|| {
                err(
                    path,
                    format!("{} robots have no heading", robot.dynamics.kind()),
                )
            })?;
            robot.start[i] = value;
        }
    }
    Ok(())
}

/// Apply `rule` for `seed` to the scenario's starts and goals.
pub fn apply(rule: &Randomize, seed: u64, sc: &mut Scenario) -> Result<(), SampleError> {
    match rule {
        Randomize::JaxUniform { draws, redraw } => jax_uniform(draws, redraw.as_ref(), seed, sc),
        Randomize::NumpyScatter { starts, goals } => {
            scatter_starts(starts, seed, sc)?;
            scatter_goals(goals, seed, sc)
        }
    }
}

fn validate_draws(draws: &[Draw]) -> Result<(), SampleError> {
    for (i, d) in draws.iter().enumerate() {
        if !(d.low.is_finite() && d.high.is_finite() && d.low < d.high) {
            return Err(err(
                &format!("draws[{i}]"),
                format!("needs finite low < high, got [{}, {})", d.low, d.high),
            ));
        }
    }
    Ok(())
}

/// Most draws `redraw.attempts` may ask for (the shipped worlds use 1000; each draw is a
/// collision check of the whole team, so this bounds the time a bad start can take).
pub const MAX_REDRAWS: usize = 100_000;

/// `attempts` of a rejection sampler is in `1..=`[`MAX_REDRAWS`].
fn draws_in_range(field: &str, attempts: usize) -> Result<(), SampleError> {
    if attempts == 0 || attempts > MAX_REDRAWS {
        return Err(err(
            field,
            format!("must be in 1..={MAX_REDRAWS}, got {attempts}"),
        ));
    }
    Ok(())
}

fn jax_uniform(
    draws: &[Draw],
    redraw: Option<&Redraw>,
    seed: u64,
    sc: &mut Scenario,
) -> Result<(), SampleError> {
    validate_draws(draws)?;
    let n = draws.len();
    let Some(rd) = redraw else {
        let keys = JaxKey::from_seed(seed).split(n);
        for (i, (d, k)) in draws.iter().zip(keys).enumerate() {
            set(sc, d, k.uniform(0, d.low, d.high), &format!("draws[{i}]"))?;
        }
        return Ok(());
    };
    draws_in_range("redraw.attempts", rd.attempts)?;
    let mut key = JaxKey::from_seed(seed);
    for _ in 0..rd.attempts {
        let keys = key.split(n + 1);
        key = keys[0];
        for (i, (d, k)) in draws.iter().zip(&keys[1..]).enumerate() {
            set(sc, d, k.uniform(0, d.low, d.high), &format!("draws[{i}]"))?;
        }
        if start_is_clear(sc, rd.length_margin) {
            return Ok(());
        }
    }
    Err(err(
        "redraw",
        format!("no collision-free start in {} draws", rd.attempts),
    ))
}

/// Footprint lengthened by `margin` (rectangles only).
fn grown(fp: Footprint, margin: Real) -> Footprint {
    match fp {
        Footprint::Rect {
            length,
            width,
            rear,
            height,
        } => Footprint::Rect {
            length: length + margin,
            width,
            rear,
            height,
        },
        c => c,
    }
}

/// Whether the scenario's starts are free of robot–robot overlap and obstacle contact.
fn start_is_clear(sc: &Scenario, margin: Real) -> bool {
    let placed: Vec<_> = sc
        .robots
        .iter()
        .map(|r| grown(r.footprint, margin).place(&r.dynamics.pose(&r.start, r.floor)))
        .collect();
    for (i, a) in placed.iter().enumerate() {
        if sc.obstacles.iter().any(|o| collide_obstacle(a, o)) {
            return false;
        }
        if placed[i + 1..].iter().any(|b| collide_placed(a, b)) {
            return false;
        }
    }
    true
}

fn scatter_starts(rule: &ScatterStarts, seed: u64, sc: &mut Scenario) -> Result<(), SampleError> {
    let mut rng = Pcg64::from_seed(seed);
    let (xl, xh) = (rule.x.0 as f64, rule.x.1 as f64);
    let (yl, yh) = (rule.y.0 as f64, rule.y.1 as f64);
    let (tl, th) = (rule.theta.0 as f64, rule.theta.1 as f64);
    let lengths: Vec<f64> = sc
        .robots
        .iter()
        .map(|r| r.footprint.length() as f64)
        .collect();
    draws_in_range("attempts", rule.attempts)?;
    let mut placed: Vec<(f64, f64)> = Vec::new();
    for (i, robot) in sc.robots.iter_mut().enumerate() {
        let h = lengths[i] / 2.0;
        let theta_index = start_index(&robot.dynamics, DrawField::StartTheta);
        let mut found = None;
        for _ in 0..rule.attempts {
            let x = rng.uniform(xl, xh);
            let y = rng.uniform(yl, yh);
            let t = rng.uniform(tl, th);
            let inside = x > xl + h && x < xh - h && y > yl + h && y < yh - h;
            let in_zone = sc.elevators.iter().any(|z| {
                x >= z.x_min as f64 - h
                    && x <= z.x_max as f64 + h
                    && y >= z.y_min as f64 - h
                    && y <= z.y_max as f64 + h
            });
            let near_obstacle = sc.obstacles.iter().any(|o| {
                ((x - o.x as f64).powi(2) + (y - o.y as f64).powi(2)).sqrt() < o.radius as f64 + h
            });
            let near_robot = placed.iter().enumerate().any(|(j, &(px, py))| {
                ((x - px).powi(2) + (y - py).powi(2)).sqrt() < lengths[i] + lengths[j]
            });
            if inside && !in_zone && !near_obstacle && !near_robot {
                found = Some((x, y, t));
                break;
            }
        }
        let (x, y, t) = found.ok_or_else(|| {
            err(
                "starts",
                format!(
                    "no valid start for robot {:?} in {} attempts",
                    robot.name, rule.attempts
                ),
            )
        })?;
        placed.push((x, y));
        robot.start[0] = x as Real;
        robot.start[1] = y as Real;
        if let Some(k) = theta_index {
            robot.start[k] = t as Real;
        }
    }
    Ok(())
}

fn scatter_goals(rule: &ScatterGoals, seed: u64, sc: &mut Scenario) -> Result<(), SampleError> {
    let mut rng = Pcg64::from_seed(seed);
    draws_in_range("attempts", rule.attempts)?;
    let mut accepted: Vec<(f64, f64)> = Vec::new();
    for robot in sc.robots.iter_mut() {
        let Some(goal) = robot.goal.as_mut() else {
            continue;
        };
        let mut found = None;
        for _ in 0..rule.attempts {
            let x = rng.uniform(rule.x.0 as f64, rule.x.1 as f64);
            let y = rng.uniform(rule.y.0 as f64, rule.y.1 as f64);
            let near_zone = sc.elevators.iter().any(|z| {
                let dx = (z.x_min as f64 - x).max(0.0).max(x - z.x_max as f64);
                let dy = (z.y_min as f64 - y).max(0.0).max(y - z.y_max as f64);
                (dx * dx + dy * dy).sqrt() < rule.zone_clearance as f64
            });
            let near_goal = accepted.iter().any(|&(gx, gy)| {
                ((x - gx).powi(2) + (y - gy).powi(2)).sqrt() < rule.spacing as f64
            });
            let near_obstacle = sc.obstacles.iter().any(|o| {
                ((x - o.x as f64).powi(2) + (y - o.y as f64).powi(2)).sqrt()
                    < rule.obstacle_clearance as f64
            });
            if !near_zone && !near_goal && !near_obstacle {
                found = Some((x, y));
                break;
            }
        }
        let (x, y) = found.ok_or_else(|| {
            err(
                "goals",
                format!(
                    "no valid goal for robot {:?} in {} attempts",
                    robot.name, rule.attempts
                ),
            )
        })?;
        accepted.push((x, y));
        goal[0] = x as Real;
        goal[1] = y as Real;
    }
    Ok(())
}
