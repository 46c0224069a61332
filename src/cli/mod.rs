//! The `dmbd` command line: argument parsing (clap) and the commands.
//!
//! Exit codes: 0 the plan passed validation, 1 it did not, 2 bad input or usage.

mod bench;
mod bench_net;
mod exec_args;
mod import;
mod net;
mod progress;
mod replan;
mod roofline;
mod ros2;
mod view;
mod worlds;

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::backend::Backend;
use crate::backend::cpu::{CpuBackend, Kernel};
use crate::experiment::{Outcome, RunOptions, plan_world_progress, throughput};
use crate::geometry::Footprint;
use crate::math::{Real, num, sig3};
use crate::memory::{self, Uses};
use crate::planner::PlannerKind;
use crate::report::svg::{execution_svg, plan_svg};
use crate::sim::closed_loop::execute_closed_loop;
use crate::sim::execute_open_loop;
use crate::validation::initial_overlaps;
use crate::viewer::default_history_every;
use crate::world::{self, Scenario};
use exec_args::ExecArgs;
use net::SizeArgs;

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
    World(Box<WorldArgs>),
    /// Run every check `world` runs before it plans, without planning; print a summary of
    /// the world and its memory estimate.
    Check(RunArgs),
    /// Sweep a world family over N × planners × seeds; resumable; writes trials.jsonl,
    /// summaries and plots.
    Bench(bench::BenchArgs),
    /// The fault experiment: success and planning time against the message drop rate,
    /// robots as processes over zenoh (plus an in-process baseline); resumable; writes
    /// trials.jsonl and summary.md.
    BenchNet(bench_net::BenchNetArgs),
    /// Closed-loop receding-horizon experiments: per trial, plan, execute open loop and
    /// closed loop (replanning from measured states) under disturbances, and compare.
    Replan(replan::ReplanArgs),
    /// The server of a plan whose robots run as separate processes (zenoh): collects
    /// every robot's trajectory per step and publishes the aggregate. Knows robot ids,
    /// names, footprints and the schedule, never an objective.
    Serve(net::ServeArgs),
    /// One robot process of a networked plan: keeps only its own problem, denoises it and
    /// exchanges trajectories with `dmbd serve` every step.
    Robot(net::RobotArgs),
    /// Write index.html (the viewer) again from a saved report.json and open it in the
    /// browser (with a graphical session; else print its file:// URL).
    View {
        /// A `--out` directory of `world`, or its report.json.
        report: PathBuf,
        /// Do not open a browser; print the page's file:// URL only.
        #[arg(long)]
        no_open: bool,
    },
    /// List the shipped worlds (worlds/) with their team size, horizon and description.
    Worlds,
    /// The planner as a ROS 2 node over DDS: publishes every robot's plan on
    /// /<robot>/plan, takes new goals on /<robot>/goal_pose and plans again (README, "ROS 2
    /// and Foxglove").
    Ros2(ros2::Ros2Args),
    /// Write another project's instance file as an editable RON world (`cl-cbs`: a CL-CBS
    /// benchmark instance; `dmbd world FILE.yaml` plans one directly).
    Import(import::ImportArgs),
    /// Measure this machine's arithmetic peak for every CPU kernel build it has (FMA
    /// chains; SSE2 multiplies and adds for the x86-64 baseline) and its memory bandwidth:
    /// the roofline that `world --verbose` and `report.json` compare plans with.
    Roofline(roofline::RooflineArgs),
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

/// The flags of `world` that decide whether a run may start, which `check` takes too.
#[derive(Debug, Args)]
#[command(next_help_heading = "Planning")]
struct RunArgs {
    /// World file, or a name in worlds/ (e.g. multi_floor.ron); a `.yaml` file is a CL-CBS
    /// instance, imported (README, "CL-CBS instances").
    world: String,
    /// Planner seed, also the seed of randomised initial conditions.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = parse_seed)]
    seed: u64,
    /// Planner.
    #[arg(long, value_enum, default_value = "dmbd")]
    planner: PlannerArg,
    /// Problem-size overrides.
    #[command(flatten)]
    size: SizeArgs,
    /// Check robot pairs at K evenly spaced poses between control steps too (sets every
    /// robot's `RobotCollision.swept`; 0 = only at the steps, as the reference).
    #[arg(long, value_name = "K")]
    swept: Option<usize>,
    /// Memory budget (MB): a run whose estimated memory (`dmbd check` prints it, part by
    /// part) is over it is refused before anything is allocated. Default: 80 % of this
    /// machine's physical memory.
    #[arg(long, value_name = "MB", allow_hyphen_values = true, value_parser = parse_budget)]
    budget_mb: Option<f64>,
    /// Which build of the CPU kernels runs: the widest this CPU has, or a narrower one (to
    /// measure or test every build on one machine; plans are identical across builds).
    #[arg(long, value_enum, default_value = "auto")]
    simd: SimdArg,
}

