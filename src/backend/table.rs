//! The device tables: every robot's private problem and the public map flattened into one
//! array of 32-bit words, and the Rust reference interpreter of that array.
//!
//! The GPU backend ([`super::gpu`], feature `gpu`) does not compile cost terms into its
//! shader. Each robot's [`LocalProblem`] becomes *its own rows* of one word table: a fixed
//! robot record (dynamics code and parameters, footprint, start, goal, samples,
//! temperature), one row per cost term (a kind code and its parameters), and one row of
//! collision weights for the other robots. The public map (obstacles, elevator zones) and
//! the public roster (every robot's footprint) follow. The kernel for robot k reads only
//! its own rows, the public map and the broadcast, as robot k does on the CPU.
//!
//! The WGSL kernels (`assets/shaders/dmbd.wgsl`) and [`Interpreter`] below read the *same*
//! words with the *same* layout constants; [`wgsl_prelude`] writes those constants into the
//! shader source, so the layout cannot drift. The interpreter is tested against
//! [`LocalProblem::candidate_cost`] (the CPU reference) on every shipped world, and the GPU
//! is tested against both (`tests/gpu.rs`).
//!
//! Randomness is counter based: the normal for element `e` of candidate `s` of robot `k`
//! at reverse step `i` is a pure function of `(seed, k, i, s, e)` ([`normal`], Philox
//! 4×32-10 and Box–Muller), so it does not depend on how work is spread over threads or
//! dispatches, and the weighted mean can regenerate the candidates instead of storing them.

use crate::broadcast::Broadcast;
use crate::cost::Term;
use crate::dynamics::Dynamics;
use crate::geometry::Footprint;
use crate::math::{Real, SAME_FLOOR_EPS, relu};
use crate::problem::LocalProblem;

use super::lanes::{box_dist_sq, sincos};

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

    fn const_name(self) -> &'static str {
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
        Term::Boundary {
            weight,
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
    }
}

/// WGSL constant declarations of the table layout and codes, prepended to the shader so
/// that Rust and WGSL read the table with the same numbers.
pub fn wgsl_prelude() -> String {
    use std::fmt::Write;
    let mut s = String::from("// generated by dmbd::backend::table::wgsl_prelude; do not edit\n");
    let mut c = |name: &str, v: usize| {
        let _ = writeln!(s, "const {name}: u32 = {v}u;");
    };
    c("HEADER_WORDS", HEADER_WORDS);
    c("ROBOT_WORDS", ROBOT_WORDS);
    c("TERM_WORDS", TERM_WORDS);
    c("ROSTER_WORDS", ROSTER_WORDS);
    c("MAP_WORDS", MAP_WORDS);
    c("BCAST_FLOATS", BCAST_FLOATS);
    for (n, v) in [
        ("H_N_ROBOTS", header::N_ROBOTS),
        ("H_HORIZON", header::HORIZON),
        ("H_N_OBSTACLES", header::N_OBSTACLES),
        ("H_N_ZONES", header::N_ZONES),
        ("H_ROBOTS", header::ROBOTS),
        ("H_TERMS", header::TERMS),
        ("H_PAIR_W", header::PAIR_W),
        ("H_OBSTACLES", header::OBSTACLES),
        ("H_ZONES", header::ZONES),
        ("H_ROSTER", header::ROSTER),
        ("H_DT", header::DT),
        ("H_S_MAX", header::S_MAX),
        ("H_LEN_MAX", header::LEN_MAX),
        ("R_DYNAMICS", robot::DYNAMICS),
        ("R_M", robot::M),
        ("R_SAMPLES", robot::SAMPLES),
        ("R_CTRL_OFF", robot::CTRL_OFF),
        ("R_TERM_FIRST", robot::TERM_FIRST),
        ("R_TERM_COUNT", robot::TERM_COUNT),
        ("R_SHAPE", robot::SHAPE),
        ("R_INDEX", robot::INDEX),
        ("R_WHEELBASE", robot::WHEELBASE),
        ("R_MAX_ACCEL", robot::MAX_ACCEL),
        ("R_MAX_STEER", robot::MAX_STEER),
        ("R_MAX_SPEED", robot::MAX_SPEED),
        ("R_CLIMB_RATE", robot::CLIMB_RATE),
        ("R_TOP", robot::TOP),
        ("R_TEMPERATURE", robot::TEMPERATURE),
        ("R_FLOOR", robot::FLOOR),
        ("R_START", robot::START),
        ("R_GOAL", robot::GOAL),
        ("R_RADIUS", robot::RADIUS),
        ("R_OFF", robot::OFF),
        ("R_HL", robot::HL),
        ("R_HW", robot::HW),
        ("R_HEIGHT", robot::HEIGHT),
        ("R_BOUND", robot::BOUND),
        ("Q_SHAPE", roster::SHAPE),
        ("Q_RADIUS", roster::RADIUS),
        ("Q_HL", roster::HL),
        ("Q_HW", roster::HW),
        ("Q_BOUND", roster::BOUND),
        ("T_KIND", term::KIND),
        ("T_FROM", term::FROM),
        ("T_P0", term::P0),
    ] {
        c(n, v);
    }
    for (n, v) in [
        ("DYN_DOUBLE_INTEGRATOR", dynamics_code::DOUBLE_INTEGRATOR),
        ("DYN_BICYCLE", dynamics_code::BICYCLE),
        ("DYN_ELEVATOR_BICYCLE", dynamics_code::ELEVATOR_BICYCLE),
        ("DYN_LONGITUDINAL", dynamics_code::LONGITUDINAL),
    ] {
        c(n, v as usize);
    }
    for t in TermCode::ALL {
        c(t.const_name(), t as usize);
    }
    let _ = writeln!(s, "const SAME_FLOOR_EPS: f32 = {:?};", SAME_FLOOR_EPS);
    s
}

