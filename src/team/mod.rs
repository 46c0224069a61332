//! Robots as bevy_ecs entities, the server's aggregation, and the messages between them.
//!
//! A robot entity holds only its own [`Private`] problem, its [`Controls`] and its
//! [`Workspace`]. Each denoising step runs three systems in order:
//! 1. [`denoise_system`]: every robot prepares its neighbours from the [`Broadcast`] and
//!    the [`BackendRes`] denoises all robots in parallel;
//! 2. [`publish_system`]: every robot rolls out its new controls with its own model and
//!    sends a [`RobotUpdate`] through the [`Transport`];
//! 3. [`aggregate_system`]: the server collects the updates into the next [`Broadcast`].
//!
//! Robots see each other only through the broadcast (pose trajectories, footprints,
//! names), as in the paper's Assumption 1.

use std::sync::Arc;

use bevy_ecs::prelude::*;

use crate::backend::{Backend, Profile, RobotJob, RobotStepStats, Scratch};
use crate::cost::Neighbour;
use crate::diffusion::Schedule;
use crate::geometry::Footprint;
use crate::math::{Pose, Real};
use crate::problem::{LocalProblem, WorkCounts};

/// Robot id (index in the team).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RobotId(pub usize);

/// The robot's private problem: nothing else in the world can see its objective.
#[derive(Component, Debug)]
pub struct Private(pub LocalProblem);

/// The robot's current iterate `Y_k` (`T × m`, row-major).
#[derive(Component, Clone, Debug, Default)]
pub struct Controls(pub Vec<Real>);

/// Per-robot working memory: candidate buffers and the neighbours of this step.
#[derive(Component, Debug, Default)]
pub struct Workspace {
    /// Candidate buffers.
    pub scratch: Scratch,
    /// Other robots prepared from the current broadcast.
    pub neighbours: Vec<Neighbour>,
}

/// What a robot sends the server after a step.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotUpdate {
    /// Sender.
    pub robot: usize,
    /// Denoising step the trajectory belongs to.
    pub step: usize,
    /// Poses `x(1) … x(T)` of the rolled-out iterate.
    pub poses: Vec<Pose>,
}

/// One robot's entry in the broadcast: public information only.
#[derive(Clone, Debug, PartialEq)]
pub struct BroadcastEntry {
    /// Robot name.
    pub name: String,
    /// Footprint.
    pub footprint: Footprint,
    /// Poses `x(1) … x(T)`.
    pub poses: Vec<Pose>,
}

/// What the server publishes each step: every robot's pose trajectory.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct Broadcast {
    /// Step the trajectories belong to.
    pub step: usize,
    /// One entry per robot, by id.
    pub robots: Vec<BroadcastEntry>,
}

/// Carries robot updates to the server. In-process today; a networked engine later.
pub trait Transport: Send + Sync {
    /// A robot sends its update.
    fn send(&mut self, update: RobotUpdate);
    /// The server takes every update received so far.
    fn drain(&mut self) -> Vec<RobotUpdate>;
}

/// A transport that hands messages over in memory.
#[derive(Debug, Default)]
pub struct InProcess {
    queue: Vec<RobotUpdate>,
}

impl Transport for InProcess {
    fn send(&mut self, update: RobotUpdate) {
        self.queue.push(update);
    }

    fn drain(&mut self) -> Vec<RobotUpdate> {
        std::mem::take(&mut self.queue)
    }
}

/// The transport as a resource.
#[derive(Resource)]
pub struct TransportRes(pub Box<dyn Transport>);

/// The backend as a resource.
#[derive(Resource, Clone)]
pub struct BackendRes(pub Arc<dyn Backend>);

/// Where the reverse process is.
#[derive(Resource, Clone, Debug)]
pub struct Denoising {
    /// The schedule.
    pub schedule: Schedule,
    /// Steps done so far.
    pub step: usize,
    /// Planner seed.
    pub seed: u64,
}

/// Accumulated statistics of the run.
#[derive(Resource, Clone, Debug, Default)]
pub struct StepLog {
    /// Work done.
    pub counts: WorkCounts,
    /// Time per phase.
    pub profile: Profile,
    /// Per step, per robot statistics.
    pub steps: Vec<Vec<RobotStepStats>>,
    /// Controls of every robot after selected steps (`--history`).
    pub history: Vec<(usize, Vec<Vec<Real>>)>,
    /// Keep the controls every this many steps (0: never).
    pub history_every: usize,
}

