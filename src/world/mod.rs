//! Worlds: the RON schema ([`schema`]) and its writer ([`to_ron`]), loading with validation
//! into an immutable [`Scenario`], seeded initial conditions ([`sampler`], reproducing the
//! reference's random streams via [`reference_rng`]) and generators for the paper's families
//! ([`families`]).
//!
//! A [`Scenario`] is valid by construction: every number is finite, dimensions match the
//! dynamics, goals are reachable floors, and names are unique. Errors name the file, the
//! line and column where the parser knows them, and the field.

mod arrive;
pub mod disturbance;
pub mod families;
pub mod lint;
pub mod locate;
pub mod moving;
mod overrides;
pub mod reference_rng;
pub mod sampler;
pub mod schema;
pub mod sweep;
mod writer;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::cost::{Goal3, Term};
use crate::dynamics::{Dynamics, MAX_STATE, State};
use crate::geometry::{Footprint, Obstacle, Zone};
use crate::math::Real;
use overrides::overridden;
pub use overrides::{Overrides, apply_overrides};
pub use schema::{
    Arrive, Centralised, DiffusionParams, Randomize, RobotFile, SuccessCriteria, WorldFile,
};
pub use writer::to_ron;

/// Largest candidate buffer a world may ask for (all robots together), in bytes.
pub const MAX_CANDIDATE_BYTES: u128 = 8 << 30;

/// Largest planning state a world may ask for, in bytes: [`PlanBytes::total`] (candidates
/// with their per-candidate records, the broadcast tracks, the per-step statistics). It
/// holds whatever memory the machine has; the budget (`--budget-mb`, [`crate::memory`])
/// decides what fits this one.
pub const MAX_PLAN_BYTES: u128 = 5 << 30;

/// Most denoising steps (`diffusion.steps`, `--steps`): far above any schedule in use
/// (the reference's longest is 500), low enough that the per-step records stay small.
pub const MAX_STEPS: usize = 100_000;

/// Longest horizon (`horizon`, `--horizon`) in control steps.
pub const MAX_HORIZON: usize = 1_000_000;

/// Most planning attempts (`attempts`, `--attempts`).
pub const MAX_ATTEMPTS: usize = 1_000;

/// Bytes per centralised joint sample the baselines keep (cost, score, weight, order).
const CENTRAL_SAMPLE_BYTES: u128 = 16;

/// DMBD's planning state, part by part (bytes): what [`MAX_PLAN_BYTES`] bounds and the
/// planner's share of [`crate::memory::estimate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlanBytes {
    /// Per robot the candidate buffer `S_k·T·m_k·4` plus a quarter for chunk rounding and
    /// the kernels' per-group buffers, and 16 bytes per candidate (cost, weight, order):
    /// `Σ_k S_k·T·m_k·5 + S_k·16`.
    pub candidates: u128,
    /// The broadcast tracks: placed footprints, 64 bytes a pose, with the grid broad phase
    /// and, for teams up to 64, its flat centre table (`N·T·80`).
    pub tracks: u128,
    /// One 64-byte statistics record per robot and denoising step (`N·M·64`).
    pub statistics: u128,
}

impl PlanBytes {
    /// For `robots` (samples S_k, control size m_k) over horizon T and M denoising steps.
    pub fn new(robots: &[(usize, usize)], horizon: usize, steps: usize) -> Self {
        let (t, m, n) = (horizon as u128, steps as u128, robots.len() as u128);
        PlanBytes {
            candidates: robots
                .iter()
                .map(|&(s, dim)| s as u128 * (t * dim as u128 * 5 + 16))
                .sum(),
            tracks: n * t * 80,
            statistics: n * m * 64,
        }
    }

    /// All parts.
    pub fn total(&self) -> u128 {
        self.candidates + self.tracks + self.statistics
    }
}