/// `--simd`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum SimdArg {
    /// The widest build the CPU has.
    Auto,
    /// AVX-512 F/BW/DQ/VL.
    Avx512,
    /// AVX2 with FMA.
    Avx2,
    /// The baseline target, no run-time SIMD dispatch.
    Portable,
}

#[derive(Debug, Args)]
struct WorldArgs {
    /// World, seed, planner, sizes, swept checks and the memory budget.
    #[command(flatten)]
    run: RunArgs,
    /// Attempts, threads and backend.
    #[command(flatten)]
    plan: PlanArgs,
    /// How robots exchange trajectories: in this process, or as separate processes (a
    /// server and one per robot, spawned here) over zenoh on loopback.
    #[arg(
        help_heading = "Network (robots as processes)",
        long,
        value_enum,
        default_value = "inproc"
    )]
    transport: TransportKind,
    /// `--transport zenoh`: deadlines, fault injection, zenoh configuration.
    #[command(flatten, next_help_heading = "Network (robots as processes)")]
    net: net::NetArgs,
    /// `--transport zenoh`: killing robot processes mid-plan.
    #[command(flatten, next_help_heading = "Network (robots as processes)")]
    spawn: net::SpawnArgs,
    /// Write report.json, trajectories.csv, plan.svg, execution.svg and index.html (the
    /// viewer) into this directory.
    #[arg(help_heading = "Outputs", long)]
    out: Option<PathBuf>,
    /// Print the report JSON on stdout instead of the human summary.
    #[arg(help_heading = "Outputs", long)]
    json: bool,
    /// Add the planner's internals to the human summary (backend and device, samples,
    /// work, time profile, throughput).
    #[arg(help_heading = "Outputs", long, short)]
    verbose: bool,
    /// Keep the denoising history for the viewer: every K-th iterate, plus the initial
    /// noise and the last (K omitted or 0: about 25 iterates in all). DMBD only.
    #[arg(help_heading = "Outputs", long, value_name = "K", num_args = 0..=1, default_missing_value = "0",
          value_parser = parse_history)]
    history: Option<usize>,
    /// Render the animation (the executed one when an execution ran, else the plan) to
    /// this animated GIF.
    #[arg(help_heading = "Outputs", long, value_name = "FILE")]
    gif: Option<PathBuf>,
    /// Record the run as ROS 2 messages in this MCAP file (plans, executed trajectories,
    /// poses, tf, markers), for Foxglove and `ros2 bag` (README, "ROS 2 and Foxglove").
    #[arg(help_heading = "Outputs", long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Write the plan in the CL-CBS solver's output layout (statistics, and per robot its
    /// states x, y, yaw, t), for the benchmark's tools (README, "CL-CBS instances").
    #[arg(help_heading = "Outputs", long, value_name = "FILE")]
    cl_cbs_schedule: Option<PathBuf>,
    /// Execute the plan in rapier2d: not at all, open loop, or closed loop (replanning).
    #[arg(
        help_heading = "Execution in rapier2d",
        long,
        value_enum,
        default_value = "open-loop"
    )]
    execute: ExecuteMode,
    /// Execution and disturbance parameters.
    #[command(flatten, next_help_heading = "Execution in rapier2d")]
    exec: ExecArgs,
}

/// How a plan runs: attempts, threads, backend (`world` and `ros2`).
#[derive(Debug, Args)]
#[command(next_help_heading = "Planning")]
struct PlanArgs {
    /// Planning attempts instead of the world's `attempts`: while a plan fails validation,
    /// plan again with the next derived seed (1: the paper's one-shot planner).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=world::MAX_ATTEMPTS as u64))]
    attempts: Option<u64>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendKind,
}

/// How robots exchange trajectories.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum TransportKind {
    /// Robots are entities of one process.
    Inproc,
    /// Robots are processes; messages go over zenoh (loopback only).
    Zenoh,
}

/// How a plan is executed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ExecuteMode {
    /// Do not execute.
    None,
    /// Apply the planned controls.
    OpenLoop,
    /// Replan every `--every` steps from the measured state.
    ClosedLoop,
}

