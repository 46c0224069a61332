//! DMBD (SPEC §2): every robot denoises its own controls from its private cost, conditioned
//! on the previous step's broadcast (a Jacobi update), through the ECS team of [`crate::team`].
//!
//! With a GPU backend (feature `gpu`), [`DmbdGpu`] runs the same algorithm on the device:
//! each robot's private [`LocalProblem`] (the one its entity would hold) becomes its own
//! rows of the device table, and the kernels of robot k read only those rows, the public
//! map and the broadcast. The whole plan is recorded back to back and read back once.

use std::sync::Arc;

use bevy_ecs::prelude::*;

use super::Planner;
use crate::backend::{Backend, RobotStepStats};
use crate::diffusion::Schedule;
use crate::math::Real;
use crate::problem::{LocalProblem, WorkCounts};
use crate::team::{
    BackendRes, Broadcast, Conflict, Controls, Denoising, EcsSchedule, InProcess, Private, RobotId,
    Roster, StepLog, Transport, TransportRes, Workspace, init_schedule, run_denoising_step,
    step_schedule,
};
use crate::world::Scenario;

/// Options of a DMBD run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DmbdOptions {
    /// Planner seed.
    pub seed: u64,
    /// Keep all robots' controls every this many steps (0: never).
    pub history_every: usize,
}

/// The DMBD planner: a bevy_ecs world of robot entities plus the server resources.
pub struct Dmbd {
    world: World,
    schedule: EcsSchedule,
    iterations: usize,
    threads: usize,
    backend: &'static str,
}

impl Dmbd {
    /// Spawn the team of `scenario` with the in-process transport.
    pub fn new(scenario: &Scenario, backend: Arc<dyn Backend>, opts: DmbdOptions) -> Self {
        Self::with_transport(scenario, backend, Box::new(InProcess::default()), opts)
    }

    /// Spawn the team with a given transport.
    pub fn with_transport(
        scenario: &Scenario,
        backend: Arc<dyn Backend>,
        transport: Box<dyn Transport>,
        opts: DmbdOptions,
    ) -> Self {
        let mut world = World::new();
        // a device backend's per-step work runs on its host CPU backend: report that
        let threads = backend.host().map_or(backend.threads(), |h| h.threads());
        let name = backend.host().map_or(backend.name(), |h| h.name());
        let iterations = spawn_team(&mut world, scenario, backend, transport, opts);
        init_schedule().run(&mut world);
        Dmbd {
            world,
            schedule: step_schedule(),
            iterations,
            threads,
            backend: name,
        }
    }

    /// The current broadcast.
    pub fn broadcast(&self) -> &Broadcast {
        self.world.resource::<Broadcast>()
    }
}

impl Planner for Dmbd {
    fn name(&self) -> &'static str {
        "dmbd"
    }

    fn iterations(&self) -> usize {
        self.iterations
    }

    fn finished(&self) -> bool {
        self.world.resource::<Denoising>().finished
    }

    fn step(&mut self) {
        run_denoising_step(&mut self.world, &mut self.schedule);
    }

    fn controls(&self) -> Vec<Vec<Real>> {
        let mut world_rows: Vec<(usize, Vec<Real>)> = Vec::new();
        // read-only walk over the robot entities
        for e in self.world.iter_entities() {
            if let (Some(id), Some(c)) = (e.get::<RobotId>(), e.get::<Controls>()) {
                world_rows.push((id.0, c.0.clone()));
            }
        }
        world_rows.sort_by_key(|r| r.0);
        world_rows.into_iter().map(|r| r.1).collect()
    }

    fn counts(&self) -> WorkCounts {
        self.world.resource::<StepLog>().counts
    }

    fn stats(&self) -> Vec<Vec<RobotStepStats>> {
        self.world.resource::<StepLog>().steps.clone()
    }

    fn threads(&self) -> usize {
        self.threads
    }

    fn backend(&self) -> &'static str {
        self.backend
    }

    fn profile(&self) -> Option<crate::backend::Profile> {
        Some(self.world.resource::<StepLog>().profile)
    }

    fn history(&self) -> Vec<(usize, Vec<Vec<Real>>)> {
        self.world.resource::<StepLog>().history.clone()
    }

    fn repair_failing(&self) -> Vec<usize> {
        self.world.resource::<StepLog>().repair_failing.clone()
    }
}

