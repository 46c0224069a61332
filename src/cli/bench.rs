//! `dmbd bench`: the experiment harness (see [`crate::bench`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::net::SizeArgs;
use super::{BackendKind, PlannerArg, make_backend};
use crate::bench::{self, BenchConfig, OverrideSet, RunInfo, Target};
use crate::planner::PlannerKind;

/// Sweep a world family over N (or run one world) for several planners and seeds.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// World family (circ_swap, rect_swap, multi_floor), a single world (parking,
    /// rush_hour, or any world file), or a folder tree of CL-CBS instances (each planned
    /// once, summarised per set; README, "CL-CBS instances").
    family: String,
    /// Team sizes: a list `2,4,8`, a range `2..20` (every second N: 2, 4, …, 20) or
    /// `2..20:1` (every N). Default: the family's shipped sizes (2..20, multi_floor 2..10).
    #[arg(long, value_name = "SPEC")]
    n: Option<String>,
    /// Planners, comma-separated (default: dmbd,mbd,cem,mppi,d4orm; a folder of
    /// instances: dmbd only).
    #[arg(long, value_enum, value_delimiter = ',')]
    planners: Option<Vec<PlannerArg>>,
    /// A folder of instances: the planning costs also look at K poses between control steps
    /// (sets every robot's `swept`). 0 (default): at the steps only, and the repair phase
    /// sweeps the costs of a car whose own check finds a contact between steps (the check
    /// itself always looks between steps).
    #[arg(long, value_name = "K", default_value_t = 0)]
    swept: usize,
    /// Trials per configuration; trial s uses seed s for the initial conditions and the
    /// planner.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
    /// Output directory (default: out/bench/<family>, or out/bench/<family>-gpu with
    /// `--backend gpu`). An existing trials.jsonl there is resumed.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Skip (and record as skipped) configurations whose estimated memory exceeds this (a
    /// folder of instances: such an instance is recorded as an error, not planned; default
    /// there 80 % of this machine's memory).
    #[arg(long, value_name = "MB")]
    budget_mb: Option<f64>,
    /// Problem-size overrides.
    #[command(flatten)]
    size: SizeArgs,
    /// Override the centralised planners' joint samples S_c.
    #[arg(long)]
    samples_central: Option<usize>,
    /// Override the worlds' planning attempts (1: the paper's one-shot planner; more:
    /// random restarts while a plan fails validation).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::world::MAX_ATTEMPTS as u64))]
    attempts: Option<u64>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendKind,
}

