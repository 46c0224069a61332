//! The memory estimate (`dmbd::memory`) against what runs really use: each run is the
//! `dmbd` binary, its peak RSS as it reports it (`DMBD_PEAK_RSS`), and the estimate of the same run must be
//! an upper bound of it (and, where the planner's buffers dominate, not a wild one).

mod common;
use common::{dmbd_measured, tmpdir};
use dmbd::memory::{BASE_MB, Uses, estimate};
use dmbd::planner::PlannerKind;
use dmbd::world::{Overrides, load, resolve};
use std::time::Duration;

/// Run `dmbd world NAME args… --backend cpu --json` and compare its peak RSS with the
/// estimate for `uses` and `o`; returns (measured, estimated) MB.
fn measure(name: &str, o: Overrides, uses: Uses, args: &[&str]) -> (f64, f64) {
    measure_on("cpu", name, o, uses, args)
}

/// [`measure`] on `backend`.
fn measure_on(backend: &str, name: &str, o: Overrides, uses: Uses, args: &[&str]) -> (f64, f64) {
    let sc = load(&resolve(name), 0, &o).unwrap();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let est = estimate(&sc, &Uses { threads, ..uses }).mb();
    let mut all = vec!["world", name, "--backend", backend, "--json"];
    let flags: Vec<String> = [
        o.samples.map(|s| format!("--samples={s}")),
        o.steps.map(|s| format!("--steps={s}")),
    ]
    .into_iter()
    .flatten()
    .collect();
    all.extend(flags.iter().map(String::as_str));
    all.extend_from_slice(args);
    let m = dmbd_measured(&all, Duration::from_secs(300));
    assert!(
        m.code == Some(0) || m.code == Some(1),
        "{all:?}: {:?} {}",
        m.code,
        m.stderr
    );
    assert!(
        m.peak_mb.is_finite() && m.peak_mb <= est,
        "{all:?}: peak RSS {:.1} MB above the estimate {est:.1} MB",
        m.peak_mb
    );
    eprintln!("{all:?}: peak {:.1} MB, estimate {est:.1} MB", m.peak_mb);
    (m.peak_mb, est)
}

fn sized(samples: Option<usize>, steps: usize) -> Overrides {
    Overrides {
        samples,
        steps: Some(steps),
        ..Default::default()
    }
}

#[test]
fn dmbd_candidates_dominate_and_are_bounded() {
    let (got, est) = measure(
        "circ_swap_4",
        sized(Some(40_000), 4),
        Uses::planning(PlannerKind::Dmbd, 0),
        &[],
    );
    // the candidates are 250 MB here: the estimate is an upper bound within 2×
    assert!(got - 20.0 >= (est - BASE_MB) / 2.0, "{got} vs {est}");
}

#[test]
fn history_outputs_gif_and_baselines_stay_within_their_estimates() {
    let d = tmpdir("memory");
    let out = d.join("out");
    let gif = d.join("plan.gif");
    let base = Uses::planning(PlannerKind::Dmbd, 0);
    measure(
        "rect_swap_2",
        sized(None, 40),
        Uses {
            history_every: 1,
            ..base
        },
        &["--history", "1", "--out", out.to_str().unwrap()],
    );
    measure(
        "circ_swap_2",
        sized(Some(50), 4),
        Uses { gif: true, ..base },
        &["--gif", gif.to_str().unwrap()],
    );
    measure(
        "circ_swap_4",
        sized(None, 4),
        Uses::planning(PlannerKind::Mbd, 0),
        &["--planner", "mbd"],
    );
    measure(
        "parking",
        sized(Some(2_000), 6),
        base,
        &[
            "--execute",
            "closed-loop",
            "--replan-steps",
            "3",
            "--every",
            "50",
        ],
    );
}

/// The GPU parts (the driver, the device copies of the candidates) bound a plan on the
/// wgpu backend (lavapipe in CI).
#[cfg(feature = "gpu")]
#[test]
fn a_gpu_plan_stays_within_its_estimate() {
    measure_on(
        "gpu",
        "circ_swap_4",
        sized(Some(4_000), 6),
        Uses {
            gpu: true,
            ..Uses::planning(PlannerKind::Dmbd, 0)
        },
        &["--dmbd", "(profile: paper)", "--execute", "none"],
    );
}

