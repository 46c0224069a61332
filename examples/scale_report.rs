//! Builds the tables and plots of `results/scale.md` from the trials that
//! `results/scale/run.sh` recorded: `cargo run --release --example scale_report`.
//!
//! Reads `results/scale/*/trials.jsonl`, writes the acceptance, ablation and large-team
//! tables into `results/scale.md` (between its `<!-- tables: … -->` markers) and, per swap
//! family, `<family>_success.svg`, `<family>_time.svg` and `<family>_time_per_robot.svg`
//! (N = 2, 4, 10, 14 from the current default's sweep, 8 and 20 from its acceptance trials,
//! 50 and 100 from its large teams: the `scale` profile against the `paper` profile, both
//! run by one build). Every number comes from the trial
//! lines; nothing is typed in by hand.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use dmbd::bench::{SummaryRow, TrialRecord, plot, stats, store, wilson};

/// The ablation's worlds: (directory, N, column head).
const WORLDS: [(&str, usize, &str); 7] = [
    ("circ_swap", 8, "circ_swap 8"),
    ("circ_swap", 20, "circ_swap 20"),
    ("rect_swap", 8, "rect_swap 8"),
    ("rect_swap", 20, "rect_swap 20"),
    ("multi_floor", 10, "multi_floor 10"),
    ("parking", 2, "parking"),
    ("rush_hour", 4, "rush_hour"),
];

/// The shipped worlds run with their own attempts (3): (directory, N, name).
const SHIPPED: [(&str, usize, &str); 2] = [
    ("parking_attempts", 2, "parking, 3 attempts"),
    ("rush_hour_attempts", 4, "rush_hour, 3 attempts"),
];

/// Parking planned as the paper's task (`--no-arrive`: the cars need not end at rest), with
/// the current default only: (directory, N, row name).
const NO_ARRIVE: (&str, usize, &str) = (
    "parking_no_arrive",
    2,
    "parking without `arrive` (the paper's task)",
);

/// The paper profile, as trials record it.
const PAPER: &str = "(profile:paper)";

/// The follow-up configuration (`results/scale/run.sh followup`), as trials record it.
const FOLLOWUP: &str = "(temperature:Fixed)";

/// Where `results/scale/run.sh current` puts the acceptance trials of the current
/// default (one folder per world, as the older default's trials directly under
/// `results/scale/`), `large_dwf_itw` and `sweep_dwf_itw` its large teams (under `large/`)
/// and its N sweep (`sweep_<family>/`), and `sweep_paper` the paper profile's trials of the
/// same plots (in those folders).
const CURRENT: &str = "default_dwf_itw";

/// Where the `current` stage put those of the default before `ef34ba7` (`9cb8f5a` and
/// `5d35030`: `repair.deepen: 2` alone), with that default's binary.
const DEEPEN2: &str = "default_deepen2";

/// Where `results/scale/run.sh ablation_dwf_itw` puts the ablation of the current default
/// (its own row included, run in the same stage; the swaps at N = 50 too).
const ABLATION_DWF_ITW: &str = "ablation_dwf_itw";

/// The ablation's worlds with the 50-robot swaps.
const WORLDS_50: [(&str, usize, &str); 9] = [
    WORLDS[0],
    WORLDS[1],
    ("circ_swap", 50, "circ_swap 50"),
    WORLDS[2],
    WORLDS[3],
    ("rect_swap", 50, "rect_swap 50"),
    WORLDS[4],
    WORLDS[5],
    WORLDS[6],
];

/// Where `results/scale/run.sh ablation_current` puts the ablation of the default before
/// `ef34ba7` (its own row included, run in the same stage).
const ABLATION_CURRENT: &str = "ablation_deepen2";