// ---------------------------------------------------------------------------------------
// Counter-based normals

const PHILOX_M0: u32 = 0xD251_1F53;
const PHILOX_M1: u32 = 0xCD9E_8D57;
const PHILOX_W0: u32 = 0x9E37_79B9;
const PHILOX_W1: u32 = 0xBB67_AE85;

/// Philox 4×32 with 10 rounds (Salmon et al., SC'11) of `counter` under `key`.
pub fn philox4x32(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for _ in 0..10 {
        let p0 = PHILOX_M0 as u64 * c[0] as u64;
        let p1 = PHILOX_M1 as u64 * c[2] as u64;
        let (hi0, lo0) = ((p0 >> 32) as u32, p0 as u32);
        let (hi1, lo1) = ((p1 >> 32) as u32, p1 as u32);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
        k[0] = k[0].wrapping_add(PHILOX_W0);
        k[1] = k[1].wrapping_add(PHILOX_W1);
    }
    c
}

/// Philox key of a planner seed.
pub fn seed_key(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// Box–Muller on two 32-bit words: `u1 ∈ (0, 1]` from the top 24 bits of `a`,
/// `u2 ∈ [0, 1)` from `b`.
pub fn box_muller(a: u32, b: u32) -> (Real, Real) {
    let u1 = ((a >> 8) + 1) as Real * (1.0 / 16_777_216.0);
    let u2 = (b >> 8) as Real * (1.0 / 16_777_216.0);
    let rad = (-2.0 * u1.ln()).sqrt();
    let (s, c) = sincos(std::f32::consts::TAU * u2);
    (rad * c, rad * s)
}

/// The four standard normals of elements `4q … 4q+3` of candidate `sample` of robot
/// `robot` at reverse step `step`.
pub fn normals4(key: [u32; 2], robot: u32, step: u32, sample: u32, q: u32) -> [Real; 4] {
    let r = philox4x32([sample, q, step, robot], key);
    let (a, b) = box_muller(r[0], r[1]);
    let (c, d) = box_muller(r[2], r[3]);
    [a, b, c, d]
}

/// The standard normal of element `e` of candidate `sample` of robot `robot` at reverse
/// step `step` (what the GPU draws).
pub fn normal(seed: u64, robot: usize, step: usize, sample: usize, e: usize) -> Real {
    normals4(
        seed_key(seed),
        robot as u32,
        step as u32,
        sample as u32,
        (e / 4) as u32,
    )[e % 4]
}

// ---------------------------------------------------------------------------------------
// The reference interpreter

/// Lane-free rollout state (as in the lane kernel).
#[derive(Clone, Copy, Debug, Default)]
struct St {
    x: Real,
    y: Real,
    th: Real,
    v: Real,
    z: Real,
    vx: Real,
    vy: Real,
    s: Real,
    c: Real,
}

/// Reads a [`Tables`] word array exactly as the WGSL kernels do: the reference the GPU is
/// tested against, and itself tested against [`LocalProblem::candidate_cost`].
pub struct Interpreter<'a> {
    w: &'a [u32],
}

