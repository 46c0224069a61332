//! The lane kernel against the straightforward reference path: per operation on random
//! candidates for every shipped scenario type, and end to end on a small world.

use std::path::Path;
use std::sync::Arc;

use dmbd::backend::cpu::{CpuBackend, Kernel};
use dmbd::backend::lane_rng::{LaneRng, fill_group, fill_group_portable};
use dmbd::backend::lanes::{L, lane_costs, lane_costs_portable};
use dmbd::cost::Neighbours;
use dmbd::experiment::plan_world;
use dmbd::planner::PlannerKind;
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::settings::Contact;
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::world::{self, Overrides, Scenario};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn scenario(name: &str, seed: u64) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    world::load(&path, seed, &Overrides::default()).unwrap()
}

/// A broadcast of random-control rollouts of every robot.
fn broadcast(sc: &Scenario, rng: &mut Xoshiro256PlusPlus, scale: f32) -> Broadcast {
    let robots = (0..sc.robots.len())
        .map(|k| {
            let p = LocalProblem::from_scenario(sc, k);
            let u: Vec<f32> = (0..p.control_len())
                .map(|_| rng.random_range(-scale..scale))
                .collect();
            BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(&u))
        })
        .collect();
    Broadcast::new(0, robots)
}

/// `L` candidates in the lane layout `[step·m + d][lane]`.
fn interleave(cands: &[Vec<f32>]) -> Vec<f32> {
    let len = cands[0].len();
    let mut lanes = vec![0.0; len * L];
    for (l, c) in cands.iter().enumerate() {
        for (j, &x) in c.iter().enumerate() {
            lanes[j * L + l] = x;
        }
    }
    lanes
}

/// The lane kernel's costs of `cands` (run-time SIMD build) and its work counts, after
/// checking them bit for bit against the portable build.
fn simd_costs(
    p: &LocalProblem,
    cands: &[Vec<f32>],
    others: &Neighbours,
    label: &str,
) -> ([f32; L], WorkCounts) {
    let lanes = interleave(cands);
    let mut c1 = WorkCounts::default();
    let got = lane_costs(p, &lanes, others, &mut c1);
    // the run-time SIMD build (AVX2 / AVX-512 where the CPU has it) is bit-identical to
    // the baseline build
    let mut c0 = WorkCounts::default();
    let base = lane_costs_portable(p, &lanes, others, f32::INFINITY, &mut c0);
    assert_eq!(
        got.map(f32::to_bits),
        base.map(f32::to_bits),
        "{label}: SIMD build differs from the portable one"
    );
    (got, c1)
}

#[test]
fn lane_costs_match_reference_costs_on_random_candidates() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    for (name, seed) in [
        ("circ_swap_4.ron", 0),
        ("rect_swap_4.ron", 0),
        ("multi_floor_4.ron", 3),
        ("parking.ron", 1),
        ("rush_hour.ron", 2),
    ] {
        for contact in CONTACTS {
            let mut sc = scenario(name, seed);
            sc.settings.contact = contact;
            if name == "parking.ron" {
                with_goal_heading(&mut sc);
            }
            for scale in [0.3f32, 2.0, 20.0] {
                let b = broadcast(&sc, &mut rng, scale);
                for k in 0..sc.robots.len() {
                    let mut p = LocalProblem::from_scenario(&sc, k);
                    if name == "parking.ron" {
                        // the repair phase's multipliers (parking's `arrive` term is the
                        // terminal speed term that `speed_scale` weighs)
                        p.goal_scale = 3.0;
                        p.obstacle_scale = 9.0;
                        p.speed_scale = 27.0;
                    }
                    let others = p.neighbours(&b);
                    let len = p.control_len();
                    let cands: Vec<Vec<f32>> = (0..L)
                        .map(|_| (0..len).map(|_| rng.random_range(-scale..scale)).collect())
                        .collect();
                    let (got, c1) = simd_costs(&p, &cands, &others, &format!("{name} robot {k}"));
                    let mut c2 = WorkCounts::default();
                    for (l, c) in cands.iter().enumerate() {
                        let want = p.candidate_cost(c, &others, &mut c2);
                        // binary SAT terms may flip on a rounding difference at exact contact:
                        // allow one collision step of this robot's weight
                        let tol = 1e-5 * (1.0 + want.abs());
                        assert!(
                            (got[l] - want).abs() <= tol,
                            "{name} robot {k} scale {scale} lane {l}: {} vs {want}",
                            got[l]
                        );
                    }
                    assert_eq!(c1.rollouts, c2.rollouts);
                    assert_eq!(c1.rollout_steps, c2.rollout_steps);
                }
            }
        }
    }
}

