//! Run reports: the JSON schema ([`RunReport`]), the human summary, SVG pictures
//! ([`svg`]) and the JSON layout ([`json`]).

pub mod csv;
pub mod json;
pub mod svg;

use serde::Serialize;

use crate::math::{Pose, Real};
use crate::validation::{Collisions, RobotMotion, Validation};

/// Per-robot trajectory in the report.
#[derive(Clone, Debug, Serialize)]
pub struct Trajectory {
    /// Robot name.
    pub name: String,
    /// Dynamics model.
    pub dynamics: &'static str,
    /// Names of the state entries.
    pub state_names: &'static [&'static str],
    /// Controls `u(0) … u(T−1)` as planned (unclipped; the model clips).
    pub controls: Vec<Vec<Real>>,
    /// States `x(0) … x(T)`.
    pub states: Vec<Vec<Real>>,
}

/// Work counts in the report.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Work {
    /// Single-robot dynamics steps of candidates.
    pub rollout_steps: u64,
    /// Robot–robot pair checks after culling (per candidate, neighbour and step).
    pub pair_checks: u64,
    /// (Candidate group of 16, neighbour, step) triples whose exact checks ran (lane
    /// kernel).
    pub pairs_evaluated: u64,
    /// (Candidate group, neighbour, step) triples culled without an exact check: by the
    /// broadcast's per-step grid or the group's bounding box (lane kernel).
    pub pairs_culled: u64,
    /// f32 operations the CPU lane kernels executed, candidate noise included
    /// ([`crate::backend::flops`]; 0 for the GPU backend and remote robots).
    pub flops: u64,
}

/// Achieved throughput of a plan next to the machine's measured arithmetic peak.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Throughput {
    /// Candidate dynamics steps per second of planning wall time.
    pub rollout_steps_per_s: f64,
    /// Robot–robot pair checks (after culling) per second.
    pub pair_checks_per_s: f64,
    /// f32 operations the CPU kernels executed (counted by [`crate::backend::flops`]) per
    /// second of planning wall time, in GFLOP/s.
    pub gflops: f64,
    /// The machine's arithmetic peak for the kernel build that ran, on the plan's worker
    /// threads, measured right after the plan ([`crate::backend::roofline`]).
    pub machine_peak: Option<crate::backend::roofline::Peak>,
    /// `gflops / machine_peak.gflops`.
    pub fraction_of_machine_peak: Option<f64>,
    /// Steps per second of the same kernel on the same robots with no other robots and
    /// random candidates, all threads busy, measured right after the plan (how much the
    /// plan's neighbours, sampling and reductions cost; not a peak of the machine).
    pub isolated_kernel_rollout_steps_per_s: f64,
    /// `rollout_steps_per_s / isolated_kernel_rollout_steps_per_s`.
    pub fraction_of_isolated_kernel_rate: f64,
}

/// The device of a GPU plan, as the backend reports it (re-exported: `report.json`'s `gpu`).
pub use crate::backend::GpuReport;