/// A seed: a whole number in `0..=u64::MAX` (clap's own message for `-1` suggests `-- -1`,
/// which is no help here).
pub(crate) fn parse_seed(s: &str) -> std::result::Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("a seed is a whole number from 0 to {}, got {s:?}", u64::MAX))
}

/// `--history [K]`: a whole number; anything else most likely is the world, taken as K
/// because the flag came before it.
pub(crate) fn parse_history(s: &str) -> std::result::Result<usize, String> {
    s.trim().parse::<usize>().map_err(|_| {
        format!(
            "K is a whole number (keep every K-th denoising iterate), got {s:?}. To keep the \
             default spacing, put the world first: `dmbd world {s} --history`"
        )
    })
}

/// Fail now, before any planning, when `dir` cannot be created or written (so a plan is
/// never computed only to be lost).
pub(crate) fn check_out_dir(dir: &std::path::Path, flag: &str) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag} {}: cannot create the directory", dir.display()))?;
    let probe = dir.join(".dmbd-write-check");
    std::fs::write(&probe, b"")
        .with_context(|| format!("{flag} {}: cannot write into the directory", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Fail now, before any planning, when `file` cannot be written: its directory is
/// created, an existing file must be writable, a new one creatable (the probe is removed).
pub(crate) fn check_out_file(file: &std::path::Path, flag: &str) -> Result<()> {
    if let Some(parent) = file.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| {
            format!(
                "{flag} {}: cannot create {}",
                file.display(),
                parent.display()
            )
        })?;
    }
    if file.is_dir() {
        bail!("{flag} {}: is a directory", file.display());
    }
    let existed = file.exists();
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(file)
        .with_context(|| format!("{flag} {}: cannot write the file", file.display()))?;
    if !existed {
        let _ = std::fs::remove_file(file);
    }
    Ok(())
}

