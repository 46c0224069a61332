//! `--every`, `--replan-steps`, `--replan-margin`, `--extend-horizon` and the disturbance
//! flags (`--noise`, `--mismatch`, `--perturb`, `--stop`, `--obstacle-path`,
//! `--obstacle-stop`) of `world`, `replan` and `ros2`:
//! the execution's disturbances and the closed loop's options, checked.

use anyhow::{Result, bail};
use clap::Args;

use crate::sim::Disturbances;
use crate::sim::closed_loop::ClosedLoopOptions;
use crate::world::Scenario;
use crate::world::disturbance::{
    parse_mismatch, parse_obstacle_path, parse_obstacle_stop, parse_stop,
};

/// Execution, replanning and disturbance parameters (shared by `world` and `replan`).
#[derive(Clone, Debug, Args)]
pub(super) struct ExecArgs {
    /// Closed loop: replan every K control steps (default: the steps of about one second,
    /// round(1 s / dt)).
    #[arg(long, value_name = "K")]
    pub(super) every: Option<usize>,
    /// Closed loop: length of the short replanning schedule (≥ 2).
    #[arg(long, default_value_t = 10, value_name = "M")]
    pub(super) replan_steps: usize,
    /// Actuation noise: standard deviation added to every applied control entry.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(super) noise: f32,
    /// Model mismatch of the plant, ROBOT:PARAMETER=FACTOR (ROBOT may be *); repeatable.
    #[arg(long, value_name = "SPEC")]
    pub(super) mismatch: Vec<String>,
    /// Initial-state perturbation: standard deviation of the start position (m per axis).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(super) perturb: f32,
    /// A robot stops, ROBOT:AT_S:DURATION_S; repeatable.
    #[arg(long, value_name = "SPEC")]
    pub(super) stop: Vec<String>,
    /// A moving obstacle moves otherwise than announced: NAME:T,X,Y;T,X,Y;… (its real
    /// path; the planner keeps the announced one); repeatable.
    #[arg(long, value_name = "SPEC", allow_hyphen_values = true)]
    pub(super) obstacle_path: Vec<String>,
    /// A moving obstacle stops, NAME:AT_S: it follows its announced path until AT_S
    /// seconds, then stays there; repeatable.
    #[arg(long, value_name = "SPEC")]
    pub(super) obstacle_stop: Vec<String>,
    /// Closed loop: control steps the run may go on past the horizon while a robot is off
    /// its goal (default: the world's `horizon_extension`, absent there: 0).
    #[arg(long, value_name = "K")]
    pub(super) extend_horizon: Option<usize>,
    /// Closed loop: clearance margin (m) of the replans' contact costs (room for the
    /// tracking error between replans; the first plan and the checks are unchanged).
    #[arg(long, value_name = "M", default_value_t = crate::sim::closed_loop::REPLAN_MARGIN, allow_hyphen_values = true)]
    pub(super) replan_margin: f32,
}

impl ExecArgs {
    /// The world's disturbances with these flags added (a flag's noise or perturbation
    /// replaces the world's value), checked against `sc`; noise streams seeded with `seed`.
    pub(super) fn disturbances(&self, sc: &Scenario, seed: u64) -> Result<Disturbances> {
        let mut d = sc.disturbances.clone();
        if self.noise != 0.0 {
            d.actuation_noise = self.noise;
        }
        if self.perturb != 0.0 {
            d.initial_perturbation = self.perturb;
        }
        for m in &self.mismatch {
            d.mismatch.push(parse_mismatch(m)?);
        }
        for st in &self.stop {
            d.stops.push(parse_stop(st)?);
        }
        for p in &self.obstacle_path {
            d.obstacle_paths.push(parse_obstacle_path(p)?);
        }
        for p in &self.obstacle_stop {
            d.obstacle_paths.push(parse_obstacle_stop(p, sc)?);
        }
        d.seed = d.seed.wrapping_add(seed);
        d.validate(sc)?;
        Ok(d)
    }

    /// Closed-loop options, checked.
    pub(super) fn options(&self, sc: &Scenario, seed: u64) -> Result<ClosedLoopOptions> {
        let every = self
            .every
            .unwrap_or_else(|| ClosedLoopOptions::every_second(sc.dt));
        if every == 0 {
            bail!("--every: 0 is not allowed (replan every K ≥ 1 control steps)");
        }
        if self.replan_steps < 2 {
            bail!(
                "--replan-steps: {} is not allowed (a schedule needs M ≥ 2 for one reverse step)",
                self.replan_steps
            );
        }
        if let Some(k) = self.extend_horizon
            && k > crate::world::MAX_HORIZON
        {
            bail!(
                "--extend-horizon: {k} is more than the {} steps a run may have",
                crate::world::MAX_HORIZON
            );
        }
        if !(self.replan_margin.is_finite() && self.replan_margin >= 0.0) {
            bail!(
                "--replan-margin: {} is not allowed (a finite number of metres ≥ 0)",
                self.replan_margin
            );
        }
        Ok(ClosedLoopOptions {
            every,
            replan_steps: self.replan_steps,
            extension: self.extend_horizon,
            margin: self.replan_margin,
            seed,
            ..Default::default()
        })
    }
}