/// The report of one `world` run (`report.json`).
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// World name.
    pub world: String,
    /// World file.
    pub world_file: String,
    /// Planner name.
    pub planner: String,
    /// The run's seed: the initial conditions of randomised worlds, and the planner seed
    /// of the first attempt.
    pub seed: u64,
    /// Planner seed of the attempt whose plan this is (`seed` on the first attempt).
    pub planner_seed: u64,
    /// Planning attempts made (random restarts after a plan failed validation or, executed
    /// open loop, its execution; up to the world's `attempts`); `planning_time_s`, `rollouts`
    /// and `work` cover all of them.
    pub attempts: usize,
    /// Each attempt's planning wall time (s), in order: what one plan costs, where
    /// `planning_time_s` is their sum (plus the failed attempts' validation).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub attempt_times_s: Vec<f64>,
    /// Number of robots.
    pub robots: usize,
    /// Robot names, in id order.
    pub robot_names: Vec<String>,
    /// Horizon T.
    pub horizon: usize,
    /// dt (s).
    pub dt: Real,
    /// Reverse denoising steps run (M − 1).
    pub denoising_steps: usize,
    /// Samples per robot.
    pub samples_per_robot: Vec<usize>,
    /// Wall clock from the planner call until the final controls exist (s).
    pub planning_time_s: f64,
    /// Model validation passed.
    pub success: bool,
    /// Per robot: goal reached (null: the robot has no goal).
    pub goal_reached: Vec<Option<bool>>,
    /// Per robot: final planar goal distance (m).
    pub goal_distance: Vec<Option<Real>>,
    /// Per robot: final floor error (m), for 3-D goals.
    pub floor_error: Vec<Option<Real>>,
    /// Per robot: whether the plan ends at rest (absent: the world sets no final-speed
    /// tolerance; the speeds are in `motion`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<Vec<bool>>,
    /// Collision counts and contacts.
    pub collisions: Collisions,
    /// The build of the CPU kernels that ran (`avx512`, `avx2`, `portable`; `--simd`).
    pub cpu_simd: &'static str,
    /// Per robot: time to goal, path length, final speed and closest approaches — of the
    /// executed trajectory when an execution ran (`motion_source` `executed`), else of the
    /// plan (`plan`).
    pub motion: Vec<RobotMotion>,
    /// Which trajectory `motion` and `makespan_s` describe: `plan` or `executed`.
    pub motion_source: &'static str,
    /// The team's makespan: the latest time to goal of the robots with goals (s); `None`
    /// when one of them ends outside its goal.
    pub makespan_s: Option<Real>,
    /// Candidate trajectories evaluated.
    pub rollouts: u64,
    /// Other work counts.
    pub work: Work,
    /// Peak resident set of the process after the plan (MB; Linux, else null).
    pub peak_rss_mb: Option<f64>,
    /// The planner's own memory: the most heap its construction and planning calls had
    /// allocated at once, above what was in use before (MB, the largest over attempts;
    /// host memory only, no device buffers; the `dmbd` binary's counting allocator, null
    /// in other programs).
    pub planner_heap_mb: Option<f64>,
    /// Where the planning time went (DMBD).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<crate::backend::Profile>,
    /// Achieved throughput against the measured kernel peak (`world` command only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub throughput: Option<Throughput>,
    /// Worker threads.
    pub threads: usize,
    /// Backend.
    pub backend: String,
    /// Why this backend ran (what `--backend auto` found).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backend_reason: Option<String>,
    /// The GPU and its traffic, for plans that ran on a device.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu: Option<GpuReport>,
    /// Per robot: best candidate cost at the last denoising step.
    pub final_cost: Vec<Real>,
    /// DMBD: the settings the plan used (`paper`, `scale` or a custom mix; see README).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settings: Option<crate::settings::DmbdSettings>,
    /// What the run changed of the world's settings, and why (e.g. over zenoh).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settings_note: Option<String>,
    /// DMBD: median effective sample size `1/Σw²` of the softmax weights over every
    /// robot and denoising step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ess_median: Option<Real>,
    /// DMBD: denoising steps of the repair phase (past the schedule's M − 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub repair_steps: Option<usize>,
    /// DMBD: robots that failed their own plan check at each check of the repair phase
    /// (after the schedule, then after every round but the last; empty: no repair phase).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub repair_failing: Vec<usize>,
    /// Contacts the world's initial conditions already have at t = 0 (robot × robot on one
    /// floor, robot × `obstacle[i]`): no plan can succeed from such a start, and the bench
    /// counts its trials as infeasible, not as planner failures.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub infeasible_start: Vec<String>,
    /// Per-robot trajectories.
    pub trajectories: Vec<Trajectory>,
    /// The plan executed in rapier2d (absent with `--execute none`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub execution: Option<crate::sim::Execution>,
    /// Closed-loop replanning cycles (`--execute closed-loop`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replanning: Option<crate::sim::closed_loop::Replanning>,
    /// What the viewer draws: the world and the planned poses (`dmbd view` reads it back).
    pub scene: crate::viewer::Scene,
    /// Kept denoising iterates (`world --history`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub history: Option<crate::viewer::History>,
    /// What crossed the network, for plans whose robots ran as separate processes
    /// (`world --transport zenoh`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub communication: Option<crate::net::server::Communication>,
}

