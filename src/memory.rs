//! What a run will allocate, estimated before anything is (issue 17): one estimate of every
//! buffer the chosen planner, backend, validation, execution, history and outputs keep,
//! part by part with the world field that sizes it, and the check of that estimate against
//! the memory budget (`--budget-mb`, by default a share of this machine's memory).
//!
//! The parts are upper bounds of the buffers the code allocates but for the GIF's encoded
//! frames (each formula is in [`estimate`]'s documentation); `tests/memory.rs` measures peak RSS against them. `dmbd check` prints
//! the estimate, `dmbd world`, `check` and `replan` refuse a run over budget with exit 2,
//! and `dmbd bench` skips configurations over its `--budget-mb`.
//!
//! It also measures: the process's peak RSS ([`peak_rss_mb`]), and — in the `dmbd` binary,
//! whose global allocator is [`CountingAlloc`] — the heap the planner itself allocates
//! ([`heap_mark`], [`heap_peak_mb`]), which no driver, thread pool or earlier run inflates.

use crate::cost::Term;
use crate::planner::PlannerKind;
use crate::world::{PlanBytes, Scenario};

/// Fixed part of every estimate: the process, its threads, the world and the report (MB).
pub const BASE_MB: f64 = 50.0;

/// What loading a GPU driver costs in resident memory (MB; the software Vulkan driver
/// measured about 70 MB here).
pub const GPU_DRIVER_MB: f64 = 120.0;

/// Share of the machine's physical memory the default budget allows.
pub const DEFAULT_BUDGET_SHARE: f64 = 0.8;

/// The default budget where the machine's memory cannot be read (MB).
pub const FALLBACK_BUDGET_MB: f64 = 16.0 * 1024.0;

const MB: f64 = 1024.0 * 1024.0;

