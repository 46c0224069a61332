//! Exact checks of a plan against its world (SPEC §6 success counters, §7 success rules).
//!
//! The plan's states are rolled out with each robot's model; for every step `t = 1..T`
//! every same-floor robot pair and every robot–obstacle pair is tested with the exact
//! collision functions of [`crate::geometry`] (no buffers), and each robot with a goal must
//! end within the goal tolerance (and on its goal floor when the goal has a z, and within
//! `success.heading_tolerance` of its goal heading when both are given); with
//! `success.final_speed_tolerance` (the world's `arrive`) every robot must end at rest.
//!
//! Between control steps the check also looks at the [`check_substeps`]` − 1` poses the
//! execution's bodies pass through (linear in position and heading, the same poses rapier2d
//! tests): a plan whose bodies touch only between two steps fails. These between-step
//! contacts are counted apart from the step counts, which stay those of SPEC §6.
//!
//! A robot whose `Boundary` terms have a body part has walls: its body must stay inside
//! them at every step (counted as `outside`), beyond what its start or goal pose already
//! overhang.

use serde::Serialize;

use crate::cost::{wall_allowance, wall_overhang};
use crate::dynamics::State;
use crate::geometry::{collide_obstacle, collide_placed};
use crate::math::{Pose, Real, heading_within};
use crate::problem::LocalProblem;
use crate::world::Scenario;
pub use crate::world::sweep::{
    between_bodies, between_moving, between_obstacle, check_substeps, segment_min_dist_sq,
};

/// One kind of contact between two things over time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Contact {
    /// First robot (name).
    pub a: String,
    /// Other robot's name, or `obstacle[i]`.
    pub b: String,
    /// First colliding step (1-based: t = 1 is the state after the first control).
    pub first_step: usize,
    /// Number of colliding steps.
    pub steps: usize,
    /// Number of control intervals `(t − 1, t)` in which they touch at a pose between the
    /// two steps.
    pub between_steps: usize,
}

/// Collision counts of a plan.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Collisions {
    /// Colliding (unordered robot pair, step) occurrences.
    pub robot_robot: usize,
    /// Colliding (robot, obstacle, step) occurrences.
    pub robot_obstacle: usize,
    /// (Robot pair or robot–obstacle pair, control interval) occurrences of a contact at a
    /// pose between two control steps ([`check_substeps`]).
    pub between_steps: usize,
    /// (Robot, step) occurrences of a body reaching beyond its walls (`Boundary` terms
    /// with a body part) by more than its start or goal already do
    /// ([`crate::cost::wall_allowance`]); contacts name the wall `boundary`.
    #[serde(skip_serializing_if = "crate::cost::is_zero")]
    pub outside: usize,
    /// Per pair: first step and duration.
    pub contacts: Vec<Contact>,
}

/// The verdict on a plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validation {
    /// All robots with goals reached them (and came to rest where the world asks for it),
    /// nothing collided, at or between steps, and every body stayed inside its walls.
    pub success: bool,
    /// Per robot: reached its goal (`None` for robots without a goal).
    pub goal_reached: Vec<Option<bool>>,
    /// Per robot: final planar distance to its goal.
    pub goal_distance: Vec<Option<Real>>,
    /// Per robot: final |z − goal z| for robots with a 3-D goal.
    pub floor_error: Vec<Option<Real>>,
    /// Per robot: speed at step T (m/s).
    pub final_speed: Vec<Real>,
    /// Per robot: whether it ends at rest (`None`: the world sets no final-speed tolerance).
    pub stopped: Vec<Option<bool>>,
    /// Collision counts.
    pub collisions: Collisions,
}

/// Every robot's speed at the end of team states `x(0) … x(T)` (m/s): the model's speed
/// state (0 for a robot without states).
pub fn final_speeds(sc: &Scenario, states: &[Vec<State>]) -> Vec<Real> {
    sc.robots
        .iter()
        .zip(states)
        .map(|(r, x)| x.last().map_or(0.0, |s| r.dynamics.speed_sq(s).sqrt()))
        .collect()
}

/// Roll out every robot's controls and [`validate`] the result.
pub fn validate_controls(sc: &Scenario, controls: &[Vec<Real>]) -> Validation {
    let states = rollout_team(sc, controls);
    validate(sc, &team_poses(sc, &states), &final_speeds(sc, &states))
}