impl RunReport {
    /// Describe trajectories `poses` (`plan` or `executed`, per `source`) in `motion` and
    /// `makespan_s`, with final speeds `final_speed` (m/s).
    pub fn set_motion(
        &mut self,
        sc: &crate::world::Scenario,
        poses: &[Vec<Pose>],
        source: &'static str,
        final_speed: &[Real],
    ) {
        let moving =
            crate::validation::announced_positions(sc, poses.first().map_or(0, |p| p.len()));
        self.set_motion_with(sc, poses, source, final_speed, &moving);
    }

    /// [`Self::set_motion`] with the moving obstacles at `moving` (per obstacle, `[x, y]`
    /// at every step of `poses`).
    pub fn set_motion_with(
        &mut self,
        sc: &crate::world::Scenario,
        poses: &[Vec<Pose>],
        source: &'static str,
        final_speed: &[Real],
        moving: &[Vec<[Real; 2]>],
    ) {
        self.motion = crate::validation::robot_motions(sc, poses, final_speed, moving);
        self.motion_source = source;
        self.makespan_s = makespan(sc, &self.motion);
    }

    /// Describe the executed trajectories in `motion` (after `execution` was set; no-op
    /// without one): final speeds as the execution measured them.
    pub fn set_executed_motion(&mut self, sc: &crate::world::Scenario) {
        let Some(ex) = &self.execution else {
            return;
        };
        let poses: Vec<Vec<Pose>> = ex
            .poses
            .iter()
            .map(|p| {
                p.iter()
                    .map(|q| Pose {
                        x: q[0],
                        y: q[1],
                        theta: q[2],
                        z: q[3],
                    })
                    .collect()
            })
            .collect();
        let speed = ex.final_speed.clone();
        let moving = ex.moving_obstacles.clone();
        self.set_motion_with(sc, &poses, "executed", &speed, &moving);
    }

    /// Copy a validation's verdict into the report.
    pub fn set_validation(&mut self, v: &Validation) {
        self.success = v.success;
        self.goal_reached = v.goal_reached.clone();
        self.goal_distance = v.goal_distance.clone();
        self.floor_error = v.floor_error.clone();
        self.stopped = v.stopped.iter().copied().collect();
        self.collisions = v.collisions.clone();
    }

    /// JSON text of the report (indented; numeric rows on one line, see [`json::pretty`]).
    pub fn to_json(&self) -> String {
        json::pretty(&serde_json::to_string(self).expect("reports always serialise"))
    }

