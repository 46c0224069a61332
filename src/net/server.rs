//! The server's side of a networked DMBD plan (`dmbd serve`).
//!
//! The server knows the robots' ids and names, the horizon and the schedule length, never
//! an objective. Round 0 collects every robot's initial iterate; each round `r` then
//! publishes the broadcast of round `r` and collects the updates of round `r + 1`; the last
//! round's updates carry the final controls, after which the server says `Done`.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::protocol::{Body, Checker, FinalReport, Header, Message, Rejections, VERSION, encode};
use super::{Link, NetError, Timing};
use crate::diffusion::Schedule;
use crate::math::{Pose, Real};
use crate::world::Scenario;

/// What the server knows of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerSpec {
    /// Hash of the run's inputs.
    pub world: u64,
    /// Robot names, by id.
    pub names: Vec<String>,
    /// Horizon T.
    pub horizon: usize,
    /// Control length `T·m` per robot (to check the finals' shape).
    pub control_len: Vec<usize>,
    /// Reverse denoising steps.
    pub iterations: usize,
}

impl ServerSpec {
    /// The public facts of `sc` (ids, names, shapes, schedule length).
    pub fn from_scenario(sc: &Scenario, world: u64) -> Self {
        ServerSpec {
            world,
            names: sc.robots.iter().map(|r| r.name.clone()).collect(),
            horizon: sc.horizon,
            control_len: sc
                .robots
                .iter()
                .map(|r| sc.horizon * r.dynamics.control_dim())
                .collect(),
            iterations: Schedule::new(sc.diffusion.steps, sc.diffusion.beta0, sc.diffusion.beta_t)
                .reverse_steps(),
        }
    }
}

/// Median and maximum of a set of durations (ms).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyMs {
    /// Median (ms).
    pub median: f64,
    /// Maximum (ms).
    pub max: f64,
}

impl LatencyMs {
    /// Median and maximum of `v` (seconds); zeros when empty.
    pub fn of_seconds(v: &[f64]) -> Self {
        let mut s: Vec<f64> = v.iter().map(|x| x * 1e3).collect();
        s.sort_by(f64::total_cmp);
        if s.is_empty() {
            return LatencyMs::default();
        }
        let n = s.len();
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        LatencyMs {
            median,
            max: s[n - 1],
        }
    }
}

/// The report's `communication` section: what crossed the link.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Communication {
    /// Transport (`zenoh`, `memory`).
    pub transport: String,
    /// The server's endpoint.
    pub endpoint: String,
    /// Rounds (the initial one plus one per denoising step).
    pub rounds: usize,
    /// Robot → server payload bytes per robot per round (mean, accepted messages,
    /// resends included).
    pub bytes_per_robot_per_step: f64,
    /// Server → robots payload bytes of one broadcast (each robot receives one copy).
    pub broadcast_bytes_per_step: f64,
    /// All payload bytes: every robot message plus every broadcast times the robots that
    /// receive it (zenoh and TCP framing not included).
    pub total_bytes: u64,
    /// Per round: from publishing the previous broadcast until every robot's update is in
    /// (one denoising step over the network, compute included).
    pub round_latency_ms: LatencyMs,
    /// Per round from 1: the shortest robot wait from sending its update to receiving the
    /// broadcast (the last robot's wait, i.e. the exchange overhead alone).
    pub exchange_latency_ms: LatencyMs,
    /// Messages sent again (robot resends and rebroadcasts).
    pub resent_messages: u64,
    /// Duplicates of an already received update, ignored.
    pub duplicates: u64,
    /// Messages the server rejected, by reason.
    pub rejected: Rejections,
}

/// What a finished server run holds.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerOutcome {
    /// Final controls per robot.
    pub finals: Vec<FinalReport>,
    /// From the end of round 0 (every robot connected) until the last final came (s).
    pub planning_time_s: f64,
    /// Traffic.
    pub communication: Communication,
}