/// Why a world could not be loaded.
#[derive(Debug, Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("{file}: cannot read world file: {error}")]
    Io {
        /// The path.
        file: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// No file of that name, nor a shipped world of that name.
    #[error(
        "world `{arg}` not found; looked for {}. `dmbd worlds` lists the shipped worlds",
        searched.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    NotFound {
        /// The world argument as given.
        arg: String,
        /// Every place searched, in order.
        searched: Vec<PathBuf>,
    },
    /// The RON text is malformed or has unknown / missing / mistyped fields.
    #[error("{file}:{line}:{col}: {message}")]
    Parse {
        /// The path.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// The parser's message (it names the field).
        message: String,
    },
    /// A value is impossible, at its place in the file ([`locate`]).
    #[error("{file}:{line}:{col}: {field}: {message}")]
    InvalidAt {
        /// The path.
        file: String,
        /// 1-based line of the field (of the deepest part of its path the file writes).
        line: usize,
        /// 1-based column.
        col: usize,
        /// Dotted path of the field, e.g. `robots[1].samples`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A value is impossible (where the text of the file is not at hand, e.g. a generated
    /// world).
    #[error("{file}: {field}: {message}")]
    Invalid {
        /// The path.
        file: String,
        /// Dotted path of the field, e.g. `robots[1].samples`.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// One robot of a valid scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// Unique name.
    pub name: String,
    /// Dynamics model.
    pub dynamics: Dynamics,
    /// Footprint.
    pub footprint: Footprint,
    /// Initial state (zero-padded).
    pub start: State,
    /// Floor height for models without z.
    pub floor: Real,
    /// Goal `(x, y, z)`; z is the start floor when the file gave `[x, y]`.
    pub goal: Option<Goal3>,
    /// Whether the goal has a z the success check must meet.
    pub goal_has_floor: bool,
    /// Goal heading (rad), when the goal has one.
    pub goal_heading: Option<Real>,
    /// Private cost terms.
    pub costs: Vec<Term>,
    /// Samples per denoising step.
    pub samples: usize,
    /// Softmax temperature.
    pub temperature: Real,
}

impl RobotSpec {
    /// Initial floor height.
    pub fn start_z(&self) -> Real {
        self.dynamics.pose(&self.start, self.floor).z
    }
}

/// A loaded, validated world with its initial conditions for one seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name from the file.
    pub name: String,
    /// Where it came from.
    pub source: PathBuf,
    /// Integration step (s).
    pub dt: Real,
    /// Horizon T.
    pub horizon: usize,
    /// Diffusion schedule.
    pub diffusion: DiffusionParams,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Obstacles that move along announced paths ([`moving`]).
    pub moving_obstacles: Vec<moving::MovingObstacle>,
    /// Elevator zones.
    pub elevators: Vec<Zone>,
    /// The team.
    pub robots: Vec<RobotSpec>,
    /// Success criteria.
    pub success: SuccessCriteria,
    /// The centralised team cost and baseline parameters (None: only DMBD applies).
    pub centralised: Option<Centralised>,
    /// The seed the initial conditions were drawn with (also the planner seed).
    pub seed: u64,
    /// Whether the initial conditions depend on the seed.
    pub randomized: bool,
    /// Disturbances of execution (none unless the world file has a section).
    pub disturbances: disturbance::Disturbances,
    /// Planning attempts (≥ 1): random restarts while the plan fails validation.
    pub attempts: usize,
    /// DMBD's algorithmic settings (the world's `dmbd` block over the default profile,
    /// then the `--dmbd` flag).
    pub settings: crate::settings::DmbdSettings,
    /// Closed loop: steps the run may go on past T while a robot is off its goal.
    pub horizon_extension: usize,
}

/// Resolve a world argument: an existing path, else `worlds/NAME` (with `.ron` added when
/// missing) relative to the working directory or the crate root.
pub fn resolve(arg: &str) -> PathBuf {
    search_paths(arg)
        .into_iter()
        .find(|c| c.exists())
        .unwrap_or_else(|| PathBuf::from(arg))
}

/// The directories searched for shipped worlds by name: `worlds/` in the working directory,
/// then the crate's own `worlds/`.
pub fn world_dirs() -> [PathBuf; 2] {
    [
        PathBuf::from("worlds"),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds"),
    ]
}

/// Where [`resolve`] looks for a world argument, in order: the path itself, then
/// `NAME.ron` (`.ron` added when missing) in each of [`world_dirs`].
pub fn search_paths(arg: &str) -> Vec<PathBuf> {
    let name = if arg.ends_with(".ron") {
        arg.to_string()
    } else {
        format!("{arg}.ron")
    };
    let mut v = vec![PathBuf::from(arg)];
    // a path with a directory part names a file, not a shipped world
    if Path::new(arg).components().count() == 1 {
        v.extend(world_dirs().iter().map(|d| d.join(&name)));
    }
    v
}

/// Parse RON text into a [`WorldFile`]; `file` names the source in errors.
pub fn parse(text: &str, file: &str) -> Result<WorldFile, WorldError> {
    ron_opts()
        .from_str(text)
        .map_err(|e: ron::error::SpannedError| WorldError::Parse {
            file: file.to_string(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: format!(
                "{}{}",
                e.code,
                positional_hint(text, e.span.start.line, e.span.start.col)
            ),
        })
}

/// A hint when the error sits in a tuple of bare numbers (`(1.0, 2.0, 0.5)`): the world
/// format has named fields only, which RON's own message does not say.
fn positional_hint(text: &str, line: usize, col: usize) -> &'static str {
    let Some(l) = text.lines().nth(line.saturating_sub(1)) else {
        return "";
    };
    // the text from the last '(' at or before the error to the error itself
    let upto: String = l.chars().take(col).collect();
    let Some(open) = upto.rfind('(') else {
        return "";
    };
    let inner = upto[open + 1..].trim_start();
    if inner.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '.') {
        " (every struct has named fields, e.g. `Obstacle(x: 1.0, y: 2.0, radius: 0.5)`, \
         not `(1.0, 2.0, 0.5)`; docs/world_format.md lists them)"
    } else {
        ""
    }
}

