//! `dmbd bench DIR`: every CL-CBS instance under a folder tree, once each, summarised per
//! instance set (the benchmark's `map{W}by{H}/agents{N}/{empty,obstacle}` folders).
//!
//! A trial is one instance planned with DMBD at seed 0 (the world's attempts, `--attempts`
//! overriding), from the import's rule ([`crate::import::cl_cbs`]), with the planning
//! costs swept (`swept` poses between control steps). It **succeeds** when the plan passes
//! validation — every robot within the goal tolerance (1 m) and the heading tolerance (15°)
//! of its goal pose at T, no robot–robot or robot–obstacle contact at any step or between
//! two (at the poses [`crate::validation::check_substeps`] gives) —
//! and every body stays inside the map `[0, W] × [0, H]` at every step ([`inside_map`]: a
//! robot whose own start or goal pose overhangs the edge may overhang as much).
//!
//! `trials.jsonl` holds one line per instance (keyed by its path under DIR; a rerun resumes),
//! `summary.md` and `summary.csv` one row per set: success with its 95 % Wilson interval,
//! planning time (median, max), makespan (the latest time from which a robot stays within
//! the goal tolerance; median over the successful instances), the sum of path lengths
//! (median over the successful instances) and the least clearance of any body to another or
//! to an obstacle (minimum over the set).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::BenchError;
use super::stats::{Z95, median, wilson};
use crate::backend::Backend;
use crate::planner::PlannerKind;
use crate::world::{Overrides, Scenario};

/// What `bench DIR` runs.
pub struct InstanceBench {
    /// The folder tree of instances.
    pub dir: PathBuf,
    /// Output directory.
    pub out: PathBuf,
    /// Size overrides (`--samples`, `--steps`, `--horizon`).
    pub overrides: Overrides,
    /// Planning attempts instead of the worlds' (None: the import's).
    pub attempts: Option<usize>,
    /// Poses between control steps checked for robot pairs (and obstacles).
    pub swept: usize,
    /// Memory budget (MB): an instance whose estimate is over it is recorded as an error
    /// with the estimate, not planned.
    pub budget_mb: f64,
    /// The command line, for the summary's header.
    pub command: String,
    /// Machine and backend, for the summary's header.
    pub machine: String,
}

/// One instance's line in `trials.jsonl`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct InstanceTrial {
    /// The instance's path under DIR (`/`-separated).
    pub instance: String,
    /// Its set: the folder it is in, under DIR.
    pub set: String,
    /// Agents.
    pub agents: usize,
    /// `ok`, or `error` (the instance did not load or plan).
    pub status: String,
    /// Why it is an error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The verdict (the module doc's success).
    pub success: Option<bool>,
    /// Model validation alone.
    pub plan_valid: Option<bool>,
    /// Every body inside the map at every step.
    pub inside_map: Option<bool>,
    /// Planning wall time (s).
    pub planning_time_s: Option<f64>,
    /// Planning attempts made.
    pub attempts: Option<usize>,
    /// The longest planning attempt (s): what one plan costs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_attempt_time_s: Option<f64>,
    /// Contacts at the start (the report's `infeasible_start`, joined): no plan can
    /// succeed, so the instance counts as infeasible, not as a failure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub infeasible: Option<String>,
    /// Latest time to goal (s); None when a robot ends off its goal.
    pub makespan_s: Option<f64>,
    /// Sum of the robots' path lengths (m).
    pub path_length_sum_m: Option<f64>,
    /// Least clearance of a body to another body or an obstacle (m).
    pub min_clearance_m: Option<f64>,
    /// The planner's own peak heap (MB).
    pub planner_heap_mb: Option<f64>,
}

