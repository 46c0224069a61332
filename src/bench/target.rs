//! What a sweep runs on: a world family swept over the team size N, or one fixed world;
//! the `--n` syntax; and loading the scenario of one (N, seed) with the overrides.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::BenchError;
use crate::world::{self, Overrides, Scenario, WorldFile, families};

/// A world family of the paper, generated for any team size by [`families`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Circle swap, disc robots (any N ≥ 2).
    CircSwap,
    /// Rectangle swap, bicycle cars (any N ≥ 2).
    RectSwap,
    /// Heterogeneous two-floor coverage (even N ≥ 2: half the team takes elevators).
    MultiFloor,
}

impl Family {
    /// All families.
    pub const ALL: [Family; 3] = [Family::CircSwap, Family::RectSwap, Family::MultiFloor];

    /// The family's name (file prefix in `worlds/`).
    pub fn name(self) -> &'static str {
        match self {
            Family::CircSwap => "circ_swap",
            Family::RectSwap => "rect_swap",
            Family::MultiFloor => "multi_floor",
        }
    }

    /// The team sizes of the shipped files (the paper's grid).
    pub fn default_ns(self) -> Vec<usize> {
        match self {
            Family::CircSwap | Family::RectSwap => (2..=20).step_by(2).collect(),
            Family::MultiFloor => (2..=10).step_by(2).collect(),
        }
    }

    /// Whether the family is defined for `n` robots.
    pub fn check_n(self, n: usize) -> Result<(), String> {
        match self {
            Family::CircSwap | Family::RectSwap if n < 2 => {
                Err(format!("{} needs N ≥ 2, got {n}", self.name()))
            }
            Family::MultiFloor if n < 2 || !n.is_multiple_of(2) => Err(format!(
                "multi_floor needs an even N ≥ 2 (half the team takes elevators), got {n}"
            )),
            _ => Ok(()),
        }
    }

    fn generate(self, n: usize) -> WorldFile {
        match self {
            Family::CircSwap => families::circ_swap(n),
            Family::RectSwap => families::rect_swap(n),
            Family::MultiFloor => families::multi_floor(n),
        }
    }
}

/// The overrides a sweep applies to every world, recorded in every trial line and part of
/// a trial's identity on resume.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct OverrideSet {
    /// Samples per robot (DMBD's S_k).
    pub samples: Option<usize>,
    /// Schedule length M.
    pub steps: Option<usize>,
    /// Horizon T.
    pub horizon: Option<usize>,
    /// Joint samples S_c of the centralised baselines.
    pub samples_central: Option<usize>,
    /// Planning attempts (random restarts on failed validation) instead of the world's.
    #[serde(default)]
    pub attempts: Option<usize>,
    /// DMBD settings over the worlds' `dmbd` blocks (the `--dmbd` flag, as canonical RON
    /// text: [`crate::settings::canonical`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dmbd: Option<String>,
    /// The worlds' `arrive` option removed (`--no-arrive`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub no_arrive: bool,
}

impl OverrideSet {
    /// The world-loading part.
    pub fn world(&self) -> Overrides {
        Overrides {
            samples: self.samples,
            steps: self.steps,
            horizon: self.horizon,
            dmbd: self
                .dmbd
                .as_deref()
                .and_then(|t| crate::settings::parse_flag(t).ok()),
            no_arrive: self.no_arrive,
        }
    }

    /// Whether nothing is overridden.
    pub fn is_empty(&self) -> bool {
        *self == OverrideSet::default()
    }

    /// `samples = 8, steps = 3`, or `none`.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        for (k, v) in [
            ("samples", self.samples),
            ("steps", self.steps),
            ("horizon", self.horizon),
            ("samples_central", self.samples_central),
            ("attempts", self.attempts),
        ] {
            if let Some(v) = v {
                parts.push(format!("{k} = {v}"));
            }
        }
        if let Some(d) = &self.dmbd {
            parts.push(format!("dmbd = {d}"));
        }
        if self.no_arrive {
            parts.push("no arrive".into());
        }
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// What a sweep runs on.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// A family, swept over N.
    Family(Family),
    /// One world file (e.g. `parking`, `rush_hour`): N is its team size.
    Single {
        /// Name in records (the file stem).
        name: String,
        /// The world file.
        path: PathBuf,
    },
}

