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
use crate::cost::Neighbours;
use crate::diffusion::{Schedule, StepParams};
use crate::geometry::Footprint;
use crate::math::{Pose, Real};
use crate::problem::{LocalProblem, WorkCounts};
use crate::settings::Repair;

/// Robot id (index in the team).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RobotId(pub usize);

/// The robot's private problem: nothing else in the world can see its objective.
#[derive(Component, Debug)]
pub struct Private(pub LocalProblem);

/// The robot's current iterate `Y_k` (`T × m`, row-major).
#[derive(Component, Clone, Debug, Default)]
pub struct Controls(pub Vec<Real>);

/// A robot's own repair state: how many rounds in a row, the current one included, its
/// part of the plan has failed the repair check so that it repairs (0: it does not repair
/// this round; only robots that repair update in a repair round), and how many checks in a
/// row it has failed. The counts set the noise level its round starts from
/// ([`Repair::deepening_rounds`], [`Repair::depth`]).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Conflict {
    /// Rounds in a row it has repaired, this one included.
    pub streak: usize,
    /// Checks in a row its part has failed, the last one included (whether it repairs or
    /// yields): what deepens it under [`Repair::deepen_while_failing`].
    pub failed: usize,
}

impl Conflict {
    /// Whether the robot repairs the current round.
    pub fn repairs(&self) -> bool {
        self.streak > 0
    }
}

/// Per-robot working memory: candidate buffers and the neighbours of this step.
#[derive(Component, Debug, Default)]
pub struct Workspace {
    /// Candidate buffers.
    pub scratch: Scratch,
    /// Other robots prepared from the current broadcast.
    pub neighbours: Neighbours,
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

pub use crate::broadcast::{Broadcast, BroadcastEntry, Scripted};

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
    /// Gauss–Seidel colour groups (1: Jacobi): robot k updates in sub-round `k mod colours`.
    pub colours: usize,
    /// The sub-round of the current step (0 … colours − 1).
    pub phase: usize,
    /// The repair phase after the schedule's M − 1 steps.
    pub repair: Repair,
    /// Repair rounds begun.
    pub round: usize,
    /// Steps done in the current repair round.
    pub round_step: usize,
    /// Steps of the current repair round: the deepest restart of the robots that repair
    /// it (the noise level index its first step runs at).
    pub round_depth: usize,
    /// Whether every robot repairs the current round from the schedule's first noise level
    /// ([`Repair::restart_stalled`]).
    pub team_restart: bool,
    /// The first repair check the next stall is counted from (the phase's first, or the one
    /// after the last team restart): an index into [`StepLog::repair_failing`].
    pub stall_from: usize,
    /// Whether the run is over: the schedule is done and the repair phase (if any) ended.
    pub finished: bool,
}

impl Denoising {
    /// The reverse process of `schedule` from its first step, seeded with `seed`, in
    /// `colours` sub-rounds per step.
    pub fn new(schedule: Schedule, seed: u64, colours: usize) -> Self {
        Denoising {
            schedule,
            step: 0,
            seed,
            colours: colours.max(1),
            phase: 0,
            repair: Repair::default(),
            round: 0,
            round_step: 0,
            round_depth: 0,
            team_restart: false,
            stall_from: 0,
            finished: false,
        }
    }

    /// With a repair phase of `repair` after the schedule.
    pub fn with_repair(mut self, repair: Repair) -> Self {
        // a round cannot run more steps than the schedule has
        self.repair = Repair {
            steps: repair.steps.min(self.schedule.reverse_steps()),
            ..repair
        };
        self.round_depth = self.repair.steps;
        self
    }

    /// Whether the schedule's M − 1 steps are done (the repair phase, if any, is on).
    pub fn in_repair(&self) -> bool {
        self.step >= self.schedule.reverse_steps()
    }

    /// The noise level index a robot's repair round starts from in its repair state
    /// ([`Repair::depth`] on this schedule, of the rounds in a row it has repaired, or with
    /// [`Repair::deepen_while_failing`] of the checks in a row it has failed).
    fn robot_depth(&self, conflict: &Conflict) -> usize {
        let rounds = self
            .repair
            .deepening_rounds(conflict.streak, conflict.failed);
        self.repair.depth(rounds, self.schedule.reverse_steps())
    }

    /// The noise level index of the current repair step: the round's depth down to 1.
    fn round_index(&self) -> usize {
        self.round_depth - self.round_step
    }