/// Where `results/scale/run.sh candidates`, `candidates_both`, `candidates_temperature`,
/// `candidates_relax`, `candidates_in_the_way`, `candidates_deepen_failing` and
/// `candidates_in_contact` put parking and rush hour (and, for some, the other acceptance
/// worlds), every seed, under the default before `ef34ba7` with one or two levers changed
/// (each flag names the whole repair block it runs with).
const CANDIDATES: &str = "candidates_deepen2";

/// The candidates: folder prefix under [`CANDIDATES`], settings flag as trials record it,
/// and what it changes.
const CANDIDATE_RUNS: [(&str, &str, &str); 12] = [
    ("", "(temperature:Fixed)", "the paper's fixed temperature"),
    (
        "",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,sweep_as_check:true))",
        "the repair sweeps at the success check's resolution",
    ),
    (
        "both_",
        "(temperature:Fixed,repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,sweep_as_check:true))",
        "both",
    ),
    (
        "repair_fixed_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,temperature:Fixed))",
        "the paper's fixed temperature in the repair rounds only",
    ),
    (
        "main_fixed_",
        "(temperature:Fixed,repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,temperature:TargetEss(ess:5.0,floor:true)))",
        "the paper's fixed temperature in the main phase only",
    ),
    (
        "ess2_",
        "(temperature:TargetEss(ess:2.0,floor:true))",
        "a sharper target ESS",
    ),
    (
        "relax_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,relax:3.0))",
        "a robot blocked without contact relaxes its collision weights",
    ),
    (
        "ess2_relax_",
        "(temperature:TargetEss(ess:2.0,floor:true),repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,relax:3.0))",
        "the sharper target ESS and the relaxed collision weights",
    ),
    (
        "itw_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,relax:3.0,relax_in_the_way:true))",
        "a robot blocked without any contact relaxes its weights of the robots in its way",
    ),
    (
        "dwf_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,deepen_while_failing:true))",
        "a robot deepens by the checks it fails, not only by the rounds it repairs",
    ),
    (
        "dwf_itw_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,deepen_while_failing:true,relax:3.0,relax_in_the_way:true))",
        "deepening by failed checks and the relax of the robots in the way",
    ),
    (
        "ric_",
        "(repair:(rounds:30,steps:30,growth:3.0,yield_by_index:true,swept:3,deepen:2,deepen_while_failing:true,relax:3.0,relax_in_the_way:true,relax_in_contact:true))",
        "the current default, whose blocked robot relaxes its weights of the robots in its way also while it touches them",
    ),
];

/// Where `results/scale/run.sh yield30` put those of the default before it (`6275bc9`:
/// no `repair.deepen`).
const YIELD30: &str = "default_yield30";

/// The repair of the default before `6275bc9`, as trials record it (`results/scale/run.sh
/// yield30` ran it on parking and rush hour with that default's binary).
const PREVIOUS: &str = "(repair:(rounds:10,steps:30,growth:3.0,yield_by_index:false,swept:3))";

/// Where the candidates on top of the current default put their trials (one folder per
/// flag and world, `results/scale/run.sh candidates_multipliers candidates_persist
/// candidates_restart candidates_restart_swaps`).
const CANDIDATES_CURRENT: &str = "candidates_dwf_itw";

/// The small teams of the baseline: (family, folder of the current default's trials
/// under `results/scale/`, folder of the baseline under `results/`, the N of its grid).
/// The baseline is the paper profile's one-attempt rates that issue 14 measures against
/// (its "results/ tables"); parking's is the paper's task, so the default's row is its
/// `--no-arrive` run.
const SMALL: [(&str, &str, &str, &[usize]); 5] = [
    (
        "circ_swap",
        "default_dwf_itw/small_circ_swap",
        "circ_swap",
        &[2, 4, 6, 8, 10],
    ),
    (
        "rect_swap",
        "default_dwf_itw/small_rect_swap",
        "rect_swap",
        &[2, 4, 6, 8, 10],
    ),
    (
        "multi_floor",
        "default_dwf_itw/small_multi_floor",
        "multi_floor",
        &[2, 4, 6, 8, 10],
    ),
    (
        "parking",
        "default_dwf_itw/parking_no_arrive",
        "parking_one_shot",
        &[2],
    ),
    (
        "rush_hour",
        "default_dwf_itw/rush_hour",
        "rush_hour_one_shot",
        &[4],
    ),
];

