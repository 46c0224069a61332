//! Executing controls in the physics world, one control step at a time, and the
//! [`Execution`] verdict.
//!
//! Each robot's *plant* is its dynamics model (with any model mismatch of the
//! [`Disturbances`]) stepped at the control period, so an undisturbed open-loop execution
//! follows the plan's model exactly at the control steps. Between control steps the body
//! moves to the next pose along `substeps` kinematic targets (linear in position and
//! heading), and rapier looks for contacts after every substep. The substep count bounds
//! how far any point of any robot moves per physics step (a quarter of the thinnest
//! footprint half-width or obstacle radius), so no overlap deeper than that can pass
//! between two physics steps unseen.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use super::physics::{PhysicsScene, Thing};
use crate::dynamics::{Control, Dynamics, MAX_CONTROL, State, StepContext};
use crate::math::{Pose, Real};
use crate::world::Scenario;
use crate::world::disturbance::Disturbances;
pub use crate::world::sweep::{MAX_SUBSTEPS, SUBSTEP_FRACTION, substeps_for};

/// A contact seen by rapier during execution.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExecContact {
    /// First robot.
    pub a: String,
    /// Other robot, or `obstacle[i]`.
    pub b: String,
    /// `robot_robot` or `robot_obstacle`.
    pub kind: &'static str,
    /// Time of the first physics substep in contact (s).
    pub first_time_s: Real,
    /// Control step during which the contact began (1-based, like validation: the
    /// contact lies between `x(first_step − 1)` and `x(first_step)`).
    pub first_step: usize,
    /// Substeps in contact × the substep length (s).
    pub duration_s: Real,
    /// Largest penetration depth rapier reported (m).
    pub max_depth: Real,
    /// World point of the first contact.
    pub position: [Real; 2],
}

/// Minimum clearance of a robot pair over the execution.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairClearance {
    /// First robot.
    pub a: String,
    /// Second robot, or `obstacle[i]` for the obstacle table.
    pub b: String,
    /// Smallest distance between the shapes while on one floor (m; 0 = touching or
    /// overlapping); `null` when they never shared a floor.
    pub clearance_m: Option<Real>,
    /// When it happened (s).
    pub time_s: Option<Real>,
}

/// Largest deviation of a robot's executed poses from its plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Deviation {
    /// Robot.
    pub robot: String,
    /// Largest planar position error at a control step (m).
    pub position_m: Real,
    /// Largest heading error (rad).
    pub heading_rad: Real,
}

/// A robot arriving on another floor.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FloorChange {
    /// Robot.
    pub robot: String,
    /// Time of arrival (s).
    pub time_s: Real,
    /// Height it left (m).
    pub from_z: Real,
    /// Height it arrived at (m).
    pub to_z: Real,
    /// Elevator zone whose sensor it overlapped when it arrived (index).
    pub zone: Option<usize>,
}

/// The `execution` section of `report.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Execution {
    /// `open-loop` or `closed-loop`.
    pub mode: &'static str,
    /// Every goal reached in execution, every robot at rest at the end where the world asks
    /// for it, rapier saw no contact, and every executed body stayed inside its walls.
    pub success: bool,
    /// Physics substeps per control step.
    pub substeps: usize,
    /// Why that many.
    pub substep_reason: String,
    /// Physics step (s).
    pub physics_dt_s: Real,
    /// Wall time of the execution, physics and (closed loop) replanning included (s).
    pub wall_time_s: f64,
    /// Robot–robot contacts (pairs).
    pub robot_robot_contacts: usize,
    /// Robot–obstacle contacts (pairs).
    pub robot_obstacle_contacts: usize,
    /// (Robot, control step) occurrences of an executed body beyond its walls (the plan
    /// check's rule, [`crate::validation::outside_walls`]); success needs 0.
    #[serde(skip_serializing_if = "crate::cost::is_zero")]
    pub outside_walls: usize,
    /// Every contact pair, by first time.
    pub contacts: Vec<ExecContact>,
    /// Minimum clearance of every robot pair.
    pub min_clearance_robots: Vec<PairClearance>,
    /// Minimum clearance of every robot to the nearest obstacle.
    pub min_clearance_obstacles: Vec<PairClearance>,
    /// Per robot: reached its goal when executed (null: no goal).
    pub goal_reached: Vec<Option<bool>>,
    /// Per robot: final planar goal distance (m).
    pub goal_distance: Vec<Option<Real>>,
    /// Per robot: final floor error (m), 3-D goals only.
    pub floor_error: Vec<Option<Real>>,
    /// Per robot: speed at the end (m/s): the executed plant's speed state (the measured
    /// state the closed loop replans from).
    pub final_speed: Vec<Real>,
    /// Per robot: whether it ends at rest (`None`: the world sets no final-speed
    /// tolerance; see [`crate::world::SuccessCriteria::at_rest`]).
    pub stopped: Vec<Option<bool>>,
    /// Per robot: deviation from the (first) plan.
    pub max_deviation: Vec<Deviation>,
    /// Floor changes seen.
    pub floor_changes: Vec<FloorChange>,
    /// Robot control steps spent between floors with no free collision group (then the
    /// robot met nothing; 0 in every shipped world).
    pub ungrouped_steps: usize,
    /// Executed poses per robot, `[x, y, θ, z]` at every control step `0 … T`.
    pub poses: Vec<Vec<[Real; 4]>>,
    /// Where each moving obstacle really was, `[x, y]` at every control step `0 … T`
    /// (empty: the world has none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub moving_obstacles: Vec<Vec<[Real; 2]>>,
}