    /// The human summary: what a robotics user asks first (verdict, per robot time to goal,
    /// path length, final speed, closest approaches, the team's makespan, contacts), then
    /// with `verbose` the planner's internals (backend, samples, work, profile, throughput).
    pub fn human(&self, verbose: bool) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "world      {} ({}) · {} robot{} · horizon {} steps of {} s ({} s)",
            self.world,
            self.world_file,
            self.robots,
            if self.robots == 1 { "" } else { "s" },
            self.horizon,
            self.dt,
            crate::math::num(self.horizon as Real * self.dt)
        );
        let _ = writeln!(
            s,
            "planned    in {:.2} s · {} · seed {} · backend {}, {} thread{}",
            self.planning_time_s,
            self.planner,
            self.seed,
            self.backend,
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        );
        if self.attempts > 1 {
            let _ = writeln!(
                s,
                "attempts   {} (random restarts after a plan failed validation or execution; this plan's planner seed {})",
                self.attempts, self.planner_seed
            );
        }
        if verbose {
            s += &self.internals();
        }
        let exec = self.execution.as_ref();
        let verdict = match (self.success, exec.map(|e| e.success)) {
            (true, None | Some(true)) => "SUCCESS".to_string(),
            (plan, ex) => format!(
                "FAILED: the plan check {}{}",
                if plan { "passed" } else { "failed" },
                match ex {
                    Some(true) => ", the execution in rapier2d passed",
                    Some(false) => ", the execution in rapier2d failed",
                    None => "",
                }
            ),
        };
        let _ = writeln!(s, "result     {verdict}");
        s += &self.motion_table();
        let c = &self.collisions;
        let first = |robot: bool| {
            c.contacts
                .iter()
                .filter(|x| x.b != "boundary" && x.b.starts_with("obstacle") != robot)
                .map(|x| x.first_step)
                .min()
                .map(|t| format!(", first at step {t}"))
                .unwrap_or_default()
        };
        let _ = writeln!(
            s,
            "collisions robot–robot {}{} · robot–obstacle {}{} · between steps {}",
            c.robot_robot,
            first(true),
            c.robot_obstacle,
            first(false),
            c.between_steps
        );
        if c.outside > 0 {
            let _ = writeln!(
                s,
                "boundary   {} (robot, step) occurrences of a body beyond its walls",
                c.outside
            );
        }
        for x in c.contacts.iter().take(10) {
            let between = if x.between_steps > 0 {
                format!(", touching between steps in {} intervals", x.between_steps)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "  {} × {}: first step {}, {} steps{between}",
                x.a, x.b, x.first_step, x.steps
            );
        }
        if c.contacts.len() > 10 {
            let _ = writeln!(s, "  … {} more", c.contacts.len() - 10);
        }
        if let Some(c) = &self.communication {
            let _ = writeln!(
                s,
                "network    {} at {} · {} rounds · {:.0} B per robot per step, {:.0} B per broadcast, {} B in all · round {:.2} ms median, {:.2} max · exchange {:.2} ms median, {:.2} max · {} rejected",
                c.transport,
                c.endpoint,
                c.rounds,
                c.bytes_per_robot_per_step,
                c.broadcast_bytes_per_step,
                c.total_bytes,
                c.round_latency_ms.median,
                c.round_latency_ms.max,
                c.exchange_latency_ms.median,
                c.exchange_latency_ms.max,
                c.rejected.total()
            );
            let stale: u64 = c.stale.iter().sum();
            let events = |v: &[crate::net::server::RobotEvent]| {
                v.iter()
                    .map(|e| format!("{} in round {}", e.robot, e.step))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            if c.deadline_misses > 0 || !c.lost.is_empty() || !c.faults.is_none() {
                let _ = writeln!(
                    s,
                    "faults     {} dropped, {} delayed by injection · {} rounds closed at the {:.0} ms deadline · {} stale robot-rounds · lost: {} · rejoined: {} · planned as last known: {}",
                    c.injected.dropped,
                    c.injected.delayed,
                    c.deadline_misses,
                    c.deadline_ms,
                    stale,
                    if c.lost.is_empty() {
                        "none".into()
                    } else {
                        events(&c.lost)
                    },
                    if c.rejoined.is_empty() {
                        "none".into()
                    } else {
                        events(&c.rejoined)
                    },
                    if c.missing_finals.is_empty() {
                        "none".into()
                    } else {
                        c.missing_finals.join(", ")
                    },
                );
            }
        }
        if let Some(ex) = &self.execution {
            s += &execution_human(ex, self.replanning.as_ref(), verbose);
        }
        s
    }
}