/// Roll out every robot's controls: states `x(0) … x(T)` per robot.
pub fn rollout_team(sc: &Scenario, controls: &[Vec<Real>]) -> Vec<Vec<State>> {
    (0..sc.robots.len())
        .map(|k| {
            let p = LocalProblem::from_scenario(sc, k);
            let mut s = vec![p.start];
            s.extend(p.rollout_states(&controls[k]));
            s
        })
        .collect()
}

/// Poses `x(0) … x(T)` per robot from team states.
pub fn team_poses(sc: &Scenario, states: &[Vec<State>]) -> Vec<Vec<Pose>> {
    states
        .iter()
        .zip(&sc.robots)
        .map(|(s, r)| s.iter().map(|x| r.dynamics.pose(x, r.floor)).collect())
        .collect()
}

/// Validate poses `x(0) … x(T)` of every robot (index 0 is not checked, as in the
/// reference) whose final speeds are `final_speed` (m/s, one per robot; see
/// [`final_speeds`]).
pub fn validate(sc: &Scenario, poses: &[Vec<Pose>], final_speed: &[Real]) -> Validation {
    let n = sc.robots.len();
    let t_max = sc.horizon;
    let n_obs = sc.obstacles.len();
    let sub = check_substeps(sc);
    let bound: Vec<Real> = sc
        .robots
        .iter()
        .map(|r| r.footprint.bounding_radius())
        .collect();
    let mut coll = Collisions::default();
    // per pair: (first step, colliding steps, intervals with a between-step contact)
    let mut pair: Vec<Option<(usize, usize, usize)>> = vec![None; n * n];
    let mut obst: Vec<Option<(usize, usize, usize)>> = vec![None; n * n_obs];
    // moving obstacles at their announced positions, x(0) … x(T)
    let n_mov = sc.moving_obstacles.len();
    let mov: Vec<Vec<Pose>> = sc
        .moving_obstacles
        .iter()
        .map(|m| (0..=t_max).map(|t| m.pose_at(t as Real * sc.dt)).collect())
        .collect();
    let mut movc: Vec<Option<(usize, usize, usize)>> = vec![None; n * n_mov];
    for t in 1..=t_max {
        let placed: Vec<_> = sc
            .robots
            .iter()
            .zip(poses)
            .map(|(r, p)| r.footprint.place(&p[t]))
            .collect();
        for i in 0..n {
            for j in i + 1..n {
                if !poses[i][t].same_floor(&poses[j][t]) {
                    continue;
                }
                if collide_placed(&placed[i], &placed[j]) {
                    coll.robot_robot += 1;
                    let e = pair[i * n + j].get_or_insert((t, 0, 0));
                    e.1 += 1;
                }
                if between_bodies(
                    (&sc.robots[i].footprint, [&poses[i][t - 1], &poses[i][t]]),
                    (&sc.robots[j].footprint, [&poses[j][t - 1], &poses[j][t]]),
                    sub,
                    2.0 * (bound[i] + bound[j]),
                ) {
                    coll.between_steps += 1;
                    let e = pair[i * n + j].get_or_insert((t, 0, 0));
                    e.2 += 1;
                }
            }
            for (o, ob) in sc.obstacles.iter().enumerate() {
                if collide_obstacle(&placed[i], ob) {
                    coll.robot_obstacle += 1;
                    let e = obst[i * n_obs + o].get_or_insert((t, 0, 0));
                    e.1 += 1;
                }
                let fp = &sc.robots[i].footprint;
                if between_obstacle(fp, &poses[i][t - 1], &poses[i][t], ob, sub, bound[i]) {
                    coll.between_steps += 1;
                    let e = obst[i * n_obs + o].get_or_insert((t, 0, 0));
                    e.2 += 1;
                }
            }
            for (o, m) in sc.moving_obstacles.iter().enumerate() {
                if collide_obstacle(&placed[i], &m.at(&mov[o][t])) {
                    coll.robot_obstacle += 1;
                    let e = movc[i * n_mov + o].get_or_insert((t, 0, 0));
                    e.1 += 1;
                }
                let path = [mov[o][t - 1], mov[o][t]];
                if between_moving(
                    &sc.robots[i].footprint,
                    [&poses[i][t - 1], &poses[i][t]],
                    m,
                    path,
                    sub,
                    bound[i],
                ) {
                    coll.between_steps += 1;
                    let e = movc[i * n_mov + o].get_or_insert((t, 0, 0));
                    e.2 += 1;
                }
            }
        }
    }
    for i in 0..n {
        for j in i + 1..n {
            if let Some((first, steps, between)) = pair[i * n + j] {
                coll.contacts.push(Contact {
                    a: sc.robots[i].name.clone(),
                    b: sc.robots[j].name.clone(),
                    first_step: first,
                    steps,
                    between_steps: between,
                });
            }
        }
        for o in 0..n_obs {
            if let Some((first, steps, between)) = obst[i * n_obs + o] {
                coll.contacts.push(Contact {
                    a: sc.robots[i].name.clone(),
                    b: format!("obstacle[{o}]"),
                    first_step: first,
                    steps,
                    between_steps: between,
                });
            }
        }
        for (o, m) in sc.moving_obstacles.iter().enumerate() {
            if let Some((first, steps, between)) = movc[i * n_mov + o] {
                coll.contacts.push(Contact {
                    a: sc.robots[i].name.clone(),
                    b: m.name.clone(),
                    first_step: first,
                    steps,
                    between_steps: between,
                });
            }
        }
    }
    for (k, (r, p)) in sc.robots.iter().zip(poses).enumerate() {
        let out = outside_walls(sc, k, p);
        if let Some(&first) = out.first() {
            coll.outside += out.len();
            coll.contacts.push(Contact {
                a: r.name.clone(),
                b: "boundary".into(),
                first_step: first,
                steps: out.len(),
                between_steps: 0,
            });
        }
    }
    coll.contacts.sort_by_key(|c| c.first_step);
    let last: Vec<Pose> = poses.iter().map(|p| p[t_max]).collect();
    let (goal_reached, goal_distance, floor_error) = goal_checks(sc, &last);
    let final_speed: Vec<Real> = (0..n)
        .map(|k| final_speed.get(k).copied().unwrap_or(Real::NAN))
        .collect();
    let stopped: Vec<Option<bool>> = final_speed.iter().map(|&v| sc.success.at_rest(v)).collect();
    let success = coll.robot_robot == 0
        && coll.robot_obstacle == 0
        && coll.between_steps == 0
        && coll.outside == 0
        && goal_reached.iter().all(|g| g.unwrap_or(true))
        && stopped.iter().all(|s| s.unwrap_or(true));
    Validation {
        success,
        goal_reached,
        goal_distance,
        floor_error,
        final_speed,
        stopped,
        collisions: coll,
    }
}

