//! The word layout of the device tables, the dynamics and cost-term codes, and [`Tables`]:
//! a team's problems and the public map encoded as one array of 32-bit words.

use crate::broadcast::Broadcast;
use crate::cost::Term;
use crate::dynamics::Dynamics;
use crate::geometry::Footprint;
use crate::math::Real;
use crate::problem::LocalProblem;

/// Words of the table header.
pub const HEADER_WORDS: usize = 16;
/// Words of one robot record.
pub const ROBOT_WORDS: usize = 32;
/// Words of one cost-term row.
pub const TERM_WORDS: usize = 8;
/// Words of one public roster row (a robot's footprint as others see it).
pub const ROSTER_WORDS: usize = 8;
/// Words of one obstacle (`x, y, z, r`) or zone (`x_min, x_max, y_min, y_max`).
pub const MAP_WORDS: usize = 4;
/// Floats of one broadcast record per robot and step:
/// `cx, cy, cos θ, sin θ, x, y, θ, z` (footprint centre, heading, reference point, floor).
pub const BCAST_FLOATS: usize = 8;

/// Header word indices.
pub mod header {
    /// Number of robots N.
    pub const N_ROBOTS: usize = 0;
    /// Horizon T.
    pub const HORIZON: usize = 1;
    /// Number of obstacles.
    pub const N_OBSTACLES: usize = 2;
    /// Number of elevator zones.
    pub const N_ZONES: usize = 3;
    /// First word of the robot records.
    pub const ROBOTS: usize = 4;
    /// First word of the term rows.
    pub const TERMS: usize = 5;
    /// First word of the N × N collision weights (row k: robot k's weights of the others).
    pub const PAIR_W: usize = 6;
    /// First word of the obstacles.
    pub const OBSTACLES: usize = 7;
    /// First word of the zones.
    pub const ZONES: usize = 8;
    /// First word of the roster.
    pub const ROSTER: usize = 9;
    /// Integration step dt (f32 bits).
    pub const DT: usize = 10;
    /// Largest sample count of any robot.
    pub const S_MAX: usize = 11;
    /// Largest control length T·m of any robot.
    pub const LEN_MAX: usize = 12;
    /// Total control words of all robots.
    pub const CTRL_LEN: usize = 13;
}

/// Robot record word indices.
pub mod robot {
    /// Dynamics code ([`super::dynamics_code`]).
    pub const DYNAMICS: usize = 0;
    /// Control dimension m.
    pub const M: usize = 1;
    /// Samples per step.
    pub const SAMPLES: usize = 2;
    /// First word of the robot's controls in the control buffer.
    pub const CTRL_OFF: usize = 3;
    /// Index of the robot's first term row.
    pub const TERM_FIRST: usize = 4;
    /// Number of term rows.
    pub const TERM_COUNT: usize = 5;
    /// Footprint code: 0 circle, 1 rectangle.
    pub const SHAPE: usize = 6;
    /// The robot's index k.
    pub const INDEX: usize = 7;
    /// Wheelbase L (bicycles).
    pub const WHEELBASE: usize = 8;
    /// Acceleration clip.
    pub const MAX_ACCEL: usize = 9;
    /// Steering clip (bicycles).
    pub const MAX_STEER: usize = 10;
    /// Speed clip.
    pub const MAX_SPEED: usize = 11;
    /// Climb rate (elevator bicycle).
    pub const CLIMB_RATE: usize = 12;
    /// Top floor height (elevator bicycle).
    pub const TOP: usize = 13;
    /// Softmax temperature λ.
    pub const TEMPERATURE: usize = 14;
    /// Floor height of models without z.
    pub const FLOOR: usize = 15;
    /// Start state, 5 words.
    pub const START: usize = 16;
    /// Goal `(x, y, z)`, 3 words.
    pub const GOAL: usize = 21;
    /// Circle radius.
    pub const RADIUS: usize = 24;
    /// Rectangle centre offset ahead of the reference point, `(0.5 − rear)·ℓ`.
    pub const OFF: usize = 25;
    /// Half length.
    pub const HL: usize = 26;
    /// Half width.
    pub const HW: usize = 27;
    /// Box height (against spherical obstacles).
    pub const HEIGHT: usize = 28;
    /// Bounding radius.
    pub const BOUND: usize = 29;
}