fn ron_opts() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// The text of the world file `path`; a missing file names every place [`resolve`] looks.
pub fn read_text(path: &Path) -> Result<String, WorldError> {
    let file = path.display().to_string();
    std::fs::read_to_string(path).map_err(|error| {
        if error.kind() == std::io::ErrorKind::NotFound {
            WorldError::NotFound {
                searched: search_paths(&file),
                arg: file,
            }
        } else {
            WorldError::Io { file, error }
        }
    })
}

/// Load a world file from disk for `seed`, applying overrides, and validate it.
pub fn load(path: &Path, seed: u64, overrides: &Overrides) -> Result<Scenario, WorldError> {
    let file = path.display().to_string();
    let text = read_text(path)?;
    let mut world = parse(&text, &file)?;
    apply_overrides(&mut world, overrides);
    build(world, path, seed).map_err(|e| match &e {
        // a value the command line set is not the file's: no file position for it
        WorldError::Invalid { field, .. } if overridden(field, overrides) => e,
        _ => e.located(&text),
    })
}

impl WorldError {
    /// An [`WorldError::Invalid`] of the world whose RON text is `text`, at the line and
    /// column of its field ([`locate`]); every other error as it is.
    pub fn located(self, text: &str) -> WorldError {
        match self {
            WorldError::Invalid {
                file,
                field,
                message,
            } => match locate::locate(text, &field) {
                Some((line, col)) => WorldError::InvalidAt {
                    file,
                    line,
                    col,
                    field,
                    message,
                },
                None => WorldError::Invalid {
                    file,
                    field,
                    message,
                },
            },
            e => e,
        }
    }
}

/// Largest `RobotCollision.swept` the `--swept` override accepts.
pub const MAX_SWEPT: usize = crate::settings::MAX_SWEPT;