/// One rolled-out step as the cost terms see it.
#[derive(Clone, Copy, Debug)]
struct View {
    t: u32,
    st: St,
    cx: Real,
    cy: Real,
}

impl<'a> Interpreter<'a> {
    /// An interpreter over `words` (a [`Tables::words`]).
    pub fn new(words: &'a [u32]) -> Self {
        Interpreter { w: words }
    }

    fn u(&self, i: usize) -> u32 {
        self.w[i]
    }

    fn f(&self, i: usize) -> Real {
        Real::from_bits(self.w[i])
    }

    fn rec(&self, k: usize) -> usize {
        self.u(header::ROBOTS) as usize + k * ROBOT_WORDS
    }

    fn horizon(&self) -> usize {
        self.u(header::HORIZON) as usize
    }

    fn init(&self, k: usize) -> St {
        let r = self.rec(k);
        let start = |i| self.f(r + robot::START + i);
        let mut st = St {
            x: start(0),
            y: start(1),
            z: self.f(r + robot::FLOOR),
            c: 1.0,
            ..St::default()
        };
        match self.u(r + robot::DYNAMICS) {
            dynamics_code::DOUBLE_INTEGRATOR => {
                st.vx = start(2);
                st.vy = start(3);
            }
            dynamics_code::ELEVATOR_BICYCLE => {
                st.z = start(2);
                st.th = start(3);
                st.v = start(4);
            }
            _ => {
                st.th = start(2);
                st.v = start(3);
            }
        }
        if self.u(r + robot::DYNAMICS) != dynamics_code::DOUBLE_INTEGRATOR {
            let (s, c) = sincos(st.th);
            st.s = s;
            st.c = c;
        }
        st
    }

    fn step(&self, k: usize, st: &mut St, u0: Real, u1: Real) {
        let r = self.rec(k);
        let dt = self.f(header::DT);
        let acc = self.f(r + robot::MAX_ACCEL);
        let speed = self.f(r + robot::MAX_SPEED);
        match self.u(r + robot::DYNAMICS) {
            dynamics_code::DOUBLE_INTEGRATOR => {
                let ax = u0.clamp(-acc, acc);
                let ay = u1.clamp(-acc, acc);
                let vx = st.vx.clamp(-speed, speed);
                let vy = st.vy.clamp(-speed, speed);
                st.x += vx * dt + 0.5 * ax * dt * dt;
                st.y += vy * dt + 0.5 * ay * dt * dt;
                st.vx = vx + ax * dt;
                st.vy = vy + ay * dt;
            }
            dynamics_code::LONGITUDINAL => {
                let a = u0.clamp(-acc, acc);
                let v = st.v.clamp(-speed, speed);
                st.x += v * st.c * dt;
                st.y += v * st.s * dt;
                st.v = v + a * dt;
            }
            code => {
                let steer = self.f(r + robot::MAX_STEER);
                let a = u0.clamp(-acc, acc);
                let delta = u1.clamp(-steer, steer);
                let v = st.v.clamp(-speed, speed);
                let (sd, cd) = sincos(delta);
                st.x += v * st.c * dt;
                st.y += v * st.s * dt;
                st.th += v / self.f(r + robot::WHEELBASE) * (sd / cd) * dt;
                st.v = v + a * dt;
                let (s, c) = sincos(st.th);
                st.s = s;
                st.c = c;
                if code == dynamics_code::ELEVATOR_BICYCLE {
                    self.climb(k, st, dt);
                }
            }
        }
    }

