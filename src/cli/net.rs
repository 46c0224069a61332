//! `dmbd serve`, `dmbd robot` and `world --transport zenoh`: robots as separate processes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::net::Timing;
use crate::net::protocol::world_hash;
use crate::world::{self, Overrides, Scenario};

/// What fixes the problem every process plans: the world and what changes it.
#[derive(Clone, Debug, Args)]
pub(crate) struct RunInputs {
    /// World file, or a name in worlds/.
    pub world: String,
    /// Planner seed, also the seed of randomised initial conditions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override every robot's samples per step.
    #[arg(long)]
    pub samples: Option<usize>,
    /// Override the diffusion schedule length M.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Override the horizon T.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Set every robot's `RobotCollision.swept` (intermediate pair checks per step).
    #[arg(long, value_name = "K")]
    pub swept: Option<usize>,
}

impl RunInputs {
    /// Load the scenario and hash what defines it (file text, seed, overrides).
    pub fn load(&self) -> Result<(Scenario, u64)> {
        let path = world::resolve(&self.world);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let overrides = Overrides {
            samples: self.samples,
            steps: self.steps,
            horizon: self.horizon,
        };
        let mut sc = world::load(&path, self.seed, &overrides)?;
        if let Some(k) = self.swept {
            world::set_swept(&mut sc, k)?;
        }
        let opt = |o: Option<usize>| o.map_or(u64::MAX, |v| v as u64);
        let hash = world_hash(
            &text,
            self.seed,
            &[
                opt(self.samples),
                opt(self.steps),
                opt(self.horizon),
                opt(self.swept),
            ],
        );
        Ok((sc, hash))
    }

    /// The same inputs as command-line arguments (for spawned processes).
    #[cfg(feature = "zenoh")]
    pub fn to_args(&self) -> Vec<String> {
        let path = world::resolve(&self.world);
        let mut v = vec![
            path.display().to_string(),
            "--seed".into(),
            self.seed.to_string(),
        ];
        for (flag, o) in [
            ("--samples", self.samples),
            ("--steps", self.steps),
            ("--horizon", self.horizon),
            ("--swept", self.swept),
        ] {
            if let Some(x) = o {
                v.push(flag.into());
                v.push(x.to_string());
            }
        }
        v
    }
}

/// `dmbd serve`.
#[derive(Debug, Args)]
pub(crate) struct ServeArgs {
    #[command(flatten)]
    pub inputs: RunInputs,
    /// zenoh endpoint to listen on.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub listen: String,
    /// Fail the run when a round is not complete within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    pub deadline: f64,
    /// Write the final controls and the traffic (JSON) to this file.
    #[arg(long, value_name = "FILE")]
    pub result: Option<PathBuf>,
}

/// `dmbd robot`.
#[derive(Debug, Args)]
pub(crate) struct RobotArgs {
    #[command(flatten)]
    pub inputs: RunInputs,
    /// This robot's name in the world.
    #[arg(long)]
    pub id: String,
    /// zenoh endpoint of the server.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Give up when the server does not answer within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    pub deadline: f64,
    /// Worker threads of this robot's CPU backend.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

fn timing(deadline: f64) -> Result<Timing> {
    if !(deadline.is_finite() && deadline > 0.0 && deadline <= 86_400.0) {
        bail!("--deadline: {deadline} s is not in (0, 86400]");
    }
    Ok(Timing {
        deadline: Duration::from_secs_f64(deadline),
        ..Timing::default()
    })
}

#[cfg(feature = "zenoh")]
pub(crate) use with_zenoh::{cmd_robot, cmd_serve, plan_over_zenoh};

#[cfg(not(feature = "zenoh"))]
pub(crate) use without_zenoh::{cmd_robot, cmd_serve, plan_over_zenoh};

#[cfg(not(feature = "zenoh"))]
mod without_zenoh {
    use super::*;

    const WHY: &str = "this build has no network transport (built without the `zenoh` feature)";

    pub(crate) fn cmd_serve(a: ServeArgs) -> Result<i32> {
        timing(a.deadline)?;
        a.inputs.load()?;
        bail!("dmbd serve: {WHY}")
    }

    pub(crate) fn cmd_robot(a: RobotArgs) -> Result<i32> {
        timing(a.deadline)?;
        a.inputs.load()?;
        bail!("dmbd robot: {WHY}")
    }

    pub(crate) fn plan_over_zenoh(
        _inputs: &RunInputs,
        _sc: &Scenario,
    ) -> Result<crate::experiment::Outcome> {
        bail!("--transport zenoh: {WHY}")
    }
}

#[cfg(feature = "zenoh")]
mod with_zenoh {
    use std::process::{Child, Command, Stdio};
    use std::time::Instant;

    use super::*;
    use crate::backend::cpu::{CpuBackend, Kernel};
    use crate::experiment::{Outcome, PlanParts, outcome_from_plan};
    use crate::net::robot::RobotNode;
    use crate::net::server::{ServeResult, ServerSpec, run_server};
    use crate::net::session::{ZenohLink, free_port};
    use crate::problem::WorkCounts;

