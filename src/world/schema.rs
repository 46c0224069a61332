//! The RON world-file schema: what a user writes. [`super::load`] turns it into a valid
//! [`super::Scenario`]. Every struct denies unknown fields, so a typo is an error.

use serde::{Deserialize, Serialize};

use crate::cost::Term;
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, Obstacle, Zone};
use crate::math::Real;

/// A world file (written `World(...)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "World")]
pub struct WorldFile {
    /// Name used in reports.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Integration step (s), > 0.
    pub dt: Real,
    /// Horizon T (control steps), > 0.
    pub horizon: usize,
    /// Diffusion schedule.
    pub diffusion: DiffusionParams,
    /// Static spherical (flat worlds: circular) obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Elevator zones.
    #[serde(default)]
    pub elevators: Vec<Zone>,
    /// Discs that move along given paths ([`super::moving`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moving_obstacles: Vec<super::moving::MovingObstacle>,
    /// The team.
    pub robots: Vec<RobotFile>,
    /// What counts as success.
    pub success: SuccessCriteria,
    /// The centralised team cost and the baselines' parameters (absent: only DMBD applies).
    #[serde(default)]
    pub centralised: Option<Centralised>,
    /// How `--seed` draws random initial states / goals (absent: the world is deterministic).
    #[serde(default)]
    pub randomize: Option<Randomize>,
    /// Disturbances of execution (absent: none; the CLI's flags add to them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbances: Option<super::disturbance::Disturbances>,
    /// Planning attempts (≥ 1; absent: 1): while a plan fails validation and attempts are
    /// left, plan again from scratch with the next derived planner seed (random restarts);
    /// the report counts the attempts and the planning time covers all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attempts: Option<usize>,
    /// DMBD's algorithmic settings (absent: the `scale` profile; see [`crate::settings`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dmbd: Option<crate::settings::DmbdFile>,
    /// Closed loop: control steps the run may go on past `horizon` while a robot has not
    /// reached its goal (absent: 0, the run ends at T). Planning never uses it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_extension: Option<usize>,
    /// Arrive and stop (absent: robots may end moving): every robot must end at rest, and
    /// pursues it with a terminal speed term (see [`Arrive`]). `--no-arrive` removes it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrive: Option<Arrive>,
}

/// Arrive and stop (written `Arrive(...)`): the task ends with every robot at rest.
///
/// It stands for two things that [`super::build`] adds: a
/// `Speed(weight: weight, last: last)` term at the end of every robot's private costs (and
/// of the centralised team's `replace_terms`, when a world has them), and
/// `success.final_speed_tolerance = speed_tolerance`: the plan check, the execution in
/// rapier2d and the repair phase require every robot's final speed to be at most the
/// tolerance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arrive {
    /// Largest final speed that counts as at rest (m/s, > 0).
    pub speed_tolerance: Real,
    /// Weight of the terminal speed term `weight · Σ_t ‖v(t)‖²` (≥ 0; 0: the check only).
    pub weight: Real,
    /// The term's window: the last `last` steps (1 ..= horizon).
    pub last: usize,
}

/// Noise schedule parameters (SPEC §1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionParams {
    /// Schedule length M (≥ 2); the planner runs M − 1 denoising steps.
    pub steps: usize,
    /// First β of the linear schedule.
    pub beta0: Real,
    /// Last β of the linear schedule.
    pub beta_t: Real,
}

/// One robot of the team (written `Robot(...)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Robot")]
pub struct RobotFile {
    /// Unique name.
    pub name: String,
    /// Dynamics model and parameters.
    pub dynamics: Dynamics,
    /// Footprint.
    pub footprint: Footprint,
    /// Initial state, in the model's state layout (see README).
    pub start: Vec<Real>,
    /// Floor height for models without a z state.
    #[serde(default)]
    pub floor: Real,
    /// Goal `[x, y]` or `[x, y, z]`; a robot without a goal need not reach anything.
    #[serde(default)]
    pub goal: Option<Vec<Real>>,
    /// Goal heading θ_goal (rad; absent: any heading): what `GoalHeading` terms pull
    /// towards and, with `success.heading_tolerance`, what the success check tests. Needs a
    /// `goal`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_heading: Option<Real>,
    /// Cost terms of the robot's private objective.
    pub costs: Vec<Term>,
    /// Candidate samples per denoising step, S_k > 0.
    pub samples: usize,
    /// Softmax temperature λ_k > 0 (applied to the raw cost).
    pub temperature: Real,
}

