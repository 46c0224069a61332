//! `dmbd serve`, `dmbd robot` and `world --transport zenoh`: robots as separate processes,
//! their network flags (deadlines, fault injection, the zenoh configuration file) and the
//! spawner that starts, kills (`--kill`) and restarts (`--respawn-ms`) robot processes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::net::Timing;
use crate::net::faults::Faults;
use crate::net::protocol::world_hash;
use crate::world::{self, Overrides, Scenario};

/// `--samples`, `--steps`, `--horizon`, `--dmbd`, `--no-arrive`: the overrides of the
/// world that every planning command takes.
#[derive(Clone, Copy, Debug, Default, Args)]
pub(crate) struct SizeArgs {
    /// Override every robot's samples per step.
    #[arg(long)]
    pub samples: Option<usize>,
    /// Override the diffusion schedule length M (M − 1 denoising steps).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Override the horizon T.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// DMBD settings over the world's `dmbd` block, in the block's RON syntax, e.g.
    /// `--dmbd "(profile: paper)"` or `--dmbd "(clip: false)"` (see README, "Planner
    /// settings").
    #[arg(long, value_name = "RON", value_parser = parse_dmbd_flag)]
    pub dmbd: Option<crate::settings::DmbdFile>,
    /// Plan and check the world without its `arrive` option (no terminal speed term, final
    /// speeds not checked): e.g. the paper's parking task
    #[arg(long)]
    pub no_arrive: bool,
}

/// Parse the `--dmbd` flag's RON text.
fn parse_dmbd_flag(text: &str) -> Result<crate::settings::DmbdFile, String> {
    crate::settings::parse_flag(text)
}

impl SizeArgs {
    /// The overrides for [`world::load`].
    pub fn overrides(&self) -> Overrides {
        Overrides {
            samples: self.samples,
            steps: self.steps,
            horizon: self.horizon,
            dmbd: self.dmbd,
            no_arrive: self.no_arrive,
        }
    }
}

/// What fixes the problem every process plans: the world and what changes it.
#[derive(Clone, Debug, Args)]
pub(crate) struct RunInputs {
    /// World file, or a name in worlds/.
    pub world: String,
    /// Planner seed, also the seed of randomised initial conditions.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = super::parse_seed)]
    pub seed: u64,
    /// Problem-size overrides.
    #[command(flatten)]
    pub size: SizeArgs,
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
        let mut sc = super::load_world(&self.world, &path, self.seed, &self.size.overrides())?;
        if !sc.moving_obstacles.is_empty() {
            anyhow::bail!(
                "{}: the world has moving obstacles, which robots over the network do not \
                 see yet (the server broadcasts robots only); plan it with `dmbd world`",
                path.display()
            );
        }
        if let Some(k) = self.swept {
            world::set_swept(&mut sc, k)?;
        }
        // robots over the network run the settings' per-robot parts only
        sc.settings = sc.settings.networked().0;
        let opt = |o: Option<usize>| o.map_or(u64::MAX, |v| v as u64);
        let settings = self.size.dmbd.as_ref().map_or(u64::MAX, |d| {
            world_hash(&crate::settings::canonical(d), 0, &[])
        });
        let hash = world_hash(
            &text,
            self.seed,
            &[
                opt(self.size.samples),
                opt(self.size.steps),
                opt(self.size.horizon),
                opt(self.swept),
                settings,
                u64::from(self.size.no_arrive),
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
            ("--samples", self.size.samples),
            ("--steps", self.size.steps),
            ("--horizon", self.size.horizon),
            ("--swept", self.swept),
        ] {
            if let Some(x) = o {
                v.push(flag.into());
                v.push(x.to_string());
            }
        }
        if let Some(d) = &self.size.dmbd {
            v.push("--dmbd".into());
            v.push(crate::settings::canonical(d));
        }
        v
    }
}

