//! Peak memory of one trial (Linux `/proc`) and the estimate (from [`crate::memory`]) a
//! `--budget-mb` limit is checked against before a configuration runs.

use crate::planner::PlannerKind;
use crate::world::Scenario;

pub use crate::memory::BASE_MB;
use crate::memory::Uses;

/// Start a new high-water mark: hand freed heap back to the OS (glibc), then reset the
/// kernel's peak-RSS counter (`VmHWM`) to the current RSS by writing `5` to
/// `/proc/self/clear_refs`. Returns false where that is not possible (no `/proc`).
pub fn reset_peak() -> bool {
    trim_heap();
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The peak resident set size since the last [`reset_peak`] (`VmHWM`, MB), or `None`
/// without `/proc`.
pub fn peak_rss_mb() -> Option<f64> {
    crate::memory::proc_kb("/proc/self/status", "VmHWM").map(|kb| kb / 1024.0)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn trim_heap() {
    unsafe extern "C" {
        fn malloc_trim(pad: usize) -> std::ffi::c_int;
    }
    // SAFETY: glibc's malloc_trim only releases free heap pages; it takes no pointers.
    unsafe {
        malloc_trim(0);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn trim_heap() {}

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
    fn peak_rss_is_read_after_a_reset_on_linux() {
        if !std::path::Path::new("/proc/self/status").exists() {
            return;
        }
        reset_peak();
        let before = peak_rss_mb().unwrap();
        let v = vec![1u8; 64 << 20];
        std::hint::black_box(&v);
        let after = peak_rss_mb().unwrap();
        assert!(after >= before + 60.0, "{before} → {after}");
    }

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