/// Every instance file under `dir` (`.yaml` / `.yml`, but the benchmark's `config.yaml`),
/// sorted by set, then by the number after `_ex` (ex2 before ex10), then by name.
pub fn find_instances(dir: &Path) -> Result<Vec<PathBuf>, BenchError> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d)
            .map_err(|e| BenchError::Input(format!("{}: {e}", d.display())))?;
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if crate::import::is_cl_cbs(&p.to_string_lossy())
                && p.file_name().is_some_and(|n| n != "config.yaml")
            {
                out.push(p);
            }
        }
    }
    let ex = |p: &Path| -> u64 {
        let s = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        s.rsplit_once("_ex")
            .and_then(|(_, n)| n.parse().ok())
            .unwrap_or(u64::MAX)
    };
    out.sort_by(|a, b| (a.parent(), ex(a), a.file_name()).cmp(&(b.parent(), ex(b), b.file_name())));
    if out.is_empty() {
        return Err(BenchError::Input(format!(
            "{}: no CL-CBS instances (.yaml files) in this folder tree",
            dir.display()
        )));
    }
    Ok(out)
}

fn rel(dir: &Path, p: &Path) -> String {
    p.strip_prefix(dir)
        .unwrap_or(p)
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// How far the body of `fp` at `pose` reaches out of `[0, w] × [0, h]` (m; 0 inside).
fn overhang(fp: &crate::geometry::Footprint, pose: &crate::math::Pose, w: f32, h: f32) -> f32 {
    fp.corners(pose)
        .iter()
        .map(|&(x, y)| (-x).max(x - w).max(-y).max(y - h).max(0.0))
        .fold(0.0, f32::max)
}

/// Whether every body of `poses` stays inside `[0, w] × [0, h]` at every step. Some
/// instances place a start or goal pose whose body already overhangs the edge (16 of the
/// 900 poses of the development sample): such a robot may overhang by as much as its own
/// start or goal does, no more (1 mm of rounding allowed).
pub fn inside_map(sc: &Scenario, poses: &[Vec<crate::math::Pose>], w: f32, h: f32) -> bool {
    sc.robots.iter().zip(poses).all(|(r, p)| {
        let start = r.dynamics.pose(&r.start, r.floor);
        let goal = r.goal.map(|g| crate::math::Pose {
            x: g[0],
            y: g[1],
            theta: r.goal_heading.unwrap_or(start.theta),
            z: g[2],
        });
        let allowed = overhang(&r.footprint, &start, w, h)
            .max(goal.map_or(0.0, |g| overhang(&r.footprint, &g, w, h)))
            + 1e-3;
        p.iter().all(|q| overhang(&r.footprint, q, w, h) <= allowed)
    })
}

/// Plan one instance (the module doc's trial).
fn run_one(b: &InstanceBench, path: &Path, backend: Arc<dyn Backend>) -> InstanceTrial {
    let mut t = InstanceTrial {
        instance: rel(&b.dir, path),
        set: path
            .parent()
            .map(|p| rel(&b.dir, p))
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| ".".into()),
        status: "error".into(),
        ..Default::default()
    };
    let text = match std::fs::read_to_string(path) {
        Ok(s) => s,
        Err(e) => {
            t.error = Some(format!("cannot read: {e}"));
            return t;
        }
    };
    let inst = match crate::import::cl_cbs::parse(&text, &path.display().to_string()) {
        Ok(i) => i,
        Err(e) => {
            t.error = Some(e.to_string());
            return t;
        }
    };
    t.agents = inst.agents.len();
    let mut sc = match crate::import::cl_cbs::load(path, 0, &b.overrides) {
        Ok(s) => s,
        Err(e) => {
            t.error = Some(e.to_string());
            return t;
        }
    };
    if let Some(k) = b.attempts {
        sc.attempts = k.max(1);
    }
    if let Err(e) = crate::world::set_swept(&mut sc, b.swept) {
        t.error = Some(e.to_string());
        return t;
    }
    let uses = crate::memory::Uses {
        execute: false,
        ..crate::memory::Uses::planning(PlannerKind::Dmbd, backend.threads())
    };
    if let Err(m) = crate::memory::estimate(&sc, &uses).check(b.budget_mb) {
        t.error = Some(format!("over the memory budget: {m}"));
        return t;
    }
    let o = match crate::experiment::plan_world(&sc, PlannerKind::Dmbd, backend) {
        Ok(o) => o,
        Err(e) => {
            t.error = Some(e.to_string());
            return t;
        }
    };
    let [w, h] = inst.map.dimensions;
    let inside = inside_map(&sc, &o.poses, w, h);
    let r = &o.report;
    t.status = "ok".into();
    t.plan_valid = Some(r.success);
    t.inside_map = Some(inside);
    t.success = Some(r.success && inside);
    t.planning_time_s = Some(r.planning_time_s);
    t.attempts = Some(r.attempts);
    t.max_attempt_time_s = r.attempt_times_s.iter().copied().reduce(f64::max);
    t.infeasible = (!r.infeasible_start.is_empty()).then(|| r.infeasible_start.join(", "));
    t.makespan_s = r.makespan_s.map(f64::from);
    t.path_length_sum_m = Some(r.motion.iter().map(|m| f64::from(m.path_length_m)).sum());
    t.min_clearance_m = r
        .motion
        .iter()
        .flat_map(|m| [&m.closest_robot, &m.closest_obstacle])
        .flatten()
        .map(|c| f64::from(c.clearance_m))
        .reduce(f64::min);
    t.planner_heap_mb = r.planner_heap_mb;
    t
}