/// The centralised team cost `C(Y)` that the joint-space baselines (MBD, CEM, MPPI, D4orm;
/// SPEC §3) minimise, and their parameters (written `Centralised(...)`):
///
/// `C(Y) = Σ_k C_k^own(Y_k) + collision_weight · s · Σ_t Σ_{i≠j ordered, same floor} pen(i, j)`
///
/// with `C_k^own` robot k's own terms without its `RobotCollision` term (or `replace_terms`
/// when given), `s = 1/N` when `pairs_divided_by_n`, else 1, and `pen` the robot–robot
/// penalty of the footprint pair with `collision_buffer` (circles
/// `relu((r_i + r_j + buffer)² − d²)`, rectangles 1 per overlapping step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Centralised {
    /// Joint samples per iteration, S_c > 0 (`Nsample_cent`).
    pub samples_central: usize,
    /// λ > 0 of MBD and D4orm, applied to the z-scored cost (`temp_sample`).
    pub temperature: Real,
    /// CEM elite fraction in (0, 1]; `floor(elite_frac · S_c)` must be ≥ 1.
    pub elite_frac: Real,
    /// MPPI noise standard deviation > 0.
    pub sigma_mppi: Real,
    /// MPPI temperature > 0 (on the cost scaled by its standard deviation).
    pub mppi_temperature: Real,
    /// D4orm outer deformation iterations ≥ 1 (`Niter`).
    pub outer_iterations: usize,
    /// Weight of the robot–robot pair term (≥ 0).
    pub collision_weight: Real,
    /// Extra clearance of circle pairs (m, ≥ 0): the threshold is `(r_i + r_j + buffer)²`.
    #[serde(default)]
    pub collision_buffer: Real,
    /// Divide the pair sum (over ordered pairs) by the team size N.
    #[serde(default)]
    pub pairs_divided_by_n: bool,
    /// When present, every robot's own terms are replaced by these in the team cost (no
    /// `RobotCollision` allowed here: the pair term above is the team's collision cost).
    #[serde(default)]
    pub replace_terms: Option<Vec<Term>>,
}

/// Success criteria checked on the final plan.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessCriteria {
    /// Every robot with a goal must end within this planar distance of it (m).
    pub goal_tolerance: Real,
    /// Robots with a 3-D goal must end with |z − g_z| below this (m).
    #[serde(default = "default_floor_tolerance")]
    pub floor_tolerance: Real,
    /// Robots whose goal has a heading (`goal_heading`) must end with
    /// |wrap(θ − θ_goal)| ≤ this (rad, > 0); absent: headings are not checked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_tolerance: Option<Real>,
    /// Every robot must end with a speed of at most this (m/s, > 0): the model's speed
    /// state at step T, of the plan and of the executed plant.
    /// Absent: final speeds are reported, not checked. The world's `arrive` sets it (and
    /// adds the term that pursues it); a world may not give both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_speed_tolerance: Option<Real>,
}

impl SuccessCriteria {
    /// Whether a robot whose final speed is `speed` (m/s) ends at rest under
    /// `final_speed_tolerance` (`None`: final speeds are not checked). A speed that is not a
    /// number is not at rest.
    pub fn at_rest(&self, speed: Real) -> Option<bool> {
        self.final_speed_tolerance.map(|tol| speed <= tol)
    }
}

fn default_floor_tolerance() -> Real {
    0.01
}

/// How a seed turns into initial states and goals. Both samplers reproduce the reference
/// generators' streams exactly (SPEC §10–11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Randomize {
    /// JAX threefry uniform scalars: `keys = split(PRNGKey(seed), n)`, draw `i` from key `i`.
    /// With `redraw`, the key is carried: `(key, k_1..k_n) = split(key, n + 1)` until the
    /// drawn configuration is free of collisions.
    JaxUniform {
        /// The draws, in key order.
        draws: Vec<Draw>,
        /// Redraw until collision-free, if present.
        #[serde(default)]
        redraw: Option<Redraw>,
    },
    /// numpy `default_rng(seed)` scatter of every robot's start (in order, with rejection),
    /// then, from a fresh generator with the same seed, every robot's goal `(x, y)`.
    NumpyScatter {
        /// Start placement.
        starts: ScatterStarts,
        /// Goal placement (the goal's z stays as written in the robot's `goal`).
        goals: ScatterGoals,
    },
}

/// One uniform draw of one scalar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Draw {
    /// Robot name.
    pub robot: String,
    /// Which value is drawn.
    pub field: DrawField,
    /// Lower bound.
    pub low: Real,
    /// Upper bound (exclusive).
    pub high: Real,
}

/// A scalar a [`Draw`] can set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DrawField {
    /// Start x.
    StartX,
    /// Start y.
    StartY,
    /// Start heading.
    StartTheta,
    /// Goal x.
    GoalX,
    /// Goal y.
    GoalY,
}

/// Redraw rule: the configuration at t = 0 must have no robot–robot overlap and no
/// obstacle contact with every rectangle lengthened by `length_margin`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Redraw {
    /// Extra length added to each rectangle footprint for the test (m).
    pub length_margin: Real,
    /// Give up after this many draws.
    pub attempts: usize,
}

/// Start scatter with rejection (per robot, in order; each attempt draws x, y, θ). With
/// `h` half the robot's length, a candidate is rejected when it is not strictly inside
/// the x/y ranges shrunk by `h`, lies in an elevator zone grown by `h`, is closer than
/// `radius + h` to an obstacle, or closer than `ℓ_i + ℓ_j` to an earlier robot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScatterStarts {
    /// x range.
    pub x: (Real, Real),
    /// y range.
    pub y: (Real, Real),
    /// Heading range.
    pub theta: (Real, Real),
    /// Attempts per robot before giving up.
    pub attempts: usize,
}

/// Goal scatter with rejection (per robot, in order; each attempt draws x, y): rejected
/// when closer than `zone_clearance` to an elevator zone, closer than `spacing` to an
/// accepted goal, or closer than `obstacle_clearance` to an obstacle's (x, y).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScatterGoals {
    /// x range.
    pub x: (Real, Real),
    /// y range.
    pub y: (Real, Real),
    /// Minimum distance to every elevator zone (m).
    pub zone_clearance: Real,
    /// Minimum distance between goals (m).
    pub spacing: Real,
    /// Minimum distance to every obstacle centre (m).
    pub obstacle_clearance: Real,
    /// Attempts per goal before giving up.
    pub attempts: usize,
}
