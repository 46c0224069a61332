//! The `dmbd` command line: argument parsing (clap) and the commands.
//!
//! Exit codes: 0 the plan passed validation, 1 it did not, 2 bad input or usage.

mod bench;

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::backend::Backend;
use crate::backend::cpu::{CpuBackend, Kernel};
use crate::experiment::{Outcome, plan_world, throughput};
use crate::planner::PlannerKind;
use crate::report::svg::plan_svg;
use crate::world::{self, Overrides, Scenario};

/// Distributed Model-Based Diffusion planner for multi-robot teams.
#[derive(Debug, Parser)]
#[command(name = "dmbd", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Plan every robot's trajectory, validate the plan and report.
    World(WorldArgs),
    /// Load and validate a world file without planning; print a summary.
    Check {
        /// World file, or a name in worlds/ (e.g. parking.ron).
        world: String,
        /// Seed of the initial-condition draw.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Sweep a world family over N × planners × seeds; resumable; writes trials.jsonl,
    /// summaries and plots.
    Bench(bench::BenchArgs),
}

/// Planner choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PlannerArg {
    /// Distributed Model-Based Diffusion.
    Dmbd,
    /// Centralised Model-Based Diffusion.
    Mbd,
    /// Cross-entropy method.
    Cem,
    /// Model-predictive path integral.
    Mppi,
    /// D4orm.
    D4orm,
}

impl From<PlannerArg> for PlannerKind {
    fn from(p: PlannerArg) -> Self {
        match p {
            PlannerArg::Dmbd => PlannerKind::Dmbd,
            PlannerArg::Mbd => PlannerKind::Mbd,
            PlannerArg::Cem => PlannerKind::Cem,
            PlannerArg::Mppi => PlannerKind::Mppi,
            PlannerArg::D4orm => PlannerKind::D4orm,
        }
    }
}

/// Backend choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendKind {
    /// A hardware GPU adapter when there is one (DMBD plans on it), else the CPU.
    Auto,
    /// The GPU (wgpu: Vulkan, Metal, DX12 or GL; software drivers such as lavapipe
    /// count); an error when there is no adapter at all.
    Gpu,
    /// Parallel CPU, lane kernel.
    Cpu,
    /// Parallel CPU, the straightforward per-candidate reference kernel.
    CpuReference,
}

#[derive(Debug, Args)]
struct WorldArgs {
    /// World file, or a name in worlds/ (e.g. multi_floor.ron).
    world: String,
    /// Planner seed, also the seed of randomised initial conditions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Planner.
    #[arg(long, value_enum, default_value = "dmbd")]
    planner: PlannerArg,
    /// Override every robot's samples per step.
    #[arg(long)]
    samples: Option<usize>,
    /// Override the diffusion schedule length M (M − 1 denoising steps).
    #[arg(long)]
    steps: Option<usize>,
    /// Override the horizon T.
    #[arg(long)]
    horizon: Option<usize>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendKind,
    /// Write report.json and plan.svg into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the report JSON on stdout instead of the human summary.
    #[arg(long)]
    json: bool,
}

/// Parse `std::env::args`, run, and return the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = e.exit_code();
            let _ = e.print();
            return if code == 0 { 0 } else { 2 };
        }
    };
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            2
        }
    }
}

fn dispatch(cli: Cli) -> Result<i32> {
    match cli.cmd {
        Cmd::World(a) => cmd_world(a),
        Cmd::Bench(a) => bench::cmd_bench(a),
        Cmd::Check { world, seed } => {
            let sc = world::load(&world::resolve(&world), seed, &Overrides::default())?;
            print!("{}", summary(&sc));
            Ok(0)
        }
    }
}

fn summary(sc: &Scenario) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} robots, T = {}, dt = {}, M = {}, {} obstacles, {} elevator zones{}",
        sc.name,
        sc.robots.len(),
        sc.horizon,
        sc.dt,
        sc.diffusion.steps,
        sc.obstacles.len(),
        sc.elevators.len(),
        if sc.randomized {
            format!(", initial conditions of seed {}", sc.seed)
        } else {
            String::new()
        }
    );
    for r in &sc.robots {
        let n = r.dynamics.state_dim();
        let _ = writeln!(
            s,
            "  {:<8} {:<16} start {:?} goal {:?} · {} samples, λ = {} · {} cost terms",
            r.name,
            r.dynamics.kind(),
            &r.start[..n],
            r.goal,
            r.samples,
            r.temperature,
            r.costs.len()
        );
    }
    s
}