    /// The parameters of the current step: the schedule's, or in a repair round its tail
    /// from index `round_depth` down to 1.
    pub fn params(&self) -> StepParams {
        if self.in_repair() {
            self.schedule.plain_at_index(self.round_index(), self.step)
        } else {
            self.schedule.step(self.step)
        }
    }

    /// Whether robot `index` updates in the current sub-round (`conflict`: its repair
    /// state; in a repair round only robots that repair it update, each from the step
    /// whose noise level index is its own depth on).
    pub fn updates(&self, index: usize, conflict: &Conflict) -> bool {
        (self.colours == 1 || index % self.colours == self.phase)
            && (!self.in_repair()
                || (conflict.repairs()
                    && (self.team_restart || self.round_index() <= self.robot_depth(conflict))))
    }

    /// The most steps a run can take: the schedule and every repair round.
    pub fn max_steps(&self) -> usize {
        self.repair.max_run_steps(self.schedule.reverse_steps())
    }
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
    /// Robots whose own check failed, at each repair check (the first after the schedule,
    /// then one after every round but the last): how the repair phase converged.
    pub repair_failing: Vec<usize>,
}

/// Server side: public robot information needed to build the broadcast.
#[derive(Resource, Clone, Debug)]
pub struct Roster(pub Vec<(String, Footprint)>);

/// After the schedule's last step and after each repair round (so at the start of the
/// next), every robot checks its own part of the plan against
/// the broadcast ([`LocalProblem::check_plan`]) and raises its
/// multipliers of what it still touches by the repair's growth; a robot that fails restarts from its plan
/// clamped to its actuator box, at the round's first noise level. The phase ends when no
/// robot fails or every round has run.
pub fn repair_check_system(
    mut robots: Query<(&RobotId, &mut Private, &mut Controls, &mut Conflict)>,
    broadcast: Res<Broadcast>,
    mut den: ResMut<Denoising>,
    mut log: ResMut<StepLog>,
) {
    if den.finished || !den.in_repair() || den.round_step != 0 || den.phase != 0 {
        return;
    }
    // the history ends with the plan, whenever the run ends
    let finish =
        |den: &mut Denoising,
         log: &mut StepLog,
         robots: &Query<(&RobotId, &mut Private, &mut Controls, &mut Conflict)>| {
            den.finished = true;
            if log.history_every > 0 && log.history.last().is_none_or(|h| h.0 != den.step) {
                let mut rows: Vec<_> = robots
                    .iter()
                    .map(|(id, _, c, _)| (id.0, c.0.clone()))
                    .collect();
                rows.sort_by_key(|r| r.0);
                log.history
                    .push((den.step, rows.into_iter().map(|r| r.1).collect()));
            }
        };
    if den.round >= den.repair.rounds {
        finish(&mut den, &mut log, &robots);
        return;
    }
    let mut failing = 0;
    // the round runs from its deepest robot's noise level (`steps` when none deepens)
    let mut depth = den.repair.steps;
    for (_, mut p, mut c, mut conflict) in robots.iter_mut() {
        let p = &mut p.0;
        if let Some(t) = den.repair.temperature {
            p.settings.temperature = t;
        }
        let own = broadcast
            .robots
            .get(p.index)
            .map(|e| e.poses.as_slice())
            .unwrap_or(&[]);
        let check = p.check_plan(own, &broadcast, p.checked_final_speed(&c.0));
        let repairs = if den.repair.yield_by_index {
            let even = den.round.is_multiple_of(2);
            check.goal_missed
                || check.moving
                || check.obstacles
                || check.outside
                || check
                    .robots
                    .iter()
                    .any(|&j| if even { j < p.index } else { j > p.index })
        } else {
            check.failed()
        };
        let any_failed = check.failed();
        let swept = den.repair.swept_poses(p.check_substeps);
        if check.between_steps && swept > 0 {
            p.sweep_contacts(swept);
        }
        p.raise_end_multipliers(&check, den.repair.growth);
        p.update_multipliers(&check, &den.repair, own, &broadcast);
        failing += usize::from(any_failed);
        conflict.streak = if repairs { conflict.streak + 1 } else { 0 };
        conflict.failed = if any_failed { conflict.failed + 1 } else { 0 };
        if repairs {
            depth = depth.max(den.robot_depth(&conflict));
            clamp_to_box(p, &mut c.0);
        }
    }
    den.round_depth = depth;
    log.repair_failing.push(failing);
    if failing == 0 || den.repair.stalled(&log.repair_failing) {
        finish(&mut den, &mut log, &robots);
        return;
    }
    den.team_restart = den.repair.restarts(&log.repair_failing[den.stall_from..]);
    if den.team_restart {
        // every robot re-plans from the first noise level, its multipliers kept; the next
        // stall is counted from the next check on
        den.stall_from = log.repair_failing.len();
        den.round_depth = den.schedule.reverse_steps();
        for (_, p, mut c, mut conflict) in robots.iter_mut() {
            if !conflict.repairs() {
                conflict.streak = 1;
                clamp_to_box(&p.0, &mut c.0);
            }
        }
    }
}