/// The robots' distinct walls (`Boundary` terms with a body part), each
/// `[x_min, x_max, y_min, y_max]` with NaN for an open side, in robot and term order.
pub fn walls(sc: &Scenario) -> Vec<[Real; 4]> {
    let mut out: Vec<[Real; 4]> = Vec::new();
    for t in sc.robots.iter().flat_map(|r| &r.costs) {
        if !t.body_overhang_applies() {
            continue;
        }
        if let Some(l) = t.boundary_limits() {
            let same = |o: &[Real; 4]| o.iter().zip(&l).all(|(a, b)| a.to_bits() == b.to_bits());
            if !out.iter().any(same) {
                out.push(l);
            }
        }
    }
    out
}

/// The steps `t ≥ 1` of robot `k`'s poses `x(0), x(1), …` at which its body reaches beyond
/// its walls (its `Boundary` terms with a body part) by more than its start or goal pose
/// already do ([`wall_allowance`]); empty for a robot without walls.
pub fn outside_walls(sc: &Scenario, k: usize, poses: &[Pose]) -> Vec<usize> {
    let Some(r) = sc.robots.get(k) else {
        return Vec::new();
    };
    if !r.costs.iter().any(|t| t.body_overhang_applies()) {
        return Vec::new();
    }
    let start = r.dynamics.pose(&r.start, r.floor);
    let allowed = wall_allowance(&r.costs, &r.footprint, &start, r.goal, r.goal_heading);
    (1..poses.len())
        .filter(|&t| wall_overhang(&r.costs, &r.footprint, &poses[t]) > allowed)
        .collect()
}

/// Robot pairs (names) whose footprints overlap at t = 0 on one floor.
pub fn initial_overlaps(sc: &Scenario) -> Vec<(String, String)> {
    let poses: Vec<Pose> = sc
        .robots
        .iter()
        .map(|r| r.dynamics.pose(&r.start, r.floor))
        .collect();
    let placed: Vec<_> = sc
        .robots
        .iter()
        .zip(&poses)
        .map(|(r, p)| r.footprint.place(p))
        .collect();
    let mut out = Vec::new();
    for i in 0..poses.len() {
        for j in i + 1..poses.len() {
            if poses[i].same_floor(&poses[j]) && collide_placed(&placed[i], &placed[j]) {
                out.push((sc.robots[i].name.clone(), sc.robots[j].name.clone()));
            }
        }
    }
    out
}

