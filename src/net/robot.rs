//! One robot's side of a networked DMBD plan (`dmbd robot`).
//!
//! A [`RobotNode`] is built from the whole scenario and keeps only this robot's
//! [`LocalProblem`] (its dynamics, objective, constraints and the public map), the public
//! roster (names and footprints, which the coupled constraints need) and the schedule; the
//! scenario is dropped. Each round it turns the server's broadcast into neighbours exactly
//! as the in-process team does, denoises its single job and sends its new pose trajectory
//! and controls, so the plan is bit-identical to the in-process one. A robot that is behind
//! catches up from the newest broadcast it has (see [`RobotNode::run`]).

use std::time::{Duration, Instant};

use super::faults::Injected;
use super::protocol::{
    Accepted, Body, Checker, FinalReport, Header, Message, Update, VERSION, encode,
};
use super::{Link, NetError, Timing};
use crate::backend::{Backend, RobotJob, Scratch};
use crate::diffusion::Schedule;
use crate::geometry::Footprint;
use crate::math::{Pose, Real};
use crate::problem::{LocalProblem, WorkCounts};
use crate::team::{Broadcast, BroadcastEntry};
use crate::world::Scenario;

/// Everything a robot process holds: its own problem and public facts only.
#[derive(Debug)]
pub struct RobotNode {
    problem: LocalProblem,
    roster: Vec<(String, Footprint)>,
    schedule: Schedule,
    seed: u64,
    world: u64,
}

/// What a robot's run produced (its final controls also went to the server).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotOutcome {
    /// Final controls.
    pub controls: Vec<Real>,
    /// Work done.
    pub counts: WorkCounts,
    /// Messages sent again.
    pub resends: u64,
    /// Resume messages adopted (this process restarted and took its iterate back).
    pub resumed: u64,
    /// Server messages this robot rejected.
    pub rejected: u64,
}

impl RobotNode {
    /// Keep robot `name`'s private problem of `sc` and the public roster; `sc` is dropped.
    /// `seed` is the planner seed, `world` the run's hash. The robot runs the settings'
    /// per-robot parts ([`crate::settings::DmbdSettings::networked`]).
    pub fn from_scenario(
        mut sc: Scenario,
        name: &str,
        seed: u64,
        world: u64,
    ) -> Result<Self, NetError> {
        let Some(k) = sc.robots.iter().position(|r| r.name == name) else {
            return Err(NetError::UnknownRobot {
                name: name.to_string(),
                known: sc.robots.iter().map(|r| r.name.clone()).collect(),
            });
        };
        sc.settings = sc.settings.networked().0;
        let node = RobotNode {
            problem: LocalProblem::from_scenario(&sc, k),
            roster: sc
                .robots
                .iter()
                .map(|r| (r.name.clone(), r.footprint))
                .collect(),
            schedule: Schedule::new(sc.diffusion.steps, sc.diffusion.beta0, sc.diffusion.beta_t),
            seed,
            world,
        };
        drop(sc);
        Ok(node)
    }

    /// This robot's private problem.
    pub fn problem(&self) -> &LocalProblem {
        &self.problem
    }

    /// The robot's id.
    pub fn id(&self) -> usize {
        self.problem.index
    }

    fn message(&self, round: usize, body: Body) -> Vec<u8> {
        encode(&Message {
            header: Header {
                version: VERSION,
                world: self.world,
                round: round as u32,
                robot: self.problem.index as u32,
            },
            body,
        })
    }

