//! Closed-loop receding-horizon DMBD: every `every` control steps each robot replans from
//! its *measured* state, warm-started from its own shifted plan with a short denoising
//! schedule, exchanging trajectories through the same broadcast path as planning.
//!
//! The loop is a bevy_ecs schedule over the same robot entities the planner uses
//! ([`crate::planner::dmbd::spawn_team`]): `sense → plan → act → step`.
//! - **sense**: a robot due to replan reads its measured state from the physics world into
//!   its private problem and sets its horizon to the steps left (`T − t`), but never below
//!   the loop's look-ahead while the run may still go on (up to the world's
//!   `horizon_extension` past T), so a robot that fell behind keeps a plan long enough to
//!   get there;
//! - **plan**: the team runs `replan_steps − 1` reverse steps of a schedule of length
//!   `replan_steps` (the world's β range), starting from `√ᾱ·U` where `U` is the robot's
//!   previous plan with the executed steps dropped (so its first candidates are drawn
//!   around `U`);
//! - **act**: each robot picks the control of its current plan for this step;
//! - **step**: the plants step and rapier runs the substeps (see [`super::execute`]).
//!
//! The run lasts T control steps, and past T goes on while a robot with a goal is off it
//! (or, where the world checks final speeds, still moving), up to `horizon_extension` more
//! steps: reaching the goals ends it, not the clock.
//!
//! Each robot reads only its own entity and the broadcast; the plant is the only place
//! that knows true states. Moving obstacles are observed by the server every step: one
//! more than [`ON_PATH_TOLERANCE`] off the broadcast's forecast makes the team replan at
//! once (and every later replan run [`SURPRISE_FACTOR`] times the schedule). At a replan
//! the broadcast keeps an obstacle's announced path while it is on it, otherwise it
//! carries a constant-velocity prediction from the last two observed positions (a
//! pedestrian who stops is predicted to stay).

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
    BroadcastEntry, Controls, Denoising, EcsSchedule, InProcess, Private, RobotId, Scripted,
    init_schedule, run_denoising_step, step_schedule,
};
use crate::world::Scenario;
use crate::world::disturbance::Disturbances;
use crate::world::moving::{MovingObstacle, predict};

/// Options of the closed loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedLoopOptions {
    /// Replan every this many control steps (≥ 1).
    pub every: usize,
    /// Length of the short replanning schedule (≥ 2; `replan_steps − 1` reverse steps).
    pub replan_steps: usize,
    /// Do not replan when fewer steps than this remain (≥ 1).
    pub min_horizon: usize,
    /// Steps past T the run may go on while a robot is off its goal (`None`: the world's
    /// `horizon_extension`).
    pub extension: Option<usize>,
    /// Clearance margin (m) of the replans' contact costs (at least the plan's own
    /// `contact.margin`): room for the tracking error a disturbed plant builds up between
    /// two replans. The first plan and the success checks are unchanged.
    pub margin: Real,
    /// Seed of the replanning noise.
    pub seed: u64,
}

/// The replans' default clearance margin (m), chosen by measurement on rect_swap_4 under
/// actuation noise σ = 0.3, replanning every 10 steps: 16 of 20 trials contact-free
/// without a margin, 20 of 20 with 0.3 m (this session's runs; `results/closed_loop.md`
/// has the shipped loop against the one before).
pub const REPLAN_MARGIN: Real = 0.3;

impl ClosedLoopOptions {
    /// The default replanning period of a world with control period `dt`: the control
    /// steps of about one second, `round(1 s / dt)`, at least 1: on rect_swap_4 (dt =
    /// 0.25 s) under model mismatch, with the margin and the extension, a 1 s period
    /// succeeded in 18 of 20 trials against 15 of 20 with a 2.5 s one.
    pub fn every_second(dt: Real) -> usize {
        ((1.0 / dt).round() as usize).max(1)
    }
}

