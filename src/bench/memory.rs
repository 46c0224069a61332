//! Peak memory of one trial (Linux `/proc`) and the estimate a `--budget-mb` limit is
//! checked against before a configuration runs.

use crate::planner::PlannerKind;
use crate::world::Scenario;

/// Fixed part of every estimate: the process, the world and the report (MB).
pub const BASE_MB: f64 = 50.0;

const MB: f64 = 1024.0 * 1024.0;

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
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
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

/// Estimated peak memory (MB) of planning `sc` with `planner` on `threads` workers,
/// checked against `--budget-mb` before a configuration runs.
///
/// With N robots, horizon T, robot k's samples S_k and control dimension m_k (4-byte
/// reals), and [`BASE_MB`] for the process:
///
/// * DMBD keeps, per robot, the candidate buffer `S_k·T·m_k` plus scratch of about twice
///   that (costs, weights, rollouts), and every robot holds the broadcast of all N
///   trajectories (64 bytes per pose and step):
///   `Σ_k S_k·T·m_k·4·3 + N²·T·64`.
/// * The centralised planners (MBD, CEM, MPPI, D4orm) stream their S_c joint samples in
///   chunks: 8 bytes per sample (cost and weight), one chunk of 64 joint candidates per
///   worker plus 4 team-sized iterates (mean, elite, …), and the team's states:
///   `S_c·8 + Σ_k T·m_k·4·(threads·64 + 4) + N·T·64`. S_c is the world's
///   `samples_central` (Σ_k S_k without a centralised section).
pub fn estimate_mb(sc: &Scenario, planner: PlannerKind, threads: usize) -> f64 {
    let t = sc.horizon as f64;
    let n = sc.robots.len() as f64;
    let tm: f64 = sc
        .robots
        .iter()
        .map(|r| t * r.dynamics.control_dim() as f64)
        .sum();
    let bytes = match planner {
        PlannerKind::Dmbd => {
            let candidates: f64 = sc
                .robots
                .iter()
                .map(|r| r.samples as f64 * t * r.dynamics.control_dim() as f64 * 4.0 * 3.0)
                .sum();
            candidates + n * n * t * 64.0
        }
        PlannerKind::Mbd | PlannerKind::Cem | PlannerKind::Mppi | PlannerKind::D4orm => {
            let s_c = sc
                .centralised
                .as_ref()
                .map(|c| c.samples_central)
                .unwrap_or_else(|| sc.robots.iter().map(|r| r.samples).sum())
                as f64;
            s_c * 8.0 + tm * 4.0 * (threads.max(1) as f64 * 64.0 + 4.0) + n * t * 64.0
        }
    };
    BASE_MB + bytes / MB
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
        // 4 robots · 10 000 · T 205 · m 2 · 12 bytes ≈ 188 MB
        assert!((b - BASE_MB - 187.7).abs() < 1.0, "{b}");
    }
}