/// A robot's plan clamped to its actuator box (what the model applies anyway), so that a
/// repair round's noise acts on every control.
fn clamp_to_box(p: &LocalProblem, u: &mut [Real]) {
    let m = p.control_dim();
    let lim = p.control_limits();
    for (j, u) in u.iter_mut().enumerate() {
        let l = lim[j % m];
        *u = u.clamp(-l, l);
    }
}

/// During the reverse process, when the settings' multipliers are due, every robot checks
/// its own broadcast trajectory against the others' and raises its multipliers of what it
/// touches ([`crate::settings::Multipliers`]).
pub fn multiplier_system(
    mut robots: Query<&mut Private>,
    broadcast: Res<Broadcast>,
    den: Res<Denoising>,
) {
    // `advance_system` has run: the step just finished is `den.step − 1`
    if den.finished || den.phase != 0 || den.step == 0 || den.step > den.schedule.reverse_steps() {
        return;
    }
    for mut p in robots.iter_mut() {
        let p = &mut p.0;
        let m = p.settings.multipliers;
        if !m.due(den.step - 1, den.schedule.reverse_steps()) {
            continue;
        }
        let own = broadcast
            .robots
            .get(p.index)
            .map(|e| e.poses.as_slice())
            .unwrap_or(&[]);
        // only the contacts count here: no final speed
        let check = p.check_plan(own, &broadcast, None);
        let team = broadcast.robots.len();
        let check = p.persistent_contacts(&check, m.persist, team);
        p.raise_multipliers(&check, m.growth, false, team);
    }
}

