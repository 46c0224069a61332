//! `dmbd bench-net`: the fault experiment of issue 6. For every world, drop rate and seed
//! it plans over zenoh as `world --transport zenoh --drop P` does (a server and one
//! process per robot on loopback, faults drawn with the trial's seed), plus an in-process
//! baseline per seed; appends one JSON line per trial to `trials.jsonl` (a rerun resumes)
//! and rebuilds `summary.md` from it: success rate with its Wilson 95 % interval, median
//! planning time, round latency, bytes per robot per step and what the faults did.

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::{Deserialize, Serialize};

use super::bench::command_line;
use super::net::{NetArgs, RunInputs, SizeArgs, SpawnArgs, plan_over_zenoh};
use crate::backend::cpu::{CpuBackend, Kernel};
use crate::bench::stats::{fmt_seconds, median, wilson};
use crate::experiment::{RunOptions, plan_world_with};
use crate::net::faults::Faults;
use crate::planner::PlannerKind;

/// Success and planning time against the message drop rate.
#[derive(Debug, Args)]
pub(crate) struct BenchNetArgs {
    /// Worlds, comma-separated (files or names in worlds/).
    #[arg(value_delimiter = ',', required = true)]
    worlds: Vec<String>,
    /// Drop rates, comma-separated probabilities.
    #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.2")]
    drops: Vec<String>,
    /// Trials per (world, drop rate): seeds 0 … N − 1 (planner, initial conditions and
    /// fault draws).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
    /// Output directory (an existing trials.jsonl there is resumed).
    #[arg(long, default_value = "out/bench-net")]
    out: PathBuf,
    /// Problem-size overrides.
    #[command(flatten)]
    size: SizeArgs,
    /// Threads of the in-process baseline (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Deadlines, delay and zenoh configuration for every networked trial (`--drop` is
    /// set per trial from `--drops`).
    #[command(flatten)]
    net: NetArgs,
}

/// One trial of the experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct NetTrial {
    world: String,
    /// `inproc` or `zenoh`.
    transport: String,
    /// Drop probability (0 for the in-process baseline).
    drop: f64,
    seed: u64,
    /// Samples, steps and horizon overrides (part of the key).
    overrides: [Option<usize>; 3],
    /// The command-line flags of the network settings (part of the key).
    net: Vec<String>,
    /// `ok` or the error.
    status: String,
    success: Option<bool>,
    planning_time_s: Option<f64>,
    round_median_ms: Option<f64>,
    bytes_per_robot_per_step: Option<f64>,
    dropped: Option<u64>,
    resent: Option<u64>,
    deadline_misses: Option<u64>,
    stale_rounds: Option<u64>,
    lost: Option<usize>,
}

impl NetTrial {
    fn key(&self) -> String {
        format!(
            "{}|{}|{}|{}|{:?}|{:?}",
            self.world, self.transport, self.drop, self.seed, self.overrides, self.net
        )
    }
}

fn load(path: &Path) -> Result<Vec<NetTrial>> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(Vec::new());
    };
    // a cut-off last line (an interrupted run) is dropped; any other bad line is an error
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let mut v = Vec::with_capacity(lines.len());
    for (i, l) in lines.iter().enumerate() {
        match serde_json::from_str(l) {
            Ok(t) => v.push(t),
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {}
            Err(e) => bail!("{}:{}: {e}", path.display(), i + 1),
        }
    }
    Ok(v)
}