impl Target {
    /// A family name (`circ_swap`, `rect_swap`, `multi_floor`), else a world resolved by
    /// [`world::resolve`] (a name in `worlds/` such as `parking`, or a path).
    pub fn parse(arg: &str) -> Result<Target, BenchError> {
        if let Some(f) = Family::ALL.iter().find(|f| f.name() == arg) {
            return Ok(Target::Family(*f));
        }
        let path = world::resolve(arg);
        if path.is_file() {
            let name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| arg.to_string());
            return Ok(Target::Single { name, path });
        }
        Err(BenchError::Input(format!(
            "unknown world family or world `{arg}`: expected one of circ_swap, rect_swap, \
             multi_floor (swept over N), or a world such as parking, rush_hour"
        )))
    }

    /// Name of the family (or of the single world) in records.
    pub fn name(&self) -> &str {
        match self {
            Target::Family(f) => f.name(),
            Target::Single { name, .. } => name,
        }
    }

    /// The team sizes to run: `spec` parsed (see [`parse_ns`]) and checked, or the
    /// family's shipped sizes. A single world has one N, its team size; `--n` may only
    /// repeat it.
    pub fn team_sizes(
        &self,
        spec: Option<&str>,
        overrides: &OverrideSet,
    ) -> Result<Vec<usize>, BenchError> {
        let ns = match spec {
            Some(s) => parse_ns(s).map_err(BenchError::Input)?,
            None => match self {
                Target::Family(f) => f.default_ns(),
                Target::Single { .. } => Vec::new(),
            },
        };
        match self {
            Target::Family(f) => {
                for &n in &ns {
                    f.check_n(n).map_err(BenchError::Input)?;
                }
                Ok(ns)
            }
            Target::Single { name, path } => {
                let team = world::load(path, 0, &overrides.world())?.robots.len();
                if ns.iter().any(|&n| n != team) {
                    return Err(BenchError::Input(format!(
                        "{name} is a single world with a team of {team} robots; drop --n \
                         (or pass --n {team})"
                    )));
                }
                Ok(vec![team])
            }
        }
    }

    /// The scenario with `n` robots and the initial conditions of `seed`, overrides applied.
    pub fn load(
        &self,
        n: usize,
        seed: u64,
        overrides: &OverrideSet,
    ) -> Result<Scenario, BenchError> {
        let mut sc = match self {
            Target::Single { path, .. } => world::load(path, seed, &overrides.world())?,
            Target::Family(f) => {
                let shipped = world::resolve(&format!("{}_{n}.ron", f.name()));
                if shipped.is_file() {
                    world::load(&shipped, seed, &overrides.world())?
                } else {
                    let mut w = f.generate(n);
                    apply(&mut w, &overrides.world());
                    let label = format!("<generated {}_{n}>", f.name());
                    world::build(w, Path::new(&label), seed)?
                }
            }
        };
        if let Some(k) = overrides.attempts {
            sc.attempts = k.max(1);
        }
        if let Some(s) = overrides.samples_central {
            // Worlds without a centralised section keep none: the baselines will report
            // themselves not applicable, which the sweep records.
            if sc.centralised.is_some() {
                sc.set_samples_central(s)?;
            }
        }
        Ok(sc)
    }
}

/// The overrides of [`world::load`], for a generated world.
fn apply(w: &mut WorldFile, o: &Overrides) {
    if let Some(s) = o.samples {
        for r in &mut w.robots {
            r.samples = s;
        }
    }
    if let Some(m) = o.steps {
        w.diffusion.steps = m;
    }
    if let Some(t) = o.horizon {
        w.horizon = t;
    }
}

/// Parse `--n`: a comma-separated list of team sizes and ranges. `A..B` is A, A + 2, …,
/// up to B (every second N, the paper's grid); `A..B:S` steps by S (`2..20:1` is every N).
/// Duplicates are dropped, the order is kept.
pub fn parse_ns(spec: &str) -> Result<Vec<usize>, String> {
    let bad = |why: &str| {
        format!("bad --n `{spec}`: {why} (expected e.g. `2,4,8`, `2..20` or `2..20:1`)")
    };
    let int = |s: &str| -> Result<usize, String> {
        s.trim()
            .parse::<usize>()
            .map_err(|_| bad(&format!("`{}` is not a team size", s.trim())))
    };
    let mut out: Vec<usize> = Vec::new();
    for item in spec.split(',') {
        let item = item.trim();
        if item.is_empty() {
            return Err(bad("empty entry"));
        }
        let values: Vec<usize> = match item.split_once("..") {
            None => vec![int(item)?],
            Some((a, rest)) => {
                let (b, step) = match rest.split_once(':') {
                    Some((b, s)) => (b, int(s)?),
                    None => (rest, 2),
                };
                let (a, b) = (int(a)?, int(b.trim_start_matches('='))?);
                if step == 0 {
                    return Err(bad("the step must be ≥ 1"));
                }
                if a > b {
                    return Err(bad(&format!("empty range {a}..{b}")));
                }
                (a..=b).step_by(step).collect()
            }
        };
        for v in values {
            if !out.contains(&v) {
                out.push(v);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_lists_and_ranges_parse() {
        assert_eq!(parse_ns("2,4,8").unwrap(), vec![2, 4, 8]);
        assert_eq!(parse_ns("2..10").unwrap(), vec![2, 4, 6, 8, 10]);
        assert_eq!(parse_ns("2..5:1").unwrap(), vec![2, 3, 4, 5]);
        assert_eq!(parse_ns("2..=6").unwrap(), vec![2, 4, 6]);
        assert_eq!(parse_ns("4, 2..4").unwrap(), vec![4, 2]);
        for bad in ["2..", "..4", "", "2,,4", "x", "4..2", "2..8:0", "-2"] {
            assert!(parse_ns(bad).is_err(), "{bad:?} should not parse");
        }
    }

    #[test]
    fn families_check_their_team_sizes() {
        assert!(Family::CircSwap.check_n(2).is_ok());
        assert!(Family::CircSwap.check_n(1).is_err());
        assert!(Family::MultiFloor.check_n(3).is_err());
        assert!(Family::MultiFloor.check_n(12).is_ok());
    }
}