impl RunReport {
    /// The planner's internals for `--verbose`: backend and device, samples, work,
    /// profile and throughput.
    fn internals(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "planner    {} · {} robots · T = {} · {} denoising step{}",
            self.planner,
            self.robots,
            self.horizon,
            self.denoising_steps,
            if self.denoising_steps == 1 { "" } else { "s" }
        );
        if let Some(r) = &self.backend_reason {
            let _ = writeln!(s, "backend    {r}");
        }
        let _ = writeln!(s, "cpu simd   {} build of the CPU kernels", self.cpu_simd);
        if let Some(g) = &self.gpu {
            let _ = writeln!(
                s,
                "gpu        {} ({}, {}, {} {}) · {} submit{} · {} dispatches · {} B read back",
                g.adapter,
                g.device_type,
                g.api,
                g.driver,
                g.driver_info,
                g.gpu_submits,
                if g.gpu_submits == 1 { "" } else { "s" },
                g.dispatches,
                g.gpu_readback_bytes
            );
        }
        let _ = writeln!(s, "samples    {}", fmt_samples(&self.samples_per_robot));
        if !self.repair_failing.is_empty() {
            let counts: Vec<String> = self.repair_failing.iter().map(|n| n.to_string()).collect();
            let _ = writeln!(
                s,
                "repair     {} step{} · robots failing their own check at each check: {}",
                self.repair_steps.unwrap_or(0),
                if self.repair_steps == Some(1) {
                    ""
                } else {
                    "s"
                },
                counts.join(" → ")
            );
        }
        let _ = writeln!(
            s,
            "work       {} rollouts ({:.2e} rollout steps/s)",
            self.rollouts,
            self.work.rollout_steps as f64 / self.planning_time_s.max(1e-9)
        );
        if let Some(p) = &self.profile {
            let _ = writeln!(
                s,
                "profile    CPU time summed over threads: sampling {:.2} s · rollout and cost {:.2} s · \
                 reduction {:.2} s; broadcast {:.2} s wall",
                p.sampling_s, p.rollout_cost_s, p.reduction_s, p.broadcast_s
            );
        }
        if let Some(t) = &self.throughput {
            if let (Some(p), Some(f)) = (&t.machine_peak, t.fraction_of_machine_peak) {
                let _ = writeln!(
                    s,
                    "roofline   {:.1} GFLOP/s counted = {:.1} % of this machine's {} {} peak \
                     ({:.1} GFLOP/s on {} threads, measured after the plan)",
                    t.gflops,
                    100.0 * f,
                    p.simd.name(),
                    p.op,
                    p.gflops,
                    p.threads
                );
            }
            let _ = writeln!(
                s,
                "throughput {:.0} % of this kernel's rate on the world's robots alone ({:.2e} rollout \
                 steps/s, measured after the plan)",
                100.0 * t.fraction_of_isolated_kernel_rate,
                t.isolated_kernel_rollout_steps_per_s
            );
        }
        s
    }

    /// One line per robot: goal, time to goal, path length, final speed, closest robot and
    /// obstacle; then the team's makespan.
    fn motion_table(&self) -> String {
        use crate::math::num;
        use std::fmt::Write;
        let mut s = String::new();
        let executed = self.motion_source == "executed";
        let (reached, dist) = match (&self.execution, executed) {
            (Some(e), true) => (&e.goal_reached, &e.goal_distance),
            _ => (&self.goal_reached, &self.goal_distance),
        };
        let stopped: Vec<Option<bool>> = match (&self.execution, executed) {
            (Some(e), true) => e.stopped.clone(),
            _ => self.stopped.as_ref().map_or_else(
                || vec![None; self.motion.len()],
                |v| v.iter().map(|&b| Some(b)).collect(),
            ),
        };
        // the final-speed column is wider when it also says `at rest` / `MOVING`
        let sw = if stopped.iter().any(Option::is_some) {
            18
        } else {
            11
        };
        let w = self
            .robot_names
            .iter()
            .map(|n| n.chars().count())
            .max()
            .unwrap_or(5)
            .max(5);
        let _ = writeln!(
            s,
            "  {:<w$}  {:<18}  {:>12}  {:>8}  {:>sw$}  {:<22}  closest obstacle",
            "robot", "goal", "time to goal", "path", "final speed", "closest robot"
        );
        for (k, m) in self.motion.iter().enumerate() {
            let goal = match (
                reached.get(k).copied().flatten(),
                dist.get(k).copied().flatten(),
            ) {
                (Some(true), Some(d)) => format!("reached ({} m)", num(d)),
                (Some(false), Some(d)) => format!("MISSED by {} m", num(d)),
                _ => "no goal".into(),
            };
            let ttg = m
                .time_to_goal_s
                .map_or_else(|| "—".to_string(), |t| format!("{} s", num(t)));
            let closest = |c: &Option<crate::validation::Closest>| {
                c.as_ref().map_or_else(
                    || "—".to_string(),
                    |c| {
                        format!(
                            "{} m {} at {} s",
                            num(c.clearance_m),
                            c.other,
                            num(c.time_s)
                        )
                    },
                )
            };
            let speed = match stopped.get(k).copied().flatten() {
                Some(false) => format!("MOVING {} m/s", num(m.final_speed_mps)),
                Some(true) => format!("at rest {} m/s", num(m.final_speed_mps)),
                None => format!("{} m/s", num(m.final_speed_mps)),
            };
            let _ = writeln!(
                s,
                "  {:<w$}  {:<18}  {:>12}  {:>8}  {:>sw$}  {:<22}  {}",
                m.name,
                goal,
                ttg,
                format!("{} m", num(m.path_length_m)),
                speed,
                closest(&m.closest_robot),
                closest(&m.closest_obstacle)
            );
        }
        let _ = writeln!(
            s,
            "team       makespan {} · values of the {}",
            self.makespan_s.map_or_else(
                || "— (a robot ends away from its goal)".into(),
                |t| format!("{} s", num(t))
            ),
            if executed {
                "executed trajectories (rapier2d)"
            } else {
                "plan"
            }
        );
        s
    }
}

