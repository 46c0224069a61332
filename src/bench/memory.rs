//! Peak memory of one trial (read with [`crate::memory::peak_rss_mb`]) and the estimate (from [`crate::memory`]) a
//! `--budget-mb` limit is checked against before a configuration runs.

use crate::planner::PlannerKind;
use crate::world::Scenario;

use crate::memory::Uses;
pub use crate::memory::{BASE_MB, peak_rss_mb, reset_peak};

/// Estimated peak memory (MB) of planning `sc` with `planner` on `threads` workers and
/// validating the plan (no execution, history or pictures: what a trial does), checked
/// against `--budget-mb` before a configuration runs: [`crate::memory::estimate`].
pub fn estimate_mb(sc: &Scenario, planner: PlannerKind, threads: usize) -> f64 {
    let uses = Uses {
        execute: false,
        ..Uses::planning(planner, threads)
    };
    crate::memory::estimate(sc, &uses).mb()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dmbd_estimate_grows_with_samples() {
        let path = crate::world::resolve("circ_swap_4");
        let o = |s| crate::world::Overrides {
            samples: Some(s),
            ..Default::default()
        };
        let small = crate::world::load(&path, 0, &o(10)).unwrap();
        let big = crate::world::load(&path, 0, &o(10_000)).unwrap();
        let a = estimate_mb(&small, PlannerKind::Dmbd, 2);
        let b = estimate_mb(&big, PlannerKind::Dmbd, 2);
        assert!(a > BASE_MB && a < BASE_MB + 1.0, "{a}");
        // 4 robots · 9 990 more · (T 205 · m 2 · 5 + 16) bytes ≈ 78.7 MB more
        assert!((b - a - 78.7).abs() < 0.1, "{b} - {a}");
    }
}