/// Set `swept` (collision checks between control steps) on every robot's
/// `RobotCollision` and `ObstacleClearance` terms; other terms are left alone.
pub fn set_swept(sc: &mut Scenario, k: usize) -> Result<(), WorldError> {
    if k > MAX_SWEPT {
        return Err(WorldError::Invalid {
            file: sc.source.display().to_string(),
            field: "--swept".into(),
            message: format!(
                "{k} intermediate checks per step is more than the {MAX_SWEPT} allowed"
            ),
        });
    }
    for r in &mut sc.robots {
        for t in &mut r.costs {
            if let crate::cost::Term::RobotCollision { swept, .. }
            | crate::cost::Term::ObstacleClearance { swept, .. } = t
            {
                *swept = k;
            }
        }
    }
    Ok(())
}

/// Validate a parsed world and draw its initial conditions for `seed`.
pub fn build(world: WorldFile, path: &Path, seed: u64) -> Result<Scenario, WorldError> {
    let file = path.display().to_string();
    let bad = |field: &str, message: String| WorldError::Invalid {
        file: file.clone(),
        field: field.to_string(),
        message,
    };
    let finite_pos = |field: &str, v: Real| -> Result<(), WorldError> {
        if !v.is_finite() || v <= 0.0 {
            return Err(bad(field, format!("must be a finite number > 0, got {v}")));
        }
        Ok(())
    };
    let finite = |field: &str, v: Real| -> Result<(), WorldError> {
        if !v.is_finite() {
            return Err(bad(field, format!("must be finite, got {v}")));
        }
        Ok(())
    };
    finite_pos("dt", world.dt)?;
    if world.horizon == 0 || world.horizon > MAX_HORIZON {
        return Err(bad(
            "horizon",
            format!("must be in 1..={MAX_HORIZON}, got {}", world.horizon),
        ));
    }
    if world.diffusion.steps > MAX_STEPS {
        return Err(bad(
            "diffusion.steps",
            format!("must be at most {MAX_STEPS}, got {}", world.diffusion.steps),
        ));
    }
    if let Some(a) = world.attempts
        && a > MAX_ATTEMPTS
    {
        return Err(bad(
            "attempts",
            format!("must be at most {MAX_ATTEMPTS}, got {a}"),
        ));
    }
    if world.diffusion.steps < 2 {
        return Err(bad(
            "diffusion.steps",
            format!(
                "must be ≥ 2 (M − 1 denoising steps), got {}",
                world.diffusion.steps
            ),
        ));
    }
    finite_pos("diffusion.beta0", world.diffusion.beta0)?;
    finite_pos("diffusion.beta_t", world.diffusion.beta_t)?;
    if world.diffusion.beta0 >= 1.0 || world.diffusion.beta_t >= 1.0 {
        return Err(bad("diffusion", "beta0 and beta_t must be < 1".into()));
    }
    finite_pos("success.goal_tolerance", world.success.goal_tolerance)?;
    finite_pos("success.floor_tolerance", world.success.floor_tolerance)?;
    if let Some(h) = world.success.heading_tolerance {
        finite_pos("success.heading_tolerance", h)?;
    }
    arrive::check(&world).map_err(|(field, m)| bad(field, m))?;
    let world = arrive::expand(world);
    for (i, o) in world.obstacles.iter().enumerate() {
        finite(&format!("obstacles[{i}].x"), o.x)?;
        finite(&format!("obstacles[{i}].y"), o.y)?;
        finite(&format!("obstacles[{i}].z"), o.z)?;
        finite_pos(&format!("obstacles[{i}].radius"), o.radius)?;
    }
    for (i, m) in world.moving_obstacles.iter().enumerate() {
        m.check()
            .map_err(|(f, msg)| bad(&format!("moving_obstacles[{i}].{f}"), msg))?;
        let taken = world.robots.iter().any(|r| r.name == m.name)
            || world.moving_obstacles[..i].iter().any(|o| o.name == m.name);
        if taken {
            return Err(bad(
                &format!("moving_obstacles[{i}].name"),
                format!(
                    "{:?} is already the name of a robot or moving obstacle",
                    m.name
                ),
            ));
        }
    }
    for (i, z) in world.elevators.iter().enumerate() {
        for (n, v) in [
            ("x_min", z.x_min),
            ("x_max", z.x_max),
            ("y_min", z.y_min),
            ("y_max", z.y_max),
        ] {
            finite(&format!("elevators[{i}].{n}"), v)?;
        }
        if z.x_min > z.x_max || z.y_min > z.y_max {
            return Err(bad(
                &format!("elevators[{i}]"),
                "min must not exceed max".into(),
            ));
        }
    }
    if world.robots.is_empty() {
        return Err(bad("robots", "a world needs at least one robot".into()));
    }
    let mut robots = Vec::with_capacity(world.robots.len());
    for (i, r) in world.robots.iter().enumerate() {
        let f = |n: &str| format!("robots[{i}].{n}");
        if r.name.is_empty() {
            return Err(bad(&f("name"), "must not be empty".into()));
        }
        if world.robots[..i].iter().any(|o| o.name == r.name) {
            return Err(bad(
                &f("name"),
                format!("duplicate robot name {:?}", r.name),
            ));
        }
        for (n, v) in r.dynamics.parameters() {
            finite_pos(&f(&format!("dynamics.{n}")), v)?;
        }
        match r.footprint {
            Footprint::Circle { radius } => finite_pos(&f("footprint.radius"), radius)?,
            Footprint::Rect {
                length,
                width,
                rear,
                height,
            } => {
                finite_pos(&f("footprint.length"), length)?;
                finite_pos(&f("footprint.width"), width)?;
                if !(0.0..=1.0).contains(&rear) {
                    return Err(bad(
                        &f("footprint.rear"),
                        format!("must be in [0, 1], got {rear}"),
                    ));
                }
                if !height.is_finite() || height < 0.0 {
                    return Err(bad(
                        &f("footprint.height"),
                        format!("must be ≥ 0, got {height}"),
                    ));
                }
            }
        }
        let n = r.dynamics.state_dim();
        if r.start.len() != n {
            return Err(bad(
                &f("start"),
                format!(
                    "{} has {n} state entries ({}), got {}",
                    r.dynamics.kind(),
                    r.dynamics.state_names().join(", "),
                    r.start.len()
                ),
            ));
        }
        for (k, v) in r.start.iter().enumerate() {
            finite(&f(&format!("start[{k}]")), *v)?;
        }
        finite(&f("floor"), r.floor)?;
        let mut start = [0.0; MAX_STATE];
        start[..n].copy_from_slice(&r.start);
        if r.samples == 0 {
            return Err(bad(&f("samples"), "must be > 0".into()));
        }
        finite_pos(&f("temperature"), r.temperature)?;
        for (k, t) in r.costs.iter().enumerate() {
            for (name, v) in t.numbers() {
                let field = f(&format!("costs[{k}].{}.{name}", t.kind()));
                finite(&field, v)?;
                let is_weight = name == "weight"
                    || name == "body"
                    || name.starts_with("per_robot.")
                    || name.starts_with("axes[");
                if is_weight && v < 0.0 {
                    return Err(bad(
                        &field,
                        format!(
                            "must be ≥ 0 (a negative weight rewards what the term penalises), got {v}"
                        ),
                    ));
                }
            }
            if let Term::RobotCollision { swept, .. } | Term::ObstacleClearance { swept, .. } = t
                && *swept > MAX_SWEPT
            {
                return Err(bad(
                    &f(&format!("costs[{k}].{}.swept", t.kind())),
                    format!(
                        "{swept} intermediate checks per step is more than the {MAX_SWEPT} allowed"
                    ),
                ));
            }
            if let Some(last) = t.last()
                && (last == 0 || last > world.horizon)
            {
                return Err(bad(
                    &f(&format!("costs[{k}].{}.last", t.kind())),
                    format!("must be in 1..={} (the horizon), got {last}", world.horizon),
                ));
            }
            if let Term::RobotCollision { per_robot, .. } = t {
                for name in per_robot.keys() {
                    if !world.robots.iter().any(|o| &o.name == name)
                        && !world.moving_obstacles.iter().any(|m| &m.name == name)
                    {
                        return Err(bad(
                            &f(&format!("costs[{k}].RobotCollision.per_robot")),
                            format!("no robot or moving obstacle named {name:?}"),
                        ));
                    }
                }
            }
            if t.needs_goal_heading() && r.goal_heading.is_none() {
                return Err(bad(
                    &f(&format!("costs[{k}]")),
                    format!("{} needs the robot to have a goal_heading", t.kind()),
                ));
            }
            if t.needs_goal() && r.goal.is_none() {
                return Err(bad(
                    &f(&format!("costs[{k}]")),
                    format!("{} needs the robot to have a goal", t.kind()),
                ));
            }
        }
        let spec_floor = if matches!(r.dynamics, Dynamics::ElevatorBicycle { .. }) {
            0.0
        } else {
            r.floor
        };
        let start_z = r.dynamics.pose(&start, spec_floor).z;
        let (goal, goal_has_floor) = match &r.goal {
            None => (None, false),
            Some(g) => {
                if g.len() != 2 && g.len() != 3 {
                    return Err(bad(
                        &f("goal"),
                        format!("must be [x, y] or [x, y, z], got {} entries", g.len()),
                    ));
                }
                for (k, v) in g.iter().enumerate() {
                    finite(&f(&format!("goal[{k}]")), *v)?;
                }
                let gz = if g.len() == 3 { g[2] } else { start_z };
                (Some([g[0], g[1], gz]), g.len() == 3)
            }
        };
        if let Some(h) = r.goal_heading {
            finite(&f("goal_heading"), h)?;
            if r.goal.is_none() {
                return Err(bad(
                    &f("goal_heading"),
                    "a goal heading needs a goal".into(),
                ));
            }
        }
        if let Some(g) = goal {
            check_reachable_floor(
                &r.dynamics,
                start_z,
                g[2],
                &world.elevators,
                world.success.floor_tolerance,
            )
            .map_err(|m| bad(&f("goal"), m))?;
        }
        robots.push(RobotSpec {
            name: r.name.clone(),
            dynamics: r.dynamics,
            footprint: r.footprint,
            start,
            floor: spec_floor,
            goal,
            goal_has_floor,
            goal_heading: r.goal_heading,
            costs: r.costs.clone(),
            samples: r.samples,
            temperature: r.temperature,
        });
    }
    if let Some(c) = &world.centralised {
        check_centralised(c, &world, &bad)?;
    }
    // the CPU backend keeps S_k · T · m_k candidate floats per robot; refuse sizes that
    // cannot fit instead of aborting on allocation
    let floats: u128 = robots
        .iter()
        .map(|r| r.samples as u128 * world.horizon as u128 * r.dynamics.control_dim() as u128)
        .sum();
    if world.attempts == Some(0) {
        return Err(bad("attempts", "must be at least 1".to_string()));
    }
    if floats * 4 > MAX_CANDIDATE_BYTES {
        return Err(bad(
            "robots[].samples × horizon",
            format!(
                "the candidates need {:.1} GiB (Σ samples × horizon × control size × 4 bytes), more than the {} GiB limit",
                (floats * 4) as f64 / (1u64 << 30) as f64,
                MAX_CANDIDATE_BYTES >> 30
            ),
        ));
    }
    let sizes: Vec<(usize, usize)> = robots
        .iter()
        .map(|r| (r.samples, r.dynamics.control_dim()))
        .collect();
    let need = PlanBytes::new(&sizes, world.horizon, world.diffusion.steps).total();
    if need > MAX_PLAN_BYTES {
        return Err(bad(
            "horizon × robots[].samples × diffusion.steps",
            format!(
                "planning needs about {:.1} GiB (candidates, broadcast tracks and per-step records), more than the {} GiB limit",
                need as f64 / (1u64 << 30) as f64,
                MAX_PLAN_BYTES >> 30
            ),
        ));
    }
    if let Some(e) = world.horizon_extension
        && world.horizon.saturating_add(e) > MAX_HORIZON
    {
        return Err(bad(
            "horizon_extension",
            format!(
                "horizon + horizon_extension must be at most {MAX_HORIZON}, got {} + {e}",
                world.horizon
            ),
        ));
    }
    let mut settings = crate::settings::DmbdSettings::default();
    if let Some(d) = &world.dmbd {
        settings.apply(d);
    }
    settings
        .validate()
        .map_err(|(field, m)| bad(&format!("dmbd.{field}"), m))?;
    let mut scenario = Scenario {
        name: world.name.clone(),
        source: path.to_path_buf(),
        dt: world.dt,
        horizon: world.horizon,
        diffusion: world.diffusion,
        obstacles: world.obstacles.clone(),
        moving_obstacles: world.moving_obstacles.clone(),
        elevators: world.elevators.clone(),
        robots,
        success: world.success,
        centralised: world.centralised.clone(),
        seed,
        randomized: world.randomize.is_some(),
        disturbances: world.disturbances.clone().unwrap_or_default(),
        attempts: world.attempts.unwrap_or(1),
        settings,
        horizon_extension: world.horizon_extension.unwrap_or(0),
    };
    if let Some(rz) = &world.randomize {
        sampler::apply(rz, seed, &mut scenario)
            .map_err(|e| bad(&format!("randomize.{}", e.field), e.message))?;
    }
    scenario
        .disturbances
        .validate(&scenario)
        .map_err(|e| bad("disturbances", e.to_string()))?;
    Ok(scenario)
}