/// Roster row word indices (public footprint of a robot).
pub mod roster {
    /// Footprint code: 0 circle, 1 rectangle.
    pub const SHAPE: usize = 0;
    /// Circle radius.
    pub const RADIUS: usize = 1;
    /// Half length.
    pub const HL: usize = 2;
    /// Half width.
    pub const HW: usize = 3;
    /// Bounding radius.
    pub const BOUND: usize = 4;
}

/// Term row word indices: the kind code, the first 1-based step of its window, then up to
/// six parameters whose meaning depends on the kind (see [`TermCode`]).
pub mod term {
    /// Kind code ([`super::TermCode`]).
    pub const KIND: usize = 0;
    /// First step `t` (1-based) of the window; `T + 1` for an empty window.
    pub const FROM: usize = 1;
    /// First parameter word.
    pub const P0: usize = 2;
}

/// Dynamics model codes.
pub mod dynamics_code {
    /// [`crate::dynamics::Dynamics::DoubleIntegrator`].
    pub const DOUBLE_INTEGRATOR: u32 = 0;
    /// [`crate::dynamics::Dynamics::Bicycle`].
    pub const BICYCLE: u32 = 1;
    /// [`crate::dynamics::Dynamics::ElevatorBicycle`].
    pub const ELEVATOR_BICYCLE: u32 = 2;
    /// [`crate::dynamics::Dynamics::Longitudinal`].
    pub const LONGITUDINAL: u32 = 3;
}

/// Cost-term kind codes and the meaning of their parameters `p0…p5`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum TermCode {
    /// `p0` weight, `p1..p3` axes.
    GoalSquared = 0,
    /// `p0` weight, `p1..p3` axes.
    GoalDistance = 1,
    /// `p0` weight.
    Speed = 2,
    /// `p0` weight.
    ControlEffort = 3,
    /// `p0` buffer; the weights of the other robots are the robot's pair-weight row.
    RobotCollision = 4,
    /// `p0` weight.
    ObstacleClearance = 5,
    /// `p0` weight, `p1` bit flags (1 x_min, 2 x_max, 4 y_min, 8 y_max), `p2..p5` bounds.
    Boundary = 6,
}

impl TermCode {
    /// Every code, for the shader prelude.
    pub const ALL: [TermCode; 7] = [
        TermCode::GoalSquared,
        TermCode::GoalDistance,
        TermCode::Speed,
        TermCode::ControlEffort,
        TermCode::RobotCollision,
        TermCode::ObstacleClearance,
        TermCode::Boundary,
    ];

    pub(super) fn const_name(self) -> &'static str {
        match self {
            TermCode::GoalSquared => "TERM_GOAL_SQUARED",
            TermCode::GoalDistance => "TERM_GOAL_DISTANCE",
            TermCode::Speed => "TERM_SPEED",
            TermCode::ControlEffort => "TERM_CONTROL_EFFORT",
            TermCode::RobotCollision => "TERM_ROBOT_COLLISION",
            TermCode::ObstacleClearance => "TERM_OBSTACLE_CLEARANCE",
            TermCode::Boundary => "TERM_BOUNDARY",
        }
    }

    /// The code from a table word.
    pub fn from_word(w: u32) -> Option<TermCode> {
        TermCode::ALL.get(w as usize).copied()
    }
}

/// A team's problems as one word table, with where each robot's controls live.
#[derive(Clone, Debug, PartialEq)]
pub struct Tables {
    /// The words (f32 values stored as their bits).
    pub words: Vec<u32>,
    /// Number of robots.
    pub robots: usize,
    /// Horizon T.
    pub horizon: usize,
    /// Per robot: first control word and control length T·m.
    pub ctrl: Vec<(usize, usize)>,
    /// Per robot: samples.
    pub samples: Vec<usize>,
    /// Largest sample count.
    pub s_max: usize,
    /// Largest control length.
    pub len_max: usize,
}