/// Contacts of the initial conditions at t = 0 (which the success check never looks at,
/// but which no plan can undo in one step): same-floor robot pairs as `a × b` and robots
/// touching an obstacle as `a × obstacle[i]`, in robot order.
pub fn start_contacts(sc: &Scenario) -> Vec<String> {
    let mut out: Vec<String> = initial_overlaps(sc)
        .into_iter()
        .map(|(a, b)| format!("{a} × {b}"))
        .collect();
    for r in &sc.robots {
        let placed = r.footprint.place(&r.dynamics.pose(&r.start, r.floor));
        for (i, o) in sc.obstacles.iter().enumerate() {
            if collide_obstacle(&placed, o) {
                out.push(format!("{} × obstacle[{i}]", r.name));
            }
        }
        for m in &sc.moving_obstacles {
            if collide_obstacle(&placed, &m.at(&m.pose_at(0.0))) {
                out.push(format!("{} × {}", r.name, m.name));
            }
        }
    }
    out
}

/// Per-robot goal verdicts for final poses `last`: (reached, planar distance, floor error);
/// `None` entries for robots without a goal (and floor errors of 2-D goals).
#[allow(clippy::type_complexity)]
pub fn goal_checks(
    sc: &Scenario,
    last: &[Pose],
) -> (Vec<Option<bool>>, Vec<Option<Real>>, Vec<Option<Real>>) {
    let n = sc.robots.len();
    let mut goal_reached = Vec::with_capacity(n);
    let mut goal_distance = Vec::with_capacity(n);
    let mut floor_error = Vec::with_capacity(n);
    for (r, last) in sc.robots.iter().zip(last) {
        match r.goal {
            None => {
                goal_reached.push(None);
                goal_distance.push(None);
                floor_error.push(None);
            }
            Some(g) => {
                let d = ((last.x - g[0]).powi(2) + (last.y - g[1]).powi(2)).sqrt();
                let fe = r.goal_has_floor.then(|| (last.z - g[2]).abs());
                goal_reached.push(at_goal(sc, r, last));
                goal_distance.push(Some(d));
                floor_error.push(fe);
            }
        }
    }
    (goal_reached, goal_distance, floor_error)
}

/// Whether robot `r` at pose `q` is at its goal: within the goal tolerance in the plane, on
/// its goal floor for a 3-D goal, and within the heading tolerance of a goal heading
/// (`None`: it has no goal).
pub fn at_goal(sc: &Scenario, r: &crate::world::RobotSpec, q: &Pose) -> Option<bool> {
    let g = r.goal?;
    Some(
        ((q.x - g[0]).powi(2) + (q.y - g[1]).powi(2)).sqrt() <= sc.success.goal_tolerance
            && (!r.goal_has_floor || (q.z - g[2]).abs() < sc.success.floor_tolerance)
            && r.goal_heading
                .is_none_or(|h| heading_within(q.theta, h, sc.success.heading_tolerance)),
    )
}

/// A robot's closest approach to another robot or to an obstacle over a trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Closest {
    /// Least distance between the bodies (m); 0 when they touched.
    pub clearance_m: Real,
    /// The other robot's name, or `obstacle[i]`.
    pub other: String,
    /// When (s from the start).
    pub time_s: Real,
}

/// What a robotics user asks of each robot's trajectory (planned or executed).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobotMotion {
    /// Robot name.
    pub name: String,
    /// The first time (s) from which the robot stays within the goal tolerance (and on its
    /// goal floor) to the end; `None` without a goal or when it ends outside.
    pub time_to_goal_s: Option<Real>,
    /// Planar length of the reference point's path (m).
    pub path_length_m: Real,
    /// Speed at the end (m/s): the model's speed state at T for a plan, the executed
    /// plant's speed state for an execution.
    pub final_speed_mps: Real,
    /// Closest approach to any robot on the same floor (`None`: alone on its floors).
    pub closest_robot: Option<Closest>,
    /// Closest approach to any obstacle (`None`: the world has none).
    pub closest_obstacle: Option<Closest>,
}

/// Every moving obstacle's announced position `[x, y]` at control steps `0 … steps − 1`.
pub fn announced_positions(sc: &Scenario, steps: usize) -> Vec<Vec<[Real; 2]>> {
    sc.moving_obstacles
        .iter()
        .map(|m| (0..steps).map(|t| m.position(t as Real * sc.dt)).collect())
        .collect()
}