/// Run every instance not yet in `out/trials.jsonl`, then write the summaries; returns
/// (the trials, `summary.md`'s text).
pub fn run(
    b: &InstanceBench,
    backend: Arc<dyn Backend>,
    progress: &mut dyn FnMut(usize, usize, &InstanceTrial),
) -> Result<(Vec<InstanceTrial>, String), BenchError> {
    let files = find_instances(&b.dir)?;
    std::fs::create_dir_all(&b.out)
        .map_err(|e| BenchError::Input(format!("{}: {e}", b.out.display())))?;
    let jp = b.out.join("trials.jsonl");
    let mut done: Vec<InstanceTrial> = std::fs::read_to_string(&jp)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&jp)
        .map_err(|e| BenchError::Input(format!("{}: {e}", jp.display())))?;
    for (i, f) in files.iter().enumerate() {
        let key = rel(&b.dir, f);
        if done.iter().any(|t| t.instance == key) {
            continue;
        }
        let t = run_one(b, f, backend.clone());
        let line = serde_json::to_string(&t).unwrap_or_default();
        writeln!(file, "{line}")
            .and_then(|_| file.sync_data())
            .map_err(|e| BenchError::Input(format!("{}: {e}", jp.display())))?;
        progress(i + 1, files.len(), &t);
        done.push(t);
    }
    // only the instances found now, in their order
    let trials: Vec<InstanceTrial> = files
        .iter()
        .filter_map(|f| {
            let key = rel(&b.dir, f);
            done.iter().find(|t| t.instance == key).cloned()
        })
        .collect();
    let md = summary_md(b, &trials);
    let write = |name: &str, text: &str| {
        let p = b.out.join(name);
        std::fs::write(&p, text).map_err(|e| BenchError::Input(format!("{}: {e}", p.display())))
    };
    write("summary.md", &md)?;
    write("summary.csv", &summary_csv(&trials))?;
    Ok((trials, md))
}

/// One set's figures.
struct SetRow {
    set: String,
    agents: String,
    instances: usize,
    errors: usize,
    /// Instances whose start already collides (not counted in the rates).
    infeasible: usize,
    successes: usize,
    /// Successes at the first attempt.
    one_shot: usize,
    ci: Option<(f64, f64)>,
    time_median: Option<f64>,
    time_max: Option<f64>,
    attempt_max: Option<f64>,
    makespan_median: Option<f64>,
    length_median: Option<f64>,
    clearance_min: Option<f64>,
}

