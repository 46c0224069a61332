//! One planning run end to end: build the planner, run it, roll the plan out with every
//! robot's model, validate it, and assemble the [`RunReport`]. The `world` command and the
//! `bench` harness both go through [`plan_world`].

use std::sync::Arc;

use crate::backend::Backend;
use crate::dynamics::State;
use crate::math::{Pose, Real};
use crate::planner::{
    NoProgress, PlannerError, PlannerKind, Progress, build_with_history, run_with_progress,
};
use crate::problem::WorkCounts;
use crate::report::{RunReport, Throughput, Trajectory, Work};
use crate::sim::{Disturbances, execute_open_loop};
use crate::validation::{
    Validation, final_speeds, rollout_team, start_contacts, team_poses, validate,
};
use crate::viewer::{History, Scene};
use crate::world::Scenario;

/// Everything a run produced.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The report (also what `report.json` holds).
    pub report: RunReport,
    /// Poses `x(0) … x(T)` per robot.
    pub poses: Vec<Vec<Pose>>,
    /// The validation verdict.
    pub validation: Validation,
    /// Final controls per robot (`T × m_k`).
    pub controls: Vec<Vec<Real>>,
}

/// Options of [`plan_world_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// Keep every robot's iterate every this many denoising steps (plus the initial noise
    /// and the last) in the report's `history` (0: none; DMBD only).
    pub history_every: usize,
}

/// Plan `scenario` with `planner` (seeded with the scenario's seed), validate, report.
pub fn plan_world(
    scenario: &Scenario,
    planner: PlannerKind,
    backend: Arc<dyn Backend>,
) -> Result<Outcome, PlannerError> {
    plan_world_with(scenario, planner, backend, RunOptions::default())
}

/// The planner seed of attempt `a` (0-based) of a run seeded with `seed`: `seed` itself
/// first, then seeds derived from it (random restarts stay deterministic).
pub fn attempt_seed(seed: u64, a: usize) -> u64 {
    if a == 0 {
        seed
    } else {
        crate::backend::splitmix(seed ^ (a as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93))
    }
}

/// [`plan_world`] with options. Makes up to `scenario.attempts` attempts, each a whole plan
/// with the next [`attempt_seed`], and stops at the first that passes validation; the
/// report is the last attempt's, with time and work summed over all of them.
pub fn plan_world_with(
    scenario: &Scenario,
    planner: PlannerKind,
    backend: Arc<dyn Backend>,
    opts: RunOptions,
) -> Result<Outcome, PlannerError> {
    plan_world_progress(scenario, planner, backend, opts, &NoProgress, None)
}

/// [`plan_world_with`], reporting attempts and denoising steps to `progress`. With
/// `execute`, every attempt's plan is also executed open loop in rapier2d under those
/// disturbances (the report's `execution`), and an attempt counts as a success only when
/// its plan passes validation *and* its execution is contact-free and reaches the goals:
/// a plan that validation accepts but physics contradicts makes the next attempt.
pub fn plan_world_progress(
    scenario: &Scenario,
    planner: PlannerKind,
    backend: Arc<dyn Backend>,
    opts: RunOptions,
    progress: &dyn Progress,
    execute: Option<&Disturbances>,
) -> Result<Outcome, PlannerError> {
    let sc = scenario;
    let attempts = sc.attempts.max(1);
    let mut elapsed = 0.0;
    let mut counts = WorkCounts::default();
    let mut profile: Option<crate::backend::Profile> = None;
    let mut heap: Option<f64> = None;
    let mut attempt_times = Vec::new();
    let mut a = 0;
    loop {
        let seed = attempt_seed(sc.seed, a);
        let mark = crate::memory::heap_mark();
        let mut p = build_with_history(planner, sc, backend.clone(), seed, opts.history_every)?;
        progress.attempt(a + 1, attempts);
        let result = run_with_progress(p.as_mut(), progress);
        if let Some(m) = &mark {
            let mb = crate::memory::heap_peak_mb(m);
            heap = Some(heap.map_or(mb, |h: f64| h.max(mb)));
        }
        if let Some(why) = p.failure() {
            return Err(PlannerError::Device {
                planner: planner.name(),
                why,
            });
        }
        let t_validate = std::time::Instant::now();
        elapsed += result.planning_time_s;
        attempt_times.push(result.planning_time_s);
        counts.add(&result.counts);
        if let Some(q) = p.profile() {
            profile.get_or_insert_with(Default::default).add(&q);
        }
        let stats = p.stats();
        let mut o = outcome_from_plan(
            sc,
            PlanParts {
                planner: p.name().to_string(),
                controls: result.controls,
                iterations: result.iterations,
                planning_time_s: elapsed,
                counts,
                final_cost: stats
                    .last()
                    .map(|s| s.iter().map(|x| x.best_cost).collect())
                    .unwrap_or_default(),
                threads: p.threads(),
                backend: p.backend().to_string(),
            },
        );
        o.report.planner_seed = seed;
        o.report.attempts = a + 1;
        o.report.attempt_times_s = attempt_times.clone();
        o.report.planner_heap_mb = heap;
        if planner == PlannerKind::Dmbd {
            o.report.settings = Some(sc.settings);
            let mut ess: Vec<Real> = stats.iter().flatten().map(|s| s.ess).collect();
            ess.sort_by(|a, b| a.total_cmp(b));
            o.report.ess_median = ess.get(ess.len() / 2).copied();
            o.report.repair_steps = Some(
                result
                    .iterations
                    .saturating_sub(sc.diffusion.steps.saturating_sub(1)),
            );
            o.report.repair_failing = p.repair_failing();
        }
        o.report.profile = profile;
        o.report.gpu = p.gpu_report();
        o.report.history = (opts.history_every > 0)
            .then(|| History::from_controls(sc, opts.history_every, &p.history()));
        let mut ok = o.validation.success;
        if let Some(dist) = execute {
            let ex = execute_open_loop(sc, &o.controls, &o.poses, dist);
            ok &= ex.success;
            o.report.execution = Some(ex);
            o.report.set_executed_motion(sc);
        }
        // a start that already collides fails every attempt the same way: no restarts
        if ok || a + 1 == attempts || !o.report.infeasible_start.is_empty() {
            return Ok(o);
        }
        // a failed attempt's validation (and execution) is part of the time until the
        // result exists
        elapsed += t_validate.elapsed().as_secs_f64();
        a += 1;
    }
}