/// Validate the `centralised` section of a world.
fn check_centralised(
    c: &Centralised,
    world: &WorldFile,
    bad: &dyn Fn(&str, String) -> WorldError,
) -> Result<(), WorldError> {
    let f = |n: &str| format!("centralised.{n}");
    if let Err(m) = central_samples_ok(c.samples_central) {
        return Err(bad(&f("samples_central"), m));
    }
    for (n, v) in [
        ("temperature", c.temperature),
        ("sigma_mppi", c.sigma_mppi),
        ("mppi_temperature", c.mppi_temperature),
    ] {
        if !v.is_finite() || v <= 0.0 {
            return Err(bad(&f(n), format!("must be a finite number > 0, got {v}")));
        }
    }
    if !c.elite_frac.is_finite() || c.elite_frac <= 0.0 || c.elite_frac > 1.0 {
        return Err(bad(
            &f("elite_frac"),
            format!("must be in (0, 1], got {}", c.elite_frac),
        ));
    }
    if elite_count(c) == 0 {
        return Err(bad(
            &f("elite_frac"),
            format!(
                "floor(elite_frac · samples_central) = floor({} · {}) is 0: CEM needs at least one elite",
                c.elite_frac, c.samples_central
            ),
        ));
    }
    if c.outer_iterations == 0 {
        return Err(bad(&f("outer_iterations"), "must be ≥ 1".into()));
    }
    for (n, v) in [
        ("collision_weight", c.collision_weight),
        ("collision_buffer", c.collision_buffer),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(bad(&f(n), format!("must be a finite number ≥ 0, got {v}")));
        }
    }
    for (k, t) in c.replace_terms.iter().flatten().enumerate() {
        let field = f(&format!("replace_terms[{k}].{}", t.kind()));
        for (name, v) in t.numbers() {
            if !v.is_finite() {
                return Err(bad(
                    &format!("{field}.{name}"),
                    format!("must be finite, got {v}"),
                ));
            }
        }
        if let Some(last) = t.last()
            && (last == 0 || last > world.horizon)
        {
            return Err(bad(
                &format!("{field}.last"),
                format!("must be in 1..={} (the horizon), got {last}", world.horizon),
            ));
        }
        if matches!(t, Term::RobotCollision { .. }) {
            return Err(bad(
                &field,
                "not allowed here: the team's collision cost is collision_weight".into(),
            ));
        }
        if t.needs_goal()
            && let Some((i, r)) = world
                .robots
                .iter()
                .enumerate()
                .find(|(_, r)| r.goal.is_none())
        {
            return Err(bad(
                &field,
                format!(
                    "{} needs every robot to have a goal; robots[{i}] ({:?}) has none",
                    t.kind(),
                    r.name
                ),
            ));
        }
    }
    Ok(())
}