static HEAP_NOW: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static HEAP_PEAK: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The system allocator with a count of the bytes in use and their high-water mark (two
/// relaxed atomic operations per allocation; the planners' hot loops do not allocate).
/// The `dmbd` binary installs it (`#[global_allocator]`); in other programs the counts
/// stay 0 and [`heap_mark`] returns `None`.
pub struct CountingAlloc;

impl CountingAlloc {
    fn grew(n: usize) {
        use std::sync::atomic::Ordering::Relaxed;
        let now = HEAP_NOW.fetch_add(n, Relaxed) + n;
        HEAP_PEAK.fetch_max(now, Relaxed);
    }

    fn shrank(n: usize) {
        HEAP_NOW.fetch_sub(n, std::sync::atomic::Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to `System`; only counters are added.
unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        // SAFETY: the caller's contract is `System`'s.
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() {
            Self::grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        // SAFETY: as `alloc`.
        let p = unsafe { std::alloc::System.alloc_zeroed(layout) };
        if !p.is_null() {
            Self::grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with `layout`.
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        Self::shrank(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        // SAFETY: as `dealloc`, and `new` is the caller's valid size.
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new) };
        if !p.is_null() {
            if new >= layout.size() {
                Self::grew(new - layout.size());
            } else {
                Self::shrank(layout.size() - new);
            }
        }
        p
    }
}

/// The heap in use when a measurement began ([`heap_mark`]).
#[derive(Clone, Copy, Debug)]
pub struct HeapMark {
    base: usize,
}

/// Begin a heap measurement: the high-water mark restarts at the bytes in use now.
/// `None` where [`CountingAlloc`] is not the global allocator. One measurement at a time:
/// a nested mark restarts the outer one's high-water mark.
pub fn heap_mark() -> Option<HeapMark> {
    use std::sync::atomic::Ordering::Relaxed;
    let base = HEAP_NOW.load(Relaxed);
    if base == 0 {
        return None;
    }
    HEAP_PEAK.store(base, Relaxed);
    Some(HeapMark { base })
}

/// The most heap in use at any time since `mark`, above what was in use at the mark (MB):
/// what the code run since then allocated at its peak.
pub fn heap_peak_mb(mark: &HeapMark) -> f64 {
    let peak = HEAP_PEAK.load(std::sync::atomic::Ordering::Relaxed);
    peak.saturating_sub(mark.base) as f64 / MB
}

/// Characters one number takes in `report.json` (digits, separator, indentation).
const JSON_NUMBER_BYTES: u128 = 24;

/// What a run does besides planning, as far as memory goes.
#[derive(Clone, Copy, Debug)]
pub struct Uses {
    /// The planner.
    pub planner: PlannerKind,
    /// Worker threads (the centralised planners keep a chunk of joint candidates each).
    pub threads: usize,
    /// Whether a GPU backend may be opened (its driver, and device copies of the buffers).
    pub gpu: bool,
    /// `--history K`: every K-th iterate kept (0: none).
    pub history_every: usize,
    /// Whether the plan is executed in rapier2d.
    pub execute: bool,
    /// Whether an animated GIF is rendered.
    pub gif: bool,
}

impl Uses {
    /// Planning with `planner` on `threads` workers, CPU only, executed, nothing else.
    pub fn planning(planner: PlannerKind, threads: usize) -> Self {
        Uses {
            planner,
            threads,
            gpu: false,
            history_every: 0,
            execute: true,
            gif: false,
        }
    }
}

/// One part of an [`Estimate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// What the buffers hold.
    pub what: &'static str,
    /// The world fields or flags that size it.
    pub sized_by: &'static str,
    /// Bytes.
    pub bytes: u128,
}

/// The estimated peak memory of a run, part by part.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Every part, in the order the run allocates them (the fixed base first).
    pub parts: Vec<Part>,
}

impl Estimate {
    /// Sum of the parts (bytes).
    pub fn bytes(&self) -> u128 {
        self.parts.iter().map(|p| p.bytes).sum()
    }

    /// Sum of the parts (MB).
    pub fn mb(&self) -> f64 {
        self.bytes() as f64 / MB
    }

    /// The largest part.
    pub fn largest(&self) -> &Part {
        self.parts
            .iter()
            .max_by_key(|p| p.bytes)
            .expect("an estimate has its base part")
    }

    /// `Ok` when the estimate fits `budget_mb`; otherwise a message naming the estimate,
    /// its largest part and the fields that size it.
    pub fn check(&self, budget_mb: f64) -> Result<(), String> {
        if self.mb() <= budget_mb {
            return Ok(());
        }
        let l = self.largest();
        Err(format!(
            "this run needs about {} of memory, more than the budget of {} (--budget-mb); \
             its largest part is {} ({}), sized by {}",
            human(self.bytes()),
            human((budget_mb * MB) as u128),
            l.what,
            human(l.bytes),
            l.sized_by
        ))
    }

    /// One line per part, largest first, for `dmbd check`.
    pub fn table(&self) -> String {
        let mut parts: Vec<&Part> = self.parts.iter().collect();
        parts.sort_by_key(|p| std::cmp::Reverse(p.bytes));
        parts
            .iter()
            .map(|p| format!("    {:>10}  {} ({})\n", human(p.bytes), p.what, p.sized_by))
            .collect()
    }
}

/// `bytes` as B, kB, MB or GB (binary units), three significant digits.
pub fn human(bytes: u128) -> String {
    let b = bytes as f64;
    let (v, unit) = if b >= 1024.0 * MB {
        (b / (1024.0 * MB), "GB")
    } else if b >= MB {
        (b / MB, "MB")
    } else if b >= 1024.0 {
        (b / 1024.0, "kB")
    } else {
        return format!("{bytes} B");
    };
    if v >= 100.0 {
        format!("{v:.0} {unit}")
    } else if v >= 10.0 {
        format!("{v:.1} {unit}")
    } else {
        format!("{v:.2} {unit}")
    }
}

/// The default budget: [`DEFAULT_BUDGET_SHARE`] of the machine's physical memory
/// (`MemTotal` in `/proc/meminfo`), or [`FALLBACK_BUDGET_MB`] where that cannot be read.
pub fn default_budget_mb() -> f64 {
    proc_kb("/proc/meminfo", "MemTotal")
        .map(|kb| kb / 1024.0 * DEFAULT_BUDGET_SHARE)
        .unwrap_or(FALLBACK_BUDGET_MB)
}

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

/// The value of a `KEY:   N kB` line of a Linux `/proc` file (kB), or `None` where the
/// file or the line cannot be read.
pub fn proc_kb(path: &str, key: &str) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

/// The most intermediate poses any robot's collision terms check per step.
fn max_swept(sc: &Scenario) -> u128 {
    sc.robots
        .iter()
        .flat_map(|r| r.costs.iter())
        .map(|t| match t {
            Term::RobotCollision { swept, .. } | Term::ObstacleClearance { swept, .. } => *swept,
            _ => 0,
        })
        .max()
        .unwrap_or(0) as u128
}

/// Estimate every buffer a run of `sc` with `uses` keeps at its peak.
///
/// With N robots, O obstacles, horizon T, M denoising steps, robot k's samples S_k, state
/// size n_k and control size m_k (4-byte reals), and K swept checks per step:
///
/// * DMBD: [`PlanBytes`] (the candidates `Σ_k S_k·T·m_k·5 + S_k·16`, the broadcast
///   tracks `N·T·80`, the per-step statistics `N·M·64`, which `world` also bounds by
///   [`crate::world::MAX_PLAN_BYTES`]). On a GPU the candidates are mirrored on the
///   device (`Σ_k S_k·T·m_k·8` more).
/// * The centralised planners (MBD, CEM, MPPI, D4orm) stream their S_c joint samples in
///   chunks: 16 bytes per sample (cost, score, weight, order), one chunk of 64 joint
///   candidates per worker plus 4 team-sized iterates, and the team's states:
///   `S_c·16 + Σ_k T·m_k·4·(threads·64 + 4) + N·T·64`.
/// * History: `(D/K + 2)` kept iterates, D the most denoising steps the run may take (the
///   schedule's M − 1 plus the repair budget), each the controls and the rolled-out poses
///   (x, y, θ, z) and states: `Σ_k (T+1)·(m_k + n_k + 4)·4`, written to the report as JSON
///   text.
/// * Validation: the placed poses at every step and swept check (`N·T·(K+1)·64`) and the
///   first-contact tables (`N²·24 + N·O·24`).
/// * Execution (rapier2d): the executed poses and states (`N·(T+1)·(n_k+4)·4`), the same
///   validation tables, and the bodies (about 4 kB each).
/// * The report: controls and states of the plan (and of the execution), each number
///   about 24 characters of JSON.
/// * The GIF (rendered 800 px wide, at most 4104 px high): four RGBA pixmaps of the canvas
///   and the encoded frames, at most 150, taken as a tenth of the indexed canvas each
///   (LZW-coded changed regions; the one part that is a typical size, not a bound).
pub fn estimate(sc: &Scenario, uses: &Uses) -> Estimate {
    let n = sc.robots.len() as u128;
    let t = sc.horizon as u128;
    let obstacles = sc.obstacles.len() as u128;
    let controls: u128 = sc
        .robots
        .iter()
        .map(|r| t * r.dynamics.control_dim() as u128)
        .sum();
    let states: u128 = sc
        .robots
        .iter()
        .map(|r| (t + 1) * r.dynamics.state_dim() as u128)
        .sum();
    let mut parts = vec![Part {
        what: "process, world and report structures",
        sized_by: "fixed",
        bytes: (BASE_MB * MB) as u128,
    }];
    let mut part = |what, sized_by, bytes| {
        if bytes > 0 {
            parts.push(Part {
                what,
                sized_by,
                bytes,
            })
        }
    };
    if uses.gpu {
        part("GPU driver", "--backend", (GPU_DRIVER_MB * MB) as u128);
    }
    match uses.planner {
        PlannerKind::Dmbd => {
            let sizes: Vec<(usize, usize)> = sc
                .robots
                .iter()
                .map(|r| (r.samples, r.dynamics.control_dim()))
                .collect();
            let plan = PlanBytes::new(&sizes, sc.horizon, sc.diffusion.steps);
            part(
                "candidates with their costs, weights and scratch",
                "robots[].samples × horizon",
                plan.candidates,
            );
            if uses.gpu {
                let raw: u128 = sizes
                    .iter()
                    .map(|&(s, m)| s as u128 * t * m as u128 * 4)
                    .sum();
                part(
                    "device copies of the candidates",
                    "robots[].samples × horizon",
                    raw * 2,
                );
            }
            part(
                "broadcast tracks and broad phase",
                "horizon × robots",
                plan.tracks,
            );
            part(
                "per-step statistics",
                "diffusion.steps × robots",
                plan.statistics,
            );
        }
        PlannerKind::Mbd | PlannerKind::Cem | PlannerKind::Mppi | PlannerKind::D4orm => {
            let s_c = sc
                .centralised
                .as_ref()
                .map(|c| c.samples_central)
                .unwrap_or_else(|| sc.robots.iter().map(|r| r.samples).sum())
                as u128;
            part(
                "joint-sample records",
                "centralised.samples_central",
                s_c * 16,
            );
            part(
                "joint candidate chunks and iterates",
                "horizon × robots × threads",
                controls * 4 * (uses.threads.max(1) as u128 * 64 + 4) + n * t * 64,
            );
        }
    }
    if uses.history_every > 0 && uses.planner == PlannerKind::Dmbd {
        // every iterate the repair phase may add too; each pose kept as (x, y, θ, z)
        let kept = sc.max_denoising_steps() as u128 / uses.history_every as u128 + 2;
        let per = (controls + states + 4 * n * (t + 1)) * 4;
        part(
            "denoising history (iterates and their JSON)",
            "(diffusion.steps + repair budget) / --history × horizon",
            kept * per * (1 + JSON_NUMBER_BYTES / 4),
        );
    }
    let tables = n * n * 24 + n * obstacles * 24;
    part(
        "validation poses and contact tables",
        "horizon × robots × swept",
        n * t * (max_swept(sc) + 1) * 64 + tables,
    );
    let mut report_numbers = controls + states;
    if uses.execute {
        part(
            "execution in rapier2d (bodies, executed states, contact tables)",
            "horizon × robots",
            (states + 4 * n * (t + 1)) * 4 + tables + n * 4096,
        );
        report_numbers += states + 4 * n * (t + 1);
    }
    part(
        "report (controls and states, as JSON text)",
        "horizon × robots",
        report_numbers * (4 + JSON_NUMBER_BYTES),
    );
    if uses.gif {
        // the CLI renders at the default 800 px; the height follows the world (≤ 4104)
        let (w, h): (u128, u128) = (800, 4104);
        part(
            "GIF canvas and encoded frames",
            "--gif",
            w * h * 4 * 4 + 150 * w * h / 10,
        );
    }
    Estimate { parts }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_counting_allocator_tracks_bytes_in_use_and_their_peak() {
        use std::alloc::{GlobalAlloc, Layout};
        // not the global allocator in unit tests: only the calls below count
        let a = CountingAlloc;
        let before = HEAP_NOW.load(std::sync::atomic::Ordering::Relaxed);
        let l = Layout::from_size_align(3 << 20, 8).unwrap();
        // SAFETY: a valid layout; the block is freed below with the same layout.
        unsafe {
            let p = a.alloc(l);
            assert!(!p.is_null());
            let mark = heap_mark().expect("bytes are counted");
            let q = a.realloc(p, l, 5 << 20);
            assert!((heap_peak_mb(&mark) - 2.0).abs() < 1e-9);
            a.dealloc(q, Layout::from_size_align(5 << 20, 8).unwrap());
            assert!((heap_peak_mb(&mark) - 2.0).abs() < 1e-9, "the peak stays");
        }
        assert_eq!(HEAP_NOW.load(std::sync::atomic::Ordering::Relaxed), before);
    }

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

    fn load(name: &str, samples: usize) -> Scenario {
        let o = crate::world::Overrides {
            samples: Some(samples),
            ..Default::default()
        };
        crate::world::load(&crate::world::resolve(name), 0, &o).unwrap()
    }

    #[test]
    fn dmbd_estimate_grows_with_samples_as_its_formula_says() {
        let small = estimate(
            &load("circ_swap_4", 10),
            &Uses::planning(PlannerKind::Dmbd, 2),
        );
        let big = estimate(
            &load("circ_swap_4", 10_000),
            &Uses::planning(PlannerKind::Dmbd, 2),
        );
        let a = small.mb();
        let b = big.mb();
        assert!(a > BASE_MB && a < BASE_MB + 2.0, "{a}");
        // 4 robots · 9 990 more samples · (T · m 2 · 5 + 16) bytes
        let sc = load("circ_swap_4", 1);
        let want = 4.0 * 9_990.0 * (sc.horizon as f64 * 2.0 * 5.0 + 16.0) / MB;
        assert!((b - a - want).abs() < 0.01, "{b} - {a} vs {want}");
        assert_eq!(big.largest().sized_by, "robots[].samples × horizon");
    }

    #[test]
    fn every_use_adds_its_part() {
        let sc = load("rect_swap_2", 50);
        let base = Uses::planning(PlannerKind::Dmbd, 2);
        let e = estimate(&sc, &base).bytes();
        for more in [
            Uses { gpu: true, ..base },
            Uses {
                history_every: 5,
                ..base
            },
            Uses { gif: true, ..base },
        ] {
            assert!(estimate(&sc, &more).bytes() > e, "{more:?}");
        }
        assert!(
            estimate(
                &sc,
                &Uses {
                    execute: false,
                    ..base
                }
            )
            .bytes()
                < e
        );
    }

    #[test]
    fn over_budget_names_the_largest_part_and_its_fields() {
        let e = estimate(
            &load("circ_swap_4", 100_000),
            &Uses::planning(PlannerKind::Dmbd, 2),
        );
        assert!(e.check(1e6).is_ok());
        let msg = e.check(100.0).unwrap_err();
        assert!(msg.contains("--budget-mb"), "{msg}");
        assert!(msg.contains("robots[].samples × horizon"), "{msg}");
        assert!(e.table().lines().count() >= 4, "{}", e.table());
    }

    #[test]
    fn sizes_read_in_binary_units() {
        assert_eq!(human(512), "512 B");
        assert_eq!(human(1536), "1.50 kB");
        assert_eq!(human(50 << 20), "50.0 MB");
        assert_eq!(human(3 << 30), "3.00 GB");
        assert!(default_budget_mb() > 0.0);
    }
}