    /// Run this robot's side of the plan over `link`, denoising on `backend` (a CPU
    /// backend; the job is this robot's alone). `crash_at`: stop with
    /// [`NetError::Crashed`] on reaching that denoising step (fault injection; the caller
    /// exits without a goodbye).
    ///
    /// The robot answers the newest broadcast it has: when it is behind (it missed
    /// broadcasts, was too slow, or restarted and got a [`super::protocol::Resume`]), it applies the
    /// denoising steps it missed against that broadcast, one RNG stream per step as always,
    /// and sends the update of the round after it.
    pub fn run(
        &self,
        backend: &dyn Backend,
        link: &mut dyn Link,
        timing: Timing,
        crash_at: Option<usize>,
    ) -> Result<RobotOutcome, NetError> {
        let p = &self.problem;
        let iters = self.schedule.reverse_steps();
        // the robot side checks the broadcast's shape: one row of T poses per robot
        let mut checker = Checker::new(
            self.world,
            p.horizon,
            vec![p.control_len(); self.roster.len()],
            iters,
        );
        checker.me = Some(p.index);
        let mut y = crate::backend::initial_iterate(p, self.seed);
        // denoising steps applied to `y` (= the round of the update it makes)
        let mut done = 0usize;
        let mut scratch = Scratch::default();
        let mut counts = WorkCounts::default();
        let mut best_cost = Real::NAN;
        let mut waits_s = Vec::with_capacity(iters);
        let mut resends = 0u64;
        let mut resumed = 0u64;
        let body = |done: usize,
                    y: &[Real],
                    counts: &WorkCounts,
                    best,
                    waits: &[f64],
                    resends,
                    inj: Injected| {
            if done == iters {
                Body::Final(FinalReport {
                    poses: p.rollout_poses(y),
                    controls: y.to_vec(),
                    counts: [counts.rollouts, counts.rollout_steps, counts.pair_checks],
                    best_cost: best,
                    resends,
                    dropped: inj.dropped,
                    delayed: inj.delayed,
                    waits_s: waits.to_vec(),
                })
            } else {
                Body::Update(Update {
                    poses: p.rollout_poses(y),
                    controls: y.to_vec(),
                })
            }
        };
        let mut pending = self.message(
            0,
            body(0, &y, &counts, best_cost, &waits_s, 0, link.injected()),
        );
        link.send(pending.clone())?;
        let mut sent = Instant::now();
        let mut heard = Instant::now();
        let mut next_resend = sent + timing.resend;
        loop {
            let now = Instant::now();
            if now >= heard + timing.server_timeout {
                let what = if done == iters {
                    "Done".to_string()
                } else {
                    format!("broadcast of round {done}")
                };
                return Err(self.no_server(what, timing));
            }
            if now >= next_resend {
                link.send(pending.clone())?;
                resends += 1;
                next_resend = now + timing.resend;
            }
            let wait = next_resend
                .min(heard + timing.server_timeout)
                .saturating_duration_since(now)
                .max(Duration::from_millis(1));
            let Some(bytes) = link.recv(wait)? else {
                continue;
            };
            // this message and whatever else is queued: keep the newest usable broadcast
            let mut newest: Option<(usize, Vec<Vec<Pose>>)> = None;
            let mut finished = false;
            let mut next = Some(bytes);
            while let Some(b) = next {
                match checker.server_message(&b, done) {
                    Some(Accepted {
                        body: Body::Done, ..
                    }) => finished = true,
                    Some(Accepted {
                        round,
                        body: Body::Broadcast(rows),
                        ..
                    }) if newest.as_ref().is_none_or(|(r, _)| round > *r) => {
                        newest = Some((round, rows));
                    }
                    Some(Accepted {
                        robot,
                        round,
                        body: Body::Resume(x),
                    }) if robot == p.index => {
                        heard = Instant::now();
                        if x.step as usize > done {
                            y = x.controls;
                            done = x.step as usize;
                            resumed += 1;
                        }
                        if newest.as_ref().is_none_or(|(r, _)| round > *r) {
                            newest = Some((round, x.rows));
                        }
                    }
                    _ => {}
                }
                next = link.recv(Duration::ZERO)?;
            }
            if finished {
                return Ok(RobotOutcome {
                    controls: y,
                    counts,
                    resends,
                    resumed,
                    rejected: checker.rejected.total(),
                });
            }
            let Some((r, rows)) = newest.filter(|(r, _)| *r >= done && done < iters) else {
                continue;
            };
            heard = Instant::now();
            waits_s.push(sent.elapsed().as_secs_f64());
            let b = Broadcast::new(
                r,
                self.roster
                    .iter()
                    .zip(rows)
                    .map(|((name, fp), poses)| BroadcastEntry::new(name.clone(), *fp, poses))
                    .collect(),
            );
            for s in done..=r {
                let neighbours = p.neighbours_at_step(&b, s, iters);
                if crash_at.is_some_and(|c| s >= c) {
                    return Err(NetError::Crashed {
                        robot: p.name.clone(),
                        step: s,
                    });
                }
                let mut jobs = [RobotJob {
                    problem: p,
                    controls: &mut y,
                    neighbours: &neighbours,
                    scratch: &mut scratch,
                    seed: self.seed,
                }];
                let out = backend.denoise_step(&mut jobs, &self.schedule.step(s));
                counts.add(&out.counts);
                if let Some(st) = out.robots.first() {
                    best_cost = st.best_cost;
                }
            }
            done = r + 1;
            pending = self.message(
                done,
                body(
                    done,
                    &y,
                    &counts,
                    best_cost,
                    &waits_s,
                    resends,
                    link.injected(),
                ),
            );
            link.send(pending.clone())?;
            sent = Instant::now();
            next_resend = sent + timing.resend;
        }
    }

    fn no_server(&self, what: String, timing: Timing) -> NetError {
        NetError::NoServer {
            robot: self.problem.name.clone(),
            what,
            deadline: timing.server_timeout,
        }
    }
}