fn fb(x: Real) -> u32 {
    x.to_bits()
}

impl Tables {
    /// Flatten a team's local problems (one per robot, in id order, sharing the map, dt
    /// and T) into the word table.
    pub fn build(problems: &[LocalProblem]) -> Tables {
        let n = problems.len();
        let horizon = problems.first().map_or(0, |p| p.horizon);
        let dt = problems.first().map_or(0.0, |p| p.dt);
        let obstacles = problems.first().map_or(&[][..], |p| &p.obstacles[..]);
        let zones = problems.first().map_or(&[][..], |p| &p.zones[..]);
        let n_terms: usize = problems.iter().map(|p| p.costs.len()).sum();
        let robots_off = HEADER_WORDS;
        let terms_off = robots_off + n * ROBOT_WORDS;
        let pair_off = terms_off + n_terms * TERM_WORDS;
        let obst_off = pair_off + n * n;
        let zones_off = obst_off + obstacles.len() * MAP_WORDS;
        let roster_off = zones_off + zones.len() * MAP_WORDS;
        let total = roster_off + n * ROSTER_WORDS;
        let mut w = vec![0u32; total.max(HEADER_WORDS)];
        let mut ctrl = Vec::with_capacity(n);
        let mut off = 0;
        for p in problems {
            ctrl.push((off, p.control_len()));
            off += p.control_len();
        }
        let s_max = problems.iter().map(|p| p.samples).max().unwrap_or(0);
        let len_max = problems.iter().map(|p| p.control_len()).max().unwrap_or(0);
        w[header::N_ROBOTS] = n as u32;
        w[header::HORIZON] = horizon as u32;
        w[header::N_OBSTACLES] = obstacles.len() as u32;
        w[header::N_ZONES] = zones.len() as u32;
        w[header::ROBOTS] = robots_off as u32;
        w[header::TERMS] = terms_off as u32;
        w[header::PAIR_W] = pair_off as u32;
        w[header::OBSTACLES] = obst_off as u32;
        w[header::ZONES] = zones_off as u32;
        w[header::ROSTER] = roster_off as u32;
        w[header::DT] = fb(dt);
        w[header::S_MAX] = s_max as u32;
        w[header::LEN_MAX] = len_max as u32;
        w[header::CTRL_LEN] = off as u32;
        let mut term_index = 0usize;
        for (k, p) in problems.iter().enumerate() {
            let r = robots_off + k * ROBOT_WORDS;
            let rec = &mut w[r..r + ROBOT_WORDS];
            rec[robot::M] = p.control_dim() as u32;
            rec[robot::SAMPLES] = p.samples as u32;
            rec[robot::CTRL_OFF] = ctrl[k].0 as u32;
            rec[robot::TERM_FIRST] = term_index as u32;
            rec[robot::TERM_COUNT] = p.costs.len() as u32;
            rec[robot::INDEX] = k as u32;
            let (code, [wb, acc, steer, speed, climb, top]) = match p.dynamics {
                Dynamics::DoubleIntegrator {
                    max_accel,
                    max_speed,
                } => (
                    dynamics_code::DOUBLE_INTEGRATOR,
                    [0.0, max_accel, 0.0, max_speed, 0.0, 0.0],
                ),
                Dynamics::Bicycle {
                    wheelbase,
                    max_accel,
                    max_steer,
                    max_speed,
                } => (
                    dynamics_code::BICYCLE,
                    [wheelbase, max_accel, max_steer, max_speed, 0.0, 0.0],
                ),
                Dynamics::ElevatorBicycle {
                    wheelbase,
                    max_accel,
                    max_steer,
                    max_speed,
                    climb_rate,
                    top,
                } => (
                    dynamics_code::ELEVATOR_BICYCLE,
                    [wheelbase, max_accel, max_steer, max_speed, climb_rate, top],
                ),
                Dynamics::Longitudinal {
                    max_accel,
                    max_speed,
                } => (
                    dynamics_code::LONGITUDINAL,
                    [0.0, max_accel, 0.0, max_speed, 0.0, 0.0],
                ),
            };
            rec[robot::DYNAMICS] = code;
            rec[robot::WHEELBASE] = fb(wb);
            rec[robot::MAX_ACCEL] = fb(acc);
            rec[robot::MAX_STEER] = fb(steer);
            rec[robot::MAX_SPEED] = fb(speed);
            rec[robot::CLIMB_RATE] = fb(climb);
            rec[robot::TOP] = fb(top);
            rec[robot::TEMPERATURE] = fb(p.temperature);
            rec[robot::FLOOR] = fb(p.floor);
            for i in 0..5 {
                rec[robot::START + i] = fb(p.start[i]);
            }
            for i in 0..3 {
                rec[robot::GOAL + i] = fb(p.goal[i]);
            }
            let shape = Shape::of(&p.footprint);
            rec[robot::SHAPE] = shape.code;
            rec[robot::RADIUS] = fb(shape.radius);
            rec[robot::OFF] = fb(shape.off);
            rec[robot::HL] = fb(shape.hl);
            rec[robot::HW] = fb(shape.hw);
            rec[robot::HEIGHT] = fb(shape.h);
            rec[robot::BOUND] = fb(shape.bound);
            for t in &p.costs {
                let row = terms_off + term_index * TERM_WORDS;
                encode_term(t, horizon, &mut w[row..row + TERM_WORDS]);
                term_index += 1;
            }
            // robot k's weights of the others, as its neighbours() computes them
            let coll = p.costs.iter().find_map(|t| match t {
                Term::RobotCollision {
                    weight, per_robot, ..
                } => Some((*weight, per_robot)),
                _ => None,
            });
            if let Some((weight, per_robot)) = coll {
                for (j, q) in problems.iter().enumerate() {
                    if j != k {
                        let wj = per_robot.get(&q.name).copied().unwrap_or(weight);
                        w[pair_off + k * n + j] = fb(wj);
                    }
                }
            }
            let ro = roster_off + k * ROSTER_WORDS;
            w[ro + roster::SHAPE] = shape.code;
            w[ro + roster::RADIUS] = fb(shape.radius);
            w[ro + roster::HL] = fb(shape.hl);
            w[ro + roster::HW] = fb(shape.hw);
            w[ro + roster::BOUND] = fb(shape.bound);
        }
        for (i, o) in obstacles.iter().enumerate() {
            let b = obst_off + i * MAP_WORDS;
            w[b..b + 4].copy_from_slice(&[fb(o.x), fb(o.y), fb(o.z), fb(o.radius)]);
        }
        for (i, z) in zones.iter().enumerate() {
            let b = zones_off + i * MAP_WORDS;
            w[b..b + 4].copy_from_slice(&[fb(z.x_min), fb(z.x_max), fb(z.y_min), fb(z.y_max)]);
        }
        Tables {
            words: w,
            robots: n,
            horizon,
            ctrl,
            samples: problems.iter().map(|p| p.samples).collect(),
            s_max,
            len_max,
        }
    }

