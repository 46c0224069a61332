//! The server's side of a networked DMBD plan (`dmbd serve`).
//!
//! The server knows the robots' ids and names, the horizon and the schedule length, never
//! an objective. Round 0 collects every robot's initial iterate (the join); each round `r`
//! then publishes the broadcast of round `r` and collects the updates of round `r + 1`; the
//! last round's updates carry the final controls, after which the server says `Done`.
//!
//! Faults: a round closes at its deadline; a robot whose update is missing keeps its last
//! known trajectory in the broadcast (stale), one that misses `lost_after` consecutive
//! rounds is lost and no longer waited for, and any message from a lost robot makes it
//! rejoin. A late message newer than what the server knows replaces the robot's entry; a
//! resend of what it knows gets the latest broadcast again; an older one (a restarted
//! process) gets a [`Resume`] with the robot's last accepted controls.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::faults::{Faults, Injected};
use super::protocol::{
    Body, Checker, FinalReport, Header, Message, Rejections, Resume, Update, VERSION, encode,
};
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

/// A robot lost or rejoined, and the round it happened in.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobotEvent {
    /// The robot's name.
    pub robot: String,
    /// The round (1 = the first denoising step's updates).
    pub step: usize,
}

/// The report's `communication` section: what crossed the link, and the faults.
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
    /// All payload bytes: every robot message plus every server message times the robots
    /// that receive it (zenoh and TCP framing not included).
    pub total_bytes: u64,
    /// Per round: from publishing the previous broadcast until every robot's update is in
    /// or the deadline closed the round (one denoising step over the network, compute
    /// included).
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
    /// The round deadline (ms).
    pub deadline_ms: f64,
    /// Consecutive missed rounds after which a robot is lost.
    pub lost_after: usize,
    /// Rounds the deadline closed with at least one robot's update missing.
    pub deadline_misses: u64,
    /// Per robot (by id): rounds whose broadcast carried its last known trajectory instead
    /// of a fresh one (lost rounds included).
    pub stale: Vec<u64>,
    /// Robots declared lost, in order, with the round.
    pub lost: Vec<RobotEvent>,
    /// Lost robots heard from again, with the round.
    pub rejoined: Vec<RobotEvent>,
    /// Robots whose final never came: their plan is their last known controls.
    pub missing_finals: Vec<String>,
    /// Resume messages sent to robots that were behind (restarted processes).
    pub resumes: u64,
    /// Injected faults: the settings every process ran with.
    pub faults: Faults,
    /// What injection did: the server's plus every robot's whose final came.
    pub injected: Injected,
    /// `world` only: robot processes killed on purpose (`--kill`).
    pub killed: Vec<String>,
    /// `world` only: killed robot processes started again (`--respawn-ms`).
    pub respawned: Vec<String>,
}

/// What a finished server run holds.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerOutcome {
    /// Final controls per robot, by id; a robot whose final never came has its last known
    /// iterate here, with zero counts and a NaN cost (see [`Communication::missing_finals`]).
    pub finals: Vec<FinalReport>,
    /// From the end of round 0 (every robot connected) until the last final came (s).
    pub planning_time_s: f64,
    /// Traffic and faults.
    pub communication: Communication,
}

/// The server's knowledge of one robot.
struct Known {
    /// Round of the last accepted update.
    round: usize,
    update: Update,
    /// Consecutive rounds missed.
    misses: usize,
    lost: bool,
    stale: u64,
}

