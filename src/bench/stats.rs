//! Summaries of `trials.jsonl`: per family × N × planner (× override set) counts, the
//! success rate with its 95 % Wilson interval, planning-time and memory statistics, and
//! the CSV / Markdown writers (including the paper's Table I for parking and rush hour).

use std::collections::BTreeMap;
use std::fmt::Write;

use super::store::{Status, TrialRecord};
use super::target::OverrideSet;
use crate::planner::PlannerKind;

/// z of a two-sided 95 % interval.
pub const Z95: f64 = 1.96;

/// The Wilson score interval of `successes` out of `n` trials at `z` (`None` for n = 0):
/// `(p̂ + z²/2n ± z·√(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n)`, clamped to [0, 1].
pub fn wilson(successes: u64, n: u64, z: f64) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let p = successes as f64 / nf;
    let z2 = z * z;
    let denom = 1.0 + z2 / nf;
    let centre = (p + z2 / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt() / denom;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

/// The median (mean of the two middle values for an even count); `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// One configuration's statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    /// Family (or single world) name.
    pub family: String,
    /// World name.
    pub world: String,
    /// Team size.
    pub n: usize,
    /// Planner.
    pub planner: String,
    /// Overrides.
    pub overrides: OverrideSet,
    /// Lines in `trials.jsonl`.
    pub trials: u64,
    /// Trials that ran (ok or error).
    pub run: u64,
    /// Trials skipped.
    pub skipped: u64,
    /// Trials that ended in an error (counted as failures).
    pub errors: u64,
    /// Trials that ran from initial conditions that already collide (not counted in the
    /// success rate).
    pub infeasible: u64,
    /// Successful plans.
    pub successes: u64,
    /// successes / (run − infeasible).
    pub success_rate: Option<f64>,
    /// 95 % Wilson interval of the success rate.
    pub ci: Option<(f64, f64)>,
    /// Planning time over the trials that ran to a plan (s): median, min, max.
    pub time_median_s: Option<f64>,
    /// Minimum planning time (s).
    pub time_min_s: Option<f64>,
    /// Maximum planning time (s).
    pub time_max_s: Option<f64>,
    /// Median peak RSS of the process (MB): drivers and thread pools included.
    pub peak_rss_median_mb: Option<f64>,
    /// Median of the planner's own peak heap (MB; [`crate::memory::heap_peak_mb`]).
    pub planner_heap_median_mb: Option<f64>,
    /// Median over the trials of their median effective sample size (DMBD).
    pub ess_median: Option<f64>,
    /// Distinct skip / error reasons with their counts (`3 skipped: over memory budget …`).
    pub notes: Vec<String>,
}

fn planner_rank(name: &str) -> usize {
    PlannerKind::ALL
        .iter()
        .position(|p| p.name() == name)
        .unwrap_or(PlannerKind::ALL.len())
}