    fn climb(&self, k: usize, st: &mut St, dt: Real) {
        let r = self.rec(k);
        let nz = self.u(header::N_ZONES) as usize;
        let zo = self.u(header::ZONES) as usize;
        let (off, hl, hw) = (
            self.f(r + robot::OFF),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
        );
        let (cx, cy) = (st.x + off * st.c, st.y + off * st.s);
        let (lx, ly) = (st.c * hl, st.s * hl);
        let (wx, wy) = (-st.s * hw, st.c * hw);
        let corners = [
            (cx - lx - wx, cy - ly - wy),
            (cx + lx - wx, cy + ly - wy),
            (cx + lx + wx, cy + ly + wy),
            (cx - lx + wx, cy - ly + wy),
        ];
        let mut inside = false;
        for i in 0..nz {
            let b = zo + i * MAP_WORDS;
            let (x0, x1, y0, y1) = (self.f(b), self.f(b + 1), self.f(b + 2), self.f(b + 3));
            inside |= corners
                .iter()
                .all(|&(px, py)| x0 <= px && px <= x1 && y0 <= py && py <= y1);
        }
        if inside {
            let rate = self.f(r + robot::CLIMB_RATE);
            let top = self.f(r + robot::TOP);
            st.z = (st.z + rate * dt).min(top);
        }
    }

    fn centre(&self, k: usize, st: &St) -> (Real, Real) {
        let r = self.rec(k);
        if self.u(r + robot::SHAPE) == 0 {
            (st.x, st.y)
        } else {
            let off = self.f(r + robot::OFF);
            (st.x + off * st.c, st.y + off * st.s)
        }
    }

    /// Broadcast records (`T × BCAST_FLOATS`) of robot `k`'s rollout of `controls`.
    pub fn rollout(&self, k: usize, controls: &[Real]) -> Vec<Real> {
        let m = self.u(self.rec(k) + robot::M) as usize;
        let mut st = self.init(k);
        let mut out = Vec::with_capacity(self.horizon() * BCAST_FLOATS);
        for t in 0..self.horizon() {
            let u0 = controls[t * m];
            let u1 = if m > 1 { controls[t * m + 1] } else { 0.0 };
            self.step(k, &mut st, u0, u1);
            let (cx, cy) = self.centre(k, &st);
            out.extend_from_slice(&[cx, cy, st.c, st.s, st.x, st.y, st.th, st.z]);
        }
        out
    }

    /// Cost of robot `k`'s candidate `controls` (`T × m`) against the broadcast records
    /// `bcast` (`N × T × BCAST_FLOATS`), and the robot–robot pair checks that survived
    /// culling.
    pub fn candidate_cost(&self, k: usize, controls: &[Real], bcast: &[Real]) -> (Real, u32) {
        let r = self.rec(k);
        let m = self.u(r + robot::M) as usize;
        let first = self.u(r + robot::TERM_FIRST) as usize;
        let count = self.u(r + robot::TERM_COUNT) as usize;
        let terms = self.u(header::TERMS) as usize;
        let mut st = self.init(k);
        let mut total: Real = 0.0;
        let mut effort: Real = 0.0;
        let mut checks = 0u32;
        for t in 0..self.horizon() {
            let u0 = controls[t * m];
            effort += u0 * u0;
            let u1 = if m > 1 {
                let u1 = controls[t * m + 1];
                effort += u1 * u1;
                u1
            } else {
                0.0
            };
            self.step(k, &mut st, u0, u1);
            let (cx, cy) = self.centre(k, &st);
            let view = View {
                t: t as u32 + 1,
                st,
                cx,
                cy,
            };
            for i in first..first + count {
                let row = terms + i * TERM_WORDS;
                total += self.term_step(k, row, &view, bcast, &mut checks);
            }
        }
        for i in first..first + count {
            let row = terms + i * TERM_WORDS;
            if self.u(row + term::KIND) == TermCode::ControlEffort as u32 {
                total += self.f(row + term::P0) * effort.sqrt();
            }
        }
        (total, checks)
    }

