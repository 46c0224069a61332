//! `trials.jsonl`: one JSON line per finished trial, appended and synced as each trial
//! completes, read back on restart (a last line cut short by a kill is dropped).

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::BenchError;
use super::target::OverrideSet;
use crate::math::Real;

/// How a trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The planner ran and the plan was validated (`success` says whether it passed).
    Ok,
    /// Not run: over the memory budget, or the planner does not apply (`skipped` says why).
    Skipped,
    /// The world could not be drawn for this seed or the planner panicked (`error`).
    Error,
}

/// Collision counts of a validated plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CollisionCounts {
    /// (unordered robot pair, step) occurrences.
    pub robot_robot: usize,
    /// (robot, obstacle, step) occurrences.
    pub robot_obstacle: usize,
}

/// One line of `trials.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Family name (or the single world's name).
    pub family: String,
    /// World name (`circ_swap_4`).
    pub world: String,
    /// Team size N.
    pub n: usize,
    /// Planner (`dmbd`, `mbd`, …).
    pub planner: String,
    /// Seed of the initial conditions and of the planner.
    pub seed: u64,
    /// Overrides in force.
    pub overrides: OverrideSet,
    /// How the trial ended.
    pub status: Status,
    /// Why it was skipped.
    #[serde(default)]
    pub skipped: Option<String>,
    /// What went wrong.
    #[serde(default)]
    pub error: Option<String>,
    /// The plan passed validation.
    #[serde(default)]
    pub success: Option<bool>,
    /// Wall clock of the planner (s).
    #[serde(default)]
    pub planning_time_s: Option<f64>,
    /// Peak resident memory of the process during the trial (MB; null without `/proc`).
    #[serde(default)]
    pub peak_rss_mb: Option<f64>,
    /// The planner's own peak heap (MB; the report's `planner_heap_mb`; absent in lines
    /// written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner_heap_mb: Option<f64>,
    /// The estimate checked against `--budget-mb` (MB).
    #[serde(default)]
    pub estimated_mb: Option<f64>,
    /// Per robot: best candidate cost at the last step.
    #[serde(default)]
    pub final_cost: Option<Vec<Real>>,
    /// Collision counts.
    #[serde(default)]
    pub collisions: Option<CollisionCounts>,
    /// Per robot: final planar goal distance (null: no goal).
    #[serde(default)]
    pub goal_distance: Option<Vec<Option<Real>>>,
    /// Horizon T that ran.
    #[serde(default)]
    pub horizon: Option<usize>,
    /// Denoising iterations that ran.
    #[serde(default)]
    pub denoising_steps: Option<usize>,
    /// Worker threads.
    #[serde(default)]
    pub threads: Option<usize>,
    /// Backend.
    #[serde(default)]
    pub backend: Option<String>,
    /// Planning attempts made (absent in lines written before attempts existed: 1).
    #[serde(default)]
    pub attempts: Option<usize>,
    /// Contacts the initial conditions already have at t = 0 (the report's
    /// `infeasible_start`, joined): the trial counts as infeasible, not as a failure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub infeasible: Option<String>,
    /// DMBD: median effective sample size of the softmax weights (the report's
    /// `ess_median`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ess_median: Option<Real>,
    /// The line this record was read from: written back verbatim, so rewriting a resumed
    /// file keeps finished trials byte for byte (serde_json's default float parsing is
    /// not exactly round-trip, so re-serialising could change a last digit).
    #[serde(skip)]
    pub raw: Option<String>,
}

/// What identifies a trial on resume.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TrialKey {
    /// World name.
    pub world: String,
    /// Team size.
    pub n: usize,
    /// Planner.
    pub planner: String,
    /// Seed.
    pub seed: u64,
    /// Overrides.
    pub overrides: OverrideSet,
}

impl TrialRecord {
    /// The record's identity.
    pub fn key(&self) -> TrialKey {
        TrialKey {
            world: self.world.clone(),
            n: self.n,
            planner: self.planner.clone(),
            seed: self.seed,
            overrides: self.overrides.clone(),
        }
    }

    /// One JSON line (no newline): the line it was read from, if any.
    pub fn to_line(&self) -> String {
        match &self.raw {
            Some(line) => line.clone(),
            None => serde_json::to_string(self).expect("trial records always serialise"),
        }
    }
}