/// The backend a command runs on, and why (for the report).
struct Chosen {
    backend: Arc<dyn Backend>,
    reason: Option<String>,
}

fn make_backend(kind: BackendKind, threads: usize) -> Result<Chosen> {
    let cpu = |kernel| -> Result<Arc<dyn Backend>> {
        Ok(Arc::new(
            CpuBackend::with_kernel(threads, kernel).context("cannot start worker threads")?,
        ))
    };
    match kind {
        BackendKind::Cpu => Ok(Chosen {
            backend: cpu(Kernel::Lanes)?,
            reason: None,
        }),
        BackendKind::CpuReference => Ok(Chosen {
            backend: cpu(Kernel::Reference)?,
            reason: None,
        }),
        BackendKind::Auto => match open_gpu(true, threads) {
            Ok(Chosen { backend, reason }) => Ok(Chosen {
                backend,
                reason: reason.map(|r| format!("auto: {r}")),
            }),
            Err(why) => Ok(Chosen {
                backend: cpu(Kernel::Lanes)?,
                reason: Some(format!("auto: CPU, {why}")),
            }),
        },
        BackendKind::Gpu => {
            open_gpu(false, threads).map_err(|why| anyhow::anyhow!("--backend gpu: {why}"))
        }
    }
}

/// Open a GPU backend (`hardware`: refuse software adapters); the error says what is
/// missing.
#[cfg(feature = "gpu")]
fn open_gpu(hardware: bool, threads: usize) -> std::result::Result<Chosen, String> {
    use crate::backend::gpu::{AdapterChoice, GpuBackend};
    let choice = if hardware {
        AdapterChoice::Hardware
    } else {
        AdapterChoice::Any
    };
    let g = GpuBackend::new(choice, threads).map_err(|e| e.to_string())?;
    let a = g.adapter();
    let reason = format!(
        "GPU adapter {} ({}, {}, driver {} {})",
        a.name, a.device_type, a.api, a.driver, a.driver_info
    );
    Ok(Chosen {
        backend: Arc::new(g),
        reason: Some(reason),
    })
}

/// This build has no GPU backend.
#[cfg(not(feature = "gpu"))]
fn open_gpu(_hardware: bool, _threads: usize) -> std::result::Result<Chosen, String> {
    Err("this build has no GPU support (built without the `gpu` feature)".into())
}

fn cmd_world(a: WorldArgs) -> Result<i32> {
    let path = world::resolve(&a.world);
    let overrides = Overrides {
        samples: a.samples,
        steps: a.steps,
        horizon: a.horizon,
    };
    let sc = world::load(&path, a.seed, &overrides)?;
    let Chosen { backend, reason } = make_backend(a.backend, a.threads)?;
    let threads = backend.host().unwrap_or(backend.as_ref()).threads();
    let Outcome {
        mut report,
        poses,
        validation: v,
    } = plan_world(&sc, a.planner.into(), backend)?;
    report.backend_reason = reason;
    // the kernel peak is the CPU lane kernel's: meaningless next to a GPU plan
    if a.planner == PlannerArg::Dmbd && report.gpu.is_none() {
        report.throughput = Some(throughput(&sc, &report, threads, 0.3));
    }
    let mut outputs = Vec::new();
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
        let rp = dir.join("report.json");
        std::fs::write(&rp, report.to_json())
            .with_context(|| format!("cannot write {}", rp.display()))?;
        let sp = dir.join("plan.svg");
        std::fs::write(&sp, plan_svg(&sc, &poses, &v))
            .with_context(|| format!("cannot write {}", sp.display()))?;
        outputs.push(rp);
        outputs.push(sp);
    }
    if a.json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.human());
        if outputs.is_empty() {
            println!("outputs    none (use --out DIR for report.json and plan.svg)");
        } else {
            println!(
                "outputs    {}",
                outputs
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    Ok(if v.success { 0 } else { 1 })
}