/// Every robot prepares its neighbours and the backend denoises all robots.
pub fn denoise_system(
    mut robots: Query<(&Private, &mut Controls, &mut Workspace, &Conflict)>,
    broadcast: Res<Broadcast>,
    den: Res<Denoising>,
    backend: Res<BackendRes>,
    roster: Res<Roster>,
    mut log: ResMut<StepLog>,
) {
    if den.finished {
        return;
    }
    let params = den.params();
    let t0 = std::time::Instant::now();
    let mut rows: Vec<_> = robots
        .iter_mut()
        .filter(|(p, _, _, c)| den.updates(p.0.index, c))
        .map(|(p, c, w, _)| (p, c, w))
        .collect();
    rows.sort_by_key(|(p, _, _)| p.0.index);
    let team = roster.0.len();
    let ids: Vec<usize> = rows.iter().map(|(p, _, _)| p.0.index).collect();
    let mut jobs: Vec<RobotJob<'_>> = rows
        .iter_mut()
        .map(|(p, c, w)| {
            let ws = &mut **w;
            // the ramp's last multiplier holds through the repair phase
            let main = den.schedule.reverse_steps();
            ws.neighbours =
                p.0.neighbours_at_step(&broadcast, den.step.min(main - 1), main);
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
    if den.phase == 0 {
        // robots that do not update this step keep their last statistics
        let row = log
            .steps
            .last()
            .cloned()
            .unwrap_or_else(|| vec![RobotStepStats::default(); team]);
        log.steps.push(row);
    }
    if let Some(row) = log.steps.last_mut() {
        for (k, st) in ids.into_iter().zip(outcome.robots) {
            if let Some(slot) = row.get_mut(k) {
                *slot = st;
            }
        }
    }
}

/// Every robot rolls out its iterate and sends it to the server.
pub fn publish_system(
    robots: Query<(&Private, &Controls, &Conflict)>,
    den: Res<Denoising>,
    mut transport: ResMut<TransportRes>,
    mut log: ResMut<StepLog>,
) {
    if den.finished {
        return;
    }
    let t0 = std::time::Instant::now();
    let mut rows: Vec<_> = robots
        .iter()
        .filter(|(p, _, c)| den.updates(p.0.index, c))
        .collect();
    rows.sort_by_key(|(p, _, _)| p.0.index);
    for (p, c, _) in rows {
        transport.0.send(RobotUpdate {
            robot: p.0.index,
            step: den.step,
            poses: p.0.rollout_poses(&c.0),
        });
    }
    log.profile.broadcast_s += t0.elapsed().as_secs_f64();
}

/// Every robot rolls out its initial iterate and sends it to the server (before the
/// first step).
pub fn publish_all_system(
    robots: Query<(&Private, &Controls)>,
    mut transport: ResMut<TransportRes>,
    mut log: ResMut<StepLog>,
) {
    let t0 = std::time::Instant::now();
    let mut rows: Vec<_> = robots.iter().collect();
    rows.sort_by_key(|(p, _)| p.0.index);
    for (p, c) in rows {
        transport.0.send(RobotUpdate {
            robot: p.0.index,
            step: 0,
            poses: p.0.rollout_poses(&c.0),
        });
    }
    log.profile.broadcast_s += t0.elapsed().as_secs_f64();
}

/// The server collects the updates into the next broadcast.
pub fn aggregate_system(
    mut transport: ResMut<TransportRes>,
    roster: Res<Roster>,
    scripted: Option<Res<Scripted>>,
    mut broadcast: ResMut<Broadcast>,
) {
    let updates = transport.0.drain();
    let n = roster.0.len();
    let moving = scripted.as_ref().map_or(0, |s| s.0.len());
    let mut changed = false;
    if broadcast.robots.len() != n + moving {
        broadcast.robots = roster
            .0
            .iter()
            .map(|(name, fp)| BroadcastEntry::new(name.clone(), *fp, Vec::new()))
            .collect();
    }
    if let Some(s) = &scripted
        && (s.is_changed() || broadcast.robots.len() != n + moving)
    {
        // the moving obstacles' entries follow the robots'
        broadcast.robots.truncate(n);
        broadcast.robots.extend(s.0.iter().cloned());
        changed = true;
    }
    for u in updates {
        if let Some(e) = broadcast.robots.get_mut(u.robot).filter(|_| u.robot < n) {
            *e = BroadcastEntry::new(std::mem::take(&mut e.name), e.footprint, u.poses);
            broadcast.step = u.step;
            changed = true;
        }
    }
    if changed {
        broadcast.reindex();
    }
}

/// Advance the sub-round, and after the last one the step counter; keep history if asked.
pub fn advance_system(
    mut den: ResMut<Denoising>,
    mut log: ResMut<StepLog>,
    robots: Query<(&RobotId, &Controls)>,
) {
    if den.finished {
        return;
    }
    den.phase += 1;
    if den.phase < den.colours {
        return;
    }
    den.phase = 0;
    if den.in_repair() {
        den.round_step += 1;
        if den.round_step == den.round_depth {
            den.round_step = 0;
            den.round += 1;
        }
    }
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

/// The schedule of one sub-round of a denoising step (the whole step with one colour):
/// denoise → publish → aggregate → advance → repair check. [`run_denoising_step`] runs a
/// whole step.
pub fn step_schedule() -> EcsSchedule {
    let mut s = bevy_ecs::schedule::Schedule::default();
    s.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    s.add_systems(
        (
            denoise_system,
            publish_system,
            aggregate_system,
            advance_system,
            multiplier_system,
            repair_check_system,
        )
            .chain(),
    );
    s
}

/// The schedule run once before denoising: robots publish their initial iterates.
pub fn init_schedule() -> EcsSchedule {
    let mut s = bevy_ecs::schedule::Schedule::default();
    s.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    s.add_systems((publish_all_system, aggregate_system).chain());
    s
}

/// Run one denoising step of the team in `world`: [`step_schedule`] once per colour group
/// (sub-round) of the [`Denoising`] resource.
pub fn run_denoising_step(world: &mut World, schedule: &mut EcsSchedule) {
    let colours = world.resource::<Denoising>().colours;
    for _ in 0..colours {
        schedule.run(world);
    }
}

/// bevy's schedule type (named apart from the noise [`Schedule`]).
pub type EcsSchedule = bevy_ecs::schedule::Schedule;