/// Per robot, [`RobotMotion`] of the trajectories `poses` (`x(0) … x(T)`, every robot the
/// same length), with final speeds `final_speed` (m/s) and the moving obstacles at `moving`
/// (per obstacle, `[x, y]` per step; missing steps: not there). Pairs are culled by their
/// bounding discs against the closest approach found so far before the exact distance.
pub fn robot_motions(
    sc: &Scenario,
    poses: &[Vec<Pose>],
    final_speed: &[Real],
    moving: &[Vec<[Real; 2]>],
) -> Vec<RobotMotion> {
    use crate::geometry::{clearance_obstacle, clearance_placed};
    let n = sc.robots.len();
    let steps = poses.first().map_or(0, |p| p.len());
    let mut rob: Vec<Option<Closest>> = vec![None; n];
    let mut obs: Vec<Option<Closest>> = vec![None; n];
    let bound: Vec<Real> = sc
        .robots
        .iter()
        .map(|r| r.footprint.bounding_radius())
        .collect();
    let worse = |c: &Option<Closest>, lb: Real| c.as_ref().is_none_or(|c| lb < c.clearance_m);
    // poses are indexed [robot][step]: the step loop indexes every robot's row
    #[allow(clippy::needless_range_loop)]
    for t in 0..steps {
        let time = t as Real * sc.dt;
        let placed: Vec<_> = (0..n)
            .map(|k| sc.robots[k].footprint.place(&poses[k][t]))
            .collect();
        for i in 0..n {
            let (xi, yi) = placed[i].center();
            for j in i + 1..n {
                if (poses[i][t].z - poses[j][t].z).abs() >= crate::math::SAME_FLOOR_EPS {
                    continue;
                }
                let (xj, yj) = placed[j].center();
                let lb = ((xi - xj).powi(2) + (yi - yj).powi(2)).sqrt() - bound[i] - bound[j];
                if !worse(&rob[i], lb) && !worse(&rob[j], lb) {
                    continue;
                }
                let d = clearance_placed(&placed[i], &placed[j]);
                for (a, b) in [(i, j), (j, i)] {
                    if rob[a].as_ref().is_none_or(|c| d < c.clearance_m) {
                        rob[a] = Some(Closest {
                            clearance_m: d,
                            other: sc.robots[b].name.clone(),
                            time_s: time,
                        });
                    }
                }
            }
            // static obstacles by index, then the moving ones (index past the static ones)
            let n_obs = sc.obstacles.len();
            let moving_now = sc
                .moving_obstacles
                .iter()
                .zip(moving)
                .enumerate()
                .filter_map(|(k, (m, p))| {
                    let &[x, y] = p.get(t)?;
                    let ob = crate::geometry::Obstacle {
                        x,
                        y,
                        z: m.z,
                        radius: m.radius,
                    };
                    Some((ob, n_obs + k))
                });
            let fixed = sc.obstacles.iter().copied().zip(0..n_obs);
            let name = |o: usize| {
                if o < n_obs {
                    format!("obstacle[{o}]")
                } else {
                    sc.moving_obstacles[o - n_obs].name.clone()
                }
            };
            for (ob, o) in fixed.chain(moving_now) {
                let lb = ((xi - ob.x).powi(2) + (yi - ob.y).powi(2)).sqrt() - bound[i] - ob.radius;
                if !worse(&obs[i], lb) {
                    continue;
                }
                let d = clearance_obstacle(&placed[i], &ob);
                if obs[i].as_ref().is_none_or(|c| d < c.clearance_m) {
                    obs[i] = Some(Closest {
                        clearance_m: d,
                        other: name(o),
                        time_s: time,
                    });
                }
            }
        }
    }
    (0..n)
        .map(|k| {
            let r = &sc.robots[k];
            let p = &poses[k];
            let arrived = p
                .iter()
                .rposition(|q| at_goal(sc, r, q) != Some(true))
                .map_or(0, |i| i + 1);
            RobotMotion {
                name: r.name.clone(),
                time_to_goal_s: (arrived < p.len()).then_some(arrived as Real * sc.dt),
                path_length_m: p
                    .windows(2)
                    .map(|w| ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt())
                    .sum(),
                final_speed_mps: final_speed.get(k).copied().unwrap_or(Real::NAN),
                closest_robot: rob[k].take(),
                closest_obstacle: obs[k].take(),
            }
        })
        .collect()
}
