//! Criterion benches: kernel throughput per dynamics model, one denoising step, whole
//! plans of the reference worlds, every CPU kernel build this machine has (`simd`: the lane
//! kernel and whole paper-profile plans, dispatch forced per build), and whole plans on the
//! CPU vs the GPU. `cargo bench --bench planning [-- FILTER]`.
//!
//! Whole plans take seconds each, so their groups use the minimum sample count.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dmbd::backend::cpu::{CpuBackend, Kernel};
use dmbd::backend::lanes::{L, lane_costs};
use dmbd::backend::{fill_normals, stream};
use dmbd::experiment::plan_world;
use dmbd::planner::dmbd::{Dmbd, DmbdOptions};
use dmbd::planner::{Planner, PlannerKind};
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::world::{self, Overrides, Scenario};

/// The worlds of README's *Timings* and `results/cpu_perf.md`.
const TIMING_WORLDS: [&str; 5] = [
    "parking.ron",
    "rush_hour.ron",
    "circ_swap_20.ron",
    "rect_swap_20.ron",
    "multi_floor.ron",
];

fn scenario(name: &str) -> Scenario {
    scenario_with(name, &Overrides::default())
}

/// Shipped world `name` at seed 0 with `overrides`.
fn scenario_with(name: &str, overrides: &Overrides) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    world::load(&path, 0, overrides).expect("shipped world loads")
}

/// Robot 0 of `file` with one lane group of random candidates in the lane layout.
fn lane_group(file: &str) -> (LocalProblem, Vec<f32>) {
    let p = LocalProblem::from_scenario(&scenario(file), 0);
    let mut buf = vec![0.0; p.control_len() * L];
    fill_normals(&mut stream(1, 0, 0, 0), &mut buf);
    (p, buf)
}

/// Bench the lane kernel on `p`'s group `buf`, no other robots, as `id`.
fn bench_lanes(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    id: BenchmarkId,
    p: &LocalProblem,
    buf: &[f32],
) {
    g.throughput(Throughput::Elements((L * p.horizon) as u64));
    g.bench_function(id, |b| {
        b.iter(|| {
            let mut c = WorkCounts::default();
            std::hint::black_box(lane_costs(p, buf, &Default::default(), &mut c))
        })
    });
}

/// One lane group (16 candidates) of robot 0 of each model's world, no other robots.
fn kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("kernel");
    for (model, file) in [
        ("double_integrator", "circ_swap_2.ron"),
        ("bicycle", "rect_swap_2.ron"),
        ("bicycle_obstacles", "parking.ron"),
        ("elevator_bicycle", "multi_floor_2.ron"),
        ("longitudinal", "rush_hour.ron"),
    ] {
        let (p, buf) = lane_group(file);
        bench_lanes(&mut g, BenchmarkId::new("lanes", model), &p, &buf);
        let one: Vec<f32> = (0..p.control_len()).map(|j| buf[j * L]).collect();
        g.throughput(Throughput::Elements(p.horizon as u64));
        g.bench_function(BenchmarkId::new("reference", model), |b| {
            b.iter(|| {
                let mut c = WorkCounts::default();
                std::hint::black_box(p.candidate_cost(&one, &[], &mut c))
            })
        });
    }
    g.finish();
}

/// One denoising step of every robot (all threads).
fn denoise_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("denoise_step");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    for file in ["parking.ron", "rush_hour.ron", "rect_swap_20.ron"] {
        let sc = scenario(file);
        let backend = Arc::new(CpuBackend::with_kernel(0, Kernel::Lanes).unwrap());
        let mut planner = Dmbd::new(&sc, backend, DmbdOptions::default());
        g.bench_function(file.trim_end_matches(".ron"), |b| b.iter(|| planner.step()));
    }
    g.finish();
}

/// Whole DMBD plans with the reference parameters.
fn plans(c: &mut Criterion) {
    let mut g = c.benchmark_group("plan");
    g.sample_size(10).measurement_time(Duration::from_secs(30));
    for file in TIMING_WORLDS {
        let sc = scenario(file);
        let backend = Arc::new(CpuBackend::with_kernel(0, Kernel::Lanes).unwrap());
        g.bench_function(file.trim_end_matches(".ron"), |b| {
            b.iter(|| {
                plan_world(&sc, PlannerKind::Dmbd, backend.clone())
                    .unwrap()
                    .report
                    .success
            })
        });
    }
    g.finish();
}