fn rows(trials: &[InstanceTrial]) -> Vec<SetRow> {
    let mut sets: Vec<&str> = Vec::new();
    for t in trials {
        if !sets.contains(&t.set.as_str()) {
            sets.push(&t.set);
        }
    }
    sets.iter()
        .map(|s| {
            let ts: Vec<&InstanceTrial> = trials.iter().filter(|t| t.set == *s).collect();
            let ran: Vec<&&InstanceTrial> = ts.iter().filter(|t| t.status == "ok").collect();
            let ok: Vec<&&InstanceTrial> = ran
                .iter()
                .filter(|t| t.infeasible.is_none())
                .copied()
                .collect();
            let won: Vec<&&InstanceTrial> = ok
                .iter()
                .filter(|t| t.success == Some(true))
                .copied()
                .collect();
            let times: Vec<f64> = ok.iter().filter_map(|t| t.planning_time_s).collect();
            let mut agents: Vec<usize> = ts.iter().map(|t| t.agents).collect();
            agents.sort_unstable();
            agents.dedup();
            SetRow {
                set: s.to_string(),
                agents: agents
                    .iter()
                    .map(|a| a.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                instances: ts.len(),
                errors: ts.len() - ran.len(),
                infeasible: ran.len() - ok.len(),
                successes: won.len(),
                one_shot: won.iter().filter(|t| t.attempts == Some(1)).count(),
                ci: wilson(won.len() as u64, ok.len() as u64, Z95),
                time_median: median(&times),
                time_max: times.iter().copied().reduce(f64::max),
                attempt_max: ok
                    .iter()
                    .filter_map(|t| t.max_attempt_time_s)
                    .reduce(f64::max),
                makespan_median: median(
                    &won.iter().filter_map(|t| t.makespan_s).collect::<Vec<_>>(),
                ),
                length_median: median(
                    &won.iter()
                        .filter_map(|t| t.path_length_sum_m)
                        .collect::<Vec<_>>(),
                ),
                clearance_min: ok.iter().filter_map(|t| t.min_clearance_m).reduce(f64::min),
            }
        })
        .collect()
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".into(), |x| format!("{x:.digits$}"))
}

/// `summary.md`: the header, one row per set, then one row per instance.
pub fn summary_md(b: &InstanceBench, trials: &[InstanceTrial]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# dmbd bench over CL-CBS instances\n");
    let _ = writeln!(s, "- command: `{}`", b.command);
    let _ = writeln!(s, "- machine: {}", b.machine);
    let _ = writeln!(
        s,
        "- instances: {} under `{}`; one trial each (DMBD, seed 0, the import's rule); \
         success = plan valid (goal within 1 m and 15°, no contact at any step or between \
         steps, every body inside the map's walls; planning costs swept at {} poses per \
         step) and every body inside the map (the bench's own check), over the feasible \
         instances (a start that already collides counts as infeasible); one-shot: \
         successes at the first attempt; times are per instance (all attempts) and of the \
         longest single attempt; makespan and path lengths are medians over the \
         successful instances, clearance the least over the set\n",
        trials.len(),
        b.dir.display(),
        b.swept
    );
    s.push_str(
        "| set | agents | instances | success | 95 % CI | one-shot | infeasible | \
         median time (s) | max time (s) | max attempt (s) | median makespan (s) | \
         median Σ path length (m) | min clearance (m) | errors |\n",
    );
    s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows(trials) {
        let run = r.instances - r.errors - r.infeasible;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {}/{} | {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.set,
            r.agents,
            r.instances,
            r.successes,
            run,
            r.ci.map_or("—".into(), |(a, b)| format!(
                "{:.0}–{:.0} %",
                100.0 * a,
                100.0 * b
            )),
            r.one_shot,
            run,
            r.infeasible,
            cell(r.time_median, 2),
            cell(r.time_max, 2),
            cell(r.attempt_max, 2),
            cell(r.makespan_median, 2),
            cell(r.length_median, 1),
            cell(r.clearance_min, 3),
            r.errors
        );
    }
    s.push_str(
        "\n| instance | agents | success | plan valid | inside map | time (s) | attempts | \
         max attempt (s) | makespan (s) | Σ path length (m) | min clearance (m) |\n",
    );
    s.push_str("|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|\n");
    for t in trials {
        let yn = |b: Option<bool>| match b {
            Some(true) => "yes",
            Some(false) => "no",
            None => "—",
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            t.instance,
            t.agents,
            match (&t.error, &t.infeasible) {
                (Some(e), _) => format!("error: {}", e.replace('|', "\\|").replace('\n', " ")),
                (None, Some(why)) => format!("infeasible start: {}", why.replace('|', "\\|")),
                (None, None) => yn(t.success).to_string(),
            },
            yn(t.plan_valid),
            yn(t.inside_map),
            cell(t.planning_time_s, 2),
            t.attempts.map_or("—".into(), |a| a.to_string()),
            cell(t.max_attempt_time_s, 2),
            cell(t.makespan_s, 2),
            cell(t.path_length_sum_m, 1),
            cell(t.min_clearance_m, 3),
        );
    }
    s
}

/// `summary.csv`: one row per set.
pub fn summary_csv(trials: &[InstanceTrial]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "set,agents,instances,errors,infeasible,successes,one_shot,ci95_low,ci95_high,\
         time_median_s,time_max_s,attempt_max_s,makespan_median_s,path_length_sum_median_m,\
         min_clearance_m\n",
    );
    let o = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.4}"));
    for r in rows(trials) {
        let _ = writeln!(
            s,
            "{},\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.set,
            r.agents,
            r.instances,
            r.errors,
            r.infeasible,
            r.successes,
            r.one_shot,
            o(r.ci.map(|c| c.0)),
            o(r.ci.map(|c| c.1)),
            o(r.time_median),
            o(r.time_max),
            o(r.attempt_max),
            o(r.makespan_median),
            o(r.length_median),
            o(r.clearance_min),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instances_are_found_in_set_and_example_order_without_the_config() {
        let d = std::env::temp_dir().join(format!("dmbd-instances-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let set = d.join("map50by50/agents10/empty");
        std::fs::create_dir_all(&set).unwrap();
        for n in ["m_ex10.yaml", "m_ex2.yaml", "notes.txt"] {
            std::fs::write(set.join(n), "").unwrap();
        }
        std::fs::write(d.join("config.yaml"), "").unwrap();
        let f = find_instances(&d).unwrap();
        let names: Vec<String> = f.iter().map(|p| rel(&d, p)).collect();
        assert_eq!(
            names,
            [
                "map50by50/agents10/empty/m_ex2.yaml",
                "map50by50/agents10/empty/m_ex10.yaml"
            ]
        );
        assert!(find_instances(&set.join("none")).is_err());
    }

    #[test]
    fn a_set_row_counts_errors_apart_and_medians_only_successes() {
        let t = |s: Option<bool>, ms: f64| InstanceTrial {
            instance: format!("a/{ms}"),
            set: "a".into(),
            agents: 10,
            status: if s.is_some() { "ok" } else { "error" }.into(),
            success: s,
            planning_time_s: s.map(|_| ms),
            makespan_s: Some(ms),
            path_length_sum_m: Some(ms * 10.0),
            min_clearance_m: Some(0.5 / ms),
            ..Default::default()
        };
        let r = &rows(&[t(Some(true), 1.0), t(Some(false), 3.0), t(None, 9.0)])[0];
        assert_eq!((r.instances, r.errors, r.successes), (3, 1, 1));
        assert_eq!(r.makespan_median, Some(1.0));
        assert_eq!(r.time_max, Some(3.0));
        assert_eq!(r.clearance_min, Some(0.5 / 3.0));
    }

    #[test]
    fn bodies_may_overhang_the_map_only_as_far_as_their_own_start_or_goal() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/cl_cbs/map_50by50_obst0_agents10_ex1.yaml");
        let sc = crate::import::cl_cbs::load(&path, 0, &Default::default()).unwrap();
        let still = |dx: f32| -> Vec<Vec<crate::math::Pose>> {
            sc.robots
                .iter()
                .map(|r| {
                    let mut p = r.dynamics.pose(&r.start, r.floor);
                    p.x += dx;
                    vec![p; 3]
                })
                .collect()
        };
        assert!(inside_map(&sc, &still(0.0), 50.0, 50.0));
        // 60 m to the east: out
        assert!(!inside_map(&sc, &still(60.0), 50.0, 50.0));
        // a map that cuts through robot 0's start (x 12 facing east, its nose at 14):
        // it may overhang as far as there, not further
        let mut one = sc.clone();
        one.robots.truncate(1);
        one.robots[0].goal = None;
        let at = |dx: f32| {
            let mut p = one.robots[0].dynamics.pose(&one.robots[0].start, 0.0);
            p.x += dx;
            vec![vec![p]]
        };
        assert!(inside_map(&one, &at(0.0), 13.5, 50.0));
        assert!(inside_map(&one, &at(-0.3), 13.5, 50.0));
        assert!(!inside_map(&one, &at(0.3), 13.5, 50.0));
    }
}