#[derive(Clone, Copy, Debug)]
struct ContactEntry {
    first_time: Real,
    first_step: usize,
    substeps: usize,
    max_depth: Real,
    point: [Real; 2],
}

/// A team being executed in the physics world.
pub struct Executor {
    sc: Scenario,
    scene: PhysicsScene,
    plants: Vec<Dynamics>,
    state: Vec<State>,
    substeps: usize,
    reason: String,
    t: usize,
    dist: Disturbances,
    poses: Vec<Vec<Pose>>,
    contacts: BTreeMap<(Thing, Thing), ContactEntry>,
    robot_clear: Vec<Option<(Real, Real)>>,
    obst_clear: Vec<Option<(Real, Real, usize)>>,
    floor_changes: Vec<FloorChange>,
    last_level: Vec<Option<usize>>,
    level_z: Vec<Real>,
    /// (time, control step) of the poses the bodies are at now: rapier's next step
    /// detects contacts at these poses before it moves the bodies.
    at: (Real, usize),
    started: std::time::Instant,
}

impl std::fmt::Debug for Executor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Executor")
            .field("t", &self.t)
            .field("substeps", &self.substeps)
            .finish()
    }
}

fn noise_rng(seed: u64, robot: usize, t: usize, salt: u64) -> StdRng {
    let mut h = seed ^ 0x9E37_79B9_7F4A_7C15 ^ salt.wrapping_mul(0xD1B5_4A32_D192_ED03);
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9) ^ (robot as u64).wrapping_mul(0x94D0_49BB_1331_11EB);
    h = h.rotate_left(29) ^ (t as u64).wrapping_mul(0x2545_F491_4F6C_DD1D);
    StdRng::seed_from_u64(h)
}

