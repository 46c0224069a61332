//! `dmbd replan`: closed-loop experiments. Trial s plans the world with seed s, then
//! executes that plan open loop and closed loop under the same disturbance realisation
//! (noise streams seeded with s) and records both verdicts.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;

use super::net::SizeArgs;
use super::{BackendKind, ExecArgs, check_initial_overlaps, make_backend};
use crate::bench::stats::{Z95, median, wilson};
use crate::experiment::plan_world;
use crate::planner::PlannerKind;
use crate::report::svg::execution_svg;
use crate::sim::closed_loop::execute_closed_loop;
use crate::sim::{Execution, execute_open_loop};
use crate::world;

/// Arguments of `replan`.
#[derive(Debug, Args)]
pub struct ReplanArgs {
    /// World file, or a name in worlds/ (e.g. rect_swap_4.ron).
    world: String,
    /// Trials; trial s uses seed s.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
    /// First seed.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = super::parse_seed)]
    seed0: u64,
    /// Execution, replanning and disturbance parameters.
    #[command(flatten)]
    exec: ExecArgs,
    /// Problem-size overrides (`--steps` sets the first plan's schedule; replans use
    /// `--replan-steps`).
    #[command(flatten)]
    size: SizeArgs,
    /// Check robot pairs at K poses between control steps too (every robot's
    /// `RobotCollision.swept`).
    #[arg(long, value_name = "K")]
    swept: Option<usize>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendKind,
    /// Memory budget (MB), as for `world` (default: 80 % of this machine's memory).
    #[arg(long, value_name = "MB", allow_hyphen_values = true, value_parser = super::parse_budget)]
    budget_mb: Option<f64>,
    /// Record trial 0 (its plan, closed-loop execution and replanning cycles) as ROS 2
    /// messages in this MCAP file (README, "ROS 2 and Foxglove").
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Output directory (default: out/replan/<world>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// One execution's verdict in a trial line.
#[derive(Debug, Serialize)]
struct Verdict {
    success: bool,
    robot_robot_contacts: usize,
    robot_obstacle_contacts: usize,
    goals_reached: usize,
    goal_distance_max: f32,
    max_deviation_m: f32,
}

impl Verdict {
    fn of(e: &Execution) -> Self {
        Verdict {
            success: e.success,
            robot_robot_contacts: e.robot_robot_contacts,
            robot_obstacle_contacts: e.robot_obstacle_contacts,
            goals_reached: e.goal_reached.iter().filter(|g| **g == Some(true)).count(),
            goal_distance_max: e
                .goal_distance
                .iter()
                .flatten()
                .copied()
                .fold(0.0, f32::max),
            max_deviation_m: e
                .max_deviation
                .iter()
                .map(|d| d.position_m)
                .fold(0.0, f32::max),
        }
    }
}

/// One line of `trials.jsonl`.
#[derive(Debug, Serialize)]
struct TrialLine {
    world: String,
    seed: u64,
    robots: usize,
    planning_time_s: f64,
    model_success: bool,
    open_loop: Verdict,
    closed_loop: Verdict,
    replan_cycles: usize,
    replan_latency_median_s: f64,
    replan_latency_max_s: f64,
    /// Closed-loop replanning period (control steps).
    every: usize,
    /// Control steps the closed loop could run past T.
    extension_limit: usize,
    /// Control steps the closed loop ran past T.
    steps_past_horizon: usize,
    /// Why the closed loop ended (`Replanning::ended_by`).
    ended_by: &'static str,
}

pub(super) fn cmd_replan(a: ReplanArgs) -> Result<i32> {
    let path = world::resolve(&a.world);
    let overrides = a.size.overrides();
    // Check every parameter before the first (long) trial.
    let load = |seed: u64| -> Result<crate::world::Scenario> {
        let mut sc = super::load_world(&a.world, &path, seed, &overrides)?;
        if let Some(k) = a.swept {
            world::set_swept(&mut sc, k)?;
        }
        Ok(sc)
    };
    let first = super::prepare(&super::Prepare {
        world: &a.world,
        seed: a.seed0,
        size: &a.size,
        swept: a.swept,
        attempts: None,
        planner: PlannerKind::Dmbd,
        backend: a.backend,
        threads: a.threads,
        history: None,
        execute: true,
        gif: false,
        budget_mb: a.budget_mb,
        simd: super::SimdArg::Auto,
    })?
    .sc;
    a.exec.disturbances(&first, a.seed0)?;
    a.exec.options(&first, a.seed0)?;
    super::ros2::check_mcap(a.mcap.as_deref())?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/replan").join(&first.name));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create output directory {}", out.display()))?;
    let jp = out.join("trials.jsonl");
    let mut jf =
        std::fs::File::create(&jp).with_context(|| format!("cannot write {}", jp.display()))?;
    let backend = make_backend(
        a.backend,
        a.threads,
        crate::planner::dmbd::gpu_refusal(&first),
    )?
    .backend;
    let bar = indicatif::ProgressBar::new(a.trials);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} trials · {elapsed} elapsed · ETA {eta} · {msg}",
        )
        .expect("the progress template is valid"),
    );
    let mut lines = Vec::new();
    for seed in a.seed0..a.seed0 + a.trials {
        let sc = load(seed)?;
        check_initial_overlaps(&sc)?;
        let dist = a.exec.disturbances(&sc, seed)?;
        let opts = a.exec.options(&sc, seed)?;
        let o = plan_world(&sc, PlannerKind::Dmbd, backend.clone())?;
        let open = execute_open_loop(&sc, &o.controls, &o.poses, &dist);
        let (closed, rp) =
            execute_closed_loop(&sc, backend.clone(), &o.controls, &o.poses, &dist, opts);
        if seed == a.seed0 {
            let p = out.join("trial0_open_loop.svg");
            std::fs::write(&p, execution_svg(&sc, &o.poses, &open))
                .with_context(|| format!("cannot write {}", p.display()))?;
            let p = out.join("trial0_closed_loop.svg");
            std::fs::write(&p, execution_svg(&sc, &o.poses, &closed))
                .with_context(|| format!("cannot write {}", p.display()))?;
            // The first trial's closed loop as a page: plan, execution, every cycle's plan.
            let mut rep = o.report.clone();
            rep.execution = Some(closed.clone());
            rep.replanning = Some(rp.clone());
            rep.set_executed_motion(&sc);
            let dir = out.join("trial0");
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let p = dir.join("report.json");
            std::fs::write(&p, rep.to_json())
                .with_context(|| format!("cannot write {}", p.display()))?;
            super::view::write_page(&dir, &rep.viewer_input())?;
            if let Some(f) = &a.mcap {
                super::ros2::write_mcap(f, &sc, &o.poses, &rep)?;
            }
        }
        let line = TrialLine {
            world: sc.name.clone(),
            seed,
            robots: sc.robots.len(),
            planning_time_s: o.report.planning_time_s,
            model_success: o.validation.success,
            open_loop: Verdict::of(&open),
            closed_loop: Verdict::of(&closed),
            replan_cycles: rp.cycles.len(),
            replan_latency_median_s: rp.latency_median_s,
            replan_latency_max_s: rp.latency_max_s,
            every: rp.every,
            extension_limit: rp.extension_limit,
            steps_past_horizon: rp.steps_executed.saturating_sub(rp.horizon),
            ended_by: rp.ended_by,
        };
        writeln!(
            jf,
            "{}",
            serde_json::to_string(&line).expect("trial lines serialise")
        )
        .with_context(|| format!("cannot write {}", jp.display()))?;
        bar.set_message(format!(
            "seed {seed}: open {} closed {}",
            if open.success { "ok" } else { "FAIL" },
            if closed.success { "ok" } else { "FAIL" }
        ));
        bar.inc(1);
        lines.push(line);
    }
    bar.finish();
    let md = summary(&a, &first.name, &lines);
    let sp = out.join("summary.md");
    std::fs::write(&sp, &md).with_context(|| format!("cannot write {}", sp.display()))?;
    print!("{md}");
    println!(
        "outputs    {}, {}, trial0_open_loop.svg, trial0_closed_loop.svg, trial0/index.html{}",
        jp.display(),
        sp.display(),
        a.mcap
            .as_ref()
            .map_or(String::new(), |f| format!(", {}", f.display()))
    );
    Ok(0)
}