/// Give every robot with a goal a goal heading and a `GoalHeading` term (issue 16), so the
/// comparison covers that term too.
fn with_goal_heading(sc: &mut Scenario) {
    for (k, r) in sc.robots.iter_mut().enumerate() {
        if r.goal.is_some() {
            r.goal_heading = Some(0.7 * k as f32 - 1.0);
            r.costs.push(dmbd::cost::Term::GoalHeading {
                weight: 120.0,
                last: Some(20),
            });
        }
    }
}

/// The contact models the kernels are compared under: the paper's, the depth terms, and
/// the depth terms with a clearance margin.
const CONTACTS: [Contact; 3] = [
    Contact {
        depth: false,
        margin: 0.0,
    },
    Contact {
        depth: true,
        margin: 0.0,
    },
    Contact {
        depth: true,
        margin: 0.3,
    },
];

#[test]
fn candidate_noise_is_bit_identical_in_every_build() {
    let center: Vec<f32> = (0..401).map(|j| (j as f32 * 0.37).sin() * 3.0).collect();
    for (live, clip) in [(L, None), (5, None), (L, Some([1.0, 0.25]))] {
        let (mut a, mut b) = (LaneRng::new(99), LaneRng::new(99));
        let mut got = vec![0.0f32; center.len() * L];
        let mut want = vec![0.0f32; center.len() * L];
        for _ in 0..3 {
            fill_group(&mut a, &center, 0.8, live, clip, &mut got);
            fill_group_portable(&mut b, &center, 0.8, live, clip, &mut want);
            if let Some([c0, c1]) = clip {
                // even entries within the first limit, odd ones within the second
                assert!(got.chunks(L).enumerate().all(|(j, lanes)| {
                    let c = if j % 2 == 0 { c0 } else { c1 };
                    lanes.iter().all(|x| x.abs() <= c)
                }));
            }
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "SIMD noise differs from the portable build (live {live})"
            );
        }
    }
}

#[test]
fn lane_kernel_plan_matches_reference_plan() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/rect_swap_2.ron");
    let sc = world::load(
        &path,
        5,
        &Overrides {
            samples: Some(100),
            steps: Some(40),
            horizon: None,
            // the paper's 0/1 contacts: the plans of the two kernels stay close (depth
            // terms round differently in the two kernels and let the plans drift apart;
            // the candidate-level test above compares them under every contact model)
            dmbd: Some(dmbd::settings::DmbdFile {
                profile: Some(dmbd::settings::Profile::Paper),
                ..Default::default()
            }),
            no_arrive: false,
        },
    )
    .unwrap();
    let lanes = plan_world(
        &sc,
        PlannerKind::Dmbd,
        Arc::new(CpuBackend::with_kernel(2, Kernel::Lanes).unwrap()),
    )
    .unwrap();
    let refr = plan_world(
        &sc,
        PlannerKind::Dmbd,
        Arc::new(CpuBackend::with_kernel(2, Kernel::Reference).unwrap()),
    )
    .unwrap();
    assert_eq!(lanes.report.rollouts, refr.report.rollouts);
    assert_eq!(lanes.validation.success, refr.validation.success);
    for (a, b) in lanes.poses.iter().zip(&refr.poses) {
        let (pa, pb) = (a.last().unwrap(), b.last().unwrap());
        assert!(
            (pa.x - pb.x).abs() < 0.05 && (pa.y - pb.y).abs() < 0.05,
            "{pa:?} vs {pb:?}"
        );
    }
}

/// `scenario` with every robot's collision terms checked at `k` poses between steps.
fn with_swept(mut sc: Scenario, k: usize) -> Scenario {
    world::set_swept(&mut sc, k).unwrap();
    sc
}