/// What a planner produced, to be validated and reported by [`outcome_from_plan`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlanParts {
    /// Planner name.
    pub planner: String,
    /// Final controls per robot.
    pub controls: Vec<Vec<Real>>,
    /// Reverse denoising steps run.
    pub iterations: usize,
    /// Planning wall time (s).
    pub planning_time_s: f64,
    /// Work done.
    pub counts: WorkCounts,
    /// Per robot: best candidate cost at the last step.
    pub final_cost: Vec<Real>,
    /// Worker threads.
    pub threads: usize,
    /// Backend name.
    pub backend: String,
}

/// Roll a plan out with every robot's model, validate it and assemble the report (no
/// profile, device, history or communication sections; callers add what they have).
pub fn outcome_from_plan(scenario: &Scenario, parts: PlanParts) -> Outcome {
    let sc = scenario;
    let states = rollout_team(sc, &parts.controls);
    let poses = team_poses(sc, &states);
    let speed = final_speeds(sc, &states);
    let v = validate(sc, &poses, &speed);
    let mut report = RunReport {
        world: sc.name.clone(),
        world_file: sc.source.display().to_string(),
        planner: parts.planner,
        seed: sc.seed,
        planner_seed: sc.seed,
        attempts: 1,
        attempt_times_s: Vec::new(),
        robots: sc.robots.len(),
        robot_names: sc.robots.iter().map(|r| r.name.clone()).collect(),
        horizon: sc.horizon,
        dt: sc.dt,
        denoising_steps: parts.iterations,
        samples_per_robot: sc.robots.iter().map(|r| r.samples).collect(),
        planning_time_s: parts.planning_time_s,
        success: false,
        goal_reached: Vec::new(),
        goal_distance: Vec::new(),
        floor_error: Vec::new(),
        stopped: None,
        collisions: Default::default(),
        cpu_simd: crate::backend::simd_in_use().name(),
        motion: Vec::new(),
        motion_source: "plan",
        makespan_s: None,
        rollouts: parts.counts.rollouts,
        work: Work {
            rollout_steps: parts.counts.rollout_steps,
            pair_checks: parts.counts.pair_checks,
            pairs_evaluated: parts.counts.pair_tests,
            pairs_culled: parts.counts.pairs_culled,
            flops: parts.counts.flops,
        },
        peak_rss_mb: crate::memory::peak_rss_mb(),
        planner_heap_mb: None,
        profile: None,
        throughput: None,
        threads: parts.threads,
        backend: parts.backend,
        backend_reason: None,
        gpu: None,
        final_cost: parts.final_cost,
        settings: None,
        settings_note: None,
        ess_median: None,
        repair_steps: None,
        repair_failing: Vec::new(),
        infeasible_start: start_contacts(sc),
        trajectories: sc
            .robots
            .iter()
            .zip(&parts.controls)
            .zip(&states)
            .map(|((r, u), x)| trajectory(r.dynamics.control_dim(), r, u, x))
            .collect(),
        execution: None,
        replanning: None,
        scene: Scene::new(sc, &poses),
        history: None,
        communication: None,
    };
    report.set_validation(&v);
    report.set_motion(sc, &poses, "plan", &speed);
    Outcome {
        report,
        poses,
        validation: v,
        controls: parts.controls,
    }
}

fn trajectory(m: usize, r: &crate::world::RobotSpec, u: &[Real], x: &[State]) -> Trajectory {
    let n = r.dynamics.state_dim();
    Trajectory {
        name: r.name.clone(),
        dynamics: r.dynamics.kind(),
        state_names: r.dynamics.state_names(),
        controls: u.chunks_exact(m).map(|c| c.to_vec()).collect(),
        states: x.iter().map(|s| s[..n].to_vec()).collect(),
    }
}

/// The plan's achieved throughput: counted GFLOP/s against the machine's arithmetic peak
/// for the kernel build in use (probed for about `seconds / 2` on `threads` workers), and
/// its rollout rate against the same kernel on the world's robots alone (about `seconds`).
pub fn throughput(
    scenario: &Scenario,
    report: &RunReport,
    threads: usize,
    seconds: f64,
) -> Throughput {
    let isolated = crate::backend::cpu::kernel_peak(scenario, threads, seconds);
    let peak = crate::backend::roofline::arithmetic_peak(
        crate::backend::simd_in_use(),
        threads,
        seconds / 2.0,
    );
    let t = report.planning_time_s.max(1e-9);
    let achieved = report.work.rollout_steps as f64 / t;
    let gflops = report.work.flops as f64 / t / 1e9;
    Throughput {
        rollout_steps_per_s: achieved,
        pair_checks_per_s: report.work.pair_checks as f64 / t,
        gflops,
        machine_peak: peak,
        fraction_of_machine_peak: peak.map(|p| gflops / p.gflops.max(1e-9)),
        isolated_kernel_rollout_steps_per_s: isolated,
        fraction_of_isolated_kernel_rate: achieved / isolated.max(1e-9),
    }
}