/// Spawn `scenario`'s robots as entities of `world` (each with its private problem and an
/// iterate drawn from noise) and insert the server's resources: roster, empty broadcast,
/// denoising state, step log, backend and transport. Returns the most denoising steps the
/// run can take (the schedule's M − 1 and every repair round of the settings). Run [`init_schedule`] next so the robots publish their iterates.
pub fn spawn_team(
    world: &mut World,
    scenario: &Scenario,
    backend: Arc<dyn Backend>,
    transport: Box<dyn Transport>,
    opts: DmbdOptions,
) -> usize {
    let schedule = Schedule::new(
        scenario.diffusion.steps,
        scenario.diffusion.beta0,
        scenario.diffusion.beta_t,
    );
    let mut initial = Vec::new();
    for k in 0..scenario.robots.len() {
        let problem = LocalProblem::from_scenario(scenario, k);
        let y = crate::backend::initial_iterate(&problem, opts.seed);
        if opts.history_every > 0 {
            initial.push(y.clone());
        }
        world.spawn((
            RobotId(k),
            Private(problem),
            Controls(y),
            Workspace::default(),
            Conflict::default(),
        ));
    }
    world.insert_resource(Roster(
        scenario
            .robots
            .iter()
            .map(|r| (r.name.clone(), r.footprint))
            .collect(),
    ));
    world.insert_resource(Broadcast::default());
    world.insert_resource(crate::broadcast::Scripted::announced(
        scenario,
        0,
        scenario.horizon,
    ));
    let den = Denoising::new(schedule, opts.seed, scenario.settings.colours)
        .with_repair(scenario.settings.repair);
    let iterations = den.max_steps();
    world.insert_resource(den);
    world.insert_resource(StepLog {
        history_every: opts.history_every,
        // the history starts with the initial noise (step 0)
        history: if opts.history_every > 0 {
            vec![(0, initial)]
        } else {
            Vec::new()
        },
        ..Default::default()
    });
    world.insert_resource(BackendRes(backend));
    world.insert_resource(TransportRes(transport));
    iterations
}

/// DMBD on a GPU: the whole reverse process on the device for every robot at once.
///
/// [`Planner::step`] records one reverse step (four dispatches) and submits nothing; the
/// first read of the result (controls, statistics, counts) submits the whole plan once and
/// reads back the final controls and the per-step statistics. So `planner::run` still owns
/// the loop, and its wall clock still ends when the final controls exist.
/// Why the GPU kernels cannot plan `scenario` (`None`: they can): they implement the
/// paper profile's DMBD without swept checks and without goal-heading terms. `DmbdGpu`
/// refuses such worlds with this reason, and `--backend auto` plans them on the CPU.
pub fn gpu_refusal(scenario: &Scenario) -> Option<String> {
    if !scenario.moving_obstacles.is_empty() {
        return Some(
            "moving obstacles are not in the GPU kernels; plan on the CPU (`--backend cpu`)".into(),
        );
    }
    if !scenario.settings.is_paper() {
        return Some(format!(
            "the GPU kernels implement the paper profile only, and these DMBD settings \
             change {} (plan with `--dmbd \"(profile: paper)\"`, or on the CPU)",
            scenario.settings.differences().join(", ")
        ));
    }
    for r in &scenario.robots {
        for t in &r.costs {
            if t.needs_goal_heading() {
                return Some(format!(
                    "goal-heading cost terms (robot {}: GoalHeading) are not in the GPU \
                     kernels yet; plan on the CPU (`--backend cpu`)",
                    r.name
                ));
            }
            if let crate::cost::Term::Boundary { body, .. } = t
                && *body != 0.0
            {
                return Some(format!(
                    "body boundaries (robot {}: Boundary.body = {body}) are not in the GPU \
                     kernels; plan on the CPU (`--backend cpu`)",
                    r.name
                ));
            }
            if let crate::cost::Term::RobotCollision { swept, .. }
            | crate::cost::Term::ObstacleClearance { swept, .. } = t
                && *swept > 0
            {
                return Some(format!(
                    "swept collision checks (robot {}: {}.swept = {swept}) are not in the GPU \
                     kernels",
                    r.name,
                    t.kind()
                ));
            }
        }
    }
    None
}

#[cfg(feature = "gpu")]
pub struct DmbdGpu {
    plan: std::cell::RefCell<crate::backend::gpu::GpuPlan>,
    result: std::cell::RefCell<Option<Result<crate::backend::gpu::PlanResult, String>>>,
    schedule: Schedule,
    iterations: usize,
    step: usize,
    initial: Vec<Vec<Real>>,
    samples: u64,
    horizon: u64,
    adapter: crate::backend::gpu::AdapterSummary,
}