/// Run (or resume) the experiment; exit code 0 when it finished, whatever the plans did.
pub(crate) fn cmd_bench_net(a: BenchNetArgs) -> Result<i32> {
    if a.net.drop.is_some() {
        bail!("bench-net: give the drop rates with --drops, not --drop");
    }
    let mut drops = Vec::new();
    for d in &a.drops {
        drops.push(Faults::parse_drop(d).map_err(|e| anyhow::anyhow!("--drops: {e}"))?);
    }
    a.net.timing()?;
    a.net.faults()?;
    let net_flags = a.net.to_args();
    let overrides = [a.size.samples, a.size.steps, a.size.horizon];
    let inputs = |world: &str, seed| RunInputs {
        world: world.to_string(),
        seed,
        size: a.size,
        swept: None,
    };
    // every world loads before anything runs
    for w in &a.worlds {
        inputs(w, 0).load()?;
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let path = a.out.join("trials.jsonl");
    let mut records = load(&path)?;
    let finished: HashSet<String> = records
        .iter()
        .filter(|r| r.status == "ok")
        .map(NetTrial::key)
        .collect();
    // failed trials are run again: drop their lines
    let before = records.len();
    records.retain(|r| r.status == "ok");
    if records.len() < before {
        let text: String = records
            .iter()
            .map(|r| serde_json::to_string(r).map(|l| l + "\n"))
            .collect::<Result<_, _>>()
            .context("cannot encode a trial")?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let backend = Arc::new(
        CpuBackend::with_kernel(a.threads, Kernel::Lanes).context("cannot start worker threads")?,
    );
    let mut todo = Vec::new();
    for w in &a.worlds {
        for seed in 0..a.trials {
            todo.push((w.clone(), "inproc", 0.0, seed));
            for &d in &drops {
                todo.push((w.clone(), "zenoh", d, seed));
            }
        }
    }
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    let (mut ran, total) = (0usize, todo.len());
    for (i, (world, transport, drop, seed)) in todo.into_iter().enumerate() {
        let mut t = NetTrial {
            world: world.clone(),
            transport: transport.to_string(),
            drop,
            seed,
            overrides,
            net: if transport == "zenoh" {
                net_flags.clone()
            } else {
                Vec::new()
            },
            status: String::new(),
            success: None,
            planning_time_s: None,
            round_median_ms: None,
            bytes_per_robot_per_step: None,
            dropped: None,
            resent: None,
            deadline_misses: None,
            stale_rounds: None,
            lost: None,
        };
        if finished.contains(&t.key()) {
            continue;
        }
        let inp = inputs(&world, seed);
        let (mut sc, _) = inp.load()?;
        // the networked plan makes one attempt, so the in-process baseline does too
        sc.attempts = 1;
        let outcome = if transport == "inproc" {
            plan_world_with(
                &sc,
                PlannerKind::Dmbd,
                backend.clone(),
                RunOptions::default(),
            )
            .map_err(anyhow::Error::from)
        } else {
            let net = NetArgs {
                drop: Some(drop.to_string()),
                fault_seed: Some(seed),
                ..a.net.clone()
            };
            plan_over_zenoh(&inp, &net, &SpawnArgs::default(), &sc)
        };
        match outcome {
            Ok(o) => {
                let r = o.report;
                t.status = "ok".into();
                t.success = Some(r.success);
                t.planning_time_s = Some(r.planning_time_s);
                if let Some(c) = &r.communication {
                    t.round_median_ms = Some(c.round_latency_ms.median);
                    t.bytes_per_robot_per_step = Some(c.bytes_per_robot_per_step);
                    t.dropped = Some(c.injected.dropped);
                    t.resent = Some(c.resent_messages);
                    t.deadline_misses = Some(c.deadline_misses);
                    t.stale_rounds = Some(c.stale.iter().sum());
                    t.lost = Some(c.lost.len());
                }
            }
            Err(e) => t.status = format!("error: {e:#}"),
        }
        eprintln!(
            "{}/{total} {world} {transport} drop {drop} seed {seed}: {}",
            i + 1,
            match (t.success, t.planning_time_s) {
                (Some(s), Some(p)) => format!(
                    "{} in {}",
                    if s { "success" } else { "failure" },
                    fmt_seconds(p)
                ),
                _ => t.status.clone(),
            }
        );
        let line = serde_json::to_string(&t).context("cannot encode a trial")?;
        writeln!(file, "{line}")
            .and_then(|_| file.sync_data())
            .with_context(|| format!("cannot append to {}", path.display()))?;
        records.push(t);
        ran += 1;
    }
    let md = summary(
        &records,
        &a.worlds,
        &drops,
        &command_line(),
        &machine_line(),
    );
    let sp = a.out.join("summary.md");
    std::fs::write(&sp, &md).with_context(|| format!("cannot write {}", sp.display()))?;
    print!("{md}");
    println!("\n{total} trials: {} resumed, {ran} run now", total - ran);
    println!("outputs: {}, {}", path.display(), sp.display());
    Ok(0)
}

fn machine_line() -> String {
    format!(
        "{} · zenoh on loopback, one process per robot (CPU lane kernel, 1 thread each); in-process baseline on the CPU lane kernel",
        crate::bench::cores_and_build()
    )
}

/// The Markdown summary: one row per (world, transport, drop rate).
fn summary(
    records: &[NetTrial],
    worlds: &[String],
    drops: &[f64],
    command: &str,
    machine: &str,
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "command: `{command}`  \nmachine: {machine}\n");
    let _ = writeln!(
        s,
        "| world | transport | drop | trials | success (Wilson 95 %) | planning time median (min–max) | round median | B per robot per step | dropped | resent | deadline misses | stale rounds | lost |"
    );
    let _ = writeln!(
        s,
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for w in worlds {
        let mut rows: Vec<(&str, f64)> = vec![("inproc", 0.0)];
        rows.extend(drops.iter().map(|&d| ("zenoh", d)));
        for (transport, d) in rows {
            let rs: Vec<&NetTrial> = records
                .iter()
                .filter(|r| &r.world == w && r.transport == transport && r.drop == d)
                .collect();
            if rs.is_empty() {
                continue;
            }
            let n = rs.len() as u64;
            let ok = rs.iter().filter(|r| r.success == Some(true)).count() as u64;
            let rate = match wilson(ok, n, 1.96) {
                Some((lo, hi)) => format!(
                    "{ok}/{n} = {:.0} % ({:.0}–{:.0})",
                    100.0 * ok as f64 / n as f64,
                    100.0 * lo,
                    100.0 * hi
                ),
                None => format!("{ok}/{n}"),
            };
            let times: Vec<f64> = rs.iter().filter_map(|r| r.planning_time_s).collect();
            let time = match median(&times) {
                Some(m) => format!(
                    "{} ({}–{})",
                    fmt_seconds(m),
                    fmt_seconds(times.iter().copied().fold(f64::INFINITY, f64::min)),
                    fmt_seconds(times.iter().copied().fold(0.0, f64::max))
                ),
                None => "–".into(),
            };
            let med = |f: &dyn Fn(&NetTrial) -> Option<f64>, unit: &str, prec: usize| {
                let v: Vec<f64> = rs.iter().filter_map(|r| f(r)).collect();
                median(&v).map_or("–".into(), |m| format!("{m:.prec$}{unit}"))
            };
            let sum = |f: &dyn Fn(&NetTrial) -> Option<u64>| {
                if transport == "inproc" {
                    "–".to_string()
                } else {
                    rs.iter().filter_map(|r| f(r)).sum::<u64>().to_string()
                }
            };
            let _ = writeln!(
                s,
                "| {w} | {transport} | {} | {n} | {rate} | {time} | {} | {} | {} | {} | {} | {} | {} |",
                if transport == "inproc" {
                    "–".to_string()
                } else {
                    format!("{:.0} %", 100.0 * d)
                },
                med(&|r| r.round_median_ms, " ms", 2),
                med(&|r| r.bytes_per_robot_per_step, "", 0),
                sum(&|r| r.dropped),
                sum(&|r| r.resent),
                sum(&|r| r.deadline_misses),
                sum(&|r| r.stale_rounds),
                sum(&|r| r.lost.map(|l| l as u64)),
            );
        }
    }
    let errors: Vec<&NetTrial> = records.iter().filter(|r| r.status != "ok").collect();
    if !errors.is_empty() {
        let _ = writeln!(s, "\n{} trials failed to run:", errors.len());
        for e in errors {
            let _ = writeln!(
                s,
                "- {} drop {} seed {}: {}",
                e.world, e.drop, e.seed, e.status
            );
        }
    }
    s
}
