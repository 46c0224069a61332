//! The GPU backend against the CPU: per operation on random inputs (rollout of every
//! dynamics model, every cost term, the softmax + weighted mean + update) and end to end.
//!
//! These tests need a wgpu adapter. CI installs Mesa's software Vulkan driver (lavapipe);
//! a machine without any adapter FAILS them with a message saying what is missing, rather
//! than passing silently.
//!
//! Tolerances (f32 on both sides; the GPU uses the lane kernel's sine/cosine polynomials,
//! the CPU reference libm, and the GPU may fuse multiply-adds):
//! * rollouts: position within `1e-3·(1 + |x| + |y|)`, heading within `1e-3·(1 + |θ|)`,
//!   floor height exact up to 1e-5;
//! * costs: within `2e-4·(1 + |c|)` relative, except that a binary SAT step (rectangles)
//!   may flip at exact contact: then the difference must be within three collision
//!   weights, for at most 1 % of candidates (none flip on the seeds used here);
//! * weights within 1e-5 absolute, updated controls within `1e-4·(1 + |y|)`;
//! * end to end (the RNG streams differ, so the plans do too): both plans pass validation,
//!   and the GPU plan's team cost (every robot's own cost under the CPU reference) is
//!   within a factor 2 of the CPU plan's, plus 1 (an absolute slack for near-zero costs).

#![cfg(feature = "gpu")]

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::backend::gpu::{AdapterChoice, GpuBackend, GpuPlan, PlanOptions};
use dmbd::backend::table::{BCAST_FLOATS, Interpreter, Tables, reference_step};
use dmbd::cost::Term;
use dmbd::diffusion::Schedule;
use dmbd::experiment::plan_world;
use dmbd::geometry::Footprint;
use dmbd::planner::dmbd::{DmbdGpu, DmbdOptions};
use dmbd::planner::{Planner, PlannerKind, run};
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::world::{self, Overrides, Scenario};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// The GPU, or a failing test that says why.
fn gpu() -> GpuBackend {
    match GpuBackend::new(AdapterChoice::Any, 1) {
        Ok(g) => {
            eprintln!("GPU tests run on {:?}", g.adapter());
            g
        }
        Err(e) => panic!(
            "no GPU adapter for the GPU tests: {e}. CI installs Mesa's lavapipe \
             (`apt-get install -y mesa-vulkan-drivers libvulkan1`); a machine without any \
             Vulkan/GL driver cannot run them (build with --no-default-features to skip)"
        ),
    }
}