    pub(crate) fn cmd_serve(a: ServeArgs) -> Result<i32> {
        let t = timing(a.deadline)?;
        let (sc, hash) = a.inputs.load()?;
        let spec = ServerSpec::from_scenario(&sc, hash);
        drop(sc);
        let mut link = ZenohLink::server(&a.listen, hash)
            .with_context(|| format!("cannot listen on {}", a.listen))?;
        let out = run_server(&spec, &mut link, t);
        let _ = link.close();
        let mut out = out?;
        out.communication.transport = "zenoh".into();
        out.communication.endpoint = a.listen.clone();
        let res = ServeResult::new(hash, &out);
        if let Some(f) = &a.result {
            let text = serde_json::to_string(&res).context("cannot encode the result")?;
            std::fs::write(f, text).with_context(|| format!("cannot write {}", f.display()))?;
        }
        let c = &out.communication;
        println!(
            "served {} robots · {} rounds in {:.3} s · {:.0} B per robot per step · round {:.2} ms median, {:.2} max · {} rejected",
            spec.names.len(),
            c.rounds,
            out.planning_time_s,
            c.bytes_per_robot_per_step,
            c.round_latency_ms.median,
            c.round_latency_ms.max,
            c.rejected.total()
        );
        Ok(0)
    }

    pub(crate) fn cmd_robot(a: RobotArgs) -> Result<i32> {
        let t = timing(a.deadline)?;
        let (sc, hash) = a.inputs.load()?;
        let seed = sc.seed;
        // from here on the process holds this robot's problem and the public roster only
        let node = RobotNode::from_scenario(sc, &a.id, seed, hash)?;
        let backend = CpuBackend::with_kernel(a.threads, Kernel::Lanes)
            .context("cannot start worker threads")?;
        let mut link = ZenohLink::robot(&a.connect, hash, node.id())
            .with_context(|| format!("cannot connect to {}", a.connect))?;
        let out = node.run(&backend, &mut link, t);
        let _ = link.close();
        let out = out?;
        println!(
            "robot {} done · {} rollouts · {} resends · {} rejected",
            a.id, out.counts.rollouts, out.resends, out.rejected
        );
        Ok(0)
    }

    /// Child processes that are killed (and reaped) when dropped unless they exited.
    #[derive(Default)]
    struct Children(Vec<(String, Child)>);

    impl Drop for Children {
        fn drop(&mut self) {
            for (_, c) in &mut self.0 {
                if matches!(c.try_wait(), Ok(None)) {
                    let _ = c.kill();
                }
                let _ = c.wait();
            }
        }
    }

    /// Spawn `dmbd serve` and one `dmbd robot` per robot on this machine over loopback,
    /// wait for the plan, and validate and report it as `world` does.
    pub(crate) fn plan_over_zenoh(inputs: &RunInputs, sc: &Scenario) -> Result<Outcome> {
        let exe = std::env::current_exe().context("cannot find the dmbd executable")?;
        let port = free_port()?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let result =
            std::env::temp_dir().join(format!("dmbd-serve-{}-{port}.json", std::process::id()));
        let args = inputs.to_args();
        let mut kids = Children::default();
        let server = Command::new(&exe)
            .arg("serve")
            .args(&args)
            .args(["--listen", &endpoint, "--result"])
            .arg(&result)
            .stdout(Stdio::null())
            .spawn()
            .context("cannot start dmbd serve")?;
        kids.0.push(("server".into(), server));
        for r in &sc.robots {
            let c = Command::new(&exe)
                .arg("robot")
                .args(&args)
                .args(["--id", &r.name, "--connect", &endpoint])
                .stdout(Stdio::null())
                .spawn()
                .with_context(|| format!("cannot start dmbd robot --id {}", r.name))?;
            kids.0.push((format!("robot {}", r.name), c));
        }
        // the server ends the run; a process that fails ends it too (the others are killed)
        let started = Instant::now();
        let limit = Timing::default().deadline * (sc.diffusion.steps as u32 + 2);
        loop {
            let mut server_done = false;
            for (name, c) in &mut kids.0 {
                if let Some(st) = c.try_wait().with_context(|| format!("{name}: wait"))? {
                    if !st.success() {
                        bail!("{name} failed ({st}); the other processes were stopped");
                    }
                    if name == "server" {
                        server_done = true;
                    }
                }
            }
            if server_done {
                break;
            }
            if started.elapsed() > limit {
                bail!("the networked plan did not finish within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let text = std::fs::read_to_string(&result)
            .with_context(|| format!("cannot read the server's result {}", result.display()));
        let _ = std::fs::remove_file(&result);
        let res: ServeResult =
            serde_json::from_str(&text?).context("the server's result does not parse")?;
        // robots exit right after `Done`; give them a moment before the guard kills them
        let grace = Instant::now() + Duration::from_secs(5);
        while Instant::now() < grace
            && kids
                .0
                .iter_mut()
                .any(|(_, c)| matches!(c.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        drop(kids);
        let controls = res.controls();
        let shapes_ok = controls.len() == sc.robots.len()
            && sc
                .robots
                .iter()
                .zip(&controls)
                .all(|(r, u)| u.len() == sc.horizon * r.dynamics.control_dim());
        if !shapes_ok || res.final_cost.len() != sc.robots.len() {
            bail!("the server's result does not fit the world's robots");
        }
        let mut o = outcome_from_plan(
            sc,
            PlanParts {
                planner: "dmbd".into(),
                controls,
                iterations: res.communication.rounds.saturating_sub(1),
                planning_time_s: res.planning_time_s,
                counts: WorkCounts {
                    rollouts: res.counts[0],
                    rollout_steps: res.counts[1],
                    pair_checks: res.counts[2],
                },
                final_cost: res.final_cost,
                threads: sc.robots.len(),
                backend: "cpu".into(),
            },
        );
        o.report.communication = Some(res.communication);
        Ok(o)
    }
}