impl Executor {
    /// Place the team at its (perturbed) start states.
    pub fn new(sc: &Scenario, dist: &Disturbances) -> Self {
        let plants: Vec<Dynamics> = sc
            .robots
            .iter()
            .map(|r| dist.plant(&r.name, &r.dynamics))
            .collect();
        let state: Vec<State> = sc
            .robots
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let mut s = r.start;
                if dist.initial_perturbation > 0.0 {
                    let mut rng = noise_rng(dist.seed, k, 0, 1);
                    let ex: Real = StandardNormal.sample(&mut rng);
                    let ey: Real = StandardNormal.sample(&mut rng);
                    s[0] += dist.initial_perturbation * ex;
                    s[1] += dist.initial_perturbation * ey;
                }
                s
            })
            .collect();
        let (substeps, reason) = substeps_for(sc, &plants);
        let start: Vec<Pose> = sc
            .robots
            .iter()
            .zip(&state)
            .map(|(r, s)| r.dynamics.pose(s, r.floor))
            .collect();
        let scene = PhysicsScene::new(sc, &start, sc.dt / substeps as Real);
        let n = sc.robots.len();
        let last_level = start.iter().map(|p| scene.floors.level_of(p.z)).collect();
        let level_z = start.iter().map(|p| p.z).collect();
        let mut ex = Executor {
            sc: sc.clone(),
            scene,
            plants,
            state,
            substeps,
            reason,
            t: 0,
            dist: dist.clone(),
            poses: start.iter().map(|p| vec![*p]).collect(),
            contacts: BTreeMap::new(),
            robot_clear: vec![None; n * n],
            obst_clear: vec![None; n],
            floor_changes: Vec::new(),
            last_level,
            level_z,
            at: (0.0, 0),
            started: std::time::Instant::now(),
        };
        ex.observe_clearance(0.0);
        ex
    }

    /// Control steps executed so far.
    pub fn time_step(&self) -> usize {
        self.t
    }

    /// The measured state of robot `k` (what a robot's sensors read back).
    pub fn measured(&self, k: usize) -> State {
        self.state[k]
    }

    /// The speed of robot `k`'s measured state (m/s), by its plant's model.
    pub fn measured_speed(&self, k: usize) -> Real {
        self.plants[k].speed_sq(&self.state[k]).sqrt()
    }

    /// Executed poses so far, per robot.
    pub fn poses(&self) -> &[Vec<Pose>] {
        &self.poses
    }

    /// Whether robot `k` is stopped by a disturbance during control step `t`.
    pub fn stopped(&self, k: usize, t: usize) -> bool {
        let time = t as Real * self.sc.dt;
        self.dist.stops.iter().any(|s| {
            s.robot == self.sc.robots[k].name && time >= s.at_s && time < s.at_s + s.duration_s
        })
    }

    /// The world being executed (its moving obstacles' paths are the announced ones).
    pub fn scenario(&self) -> &Scenario {
        &self.sc
    }

    /// Where moving obstacle `i` really is at control step `t` (its path in the
    /// disturbances when one is given, else the announced one): what a robot observes.
    pub fn obstacle_position(&self, i: usize, t: usize) -> [Real; 2] {
        crate::world::moving::path_position(
            self.dist.obstacle_path(&self.sc, i),
            t as Real * self.sc.dt,
        )
    }

    /// Apply one control per robot (`controls[k]`, the robot's `m` entries) for one
    /// control step: plants step, bodies follow over the substeps, rapier looks for
    /// contacts after each.
    pub fn apply(&mut self, controls: &[Control]) {
        let t = self.t;
        let dt = self.sc.dt;
        let prev: Vec<Pose> = self.poses.iter().map(|p| p[t]).collect();
        for (k, r) in self.sc.robots.iter().enumerate() {
            let mut u = controls[k];
            let m = r.dynamics.control_dim();
            if self.dist.actuation_noise > 0.0 {
                let mut rng = noise_rng(self.dist.seed, k, t, 2);
                for x in u.iter_mut().take(m) {
                    let e: Real = StandardNormal.sample(&mut rng);
                    *x += self.dist.actuation_noise * e;
                }
            }
            for x in u.iter_mut().skip(m) {
                *x = 0.0;
            }
            let ctx = StepContext {
                dt,
                zones: &self.sc.elevators,
                footprint: r.footprint,
            };
            let s = if self.stopped(k, t) {
                let mut s = self.state[k];
                let vi = match r.dynamics {
                    Dynamics::DoubleIntegrator { .. } => [2usize, 3],
                    Dynamics::ElevatorBicycle { .. } => [4, 4],
                    _ => [3, 3],
                };
                for i in vi {
                    s[i] = 0.0;
                }
                s
            } else {
                self.plants[k].step(&self.state[k], &u, &ctx)
            };
            self.state[k] = s;
            let p = r.dynamics.pose(&s, r.floor);
            self.poses[k].push(p);
        }
        let next: Vec<Pose> = self.poses.iter().map(|p| p[t + 1]).collect();
        let n = self.substeps;
        let mut targets = prev.clone();
        let m_prev: Vec<[Real; 2]> = (0..self.sc.moving_obstacles.len())
            .map(|i| self.obstacle_position(i, t))
            .collect();
        let m_next: Vec<[Real; 2]> = (0..self.sc.moving_obstacles.len())
            .map(|i| self.obstacle_position(i, t + 1))
            .collect();
        let mut m_targets = m_prev.clone();
        for j in 1..=n {
            let a = j as Real / n as Real;
            for (k, tg) in targets.iter_mut().enumerate() {
                *tg = lerp(&prev[k], &next[k], a);
            }
            for (i, tg) in m_targets.iter_mut().enumerate() {
                *tg = [
                    m_prev[i][0] + a * (m_next[i][0] - m_prev[i][0]),
                    m_prev[i][1] + a * (m_next[i][1] - m_prev[i][1]),
                ];
            }
            self.scene.set_moving_targets(&m_targets);
            let seen = self.at;
            self.scene.set_targets(&targets);
            self.scene.step();
            self.observe_contacts(seen);
            if j == 1 {
                // The first step looked at x(t) with x(t)'s floors; from here on the
                // poses lead to x(t + 1), so they take its floors.
                self.scene.assign_groups(&next);
            }
            self.at = ((t as Real + a) * dt, t + 1);
            self.observe_clearance(self.at.0);
        }
        self.t += 1;
        self.track_floors();
    }

    fn track_floors(&mut self) {
        let zones = self.scene.zone_overlaps();
        for k in 0..self.sc.robots.len() {
            let z = self.poses[k][self.t].z;
            let lv = self.scene.floors.level_of(z);
            if lv.is_some() && lv != self.last_level[k] {
                self.floor_changes.push(FloorChange {
                    robot: self.sc.robots[k].name.clone(),
                    time_s: self.t as Real * self.sc.dt,
                    from_z: self.level_z[k],
                    to_z: z,
                    zone: zones.iter().find(|(r, _)| *r == k).map(|(_, zn)| *zn),
                });
                self.level_z[k] = z;
            }
            if lv.is_some() {
                self.last_level[k] = lv;
            }
        }
    }

    /// Record rapier's contacts of the last physics step, which it detected at the poses
    /// labelled `(time, step)`.
    fn observe_contacts(&mut self, (time, step): (Real, usize)) {
        for c in self.scene.contacts() {
            let e = self.contacts.entry(c.pair).or_insert(ContactEntry {
                first_time: time,
                first_step: step,
                substeps: 0,
                max_depth: 0.0,
                point: c.point,
            });
            e.substeps += 1;
            e.max_depth = e.max_depth.max(c.depth);
        }
    }

    /// Update minimum clearances at the bodies' current poses.
    fn observe_clearance(&mut self, time: Real) {
        let n = self.sc.robots.len();
        let centres: Vec<(Real, Real)> = (0..n).map(|k| self.scene.centre(k)).collect();
        for i in 0..n {
            let Some(gi) = self.scene.group_of(i) else {
                continue;
            };
            for j in i + 1..n {
                if self.scene.group_of(j) != Some(gi) {
                    continue;
                }
                let d = ((centres[i].0 - centres[j].0).powi(2)
                    + (centres[i].1 - centres[j].1).powi(2))
                .sqrt();
                let lb = d - self.scene.robots[i].bound - self.scene.robots[j].bound;
                let cur = self.robot_clear[i * n + j];
                if cur.is_some_and(|(c, _)| lb >= c) {
                    continue;
                }
                let exact = self
                    .scene
                    .distance(self.scene.robots[i].collider, self.scene.robots[j].collider);
                if cur.is_none_or(|(c, _)| exact < c) {
                    self.robot_clear[i * n + j] = Some((exact, time));
                }
            }
            for &(h, o, lv) in &self.scene.obstacle_colliders {
                if lv != gi {
                    continue;
                }
                let ob = &self.sc.obstacles[o];
                let d = ((centres[i].0 - ob.x).powi(2) + (centres[i].1 - ob.y).powi(2)).sqrt();
                let lb = d - self.scene.robots[i].bound - ob.radius;
                let cur = self.obst_clear[i];
                if cur.is_some_and(|(c, _, _)| lb >= c) {
                    continue;
                }
                let exact = self.scene.distance(self.scene.robots[i].collider, h);
                if cur.is_none_or(|(c, _, _)| exact < c) {
                    self.obst_clear[i] = Some((exact, time, o));
                }
            }
        }
    }

    /// The verdict, with deviations measured against `planned` poses (per robot, `0 … T`).
    pub fn finish(mut self, mode: &'static str, planned: &[Vec<Pose>]) -> Execution {
        // One more physics step without motion lets rapier look at the final poses.
        let last: Vec<Pose> = self
            .poses
            .iter()
            .map(|p| *p.last().expect("x(0)"))
            .collect();
        let seen = self.at;
        let m_last: Vec<[Real; 2]> = (0..self.sc.moving_obstacles.len())
            .map(|i| self.obstacle_position(i, self.t))
            .collect();
        self.scene.set_moving_targets(&m_last);
        self.scene.set_targets(&last);
        self.scene.step();
        self.observe_contacts(seen);
        let sc = &self.sc;
        let n = sc.robots.len();
        let name = |t: Thing| match t {
            Thing::Robot(k) => sc.robots[k].name.clone(),
            Thing::Obstacle(o) => format!("obstacle[{o}]"),
            Thing::Zone(z) => format!("zone[{z}]"),
            Thing::Moving(i) => sc.moving_obstacles[i].name.clone(),
        };
        let sub_dt = sc.dt / self.substeps as Real;
        let mut contacts: Vec<ExecContact> = self
            .contacts
            .iter()
            .map(|(&(a, b), e)| ExecContact {
                a: name(a),
                b: name(b),
                kind: if matches!(b, Thing::Robot(_)) {
                    "robot_robot"
                } else {
                    "robot_obstacle"
                },
                first_time_s: e.first_time,
                first_step: e.first_step,
                duration_s: e.substeps as Real * sub_dt,
                max_depth: e.max_depth,
                position: e.point,
            })
            .collect();
        contacts.sort_by(|x, y| x.first_time_s.total_cmp(&y.first_time_s));
        let rr = contacts.iter().filter(|c| c.kind == "robot_robot").count();
        let ro = contacts.len() - rr;
        let mut min_clearance_robots = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let c = self.robot_clear[i * n + j];
                min_clearance_robots.push(PairClearance {
                    a: sc.robots[i].name.clone(),
                    b: sc.robots[j].name.clone(),
                    clearance_m: c.map(|c| c.0),
                    time_s: c.map(|c| c.1),
                });
            }
        }
        let min_clearance_obstacles = (0..n)
            .filter(|_| !sc.obstacles.is_empty())
            .map(|i| {
                let c = self.obst_clear[i];
                PairClearance {
                    a: sc.robots[i].name.clone(),
                    b: c.map_or_else(|| "-".into(), |c| format!("obstacle[{}]", c.2)),
                    clearance_m: c.map(|c| c.0),
                    time_s: c.map(|c| c.1),
                }
            })
            .collect();
        let goals = crate::validation::goal_checks(sc, &last);
        // the executed plant's speed state (what a robot's odometry measures), comparable
        // with the plan's model speed at T
        let final_speed: Vec<Real> = (0..n).map(|k| self.measured_speed(k)).collect();
        let stopped: Vec<Option<bool>> =
            final_speed.iter().map(|&v| sc.success.at_rest(v)).collect();
        let max_deviation = (0..n)
            .map(|k| {
                let mut dp: Real = 0.0;
                let mut dh: Real = 0.0;
                for (a, b) in self.poses[k].iter().zip(&planned[k]) {
                    dp = dp.max(((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt());
                    let e = (a.theta - b.theta).sin().atan2((a.theta - b.theta).cos());
                    dh = dh.max(e.abs());
                }
                Deviation {
                    robot: sc.robots[k].name.clone(),
                    position_m: dp,
                    heading_rad: dh,
                }
            })
            .collect();
        let moving_obstacles = (0..sc.moving_obstacles.len())
            .map(|i| (0..=self.t).map(|t| self.obstacle_position(i, t)).collect())
            .collect();
        let outside_walls: usize = (0..n)
            .map(|k| crate::validation::outside_walls(sc, k, &self.poses[k]).len())
            .sum();
        let success = contacts.is_empty()
            && outside_walls == 0
            && goals.0.iter().all(|g| g.unwrap_or(true))
            && stopped.iter().all(|s| s.unwrap_or(true));
        Execution {
            mode,
            success,
            substeps: self.substeps,
            substep_reason: self.reason,
            physics_dt_s: sub_dt,
            wall_time_s: self.started.elapsed().as_secs_f64(),
            robot_robot_contacts: rr,
            robot_obstacle_contacts: ro,
            outside_walls,
            contacts,
            min_clearance_robots,
            min_clearance_obstacles,
            goal_reached: goals.0,
            goal_distance: goals.1,
            floor_error: goals.2,
            final_speed,
            stopped,
            max_deviation,
            floor_changes: self.floor_changes,
            ungrouped_steps: self.scene.ungrouped,
            poses: self
                .poses
                .iter()
                .map(|p| p.iter().map(|q| [q.x, q.y, q.theta, q.z]).collect())
                .collect(),
            moving_obstacles,
        }
    }
}

fn lerp(a: &Pose, b: &Pose, s: Real) -> Pose {
    let dth = (b.theta - a.theta).sin().atan2((b.theta - a.theta).cos());
    Pose {
        x: a.x + s * (b.x - a.x),
        y: a.y + s * (b.y - a.y),
        theta: a.theta + s * dth,
        z: a.z + s * (b.z - a.z),
    }
}

/// Execute a plan open loop: every robot applies its planned controls (`T × m_k` each).
pub fn execute_open_loop(
    sc: &Scenario,
    controls: &[Vec<Real>],
    planned: &[Vec<Pose>],
    dist: &Disturbances,
) -> Execution {
    let mut ex = Executor::new(sc, dist);
    for t in 0..sc.horizon {
        let u: Vec<Control> = sc
            .robots
            .iter()
            .zip(controls)
            .map(|(r, c)| {
                let m = r.dynamics.control_dim();
                let mut u = [0.0; MAX_CONTROL];
                u[..m].copy_from_slice(&c[t * m..(t + 1) * m]);
                u
            })
            .collect();
        ex.apply(&u);
    }
    ex.finish("open-loop", planned)
}
