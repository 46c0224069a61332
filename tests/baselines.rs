//! The centralised baselines (MBD, CEM, MPPI, D4orm; SPEC §3) on tiny worlds: they lower
//! the team cost, solve the two-robot circle swap, are deterministic for any thread count,
//! count their work, stream their samples, and refuse worlds without a team cost.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::planner::cem::Cem;
use dmbd::planner::d4orm::D4orm;
use dmbd::planner::joint::{TeamCost, TeamScratch};
use dmbd::planner::mbd::Mbd;
use dmbd::planner::mppi::Mppi;
use dmbd::planner::{Planner, PlannerError, PlannerKind, RunResult, build, run};
use dmbd::problem::WorkCounts;
use dmbd::validation::{Validation, final_speeds, rollout_team, team_poses, validate};
use dmbd::world::{self, Overrides, Scenario};

const BASELINES: [PlannerKind; 4] = [
    PlannerKind::Mbd,
    PlannerKind::Cem,
    PlannerKind::Mppi,
    PlannerKind::D4orm,
];

/// A shipped world with M = `steps`, S_c = `samples_central` (and, optionally, T).
fn scenario(name: &str, seed: u64, samples_central: usize, steps: usize) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    let mut sc = world::load(
        &path,
        seed,
        &Overrides {
            samples: None,
            steps: Some(steps),
            horizon: None,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap();
    sc.set_samples_central(samples_central).unwrap();
    sc
}

fn plan(
    kind: PlannerKind,
    sc: &Scenario,
    seed: u64,
    threads: usize,
) -> (RunResult, Box<dyn Planner>) {
    let backend = Arc::new(CpuBackend::new(threads).unwrap());
    let mut p = build(kind, sc, backend, seed).unwrap();
    let r = run(p.as_mut());
    (r, p)
}

fn check(sc: &Scenario, controls: &[Vec<f32>]) -> Validation {
    let states = rollout_team(sc, controls);
    validate(sc, &team_poses(sc, &states), &final_speeds(sc, &states))
}

fn team_cost(sc: &Scenario, controls: &[Vec<f32>]) -> f32 {
    let team = TeamCost::new(sc, sc.centralised.as_ref().unwrap());
    team.cost(
        &controls.concat(),
        &mut TeamScratch::default(),
        &mut WorkCounts::default(),
    )
}

#[test]
fn every_baseline_lowers_the_team_cost() {
    // 256 samples: CEM keeps 5 elites (with 1 it collapses to σ = 1e-5 at once)
    let sc = scenario("circ_swap_4.ron", 0, 256, 12);
    let zero_cost = team_cost(&sc, &vec![vec![0.0; sc.horizon * 2]; 4]);
    for kind in BASELINES {
        let (r, p) = plan(kind, &sc, 0, 2);
        let stats = p.stats();
        assert_eq!(stats.len(), r.iterations, "{kind:?}");
        assert!(stats.iter().all(|s| s.len() == 4));
        let (first, last) = (stats[0][0].best_cost, stats.last().unwrap()[0].best_cost);
        assert!(
            last < 0.8 * first,
            "{kind:?}: best sample cost {first} -> {last}"
        );
        let plan_cost = team_cost(&sc, &r.controls);
        assert!(
            plan_cost < 0.8 * zero_cost,
            "{kind:?}: plan {plan_cost} vs standing still {zero_cost}"
        );
    }
}

#[test]
fn every_baseline_solves_the_two_robot_circle_swap() {
    // reduced from S_c = 1000, M = 150; all pass for seeds 0..4 with margin (goal errors
    // ≤ 1.1 m of the 2.5 m tolerance, no contact)
    let cases = [
        (PlannerKind::Mbd, 128, 60),
        (PlannerKind::Cem, 256, 30),
        (PlannerKind::Mppi, 256, 60),
        (PlannerKind::D4orm, 128, 30),
    ];
    for (kind, samples, steps) in cases {
        let sc = scenario("circ_swap_2.ron", 0, samples, steps);
        let (r, _) = plan(kind, &sc, 0, 2);
        let v = check(&sc, &r.controls);
        assert!(v.success, "{kind:?}: {v:?}");
        assert_eq!(v.collisions.robot_robot, 0);
        assert!(r.counts.pair_checks > 0, "{kind:?}: samples meet mid-swap");
    }
}

#[test]
fn plans_are_identical_for_any_thread_count() {
    // 100 samples: one full chunk of 64 and a partial one
    for (world, steps) in [("circ_swap_4.ron", 6), ("multi_floor_2.ron", 4)] {
        let sc = scenario(world, 1, 100, steps);
        for kind in BASELINES {
            let (a, pa) = plan(kind, &sc, 3, 1);
            let (b, pb) = plan(kind, &sc, 3, 2);
            let (c, _) = plan(kind, &sc, 3, 3);
            assert_eq!(pa.threads(), 1);
            assert_eq!(pb.threads(), 2);
            assert_eq!(a.controls, b.controls, "{world} {kind:?}");
            assert_eq!(a.controls, c.controls, "{world} {kind:?}");
            assert_eq!(a.counts, b.counts, "{world} {kind:?}");
            assert_eq!(pa.stats(), pb.stats(), "{world} {kind:?}");
            let (d, _) = plan(kind, &sc, 4, 2);
            assert_ne!(
                a.controls, d.controls,
                "{kind:?}: another seed, another plan"
            );
        }
    }
}

#[test]
fn iterations_and_work_counts_follow_the_spec() {
    let sc = scenario("circ_swap_2.ron", 0, 70, 5);
    let n = 2u64;
    let t = sc.horizon as u64;
    for kind in BASELINES {
        let (r, p) = plan(kind, &sc, 0, 2);
        let iters = match kind {
            PlannerKind::Mppi => 5,      // M
            PlannerKind::D4orm => 2 * 4, // Niter · (M − 1)
            _ => 4,                      // M − 1
        };
        assert_eq!(r.iterations, iters, "{kind:?}");
        assert_eq!(p.name(), kind.name());
        assert_eq!(p.backend(), "cpu");
        // every joint sample is N single-robot rollouts of T steps
        assert_eq!(r.counts.rollouts, 70 * n * iters as u64, "{kind:?}");
        assert_eq!(r.counts.rollout_steps, 70 * n * t * iters as u64);
        assert_eq!(r.controls.len(), 2);
        assert!(r.controls.iter().all(|c| c.len() == sc.horizon * 2));
    }
}

#[test]
fn samples_are_streamed_not_stored() {
    // the full circ_swap_20 configuration: S_c = 10 000 joint samples of 20 × 245 × 2
    // controls would be 392 MB; the planners hold a few S_c-long and L-long buffers
    let sc = scenario("circ_swap_20.ron", 0, 10_000, 150);
    let backend = CpuBackend::new(2).unwrap();
    let c = sc.centralised.as_ref().unwrap();
    let materialised = 10_000u64 * 20 * 245 * 2 * 4;
    let peaks = [
        ("mbd", Mbd::new(&sc, c, &backend, 0).peak_memory_bytes()),
        ("cem", Cem::new(&sc, c, &backend, 0).peak_memory_bytes()),
        ("mppi", Mppi::new(&sc, c, &backend, 0).peak_memory_bytes()),
        ("d4orm", D4orm::new(&sc, c, &backend, 0).peak_memory_bytes()),
    ];
    for (name, bytes) in peaks {
        eprintln!("{name}: {bytes} bytes per step with 2 threads (materialised: {materialised})");
        assert!(bytes < 2_000_000, "{name}: {bytes}");
    }
    assert_eq!(Cem::new(&sc, c, &backend, 0).elites(), 200);
}

#[test]
fn worlds_without_a_team_cost_refuse_the_baselines() {
    for name in ["parking.ron", "rush_hour.ron"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name);
        let sc = world::load(&path, 0, &Overrides::default()).unwrap();
        assert!(sc.centralised.is_none());
        let backend = Arc::new(CpuBackend::new(1).unwrap());
        for kind in BASELINES {
            match build(kind, &sc, backend.clone(), 0) {
                Err(PlannerError::NotApplicable { planner, why, .. }) => {
                    assert_eq!(planner, kind.name());
                    assert!(why.contains("centralised"), "{why}");
                }
                Err(e) => panic!("{kind:?} refuses {name} for the wrong reason: {e}"),
                Ok(_) => panic!("{kind:?} must refuse {name}"),
            }
        }
        assert!(build(PlannerKind::Dmbd, &sc, backend, 0).is_ok());
    }
}

