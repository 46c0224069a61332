//! Planners and the one loop that runs them.
//!
//! A [`Planner`] implements one iteration ([`Planner::step`]); [`run`] owns the loop, the
//! wall clock (from the call until the final controls exist), work counts and the
//! [`StopReason`].

/// The [`Planner`] methods every centralised baseline answers from its [`joint::Core`]
/// field `core`: work counts, per-iteration statistics (the team's best sample cost in every
/// robot's entry), threads and backend.
macro_rules! core_accessors {
    () => {
        fn counts(&self) -> $crate::problem::WorkCounts {
            self.core.counts
        }

        fn stats(&self) -> Vec<Vec<$crate::backend::RobotStepStats>> {
            self.core.stats.clone()
        }

        fn threads(&self) -> usize {
            self.core.sampler.threads()
        }

        fn backend(&self) -> &'static str {
            self.core.backend
        }
    };
}

pub mod cem;
pub mod d4orm;
pub mod dmbd;
pub mod joint;
pub mod mbd;
pub mod mppi;

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;
use thiserror::Error;

use crate::backend::{Backend, RobotStepStats};
use crate::math::Real;
use crate::problem::WorkCounts;
use crate::world::Scenario;

/// The planners a run can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// Distributed Model-Based Diffusion (SPEC §2).
    Dmbd,
    /// Centralised Model-Based Diffusion (SPEC §3.1).
    Mbd,
    /// Cross-entropy method (SPEC §3.2).
    Cem,
    /// Model-predictive path integral (SPEC §3.3).
    Mppi,
    /// D4orm, iterated deformation MBD (SPEC §3.4).
    D4orm,
}

impl PlannerKind {
    /// All planners.
    pub const ALL: [PlannerKind; 5] = [
        PlannerKind::Dmbd,
        PlannerKind::Mbd,
        PlannerKind::Cem,
        PlannerKind::Mppi,
        PlannerKind::D4orm,
    ];

    /// Lower-case name (as on the command line).
    pub fn name(&self) -> &'static str {
        match self {
            PlannerKind::Dmbd => "dmbd",
            PlannerKind::Mbd => "mbd",
            PlannerKind::Cem => "cem",
            PlannerKind::Mppi => "mppi",
            PlannerKind::D4orm => "d4orm",
        }
    }
}

/// Why a planner cannot be built for a world.
#[derive(Debug, Error)]
pub enum PlannerError {
    /// The GPU could not take or finish the plan.
    #[error("planner {planner} on the GPU: {why}")]
    Device {
        /// Planner name.
        planner: &'static str,
        /// What went wrong.
        why: String,
    },
    /// The planner needs something the world does not define.
    #[error("planner {planner} does not apply to world {world}: {why}")]
    NotApplicable {
        /// Planner name.
        planner: &'static str,
        /// World name.
        world: String,
        /// What is missing.
        why: String,
    },
}

/// Build a planner of `kind` for `scenario`, seeded with `seed`.
pub fn build(
    kind: PlannerKind,
    scenario: &Scenario,
    backend: Arc<dyn Backend>,
    seed: u64,
) -> Result<Box<dyn Planner>, PlannerError> {
    build_with_history(kind, scenario, backend, seed, 0)
}

/// [`build`], keeping every robot's controls every `history_every` denoising steps
/// (0: never; DMBD only — the baselines keep no history).
pub fn build_with_history(
    kind: PlannerKind,
    scenario: &Scenario,
    backend: Arc<dyn Backend>,
    seed: u64,
    history_every: usize,
) -> Result<Box<dyn Planner>, PlannerError> {
    let opts = dmbd::DmbdOptions {
        seed,
        history_every,
    };
    if !scenario.moving_obstacles.is_empty() {
        #[cfg(feature = "gpu")]
        let gpu = kind == PlannerKind::Dmbd && backend.gpu().is_some();
        #[cfg(not(feature = "gpu"))]
        let gpu = false;
        if kind != PlannerKind::Dmbd || gpu {
            return Err(PlannerError::NotApplicable {
                planner: kind.name(),
                world: scenario.name.clone(),
                why: format!(
                    "the world has moving obstacles, which only DMBD on the CPU plans \
                     (use --planner dmbd --backend cpu){}",
                    if gpu {
                        "; the GPU backend has no moving obstacles"
                    } else {
                        ""
                    }
                ),
            });
        }
    }
    match kind {
        #[cfg(feature = "gpu")]
        PlannerKind::Dmbd if backend.gpu().is_some() => {
            let gpu = backend.gpu().expect("checked by the guard");
            dmbd::DmbdGpu::new(scenario, gpu, opts)
                .map(|p| Box::new(p) as Box<dyn Planner>)
                .map_err(|e| PlannerError::Device {
                    planner: "dmbd",
                    why: e.to_string(),
                })
        }
        PlannerKind::Dmbd => Ok(Box::new(dmbd::Dmbd::new(scenario, backend, opts))),
        other => {
            let Some(c) = &scenario.centralised else {
                return Err(PlannerError::NotApplicable {
                    planner: other.name(),
                    world: scenario.name.clone(),
                    why: "the world has no `centralised` section (the team cost the \
                          centralised baselines minimise); only dmbd plans it"
                        .into(),
                });
            };
            // the baselines have no device path: a GPU backend lends its host CPU backend
            let b = backend.host().unwrap_or(backend.as_ref());
            Ok(match other {
                PlannerKind::Mbd => Box::new(mbd::Mbd::new(scenario, c, b, seed)),
                PlannerKind::Cem => Box::new(cem::Cem::new(scenario, c, b, seed)),
                PlannerKind::Mppi => Box::new(mppi::Mppi::new(scenario, c, b, seed)),
                PlannerKind::D4orm => Box::new(d4orm::D4orm::new(scenario, c, b, seed)),
                PlannerKind::Dmbd => unreachable!("handled above"),
            })
        }
    }
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All iterations of the schedule ran.
    Completed,
    /// The planner said it was done before its last iteration (DMBD's repair phase found
    /// no robot failing its check).
    Finished,
}