#[test]
fn swept_collision_checks_agree_between_kernels() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let mut changed = 0;
    for (name, k) in [
        ("circ_swap_4.ron", 1),
        ("rect_swap_4.ron", 1),
        ("multi_floor_4.ron", 1),
        ("parking.ron", 1),
        ("parking.ron", 3),
    ] {
        let plain = scenario(name, 3);
        let sc = with_swept(plain.clone(), k);
        for scale in [2.0f32, 20.0] {
            let b = broadcast(&sc, &mut rng, scale);
            for k in 0..sc.robots.len() {
                let p = LocalProblem::from_scenario(&sc, k);
                let p0 = LocalProblem::from_scenario(&plain, k);
                let others = p.neighbours(&b);
                let others0 = p0.neighbours(&b);
                let len = p.control_len();
                let cands: Vec<Vec<f32>> = (0..L)
                    .map(|_| (0..len).map(|_| rng.random_range(-scale..scale)).collect())
                    .collect();
                let (got, _) = simd_costs(&p, &cands, &others, &format!("{name} robot {k}"));
                let mut c2 = WorkCounts::default();
                for (l, c) in cands.iter().enumerate() {
                    let want = p.candidate_cost(c, &others, &mut c2);
                    let tol = 1e-5 * (1.0 + want.abs());
                    assert!(
                        (got[l] - want).abs() <= tol,
                        "{name} robot {k} scale {scale} lane {l}: {} vs {want}",
                        got[l]
                    );
                    // swept checks only ever add penalty
                    let base = p0.candidate_cost(c, &others0, &mut WorkCounts::default());
                    assert!(want >= base - tol, "{want} < {base}");
                    changed += (want > base + tol) as usize;
                }
            }
        }
    }
    assert!(changed > 0, "the swept checks never changed a cost");
}

/// Regression (issue 17): a disc robot's obstacle costs use its floor's height in both
/// CPU kernels and under every contact model. On the upper floor a sphere on the ground
/// floor costs nothing and one on its own floor costs what it costs a disc downstairs.
#[test]
fn disc_robot_on_an_upper_floor_sees_only_its_floors_spheres() {
    let world = |floor: f32, obstacles: &str| {
        let text = format!(
            "World(name: \"disc\", dt: 0.1, horizon: 40, \
             diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
             obstacles: [{obstacles}], elevators: [], robots: [\
             Robot(name: \"d\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
             footprint: Circle(radius: 1.0), start: [-1.5, 0.0, 0.0, 0.0], floor: {floor}, \
             goal: [0.0, 0.0], costs: [ObstacleClearance(weight: 10.0)], \
             samples: 8, temperature: 0.1)], \
             success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
        );
        world::build(
            world::parse(&text, "disc.ron").unwrap(),
            Path::new("disc.ron"),
            0,
        )
        .unwrap()
    };
    let ground = "Obstacle(x: 0.0, y: 0.2, z: 0.0, radius: 1.5)";
    let upper = "Obstacle(x: 0.0, y: 0.2, z: 3.0, radius: 1.5)";
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
    for contact in CONTACTS {
        let costs = |floor: f32, obstacles: &str, cands: &[Vec<f32>]| {
            let mut sc = world(floor, obstacles);
            sc.settings.contact = contact;
            let p = LocalProblem::from_scenario(&sc, 0);
            let others = p.neighbours(&Broadcast::new(0, Vec::new()));
            let (lanes, _) = simd_costs(&p, cands, &others, "disc");
            let reference: Vec<f32> = cands
                .iter()
                .map(|c| p.candidate_cost(c, &others, &mut WorkCounts::default()))
                .collect();
            for (a, b) in lanes.iter().zip(&reference) {
                assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
            }
            reference
        };
        let cands: Vec<Vec<f32>> = (0..L)
            .map(|_| (0..80).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let up_ground = costs(3.0, ground, &cands);
        let up_upper = costs(3.0, upper, &cands);
        let down_ground = costs(0.0, ground, &cands);
        assert!(
            up_ground.iter().all(|&c| c == 0.0),
            "{contact:?}: {up_ground:?}"
        );
        assert!(up_upper.iter().all(|&c| c > 0.0), "{contact:?}");
        assert_eq!(up_upper, down_ground, "{contact:?}");
    }
}

#[test]
fn flop_count_of_a_lone_rollout_is_the_models_count() {
    // no neighbours, no obstacles, infinite bound: the kernel counts exactly the rollout's
    // arithmetic per lane (dynamics, effort, goal and speed terms in their windows)
    use dmbd::backend::flops;
    for name in ["circ_swap_4.ron", "parking.ron", "multi_floor_4.ron"] {
        let sc = scenario(name, 0);
        for k in 0..sc.robots.len() {
            let mut p = LocalProblem::from_scenario(&sc, k);
            p.obstacles.clear();
            p.obstacle_grid = Default::default();
            let lanes = vec![0.1f32; p.control_len() * L];
            let mut c = WorkCounts::default();
            lane_costs(&p, &lanes, &Neighbours::default(), &mut c);
            // (an empty default grid has no cells: no look-ups either)
            assert_eq!(p.obstacle_grid.mask_words(), 0);
            assert_eq!(
                c.flops,
                L as u64 * flops::rollout(&p, p.horizon),
                "{name} robot {k}"
            );
            assert!(c.flops > 0);
        }
    }
}
