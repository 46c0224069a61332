//! `--mcap FILE` of `world`, `replan` and `serve`, and `dmbd ros2`: the CLI side of the
//! ROS 2 adapter ([`crate::ros`]); without the `ros2` feature both say so and exit 2.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;

use super::{ExecArgs, PlanArgs, Prepare, RunArgs};
use crate::math::Pose;
use crate::report::RunReport;
use crate::world::Scenario;

/// Arguments of `dmbd ros2`.
#[derive(Debug, Args)]
pub(crate) struct Ros2Args {
    /// World, seed, planner, sizes, swept checks and the memory budget.
    #[command(flatten)]
    run: RunArgs,
    /// Attempts, threads and backend, as for `world`.
    #[command(flatten)]
    plan: PlanArgs,
    /// Check each plan by executing it open loop in rapier2d, and plan again while physics
    /// contradicts it (as `world` does by default); `none`: model validation only.
    #[arg(
        help_heading = "Planning",
        long,
        value_enum,
        default_value = "open-loop"
    )]
    verify: Verify,
    /// Execution and disturbance parameters of that check.
    #[command(flatten, next_help_heading = "Execution in rapier2d")]
    exec: ExecArgs,
    /// DDS domain id (ROS_DOMAIN_ID; default: that variable, else 0).
    #[arg(help_heading = "ROS 2", long, value_parser = clap::value_parser!(u16).range(0..=232))]
    domain_id: Option<u16>,
    /// Talk over the loopback interface only (127.0.0.1): peers on this machine only.
    #[arg(help_heading = "ROS 2", long)]
    loopback: bool,
    /// Exit after planning for this many goals.
    #[arg(help_heading = "ROS 2", long, value_name = "N")]
    max_goals: Option<usize>,
    /// Exit after this many seconds.
    #[arg(help_heading = "ROS 2", long, value_name = "S", value_parser = parse_seconds)]
    run_for: Option<f64>,
}

/// `--verify`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Verify {
    /// Model validation only.
    None,
    /// Model validation and an open-loop execution in rapier2d.
    OpenLoop,
}

fn parse_seconds(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("a positive number of seconds, got {s:?}")),
    }
}

/// Refuse `--mcap` now, before planning, when this build cannot write one or the file
/// cannot be written.
pub(crate) fn check_mcap(file: Option<&Path>) -> Result<()> {
    let Some(f) = file else { return Ok(()) };
    if !cfg!(feature = "ros2") {
        anyhow::bail!("--mcap: this build has no ROS 2 support (built without the `ros2` feature)");
    }
    super::check_out_file(f, "--mcap")
}

/// The `dmbd` metadata record of a recording.
pub(crate) type Metadata = std::collections::BTreeMap<String, String>;

/// The `dmbd` metadata of a recording of `report`.
pub(crate) fn metadata(report: &RunReport) -> Metadata {
    let mut m = Metadata::new();
    m.insert("world".into(), report.world.clone());
    m.insert("world_file".into(), report.world_file.clone());
    m.insert("planner".into(), report.planner.clone());
    m.insert("seed".into(), report.seed.to_string());
    m.insert("planner_seed".into(), report.planner_seed.to_string());
    m.insert("plan_valid".into(), report.success.to_string());
    if let Some(e) = &report.execution {
        m.insert("execution".into(), e.mode.to_string());
        m.insert("execution_success".into(), e.success.to_string());
    }
    m.insert("dmbd_version".into(), env!("CARGO_PKG_VERSION").into());
    m
}

/// Write the recording of a run (plan `poses`, and `report`'s execution and replanning)
/// to `file`; returns the file for the outputs line.
pub(crate) fn write_mcap(
    file: &Path,
    sc: &Scenario,
    poses: &[Vec<Pose>],
    report: &RunReport,
) -> Result<PathBuf> {
    write_plan_mcap(
        file,
        sc,
        poses,
        report.execution.as_ref(),
        report.replanning.as_ref(),
        metadata(report),
    )
}

/// Write a recording of plan `poses` (with an execution and its replanning when given)
/// to `file`.
#[cfg(feature = "ros2")]
pub(crate) fn write_plan_mcap(
    file: &Path,
    sc: &Scenario,
    poses: &[Vec<Pose>],
    execution: Option<&crate::sim::Execution>,
    replanning: Option<&crate::sim::closed_loop::Replanning>,
    metadata: Metadata,
) -> Result<PathBuf> {
    use anyhow::Context;
    let rec = crate::ros::mcap::Recording {
        scenario: sc,
        planned: poses,
        execution,
        replanning,
        start_ns: crate::ros::mcap::now_ns(),
        metadata,
    };
    crate::ros::mcap::write_mcap_file(file, &rec)
        .with_context(|| format!("cannot write {}", file.display()))?;
    Ok(file.to_path_buf())
}