/// Two-sided Fisher exact test of a 2×2 table (successes and failures of two samples): the
/// probability, with the margins fixed, of a table no more likely than this one.
fn fisher_two_sided(ok_a: u64, n_a: u64, ok_b: u64, n_b: u64) -> f64 {
    let ln_fact = |k: u64| (1..=k).map(|i| (i as f64).ln()).sum::<f64>();
    let ln_choose = |n: u64, k: u64| ln_fact(n) - ln_fact(k) - ln_fact(n - k);
    let ok = ok_a + ok_b;
    let n = n_a + n_b;
    let p = |x: u64| (ln_choose(n_a, x) + ln_choose(n_b, ok - x) - ln_choose(n, ok)).exp();
    let observed = p(ok_a);
    let lo = ok.saturating_sub(n_b);
    let hi = ok.min(n_a);
    (lo..=hi)
        .map(p)
        .filter(|&q| q <= observed * (1.0 + 1e-7))
        .sum::<f64>()
        .min(1.0)
}

/// The settings flag of a trial (`scale` when none was given).
fn config(r: &TrialRecord) -> String {
    r.overrides.dmbd.clone().unwrap_or_else(|| "scale".into())
}

/// The dmbd trials of `dir` (none when it has no `trials.jsonl`: a stage not run).
fn load(dir: &Path) -> Vec<TrialRecord> {
    let path = dir.join("trials.jsonl");
    if !path.exists() {
        return Vec::new();
    }
    match store::load(&path) {
        Ok(l) => l
            .records
            .into_iter()
            .filter(|r| r.planner == "dmbd")
            .collect(),
        Err(e) => {
            eprintln!("{}: {e}", path.display());
            Vec::new()
        }
    }
}

/// What a set of trials shows: successes of the feasible ones, infeasible starts, median
/// time, median ESS.
struct Cell {
    ok: u64,
    feasible: u64,
    infeasible: u64,
    time: Option<f64>,
    ess: Option<f64>,
    collisions: Option<f64>,
    worst_goal: Option<f64>,
}

fn median(v: Vec<f64>) -> Option<f64> {
    stats::median(&v)
}

fn cell(trials: &[&TrialRecord]) -> Cell {
    let ran: Vec<&&TrialRecord> = trials.iter().filter(|r| r.success.is_some()).collect();
    let infeasible = ran.iter().filter(|r| r.infeasible.is_some()).count() as u64;
    let feasible: Vec<&&&TrialRecord> = ran.iter().filter(|r| r.infeasible.is_none()).collect();
    Cell {
        ok: feasible.iter().filter(|r| r.success == Some(true)).count() as u64,
        feasible: feasible.len() as u64,
        infeasible,
        time: median(ran.iter().filter_map(|r| r.planning_time_s).collect()),
        ess: median(
            ran.iter()
                .filter_map(|r| r.ess_median.map(f64::from))
                .collect(),
        ),
        collisions: median(
            feasible
                .iter()
                .filter_map(|r| r.collisions.as_ref())
                .map(|c| (c.robot_robot + c.robot_obstacle) as f64)
                .collect(),
        ),
        worst_goal: median(
            feasible
                .iter()
                .filter_map(|r| r.goal_distance.as_ref())
                .map(|g| g.iter().flatten().fold(0.0f64, |a, &d| a.max(f64::from(d))))
                .collect(),
        ),
    }
}

fn pct(c: &Cell) -> String {
    if c.feasible == 0 {
        return "–".into();
    }
    format!(
        "{}/{} ({:.0} %)",
        c.ok,
        c.feasible,
        100.0 * c.ok as f64 / c.feasible as f64
    )
}

