//! Command-line overrides of a world file (`--samples`, `--steps`, `--horizon`, `--dmbd`,
//! `--no-arrive`): what they change in the parsed file before [`super::build`] validates it,
//! and which error paths then name a value the command line set rather than the file.

use super::WorldFile;

/// Command-line overrides applied before validation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Samples per robot.
    pub samples: Option<usize>,
    /// Schedule length M.
    pub steps: Option<usize>,
    /// Horizon T.
    pub horizon: Option<usize>,
    /// DMBD settings applied over the world's `dmbd` block (the `--dmbd` flag).
    pub dmbd: Option<crate::settings::DmbdFile>,
    /// Remove the world's `arrive` option (`--no-arrive`): the task without the stop, e.g.
    /// the paper's parking.
    pub no_arrive: bool,
}

/// Apply command-line overrides to a parsed world (before [`super::build`] validates it).
pub fn apply_overrides(world: &mut WorldFile, overrides: &Overrides) {
    if let Some(s) = overrides.samples {
        for r in &mut world.robots {
            r.samples = s;
        }
    }
    if let Some(m) = overrides.steps {
        world.diffusion.steps = m;
    }
    if let Some(t) = overrides.horizon {
        world.horizon = t;
    }
    if overrides.no_arrive {
        world.arrive = None;
    }
    if let Some(d) = overrides.dmbd {
        let mut merged = world.dmbd.unwrap_or_default();
        merged.merge(&d);
        world.dmbd = Some(merged);
    }
}

/// Whether `field` (an error's path) holds a value `overrides` set.
pub(super) fn overridden(field: &str, o: &Overrides) -> bool {
    (o.samples.is_some() && field.starts_with("robots[") && field.ends_with(".samples"))
        || (o.steps.is_some() && field.starts_with("diffusion"))
        || (o.horizon.is_some() && field == "horizon")
        || (o.dmbd.is_some() && field.starts_with("dmbd"))
}