    /// Broadcast records (`N × T × BCAST_FLOATS`) of a CPU [`Broadcast`], placed as
    /// [`LocalProblem::neighbours`] places them.
    pub fn broadcast_records(&self, b: &Broadcast) -> Vec<Real> {
        let mut out = vec![0.0; self.robots * self.horizon * BCAST_FLOATS];
        for (j, e) in b.robots.iter().enumerate().take(self.robots) {
            for (t, pose) in e.poses.iter().enumerate().take(self.horizon) {
                let placed = e.footprint.place(pose);
                let (cx, cy) = placed.center();
                let (s, c) = pose.theta.sin_cos();
                let (ux, uy) = match placed {
                    crate::geometry::Placed::Rect(o) => (o.ux, o.uy),
                    crate::geometry::Placed::Circle(_) => (c, s),
                };
                let r = (j * self.horizon + t) * BCAST_FLOATS;
                out[r..r + BCAST_FLOATS]
                    .copy_from_slice(&[cx, cy, ux, uy, pose.x, pose.y, pose.theta, pose.z]);
            }
        }
        out
    }
}

struct Shape {
    code: u32,
    radius: Real,
    off: Real,
    hl: Real,
    hw: Real,
    h: Real,
    bound: Real,
}

impl Shape {
    fn of(fp: &Footprint) -> Shape {
        match *fp {
            Footprint::Circle { radius } => Shape {
                code: 0,
                radius,
                off: 0.0,
                hl: 0.0,
                hw: 0.0,
                h: 0.0,
                bound: radius,
            },
            Footprint::Rect {
                length,
                width,
                rear,
                height,
            } => Shape {
                code: 1,
                radius: 0.0,
                off: (0.5 - rear) * length,
                hl: 0.5 * length,
                hw: 0.5 * width,
                h: height,
                bound: fp.bounding_radius(),
            },
        }
    }
}