/// The planner's own heap (`planner_heap_mb`, the binary's counting allocator) grows with
/// the candidates it keeps, as the estimate's candidate part does, and stays below the
/// process's peak RSS; every planner reports it.
#[test]
fn the_report_gives_the_planners_own_heap() {
    let run = |planner: &str, samples: &str| -> (f64, f64) {
        let o = common::dmbd(&[
            "world",
            "circ_swap_4",
            "--backend",
            "cpu",
            "--json",
            "--execute",
            "none",
            "--planner",
            planner,
            "--samples",
            samples,
            "--steps",
            "5",
            "--attempts",
            "1",
        ]);
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let heap = r["planner_heap_mb"].as_f64().expect("planner_heap_mb");
        let rss = r["peak_rss_mb"].as_f64().unwrap_or(f64::INFINITY);
        assert!(
            heap > 0.0 && heap < rss,
            "{planner}: heap {heap} MB, rss {rss} MB"
        );
        (heap, rss)
    };
    let (small, _) = run("dmbd", "1000");
    let (big, _) = run("dmbd", "20000");
    // 4 robots · 19 000 more candidates · (T + 1 = 206 steps · 2 controls · 4 B + …): ≥ 60 MB
    assert!(big - small > 60.0, "{small} MB → {big} MB");
    for p in ["mbd", "cem", "mppi", "d4orm"] {
        run(p, "1000");
    }
}

/// `--backend auto` on a Linux machine without any GPU device loads no driver: the
/// paper profile (which the GPU kernels could plan) says why it stayed on the CPU, and
/// the process stays as small as a `--backend cpu` run.
#[test]
fn auto_without_a_gpu_device_loads_no_driver() {
    let gpu_node = ["/dev/dri", "/dev/dxg"]
        .iter()
        .any(|p| std::path::Path::new(p).exists())
        || std::fs::read_dir("/dev").is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with("nvidia"))
        });
    if !cfg!(all(target_os = "linux", feature = "gpu")) || gpu_node {
        println!("skipped: not Linux, no gpu feature, or this machine has a GPU device node");
        return;
    }
    let run = |backend: &str| -> serde_json::Value {
        let o = common::dmbd(&[
            "world",
            "circ_swap_2",
            "--backend",
            backend,
            "--json",
            "--samples",
            "64",
            "--steps",
            "5",
            "--dmbd",
            "(profile: paper)",
        ]);
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let auto = run("auto");
    let reason = auto["backend_reason"].as_str().unwrap_or_default();
    assert!(reason.contains("no GPU device on this machine"), "{reason}");
    let cpu = run("cpu");
    let (a, c) = (
        auto["peak_rss_mb"].as_f64().unwrap(),
        cpu["peak_rss_mb"].as_f64().unwrap(),
    );
    assert!(
        a < c + 10.0,
        "auto {a} MB against cpu {c} MB: a driver was loaded"
    );
}

/// The baselines stream their joint samples: measured by the binary's counting allocator,
/// their heap on circ_swap_20 with S_c = 10 000 joint samples stays far below the 392 MB
/// the samples would take if materialised (20 robots × 245 steps × 2 controls × 4 B each),
/// and does not grow with S_c (1 000 against 10 000).
#[test]
fn baselines_stream_their_joint_samples_measured() {
    let heap = |world: &str, planner: &str| -> f64 {
        let o = common::dmbd(&[
            "world",
            world,
            "--planner",
            planner,
            "--steps",
            "2",
            "--execute",
            "none",
            "--json",
            "--backend",
            "cpu",
            "--attempts",
            "1",
        ]);
        let r: serde_json::Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("{planner}: {e}: {}", String::from_utf8_lossy(&o.stderr)));
        r["planner_heap_mb"].as_f64().expect("planner_heap_mb")
    };
    let dir = tmpdir("streamed");
    let small = dir.join("circ_swap_20_sc1000.ron");
    let text = common::world_text("circ_swap_20.ron");
    assert!(text.contains("samples_central: 10000"));
    std::fs::write(
        &small,
        text.replace("samples_central: 10000", "samples_central: 1000"),
    )
    .unwrap();
    for p in ["mbd", "cem", "mppi", "d4orm"] {
        let big = heap("circ_swap_20", p);
        assert!(
            big < 20.0,
            "{p}: {big} MB with S_c = 10 000 (materialised: 392 MB)"
        );
        let little = heap(small.to_str().unwrap(), p);
        assert!(
            big - little < 5.0,
            "{p}: {little} MB at S_c = 1 000, {big} MB at 10 000"
        );
        println!("{p}: planner heap {little:.2} MB at S_c = 1 000, {big:.2} MB at 10 000");
    }
}