#[test]
fn cli_runs_a_baseline_and_refuses_parking() {
    let bin = env!("CARGO_BIN_EXE_dmbd");
    let o = Command::new(bin)
        .args([
            "world",
            "circ_swap_2.ron",
            "--planner",
            "cem",
            "--steps",
            "3",
            "--attempts",
            "1",
            "--json",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["planner"], "cem");
    assert_eq!(r["denoising_steps"], 2);
    assert_eq!(r["rollouts"], 1000 * 2 * 2);
    let o = Command::new(bin)
        .args(["world", "parking.ron", "--planner", "mbd"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("mbd") && err.contains("centralised"), "{err}");
}

#[test]
fn samples_central_override_is_checked() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/circ_swap_2.ron");
    let mut sc = world::load(&path, 0, &Overrides::default()).unwrap();
    assert_eq!(sc.centralised.as_ref().unwrap().samples_central, 1000);
    assert!(sc.set_samples_central(0).is_err());
    // elite_frac 0.02: fewer than 50 samples leave CEM without an elite
    let e = sc.set_samples_central(49).unwrap_err().to_string();
    assert!(e.contains("samples_central"), "{e}");
    assert_eq!(sc.centralised.as_ref().unwrap().samples_central, 1000);
    sc.set_samples_central(50).unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/parking.ron");
    let mut sc = world::load(&path, 0, &Overrides::default()).unwrap();
    assert!(sc.set_samples_central(100).is_err());
}

#[test]
fn bad_centralised_sections_are_rejected_with_the_field() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/circ_swap_2.ron");
    let base = std::fs::read_to_string(&path).unwrap();
    let cases = [
        (
            "samples_central: 1000",
            "samples_central: 0",
            "centralised.samples_central",
        ),
        (
            "elite_frac: 0.02",
            "elite_frac: 0.0001",
            "centralised.elite_frac",
        ),
        (
            "sigma_mppi: 0.1",
            "sigma_mppi: -0.1",
            "centralised.sigma_mppi",
        ),
        (
            "outer_iterations: 2",
            "outer_iterations: 0",
            "centralised.outer_iterations",
        ),
        (
            "pairs_divided_by_n: false,",
            "pairs_divided_by_n: false,\n    replace_terms: [RobotCollision(weight: 1.0)],",
            "centralised.replace_terms[0].RobotCollision",
        ),
        (
            "pairs_divided_by_n: false,",
            "pairs_divided_by_n: false,\n    replace_terms: [Speed(weight: 1.0, last: 999)],",
            "centralised.replace_terms[0].Speed.last",
        ),
        ("samples_central:", "sample_central:", "sample_central"),
    ];
    for (old, new, field) in cases {
        let text = base.replacen(old, new, 1);
        assert_ne!(text, base, "{old}");
        let err = world::parse(&text, "w.ron")
            .and_then(|w| world::build(w, Path::new("w.ron"), 0))
            .unwrap_err()
            .to_string();
        assert!(err.contains(field), "{new}: {err}");
    }
}