fn window_from(last: Option<usize>, horizon: usize) -> u32 {
    match last {
        // t + k > T  ⇔  t ≥ T + 1 − k
        Some(k) => (horizon + 1).saturating_sub(k).max(1) as u32,
        None => 1,
    }
}

fn encode_term(t: &Term, horizon: usize, row: &mut [u32]) {
    let p = term::P0;
    let axes = |a: &Option<[Real; 3]>| a.unwrap_or([1.0, 1.0, 0.0]);
    row[term::FROM] = window_from(t.last(), horizon);
    match t {
        Term::GoalSquared {
            weight, axes: a, ..
        }
        | Term::GoalDistance {
            weight, axes: a, ..
        } => {
            row[term::KIND] = if matches!(t, Term::GoalSquared { .. }) {
                TermCode::GoalSquared
            } else {
                TermCode::GoalDistance
            } as u32;
            let a = axes(a);
            row[p] = fb(*weight);
            row[p + 1] = fb(a[0]);
            row[p + 2] = fb(a[1]);
            row[p + 3] = fb(a[2]);
        }
        Term::Speed { weight, .. } => {
            row[term::KIND] = TermCode::Speed as u32;
            row[p] = fb(*weight);
        }
        Term::ControlEffort { weight } => {
            row[term::KIND] = TermCode::ControlEffort as u32;
            row[p] = fb(*weight);
        }
        Term::RobotCollision { buffer, .. } => {
            row[term::KIND] = TermCode::RobotCollision as u32;
            row[p] = fb(*buffer);
        }
        Term::ObstacleClearance { weight, .. } => {
            row[term::KIND] = TermCode::ObstacleClearance as u32;
            row[p] = fb(*weight);
        }
        // the body part is not in the word table: the GPU planner refuses it
        // (`gpu_refusal`)
        Term::Boundary {
            weight,
            body: _,
            x_min,
            x_max,
            y_min,
            y_max,
        } => {
            row[term::KIND] = TermCode::Boundary as u32;
            row[p] = fb(*weight);
            let mut flags = 0;
            for (bit, (slot, b)) in [x_min, x_max, y_min, y_max].iter().enumerate().enumerate() {
                if let Some(v) = b {
                    flags |= 1 << bit;
                    row[p + 2 + slot] = fb(*v);
                }
            }
            row[p + 1] = flags;
        }
        // not in the word table: the GPU planner refuses worlds with goal-heading terms
        // (`DmbdGpu::new`), so `--backend auto` plans them on the CPU; written as a
        // zero-weight speed term, which adds nothing
        Term::GoalHeading { .. } => {
            row[term::KIND] = TermCode::Speed as u32;
            row[p] = fb(0.0);
        }
    }
}
