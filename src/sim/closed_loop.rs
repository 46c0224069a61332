//! Closed-loop receding-horizon DMBD: every `every` control steps each robot replans from
//! its *measured* state, warm-started from its own shifted plan with a short denoising
//! schedule, exchanging trajectories through the same broadcast path as planning.
//!
//! The loop is a bevy_ecs schedule over the same robot entities the planner uses
//! ([`crate::planner::dmbd::spawn_team`]): `sense → plan → act → step`.
//! - **sense**: a robot due to replan reads its measured state from the physics world into
//!   its private problem and shortens its horizon to the steps left (`T − t`);
//! - **plan**: the team runs `replan_steps − 1` reverse steps of a schedule of length
//!   `replan_steps` (the world's β range), starting from `√ᾱ·U` where `U` is the robot's
//!   previous plan with the executed steps dropped (so its first candidates are drawn
//!   around `U`);
//! - **act**: each robot picks the control of its current plan for this step;
//! - **step**: the plants step and rapier runs the substeps (see [`super::execute`]).
//!
//! Each robot reads only its own entity and the broadcast; the plant is the only place
//! that knows true states.

use std::sync::Arc;
use std::time::Instant;

use bevy_ecs::prelude::*;
use serde::Serialize;

use super::execute::{Execution, Executor};
use crate::backend::Backend;
use crate::diffusion::Schedule;
use crate::dynamics::{Control, MAX_CONTROL};
use crate::math::{Pose, Real};
use crate::planner::dmbd::{DmbdOptions, spawn_team};
use crate::team::{
    Controls, Denoising, EcsSchedule, InProcess, Private, RobotId, init_schedule,
    run_denoising_step, step_schedule,
};
use crate::world::Scenario;
use crate::world::disturbance::Disturbances;

/// Options of the closed loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClosedLoopOptions {
    /// Replan every this many control steps (≥ 1).
    pub every: usize,
    /// Length of the short replanning schedule (≥ 2; `replan_steps − 1` reverse steps).
    pub replan_steps: usize,
    /// Do not replan when fewer steps than this remain (≥ 1).
    pub min_horizon: usize,
    /// Seed of the replanning noise.
    pub seed: u64,
}

impl Default for ClosedLoopOptions {
    fn default() -> Self {
        ClosedLoopOptions {
            every: 10,
            replan_steps: 10,
            min_horizon: 5,
            seed: 0,
        }
    }
}

/// One replanning cycle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplanCycle {
    /// Control step the new plans start at.
    pub start_step: usize,
    /// Wall time of the cycle's denoising (s).
    pub latency_s: f64,
    /// The new plans' poses per robot, `[x, y, θ, z]` at steps `start_step … T`.
    pub poses: Vec<Vec<[Real; 4]>>,
}

/// What the closed loop adds to an [`Execution`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Replanning {
    /// Replan period (control steps).
    pub every: usize,
    /// Length of the replanning schedule.
    pub replan_steps: usize,
    /// Median cycle latency (s).
    pub latency_median_s: f64,
    /// Largest cycle latency (s).
    pub latency_max_s: f64,
    /// Every cycle.
    pub cycles: Vec<ReplanCycle>,
    /// Where the replans ran: always in this process (robots as entities, also after a
    /// networked first plan), on this backend (a GPU backend's host CPU threads: replans
    /// run step by step, which its device path does not).
    pub replanned_on: String,
}

/// A robot's current plan: controls from `start` on (`(T − start) × m`).
#[derive(Component, Clone, Debug)]
pub struct Plan {
    /// Control step the plan starts at.
    pub start: usize,
    /// Controls, row-major.
    pub controls: Vec<Real>,
}

/// The physics world and the true plant states (the robots read only their own measured
/// state from it).
#[derive(Resource)]
pub struct PlantRes(pub Executor);

/// Where the loop is.
#[derive(Resource, Clone, Debug)]
pub struct LoopClock {
    /// Control steps executed.
    pub t: usize,
    /// Horizon of the whole run.
    pub horizon: usize,
    /// Options.
    pub opts: ClosedLoopOptions,
    /// Whether this control step starts with a replan.
    pub due: bool,
}

/// This step's controls, one per robot.
#[derive(Resource, Clone, Debug, Default)]
pub struct Command(pub Vec<Control>);

/// The cycles run so far.
#[derive(Resource, Clone, Debug, Default)]
pub struct CycleLog(pub Vec<ReplanCycle>);

/// The team's denoising schedules (kept here so the plan system can run them).
#[derive(Resource)]
pub struct TeamSchedules {
    init: EcsSchedule,
    step: EcsSchedule,
}

/// A robot due to replan reads its measured state and shortens its horizon.
pub fn sense_system(
    mut clock: ResMut<LoopClock>,
    plant: Res<PlantRes>,
    mut robots: Query<(&RobotId, &mut Private)>,
) {
    let left = clock.horizon - clock.t;
    clock.due =
        clock.t > 0 && clock.t.is_multiple_of(clock.opts.every) && left >= clock.opts.min_horizon;
    if !clock.due {
        return;
    }
    for (id, mut p) in &mut robots {
        p.0.start = plant.0.measured(id.0);
        p.0.horizon = left;
    }
}