/// A shipped world with the paper profile, the only settings the GPU kernels implement.
fn scenario(name: &str, seed: u64, samples: Option<usize>, steps: Option<usize>) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    let mut sc = world::load(
        &path,
        seed,
        &Overrides {
            samples,
            steps,
            horizon: None,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap();
    sc.settings = dmbd::settings::DmbdSettings::paper();
    sc
}

fn problems(sc: &Scenario) -> Vec<LocalProblem> {
    (0..sc.robots.len())
        .map(|k| LocalProblem::from_scenario(sc, k))
        .collect()
}

fn random_controls(p: &LocalProblem, rng: &mut Xoshiro256PlusPlus, scale: f32) -> Vec<f32> {
    (0..p.control_len())
        .map(|_| rng.random_range(-scale..scale))
        .collect()
}

/// A broadcast of random-control rollouts of every robot (CPU reference rollouts).
fn broadcast(probs: &[LocalProblem], rng: &mut Xoshiro256PlusPlus, scale: f32) -> Broadcast {
    Broadcast::new(
        0,
        probs
            .iter()
            .map(|p| {
                BroadcastEntry::new(
                    p.name.clone(),
                    p.footprint,
                    p.rollout_poses(&random_controls(p, rng, scale)),
                )
            })
            .collect(),
    )
}

const WORLDS: [(&str, u64); 5] = [
    ("circ_swap_4.ron", 0),
    ("rect_swap_4.ron", 0),
    ("multi_floor_4.ron", 3),
    ("parking.ron", 1),
    ("rush_hour.ron", 2),
];

fn plan_options(steps: usize, explicit: bool) -> PlanOptions {
    PlanOptions {
        seed: 9,
        steps,
        history_every: 0,
        steps_per_submit: 0,
        explicit_candidates: explicit,
    }
}

#[test]
fn gpu_rollout_of_every_dynamics_model_matches_cpu() {
    let g = gpu();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    // circ: double integrator; rect/parking: bicycle; multi_floor: elevator bicycle and
    // bicycle in one dispatch; rush hour: longitudinal
    for (name, seed) in WORLDS {
        let sc = scenario(name, seed, None, None);
        let probs = problems(&sc);
        for scale in [0.3f32, 2.0, 20.0] {
            let controls: Vec<Vec<f32>> = probs
                .iter()
                .map(|p| random_controls(p, &mut rng, scale))
                .collect();
            let mut plan = GpuPlan::new(&g, &probs, &controls, plan_options(1, false)).unwrap();
            plan.encode_broadcast();
            let snap = plan.snapshot().unwrap();
            let it = Interpreter::new(&plan.tables().words);
            for (k, p) in probs.iter().enumerate() {
                let want = p.rollout_poses(&controls[k]);
                let mirror = it.rollout(k, &controls[k]);
                for (t, pose) in want.iter().enumerate() {
                    let r = &snap.broadcast[(k * sc.horizon + t) * BCAST_FLOATS..][..BCAST_FLOATS];
                    let tol = 1e-3 * (1.0 + pose.x.abs() + pose.y.abs());
                    let ok = (r[4] - pose.x).abs() < tol
                        && (r[5] - pose.y).abs() < tol
                        && (r[6] - pose.theta).abs() < 1e-3 * (1.0 + pose.theta.abs())
                        && (r[7] - pose.z).abs() < 1e-5;
                    assert!(
                        ok,
                        "{name} robot {k} scale {scale} t {t}: gpu {r:?} vs cpu {pose:?}"
                    );
                    let m = &mirror[t * BCAST_FLOATS..][..BCAST_FLOATS];
                    for (a, b) in r.iter().zip(m) {
                        assert!(
                            (a - b).abs() <= 1e-3 * (1.0 + b.abs()),
                            "{name} robot {k} t {t}: gpu {r:?} vs interpreter {m:?}"
                        );
                    }
                }
            }
        }
    }
}

/// Costs of explicit candidates: every term of every world on its own, then all together.
#[test]
fn gpu_each_cost_term_matches_cpu_reference() {
    let g = gpu();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let per_robot = 24;
    let mut flips = 0usize;
    let mut compared = 0usize;
    for (name, seed) in WORLDS {
        let sc = scenario(name, seed, Some(per_robot), None);
        let full = problems(&sc);
        let kinds: Vec<&'static str> = {
            let mut v: Vec<&'static str> = full
                .iter()
                .flat_map(|p| p.costs.iter().map(Term::kind))
                .collect();
            v.sort();
            v.dedup();
            v.push("all");
            v
        };
        for kind in kinds {
            // each robot keeps only the terms of this kind (robots without one get none)
            let probs: Vec<LocalProblem> = full
                .iter()
                .map(|p| {
                    let mut q = p.clone();
                    if kind != "all" {
                        q.costs.retain(|t| t.kind() == kind);
                    }
                    q
                })
                .collect();
            for scale in [0.5f32, 3.0, 20.0] {
                let b = broadcast(&probs, &mut rng, scale);
                let cands: Vec<Vec<Vec<f32>>> = probs
                    .iter()
                    .map(|p| {
                        (0..per_robot)
                            .map(|_| random_controls(p, &mut rng, scale))
                            .collect()
                    })
                    .collect();
                let zeros: Vec<Vec<f32>> =
                    probs.iter().map(|p| vec![0.0; p.control_len()]).collect();
                let mut plan = GpuPlan::new(&g, &probs, &zeros, plan_options(1, true)).unwrap();
                let records = plan.tables().broadcast_records(&b);
                plan.set_broadcast(&records);
                plan.set_candidates(&cands);
                plan.encode_explicit_costs();
                let snap = plan.snapshot().unwrap();
                let s_max = plan.tables().s_max;
                for (k, p) in probs.iter().enumerate() {
                    let others = p.neighbours(&b);
                    // a binary SAT step may flip at exact contact: one collision weight
                    let flip = if matches!(p.footprint, Footprint::Rect { .. }) {
                        p.costs
                            .iter()
                            .filter_map(|t| match t {
                                Term::RobotCollision {
                                    weight, per_robot, ..
                                } => Some(per_robot.values().copied().fold(*weight, f32::max)),
                                _ => None,
                            })
                            .fold(0.0f32, f32::max)
                    } else {
                        0.0
                    };
                    for (s, c) in cands[k].iter().enumerate() {
                        let want = p.candidate_cost(c, &others, &mut WorkCounts::default());
                        let got = snap.costs[k * s_max + s];
                        compared += 1;
                        let tol = 2e-4 * (1.0 + want.abs());
                        if (got - want).abs() > tol {
                            flips += 1;
                            assert!(
                                flip > 0.0 && (got - want).abs() <= 3.0 * flip + tol,
                                "{name} {kind} robot {k} scale {scale} cand {s}: gpu {got} vs cpu {want}"
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(
        flips * 100 <= compared,
        "{flips} of {compared} candidates differ by a contact flip"
    );
    eprintln!("{compared} candidates compared, {flips} contact flips");
}

/// One noisy reverse step on the GPU against the CPU mirror of the same step: the counter
/// RNG regenerated on the host gives the same costs, and the softmax, weighted mean and
/// update of the GPU's costs give the same weights and controls. Robots have different
/// sample counts, dynamics and control dimensions in the same dispatches.
#[test]
fn gpu_softmax_weighted_mean_and_update_match_reference_step() {
    let g = gpu();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for (name, seed) in [
        ("circ_swap_4.ron", 0),
        ("multi_floor_4.ron", 3),
        ("rush_hour.ron", 2),
    ] {
        let sc = scenario(name, seed, None, Some(40));
        let mut probs = problems(&sc);
        for (k, p) in probs.iter_mut().enumerate() {
            p.samples = 70 + 61 * k; // heterogeneous sample counts, not multiples of 64
        }
        let schedule = Schedule::new(40, 1e-5, 0.01);
        for step in [0usize, 20, 38] {
            let params = schedule.step(step);
            let controls: Vec<Vec<f32>> = probs
                .iter()
                .map(|p| random_controls(p, &mut rng, 1.5))
                .collect();
            let b = broadcast(&probs, &mut rng, 1.5);
            let mut plan = GpuPlan::new(&g, &probs, &controls, plan_options(1, false)).unwrap();
            let records = plan.tables().broadcast_records(&b);
            plan.set_broadcast(&records);
            plan.encode_step_without_broadcast(&params);
            let snap = plan.snapshot().unwrap();
            let tables: &Tables = plan.tables();
            for (k, p) in probs.iter().enumerate() {
                let base = k * tables.s_max;
                let gpu_costs = &snap.costs[base..base + p.samples];
                let mirror = reference_step(tables, k, &controls[k], &records, 9, &params, None);
                let mut flips = 0;
                for (a, b) in gpu_costs.iter().zip(&mirror.costs) {
                    if (a - b).abs() > 1e-3 * (1.0 + b.abs()) {
                        flips += 1;
                    }
                }
                assert!(
                    flips * 50 <= p.samples,
                    "{name} step {step} robot {k}: {flips} costs differ from the host RNG mirror"
                );
                let r = reference_step(
                    tables,
                    k,
                    &controls[k],
                    &records,
                    9,
                    &params,
                    Some(gpu_costs),
                );
                for (s, (a, b)) in snap.weights[base..base + p.samples]
                    .iter()
                    .zip(&r.weights)
                    .enumerate()
                {
                    assert!(
                        (a - b).abs() < 1e-5,
                        "{name} robot {k} weight {s}: {a} vs {b}"
                    );
                }
                let (off, len) = tables.ctrl[k];
                for (e, (a, b)) in snap.controls[off..off + len]
                    .iter()
                    .zip(&r.controls)
                    .enumerate()
                {
                    assert!(
                        (a - b).abs() <= 1e-4 * (1.0 + b.abs()),
                        "{name} step {step} robot {k} control {e}: gpu {a} vs reference {b}"
                    );
                }
            }
        }
    }
}

/// Team cost of a plan under the CPU reference: every robot's own cost of its final
/// controls against the others' final rollouts.
fn team_cost(sc: &Scenario, controls: &[Vec<f32>]) -> f32 {
    let probs = problems(sc);
    let b = Broadcast::new(
        0,
        probs
            .iter()
            .zip(controls)
            .map(|(p, u)| BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(u)))
            .collect(),
    );
    probs
        .iter()
        .zip(controls)
        .map(|(p, u)| p.candidate_cost(u, &p.neighbours(&b), &mut WorkCounts::default()))
        .sum()
}

fn end_to_end(name: &str, seed: u64, samples: usize, steps: usize) {
    let g = Arc::new(gpu());
    let mut sc = scenario(name, seed, Some(samples), Some(steps));
    // one-shot plans: a retry would hide a failed plan and sum the device traffic
    sc.attempts = 1;
    let cpu = plan_world(
        &sc,
        PlannerKind::Dmbd,
        Arc::new(CpuBackend::new(2).unwrap()),
    )
    .unwrap();
    let dev = plan_world(&sc, PlannerKind::Dmbd, g).unwrap();
    assert_eq!(cpu.report.backend, "cpu");
    assert_eq!(dev.report.backend, "gpu");
    assert!(
        cpu.validation.success,
        "{name} seed {seed}: CPU plan {:?}",
        cpu.validation
    );
    assert!(
        dev.validation.success,
        "{name} seed {seed}: GPU plan {:?}",
        dev.validation
    );
    let u = |o: &dmbd::experiment::Outcome| -> Vec<Vec<f32>> {
        o.report
            .trajectories
            .iter()
            .map(|t| t.controls.iter().flatten().copied().collect())
            .collect()
    };
    let (c_cpu, c_gpu) = (team_cost(&sc, &u(&cpu)), team_cost(&sc, &u(&dev)));
    eprintln!("{name}: team cost cpu {c_cpu} gpu {c_gpu}");
    // the backends draw different random streams (Philox on the device, xoshiro lanes on
    // the CPU), so whole plans differ (per operation they agree to 1e-4, tested above);
    // end to end both must pass validation with team costs of the same order
    assert!(
        c_gpu <= 2.0 * c_cpu + 1.0 && c_cpu <= 2.0 * c_gpu + 1.0,
        "{name} seed {seed}: team cost cpu {c_cpu} vs gpu {c_gpu}"
    );
    // the device loop: one submit for the whole plan, and only the final controls and
    // the per-step statistics (12 bytes per robot and step) come back
    let r = dev
        .report
        .gpu
        .as_ref()
        .expect("a GPU plan reports its device");
    assert_eq!(r.gpu_submits, 1);
    let n = sc.robots.len();
    let ctrl: usize = sc
        .robots
        .iter()
        .map(|r| r.dynamics.control_dim() * sc.horizon)
        .sum();
    assert_eq!(
        r.gpu_readback_bytes,
        (4 * ctrl + 12 * n * (steps - 1)) as u64
    );
    assert_eq!(r.dispatches, 1 + 4 * (steps as u64 - 1));
    assert_eq!(dev.report.rollouts, cpu.report.rollouts);
}

// End to end, one attempt each, on worlds and sizes where both backends succeed on every
// seed tried (seeds 0–7 measured on lavapipe: all succeed, GPU / CPU team cost 0.96–1.04
// for circ_swap_4 at 128 samples × 40 steps and 0.91–1.12 for rect_swap_4 at 512 × 100),
// asserted on the first four seeds. Parking at a reduced size succeeds on too
// few seeds for either backend to make a fair end-to-end test (seeds 0–4 at 1024 samples,
// 100 steps: the CPU fails one, the GPU three); its costs, weights and updates are compared
// operation by operation above on every shipped world, obstacles included.
#[test]
fn gpu_plans_car_swaps_like_the_cpu() {
    for seed in 0..4 {
        end_to_end("rect_swap_4.ron", seed, 512, 100);
    }
}

#[test]
fn gpu_plans_disc_swaps_like_the_cpu() {
    for seed in 0..4 {
        end_to_end("circ_swap_4.ron", seed, 128, 40);
    }
}

#[test]
fn gpu_plan_keeps_history_only_when_asked() {
    let g = gpu();
    let sc = scenario("rect_swap_2.ron", 1, Some(64), Some(11));
    let mut p = DmbdGpu::new(
        &sc,
        &g,
        DmbdOptions {
            seed: 1,
            history_every: 4,
        },
    )
    .unwrap();
    let r = run(&mut p);
    let h = p.history();
    assert_eq!(h.iter().map(|e| e.0).collect::<Vec<_>>(), [4, 8, 10]);
    assert_eq!(h.last().unwrap().1, r.controls);
    assert_eq!(p.stats().len(), 10);
    let t = p.gpu_report().unwrap();
    assert_eq!(t.gpu_submits, 1);
    let ctrl_bytes = 4 * 2 * 2 * sc.horizon as u64;
    assert_eq!(t.gpu_readback_bytes, ctrl_bytes * 4 + 12 * 2 * 10);
}

#[test]
fn gpu_plan_is_deterministic_and_seeded() {
    let g = Arc::new(gpu());
    let sc = scenario("rect_swap_2.ron", 3, Some(64), Some(8));
    let a = plan_world(&sc, PlannerKind::Dmbd, g.clone()).unwrap();
    let b = plan_world(&sc, PlannerKind::Dmbd, g.clone()).unwrap();
    assert_eq!(
        a.report.trajectories[0].controls,
        b.report.trajectories[0].controls
    );
    let mut sc2 = sc.clone();
    sc2.seed = 4;
    let c = plan_world(&sc2, PlannerKind::Dmbd, g).unwrap();
    assert_ne!(
        a.report.trajectories[0].controls,
        c.report.trajectories[0].controls
    );
}

#[test]
fn baselines_on_a_gpu_backend_run_on_its_host_cpu() {
    let g = Arc::new(gpu());
    let sc = scenario("circ_swap_2.ron", 0, Some(8), Some(3));
    let out = plan_world(&sc, PlannerKind::Mbd, g).unwrap();
    assert_eq!(out.report.backend, "cpu");
    assert!(out.report.gpu.is_none());
}

fn dmbd(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dmbd"));
    c.args(args).current_dir(env!("CARGO_MANIFEST_DIR"));
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

const SMALL: [&str; 9] = [
    "world",
    "circ_swap_2.ron",
    "--samples",
    "32",
    "--steps",
    "6",
    "--json",
    "--dmbd",
    "(profile: paper)",
];

#[test]
fn gpu_backend_refuses_settings_beyond_the_paper_profile() {
    gpu();
    // the default (scale) settings: --backend gpu says why, auto plans on the CPU
    let (code, _, err) = dmbd(&[&SMALL[..7], &["--backend", "gpu"]].concat(), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("paper profile"), "{err}");
    let (code, out, err) = dmbd(&[&SMALL[..7], &["--backend", "auto"]].concat(), &[]);
    assert!(code == 0 || code == 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["backend"], "cpu");
    assert!(
        v["backend_reason"]
            .as_str()
            .unwrap()
            .contains("paper profile"),
        "{v}"
    );
}

#[test]
fn cli_gpu_backend_reports_the_adapter() {
    gpu();
    let (code, out, err) = dmbd(&[&SMALL[..], &["--backend", "gpu"]].concat(), &[]);
    assert!(code == 0 || code == 1, "{code}: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["backend"], "gpu");
    assert!(
        v["gpu"]["adapter"].as_str().is_some_and(|s| !s.is_empty()),
        "{v}"
    );
    assert_eq!(v["gpu"]["gpu_submits"], 1);
    assert!(v["gpu"]["gpu_readback_bytes"].as_u64().unwrap() > 0);
}

#[test]
fn cli_gpu_backend_without_any_adapter_exits_2_naming_what_is_missing() {
    // no DX12 on Linux: no adapter at all
    if !cfg!(target_os = "linux") {
        return;
    }
    let (code, out, err) = dmbd(
        &[&SMALL[..], &["--backend", "gpu"]].concat(),
        &[("WGPU_BACKEND", "dx12")],
    );
    assert_eq!(code, 2, "{out}\n{err}");
    assert!(err.contains("no GPU adapter found"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // auto falls back to the CPU and says so
    let (code, out, err) = dmbd(
        &[&SMALL[..], &["--backend", "auto"]].concat(),
        &[("WGPU_BACKEND", "dx12")],
    );
    assert!(code == 0 || code == 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["backend"], "cpu");
    assert!(
        v["backend_reason"]
            .as_str()
            .unwrap()
            .starts_with("auto: CPU"),
        "{v}"
    );
}

#[test]
fn a_gpu_run_without_a_desktop_session_prints_no_loader_noise() {
    // without XDG_RUNTIME_DIR, Mesa's device-select layer made libwayland print
    // `error: XDG_RUNTIME_DIR is invalid …` twice per run (issue 19)
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args([
            "world",
            "circ_swap_2",
            "--backend",
            "gpu",
            "--dmbd",
            "(profile: paper)",
            "--samples",
            "64",
            "--steps",
            "5",
            "--execute",
            "none",
        ])
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("backend gpu"),
        "the run used the GPU backend"
    );
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}