    fn term_step(&self, k: usize, row: usize, v: &View, bcast: &[Real], checks: &mut u32) -> Real {
        let r = self.rec(k);
        let p = |i: usize| self.f(row + term::P0 + i);
        let in_window = v.t >= self.u(row + term::FROM);
        let goal = |i: usize| self.f(r + robot::GOAL + i);
        let st = &v.st;
        let Some(code) = TermCode::from_word(self.u(row + term::KIND)) else {
            return 0.0;
        };
        match code {
            TermCode::GoalSquared => {
                if !in_window {
                    return 0.0;
                }
                let e0 = st.x - goal(0);
                let e1 = st.y - goal(1);
                let e2 = st.z - goal(2);
                p(0) * (p(1) * e0 * e0 + p(2) * e1 * e1 + p(3) * e2 * e2)
            }
            TermCode::GoalDistance => {
                if !in_window {
                    return 0.0;
                }
                let e0 = p(1) * (st.x - goal(0));
                let e1 = p(2) * (st.y - goal(1));
                let e2 = p(3) * (st.z - goal(2));
                p(0) * (e0 * e0 + e1 * e1 + e2 * e2).sqrt()
            }
            TermCode::Speed => {
                if !in_window {
                    return 0.0;
                }
                if self.u(r + robot::DYNAMICS) == dynamics_code::DOUBLE_INTEGRATOR {
                    p(0) * (st.vx * st.vx + st.vy * st.vy)
                } else {
                    p(0) * (st.v * st.v)
                }
            }
            TermCode::ControlEffort => 0.0,
            TermCode::RobotCollision => self.robots_step(k, p(0), v, bcast, checks),
            TermCode::ObstacleClearance => p(0) * self.obstacles_step(k, v),
            TermCode::Boundary => {
                let flags = self.u(row + term::P0 + 1);
                let mut n = 0u32;
                n += (flags & 1 != 0 && st.x <= p(2)) as u32;
                n += (flags & 2 != 0 && st.x >= p(3)) as u32;
                n += (flags & 4 != 0 && st.y <= p(4)) as u32;
                n += (flags & 8 != 0 && st.y >= p(5)) as u32;
                p(0) * n as Real
            }
        }
    }