#[cfg(feature = "gpu")]
impl DmbdGpu {
    /// Upload the team of `scenario` to the device of `gpu` (from the same initial noise
    /// as the CPU planner) and record the initial broadcast.
    pub fn new(
        scenario: &Scenario,
        gpu: &crate::backend::gpu::GpuBackend,
        opts: DmbdOptions,
    ) -> Result<Self, crate::backend::gpu::GpuError> {
        use crate::backend::gpu::{GpuError, GpuPlan, PlanOptions};
        if let Some(why) = gpu_refusal(scenario) {
            return Err(GpuError::Unsupported(why));
        }
        let schedule = Schedule::new(
            scenario.diffusion.steps,
            scenario.diffusion.beta0,
            scenario.diffusion.beta_t,
        );
        let iterations = schedule.reverse_steps();
        let problems: Vec<LocalProblem> = (0..scenario.robots.len())
            .map(|k| LocalProblem::from_scenario(scenario, k))
            .collect();
        let initial: Vec<Vec<Real>> = problems
            .iter()
            .map(|p| crate::backend::initial_controls(opts.seed, p.index, p.control_len()))
            .collect();
        let mut plan = GpuPlan::new(
            gpu,
            &problems,
            &initial,
            PlanOptions {
                seed: opts.seed,
                steps: iterations,
                history_every: opts.history_every,
                steps_per_submit: 0,
                explicit_candidates: false,
            },
        )?;
        plan.encode_broadcast();
        Ok(DmbdGpu {
            plan: std::cell::RefCell::new(plan),
            result: std::cell::RefCell::new(None),
            schedule,
            iterations,
            step: 0,
            initial,
            samples: problems.iter().map(|p| p.samples as u64).sum(),
            horizon: scenario.horizon as u64,
            adapter: gpu.adapter().clone(),
        })
    }

    /// Submit what is recorded and read the result back, once per state of the plan.
    fn with_result<R>(
        &self,
        f: impl FnOnce(&Result<crate::backend::gpu::PlanResult, String>) -> R,
    ) -> R {
        let mut slot = self.result.borrow_mut();
        let r =
            slot.get_or_insert_with(|| self.plan.borrow_mut().finish().map_err(|e| e.to_string()));
        f(r)
    }
}

#[cfg(feature = "gpu")]
impl Planner for DmbdGpu {
    fn name(&self) -> &'static str {
        "dmbd"
    }

    fn iterations(&self) -> usize {
        self.iterations
    }

    fn step(&mut self) {
        if self.step >= self.iterations {
            return;
        }
        let p = self.schedule.step(self.step);
        self.plan.get_mut().encode_step(&p);
        self.step += 1;
        *self.result.get_mut() = None;
    }

    fn controls(&self) -> Vec<Vec<Real>> {
        self.with_result(|r| match r {
            Ok(r) => r.controls.clone(),
            Err(_) => self.initial.clone(),
        })
    }

    fn counts(&self) -> WorkCounts {
        let rollouts = self.samples * self.step as u64;
        WorkCounts {
            rollouts,
            rollout_steps: rollouts * self.horizon,
            pair_checks: self.with_result(|r| r.as_ref().map_or(0, |r| r.pair_checks)),
            ..Default::default()
        }
    }

    fn stats(&self) -> Vec<Vec<RobotStepStats>> {
        self.with_result(|r| r.as_ref().map(|r| r.stats.clone()).unwrap_or_default())
    }

    /// One host thread records and submits; the device does the work.
    fn threads(&self) -> usize {
        1
    }

    fn backend(&self) -> &'static str {
        "gpu"
    }

    fn history(&self) -> Vec<(usize, Vec<Vec<Real>>)> {
        self.with_result(|r| r.as_ref().map(|r| r.history.clone()).unwrap_or_default())
    }

    fn gpu_report(&self) -> Option<crate::backend::GpuReport> {
        let t = self.plan.borrow().traffic();
        let a = &self.adapter;
        Some(crate::backend::GpuReport {
            adapter: a.name.clone(),
            driver: a.driver.clone(),
            driver_info: a.driver_info.clone(),
            api: a.api.clone(),
            device_type: a.device_type.clone(),
            gpu_submits: t.submits,
            gpu_readback_bytes: t.readback_bytes,
            gpu_upload_bytes: t.upload_bytes,
            dispatches: t.dispatches,
        })
    }

    fn failure(&self) -> Option<String> {
        self.with_result(|r| r.as_ref().err().cloned())
    }
}