fn ci(c: &Cell) -> String {
    if c.feasible == 0 {
        return "–".into();
    }
    let (lo, hi) = wilson(c.ok, c.feasible, stats::Z95).unwrap_or((0.0, 1.0));
    format!("{:.0}–{:.0} %", 100.0 * lo, 100.0 * hi)
}

fn secs(v: Option<f64>) -> String {
    v.map_or("–".into(), |t| format!("{t:.2}"))
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results/scale");
    let mut out = String::new();
    let mut dirs: Vec<String> = WORLDS
        .iter()
        .map(|(d, _, _)| *d)
        .chain(SHIPPED.iter().map(|(d, _, _)| *d))
        .map(String::from)
        .collect();
    let current: Vec<String> = [CURRENT, DEEPEN2, YIELD30]
        .iter()
        .flat_map(|c| dirs.iter().map(move |d| format!("{c}/{d}")))
        .collect();
    dirs.extend(current);
    for a in [ABLATION_CURRENT, ABLATION_DWF_ITW] {
        dirs.extend(WORLDS.iter().map(|(d, _, _)| format!("{a}/{d}")));
    }
    dirs.push(format!("{CURRENT}/{}", NO_ARRIVE.0));
    dirs.push(format!("{DEEPEN2}/{}", NO_ARRIVE.0));
    for (sub, _, _) in CANDIDATE_RUNS {
        for (w, _, _) in WORLDS {
            let d = format!("{CANDIDATES}/{sub}{w}");
            if !dirs.contains(&d) {
                dirs.push(d);
            }
        }
    }
    let large = ["large".to_string(), format!("{CURRENT}/large")];
    dirs.extend(large.iter().cloned());
    dirs.extend(["circ_swap", "rect_swap"].map(|f| format!("{CURRENT}/sweep_{f}")));
    let by_dir: BTreeMap<String, Vec<TrialRecord>> = dirs
        .into_iter()
        .map(|d| {
            let t = load(&root.join(&d));
            (d, t)
        })
        .collect();
    let pick = |dir: &str, n: usize, cfg: &str, seeds: u64| -> Vec<&TrialRecord> {
        by_dir[dir]
            .iter()
            .filter(|r| r.n == n && config(r) == cfg && r.seed < seeds)
            .collect()
    };

    // Acceptance: the shipped default, every seed run (the current one, then the one the
    // candidates below varied, then older ones); then the follow-up configuration on the
    // same one-attempt worlds. A default's table: every world with one attempt, the
    // shipped attempts, and parking as the paper's task.
    let default_table = |dir: &str, title: &str| {
        (
            format!("{dir}/"),
            "scale",
            title.to_string(),
            WORLDS
                .iter()
                .chain(SHIPPED.iter())
                .chain([&NO_ARRIVE])
                .collect::<Vec<_>>(),
        )
    };
    let mut tables = vec![
        default_table(
            CURRENT,
            "## The `scale` profile (the default since commit `ef34ba7`: repair 30 rounds, `yield_by_index`, `deepen: 2`, `deepen_while_failing`, `relax: 3.0`, `relax_in_the_way`, terminal speed multiplier), one attempt",
        ),
        default_table(
            DEEPEN2,
            "## The `scale` profile from commits `9cb8f5a` and `5d35030` until `ef34ba7` (repair 30 rounds, `yield_by_index`, `deepen: 2`, terminal speed multiplier), one attempt",
        ),
        (
            format!("{YIELD30}/"),
            "scale",
            "## The `scale` profile of commit `6275bc9` (repair 30 rounds, `yield_by_index`, no deepening), one attempt".to_string(),
            WORLDS.iter().chain(SHIPPED.iter()).collect::<Vec<_>>(),
        ),
        (
            format!("{YIELD30}/"),
            PREVIOUS,
            format!(
                "## Same build as the table above, with the repair of the default before `6275bc9` (`{PREVIOUS}`), one attempt"
            ),
            WORLDS.iter().filter(|w| w.1 <= 4).collect(),
        ),
        (
            String::new(),
            "scale",
            "## The `scale` profile before commit `6275bc9` (repair: 10 rounds, both robots of a conflict repair), one attempt".to_string(),
            WORLDS.iter().chain(SHIPPED.iter()).collect::<Vec<_>>(),
        ),
        (
            String::new(),
            FOLLOWUP,
            format!(
                "## Follow-up: `scale` before `6275bc9` with `{FOLLOWUP}` (the paper's fixed temperature), one attempt, every seed"
            ),
            WORLDS.iter().filter(|w| w.1 != 8).collect(),
        ),
    ];
    // the candidates, after the tables of the current default and the one they varied
    let candidates = CANDIDATE_RUNS.iter().map(|(sub, flag, what)| {
        (
            format!("{CANDIDATES}/{sub}"),
            *flag,
            format!(
                "## Candidate: the default before `ef34ba7` with `{flag}` ({what}), one attempt, every seed"
            ),
            // parking and rush hour, and any other world the candidate ran on
            WORLDS
                .iter()
                .filter(|w| {
                    w.0 == "parking"
                        || w.0 == "rush_hour"
                        || by_dir[&format!("{CANDIDATES}/{sub}{}", w.0)]
                            .iter()
                            .any(|r| r.n == w.1 && config(r) == *flag)
                })
                .collect(),
        )
    });
    tables.splice(2..2, candidates);
    // every section as (of the current default, its text): the current default's come first
    let mut sections: Vec<(bool, String)> = Vec::new();
    for (prefix, cfg, title, worlds) in tables {
        writeln!(
            out,
            "{title}\n\n\
             | world | N | success (feasible trials) | 95 % CI | infeasible starts | median time (s) | median ESS |\n\
             |---|---:|---:|---:|---:|---:|---:|"
        )
        .unwrap();
        for (d, n, head) in worlds {
            let (d, n) = (*d, *n);
            let c = cell(&pick(&format!("{prefix}{d}"), n, cfg, u64::MAX));
            let world = head.split(' ').next().unwrap_or(head).trim_end_matches(',');
            let world = if d == NO_ARRIVE.0 {
                NO_ARRIVE.2.to_string()
            } else if SHIPPED.iter().any(|s| s.0 == d) {
                format!("{world}, 3 attempts")
            } else {
                world.to_string()
            };
            writeln!(
                out,
                "| {world} | {n} | {} | {} | {} | {} | {} |",
                pct(&c),
                ci(&c),
                c.infeasible,
                secs(c.time),
                c.ess.map_or("–".into(), |e| format!("{e:.1}"))
            )
            .unwrap();
        }
        if prefix == format!("{CURRENT}/") {
            writeln!(
                out,
                "\nRun by the builds of `23a2e19` (the attempts, parking without `arrive`), `3c47548` (parking and rush hour one-shot) and `575d611` (the swaps and multi_floor): the same plans on every seed as the candidate run `{CANDIDATES}/dwf_itw_*` (whose flag spells out this default's repair) of the build of `7f28c86`."
            )
            .unwrap();
        }
        out.push('\n');
        sections.push((prefix == format!("{CURRENT}/"), std::mem::take(&mut out)));
    }

    // Ablations: seeds 0–4 of every configuration found in a folder set (`prefix` + the
    // worlds' folders), the default's row first, the others in the order they ran.
    let configs_in = |prefix: &str| -> Vec<String> {
        let mut v: Vec<String> = vec!["scale".into()];
        for r in by_dir
            .get(&format!("{prefix}circ_swap"))
            .into_iter()
            .flatten()
        {
            let c = config(r);
            if r.n == 20 && !v.contains(&c) {
                v.push(c);
            }
        }
        v
    };
    for (title, prefix, worlds) in [
        (
            "## Ablation of the current default (`scale` since `ef34ba7`): seeds 0–4, one attempt (success of the feasible trials (95 % Wilson interval) · median time in s · median ESS; times under varying load: some rows ran beside other benches, so compare successes, not times; the levers the default leaves out, last, without N = 50)",
            format!("{ABLATION_DWF_ITW}/"),
            &WORLDS_50[..],
        ),
        (
            "## Ablation of the default before `ef34ba7` (`scale` since `9cb8f5a` and `5d35030`): seeds 0–4, one attempt (success of the feasible trials (95 % Wilson interval) · median time in s · median ESS)",
            format!("{ABLATION_CURRENT}/"),
            &WORLDS[..],
        ),
        (
            "## Ablation of the `scale` profile before `6275bc9`: seeds 0–4, one attempt (success of the feasible trials (95 % Wilson interval) · median time in s · median ESS)",
            String::new(),
            &WORLDS[..],
        ),
    ] {
        write!(out, "{title}\n\n| `--dmbd` |").unwrap();
        for (_, _, head) in worlds {
            write!(out, " {head} |").unwrap();
        }
        out.push_str("\n|---|");
        out.push_str(&"---:|".repeat(worlds.len()));
        out.push('\n');
        for cfg in configs_in(&prefix) {
            write!(out, "| `{cfg}` |").unwrap();
            for &(d, n, _) in worlds {
                let c = cell(&pick(&format!("{prefix}{d}"), n, &cfg, 5));
                if c.feasible == 0 {
                    out.push_str(" – |");
                } else {
                    write!(
                        out,
                        " {}/{} ({}) · {} · ESS {} |",
                        c.ok,
                        c.feasible,
                        ci(&c),
                        secs(c.time),
                        c.ess.map_or("–".into(), |e| format!("{e:.1}"))
                    )
                    .unwrap();
                }
            }
            out.push('\n');
        }
        out.push('\n');
        sections.push((
            prefix == format!("{ABLATION_DWF_ITW}/"),
            std::mem::take(&mut out),
        ));
    }

    // Large teams: the current default's 50-robot swaps, then the older profiles' runs
    for (dir, title) in [
        (
            &large[1],
            "## Large teams under the current default (`scale` since `ef34ba7`) and the paper profile, one build, one attempt",
        ),
        (
            &large[0],
            "## Large teams, one attempt (`scale`: the profile before `6275bc9`)",
        ),
    ] {
        writeln!(
            out,
            "{title}\n\n\
             | world | N | profile | success | median time (s) | median colliding steps (robot–robot + robot–obstacle) | median worst goal distance (m) | median ESS |\n\
             |---|---:|---|---:|---:|---:|---:|---:|"
        )
        .unwrap();
        let mut keys: Vec<(String, usize, String)> = by_dir[dir]
            .iter()
            .map(|r| (r.family.clone(), r.n, config(r)))
            .collect();
        keys.sort();
        keys.dedup();
        for (fam, n, cfg) in keys {
            let trials: Vec<&TrialRecord> = by_dir[dir]
                .iter()
                .filter(|r| r.family == fam && r.n == n && config(r) == cfg)
                .collect();
            let c = cell(&trials);
            writeln!(
                out,
                "| {fam} | {n} | `{cfg}` | {} | {} | {} | {} | {} |",
                pct(&c),
                secs(c.time),
                c.collisions.map_or("–".into(), |v| format!("{v:.0}")),
                c.worst_goal.map_or("–".into(), |v| format!("{v:.2}")),
                c.ess.map_or("–".into(), |e| format!("{e:.1}"))
            )
            .unwrap();
        }
        out.push('\n');
        sections.push((dir == &large[1], std::mem::take(&mut out)));
    }
    // Candidates on top of the current default: every folder of `CANDIDATES_CURRENT`, each
    // (flag, world, N) against the default's trials of the same seeds, with the seeds
    // that flipped
    writeln!(
        out,
        "## Candidates on top of the current default (`scale` since `ef34ba7`), one attempt, against the default on the same seeds\n\n\
         | `--dmbd` | world | N | success | 95 % CI | median time (s) | the default on these seeds | gained seeds | lost seeds |\n\
         |---|---|---:|---:|---:|---:|---:|---|---|"
    )
    .unwrap();
    // the default's own trials, as loaded above (its acceptance worlds and large teams)
    let defaults: Vec<&TrialRecord> = [
        "rush_hour",
        "parking",
        "circ_swap",
        "rect_swap",
        "multi_floor",
        "large",
    ]
    .iter()
    .flat_map(|d| by_dir[&format!("{CURRENT}/{d}")].iter())
    .filter(|r| config(r) == "scale")
    .collect();
    let mut cand_dirs: Vec<PathBuf> = std::fs::read_dir(root.join(CANDIDATES_CURRENT))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    cand_dirs.sort();
    for dir in cand_dirs {
        let trials = load(&dir);
        let mut keys: Vec<(String, String, usize)> = trials
            .iter()
            .map(|r| (config(r), r.family.clone(), r.n))
            .collect();
        keys.sort();
        keys.dedup();
        for (cfg, fam, n) in keys {
            let these: Vec<&TrialRecord> = trials
                .iter()
                .filter(|r| config(r) == cfg && r.family == fam && r.n == n)
                .collect();
            let base: Vec<&TrialRecord> = defaults
                .iter()
                .copied()
                .filter(|d| d.family == fam && d.n == n && these.iter().any(|r| r.seed == d.seed))
                .collect();
            let ok = |r: &TrialRecord| r.success == Some(true) && r.infeasible.is_none();
            let flips = |gain: bool| -> String {
                let v: Vec<String> = these
                    .iter()
                    .filter(|r| {
                        base.iter()
                            .any(|d| d.seed == r.seed && ok(d) != ok(r) && ok(r) == gain)
                    })
                    .map(|r| r.seed.to_string())
                    .collect();
                if v.is_empty() {
                    "–".into()
                } else {
                    v.join(", ")
                }
            };
            let c = cell(&these);
            writeln!(
                out,
                "| `{cfg}` | {fam} | {n} | {} | {} | {} | {} | {} | {} |",
                pct(&c),
                ci(&c),
                secs(c.time),
                pct(&cell(&base)),
                flips(true),
                flips(false)
            )
            .unwrap();
        }
    }
    out.push('\n');
    sections.push((true, std::mem::take(&mut out)));

    // Small teams: the current default against the baseline, per N and pooled
    writeln!(
        out,
        "## Small teams (N ≤ 10) under the current default against the issue's baseline (`results/`: the paper profile), one attempt\n\n\
         | world | N | baseline (`results/`, paper profile) | current default | two-sided Fisher p |\n\
         |---|---:|---:|---:|---:|"
    )
    .unwrap();
    let results = root.parent().unwrap_or(&root).to_path_buf();
    for (fam, cur_dir, base_dir, ns) in SMALL {
        let cur = load(&root.join(cur_dir));
        let base = load(&results.join(base_dir));
        let mut pooled = [0u64; 4];
        for &n in ns {
            let c = cell(
                &cur.iter()
                    .filter(|r| r.n == n && config(r) == "scale")
                    .collect::<Vec<_>>(),
            );
            let b = cell(&base.iter().filter(|r| r.n == n).collect::<Vec<_>>());
            if c.feasible == 0 || b.feasible == 0 {
                continue;
            }
            for (t, v) in pooled.iter_mut().zip([b.ok, b.feasible, c.ok, c.feasible]) {
                *t += v;
            }
            writeln!(
                out,
                "| {fam} | {n} | {} | {} | {:.2} |",
                pct(&b),
                pct(&c),
                fisher_two_sided(b.ok, b.feasible, c.ok, c.feasible)
            )
            .unwrap();
        }
        if ns.len() > 1 && pooled[1] > 0 && pooled[3] > 0 {
            let [bo, bn, co, cn] = pooled;
            let share = |o: u64, n: u64| format!("{o}/{n} ({:.0} %)", 100.0 * o as f64 / n as f64);
            writeln!(
                out,
                "| {fam} | {}–{}, pooled | {} | {} | {:.2} |",
                ns[0],
                ns[ns.len() - 1],
                share(bo, bn),
                share(co, cn),
                fisher_two_sided(bo, bn, co, cn)
            )
            .unwrap();
        }
    }
    out.push('\n');
    sections.push((true, std::mem::take(&mut out)));
    for current in [true, false] {
        for (_, text) in sections.iter().filter(|(c, _)| *c == current) {
            out.push_str(text);
        }
    }

    // into results/scale.md between its markers (the prose around them is hand-written)
    let page = root.with_extension("md");
    let (begin, end) = ("<!-- tables: begin -->", "<!-- tables: end -->");
    let text = std::fs::read_to_string(&page).unwrap_or_default();
    let text = match (text.find(begin), text.find(end)) {
        (Some(a), Some(b)) if a < b => {
            format!("{}{begin}\n{out}{}", &text[..a], &text[b..])
        }
        _ => format!("{text}\n{begin}\n{out}{end}\n"),
    };
    std::fs::write(&page, text).unwrap();
    println!("{}", page.display());

    // Plots: N sweep plus the large teams, the two profiles as two series, both from the
    // current default's folders (`run.sh sweep_dwf_itw sweep_paper`: one build, one machine).
    for fam in ["circ_swap", "rect_swap"] {
        let series = by_dir[format!("{CURRENT}/sweep_{fam}").as_str()]
            .iter()
            .chain(by_dir[format!("{CURRENT}/{fam}").as_str()].iter())
            .chain(by_dir[large[1].as_str()].iter())
            .filter(|r| r.family == fam && matches!(config(r).as_str(), "scale" | PAPER));
        let mut records: Vec<TrialRecord> = series.cloned().collect();
        for r in &mut records {
            if r.overrides.dmbd.is_some() {
                r.planner = "dmbd (paper)".into();
            }
            r.overrides = Default::default();
        }
        let rows = stats::summarise(&records);
        let refs: Vec<&SummaryRow> = rows.iter().collect();
        let sub = "dmbd = the shipped scale profile (since ef34ba7), dmbd (paper) = --dmbd \"(profile: paper)\"; \
                   one attempt, one build, 2-core machine";
        let files = [
            (
                "success",
                plot::success_svg(&format!("{fam}: success rate vs N"), sub, &refs),
            ),
            (
                "time",
                plot::time_svg(&format!("{fam}: planning time vs N"), sub, &refs),
            ),
        ];
        for (name, svg) in files {
            let p = root.join(format!("{fam}_{name}.svg"));
            std::fs::write(&p, svg).unwrap();
            println!("{}", p.display());
        }
        // time per robot: the same rows with every time divided by N
        let per: Vec<SummaryRow> = rows
            .iter()
            .map(|r| {
                let k = r.n as f64;
                SummaryRow {
                    time_median_s: r.time_median_s.map(|t| t / k),
                    time_min_s: r.time_min_s.map(|t| t / k),
                    time_max_s: r.time_max_s.map(|t| t / k),
                    ..r.clone()
                }
            })
            .collect();
        let refs: Vec<&SummaryRow> = per.iter().collect();
        let svg = plot::time_svg(&format!("{fam}: planning time / N vs N"), sub, &refs);
        let p = root.join(format!("{fam}_time_per_robot.svg"));
        std::fs::write(&p, svg).unwrap();
        println!("{}", p.display());
    }
}