/// CEM's elite count `floor(elite_frac · samples_central)` (SPEC §3.2). `elite_frac` is
/// stored in f32 (0.02 becomes 0.0199999995…), so a product within 1e-4 (relative) of an
/// integer counts as that integer, like the reference's f64 product `0.02 · 1000 = 20`.
pub fn elite_count(c: &Centralised) -> usize {
    let x = c.elite_frac as f64 * c.samples_central as f64;
    let r = x.round();
    if (x - r).abs() <= 1e-4 * r.max(1.0) {
        r as usize
    } else {
        x.floor() as usize
    }
}

impl Scenario {
    /// The most denoising steps DMBD may run on this world: the schedule's M − 1 reverse
    /// steps plus the repair phase's budget (`rounds` × the longest round).
    pub fn max_denoising_steps(&self) -> usize {
        self.settings
            .repair
            .max_run_steps(self.diffusion.steps.saturating_sub(1))
    }

    /// Override the centralised sample count S_c (for tests and quick experiments; the
    /// world's `--samples` override changes only DMBD's per-robot samples). Fails when the
    /// world has no `centralised` section, `n` is 0, or CEM would get no elite.
    pub fn set_samples_central(&mut self, n: usize) -> Result<(), WorldError> {
        let file = self.source.display().to_string();
        let bad = |message: String| WorldError::Invalid {
            file: file.clone(),
            field: "centralised.samples_central".into(),
            message,
        };
        let Some(c) = self.centralised.as_mut() else {
            return Err(bad("the world has no centralised section".into()));
        };
        central_samples_ok(n).map_err(bad)?;
        let old = c.samples_central;
        c.samples_central = n;
        if elite_count(c) == 0 {
            c.samples_central = old;
            return Err(bad(format!(
                "{n} samples give CEM no elite (elite_frac {})",
                c.elite_frac
            )));
        }
        Ok(())
    }
}

