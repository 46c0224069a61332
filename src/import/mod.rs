//! Importers of other projects' instance formats into world files (and the way back out
//! for plans, [`schedule`]): an adapter layer that
//! turns a foreign file into a [`crate::world::WorldFile`], so the RON writer
//! ([`crate::world::to_ron`]) and every check of [`crate::world::build`] are reused. Nothing
//! else in the crate depends on it.
//!
//! - [`cl_cbs`]: the CL-CBS car-like benchmark's YAML instances.
//! - [`schedule`]: plans written back in the CL-CBS solver's output layout.

pub mod cl_cbs;
pub mod schedule;

use std::path::Path;

/// Whether a world argument names a file to import rather than a RON world: a path ending
/// in `.yaml` or `.yml` (a CL-CBS instance).
pub fn is_cl_cbs(arg: &str) -> bool {
    Path::new(arg)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"))
}