/// The command line as typed, quoted for a POSIX shell where needed.
pub(crate) fn command_line() -> String {
    std::env::args()
        .map(|a| {
            if !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c))
            {
                a
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Run `dmbd bench`: exit code 0 when the sweep finished (whatever the plans did).
pub fn cmd_bench(a: BenchArgs) -> Result<i32> {
    if std::path::Path::new(&a.family).is_dir() {
        return cmd_bench_instances(a);
    }
    let target = Target::parse(&a.family)?;
    let overrides = OverrideSet {
        samples: a.size.samples,
        steps: a.size.steps,
        horizon: a.size.horizon,
        samples_central: a.samples_central,
        attempts: a.attempts.map(|k| k as usize),
        dmbd: a.size.dmbd.as_ref().map(crate::settings::canonical),
        no_arrive: a.size.no_arrive,
    };
    let ns = target.team_sizes(a.n.as_deref(), &overrides)?;
    if let Some(b) = a.budget_mb
        && !(b.is_finite() && b > 0.0)
    {
        return Err(bench::BenchError::Input(format!("--budget-mb must be > 0, got {b}")).into());
    }
    let mut planners: Vec<PlannerKind> = Vec::new();
    let chosen = a.planners.unwrap_or_else(|| {
        vec![
            PlannerArg::Dmbd,
            PlannerArg::Mbd,
            PlannerArg::Cem,
            PlannerArg::Mppi,
            PlannerArg::D4orm,
        ]
    });
    for p in chosen {
        let p = PlannerKind::from(p);
        if !planners.contains(&p) {
            planners.push(p);
        }
    }
    let paper = a.size.dmbd.as_ref().is_some_and(|d| {
        let mut s = crate::settings::DmbdSettings::default();
        s.apply(d);
        s.is_paper()
    });
    // the backend serves every world of the sweep: the GPU only for the paper profile
    let refusal = (!paper).then(|| {
        "the DMBD settings are not the paper profile, the only one the GPU kernels implement"
            .to_string()
    });
    let backend = make_backend(a.backend, a.threads, refusal)?.backend;
    // trials are keyed without the backend: a GPU sweep gets its own default directory
    let out = a.out.unwrap_or_else(|| {
        let dir = match backend.name() {
            "gpu" => format!("{}-gpu", target.name()),
            _ => target.name().to_string(),
        };
        PathBuf::from("out/bench").join(dir)
    });
    let cfg = BenchConfig {
        target,
        ns,
        planners,
        trials: a.trials,
        overrides,
        budget_mb: a.budget_mb,
        out,
        info: RunInfo {
            command: command_line(),
            machine: bench::machine_line(backend.as_ref()),
        },
    };
    let r = bench::run_sweep(&cfg, backend)?;
    print!("{}", r.markdown);
    println!(
        "\n{} trials: {} resumed, {} run now",
        r.planned, r.resumed, r.ran
    );
    println!(
        "outputs: {}",
        r.files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(0)
}

/// `dmbd bench DIR`: every CL-CBS instance under DIR once ([`crate::bench::instances`]).
fn cmd_bench_instances(a: BenchArgs) -> Result<i32> {
    use crate::bench::instances::{InstanceBench, run};
    let only = |what: &str| {
        anyhow::anyhow!(
            "{what} does not apply to a folder of instances (each is planned once, with DMBD)"
        )
    };
    if a.n.is_some() {
        return Err(only("--n"));
    }
    if a.samples_central.is_some() {
        return Err(only("--samples-central"));
    }
    if a.planners
        .as_ref()
        .is_some_and(|p| p.iter().any(|p| *p != PlannerArg::Dmbd))
    {
        return Err(only("a planner other than dmbd"));
    }
    if a.trials != 50 {
        return Err(only("--trials"));
    }
    if let Some(b) = a.budget_mb
        && !(b.is_finite() && b > 0.0)
    {
        anyhow::bail!("--budget-mb must be > 0, got {b}");
    }
    let dir = PathBuf::from(&a.family);
    let name = dir
        .file_name()
        .map_or("instances".into(), |n| n.to_string_lossy().into_owned());
    let backend = make_backend(
        a.backend,
        a.threads,
        Some("CL-CBS instances use the GoalHeading term, which the GPU kernels lack".into()),
    )?
    .backend;
    let b = InstanceBench {
        dir,
        out: a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out/bench").join(name)),
        overrides: crate::world::Overrides {
            samples: a.size.samples,
            steps: a.size.steps,
            horizon: a.size.horizon,
            dmbd: a.size.dmbd,
            ..Default::default()
        },
        attempts: a.attempts.map(|k| k as usize),
        swept: a.swept,
        budget_mb: a.budget_mb.unwrap_or_else(crate::memory::default_budget_mb),
        command: command_line(),
        machine: bench::machine_line(backend.as_ref()),
    };
    let mut progress = |i: usize, n: usize, t: &crate::bench::instances::InstanceTrial| {
        let verdict = match (t.success, &t.error) {
            (Some(true), _) => "success".to_string(),
            (Some(false), _) => "failed".to_string(),
            (None, e) => format!("error: {}", e.as_deref().unwrap_or("?")),
        };
        eprintln!(
            "[{i}/{n}] {} · {verdict} · {}",
            t.instance,
            t.planning_time_s
                .map_or(String::new(), |s| format!("{s:.2} s"))
        );
    };
    let (trials, md) = run(&b, backend, &mut progress)?;
    print!("{md}");
    println!(
        "outputs: {}, {}, {} ({} instances)",
        b.out.join("trials.jsonl").display(),
        b.out.join("summary.md").display(),
        b.out.join("summary.csv").display(),
        trials.len()
    );
    Ok(0)
}