/// Deadlines, fault injection and the zenoh configuration: shared by `serve`, `robot` and
/// `world --transport zenoh` (which passes them on to the processes it spawns; each
/// process uses the ones that concern its side).
#[derive(Clone, Debug, Args)]
pub(crate) struct NetArgs {
    /// Server: every robot must join (send its initial iterate) within this many seconds.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub join_timeout: f64,
    /// Server: a round closes this many ms after the previous broadcast; robots whose
    /// update is missing are rebroadcast with their last known trajectory (stale).
    #[arg(long, default_value_t = 1000.0, value_name = "MS")]
    pub deadline_ms: f64,
    /// Server: a robot that misses K consecutive rounds is reported lost; the others go on.
    #[arg(long, default_value_t = 5, value_name = "K")]
    pub lost_after: usize,
    /// Robot: resend the latest message when the server said nothing for this many ms.
    #[arg(long, default_value_t = 20.0, value_name = "MS")]
    pub resend_ms: f64,
    /// Robot: give up when the server said nothing usable for this many seconds.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub server_timeout: f64,
    /// Fault injection: drop each message with probability P (sender side, every process).
    #[arg(long, value_name = "P")]
    pub drop: Option<String>,
    /// Fault injection: hold each message back MS ± J ms (uniform; sender side).
    #[arg(long, value_name = "MS±J", allow_hyphen_values = true)]
    pub delay: Option<String>,
    /// Seed of the fault-injection draws (default: the planner seed); each process draws
    /// its own stream from it.
    #[arg(long, value_name = "SEED")]
    pub fault_seed: Option<u64>,
    /// A zenoh JSON5 configuration file (TLS, access control, …): what it sets wins, our
    /// loopback-only defaults fill in where it is silent, endpoint flags win over both.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl NetArgs {
    /// The timing, checked.
    pub fn timing(&self) -> Result<Timing> {
        let check = |flag: &str, v: f64, lo: f64, hi: f64, unit: &str| -> Result<Duration> {
            if !(v.is_finite() && v > lo && v <= hi) {
                bail!("--{flag}: {v} {unit} is not in ({lo}, {hi}]");
            }
            Ok(Duration::from_secs_f64(if unit == "ms" {
                v / 1e3
            } else {
                v
            }))
        };
        if self.lost_after == 0 {
            bail!("--lost-after: 0 is not allowed (K ≥ 1 consecutive missed rounds)");
        }
        Ok(Timing {
            join: check("join-timeout", self.join_timeout, 0.0, 86_400.0, "s")?,
            deadline: check("deadline-ms", self.deadline_ms, 0.0, 3_600_000.0, "ms")?,
            lost_after: self.lost_after,
            resend: check("resend-ms", self.resend_ms, 0.0, 3_600_000.0, "ms")?,
            server_timeout: check("server-timeout", self.server_timeout, 0.0, 86_400.0, "s")?,
        })
    }

    /// The faults, checked.
    pub fn faults(&self) -> Result<Faults> {
        let mut f = Faults::default();
        if let Some(p) = &self.drop {
            f.drop = Faults::parse_drop(p)?;
        }
        if let Some(d) = &self.delay {
            (f.delay_ms, f.jitter_ms) = Faults::parse_delay(d)?;
        }
        Ok(f)
    }

    /// True when any flag differs from its default (they need `--transport zenoh`).
    pub fn any_set(&self) -> bool {
        !self.to_args().is_empty()
    }

    /// The flags that differ from their defaults, as arguments for a spawned process.
    pub fn to_args(&self) -> Vec<String> {
        let d = NetArgs::default();
        let mut v = Vec::new();
        let mut num = |flag: &str, x: f64, def: f64| {
            if x != def {
                v.push(flag.to_string());
                v.push(x.to_string());
            }
        };
        num("--join-timeout", self.join_timeout, d.join_timeout);
        num("--deadline-ms", self.deadline_ms, d.deadline_ms);
        num("--lost-after", self.lost_after as f64, d.lost_after as f64);
        num("--resend-ms", self.resend_ms, d.resend_ms);
        num("--server-timeout", self.server_timeout, d.server_timeout);
        for (flag, o) in [("--drop", &self.drop), ("--delay", &self.delay)] {
            if let Some(x) = o {
                v.push(flag.into());
                v.push(x.clone());
            }
        }
        if let Some(s) = self.fault_seed {
            v.push("--fault-seed".into());
            v.push(s.to_string());
        }
        if let Some(f) = &self.zenoh_config {
            v.push("--zenoh-config".into());
            v.push(f.display().to_string());
        }
        v
    }
}

impl Default for NetArgs {
    fn default() -> Self {
        let t = Timing::default();
        NetArgs {
            join_timeout: t.join.as_secs_f64(),
            deadline_ms: t.deadline.as_secs_f64() * 1e3,
            lost_after: t.lost_after,
            resend_ms: t.resend.as_secs_f64() * 1e3,
            server_timeout: t.server_timeout.as_secs_f64(),
            drop: None,
            delay: None,
            fault_seed: None,
            zenoh_config: None,
        }
    }
}

