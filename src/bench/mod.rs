//! The experiment harness behind `dmbd bench`: sweep a world family over the team size N
//! (or run one world) for several planners and seeds, append one JSON line per finished
//! trial to `trials.jsonl` (so an interrupted sweep resumes without losing a trial), and
//! rebuild the summaries from that file at the end of every run: `summary.csv`,
//! `summary.md` (with the paper's Table I for parking and rush hour), the Fig. 3 style
//! plots `success.svg` and `time.svg`, and `index.html` (both plots and a table per
//! configuration in one page, see [`page`]).
//!
//! * [`target`]: families, single worlds, the `--n` syntax, loading one (N, seed).
//! * [`store`]: the trial record, reading `trials.jsonl` back, synced appends.
//! * [`memory`]: peak RSS per trial and the `--budget-mb` estimate.
//! * [`stats`]: Wilson intervals, medians, the summary rows, CSV and Markdown.
//! * [`plot`]: the SVG plots.
//! * [`page`]: the sweep's `index.html` (the plots inline and a table per configuration).
//! * [`instances`]: `bench DIR`, every CL-CBS instance of a folder tree once, per set.
//!
//! Trial `s` uses seed `s` for the initial-condition draw and the planner. A trial is
//! identified by (world, N, planner, seed, overrides); on restart the trials that finished
//! (status `ok`) are kept and skipped, while `skipped` and `error` lines of the requested
//! configurations are dropped and decided again (the budget or the code may have changed).

pub mod instances;
pub mod memory;
pub mod page;
pub mod plot;
pub mod stats;
pub mod store;
pub mod target;

use std::collections::HashSet;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use indicatif::{HumanDuration, ProgressBar, ProgressDrawTarget, ProgressStyle};
use thiserror::Error;

pub use stats::{RunInfo, SummaryRow, wilson};
pub use store::{Status, TrialKey, TrialRecord};
pub use target::{Family, OverrideSet, Target, parse_ns};

use crate::backend::Backend;
use crate::experiment::plan_world;
use crate::planner::PlannerKind;
use crate::world::{Scenario, WorldError};

/// Why a sweep could not run.
#[derive(Debug, Error)]
pub enum BenchError {
    /// Bad command-line input (family, N, planners).
    #[error("{0}")]
    Input(String),
    /// A world of the sweep does not load.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A line of `trials.jsonl` is not a trial record.
    #[error("{}:{line}: {message}", path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// What to sweep.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// Family or single world.
    pub target: Target,
    /// Team sizes, in run order.
    pub ns: Vec<usize>,
    /// Planners, in run order.
    pub planners: Vec<PlannerKind>,
    /// Trials per configuration: seeds `0 … trials − 1`.
    pub trials: u64,
    /// Overrides applied to every world.
    pub overrides: OverrideSet,
    /// Skip configurations whose [`memory::estimate_mb`] exceeds this (MB).
    pub budget_mb: Option<f64>,
    /// Output directory.
    pub out: PathBuf,
    /// Command and machine lines for `summary.md`.
    pub info: RunInfo,
}

/// What a sweep did.
#[derive(Clone, Debug)]
pub struct SweepReport {
    /// Trials the command asks for.
    pub planned: usize,
    /// Of those, already finished in `trials.jsonl`.
    pub resumed: usize,
    /// Trials run (or skipped) by this run.
    pub ran: usize,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The text of `summary.md`.
    pub markdown: String,
}

/// One (N, planner) configuration of the sweep.
struct Config {
    n: usize,
    world: String,
    planner: PlannerKind,
    estimate_mb: f64,
    work: u64,
}

impl Config {
    fn over_budget(&self, budget: Option<f64>) -> bool {
        budget.is_some_and(|b| self.estimate_mb > b)
    }
}

/// `2 cores · release build`: this machine's cores and how this binary was built.
pub fn cores_and_build() -> String {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let profile = if cfg!(debug_assertions) {
        "dev build (debug assertions on)"
    } else {
        "release build"
    };
    format!("{cores} cores · {profile}")
}