impl Default for ClosedLoopOptions {
    fn default() -> Self {
        ClosedLoopOptions {
            every: 10,
            replan_steps: 10,
            min_horizon: 5,
            extension: None,
            margin: REPLAN_MARGIN,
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
    /// The first plan's horizon T.
    pub horizon: usize,
    /// Control steps executed (T, or more when the run went on past T).
    pub steps_executed: usize,
    /// The most steps past T the run was allowed.
    pub extension_limit: usize,
    /// Why the run ended: `horizon` (T steps, every goal reached or no extension allowed),
    /// `goals reached` (past T, once every robot was at its goal) or `extension limit`
    /// (past T, a robot still off its goal).
    pub ended_by: &'static str,
    /// Where the replans ran: always in this process (robots as entities, also after a
    /// networked first plan), on this backend (a GPU backend's host CPU threads: replans
    /// run step by step, which its device path does not).
    pub replanned_on: String,
}

/// A robot's current plan: controls from `start` on (its horizon × m).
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
    /// Horizon of the first plan, T.
    pub horizon: usize,
    /// The run may not go past this step (T + the extension).
    pub limit: usize,
    /// The shortest replanning horizon while the run may go on (steps).
    pub lookahead: usize,
    /// Options.
    pub opts: ClosedLoopOptions,
    /// Whether this control step starts with a replan.
    pub due: bool,
    /// The step the broadcast's moving-obstacle forecast starts from (its poses are of
    /// steps `forecast_from + 1 …`).
    pub forecast_from: usize,
    /// Whether a moving obstacle has left its forecast so far: from that replan on, every
    /// replan runs [`SURPRISE_FACTOR`] times the replanning schedule.
    pub surprised: bool,
}

/// Once a moving obstacle has left its forecast, replans run this many times the
/// replanning schedule's length: the plans must change more than routine replans do. On
/// the crosswalk with the pedestrian stopping at 3.5 s (`replan --trials 20
/// --obstacle-stop pedestrian:3.5`) the closed loop succeeded in 10 of 20 trials with the
/// routine schedule throughout, 12 with the 3× schedule for the surprise's replan only,
/// 14 with it from the surprise on (this rule) and 15 with it for every replan (`--replan-steps
/// 30`, which also slows the replans of worlds whose obstacles keep to their paths).
pub const SURPRISE_FACTOR: usize = 3;

/// This step's controls, one per robot.
#[derive(Resource, Clone, Debug, Default)]
pub struct Command(pub Vec<Control>);

/// The cycles run so far.
#[derive(Resource, Clone, Debug, Default)]
pub struct CycleLog(pub Vec<ReplanCycle>);

impl LoopClock {
    /// The horizon of a replan at step `t`: the steps left to T, but at least the
    /// look-ahead, and at most the steps left to the limit.
    pub fn replan_horizon(&self) -> usize {
        (self.horizon.saturating_sub(self.t))
            .max(self.lookahead)
            .min(self.limit.saturating_sub(self.t))
    }
}

/// The team's denoising schedules (kept here so the plan system can run them).
#[derive(Resource)]
pub struct TeamSchedules {
    init: EcsSchedule,
    step: EcsSchedule,
}

/// A robot due to replan reads its measured state and sets its horizon: the steps left
/// to T, at least the look-ahead, at most the steps left to the limit.
pub fn sense_system(
    mut clock: ResMut<LoopClock>,
    plant: Res<PlantRes>,
    scripted: Res<Scripted>,
    mut robots: Query<(&RobotId, &mut Private)>,
) {
    let left = clock.replan_horizon();
    // a moving obstacle off the broadcast's forecast makes the team replan at once
    let t = clock.t;
    let surprised = t > clock.forecast_from
        && scripted.0.iter().enumerate().any(|(i, e)| {
            e.poses.get(t - clock.forecast_from - 1).is_some_and(|p| {
                let now = plant.0.obstacle_position(i, t);
                (now[0] - p.x).hypot(now[1] - p.y) > ON_PATH_TOLERANCE
            })
        });
    clock.due = t > 0
        && (t.is_multiple_of(clock.opts.every) || surprised)
        && left >= clock.opts.min_horizon;
    clock.surprised |= clock.due && surprised;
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
    let steps = if clock.surprised {
        SURPRISE_FACTOR * clock.opts.replan_steps
    } else {
        clock.opts.replan_steps
    };
    let schedule = Schedule::new(steps, beta0, beta_t);
    let top = schedule.alpha_bar[schedule.alpha_bar.len() - 1].sqrt();
    let t0 = Instant::now();
    {
        let mut q = world.query::<(&Plan, &Private, &mut Controls)>();
        for (plan, p, mut c) in q.iter_mut(world) {
            let m = p.0.dynamics.control_dim();
            let shift = ((t - plan.start) * m).min(plan.controls.len());
            // the rest of the previous plan, cut or padded with zero controls to the new
            // horizon
            c.0 = plan.controls[shift..].iter().map(|u| top * u).collect();
            c.0.resize(p.0.horizon * m, 0.0);
        }
    }
    let reverse = schedule.reverse_steps();
    let colours = world.resource::<Denoising>().colours;
    if !world.resource::<Scripted>().0.is_empty() {
        let s = observed_obstacles(&world.resource::<PlantRes>().0, t, clock.replan_horizon());
        *world.resource_mut::<Scripted>() = s;
        world.resource_mut::<LoopClock>().forecast_from = t;
    }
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

/// Distance (m) within which an observed moving obstacle counts as following its announced
/// path (beyond it, replans predict its motion from what was observed).
pub const ON_PATH_TOLERANCE: Real = 0.1;

/// The moving obstacles' broadcast entries for a replan at step `t` with horizon `n`:
/// each its announced path while observed on it, else a constant-velocity prediction.
fn observed_obstacles(plant: &Executor, t: usize, n: usize) -> Scripted {
    // the plant's world: the announced paths, as the server knows them
    let sc = plant.scenario();
    Scripted(
        sc.moving_obstacles
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let now = plant.obstacle_position(i, t);
                let said = m.position(t as Real * sc.dt);
                let off = (now[0] - said[0]).hypot(now[1] - said[1]);
                let poses = if off <= ON_PATH_TOLERANCE {
                    m.step_poses(sc.dt, t, n)
                } else {
                    let prev = plant.obstacle_position(i, t.saturating_sub(1));
                    let path = predict(prev, now, t as Real * sc.dt, sc.dt, n as Real * sc.dt);
                    MovingObstacle { path, ..m.clone() }.step_poses(sc.dt, t, n)
                };
                BroadcastEntry::moving_obstacle(m, poses)
            })
            .collect(),
    )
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

/// Whether every robot with a goal is at it and every robot at rest where the world asks
/// for it, in the plant's current (true) state: the closed loop's stop condition past T.
fn arrived(sc: &Scenario, plant: &Executor) -> bool {
    let t = plant.time_step();
    sc.robots.iter().enumerate().all(|(k, r)| {
        let pose = plant.poses()[k][t];
        crate::validation::at_goal(sc, r, &pose).unwrap_or(true)
            && sc.success.at_rest(plant.measured_speed(k)).unwrap_or(true)
    })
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
    // the robots replan with the loop's margin (the plant and the checks keep `sc`)
    let mut planned_sc = sc.clone();
    let c = &mut planned_sc.settings.contact;
    c.margin = c.margin.max(opts.margin);
    spawn_team(
        &mut world,
        &planned_sc,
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
    let extension = opts.extension.unwrap_or(sc.horizon_extension);
    let limit = sc.horizon + extension;
    // a robot that fell behind keeps a plan of at least two replanning periods while the
    // run may go on; without an extension the horizon shrinks to T − t as before
    let lookahead = if extension == 0 {
        0
    } else {
        (2 * opts.every).max(opts.min_horizon)
    };
    world.insert_resource(LoopClock {
        t: 0,
        horizon: sc.horizon,
        limit,
        lookahead,
        opts,
        due: false,
        forecast_from: 0,
        surprised: false,
    });
    world.insert_resource(Command(vec![[0.0; MAX_CONTROL]; sc.robots.len()]));
    world.insert_resource(CycleLog::default());
    world.insert_resource(Betas((sc.diffusion.beta0, sc.diffusion.beta_t)));
    world.insert_resource(TeamSchedules {
        init: init_schedule(),
        step: step_schedule(),
    });
    let mut schedule = control_schedule();
    let mut ended_by = "horizon";
    for t in 0..limit {
        if t >= sc.horizon {
            if arrived(sc, &world.resource::<PlantRes>().0) {
                if t > sc.horizon {
                    ended_by = "goals reached";
                }
                break;
            }
            ended_by = "extension limit";
        }
        schedule.run(&mut world);
    }
    if ended_by == "extension limit" && arrived(sc, &world.resource::<PlantRes>().0) {
        ended_by = "goals reached";
    }
    let steps_executed = world.resource::<LoopClock>().t;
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
        horizon: sc.horizon,
        steps_executed,
        extension_limit: extension,
        ended_by,
    };
    (plant.finish("closed-loop", planned), replanning)
}