/// Server side: public robot information needed to build the broadcast.
#[derive(Resource, Clone, Debug)]
pub struct Roster(pub Vec<(String, Footprint)>);

/// Every robot prepares its neighbours and the backend denoises all robots.
pub fn denoise_system(
    mut robots: Query<(&Private, &mut Controls, &mut Workspace)>,
    broadcast: Res<Broadcast>,
    den: Res<Denoising>,
    backend: Res<BackendRes>,
    mut log: ResMut<StepLog>,
) {
    let params = den.schedule.step(den.step);
    let t0 = std::time::Instant::now();
    let mut rows: Vec<_> = robots.iter_mut().collect();
    rows.sort_by_key(|(p, _, _)| p.0.index);
    let mut jobs: Vec<RobotJob<'_>> = rows
        .iter_mut()
        .map(|(p, c, w)| {
            let ws = &mut **w;
            ws.neighbours = p.0.neighbours(&broadcast);
            RobotJob {
                problem: &p.0,
                controls: &mut c.0,
                neighbours: &ws.neighbours,
                scratch: &mut ws.scratch,
                seed: den.seed,
            }
        })
        .collect();
    log.profile.broadcast_s += t0.elapsed().as_secs_f64();
    let outcome = backend.0.denoise_step(&mut jobs, &params);
    log.counts.add(&outcome.counts);
    log.profile.add(&outcome.profile);
    log.steps.push(outcome.robots);
}

/// Every robot rolls out its iterate and sends it to the server.
pub fn publish_system(
    robots: Query<(&Private, &Controls)>,
    den: Res<Denoising>,
    mut transport: ResMut<TransportRes>,
    mut log: ResMut<StepLog>,
) {
    let t0 = std::time::Instant::now();
    let mut rows: Vec<_> = robots.iter().collect();
    rows.sort_by_key(|(p, _)| p.0.index);
    for (p, c) in rows {
        transport.0.send(RobotUpdate {
            robot: p.0.index,
            step: den.step,
            poses: p.0.rollout_poses(&c.0),
        });
    }
    log.profile.broadcast_s += t0.elapsed().as_secs_f64();
}

/// The server collects the updates into the next broadcast.
pub fn aggregate_system(
    mut transport: ResMut<TransportRes>,
    roster: Res<Roster>,
    mut broadcast: ResMut<Broadcast>,
) {
    let updates = transport.0.drain();
    if broadcast.robots.len() != roster.0.len() {
        broadcast.robots = roster
            .0
            .iter()
            .map(|(name, fp)| BroadcastEntry {
                name: name.clone(),
                footprint: *fp,
                poses: Vec::new(),
            })
            .collect();
    }
    for u in updates {
        if let Some(e) = broadcast.robots.get_mut(u.robot) {
            e.poses = u.poses;
            broadcast.step = u.step;
        }
    }
}

/// Advance the step counter and keep history if asked.
pub fn advance_system(
    mut den: ResMut<Denoising>,
    mut log: ResMut<StepLog>,
    robots: Query<(&RobotId, &Controls)>,
) {
    den.step += 1;
    if log.history_every > 0
        && (den.step.is_multiple_of(log.history_every) || den.step == den.schedule.reverse_steps())
    {
        let mut rows: Vec<_> = robots.iter().map(|(id, c)| (id.0, c.0.clone())).collect();
        rows.sort_by_key(|r| r.0);
        let step = den.step;
        log.history
            .push((step, rows.into_iter().map(|r| r.1).collect()));
    }
}

/// The schedule of one denoising step: denoise → publish → aggregate → advance.
pub fn step_schedule() -> Schedule2 {
    let mut s = bevy_ecs::schedule::Schedule::default();
    s.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    s.add_systems(
        (
            denoise_system,
            publish_system,
            aggregate_system,
            advance_system,
        )
            .chain(),
    );
    s
}

/// The schedule run once before denoising: robots publish their initial iterates.
pub fn init_schedule() -> Schedule2 {
    let mut s = bevy_ecs::schedule::Schedule::default();
    s.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    s.add_systems((publish_system, aggregate_system).chain());
    s
}

/// bevy's schedule type (named apart from the noise [`Schedule`]).
pub type Schedule2 = bevy_ecs::schedule::Schedule;
