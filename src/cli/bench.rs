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
    /// World family (circ_swap, rect_swap, multi_floor), or a single world (parking,
    /// rush_hour, or any world file).
    family: String,
    /// Team sizes: a list `2,4,8`, a range `2..20` (every second N: 2, 4, …, 20) or
    /// `2..20:1` (every N). Default: the family's shipped sizes (2..20, multi_floor 2..10).
    #[arg(long, value_name = "SPEC")]
    n: Option<String>,
    /// Planners, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "dmbd,mbd,cem,mppi,d4orm"
    )]
    planners: Vec<PlannerArg>,
    /// Trials per configuration; trial s uses seed s for the initial conditions and the
    /// planner.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
    /// Output directory (default: out/bench/<family>, or out/bench/<family>-gpu with
    /// `--backend gpu`). An existing trials.jsonl there is resumed.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Skip (and record as skipped) configurations whose estimated memory exceeds this.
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
    let target = Target::parse(&a.family)?;
    let overrides = OverrideSet {
        samples: a.size.samples,
        steps: a.size.steps,
        horizon: a.size.horizon,
        samples_central: a.samples_central,
        attempts: a.attempts.map(|k| k as usize),
        dmbd: a.size.dmbd.as_ref().map(crate::settings::canonical),
    };
    let ns = target.team_sizes(a.n.as_deref(), &overrides)?;
    if let Some(b) = a.budget_mb
        && !(b.is_finite() && b > 0.0)
    {
        return Err(bench::BenchError::Input(format!("--budget-mb must be > 0, got {b}")).into());
    }
    let mut planners: Vec<PlannerKind> = Vec::new();
    for p in a.planners {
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