/// The team replans (exclusive: it runs the denoising schedules on this world).
pub fn plan_system(world: &mut World) {
    let clock = world.resource::<LoopClock>().clone();
    if !clock.due {
        return;
    }
    let t = clock.t;
    let (beta0, beta_t) = world.resource::<Betas>().0;
    let schedule = Schedule::new(clock.opts.replan_steps, beta0, beta_t);
    let top = schedule.alpha_bar[schedule.alpha_bar.len() - 1].sqrt();
    let t0 = Instant::now();
    {
        let mut q = world.query::<(&Plan, &Private, &mut Controls)>();
        for (plan, p, mut c) in q.iter_mut(world) {
            let m = p.0.dynamics.control_dim();
            let shift = (t - plan.start) * m;
            c.0 = plan.controls[shift..].iter().map(|u| top * u).collect();
        }
    }
    let reverse = schedule.reverse_steps();
    let colours = world.resource::<Denoising>().colours;
    world.insert_resource(Denoising::new(
        schedule,
        clock
            .opts
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(t as u64),
        colours,
    ));
    world.resource_scope(|world, mut s: Mut<TeamSchedules>| {
        s.init.run(world);
        for _ in 0..reverse {
            run_denoising_step(world, &mut s.step);
        }
    });
    let mut rows: Vec<(usize, Vec<[Real; 4]>)> = Vec::new();
    {
        let mut q = world.query::<(&RobotId, &Private, &Controls, &mut Plan)>();
        for (id, p, c, mut plan) in q.iter_mut(world) {
            plan.start = t;
            plan.controls = c.0.clone();
            let mut poses = vec![pose4(&p.0.dynamics.pose(&p.0.start, p.0.floor))];
            poses.extend(p.0.rollout_poses(&c.0).iter().map(pose4));
            rows.push((id.0, poses));
        }
    }
    let latency_s = t0.elapsed().as_secs_f64();
    rows.sort_by_key(|r| r.0);
    world.resource_mut::<CycleLog>().0.push(ReplanCycle {
        start_step: t,
        latency_s,
        poses: rows.into_iter().map(|r| r.1).collect(),
    });
}

/// The world's β range, for the replanning schedules.
#[derive(Resource, Clone, Copy, Debug)]
pub struct Betas(pub (Real, Real));

fn pose4(p: &Pose) -> [Real; 4] {
    [p.x, p.y, p.theta, p.z]
}

/// Every robot picks this step's control from its current plan.
pub fn act_system(
    clock: Res<LoopClock>,
    mut cmd: ResMut<Command>,
    robots: Query<(&RobotId, &Private, &Plan)>,
) {
    for (id, p, plan) in &robots {
        let m = p.0.dynamics.control_dim();
        let i = (clock.t - plan.start) * m;
        let mut u = [0.0; MAX_CONTROL];
        if let Some(src) = plan.controls.get(i..i + m) {
            u[..m].copy_from_slice(src);
        }
        cmd.0[id.0] = u;
    }
}

/// The plants step and rapier runs the substeps.
pub fn step_system(mut clock: ResMut<LoopClock>, cmd: Res<Command>, mut plant: ResMut<PlantRes>) {
    plant.0.apply(&cmd.0);
    clock.t += 1;
}

/// The schedule of one control step: sense → plan → act → step.
pub fn control_schedule() -> EcsSchedule {
    let mut s = bevy_ecs::schedule::Schedule::default();
    s.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    s.add_systems((sense_system, plan_system, act_system, step_system).chain());
    s
}

/// Execute closed loop: start from `controls` (the plan made at t = 0 from the nominal
/// start), replan every `opts.every` steps, apply, and report. `planned` are the first
/// plan's poses (deviations are measured against them).
pub fn execute_closed_loop(
    sc: &Scenario,
    backend: Arc<dyn Backend>,
    controls: &[Vec<Real>],
    planned: &[Vec<Pose>],
    dist: &Disturbances,
    opts: ClosedLoopOptions,
) -> (Execution, Replanning) {
    let replanned_on = match backend.host() {
        Some(h) => format!(
            "{} in this process (the {} backend's host threads)",
            h.name(),
            backend.name()
        ),
        None => format!("{} in this process", backend.name()),
    };
    let mut world = World::new();
    spawn_team(
        &mut world,
        sc,
        backend,
        Box::new(InProcess::default()),
        DmbdOptions {
            seed: opts.seed,
            history_every: 0,
        },
    );
    let ids: Vec<(Entity, usize)> = world
        .query::<(Entity, &RobotId)>()
        .iter(&world)
        .map(|(e, id)| (e, id.0))
        .collect();
    for (e, k) in ids {
        world.entity_mut(e).insert(Plan {
            start: 0,
            controls: controls[k].clone(),
        });
    }
    world.insert_resource(PlantRes(Executor::new(sc, dist)));
    world.insert_resource(LoopClock {
        t: 0,
        horizon: sc.horizon,
        opts,
        due: false,
    });
    world.insert_resource(Command(vec![[0.0; MAX_CONTROL]; sc.robots.len()]));
    world.insert_resource(CycleLog::default());
    world.insert_resource(Betas((sc.diffusion.beta0, sc.diffusion.beta_t)));
    world.insert_resource(TeamSchedules {
        init: init_schedule(),
        step: step_schedule(),
    });
    let mut schedule = control_schedule();
    for _ in 0..sc.horizon {
        schedule.run(&mut world);
    }
    let cycles = world.remove_resource::<CycleLog>().unwrap_or_default().0;
    let plant = world
        .remove_resource::<PlantRes>()
        .expect("the plant resource stays in the world")
        .0;
    let mut lat: Vec<f64> = cycles.iter().map(|c| c.latency_s).collect();
    lat.sort_by(|a, b| a.total_cmp(b));
    let replanning = Replanning {
        every: opts.every,
        replan_steps: opts.replan_steps,
        latency_median_s: lat.get(lat.len() / 2).copied().unwrap_or(0.0),
        latency_max_s: lat.last().copied().unwrap_or(0.0),
        cycles,
        replanned_on,
    };
    (plant.finish("closed-loop", planned), replanning)
}