/// `2 cores · release build · backend cpu · 2 threads`.
pub fn machine_line(backend: &dyn Backend) -> String {
    #[allow(unused_mut)]
    let mut device = String::new();
    #[cfg(feature = "gpu")]
    if let Some(g) = backend.gpu() {
        let a = g.adapter();
        device = format!(" ({}, {}, {} {})", a.name, a.api, a.driver, a.driver_info);
    }
    format!(
        "{} · backend {}{device} · {} threads",
        cores_and_build(),
        backend.name(),
        backend.threads()
    )
}

/// Rough relative cost of one trial, used only to weight the progress bar's ETA:
/// candidate dynamics steps `(M − 1)·T·S` (S = Σ_k S_k for DMBD; S_c·N for the joint
/// rollouts of the centralised planners, times D4orm's outer iterations), times
/// `1 + (N − 1)/4` for the pairwise collision terms.
fn work_units(sc: &Scenario, planner: PlannerKind) -> u64 {
    let n = sc.robots.len() as f64;
    let base = (sc.diffusion.steps.saturating_sub(1)) as f64 * sc.horizon as f64;
    let samples = match planner {
        PlannerKind::Dmbd => sc.robots.iter().map(|r| r.samples).sum::<usize>() as f64,
        _ => {
            let (s_c, outer) = sc
                .centralised
                .as_ref()
                .map(|c| (c.samples_central as f64, c.outer_iterations.max(1) as f64))
                .unwrap_or((0.0, 1.0));
            let outer = if planner == PlannerKind::D4orm {
                outer
            } else {
                1.0
            };
            s_c * n * outer
        }
    };
    ((base * samples * (1.0 + (n - 1.0) / 4.0)) as u64).max(1)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Run one trial and describe it.
fn run_trial(cfg: &BenchConfig, c: &Config, seed: u64, backend: &Arc<dyn Backend>) -> TrialRecord {
    let mut rec = TrialRecord {
        family: cfg.target.name().to_string(),
        world: c.world.clone(),
        n: c.n,
        planner: c.planner.name().to_string(),
        seed,
        overrides: cfg.overrides.clone(),
        status: Status::Skipped,
        skipped: None,
        error: None,
        success: None,
        planning_time_s: None,
        peak_rss_mb: None,
        planner_heap_mb: None,
        estimated_mb: Some((c.estimate_mb * 10.0).round() / 10.0),
        final_cost: None,
        collisions: None,
        goal_distance: None,
        horizon: None,
        denoising_steps: None,
        threads: Some(backend.threads()),
        backend: Some(backend.name().to_string()),
        attempts: None,
        infeasible: None,
        ess_median: None,
        raw: None,
    };
    if let Some(b) = cfg.budget_mb
        && c.over_budget(cfg.budget_mb)
    {
        rec.skipped = Some(format!(
            "over memory budget (estimated {:.0} MB > {b} MB)",
            c.estimate_mb
        ));
        return rec;
    }
    let sc = match cfg.target.load(c.n, seed, &cfg.overrides) {
        Ok(sc) => sc,
        Err(e) => {
            rec.status = Status::Error;
            rec.error = Some(format!("world: {e}"));
            return rec;
        }
    };
    memory::reset_peak();
    let result = catch_unwind(AssertUnwindSafe(|| {
        plan_world(&sc, c.planner, backend.clone())
    }));
    let peak = memory::peak_rss_mb();
    match result {
        Ok(Ok(out)) => {
            let r = out.report;
            rec.status = Status::Ok;
            rec.success = Some(r.success);
            rec.planning_time_s = Some(r.planning_time_s);
            rec.peak_rss_mb = peak.map(|m| (m * 10.0).round() / 10.0);
            rec.planner_heap_mb = r.planner_heap_mb.map(|m| (m * 100.0).round() / 100.0);
            rec.final_cost = Some(r.final_cost);
            rec.collisions = Some(store::CollisionCounts {
                robot_robot: r.collisions.robot_robot,
                robot_obstacle: r.collisions.robot_obstacle,
            });
            rec.goal_distance = Some(r.goal_distance);
            rec.horizon = Some(r.horizon);
            rec.denoising_steps = Some(r.denoising_steps);
            rec.threads = Some(r.threads);
            rec.backend = Some(r.backend);
            rec.attempts = Some(r.attempts);
            rec.ess_median = r.ess_median;
            if !r.infeasible_start.is_empty() {
                rec.infeasible = Some(r.infeasible_start.join(", "));
            }
        }
        Ok(Err(e)) => rec.skipped = Some(e.to_string()),
        Err(p) => {
            rec.status = Status::Error;
            rec.error = Some(format!("planner panicked: {}", panic_message(p.as_ref())));
        }
    }
    rec
}

/// A one-line account of a finished configuration for the log.
fn config_line(row: &SummaryRow) -> String {
    let mut s = format!("{} · {}: ", row.world, row.planner);
    if row.run > 0 {
        s.push_str(&format!(
            "{}/{} succeeded ({:.0} %)",
            row.successes,
            row.run - row.infeasible,
            100.0 * row.success_rate.unwrap_or(0.0)
        ));
        if let Some(t) = row.time_median_s {
            s.push_str(&format!(", median {} s", stats::fmt_seconds(t)));
        }
        if let Some(m) = row.peak_rss_median_mb {
            s.push_str(&format!(", peak {m:.0} MB"));
        }
        if let Some(m) = row.planner_heap_median_mb {
            s.push_str(&format!(" (planner heap {m:.1} MB)"));
        }
    }
    if row.skipped > 0 {
        if row.run > 0 {
            s.push_str(", ");
        }
        s.push_str(&format!("{} skipped", row.skipped));
    }
    if let Some(n) = row.notes.first() {
        s.push_str(&format!(" ({n})"));
    }
    s
}

/// Run (or resume) the sweep, then rebuild every summary from `trials.jsonl`.
pub fn run_sweep(cfg: &BenchConfig, backend: Arc<dyn Backend>) -> Result<SweepReport, BenchError> {
    if cfg.ns.is_empty() || cfg.planners.is_empty() || cfg.trials == 0 {
        return Err(BenchError::Input(
            "nothing to run: give at least one N, one planner and one trial".into(),
        ));
    }
    // Every world of the sweep must load before anything runs (bad input exits early).
    let threads = backend.threads();
    let mut configs = Vec::new();
    for &n in &cfg.ns {
        let sc = cfg.target.load(n, 0, &cfg.overrides)?;
        for &planner in &cfg.planners {
            configs.push(Config {
                n,
                world: sc.name.clone(),
                planner,
                estimate_mb: memory::estimate_mb(&sc, planner, threads),
                work: work_units(&sc, planner),
            });
        }
    }
    let key = |c: &Config, seed: u64| TrialKey {
        world: c.world.clone(),
        n: c.n,
        planner: c.planner.name().to_string(),
        seed,
        overrides: cfg.overrides.clone(),
    };
    let planned: Vec<(usize, u64)> = (0..configs.len())
        .flat_map(|i| (0..cfg.trials).map(move |s| (i, s)))
        .collect();
    let planned_keys: HashSet<TrialKey> =
        planned.iter().map(|&(i, s)| key(&configs[i], s)).collect();

    std::fs::create_dir_all(&cfg.out).map_err(io(&cfg.out))?;
    let path = cfg.out.join("trials.jsonl");
    let mut loaded = store::load(&path)?;
    let before = loaded.records.len();
    loaded
        .records
        .retain(|r| r.status == Status::Ok || !planned_keys.contains(&r.key()));
    let retried = before - loaded.records.len();
    if loaded.dirty || retried > 0 {
        store::rewrite(&path, &loaded.records)?;
    }
    let finished: HashSet<TrialKey> = loaded.records.iter().map(|r| r.key()).collect();
    let pending: Vec<(usize, u64)> = planned
        .iter()
        .copied()
        .filter(|&(i, s)| !finished.contains(&key(&configs[i], s)))
        .collect();
    let resumed = planned.len() - pending.len();

    eprintln!(
        "bench {}: {} trials ({} N × {} planners × {} seeds) → {}",
        cfg.target.name(),
        planned.len(),
        cfg.ns.len(),
        cfg.planners.len(),
        cfg.trials,
        cfg.out.display()
    );
    if loaded.dropped_partial {
        eprintln!("  dropped the cut-off last line of {}", path.display());
    }
    if retried > 0 {
        eprintln!("  {retried} skipped or failed trials are decided again");
    }
    eprintln!("  {resumed} already finished, {} to run", pending.len());

    let total_work: u64 = pending
        .iter()
        .filter(|&&(i, _)| !configs[i].over_budget(cfg.budget_mb))
        .map(|&(i, _)| configs[i].work)
        .sum();
    let pb = ProgressBar::with_draw_target(Some(total_work.max(1)), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} {elapsed_precise} [{bar:20}] {percent:>3}% ETA {eta_precise} · {msg}",
        )
        .expect("the template is valid")
        .progress_chars("=> "),
    );
    pb.enable_steady_tick(Duration::from_millis(500));

    let mut records = loaded.records;
    let mut remaining: Vec<usize> = vec![0; configs.len()];
    for &(i, _) in &pending {
        remaining[i] += 1;
    }
    let mut appender = store::Appender::open(&path)?;
    for (done, &(i, seed)) in pending.iter().enumerate() {
        let c = &configs[i];
        pb.set_message(format!(
            "{}/{} {} {} seed {seed}",
            done + 1,
            pending.len(),
            c.world,
            c.planner.name()
        ));
        let rec = run_trial(cfg, c, seed, &backend);
        appender.append(&rec)?;
        if !c.over_budget(cfg.budget_mb) {
            if rec.status == Status::Ok {
                pb.inc(c.work);
            } else {
                // A trial that did not run takes its share out of the remaining work.
                let len = pb.length().unwrap_or(1);
                pb.set_length(len.saturating_sub(c.work).max(pb.position()).max(1));
            }
        }
        records.push(rec);
        remaining[i] -= 1;
        if remaining[i] == 0 {
            let mine: Vec<TrialRecord> = records
                .iter()
                .filter(|r| {
                    r.world == c.world
                        && r.planner == c.planner.name()
                        && r.overrides == cfg.overrides
                })
                .cloned()
                .collect();
            if let Some(row) = stats::summarise(&mine).first() {
                let eta = if done + 1 < pending.len() {
                    format!(" · ETA {}", HumanDuration(pb.eta()))
                } else {
                    String::new()
                };
                let line = format!(
                    "  {} [{}/{} trials{eta}]",
                    config_line(row),
                    done + 1,
                    pending.len()
                );
                pb.suspend(|| eprintln!("{line}"));
            }
        }
    }
    pb.finish_and_clear();
    drop(appender);

    // Summaries from the file itself, so they hold every finished trial of every run.
    let all = store::load(&path)?.records;
    let rows = stats::summarise(&all);
    let mut files = vec![path.clone()];
    let write = |name: &str, text: &str, files: &mut Vec<PathBuf>| -> Result<(), BenchError> {
        let p = cfg.out.join(name);
        std::fs::write(&p, text).map_err(io(&p))?;
        files.push(p);
        Ok(())
    };
    write("summary.csv", &stats::csv(&rows), &mut files)?;
    let markdown = stats::markdown(&rows, &cfg.info);
    write("summary.md", &markdown, &mut files)?;
    let mine: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| r.family == cfg.target.name() && r.overrides == cfg.overrides)
        .collect();
    let subtitle = if cfg.overrides.is_empty() {
        String::new()
    } else {
        format!("overrides: {}", cfg.overrides.describe())
    };
    let name = cfg.target.name();
    let success = plot::success_svg(&format!("{name}: success rate vs N"), &subtitle, &mine);
    let time = plot::time_svg(&format!("{name}: planning time vs N"), &subtitle, &mine);
    write("success.svg", &success, &mut files)?;
    write("time.svg", &time, &mut files)?;
    let page = page::bench_html(
        &format!("dmbd bench {name}"),
        &cfg.info,
        &success,
        &time,
        &rows.iter().collect::<Vec<_>>(),
    );
    write("index.html", &page, &mut files)?;
    Ok(SweepReport {
        planned: planned.len(),
        resumed,
        ran: pending.len(),
        files,
        markdown,
    })
}