/// S_c is at least 1 and its per-sample records fit [`MAX_CANDIDATE_BYTES`].
fn central_samples_ok(n: usize) -> Result<(), String> {
    if n == 0 {
        return Err("must be > 0".into());
    }
    let bytes = n as u128 * CENTRAL_SAMPLE_BYTES;
    if bytes > MAX_CANDIDATE_BYTES {
        return Err(format!(
            "{n} joint samples need {:.1} GiB of per-sample records ({CENTRAL_SAMPLE_BYTES} bytes each), more than the {} GiB limit",
            bytes as f64 / (1u64 << 30) as f64,
            MAX_CANDIDATE_BYTES >> 30
        ));
    }
    Ok(())
}

/// Whether a robot can end on floor `gz` starting from `start_z`.
fn check_reachable_floor(
    dynamics: &Dynamics,
    start_z: Real,
    gz: Real,
    zones: &[Zone],
    tol: Real,
) -> Result<(), String> {
    if (gz - start_z).abs() < tol {
        return Ok(());
    }
    match *dynamics {
        Dynamics::ElevatorBicycle { top, .. } => {
            if gz < start_z {
                return Err(format!(
                    "goal floor z = {gz} is below the start floor z = {start_z}: elevators only go up"
                ));
            }
            if zones.is_empty() {
                return Err(format!(
                    "goal floor z = {gz} differs from the start floor z = {start_z} and the world has no elevators"
                ));
            }
            if gz > top + tol {
                return Err(format!(
                    "goal floor z = {gz} is above the elevator top z = {top}"
                ));
            }
            // z saturates at the top floor; anything between floors is not a floor.
            if (gz - top).abs() < tol {
                return Ok(());
            }
            Err(format!(
                "goal floor z = {gz} is neither the start floor ({start_z}) nor the top floor ({top})"
            ))
        }
        _ => Err(format!(
            "goal floor z = {gz} differs from the robot's floor z = {start_z}, and {} robots cannot change floors",
            dynamics.kind()
        )),
    }
}