/// Run the server's side of a plan over `link`: join, then one round per denoising step
/// under the fault rules of [`Timing`], then the finals and `Done`.
pub fn run_server(
    spec: &ServerSpec,
    link: &mut dyn Link,
    timing: Timing,
    faults: Faults,
) -> Result<ServerOutcome, NetError> {
    let n = spec.names.len();
    let iters = spec.iterations;
    let mut checker = Checker::new(spec.world, spec.horizon, spec.control_len.clone(), iters);
    let mut robot_bytes = 0u64;
    // sizes of the one broadcast per round, and bytes of everything sent again
    let mut broadcast_bytes: Vec<u64> = Vec::with_capacity(iters);
    let mut extra_bytes = 0u64;
    let mut resent = 0u64;
    let mut resumes = 0u64;
    let mut duplicates = 0u64;
    let mut deadline_misses = 0u64;
    let mut lost_events = Vec::new();
    let mut rejoined = Vec::new();
    let mut round_s = Vec::with_capacity(iters);
    let mut finals: Vec<Option<FinalReport>> = vec![None; n];
    let mut known: Vec<Option<Known>> = (0..n).map(|_| None).collect();
    // the latest broadcast: its round, rows and encoding
    let mut latest: Option<(usize, Vec<Vec<Pose>>, Vec<u8>)> = None;
    let mut rebroadcast_at: Option<Instant> = None;
    let mut resume_at: Vec<Option<Instant>> = vec![None; n];
    let mut plan_start = Instant::now();
    let mut round_start = Instant::now();
    let header = |round: usize, robot: usize| Header {
        version: VERSION,
        world: spec.world,
        round: round as u32,
        robot: robot as u32,
    };
    let event = |k: usize, step| RobotEvent {
        robot: spec.names[k].clone(),
        step,
    };
    for round in 0..=iters {
        let mut got = vec![false; n];
        let limit = if round == 0 {
            timing.join
        } else {
            timing.deadline
        };
        let deadline = round_start + limit;
        let waiting = |got: &[bool], known: &[Option<Known>]| {
            (0..n).any(|k| !got[k] && known[k].as_ref().is_none_or(|x| !x.lost))
        };
        // after the deadline, messages already queued still count (a sender's injected
        // delay or a rebroadcast may have kept the loop busy), up to a bound
        let mut overtime = 4 * n;
        while waiting(&got, &known) {
            let left = deadline.saturating_duration_since(Instant::now());
            let wait = if left.is_zero() {
                if overtime == 0 {
                    break;
                }
                overtime -= 1;
                Duration::ZERO
            } else {
                left.min(Duration::from_millis(200))
            };
            let Some(bytes) = link.recv(wait)? else {
                if left.is_zero() {
                    break;
                }
                continue;
            };
            let Some(a) = checker.robot_message(&bytes, round) else {
                continue;
            };
            robot_bytes += bytes.len() as u64;
            let k = a.robot;
            let update = match a.body {
                Body::Update(u) => u,
                Body::Final(f) => {
                    let u = Update {
                        poses: f.poses.clone(),
                        controls: f.controls.clone(),
                    };
                    finals[k] = Some(f);
                    u
                }
                // the checker passes robot messages only
                _ => continue,
            };
            let Some(kn) = known[k].as_mut() else {
                // a robot's first message: in round 0 (after it every robot is known)
                known[k] = Some(Known {
                    round: a.round,
                    update,
                    misses: 0,
                    lost: false,
                    stale: 0,
                });
                got[k] = true;
                continue;
            };
            if kn.lost {
                kn.lost = false;
                kn.misses = 0;
                rejoined.push(event(k, round));
            }
            if a.round == round {
                if got[k] {
                    duplicates += 1;
                    continue;
                }
                got[k] = true;
                kn.misses = 0;
                kn.round = a.round;
                kn.update = update;
                continue;
            }
            // a late message: newer than what we know (a slow robot), a resend of what we
            // know (it missed the broadcast), or older (it restarted and lost its state)
            let Some((lr, rows, b)) = &latest else {
                continue;
            };
            if a.round > kn.round {
                kn.round = a.round;
                kn.update = update;
            } else if a.round == kn.round {
                // one rebroadcast reaches every robot: at most one per half resend period
                if rebroadcast_at.is_none_or(|t: Instant| t.elapsed() >= timing.resend / 2) {
                    link.send(b.clone())?;
                    extra_bytes += b.len() as u64;
                    resent += 1;
                    rebroadcast_at = Some(Instant::now());
                }
            } else if resume_at[k].is_none_or(|t: Instant| t.elapsed() >= timing.resend / 2) {
                resume_at[k] = Some(Instant::now());
                let m = encode(&Message {
                    header: header(*lr, k),
                    body: Body::Resume(Resume {
                        step: kn.round as u32,
                        controls: kn.update.controls.clone(),
                        rows: rows.clone(),
                    }),
                });
                extra_bytes += m.len() as u64;
                link.send(m)?;
                resumes += 1;
            }
        }
        if round == 0 {
            let missing: Vec<String> = (0..n)
                .filter(|&k| !got[k])
                .map(|k| spec.names[k].clone())
                .collect();
            if !missing.is_empty() {
                return Err(NetError::Join {
                    missing,
                    timeout: timing.join,
                });
            }
        }
        let mut missed = false;
        for (k, kn) in known.iter_mut().enumerate() {
            let Some(kn) = kn.as_mut() else { continue };
            if got[k] {
                continue;
            }
            kn.stale += 1;
            if !kn.lost {
                missed = true;
                kn.misses += 1;
                if kn.misses >= timing.lost_after.max(1) {
                    kn.lost = true;
                    lost_events.push(event(k, round));
                }
            }
        }
        deadline_misses += u64::from(missed);
        let now = Instant::now();
        if round == 0 {
            plan_start = now;
        } else {
            round_s.push((now - round_start).as_secs_f64());
        }
        if round < iters {
            let rows: Vec<Vec<Pose>> = known
                .iter()
                .map(|kn| {
                    kn.as_ref()
                        .map(|x| x.update.poses.clone())
                        .unwrap_or_default()
                })
                .collect();
            let b = encode(&Message {
                header: header(round, 0),
                body: Body::Broadcast(rows.clone()),
            });
            broadcast_bytes.push(b.len() as u64);
            link.send(b.clone())?;
            latest = Some((round, rows, b));
            round_start = Instant::now();
        }
    }
    let planning_time_s = plan_start.elapsed().as_secs_f64();
    let done = encode(&Message {
        header: header(iters, 0),
        body: Body::Done,
    });
    link.send(done.clone())?;
    extra_bytes += done.len() as u64;
    // linger a little: a robot that missed `Done` resends its final
    let linger = Instant::now()
        + (timing.resend * 6).clamp(Duration::from_millis(100), Duration::from_secs(1));
    while let Some(left) = linger
        .checked_duration_since(Instant::now())
        .filter(|d| !d.is_zero())
    {
        match link.recv(left) {
            Ok(Some(bytes)) => {
                if let Some(a) = checker.robot_message(&bytes, iters) {
                    // a final that came after the last round's deadline still counts
                    if let (Body::Final(f), None) = (a.body, &finals[a.robot]) {
                        finals[a.robot] = Some(f);
                    }
                    link.send(done.clone())?;
                    extra_bytes += done.len() as u64;
                    resent += 1;
                }
            }
            Ok(None) | Err(NetError::Closed) => break,
            Err(e) => return Err(e),
        }
    }
    let missing_finals: Vec<String> = (0..n)
        .filter(|&k| finals[k].is_none())
        .map(|k| spec.names[k].clone())
        .collect();
    let mut injected = link.injected();
    for f in finals.iter().flatten() {
        injected.dropped += f.dropped;
        injected.delayed += f.delayed;
        resent += f.resends;
    }
    let exchange: Vec<f64> = (1..iters)
        .filter_map(|r| {
            finals
                .iter()
                .flatten()
                .filter_map(|f| f.waits_s.get(r).copied())
                .min_by(f64::total_cmp)
        })
        .collect();
    let stale = known
        .iter()
        .map(|k| k.as_ref().map_or(0, |x| x.stale))
        .collect();
    let finals: Vec<FinalReport> = finals
        .into_iter()
        .zip(known)
        .map(|(f, kn)| {
            f.unwrap_or_else(|| {
                let u = kn.map(|x| x.update).unwrap_or_default();
                FinalReport {
                    poses: u.poses,
                    controls: u.controls,
                    counts: [0; 3],
                    best_cost: Real::NAN,
                    resends: 0,
                    dropped: 0,
                    delayed: 0,
                    waits_s: Vec::new(),
                }
            })
        })
        .collect();
    let rounds = iters + 1;
    let broadcast_total: u64 = broadcast_bytes.iter().sum();
    let per_broadcast = broadcast_total as f64 / broadcast_bytes.len().max(1) as f64;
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
            deadline_ms: timing.deadline.as_secs_f64() * 1e3,
            lost_after: timing.lost_after,
            deadline_misses,
            stale,
            lost: lost_events,
            rejoined,
            missing_finals,
            resumes,
            faults,
            injected,
            killed: Vec::new(),
            respawned: Vec::new(),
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
    /// Per robot: best candidate cost at the last step (`None` where the final never came).
    pub final_cost: Vec<Option<Real>>,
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
            final_cost: o
                .finals
                .iter()
                .map(|f| Some(f.best_cost).filter(|c| !c.is_nan()))
                .collect(),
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