/// Without the `ros2` feature (never reached: [`check_mcap`] refuses first).
#[cfg(not(feature = "ros2"))]
pub(crate) fn write_plan_mcap(
    _file: &Path,
    _sc: &Scenario,
    _poses: &[Vec<Pose>],
    _execution: Option<&crate::sim::Execution>,
    _replanning: Option<&crate::sim::closed_loop::Replanning>,
    _metadata: Metadata,
) -> Result<PathBuf> {
    anyhow::bail!("--mcap: this build has no ROS 2 support (built without the `ros2` feature)")
}

/// `dmbd ros2`.
pub(crate) fn cmd_ros2(a: Ros2Args) -> Result<i32> {
    let p = super::prepare(&Prepare {
        world: &a.run.world,
        seed: a.run.seed,
        size: &a.run.size,
        swept: a.run.swept,
        attempts: a.plan.attempts,
        planner: a.run.planner.into(),
        backend: a.plan.backend,
        threads: a.plan.threads,
        history: None,
        execute: a.verify == Verify::OpenLoop,
        gif: false,
        budget_mb: a.run.budget_mb,
        simd: a.run.simd,
    })?;
    let dist = a.exec.disturbances(&p.sc, a.run.seed)?;
    a.exec.options(&p.sc, a.run.seed)?;
    run(a, p.sc, dist)
}

#[cfg(not(feature = "ros2"))]
fn run(_a: Ros2Args, _sc: Scenario, _dist: crate::sim::Disturbances) -> Result<i32> {
    anyhow::bail!("this build has no ROS 2 support (built without the `ros2` feature)")
}

#[cfg(feature = "ros2")]
fn run(a: Ros2Args, sc: Scenario, dist: crate::sim::Disturbances) -> Result<i32> {
    use crate::experiment::{RunOptions, plan_world_progress};
    use crate::ros::live::{LiveOptions, LivePlan, run_node};
    let domain_id = match a.domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => v
                .trim()
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| {
                    anyhow::anyhow!("ROS_DOMAIN_ID={v:?}: a domain id is a whole number 0 … 232")
                })?,
            _ => 0,
        },
    };
    let chosen = super::make_backend(
        a.plan.backend,
        a.plan.threads,
        crate::planner::dmbd::gpu_refusal(&sc),
    )?;
    let planner: crate::planner::PlannerKind = a.run.planner.into();
    let bars = super::progress::Bars::new(true);
    let verify = (a.verify == Verify::OpenLoop).then_some(&dist);
    let opts = LiveOptions {
        domain_id,
        loopback: a.loopback,
        max_goals: a.max_goals,
        run_for: a.run_for.map(std::time::Duration::from_secs_f64),
    };
    println!(
        "dmbd ros2  {} · {} robots · DDS domain {domain_id}{} · node /dmbd",
        sc.name,
        sc.robots.len(),
        if a.loopback { " on loopback" } else { "" }
    );
    let names = crate::ros::convert::ros_names(
        &sc.robots.iter().map(|r| r.name.clone()).collect::<Vec<_>>(),
    );
    println!(
        "topics     /<robot>/plan (nav_msgs/Path), /<robot>/goal_pose (geometry_msgs/PoseStamped), /dmbd/status (std_msgs/String, JSON), /dmbd/markers; robots {}",
        names.join(", ")
    );
    let mut plan = |sc: &Scenario| -> std::result::Result<LivePlan, String> {
        let o = plan_world_progress(
            sc,
            planner,
            chosen.backend.clone(),
            RunOptions::default(),
            &bars,
            verify,
        )
        .map_err(|e| e.to_string())?;
        let exec_ok = o.report.execution.as_ref().is_none_or(|e| e.success);
        Ok(LivePlan {
            poses: o.poses,
            success: o.validation.success && exec_ok,
            planning_time_s: o.report.planning_time_s,
        })
    };
    let mut log = |line: &str| println!("{line}");
    let st = run_node(sc, &opts, &mut plan, &mut log)?;
    println!(
        "stopped    {} plans · {} goals · {} rejected · {} malformed dropped",
        st.plans, st.goals, st.rejected, st.malformed
    );
    Ok(0)
}