    fn robots_step(
        &self,
        k: usize,
        buffer: Real,
        v: &View,
        bcast: &[Real],
        checks: &mut u32,
    ) -> Real {
        let r = self.rec(k);
        let n = self.u(header::N_ROBOTS) as usize;
        let horizon = self.horizon();
        let pw = self.u(header::PAIR_W) as usize + k * n;
        let ro = self.u(header::ROSTER) as usize;
        let own_circle = self.u(r + robot::SHAPE) == 0;
        let (radius, hl, hw, bound) = (
            self.f(r + robot::RADIUS),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
            self.f(r + robot::BOUND),
        );
        let st = &v.st;
        let t = v.t as usize - 1;
        let mut sum: Real = 0.0;
        for j in 0..n {
            let w = self.f(pw + j);
            if w == 0.0 {
                continue;
            }
            let b = &bcast[(j * horizon + t) * BCAST_FLOATS..][..BCAST_FLOATS];
            let q = ro + j * ROSTER_WORDS;
            let dx = b[0] - v.cx;
            let dy = b[1] - v.cy;
            let reach = bound + self.f(q + roster::BOUND) + buffer;
            if dx * dx + dy * dy > reach * reach || (b[7] - st.z).abs() >= SAME_FLOOR_EPS {
                continue;
            }
            *checks += 1;
            let other_circle = self.u(q + roster::SHAPE) == 0;
            let pen = match (own_circle, other_circle) {
                (true, true) => {
                    let rr = radius + self.f(q + roster::RADIUS) + buffer;
                    let dx = st.x - b[4];
                    let dy = st.y - b[5];
                    relu(rr * rr - (dx * dx + dy * dy))
                }
                (false, false) => sat(
                    v.cx,
                    v.cy,
                    st.c,
                    st.s,
                    hl,
                    hw,
                    b[0],
                    b[1],
                    b[2],
                    b[3],
                    self.f(q + roster::HL),
                    self.f(q + roster::HW),
                ),
                (false, true) => {
                    // own box, other disc
                    let rr = self.f(q + roster::RADIUS) + buffer;
                    relu(rr * rr - box_dist_sq(v.cx, v.cy, st.c, st.s, hl, hw, b[4], b[5]))
                }
                (true, false) => {
                    // own disc, other box
                    let rr = radius + buffer;
                    let (qhl, qhw) = (self.f(q + roster::HL), self.f(q + roster::HW));
                    relu(rr * rr - box_dist_sq(b[0], b[1], b[2], b[3], qhl, qhw, st.x, st.y))
                }
            };
            sum += w * pen;
        }
        sum
    }

    fn obstacles_step(&self, k: usize, v: &View) -> Real {
        let r = self.rec(k);
        let no = self.u(header::N_OBSTACLES) as usize;
        let oo = self.u(header::OBSTACLES) as usize;
        let circle = self.u(r + robot::SHAPE) == 0;
        let (radius, hl, hw, h, bound) = (
            self.f(r + robot::RADIUS),
            self.f(r + robot::HL),
            self.f(r + robot::HW),
            self.f(r + robot::HEIGHT),
            self.f(r + robot::BOUND),
        );
        let st = &v.st;
        let mut sum: Real = 0.0;
        for i in 0..no {
            let b = oo + i * MAP_WORDS;
            let (ox, oy, oz, or) = (self.f(b), self.f(b + 1), self.f(b + 2), self.f(b + 3));
            let dx = ox - v.cx;
            let dy = oy - v.cy;
            let reach = bound + or;
            if dx * dx + dy * dy >= reach * reach {
                continue;
            }
            let r2 = or * or;
            let (dxy2, z, hh) = if circle {
                let d = relu((dx * dx + dy * dy).sqrt() - radius);
                (d * d, st.z, 0.0)
            } else {
                (box_dist_sq(v.cx, v.cy, st.c, st.s, hl, hw, ox, oy), st.z, h)
            };
            let qz = oz - z;
            let ez = relu(-qz).max(relu(qz - hh));
            sum += relu(r2 - (dxy2 + ez * ez));
        }
        sum
    }
}

/// SAT on the four axes of two boxes as 1.0 / 0.0 (touching overlaps), written as
/// [`crate::geometry::collide_rect_rect`].
#[allow(clippy::too_many_arguments)]
fn sat(
    acx: Real,
    acy: Real,
    aux: Real,
    auy: Real,
    ahl: Real,
    ahw: Real,
    bcx: Real,
    bcy: Real,
    bux: Real,
    buy: Real,
    bhl: Real,
    bhw: Real,
) -> Real {
    let dx = acx - bcx;
    let dy = acy - bcy;
    let axes = [(aux, auy), (-auy, aux), (bux, buy), (-buy, bux)];
    for (axx, axy) in axes {
        let ra = ahl * (aux * axx + auy * axy).abs() + ahw * (-auy * axx + aux * axy).abs();
        let rb = bhl * (bux * axx + buy * axy).abs() + bhw * (-buy * axx + bux * axy).abs();
        if (dx * axx + dy * axy).abs() > ra + rb {
            return 0.0;
        }
    }
    1.0
}