/// An iterative planner.
pub trait Planner {
    /// Name for reports.
    fn name(&self) -> &'static str;
    /// The most iterations the planner will run.
    fn iterations(&self) -> usize;
    /// Whether the planner is done before [`Planner::iterations`] (checked before each
    /// step; default: never).
    fn finished(&self) -> bool {
        false
    }
    /// Run one iteration.
    fn step(&mut self);
    /// Current controls of every robot (`T × m_k` each).
    fn controls(&self) -> Vec<Vec<Real>>;
    /// Work done so far.
    fn counts(&self) -> WorkCounts;
    /// Per-iteration, per-robot statistics.
    fn stats(&self) -> Vec<Vec<RobotStepStats>>;
    /// Worker threads.
    fn threads(&self) -> usize;
    /// Backend name.
    fn backend(&self) -> &'static str;
    /// Time per phase, where the planner measures it.
    fn profile(&self) -> Option<crate::backend::Profile> {
        None
    }
    /// Kept intermediate controls `(iteration, per-robot controls)`.
    fn history(&self) -> Vec<(usize, Vec<Vec<Real>>)> {
        Vec::new()
    }
    /// The device and its traffic, for planners that run on a GPU.
    fn gpu_report(&self) -> Option<crate::backend::GpuReport> {
        None
    }
    /// DMBD: how many robots failed their own check at each check of the repair phase
    /// (empty without one).
    fn repair_failing(&self) -> Vec<usize> {
        Vec::new()
    }
    /// Why the run failed, for planners whose device can fail mid-plan (then the controls
    /// are not a plan).
    fn failure(&self) -> Option<String> {
        None
    }
}

/// The result of [`run`].
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Final controls per robot.
    pub controls: Vec<Vec<Real>>,
    /// Iterations run.
    pub iterations: usize,
    /// Wall clock from the call until the final controls exist (s).
    pub planning_time_s: f64,
    /// Work done.
    pub counts: WorkCounts,
    /// Why the loop stopped.
    pub stop: StopReason,
}

/// Where long work reports how far it got (the CLI draws progress bars from it). Every
/// method has a default that ignores the report; calls come from the planning thread.
pub trait Progress {
    /// Planning attempt `attempt` (1-based) of at most `of` starts.
    fn attempt(&self, attempt: usize, of: usize) {
        let _ = (attempt, of);
    }
    /// `done` of at most `total` planner iterations (denoising steps) are done.
    fn iteration(&self, done: usize, total: usize) {
        let _ = (done, total);
    }
}

/// A [`Progress`] that reports nowhere.
pub struct NoProgress;

impl Progress for NoProgress {}

/// Run a planner to completion.
pub fn run(planner: &mut dyn Planner) -> RunResult {
    run_with_progress(planner, &NoProgress)
}

/// [`run`], reporting each finished iteration to `progress`.
pub fn run_with_progress(planner: &mut dyn Planner, progress: &dyn Progress) -> RunResult {
    let t0 = Instant::now();
    let n = planner.iterations();
    let mut done = 0;
    let mut stop = StopReason::Completed;
    progress.iteration(0, n);
    while done < n {
        if planner.finished() {
            stop = StopReason::Finished;
            break;
        }
        planner.step();
        done += 1;
        progress.iteration(done, n);
    }
    let controls = planner.controls();
    let planning_time_s = t0.elapsed().as_secs_f64();
    RunResult {
        controls,
        iterations: done,
        planning_time_s,
        counts: planner.counts(),
        stop,
    }
}