fn execution_human(
    ex: &crate::sim::Execution,
    rp: Option<&crate::sim::closed_loop::Replanning>,
    verbose: bool,
) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "execution  {} in rapier2d: {}{}",
        ex.mode,
        if ex.success { "SUCCESS" } else { "FAILED" },
        if verbose {
            format!(
                " · {} substeps of {:.4} s per control step · {:.2} s",
                ex.substeps, ex.physics_dt_s, ex.wall_time_s
            )
        } else {
            String::new()
        }
    );
    if let Some(rp) = rp {
        let _ = writeln!(
            s,
            "  replanned every {} steps ({} cycles of {} schedule steps) on {}: latency median {:.3} s, max {:.3} s",
            rp.every,
            rp.cycles.len(),
            rp.replan_steps,
            rp.replanned_on,
            rp.latency_median_s,
            rp.latency_max_s
        );
        if rp.extension_limit > 0 {
            let _ = writeln!(
                s,
                "  ran {} control steps: T = {} + {} past it (up to {} allowed), ended by {}",
                rp.steps_executed,
                rp.horizon,
                rp.steps_executed.saturating_sub(rp.horizon),
                rp.extension_limit,
                rp.ended_by
            );
        }
    }
    let _ = writeln!(
        s,
        "  rapier contacts: robot–robot {} · robot–obstacle {}",
        ex.robot_robot_contacts, ex.robot_obstacle_contacts
    );
    if ex.outside_walls > 0 {
        let _ = writeln!(
            s,
            "  beyond the walls: {} (robot, step) occurrences",
            ex.outside_walls
        );
    }
    for c in ex.contacts.iter().take(10) {
        let _ = writeln!(
            s,
            "  {} × {}: from {:.2} s (step {}) for {:.2} s, depth up to {:.3} m at ({:.1}, {:.1})",
            c.a,
            c.b,
            c.first_time_s,
            c.first_step,
            c.duration_s,
            c.max_depth,
            c.position[0],
            c.position[1]
        );
    }
    if ex.contacts.len() > 10 {
        let _ = writeln!(s, "  … {} more", ex.contacts.len() - 10);
    }
    if !verbose {
        return s + &missed_goals(ex);
    }
    let min_pair = ex
        .min_clearance_robots
        .iter()
        .filter_map(|c| c.clearance_m.map(|d| (d, c)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    if let Some((d, c)) = min_pair {
        let _ = writeln!(
            s,
            "  closest robots {} × {}: {:.3} m at {:.2} s",
            c.a,
            c.b,
            d,
            c.time_s.unwrap_or(0.0)
        );
    }
    let min_obs = ex
        .min_clearance_obstacles
        .iter()
        .filter_map(|c| c.clearance_m.map(|d| (d, c)))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    if let Some((d, c)) = min_obs {
        let _ = writeln!(
            s,
            "  closest to an obstacle {} × {}: {:.3} m at {:.2} s",
            c.a,
            c.b,
            d,
            c.time_s.unwrap_or(0.0)
        );
    }
    let dev = ex
        .max_deviation
        .iter()
        .max_by(|a, b| a.position_m.total_cmp(&b.position_m));
    if let Some(d) = dev {
        let _ = writeln!(
            s,
            "  largest deviation from the plan: {} {:.3} m, {:.3} rad",
            d.robot, d.position_m, d.heading_rad
        );
    }
    s += &missed_goals(ex);
    s
}

/// The latest time to goal of the robots with goals; `None` when one of them ends away
/// from its goal, or no robot has one.
fn makespan(sc: &crate::world::Scenario, motion: &[RobotMotion]) -> Option<Real> {
    let mut worst: Option<Real> = None;
    for (r, m) in sc.robots.iter().zip(motion) {
        if r.goal.is_some() {
            let t = m.time_to_goal_s?;
            worst = Some(worst.map_or(t, |w| w.max(t)));
        }
    }
    worst
}

/// The robots that missed their goals in execution, as a line (empty when none did).
fn missed_goals(ex: &crate::sim::Execution) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let missed: Vec<String> = ex
        .goal_reached
        .iter()
        .zip(&ex.goal_distance)
        .zip(&ex.max_deviation)
        .filter(|((g, _), _)| **g == Some(false))
        .map(|((_, d), r)| format!("{} ({:.2} m)", r.robot, d.unwrap_or(Real::NAN)))
        .collect();
    if !missed.is_empty() {
        let _ = writeln!(s, "  goals missed in execution: {}", missed.join(", "));
    }
    let moving: Vec<String> = ex
        .stopped
        .iter()
        .zip(&ex.final_speed)
        .zip(&ex.max_deviation)
        .filter(|((s, _), _)| **s == Some(false))
        .map(|((_, v), r)| format!("{} ({:.2} m/s)", r.robot, v))
        .collect();
    if !moving.is_empty() {
        let _ = writeln!(
            s,
            "  still moving at the end in execution: {}",
            moving.join(", ")
        );
    }
    if !ex.floor_changes.is_empty() {
        let _ = writeln!(s, "  floor changes: {}", ex.floor_changes.len());
    }
    s
}