/// Group records by (family, override set, N, planner), in that order (planners in the
/// order of [`PlannerKind::ALL`]).
pub fn summarise(records: &[TrialRecord]) -> Vec<SummaryRow> {
    type Key = (String, OverrideSet, usize, usize, String);
    let mut groups: BTreeMap<Key, Vec<&TrialRecord>> = BTreeMap::new();
    for r in records {
        let key = (
            r.family.clone(),
            r.overrides.clone(),
            r.n,
            planner_rank(&r.planner),
            r.planner.clone(),
        );
        groups.entry(key).or_default().push(r);
    }
    groups
        .into_values()
        .map(|rs| {
            let first = rs[0];
            let count = |s: Status| rs.iter().filter(|r| r.status == s).count() as u64;
            let ok = count(Status::Ok);
            let errors = count(Status::Error);
            let infeasible = rs
                .iter()
                .filter(|r| r.status == Status::Ok && r.infeasible.is_some())
                .count() as u64;
            let run = ok + errors;
            let feasible = run - infeasible;
            let successes = rs
                .iter()
                .filter(|r| {
                    r.status == Status::Ok && r.success == Some(true) && r.infeasible.is_none()
                })
                .count() as u64;
            let ess: Vec<f64> = rs
                .iter()
                .filter_map(|r| r.ess_median.map(f64::from))
                .collect();
            let times: Vec<f64> = rs
                .iter()
                .filter(|r| r.status == Status::Ok)
                .filter_map(|r| r.planning_time_s)
                .collect();
            let mems: Vec<f64> = rs
                .iter()
                .filter(|r| r.status == Status::Ok)
                .filter_map(|r| r.peak_rss_mb)
                .collect();
            let heaps: Vec<f64> = rs
                .iter()
                .filter(|r| r.status == Status::Ok)
                .filter_map(|r| r.planner_heap_mb)
                .collect();
            // Distinct reasons with their counts, in first-seen order.
            let mut reasons: Vec<(String, u64)> = Vec::new();
            for r in &rs {
                let reason = match r.status {
                    Status::Skipped => Some(format!(
                        "skipped: {}",
                        r.skipped.as_deref().unwrap_or("no reason recorded")
                    )),
                    Status::Error => Some(format!(
                        "error: {}",
                        r.error.as_deref().unwrap_or("no message recorded")
                    )),
                    Status::Ok => None,
                };
                if let Some(reason) = reason {
                    match reasons.iter_mut().find(|(x, _)| *x == reason) {
                        Some((_, c)) => *c += 1,
                        None => reasons.push((reason, 1)),
                    }
                }
            }
            let mut notes: Vec<String> = reasons
                .into_iter()
                .map(|(reason, c)| format!("{c} {reason}"))
                .collect();
            if infeasible > 0 {
                notes.push(format!(
                    "{infeasible} infeasible start{} (contact at t = 0; not counted)",
                    if infeasible == 1 { "" } else { "s" }
                ));
            }
            SummaryRow {
                family: first.family.clone(),
                world: first.world.clone(),
                n: first.n,
                planner: first.planner.clone(),
                overrides: first.overrides.clone(),
                trials: rs.len() as u64,
                run,
                skipped: count(Status::Skipped),
                errors,
                infeasible,
                successes,
                success_rate: (feasible > 0).then(|| successes as f64 / feasible as f64),
                ci: wilson(successes, feasible, Z95),
                time_median_s: median(&times),
                time_min_s: times.iter().copied().reduce(f64::min),
                time_max_s: times.iter().copied().reduce(f64::max),
                peak_rss_median_mb: median(&mems),
                planner_heap_median_mb: median(&heaps),
                ess_median: median(&ess),
                notes,
            }
        })
        .collect()
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_default()
}

/// `v` to `digits` significant digits in plain notation (`0.01075`, `12.35`, `1235`; whole
/// numbers keep every digit): timings vary by more than that from run to run.
fn significant(v: Option<f64>, digits: i32) -> String {
    v.map(|x| {
        if x == 0.0 || !x.is_finite() {
            return x.to_string();
        }
        let magnitude = x.abs().log10().floor() as i32;
        let decimals = (digits - 1 - magnitude).max(0) as usize;
        format!("{x:.decimals$}")
    })
    .unwrap_or_default()
}