/// Run the server's side of a plan over `link`.
pub fn run_server(
    spec: &ServerSpec,
    link: &mut dyn Link,
    timing: Timing,
) -> Result<ServerOutcome, NetError> {
    let n = spec.names.len();
    let iters = spec.iterations;
    let mut checker = Checker::new(spec.world, spec.horizon, spec.control_len.clone());
    let mut robot_bytes = 0u64;
    // sizes of the one broadcast per round, and bytes of everything sent again
    let mut broadcast_bytes: Vec<u64> = Vec::with_capacity(iters);
    let mut extra_bytes = 0u64;
    let mut resent = 0u64;
    let mut duplicates = 0u64;
    let mut round_s = Vec::with_capacity(iters);
    let mut last_broadcast: Option<Vec<u8>> = None;
    let mut finals: Vec<Option<FinalReport>> = vec![None; n];
    let mut plan_start = Instant::now();
    let mut round_start = Instant::now();
    let header = |round: usize| Header {
        version: VERSION,
        world: spec.world,
        round: round as u32,
        robot: 0,
    };
    for round in 0..=iters {
        let mut got: Vec<Option<Vec<Pose>>> = vec![None; n];
        let deadline = Instant::now() + timing.deadline;
        while got.iter().any(Option::is_none) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(NetError::Deadline {
                    round,
                    missing: (0..n)
                        .filter(|&k| got[k].is_none())
                        .map(|k| spec.names[k].clone())
                        .collect(),
                    deadline: timing.deadline,
                });
            }
            let Some(bytes) = link.recv(left.min(Duration::from_millis(200)))? else {
                continue;
            };
            let Some(a) = checker.robot_message(&bytes, round) else {
                continue;
            };
            robot_bytes += bytes.len() as u64;
            if a.round + 1 == round {
                // a resend of the previous round: that robot missed the broadcast
                if let Some(b) = &last_broadcast {
                    link.send(b.clone())?;
                    extra_bytes += b.len() as u64;
                    resent += 1;
                }
                continue;
            }
            if got[a.robot].is_some() {
                duplicates += 1;
                continue;
            }
            match a.body {
                Body::Update(p) if round < iters => got[a.robot] = Some(p),
                Body::Final(f) if round == iters => {
                    got[a.robot] = Some(f.poses.clone());
                    finals[a.robot] = Some(f);
                }
                _ => checker.rejected.unexpected += 1,
            }
        }
        let now = Instant::now();
        if round == 0 {
            plan_start = now;
        } else {
            round_s.push((now - round_start).as_secs_f64());
        }
        if round < iters {
            let rows = got.into_iter().map(Option::unwrap_or_default).collect();
            let b = encode(&Message {
                header: header(round),
                body: Body::Broadcast(rows),
            });
            broadcast_bytes.push(b.len() as u64);
            link.send(b.clone())?;
            last_broadcast = Some(b);
            round_start = Instant::now();
        }
    }
    let planning_time_s = plan_start.elapsed().as_secs_f64();
    let done = encode(&Message {
        header: header(iters),
        body: Body::Done,
    });
    link.send(done.clone())?;
    extra_bytes += done.len() as u64;
    // linger a little: a robot that missed `Done` resends its final
    let linger = Instant::now() + timing.resend.min(Duration::from_millis(300));
    while let Some(left) = linger
        .checked_duration_since(Instant::now())
        .filter(|d| !d.is_zero())
    {
        match link.recv(left) {
            Ok(Some(bytes)) => {
                if checker.robot_message(&bytes, iters).is_some() {
                    link.send(done.clone())?;
                    extra_bytes += done.len() as u64;
                    resent += 1;
                }
            }
            Ok(None) | Err(NetError::Closed) => break,
            Err(e) => return Err(e),
        }
    }
    let finals: Vec<FinalReport> = finals.into_iter().flatten().collect();
    let exchange: Vec<f64> = (1..iters)
        .filter_map(|r| {
            finals
                .iter()
                .filter_map(|f| f.waits_s.get(r).copied())
                .min_by(f64::total_cmp)
        })
        .collect();
    let rounds = iters + 1;
    let broadcast_total: u64 = broadcast_bytes.iter().sum();
    let per_broadcast = broadcast_total as f64 / broadcast_bytes.len().max(1) as f64;
    resent += finals.iter().map(|f| f.resends).sum::<u64>();
    Ok(ServerOutcome {
        finals,
        planning_time_s,
        communication: Communication {
            transport: String::new(),
            endpoint: String::new(),
            rounds,
            bytes_per_robot_per_step: robot_bytes as f64 / (n.max(1) * rounds) as f64,
            broadcast_bytes_per_step: per_broadcast,
            total_bytes: robot_bytes + (broadcast_total + extra_bytes) * n as u64,
            round_latency_ms: LatencyMs::of_seconds(&round_s),
            exchange_latency_ms: LatencyMs::of_seconds(&exchange),
            resent_messages: resent,
            duplicates,
            rejected: checker.rejected,
        },
    })
}

/// What `dmbd serve --result FILE` writes for the `world` command that spawned it. Floats
/// of the controls travel as their bits, so the plan read back is exactly the plan made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServeResult {
    /// Hash of the run's inputs.
    pub world: u64,
    /// Final controls per robot, as `f32::to_bits`.
    pub controls_bits: Vec<Vec<u32>>,
    /// Candidate rollouts, rollout steps and pair checks, summed over the robots.
    pub counts: [u64; 3],
    /// Per robot: best candidate cost at the last step.
    pub final_cost: Vec<Real>,
    /// Planning wall time (s), see [`ServerOutcome::planning_time_s`].
    pub planning_time_s: f64,
    /// Traffic.
    pub communication: Communication,
}

impl ServeResult {
    /// The result of a finished server run.
    pub fn new(world: u64, o: &ServerOutcome) -> Self {
        let mut counts = [0u64; 3];
        for f in &o.finals {
            for (c, x) in counts.iter_mut().zip(f.counts) {
                *c += x;
            }
        }
        ServeResult {
            world,
            controls_bits: o
                .finals
                .iter()
                .map(|f| f.controls.iter().map(|c| c.to_bits()).collect())
                .collect(),
            counts,
            final_cost: o.finals.iter().map(|f| f.best_cost).collect(),
            planning_time_s: o.planning_time_s,
            communication: o.communication.clone(),
        }
    }

    /// The final controls.
    pub fn controls(&self) -> Vec<Vec<Real>> {
        self.controls_bits
            .iter()
            .map(|r| r.iter().map(|b| Real::from_bits(*b)).collect())
            .collect()
    }
}