/// Fail when robots overlap at t = 0 (the plan could never be collision-free).
fn check_initial_overlaps(sc: &Scenario) -> Result<()> {
    let o = initial_overlaps(sc);
    if o.is_empty() {
        return Ok(());
    }
    bail!(
        "{}: robots overlap at t = 0 before any planning: {}",
        sc.source.display(),
        o.iter()
            .map(|(a, b)| format!("{a} × {b}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// Parse `std::env::args`, run, and return the process exit code. With the environment
/// variable `DMBD_PEAK_RSS` set, the process's peak resident memory is printed on stderr
/// at the end (`dmbd: peak RSS … MB`; the tests read it: a parent's `wait4` figure would
/// include the parent's own memory at the fork).
pub fn main() -> i32 {
    let code = run_cli();
    if std::env::var_os("DMBD_PEAK_RSS").is_some()
        && let Some(mb) = crate::memory::peak_rss_mb()
    {
        eprintln!("dmbd: peak RSS {mb:.1} MB");
    }
    code
}

fn run_cli() -> i32 {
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
        Cmd::World(a) => cmd_world(*a),
        Cmd::Bench(a) => bench::cmd_bench(a),
        Cmd::BenchNet(a) => bench_net::cmd_bench_net(a),
        Cmd::Replan(a) => replan::cmd_replan(a),
        Cmd::View { report, no_open } => view::cmd_view(&report, no_open),
        Cmd::Worlds => worlds::cmd_worlds(),
        Cmd::Import(a) => import::cmd_import(a),
        Cmd::Roofline(a) => roofline::cmd_roofline(a),
        Cmd::Ros2(a) => ros2::cmd_ros2(a),
        Cmd::Serve(a) => net::cmd_serve(a),
        Cmd::Robot(a) => net::cmd_robot(a),
        Cmd::Check(a) => {
            // exactly what `world` checks before it plans, with `world`'s defaults
            let p = prepare(&Prepare {
                world: &a.world,
                seed: a.seed,
                size: &a.size,
                swept: a.swept,
                attempts: None,
                planner: a.planner.into(),
                backend: BackendKind::Auto,
                threads: 0,
                history: None,
                execute: true,
                gif: false,
                budget_mb: a.budget_mb,
                simd: a.simd,
            })?;
            print!("{}", summary(&p.sc));
            for w in world::lint::warnings(&p.sc) {
                println!("warning: {w}");
            }
            println!(
                "memory: about {} for {} (budget {}), largest parts first:",
                memory::human(p.estimate.bytes()),
                p.uses.planner.name(),
                memory::human((p.budget_mb * 1024.0 * 1024.0) as u128)
            );
            print!("{}", p.estimate.table());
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
    if let Some(v) = sc.success.final_speed_tolerance {
        let _ = writeln!(
            s,
            "  every robot must end at rest (final speed ≤ {} m/s)",
            num(v)
        );
    }
    if sc.horizon_extension > 0 {
        let _ = writeln!(
            s,
            "  a closed loop may run up to {} steps past T while a robot is off its goal",
            sc.horizon_extension
        );
    }
    let width = sc.robots.iter().map(|r| r.name.len()).max().unwrap_or(0);
    let multi_floor = !sc.elevators.is_empty();
    for r in &sc.robots {
        let p = r.dynamics.pose(&r.start, r.floor);
        let floor = |z: Real| {
            if multi_floor {
                format!(", z {} m", num(z))
            } else {
                String::new()
            }
        };
        let goal = match r.goal {
            Some(g) => format!("goal ({}, {}) m{}", num(g[0]), num(g[1]), floor(g[2])),
            None => "no goal".into(),
        };
        let body = match r.footprint {
            Footprint::Circle { radius } => format!("disc r {} m", num(radius)),
            Footprint::Rect { length, width, .. } => {
                format!("box {} × {} m", num(length), num(width))
            }
        };
        // heading in (−180°, 180°], counter-clockwise from +x
        let mut heading = p.theta.to_degrees() % 360.0;
        if heading > 180.0 {
            heading -= 360.0;
        } else if heading <= -180.0 {
            heading += 360.0;
        }
        let _ = writeln!(
            s,
            "  {:<width$}  {} {body} · start ({}, {}) m{}, heading {:.0}° · {goal} · {} samples, \
             λ = {} · {} cost terms",
            r.name,
            r.dynamics.kind(),
            num(p.x),
            num(p.y),
            floor(p.z),
            heading,
            r.samples,
            sig3(r.temperature),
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

/// The backend of `kind`; `gpu_refusal`: why the GPU kernels cannot plan the world, if
/// they cannot (`auto` then plans on the CPU; [`crate::planner::dmbd::gpu_refusal`]).
fn make_backend(kind: BackendKind, threads: usize, gpu_refusal: Option<String>) -> Result<Chosen> {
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
        BackendKind::Auto if gpu_refusal.is_some() => Ok(Chosen {
            backend: cpu(Kernel::Lanes)?,
            reason: gpu_refusal.map(|why| format!("auto: CPU, {why}")),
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

/// What decides whether a run may start: the world with its overrides, what the run will
/// do (for the memory estimate), and the budget.
struct Prepare<'a> {
    world: &'a str,
    seed: u64,
    size: &'a SizeArgs,
    swept: Option<usize>,
    attempts: Option<u64>,
    planner: PlannerKind,
    backend: BackendKind,
    /// Worker threads (0: one per core).
    threads: usize,
    /// `--history`: None, Some(0) for the default spacing, or Some(K).
    history: Option<usize>,
    execute: bool,
    gif: bool,
    budget_mb: Option<f64>,
    simd: SimdArg,
}

/// A run that may start: its scenario, what it will do, its estimate and the budget (MB).
struct Prepared {
    sc: Scenario,
    uses: Uses,
    estimate: memory::Estimate,
    budget_mb: f64,
}

/// Load the world argument `arg` (resolved to `path`) for `seed`: a RON world, or a CL-CBS
/// instance (`.yaml`) imported on the fly. Every command that takes a world loads it here.
pub(crate) fn load_world(
    arg: &str,
    path: &std::path::Path,
    seed: u64,
    overrides: &world::Overrides,
) -> std::result::Result<Scenario, world::WorldError> {
    if crate::import::is_cl_cbs(arg) {
        crate::import::cl_cbs::load(path, seed, overrides)
    } else {
        world::load(path, seed, overrides)
    }
}

/// Load and check a run before anything is planned, as `world` and `check` both do: the
/// world with its overrides, robots overlapping at t = 0, and the memory estimate of
/// the run (GPU parts added when the backend may open one) against the budget.
fn prepare(p: &Prepare<'_>) -> Result<Prepared> {
    crate::backend::force_simd(match p.simd {
        SimdArg::Auto => None,
        SimdArg::Avx512 => Some(crate::backend::Simd::Avx512),
        SimdArg::Avx2 => Some(crate::backend::Simd::Avx2),
        SimdArg::Portable => Some(crate::backend::Simd::Portable),
    })
    .map_err(|e| anyhow::anyhow!("--simd: {e}"))?;
    let path = world::resolve(p.world);
    let mut sc = load_world(p.world, &path, p.seed, &p.size.overrides())?;
    if let Some(k) = p.attempts {
        sc.attempts = k as usize;
    }
    if let Some(k) = p.swept {
        world::set_swept(&mut sc, k)?;
    }
    check_initial_overlaps(&sc)?;
    let uses = Uses {
        planner: p.planner,
        threads: match p.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            k => k,
        },
        gpu: cfg!(feature = "gpu")
            && p.planner == PlannerKind::Dmbd
            && match p.backend {
                BackendKind::Gpu => true,
                BackendKind::Auto => crate::planner::dmbd::gpu_refusal(&sc).is_none(),
                BackendKind::Cpu | BackendKind::CpuReference => false,
            },
        history_every: match p.history {
            None => 0,
            Some(0) => default_history_every(sc.diffusion.steps.saturating_sub(1)),
            Some(k) => k,
        },
        execute: p.execute,
        gif: p.gif,
    };
    let budget_mb = p.budget_mb.unwrap_or_else(memory::default_budget_mb);
    let estimate = memory::estimate(&sc, &uses);
    estimate
        .check(budget_mb)
        .map_err(|m| anyhow::anyhow!("{}: {m}", sc.source.display()))?;
    Ok(Prepared {
        sc,
        uses,
        estimate,
        budget_mb,
    })
}

/// `--budget-mb`: a positive, finite number of MB.
pub(crate) fn parse_budget(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "a memory budget is a positive number of MB, got {s:?}"
        )),
    }
}

fn cmd_world(a: WorldArgs) -> Result<i32> {
    let Prepared { mut sc, uses, .. } = prepare(&Prepare {
        world: &a.run.world,
        seed: a.run.seed,
        size: &a.run.size,
        swept: a.run.swept,
        attempts: a.plan.attempts,
        planner: a.run.planner.into(),
        backend: a.plan.backend,
        threads: a.plan.threads,
        history: a.history,
        execute: a.execute != ExecuteMode::None,
        gif: a.gif.is_some(),
        budget_mb: a.run.budget_mb,
        simd: a.run.simd,
    })?;
    if let Some(dir) = &a.out {
        check_out_dir(dir, "--out")?;
    }
    if let Some(file) = &a.gif {
        check_out_file(file, "--gif")?;
    }
    ros2::check_mcap(a.mcap.as_deref())?;
    if let Some(file) = &a.cl_cbs_schedule {
        check_out_file(file, "--cl-cbs-schedule")?;
    }
    let dist = a.exec.disturbances(&sc, a.run.seed)?;
    let loop_opts = a.exec.options(&sc, a.run.seed)?;
    if a.history.is_some() && a.run.planner != PlannerArg::Dmbd {
        anyhow::bail!("--history keeps DMBD's denoising iterates; it needs --planner dmbd");
    }
    let opts = RunOptions {
        history_every: uses.history_every,
    };
    let zenoh = a.transport == TransportKind::Zenoh;
    let mut network_note = None;
    if zenoh {
        // robots as processes run the settings' per-robot parts only (as `robot` does)
        let (s, off) = sc.settings.networked();
        sc.settings = s;
        if !off.is_empty() {
            network_note = Some(format!(
                "not available over zenoh yet, so off: {}",
                off.join(", ")
            ));
        }
        if a.run.planner != PlannerArg::Dmbd {
            bail!("--transport zenoh runs DMBD's robots as processes; it needs --planner dmbd");
        }
        if !matches!(a.plan.backend, BackendKind::Auto | BackendKind::Cpu) {
            bail!(
                "--transport zenoh: robot processes denoise on the CPU lane kernel (--backend cpu)"
            );
        }
        if a.history.is_some() {
            bail!("--history is not available with --transport zenoh yet");
        }
    } else if a.net.any_set() || !a.spawn.kill.is_empty() || a.spawn.respawn_ms.is_some() {
        bail!(
            "--deadline-ms, --lost-after, --drop, --delay, --kill and the other network flags need --transport zenoh"
        );
    }
    let Chosen { backend, reason } = make_backend(
        a.plan.backend,
        a.plan.threads,
        crate::planner::dmbd::gpu_refusal(&sc),
    )?;
    let bars = progress::Bars::new(a.json);
    let threads = backend.host().unwrap_or(backend.as_ref()).threads();
    let Outcome {
        mut report,
        poses,
        validation: v,
        controls,
    } = if zenoh {
        let inputs = net::RunInputs {
            world: a.run.world.clone(),
            seed: a.run.seed,
            size: a.run.size,
            swept: a.run.swept,
        };
        let mut o = net::plan_over_zenoh(&inputs, &a.net, &a.spawn, &sc)?;
        o.report.settings = Some(sc.settings);
        o.report.settings_note = network_note;
        o
    } else {
        // open loop: every attempt is executed, and one that physics contradicts is retried
        let verify = (a.execute == ExecuteMode::OpenLoop).then_some(&dist);
        plan_world_progress(
            &sc,
            a.run.planner.into(),
            backend.clone(),
            opts,
            &bars,
            verify,
        )?
    };
    report.backend_reason = if zenoh {
        Some(format!(
            "zenoh: one process per robot, CPU lane kernel, 1 thread each; server at {}",
            report
                .communication
                .as_ref()
                .map_or("?", |c| c.endpoint.as_str())
        ))
    } else {
        reason
    };
    // the kernel peak is the CPU lane kernel's: meaningless next to a GPU plan
    if a.run.planner == PlannerArg::Dmbd && report.gpu.is_none() && !zenoh {
        bars.phase("measuring the kernel's rate for the report");
        report.throughput = Some(throughput(&sc, &report, threads, 0.3));
    }
    // an in-process open-loop plan was executed, and described, with its attempt already
    let executed_with_attempts = report.execution.is_some();
    if a.execute != ExecuteMode::None && !executed_with_attempts {
        bars.phase("executing the plan in rapier2d");
    }
    report.execution = match a.execute {
        ExecuteMode::None => None,
        // planned in process: executed with each attempt already
        ExecuteMode::OpenLoop if report.execution.is_some() => report.execution.take(),
        ExecuteMode::OpenLoop => Some(execute_open_loop(&sc, &controls, &poses, &dist)),
        ExecuteMode::ClosedLoop => {
            let (ex, rp) = execute_closed_loop(&sc, backend, &controls, &poses, &dist, loop_opts);
            report.replanning = Some(rp);
            Some(ex)
        }
    };
    if !executed_with_attempts {
        report.set_executed_motion(&sc);
    }
    let exec_ok = report.execution.as_ref().is_none_or(|e| e.success);
    let mut outputs = Vec::new();
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
        let rp = dir.join("report.json");
        std::fs::write(&rp, report.to_json())
            .with_context(|| format!("cannot write {}", rp.display()))?;
        let sp = dir.join("plan.svg");
        std::fs::write(&sp, plan_svg(&sc, &poses, &v, report.execution.as_ref()))
            .with_context(|| format!("cannot write {}", sp.display()))?;
        let cp = dir.join("trajectories.csv");
        std::fs::write(
            &cp,
            crate::report::csv::trajectories_csv(&sc, &controls, report.execution.as_ref()),
        )
        .with_context(|| format!("cannot write {}", cp.display()))?;
        outputs.push(rp);
        outputs.push(cp);
        outputs.push(sp);
        if let Some(ex) = &report.execution {
            let ep = dir.join("execution.svg");
            std::fs::write(&ep, execution_svg(&sc, &poses, ex))
                .with_context(|| format!("cannot write {}", ep.display()))?;
            outputs.push(ep);
        }
        outputs.push(view::write_page(dir, &report.viewer_input())?);
    }
    if let Some(file) = &a.gif {
        outputs.push(view::write_gif(
            file,
            &report.viewer_input(),
            &|done, total| bars.frames(done, total),
        )?);
    }
    if let Some(file) = &a.cl_cbs_schedule {
        let text =
            crate::import::schedule::schedule_yaml(&sc, &poses, report.planning_time_s, v.success);
        std::fs::write(file, text).with_context(|| format!("cannot write {}", file.display()))?;
        outputs.push(file.clone());
    }
    if let Some(file) = &a.mcap {
        bars.phase("writing the MCAP recording");
        outputs.push(ros2::write_mcap(file, &sc, &poses, &report)?);
    }
    bars.finish();
    if a.json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.human(a.verbose));
        if outputs.is_empty() {
            println!(
                "outputs    none (use --out DIR for report.json, trajectories.csv, plan.svg, execution.svg and index.html)"
            );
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
    Ok(if v.success && exec_ok { 0 } else { 1 })
}