fn opt_usize(v: Option<usize>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `summary.csv`: one row per configuration; empty cells where a value does not exist.
/// Rates have four decimals, times four significant digits, memory and sample sizes one
/// decimal.
pub fn csv(rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "family,world,n,planner,samples,steps,horizon,samples_central,attempts,dmbd,trials,run,skipped,\
         errors,infeasible,successes,success_rate,ci95_low,ci95_high,time_median_s,time_min_s,\
         time_max_s,peak_rss_median_mb,planner_heap_median_mb,ess_median,notes\n",
    );
    for r in rows {
        let o = &r.overrides;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&r.family),
            csv_field(&r.world),
            r.n,
            csv_field(&r.planner),
            opt_usize(o.samples),
            opt_usize(o.steps),
            opt_usize(o.horizon),
            opt_usize(o.samples_central),
            opt_usize(o.attempts),
            csv_field(o.dmbd.as_deref().unwrap_or("")),
            r.trials,
            r.run,
            r.skipped,
            r.errors,
            r.infeasible,
            r.successes,
            opt(r.success_rate, 4),
            opt(r.ci.map(|c| c.0), 4),
            opt(r.ci.map(|c| c.1), 4),
            significant(r.time_median_s, 4),
            significant(r.time_min_s, 4),
            significant(r.time_max_s, 4),
            opt(r.peak_rss_median_mb, 1),
            opt(r.planner_heap_median_mb, 2),
            opt(r.ess_median, 1),
            csv_field(&r.notes.join("; ")),
        );
    }
    s
}

/// Seconds with three significant digits (`0.0123`, `1.23`, `123`).
pub fn fmt_seconds(s: f64) -> String {
    if s >= 100.0 {
        format!("{s:.0}")
    } else if s >= 10.0 {
        format!("{s:.1}")
    } else if s >= 1.0 {
        format!("{s:.2}")
    } else {
        let digits = (2 - s.max(1e-9).log10().floor() as i32).clamp(3, 9) as usize;
        format!("{s:.digits$}")
    }
}

fn md_seconds(v: Option<f64>) -> String {
    v.map(fmt_seconds).unwrap_or_else(|| "—".into())
}

fn md_success(r: &SummaryRow) -> (String, String) {
    match (r.success_rate, r.ci) {
        (Some(p), Some((lo, hi))) => (
            format!(
                "{}/{} ({:.0} %)",
                r.successes,
                r.run - r.infeasible,
                100.0 * p
            ),
            format!("{:.0}–{:.0} %", 100.0 * lo, 100.0 * hi),
        ),
        _ => ("—".into(), "—".into()),
    }
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// What the Markdown summary says about the run that wrote it.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// The command line, quoted for a shell.
    pub command: String,
    /// `2 cores · release build · backend cpu · 2 threads`.
    pub machine: String,
}

/// The worlds of the paper's Table I.
pub const TABLE_I_WORLDS: [&str; 2] = ["parking", "rush_hour"];