/// `world --transport zenoh` only: kill robot processes mid-plan, and start them again.
#[derive(Clone, Debug, Default, Args)]
pub(crate) struct SpawnArgs {
    /// Fault injection: robot NAME's process dies (exit status 137 at once, no goodbye)
    /// when it reaches denoising step STEP; repeatable.
    #[arg(long, value_name = "NAME@STEP")]
    pub kill: Vec<String>,
    /// Start a killed robot's process again this many ms after it died (it rejoins from
    /// the current step).
    #[arg(long, value_name = "MS")]
    pub respawn_ms: Option<u64>,
}

impl SpawnArgs {
    /// The kills, checked against the world's robots.
    pub fn kills(&self, sc: &Scenario) -> Result<Vec<(String, usize)>> {
        self.kill
            .iter()
            .map(|k| {
                let bad = || anyhow::anyhow!("--kill: {k:?} is not NAME@STEP (e.g. r0@20)");
                let (name, step) = k.split_once('@').ok_or_else(bad)?;
                let step: usize = step.trim().parse().map_err(|_| bad())?;
                if !sc.robots.iter().any(|r| r.name == name) {
                    bail!(
                        "--kill: no robot named {name:?} (robots: {})",
                        sc.robots
                            .iter()
                            .map(|r| r.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
                Ok((name.to_string(), step))
            })
            .collect()
    }
}

/// `dmbd serve`.
#[derive(Debug, Args)]
pub(crate) struct ServeArgs {
    #[command(flatten)]
    pub inputs: RunInputs,
    /// zenoh endpoint to listen on (default: the configuration file's, else
    /// tcp/127.0.0.1:7447).
    #[arg(long)]
    pub listen: Option<String>,
    /// Deadlines, faults, zenoh configuration.
    #[command(flatten)]
    pub net: NetArgs,
    /// Write the final controls and the traffic (JSON) to this file.
    #[arg(long, value_name = "FILE")]
    pub result: Option<PathBuf>,
    /// Record the final plan (every robot's planned path and poses, the world's markers)
    /// as ROS 2 messages in this MCAP file (README, "ROS 2 and Foxglove").
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

/// `dmbd robot`.
#[derive(Debug, Args)]
pub(crate) struct RobotArgs {
    #[command(flatten)]
    pub inputs: RunInputs,
    /// This robot's name in the world.
    #[arg(long)]
    pub id: String,
    /// zenoh endpoint of the server (default: the configuration file's, else
    /// tcp/127.0.0.1:7447).
    #[arg(long)]
    pub connect: Option<String>,
    /// Deadlines, faults, zenoh configuration.
    #[command(flatten)]
    pub net: NetArgs,
    /// Worker threads of this robot's CPU backend.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Fault injection: end this process at once (exit status 137, no goodbye, the zenoh
    /// session not closed) on reaching denoising step STEP.
    #[arg(long, value_name = "STEP")]
    pub crash_at: Option<usize>,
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
        a.net.timing()?;
        a.net.faults()?;
        a.inputs.load()?;
        bail!("dmbd serve: {WHY}")
    }

    pub(crate) fn cmd_robot(a: RobotArgs) -> Result<i32> {
        a.net.timing()?;
        a.net.faults()?;
        a.inputs.load()?;
        bail!("dmbd robot: {WHY}")
    }

    pub(crate) fn plan_over_zenoh(
        _inputs: &RunInputs,
        net: &NetArgs,
        spawn: &SpawnArgs,
        sc: &Scenario,
    ) -> Result<crate::experiment::Outcome> {
        net.timing()?;
        net.faults()?;
        spawn.kills(sc)?;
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
    use crate::math::Real;
    use crate::net::NetError;
    use crate::net::faults::FaultyLink;
    use crate::net::robot::RobotNode;
    use crate::net::server::{ServeResult, ServerSpec, run_server};
    use crate::net::session::{DEFAULT_ENDPOINT, ZenohLink, free_port};
    use crate::problem::WorkCounts;

    /// The fault seed of a run: the flag, else the planner seed.
    fn fault_seed(net: &NetArgs, inputs: &RunInputs) -> u64 {
        net.fault_seed.unwrap_or(inputs.seed)
    }

    pub(crate) fn cmd_serve(a: ServeArgs) -> Result<i32> {
        let t = a.net.timing()?;
        let faults = a.net.faults()?;
        let (sc, hash) = a.inputs.load()?;
        crate::cli::ros2::check_mcap(a.mcap.as_deref())?;
        let spec = ServerSpec::from_scenario(&sc, hash);
        let file = a.net.zenoh_config.as_deref();
        let link = ZenohLink::server(a.listen.as_deref(), hash, file).with_context(|| {
            format!(
                "cannot listen on {}",
                a.listen.as_deref().unwrap_or("the configured endpoints")
            )
        })?;
        let mut link = FaultyLink::new(link, faults, fault_seed(&a.net, &a.inputs), u64::MAX);
        let out = run_server(&spec, &mut link, t, faults);
        let _ = link.into_inner().close();
        let mut out = out?;
        out.communication.transport = "zenoh".into();
        out.communication.endpoint = a.listen.clone().unwrap_or_else(|| {
            if file.is_some() {
                "(configuration file)".into()
            } else {
                DEFAULT_ENDPOINT.into()
            }
        });
        if let Some(f) = &a.mcap {
            // the plan as `world` validates it: each robot's model rolled out from its start
            let controls: Vec<_> = out.finals.iter().map(|f| f.controls.clone()).collect();
            let poses = crate::validation::team_poses(
                &sc,
                &crate::validation::rollout_team(&sc, &controls),
            );
            let mut meta = crate::cli::ros2::Metadata::new();
            meta.insert("world".into(), sc.name.clone());
            meta.insert("planner".into(), "dmbd".into());
            meta.insert("seed".into(), a.inputs.seed.to_string());
            meta.insert(
                "served_by".into(),
                "dmbd serve (robots as processes over zenoh)".into(),
            );
            crate::cli::ros2::write_plan_mcap(f, &sc, &poses, None, None, meta)?;
        }
        drop(sc);
        let res = ServeResult::new(hash, &out);
        if let Some(f) = &a.result {
            let text = serde_json::to_string(&res).context("cannot encode the result")?;
            std::fs::write(f, text).with_context(|| format!("cannot write {}", f.display()))?;
        }
        let c = &out.communication;
        println!(
            "served {} robots · {} rounds in {:.3} s · {:.0} B per robot per step · round {:.2} ms median, {:.2} max · {} rejected · {} deadline misses · {} lost, {} rejoined",
            spec.names.len(),
            c.rounds,
            out.planning_time_s,
            c.bytes_per_robot_per_step,
            c.round_latency_ms.median,
            c.round_latency_ms.max,
            c.rejected.total(),
            c.deadline_misses,
            c.lost.len(),
            c.rejoined.len()
        );
        Ok(0)
    }

    pub(crate) fn cmd_robot(a: RobotArgs) -> Result<i32> {
        let t = a.net.timing()?;
        let faults = a.net.faults()?;
        let (sc, hash) = a.inputs.load()?;
        let seed = sc.seed;
        // from here on the process holds this robot's problem and the public roster only
        let node = RobotNode::from_scenario(sc, &a.id, seed, hash)?;
        let backend = CpuBackend::with_kernel(a.threads, Kernel::Lanes)
            .context("cannot start worker threads")?;
        let link = ZenohLink::robot(
            a.connect.as_deref(),
            hash,
            node.id(),
            a.net.zenoh_config.as_deref(),
        )
        .with_context(|| {
            format!(
                "cannot connect to {}",
                a.connect.as_deref().unwrap_or("the configured endpoints")
            )
        })?;
        let stream = node.id() as u64;
        let mut link = FaultyLink::new(link, faults, fault_seed(&a.net, &a.inputs), stream);
        match node.run(&backend, &mut link, t, a.crash_at) {
            // a crash as asked: no goodbye, no destructors, the status kill -9 leaves (an
            // abort would do too, but may leave core files behind)
            Err(NetError::Crashed { .. }) => std::process::exit(137),
            Err(e) => {
                let _ = link.into_inner().close();
                Err(e.into())
            }
            Ok(out) => {
                let _ = link.into_inner().close();
                println!(
                    "robot {} done · {} rollouts · {} resends · {} resumed · {} rejected",
                    a.id, out.counts.rollouts, out.resends, out.resumed, out.rejected
                );
                Ok(0)
            }
        }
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
    /// wait for the plan, and validate and report it as `world` does. A robot process that
    /// dies does not end the run: the server reports it stale, then lost, and the plan is
    /// judged as it stands. Only the server's failure fails the run.
    pub(crate) fn plan_over_zenoh(
        inputs: &RunInputs,
        net: &NetArgs,
        spawn: &SpawnArgs,
        sc: &Scenario,
    ) -> Result<Outcome> {
        let timing = net.timing()?;
        net.faults()?;
        let kills = spawn.kills(sc)?;
        let exe = std::env::current_exe().context("cannot find the dmbd executable")?;
        let port = free_port()?;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let result =
            std::env::temp_dir().join(format!("dmbd-serve-{}-{port}.json", std::process::id()));
        let mut args = inputs.to_args();
        args.extend(net.to_args());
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
        let robot = |name: &str, crash: Option<usize>| -> Result<Child> {
            let mut c = Command::new(&exe);
            c.arg("robot")
                .args(&args)
                .args(["--id", name, "--connect", &endpoint])
                .stdout(Stdio::null());
            if let Some(s) = crash {
                c.args(["--crash-at", &s.to_string()]);
            }
            c.spawn()
                .with_context(|| format!("cannot start dmbd robot --id {name}"))
        };
        for r in &sc.robots {
            let crash = kills.iter().find(|(n, _)| *n == r.name).map(|(_, s)| *s);
            kids.0.push((r.name.clone(), robot(&r.name, crash)?));
        }
        // the server ends the run; robots that die are the server's to judge
        let started = Instant::now();
        let rounds = sc.diffusion.steps as u32 + 1;
        let limit = timing.join + (timing.deadline + Duration::from_secs(1)) * rounds * 2;
        let mut killed: Vec<String> = Vec::new();
        let mut respawned: Vec<String> = Vec::new();
        // robot index in `kids` → when it died
        let mut dead: Vec<(usize, Instant)> = Vec::new();
        loop {
            let (server, robots) = kids.0.split_at_mut(1);
            if let Some(st) = server[0].1.try_wait().context("server: wait")? {
                if !st.success() {
                    bail!("the server failed ({st}); the robot processes were stopped");
                }
                break;
            }
            for (i, (name, c)) in robots.iter_mut().enumerate() {
                if dead.iter().any(|(j, _)| *j == i) {
                    continue;
                }
                if let Some(st) = c
                    .try_wait()
                    .with_context(|| format!("robot {name}: wait"))?
                    && !st.success()
                {
                    if kills.iter().any(|(n, _)| n == name) && !killed.contains(name) {
                        killed.push(name.clone());
                    } else {
                        eprintln!("robot {name} exited ({st}); the server goes on without it");
                    }
                    dead.push((i, Instant::now()));
                }
            }
            if let Some(ms) = spawn.respawn_ms {
                let due: Vec<usize> = dead
                    .iter()
                    .filter(|(i, t)| {
                        let name = &robots[*i].0;
                        killed.contains(name)
                            && !respawned.contains(name)
                            && t.elapsed() >= Duration::from_millis(ms)
                    })
                    .map(|(i, _)| *i)
                    .collect();
                for i in due {
                    let name = robots[i].0.clone();
                    robots[i].1 = robot(&name, None)?;
                    dead.retain(|(j, _)| *j != i);
                    respawned.push(name);
                }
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
                    ..Default::default()
                },
                final_cost: res
                    .final_cost
                    .iter()
                    .map(|c| c.unwrap_or(Real::NAN))
                    .collect(),
                threads: sc.robots.len(),
                backend: "cpu".into(),
            },
        );
        let mut c = res.communication;
        c.killed = killed;
        c.respawned = respawned;
        o.report.communication = Some(c);
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Debug, Parser)]
    struct Flags {
        #[command(flatten)]
        net: NetArgs,
    }

    /// The flags' defaults are `Timing::default()`'s, so a spawned process gets only the
    /// flags that were given.
    #[test]
    fn net_flag_defaults_are_the_timing_defaults() {
        let f = Flags::parse_from(["dmbd"]);
        assert!(f.net.to_args().is_empty(), "{:?}", f.net.to_args());
        assert_eq!(f.net.timing().unwrap(), Timing::default());
        assert!(!f.net.any_set());
        let f = Flags::parse_from(["dmbd", "--deadline-ms", "250", "--drop", "0.1"]);
        assert_eq!(
            f.net.to_args(),
            ["--deadline-ms", "250", "--drop", "0.1"].map(String::from)
        );
        assert_eq!(f.net.timing().unwrap().deadline, Duration::from_millis(250));
        assert_eq!(f.net.faults().unwrap().drop, 0.1);
    }
}
