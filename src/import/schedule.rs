//! A plan in the CL-CBS solver's output layout (`--cl-cbs-schedule FILE`), so that the
//! benchmark's own tools (its `visualize.py`) draw dmbd's solutions and other solvers'
//! outputs can be compared with them:
//!
//! ```yaml
//! statistics:
//!   cost: 123.4        # sum of the robots' planned path lengths (m)
//!   makespan: 18.2     # latest time to goal (s); null when a robot ends off its goal
//!   flowtime: 96.5     # sum of the times to goal (s); null likewise
//!   runtime: 2.31      # planning wall time (s)
//!   dt: 0.2            # seconds per step t (dmbd's addition)
//!   success: true      # the plan passed dmbd's validation (dmbd's addition)
//! schedule:
//!   agent0:
//!     - x: 3
//!       y: 28
//!       yaw: 0
//!       t: 0
//!     - …
//! ```
//!
//! One entry per robot, in id order, under the robot's name (an imported instance keeps its
//! agents' names); one state per control step `t = 0 … T` (an integer, as the CL-CBS solver
//! writes its time index; seconds are `t · dt`). `x`, `y` are the reference point (the rear
//! axle for imported cars, as in the benchmark), `yaw` in radians wrapped to (−π, π] as the
//! instances write headings. Numbers are the planner's `f32` values as their shortest
//! decimals. Times to goal are the plan's (from when a robot stays within the goal
//! tolerance), as `report.json`'s `motion` for a plan.

use serde_yaml_ng::{Mapping, Number, Value};

use crate::math::{Pose, Real, shortest_decimal, wrap_pi_real};
use crate::world::Scenario;

/// A number as its shortest `f32` decimal (`3.1`, not `3.0999999046325684`).
fn num(x: Real) -> Value {
    if !x.is_finite() {
        return Value::Null;
    }
    let v = shortest_decimal(x);
    if v == v.trunc() && v.abs() < 1e15 {
        Value::Number(Number::from(v as i64))
    } else {
        Value::Number(Number::from(v))
    }
}

fn key(k: &str) -> Value {
    Value::String(k.to_string())
}

/// The YAML text of plan `poses` (`x(0) … x(T)` per robot) of `sc`: the module doc's
/// layout. `planning_time_s` and `success` are the run's.
pub fn schedule_yaml(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    planning_time_s: f64,
    success: bool,
) -> String {
    let moving = crate::validation::announced_positions(sc, poses.first().map_or(0, |p| p.len()));
    let motion = crate::validation::robot_motions(sc, poses, &vec![0.0; poses.len()], &moving);
    let cost: f64 = motion.iter().map(|m| f64::from(m.path_length_m)).sum();
    let with_goal: Vec<Option<Real>> = motion
        .iter()
        .zip(&sc.robots)
        .filter(|(_, r)| r.goal.is_some())
        .map(|(m, _)| m.time_to_goal_s)
        .collect();
    let all: Option<Vec<Real>> = with_goal.iter().copied().collect();
    let makespan = all.as_ref().map(|t| t.iter().copied().fold(0.0, Real::max));
    let flowtime = all
        .as_ref()
        .map(|t| t.iter().map(|x| f64::from(*x)).sum::<f64>());
    let mut stats = Mapping::new();
    stats.insert(key("cost"), num(cost as Real));
    stats.insert(key("makespan"), makespan.map_or(Value::Null, num));
    stats.insert(
        key("flowtime"),
        flowtime.map_or(Value::Null, |f| num(f as Real)),
    );
    stats.insert(key("runtime"), Value::Number(Number::from(planning_time_s)));
    stats.insert(key("dt"), num(sc.dt));
    stats.insert(key("success"), Value::Bool(success));
    let mut schedule = Mapping::new();
    for (r, p) in sc.robots.iter().zip(poses) {
        let states: Vec<Value> = p
            .iter()
            .enumerate()
            .map(|(t, q)| {
                let mut s = Mapping::new();
                s.insert(key("x"), num(q.x));
                s.insert(key("y"), num(q.y));
                s.insert(key("yaw"), num(wrap_pi_real(q.theta)));
                s.insert(key("t"), Value::Number(Number::from(t as u64)));
                Value::Mapping(s)
            })
            .collect();
        schedule.insert(key(&r.name), Value::Sequence(states));
    }
    let mut top = Mapping::new();
    top.insert(key("statistics"), Value::Mapping(stats));
    top.insert(key("schedule"), Value::Mapping(schedule));
    serde_yaml_ng::to_string(&Value::Mapping(top)).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_imported_instance_exports_every_agent_state_in_the_solver_layout() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/cl_cbs/map_50by50_obst0_agents10_ex1.yaml");
        let sc = crate::import::cl_cbs::load(&path, 0, &Default::default()).unwrap();
        // the robots standing still at their starts: a valid schedule of T + 1 states each
        let poses: Vec<Vec<Pose>> = sc
            .robots
            .iter()
            .map(|r| vec![r.dynamics.pose(&r.start, r.floor); sc.horizon + 1])
            .collect();
        let text = schedule_yaml(&sc, &poses, 1.5, false);
        let v: Value = serde_yaml_ng::from_str(&text).unwrap();
        let s = &v["schedule"];
        assert_eq!(s.as_mapping().unwrap().len(), sc.robots.len());
        let a0 = s["agent0"].as_sequence().unwrap();
        assert_eq!(a0.len(), sc.horizon + 1);
        // agent0 starts at [12, 37, 0] in the instance
        assert_eq!(a0[0]["x"].as_f64(), Some(12.0));
        assert_eq!(a0[0]["y"].as_f64(), Some(37.0));
        assert_eq!(a0[0]["yaw"].as_f64(), Some(0.0));
        assert_eq!(a0[5]["t"].as_u64(), Some(5));
        assert_eq!(v["statistics"]["cost"].as_f64(), Some(0.0));
        // standing still, nobody reaches a goal: no makespan
        assert!(v["statistics"]["makespan"].is_null());
        assert_eq!(v["statistics"]["runtime"].as_f64(), Some(1.5));
        assert_eq!(wrap_pi_real(4.712389), wrap_pi_real(-1.5707964));
    }
}