/// What one reverse step computes for one robot, on the CPU, the way the GPU does it:
/// candidates from [`normal`], costs by [`Interpreter::candidate_cost`] (or given), the
/// softmax, the weighted mean and the update. The reference of the GPU step.
pub struct ReferenceStep {
    /// Candidate costs.
    pub costs: Vec<Real>,
    /// Softmax weights.
    pub weights: Vec<Real>,
    /// The updated controls.
    pub controls: Vec<Real>,
}

/// One reverse step of robot `k` on the CPU, as the GPU computes it. `costs`, when given,
/// replaces the interpreter's costs (to test the reduction on the GPU's own costs).
pub fn reference_step(
    tables: &Tables,
    k: usize,
    controls: &[Real],
    bcast: &[Real],
    seed: u64,
    p: &crate::diffusion::StepParams,
    costs: Option<&[Real]>,
) -> ReferenceStep {
    let it = Interpreter::new(&tables.words);
    let s_count = tables.samples[k];
    let len = controls.len();
    let center = 1.0 / p.alpha_bar.sqrt();
    let cand = |s: usize, e: usize| p.sigma * normal(seed, k, p.step, s, e) + controls[e] * center;
    let costs: Vec<Real> = match costs {
        Some(c) => c[..s_count].to_vec(),
        None => (0..s_count)
            .map(|s| {
                let u: Vec<Real> = (0..len).map(|e| cand(s, e)).collect();
                it.candidate_cost(k, &u, bcast).0
            })
            .collect(),
    };
    let temperature = Real::from_bits(tables.words[it.rec(k) + robot::TEMPERATURE]);
    let mut weights = vec![0.0; s_count];
    crate::diffusion::softmax_weights(&costs, temperature, &mut weights);
    let mut mean = vec![0.0; len];
    for (s, &w) in weights.iter().enumerate() {
        if w == 0.0 {
            continue;
        }
        for (e, m) in mean.iter_mut().enumerate() {
            *m += w * cand(s, e);
        }
    }
    let mut y = controls.to_vec();
    crate::diffusion::update(&mut y, &mean, p);
    ReferenceStep {
        costs,
        weights,
        controls: y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::broadcast::BroadcastEntry;
    use crate::problem::WorkCounts;
    use crate::world::{self, Overrides};
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    fn scenario(name: &str, seed: u64) -> crate::world::Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name);
        // the table backend implements the paper profile only (the GPU refuses others)
        let paper = Overrides {
            dmbd: Some(crate::settings::DmbdFile {
                profile: Some(crate::settings::Profile::Paper),
                ..Default::default()
            }),
            ..Default::default()
        };
        world::load(&path, seed, &paper).unwrap()
    }

    #[test]
    fn philox_matches_the_published_known_answer() {
        // Random123 kat_vectors: philox4x32_10, counter and key all ones-bits / pi digits
        assert_eq!(
            philox4x32([0, 0, 0, 0], [0, 0]),
            [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]
        );
        assert_eq!(
            philox4x32([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]
        );
        assert_eq!(
            philox4x32(
                [0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344],
                [0xa409_3822, 0x299f_31d0]
            ),
            [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
        );
    }

    #[test]
    fn counter_normals_have_unit_moments() {
        let n = 200_000;
        let v: Vec<f64> = (0..n)
            .map(|e| normal(3, 1, 7, e / 400, e % 400) as f64)
            .collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
        assert_ne!(normal(3, 1, 7, 0, 0), normal(3, 1, 8, 0, 0));
        assert_ne!(normal(3, 1, 7, 0, 0), normal(4, 1, 7, 0, 0));
    }

    /// Regression (issue 17): the table's disc robots meet spheres at their floor's height,
    /// as the CPU reference does (a ground-floor sphere costs an upper-floor disc nothing).
    #[test]
    fn interpreter_puts_disc_robots_on_their_floor() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
        for (floor, z, hits) in [(3.0, 0.0, false), (3.0, 3.0, true), (0.0, 0.0, true)] {
            let text = format!(
                "World(name: \"disc\", dt: 0.1, horizon: 30, \
                 diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
                 obstacles: [Obstacle(x: 0.0, y: 0.2, z: {z}, radius: 1.5)], elevators: [], \
                 robots: [Robot(name: \"d\", \
                 dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
                 footprint: Circle(radius: 1.0), start: [-1.5, 0.0, 0.0, 0.0], floor: {floor}, \
                 goal: [0.0, 0.0], costs: [ObstacleClearance(weight: 10.0)], \
                 samples: 8, temperature: 0.1)], dmbd: (profile: paper), \
                 success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
            );
            let path = std::path::Path::new("disc.ron");
            let sc = world::build(world::parse(&text, "disc.ron").unwrap(), path, 0).unwrap();
            let p = LocalProblem::from_scenario(&sc, 0);
            let tables = Tables::build(std::slice::from_ref(&p));
            let it = Interpreter::new(&tables.words);
            let b = Broadcast::new(0, Vec::new());
            let rec = tables.broadcast_records(&b);
            let others = p.neighbours(&b);
            for _ in 0..4 {
                let u: Vec<f32> = (0..p.control_len())
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let want = p.candidate_cost(&u, &others, &mut WorkCounts::default());
                let (got, _) = it.candidate_cost(0, &u, &rec);
                assert_eq!(want > 0.0, hits, "floor {floor}, sphere at z {z}: {want}");
                assert!(
                    (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                    "floor {floor}, sphere at z {z}: {got} vs {want}"
                );
            }
        }
    }

    /// The interpreter over the table gives the CPU reference's costs and poses.
    #[test]
    fn interpreter_matches_cpu_reference_on_every_world_type() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        for (name, seed) in [
            ("circ_swap_4.ron", 0),
            ("rect_swap_4.ron", 0),
            ("multi_floor_4.ron", 3),
            ("parking.ron", 1),
            ("rush_hour.ron", 2),
        ] {
            let sc = scenario(name, seed);
            let probs: Vec<LocalProblem> = (0..sc.robots.len())
                .map(|k| LocalProblem::from_scenario(&sc, k))
                .collect();
            let tables = Tables::build(&probs);
            let it = Interpreter::new(&tables.words);
            for scale in [0.3f32, 2.0, 20.0] {
                let b = Broadcast::new(
                    0,
                    probs
                        .iter()
                        .map(|p| {
                            let u: Vec<f32> = (0..p.control_len())
                                .map(|_| rng.random_range(-scale..scale))
                                .collect();
                            BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(&u))
                        })
                        .collect(),
                );
                let rec = tables.broadcast_records(&b);
                for (k, p) in probs.iter().enumerate() {
                    let others = p.neighbours(&b);
                    for _ in 0..4 {
                        let u: Vec<f32> = (0..p.control_len())
                            .map(|_| rng.random_range(-scale..scale))
                            .collect();
                        let want = p.candidate_cost(&u, &others, &mut WorkCounts::default());
                        let (got, _) = it.candidate_cost(k, &u, &rec);
                        assert!(
                            (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                            "{name} robot {k} scale {scale}: {got} vs {want}"
                        );
                        let poses = p.rollout_poses(&u);
                        let mine = it.rollout(k, &u);
                        for (t, pose) in poses.iter().enumerate() {
                            let r = &mine[t * BCAST_FLOATS..];
                            let tol = 1e-3 * (1.0 + pose.x.abs() + pose.y.abs());
                            assert!(
                                (r[4] - pose.x).abs() < tol
                                    && (r[5] - pose.y).abs() < tol
                                    && (r[7] - pose.z).abs() < 1e-5,
                                "{name} robot {k} t {t}: {:?} vs {pose:?}",
                                &r[..8]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn prelude_declares_every_term_code() {
        let p = wgsl_prelude();
        for t in TermCode::ALL {
            assert!(p.contains(&format!("const {}: u32 = {}u;", t.const_name(), t as u32)));
        }
    }
}