/// What [`load`] found.
#[derive(Debug, Default)]
pub struct Loaded {
    /// Records in file order, duplicates of a key dropped (the first kept).
    pub records: Vec<TrialRecord>,
    /// A last line that did not parse (cut short by a kill) was dropped.
    pub dropped_partial: bool,
    /// Duplicate lines dropped.
    pub dropped_duplicates: usize,
    /// The file needs rewriting (something dropped, or no final newline).
    pub dirty: bool,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Read `path` (missing: empty). A last line that does not parse is taken for a write cut
/// short and dropped; any other unreadable line is an error naming its line number.
pub fn load(path: &Path) -> Result<Loaded, BenchError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Loaded::default()),
        Err(e) => return Err(io(path)(e)),
    };
    let mut out = Loaded {
        dirty: !text.is_empty() && !text.ends_with('\n'),
        ..Loaded::default()
    };
    let lines: Vec<&str> = text.lines().collect();
    let last = lines.iter().rposition(|l| !l.trim().is_empty());
    let mut seen = HashSet::new();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            out.dirty = true;
            continue;
        }
        match serde_json::from_str::<TrialRecord>(line) {
            Ok(mut r) => {
                r.raw = Some(line.trim_end().to_string());
                if seen.insert(r.key()) {
                    out.records.push(r);
                } else {
                    out.dropped_duplicates += 1;
                    out.dirty = true;
                }
            }
            Err(_) if Some(i) == last => {
                out.dropped_partial = true;
                out.dirty = true;
            }
            Err(e) => {
                return Err(BenchError::Record {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: format!("not a trial record ({e}); fix or delete the line"),
                });
            }
        }
    }
    Ok(out)
}

/// Replace `path` with `records`, atomically (temporary file, sync, rename).
pub fn rewrite(path: &Path, records: &[TrialRecord]) -> Result<(), BenchError> {
    let tmp: PathBuf = path.with_extension("jsonl.tmp");
    let mut text = String::new();
    for r in records {
        text.push_str(&r.to_line());
        text.push('\n');
    }
    {
        let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(text.as_bytes()).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Appends records, each flushed and synced to disk before [`Appender::append`] returns,
/// so a kill at any moment loses at most the trial that was running.
pub struct Appender {
    file: std::fs::File,
    path: PathBuf,
}

impl Appender {
    /// Open `path` for appending (created when missing).
    pub fn open(path: &Path) -> Result<Appender, BenchError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io(path))?;
        Ok(Appender {
            file,
            path: path.to_path_buf(),
        })
    }

    /// Write one line and sync it.
    pub fn append(&mut self, r: &TrialRecord) -> Result<(), BenchError> {
        let mut line = r.to_line();
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .and_then(|_| self.file.sync_data())
            .map_err(io(&self.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seed: u64) -> TrialRecord {
        TrialRecord {
            family: "circ_swap".into(),
            world: "circ_swap_2".into(),
            n: 2,
            planner: "dmbd".into(),
            seed,
            overrides: OverrideSet::default(),
            status: Status::Ok,
            skipped: None,
            error: None,
            success: Some(true),
            planning_time_s: Some(0.5),
            peak_rss_mb: None,
            planner_heap_mb: None,
            estimated_mb: Some(51.0),
            final_cost: Some(vec![1.0, 2.0]),
            collisions: Some(CollisionCounts {
                robot_robot: 0,
                robot_obstacle: 0,
            }),
            goal_distance: Some(vec![Some(0.1), None]),
            horizon: Some(200),
            denoising_steps: Some(149),
            threads: Some(2),
            backend: Some("cpu".into()),
            attempts: Some(1),
            infeasible: None,
            ess_median: None,
            raw: None,
        }
    }

    #[test]
    fn a_cut_last_line_is_dropped_and_a_bad_middle_line_is_an_error() {
        let dir = std::env::temp_dir().join(format!("dmbd-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("trials.jsonl");
        let full = format!("{}\n{}\n", record(0).to_line(), record(1).to_line());
        let cut = &record(2).to_line()[..40];
        std::fs::write(&p, format!("{full}{cut}")).unwrap();
        let l = load(&p).unwrap();
        let plain: Vec<TrialRecord> = l
            .records
            .iter()
            .cloned()
            .map(|mut r| {
                r.raw = None;
                r
            })
            .collect();
        // each kept record remembers its line verbatim
        assert_eq!(l.records[1].raw, Some(record(1).to_line()));
        assert_eq!(plain, vec![record(0), record(1)]);
        assert!(l.dropped_partial && l.dirty);
        rewrite(&p, &l.records).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), full);

        std::fs::write(&p, format!("{cut}\n{full}")).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains(":1:"), "{e}");

        std::fs::write(&p, format!("{full}{}\n", record(0).to_line())).unwrap();
        let l = load(&p).unwrap();
        assert_eq!((l.records.len(), l.dropped_duplicates), (2, 1));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
