//! Planners and the one loop that runs them.
//!
//! A [`Planner`] implements one iteration ([`Planner::step`]); [`run`] owns the loop, the
//! wall clock (from the call until the final controls exist), work counts and the
//! [`StopReason`].

pub mod dmbd;

use std::time::Instant;

use serde::Serialize;

use crate::backend::RobotStepStats;
use crate::math::Real;
use crate::problem::WorkCounts;

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// All iterations of the schedule ran.
    Completed,
}

/// An iterative planner.
pub trait Planner {
    /// Name for reports.
    fn name(&self) -> &'static str;
    /// Total iterations the planner will run.
    fn iterations(&self) -> usize;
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
    /// Kept intermediate controls `(iteration, per-robot controls)`.
    fn history(&self) -> Vec<(usize, Vec<Vec<Real>>)> {
        Vec::new()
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

/// Run a planner to completion.
pub fn run(planner: &mut dyn Planner) -> RunResult {
    let t0 = Instant::now();
    let n = planner.iterations();
    for _ in 0..n {
        planner.step();
    }
    let controls = planner.controls();
    let planning_time_s = t0.elapsed().as_secs_f64();
    RunResult {
        controls,
        iterations: n,
        planning_time_s,
        counts: planner.counts(),
        stop: StopReason::Completed,
    }
}