/// `summary.md`: the run, then per family and override set a table of every N × planner,
/// then Table I (parking, rush hour) when those worlds have trials.
pub fn markdown(rows: &[SummaryRow], info: &RunInfo) -> String {
    let mut s = String::from("# dmbd bench summary\n\n");
    let _ = writeln!(s, "- command: `{}`", info.command);
    let _ = writeln!(s, "- machine: {}", info.machine);
    let total: u64 = rows.iter().map(|r| r.trials).sum();
    let _ = writeln!(
        s,
        "- trials: {total} lines in `trials.jsonl`; success rates are over the trials that ran \
         from a feasible start (95 % Wilson interval, z = 1.96); times are planning wall-clock seconds of the \
         trials that ran; peak RSS is the whole process's during a trial (drivers and thread \
         pools included), planner heap the planner's own peak heap (compare planners by it)"
    );
    let mut sections: Vec<(&str, OverrideSet)> = Vec::new();
    for r in rows {
        if !sections.contains(&(r.family.as_str(), r.overrides.clone())) {
            sections.push((r.family.as_str(), r.overrides.clone()));
        }
    }
    for (family, ov) in sections {
        let _ = writeln!(s, "\n## {family} (overrides: {})\n", ov.describe());
        s.push_str(
            "| N | planner | trials | success | 95 % CI | median time (s) | min (s) | max (s) | \
             median peak RSS (MB) | median planner heap (MB) | notes |\n",
        );
        s.push_str("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|\n");
        for r in rows
            .iter()
            .filter(|r| r.family == family && r.overrides == ov)
        {
            let (succ, ci) = md_success(r);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.n,
                r.planner,
                r.trials,
                succ,
                ci,
                md_seconds(r.time_median_s),
                md_seconds(r.time_min_s),
                md_seconds(r.time_max_s),
                r.peak_rss_median_mb
                    .map(|m| format!("{m:.0}"))
                    .unwrap_or_else(|| "—".into()),
                r.planner_heap_median_mb
                    .map(|m| format!("{m:.1}"))
                    .unwrap_or_else(|| "—".into()),
                md_cell(&r.notes.join("; ")),
            );
        }
    }
    let table_i: Vec<&SummaryRow> = rows
        .iter()
        .filter(|r| TABLE_I_WORLDS.contains(&r.family.as_str()))
        .collect();
    if !table_i.is_empty() {
        s.push_str("\n## Table I: parking and rush hour\n\n");
        s.push_str(
            "| world | overrides | planner | trials | success (%) | median time (s) | notes |\n",
        );
        s.push_str("|---|---|---|---:|---:|---:|---|\n");
        for r in table_i {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} |",
                r.family,
                r.overrides.describe(),
                r.planner,
                r.run,
                r.success_rate
                    .map(|p| format!("{:.0}", 100.0 * p))
                    .unwrap_or_else(|| "—".into()),
                md_seconds(r.time_median_s),
                md_cell(&r.notes.join("; ")),
            );
        }
        s.push_str(
            "\nPaper (DMBD, 50 trials, RTX 3080 Ti, JAX): parking 92 % in 0.52 s, rush hour 92 % \
             in 0.39 s.\n",
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_known_values() {
        // 8 of 10 at z = 1.96: (0.4902, 0.9433) (e.g. statsmodels proportion_confint).
        let (lo, hi) = wilson(8, 10, Z95).unwrap();
        assert!(
            (lo - 0.4902).abs() < 1e-4 && (hi - 0.9433).abs() < 1e-4,
            "{lo} {hi}"
        );
        // All successes: the upper end is exactly 1, the lower end n/(n + z²).
        let (lo, hi) = wilson(50, 50, Z95).unwrap();
        assert!((lo - 50.0 / (50.0 + Z95 * Z95)).abs() < 1e-12 && hi == 1.0);
        // No successes mirrors it.
        let (lo, hi) = wilson(0, 50, Z95).unwrap();
        assert!(lo == 0.0 && (hi - Z95 * Z95 / (50.0 + Z95 * Z95)).abs() < 1e-12);
        // 46 of 50 (the paper's 92 %): (0.8116, 0.9685).
        let (lo, hi) = wilson(46, 50, Z95).unwrap();
        assert!(
            (lo - 0.8116).abs() < 1e-4 && (hi - 0.9685).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, Z95), None);
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn csv_times_keep_four_significant_digits_in_order() {
        assert_eq!(significant(Some(0.010749660000000001), 4), "0.01075");
        assert_eq!(significant(Some(0.025088361), 4), "0.02509");
        assert_eq!(significant(Some(4.81234), 4), "4.812");
        assert_eq!(significant(Some(1234.56), 4), "1235");
        assert_eq!(significant(Some(98765.4), 4), "98765");
        assert_eq!(significant(Some(0.0), 4), "0");
        assert_eq!(significant(None, 4), "");
        // rounding keeps min ≤ median ≤ max, across a decade too
        let v = [0.0099996, 0.0100001, 0.0123449, 0.0123451];
        let r: Vec<f64> = v
            .iter()
            .map(|x| significant(Some(*x), 4).parse().unwrap())
            .collect();
        assert!(r.windows(2).all(|w| w[0] <= w[1]), "{r:?}");
    }

    #[test]
    fn seconds_keep_three_significant_digits() {
        assert_eq!(fmt_seconds(0.012345), "0.0123");
        assert_eq!(fmt_seconds(0.5), "0.500");
        assert_eq!(fmt_seconds(1.234), "1.23");
        assert_eq!(fmt_seconds(123.4), "123");
    }
}