fn rate(k: usize, n: usize) -> String {
    let ci = wilson(k as u64, n as u64, Z95)
        .map(|(lo, hi)| format!(" [{:.0}–{:.0} %]", 100.0 * lo, 100.0 * hi))
        .unwrap_or_default();
    format!("{k}/{n} ({:.0} %){ci}", 100.0 * k as f64 / n.max(1) as f64)
}

fn summary(a: &ReplanArgs, world: &str, lines: &[TrialLine]) -> String {
    use std::fmt::Write as _;
    let n = lines.len();
    let count = |f: &dyn Fn(&TrialLine) -> bool| lines.iter().filter(|l| f(l)).count();
    let lat: Vec<f64> = lines.iter().map(|l| l.replan_latency_median_s).collect();
    let lat_max = lines
        .iter()
        .map(|l| l.replan_latency_max_s)
        .fold(0.0, f64::max);
    let e = &a.exec;
    let mut s = String::new();
    let _ = writeln!(s, "# Closed-loop replanning: {world}\n");
    let _ = writeln!(
        s,
        "Disturbances: actuation noise σ = {}, initial perturbation σ = {} m, mismatch [{}], stops [{}]{}. \
         Closed loop replans every {} control steps with a {}-step schedule{}. Seeds {}..{}.\n",
        e.noise,
        e.perturb,
        e.mismatch.join(", "),
        e.stop.join(", "),
        if e.obstacle_path.is_empty() && e.obstacle_stop.is_empty() {
            String::new()
        } else {
            format!(
                ", obstacle paths [{}], obstacle stops [{}]",
                e.obstacle_path.join(", "),
                e.obstacle_stop.join(", ")
            )
        },
        lines.first().map_or(0, |l| l.every),
        e.replan_steps,
        match lines.first().map_or(0, |l| l.extension_limit) {
            0 => String::new(),
            k => format!(", and may run {k} steps past T while a robot is off its goal"),
        },
        a.seed0,
        a.seed0 + a.trials - 1
    );
    let _ = writeln!(
        s,
        "| | success (95 % Wilson) | trials with contacts | all goals reached |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    let _ = writeln!(
        s,
        "| plan (model check) | {} | | |",
        rate(count(&|l| l.model_success), n)
    );
    for (name, pick) in [
        ("open loop (rapier)", 0usize),
        ("closed loop (rapier)", 1usize),
    ] {
        fn v(l: &TrialLine, pick: usize) -> &Verdict {
            if pick == 0 {
                &l.open_loop
            } else {
                &l.closed_loop
            }
        }
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} |",
            rate(count(&|l| v(l, pick).success), n),
            count(&|l| v(l, pick).robot_robot_contacts + v(l, pick).robot_obstacle_contacts > 0),
            count(&|l| v(l, pick).goals_reached == l.robots)
        );
    }
    let _ = writeln!(
        s,
        "\nReplanning latency per cycle: median of trial medians {:.3} s, max {:.3} s. \
         Median first-plan time {:.3} s.",
        median(&lat).unwrap_or(0.0),
        lat_max,
        median(&lines.iter().map(|l| l.planning_time_s).collect::<Vec<_>>()).unwrap_or(0.0)
    );
    let past: Vec<f64> = lines.iter().map(|l| l.steps_past_horizon as f64).collect();
    if lines.iter().any(|l| l.extension_limit > 0) {
        let _ = writeln!(
            s,
            "Closed loop past T: median {:.0} steps, max {:.0}; {} of {n} trials ended with every \
             goal reached after T, {} at the extension limit.",
            median(&past).unwrap_or(0.0),
            past.iter().copied().fold(0.0, f64::max),
            count(&|l| l.ended_by == "goals reached"),
            count(&|l| l.ended_by == "extension limit"),
        );
    }
    s
}
