//! One robot's side of a networked DMBD plan (`dmbd robot`).
//!
//! A [`RobotNode`] is built from the whole scenario and keeps only this robot's
//! [`LocalProblem`] (its dynamics, objective, constraints and the public map), the public
//! roster (names and footprints, which the coupled constraints need) and the schedule; the
//! scenario is dropped. Each round it turns the server's broadcast into neighbours exactly
//! as the in-process team does, denoises its single job and sends its new pose trajectory,
//! so the plan is bit-identical to the in-process one.

use std::time::{Duration, Instant};

use super::protocol::{Accepted, Body, Checker, FinalReport, Header, Message, VERSION, encode};
use super::{Link, NetError, Timing};
use crate::backend::{Backend, RobotJob, Scratch, initial_controls};
use crate::diffusion::Schedule;
use crate::geometry::Footprint;
use crate::math::Real;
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
    /// Server messages this robot rejected.
    pub rejected: u64,
}

impl RobotNode {
    /// Keep robot `name`'s private problem of `sc` and the public roster; `sc` is dropped.
    /// `seed` is the planner seed, `world` the run's hash.
    pub fn from_scenario(
        sc: Scenario,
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
    /// backend; the job is this robot's alone).
    pub fn run(
        &self,
        backend: &dyn Backend,
        link: &mut dyn Link,
        timing: Timing,
    ) -> Result<RobotOutcome, NetError> {
        let p = &self.problem;
        let iters = self.schedule.reverse_steps();
        // the robot side checks the broadcast's shape: one row of T poses per robot
        let mut checker = Checker::new(
            self.world,
            p.horizon,
            vec![p.control_len(); self.roster.len()],
        );
        let mut y = initial_controls(self.seed, p.index, p.control_len());
        let mut scratch = Scratch::default();
        let mut counts = WorkCounts::default();
        let mut best_cost = Real::NAN;
        let mut waits_s = Vec::with_capacity(iters);
        let mut resends = 0u64;
        let final_msg = |y: &[Real], counts: &WorkCounts, best: Real, waits: &[f64], resends| {
            Body::Final(FinalReport {
                poses: p.rollout_poses(y),
                controls: y.to_vec(),
                counts: [counts.rollouts, counts.rollout_steps, counts.pair_checks],
                best_cost: best,
                resends,
                waits_s: waits.to_vec(),
            })
        };
        let mut pending = if iters == 0 {
            self.message(0, final_msg(&y, &counts, best_cost, &waits_s, 0))
        } else {
            self.message(0, Body::Update(p.rollout_poses(&y)))
        };
        link.send(pending.clone())?;
        for s in 0..iters {
            let sent = Instant::now();
            let rows = match self.wait(link, &mut checker, s, &pending, timing, &mut resends)? {
                Body::Broadcast(rows) => rows,
                _ => {
                    return Err(self.no_server(format!("broadcast of round {s}"), timing));
                }
            };
            waits_s.push(sent.elapsed().as_secs_f64());
            let b = Broadcast {
                step: s,
                robots: self
                    .roster
                    .iter()
                    .zip(rows)
                    .map(|((name, fp), poses)| BroadcastEntry {
                        name: name.clone(),
                        footprint: *fp,
                        poses,
                    })
                    .collect(),
            };
            let neighbours = p.neighbours(&b);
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
            let body = if s + 1 == iters {
                final_msg(&y, &counts, best_cost, &waits_s, resends)
            } else {
                Body::Update(p.rollout_poses(&y))
            };
            pending = self.message(s + 1, body);
            link.send(pending.clone())?;
        }
        match self.wait(link, &mut checker, iters, &pending, timing, &mut resends)? {
            Body::Done => Ok(RobotOutcome {
                controls: y,
                counts,
                resends,
                rejected: checker.rejected.total(),
            }),
            _ => Err(self.no_server("Done".into(), timing)),
        }
    }

    fn no_server(&self, what: String, timing: Timing) -> NetError {
        NetError::NoServer {
            robot: self.problem.name.clone(),
            what,
            deadline: timing.deadline,
        }
    }

    /// Wait for the server's broadcast of `round` (or `Done`), resending `pending` when
    /// nothing comes for a while.
    fn wait(
        &self,
        link: &mut dyn Link,
        checker: &mut Checker,
        round: usize,
        pending: &[u8],
        timing: Timing,
        resends: &mut u64,
    ) -> Result<Body, NetError> {
        let deadline = Instant::now() + timing.deadline;
        let mut next_resend = Instant::now() + timing.resend;
        loop {
            let now = Instant::now();
            if now >= deadline {
                let what = if round == self.schedule.reverse_steps() {
                    "Done".to_string()
                } else {
                    format!("broadcast of round {round}")
                };
                return Err(self.no_server(what, timing));
            }
            if now >= next_resend {
                link.send(pending.to_vec())?;
                *resends += 1;
                next_resend = now + timing.resend;
            }
            let wait = next_resend
                .min(deadline)
                .saturating_duration_since(now)
                .max(Duration::from_millis(1));
            let Some(bytes) = link.recv(wait)? else {
                continue;
            };
            match checker.server_message(&bytes, round) {
                Some(Accepted {
                    body: body @ Body::Broadcast(_),
                    ..
                }) => return Ok(body),
                Some(Accepted {
                    body: Body::Done, ..
                }) if round == self.schedule.reverse_steps() => return Ok(Body::Done),
                _ => {}
            }
        }
    }
}