/// Every CPU kernel build this machine has (`backend::force_simd`, as `--simd`): one lane
/// group per dynamics model, and whole plans of the five timing worlds with the paper
/// profile (`results/cpu_perf.md`'s per-build table). `cargo bench --bench planning -- simd`.
fn simd_builds(c: &mut Criterion) {
    let paper = Overrides {
        dmbd: Some(dmbd::settings::DmbdFile {
            profile: Some(dmbd::settings::Profile::Paper),
            ..Default::default()
        }),
        ..Overrides::default()
    };
    let mut g = c.benchmark_group("simd");
    for simd in dmbd::backend::supported_simd() {
        dmbd::backend::force_simd(Some(simd)).expect("a build the CPU has");
        for (model, file) in [
            ("double_integrator", "circ_swap_2.ron"),
            ("bicycle_obstacles", "parking.ron"),
            ("longitudinal", "rush_hour.ron"),
        ] {
            let (p, buf) = lane_group(file);
            g.sample_size(50).measurement_time(Duration::from_secs(3));
            let id = BenchmarkId::new(format!("kernel/{}", simd.name()), model);
            bench_lanes(&mut g, id, &p, &buf);
        }
        g.sample_size(10).measurement_time(Duration::from_secs(30));
        for file in TIMING_WORLDS {
            let sc = scenario_with(file, &paper);
            let backend = Arc::new(CpuBackend::with_kernel(0, Kernel::Lanes).unwrap());
            g.throughput(Throughput::Elements(1));
            g.bench_function(
                BenchmarkId::new(
                    format!("plan/{}", simd.name()),
                    file.trim_end_matches(".ron"),
                ),
                |b| {
                    b.iter(|| {
                        plan_world(&sc, PlannerKind::Dmbd, backend.clone())
                            .unwrap()
                            .report
                            .success
                    })
                },
            );
        }
    }
    dmbd::backend::force_simd(None).expect("no limit");
    g.finish();
}

/// Whole DMBD plans on the CPU and on the GPU (feature `gpu`), same worlds and seeds. On
/// a hardware adapter the reference parameters are used; on a software one (lavapipe,
/// where only correctness matters) the plans are cut to 64 samples and 20 diffusion steps
/// so that the group finishes. `cargo bench --bench planning -- backend`.
#[cfg(feature = "gpu")]
fn backends(c: &mut Criterion) {
    use dmbd::backend::Backend;
    use dmbd::backend::gpu::{AdapterChoice, GpuBackend};
    let gpu = match GpuBackend::new(AdapterChoice::Any, 0) {
        Ok(g) => Arc::new(g),
        Err(e) => {
            eprintln!("backend group skipped: {e}");
            return;
        }
    };
    let a = gpu.adapter().clone();
    let software = a.device_type == "Cpu";
    eprintln!(
        "GPU: {} ({}, {}, {} {}){}",
        a.name,
        a.device_type,
        a.api,
        a.driver,
        a.driver_info,
        if software {
            ": software adapter, plans cut to 64 samples and 20 steps"
        } else {
            ""
        }
    );
    // the paper profile: the only settings the GPU kernels implement
    let paper = Some(dmbd::settings::DmbdFile {
        profile: Some(dmbd::settings::Profile::Paper),
        ..Default::default()
    });
    let overrides = if software {
        Overrides {
            samples: Some(64),
            steps: Some(20),
            horizon: None,
            dmbd: paper,
            no_arrive: false,
        }
    } else {
        Overrides {
            dmbd: paper,
            ..Overrides::default()
        }
    };
    let cpu: Arc<dyn Backend> = Arc::new(CpuBackend::with_kernel(0, Kernel::Lanes).unwrap());
    let gpu: Arc<dyn Backend> = gpu;
    let mut g = c.benchmark_group("backend");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for file in TIMING_WORLDS {
        let sc = scenario_with(file, &overrides);
        for (name, backend) in [("cpu", &cpu), ("gpu", &gpu)] {
            g.bench_function(BenchmarkId::new(name, file.trim_end_matches(".ron")), |b| {
                b.iter(|| {
                    plan_world(&sc, PlannerKind::Dmbd, backend.clone())
                        .unwrap()
                        .report
                        .success
                })
            });
        }
    }
    g.finish();
}

#[cfg(not(feature = "gpu"))]
fn backends(_: &mut Criterion) {}

criterion_group!(benches, kernels, denoise_step, plans, simd_builds, backends);
criterion_main!(benches);
