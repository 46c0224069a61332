//! DMBD (SPEC §2): every robot denoises its own controls from its private cost, conditioned
//! on the previous step's broadcast (a Jacobi update), through the ECS team of [`crate::team`].

use std::sync::Arc;

use bevy_ecs::prelude::*;

use super::Planner;
use crate::backend::{Backend, RobotStepStats, initial_controls};
use crate::diffusion::Schedule;
use crate::math::Real;
use crate::problem::{LocalProblem, WorkCounts};
use crate::team::{
    BackendRes, Broadcast, Controls, Denoising, InProcess, Private, RobotId, Roster, Schedule2,
    StepLog, Transport, TransportRes, Workspace, init_schedule, step_schedule,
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
    schedule: Schedule2,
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
        let threads = backend.threads();
        let name = backend.name();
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

    fn step(&mut self) {
        self.schedule.run(&mut self.world);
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
}

/// Spawn `scenario`'s robots as entities of `world` (each with its private problem and an
/// iterate drawn from noise) and insert the server's resources: roster, empty broadcast,
/// denoising state, step log, backend and transport. Returns the reverse steps of the
/// world's schedule. Run [`init_schedule`] next so the robots publish their iterates.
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
    let iterations = schedule.reverse_steps();
    let mut initial = Vec::new();
    for k in 0..scenario.robots.len() {
        let problem = LocalProblem::from_scenario(scenario, k);
        let y = initial_controls(opts.seed, k, problem.control_len());
        if opts.history_every > 0 {
            initial.push(y.clone());
        }
        world.spawn((
            RobotId(k),
            Private(problem),
            Controls(y),
            Workspace::default(),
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
    world.insert_resource(Denoising {
        schedule,
        step: 0,
        seed: opts.seed,
    });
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