fn fmt_samples(v: &[usize]) -> String {
    if v.windows(2).all(|w| w[0] == w[1]) {
        format!("{} per robot", v.first().copied().unwrap_or(0))
    } else {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl RunReport {
    /// What the viewer and the GIF show of this run: the scene, contacts, history,
    /// execution and replanning cycles.
    pub fn viewer_input(&self) -> crate::viewer::ViewerInput {
        let r = self;
        crate::viewer::ViewerInput {
            meta: crate::viewer::PageMeta {
                world: r.world.clone(),
                planner: r.planner.clone(),
                seed: r.seed,
                success: r.success,
                planning_time_s: r.planning_time_s,
            },
            scene: r.scene.clone(),
            contacts: r
                .collisions
                .contacts
                .iter()
                .map(crate::viewer::PlanContact::from)
                .collect(),
            history: r.history.clone(),
            execution: r
                .execution
                .as_ref()
                .map(|e| crate::viewer::ViewerExecution {
                    mode: e.mode.to_string(),
                    success: e.success,
                    poses: e.poses.clone(),
                    moving_obstacles: e.moving_obstacles.clone(),
                    contacts: e
                        .contacts
                        .iter()
                        .map(|c| crate::viewer::ExecutionContact {
                            a: c.a.clone(),
                            b: c.b.clone(),
                            kind: c.kind.to_string(),
                            first_time_s: c.first_time_s,
                            first_step: c.first_step,
                            duration_s: c.duration_s,
                            max_depth: c.max_depth,
                            position: c.position,
                        })
                        .collect(),
                }),
            cycles: r
                .replanning
                .as_ref()
                .map(|p| {
                    p.cycles
                        .iter()
                        .map(|c| crate::viewer::ViewerCycle {
                            start_step: c.start_step,
                            poses: c.poses.clone(),
                        })
                        .collect()
                })
                .unwrap_or_default(),
        }
    }
}
