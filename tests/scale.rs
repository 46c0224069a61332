//! Planner settings for large teams (issue 14): the `paper` profile is the reference
//! algorithm bit for bit, the broad phase over the broadcast never changes a cost, each
//! robot's own plan check agrees with the global validation, Gauss–Seidel colour groups see
//! the newest broadcast, the repair phase fixes what the schedule left, and starts that
//! already collide are reported as infeasible.

use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::backend::lanes::{L, lane_costs};
use dmbd::cost::Neighbours;
use dmbd::experiment::plan_world;
use dmbd::planner::dmbd::{Dmbd, DmbdOptions};
use dmbd::planner::{Planner, PlannerKind};
use dmbd::problem::{LocalProblem, PlanCheck, WorkCounts};
use dmbd::settings::{DmbdSettings, Repair, Temperature};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::validation::validate_controls;
use dmbd::world::{self, Overrides, Scenario, families};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn scenario(name: &str, seed: u64, samples: usize, steps: usize) -> Scenario {
    world::load(
        &world::resolve(name),
        seed,
        &Overrides {
            samples: Some(samples),
            steps: Some(steps),
            horizon: None,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap()
}

fn backend() -> Arc<CpuBackend> {
    Arc::new(CpuBackend::new(2).unwrap())
}

/// FNV-1a over the bits of every control.
fn hash(controls: &[Vec<f32>]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for x in controls.iter().flatten() {
        for b in x.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

#[test]
fn paper_profile_plans_are_bit_identical_to_the_build_before_the_settings() {
    // hashes printed by commit d45cad4 (before planner settings existed) for the same
    // worlds, seeds and sizes: one attempt, 64 samples, M = 30, two threads; multi_floor_2
    // re-recorded at commit 88b72e9, whose kernels lost their explicit fused multiply-adds
    // (the rounding of the ground-floor cars' obstacle penalty changed; README, Timings);
    // parking without the `arrive` it has had since (the world those hashes were of)
    for (name, seed, want) in [
        ("circ_swap_4", 1, 0x31b1b5ac67b23705u64),
        ("rect_swap_4", 1, 0xd39b86e4e9846cd4),
        ("parking", 2, 0x22bfc6e64293a86c),
        ("rush_hour", 3, 0x607a50f1ee47456b),
        ("multi_floor_2", 1, 0x090e_037f_a2b6_6e84),
        ("circ_swap_20", 0, 0xd559121cc3a773e4),
    ] {
        let mut sc = world::load(
            &world::resolve(name),
            seed,
            &Overrides {
                samples: Some(64),
                steps: Some(30),
                no_arrive: true,
                ..Default::default()
            },
        )
        .unwrap();
        sc.attempts = 1;
        sc.settings = DmbdSettings::paper();
        let o = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
        assert_eq!(hash(&o.controls), want, "{name} seed {seed}");
    }
}

/// A broadcast of random-control rollouts of every robot.
fn random_broadcast(sc: &Scenario, rng: &mut Xoshiro256PlusPlus, scale: f32) -> Broadcast {
    Broadcast::new(
        0,
        (0..sc.robots.len())
            .map(|k| {
                let p = LocalProblem::from_scenario(sc, k);
                let u: Vec<f32> = (0..p.control_len())
                    .map(|_| rng.random_range(-scale..scale))
                    .collect();
                BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(&u))
            })
            .collect(),
    )
}

/// The lane costs of one random lane group against `culled` (with its broad phase) and
/// against the same list tested one by one: asserts bit-identical costs and returns both
/// work counts.
fn against_plain_scan(
    p: &LocalProblem,
    culled: &Neighbours,
    rng: &mut Xoshiro256PlusPlus,
    label: &str,
) -> (WorkCounts, WorkCounts) {
    let plain = Neighbours::plain(culled.list.clone());
    let cand: Vec<f32> = (0..p.control_len() * L)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    let (mut c1, mut c2) = (WorkCounts::default(), WorkCounts::default());
    let a = lane_costs(p, &cand, culled, &mut c1);
    let z = lane_costs(p, &cand, &plain, &mut c2);
    assert_eq!(a.map(f32::to_bits), z.map(f32::to_bits), "{label}");
    (c1, c2)
}

#[test]
fn broadcast_grid_culling_never_changes_a_cost() {
    // the broad phases (the team's centre table for teams of 4 to 64 neighbours, the grid
    // for larger ones) against the plain scan of every neighbour: bit-identical costs and
    // pair checks, on dense and sparse random broadcasts, under the paper's and the
    // default contact models
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for (n, rect) in [
        (6usize, true),
        (14, false),
        (24, true),
        (40, false),
        (70, false),
    ] {
        let mut w = if rect {
            families::rect_swap(n)
        } else {
            families::circ_swap(n)
        };
        w.horizon = 60;
        for paper in [true, false] {
            let mut sc = world::build(w.clone(), std::path::Path::new("generated"), 0).unwrap();
            if paper {
                sc.settings = DmbdSettings::paper();
            }
            for scale in [0.5f32, 4.0] {
                let b = random_broadcast(&sc, &mut rng, scale);
                assert!(b.grid.is_some());
                for k in [0, n / 2, n - 1] {
                    let p = LocalProblem::from_scenario(&sc, k);
                    let culled = p.neighbours(&b);
                    // which broad phase runs
                    assert_eq!(culled.scan_table().is_some(), n <= 64, "N = {n}");
                    assert_eq!(culled.indexed().is_some(), n >= 13, "N = {n}");
                    let (c1, c2) = against_plain_scan(
                        &p,
                        &culled,
                        &mut rng,
                        &format!("N = {n} robot {k} scale {scale}"),
                    );
                    assert_eq!(c1.pair_checks, c2.pair_checks);
                    assert_eq!(c1.pair_tests, c2.pair_tests);
                    // the grid culls at least what the groups' boxes cull
                    assert_eq!(
                        c1.pair_tests + c1.pairs_culled,
                        c2.pair_tests + c2.pairs_culled
                    );
                }
            }
        }
    }
}

#[test]
fn swept_broad_phase_never_changes_a_cost() {
    // with checks between steps: the list's flat table (the step's box test and the box of
    // each neighbour's swept poses, over the whole list at once) against testing the
    // neighbours one by one: bit-identical costs, pair checks and pair tests, on dense and
    // sparse random broadcasts, for swept counts inside and beyond the step's cache of
    // swept poses, teams below and above 64, both contact models
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    let mut checked = 0;
    for (n, rect, swept) in [
        (6usize, true, 1usize),
        (24, false, 3),
        (30, true, 5),
        (70, false, 3),
    ] {
        let mut w = if rect {
            families::rect_swap(n)
        } else {
            families::circ_swap(n)
        };
        w.horizon = 60;
        for paper in [true, false] {
            let mut sc = world::build(w.clone(), std::path::Path::new("generated"), 0).unwrap();
            if paper {
                sc.settings = DmbdSettings::paper();
            }
            world::set_swept(&mut sc, swept).unwrap();
            for scale in [0.5f32, 4.0] {
                let b = random_broadcast(&sc, &mut rng, scale);
                for k in [0, n / 2, n - 1] {
                    let p = LocalProblem::from_scenario(&sc, k);
                    let table = p.neighbours(&b);
                    assert!(table.swept_table.is_some(), "N = {n}");
                    // (the centre table and the grid skip swept neighbours)
                    assert!(table.scan_table().is_none() && table.indexed().is_none());
                    let (c1, c2) = against_plain_scan(
                        &p,
                        &table,
                        &mut rng,
                        &format!("N = {n} robot {k} scale {scale} swept {swept}"),
                    );
                    assert_eq!(c1.pair_checks, c2.pair_checks);
                    assert_eq!(c1.pair_tests, c2.pair_tests);
                    assert_eq!(c1.flops, c2.flops);
                    checked += (c1.pair_checks > 0) as usize;
                }
            }
        }
    }
    // the dense broadcasts put lanes in reach of their neighbours
    assert!(checked > 10, "{checked}");
}

#[test]
fn swept_tracks_are_built_once_per_broadcast_and_shared() {
    // every observer's swept neighbours share the broadcast entry's tracks (built once),
    // and those are the blends of consecutive poses; another swept count is built anew
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(13);
    let mut sc =
        world::build(families::rect_swap(6), std::path::Path::new("generated"), 0).unwrap();
    world::set_swept(&mut sc, 3).unwrap();
    let b = random_broadcast(&sc, &mut rng, 2.0);
    let (p0, p1) = (
        LocalProblem::from_scenario(&sc, 0),
        LocalProblem::from_scenario(&sc, 1),
    );
    let (a, c) = (p0.neighbours(&b), p1.neighbours(&b));
    // robot 2 is the neighbour at list position 1 of robot 0 and of robot 1
    let (na, nc) = (&a.list[1], &c.list[1]);
    assert_eq!((na.index, nc.index), (2, 2));
    assert_eq!(na.swept.len(), 3);
    for (x, y) in na.swept.iter().zip(&nc.swept) {
        assert!(Arc::ptr_eq(&x.track, &y.track));
    }
    let e = &b.robots[2];
    for (k, tracks) in [(3usize, e.swept_tracks(3)), (2, e.swept_tracks(2))] {
        assert_eq!(tracks.len(), k);
        for (j, tr) in tracks.iter().enumerate() {
            let f = (j + 1) as f32 / (k + 1) as f32;
            assert!(tr.z[0].is_nan());
            for i in 1..e.poses.len() {
                let want =
                    e.footprint
                        .place(&dmbd::cost::lerp_pose(&e.poses[i - 1], &e.poses[i], f));
                assert_eq!(tr.centers[i], want.center(), "k {k} j {j} i {i}");
            }
        }
    }
    assert!(Arc::ptr_eq(&e.swept_tracks(3)[0], &na.swept[0].track));
}

#[test]
fn each_robots_own_check_agrees_with_the_validation() {
    // on random plans of every shipped family: the plan passes validation exactly when no
    // robot's own check fails, and a robot's reported contacts are the validation's
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for (name, seed) in [
        ("circ_swap_6", 0),
        ("rect_swap_4", 0),
        ("parking", 1),
        ("rush_hour", 2),
        ("multi_floor_4", 3),
    ] {
        let sc = scenario(name, seed, 8, 3);
        for scale in [0.2f32, 1.0, 5.0] {
            let controls: Vec<Vec<f32>> = (0..sc.robots.len())
                .map(|k| {
                    let len = LocalProblem::from_scenario(&sc, k).control_len();
                    (0..len).map(|_| rng.random_range(-scale..scale)).collect()
                })
                .collect();
            let v = validate_controls(&sc, &controls);
            let b = Broadcast::new(
                0,
                (0..sc.robots.len())
                    .map(|k| {
                        let p = LocalProblem::from_scenario(&sc, k);
                        BroadcastEntry::new(
                            p.name.clone(),
                            p.footprint,
                            p.rollout_poses(&controls[k]),
                        )
                    })
                    .collect(),
            );
            let mut any = false;
            for (k, u) in controls.iter().enumerate() {
                let p = LocalProblem::from_scenario(&sc, k);
                let c = p.check_plan(&b.robots[k].poses, &b, p.checked_final_speed(u));
                any |= c.failed();
                assert_eq!(c.goal_missed, v.goal_reached[k] == Some(false), "{name}");
                assert_eq!(c.moving, v.stopped[k] == Some(false), "{name}");
                let me = &sc.robots[k].name;
                for (j, r) in sc.robots.iter().enumerate() {
                    let pair =
                        v.collisions.contacts.iter().any(|x| {
                            (&x.a == me && x.b == r.name) || (x.a == r.name && &x.b == me)
                        });
                    assert_eq!(c.robots.contains(&j), pair, "{name}: {me} × {}", r.name);
                }
                let obstacle = v
                    .collisions
                    .contacts
                    .iter()
                    .any(|x| &x.a == me && x.b.starts_with("obstacle["));
                assert_eq!(c.obstacles, obstacle, "{name}: {me}");
            }
            assert_eq!(any, !v.success, "{name} scale {scale}");
        }
    }
}

#[test]
fn colour_groups_update_against_the_newest_broadcast() {
    // one step with two colour groups: the even robots update first, against the same
    // broadcast as the Jacobi step, so their controls are the Jacobi step's; the odd ones
    // see the even ones' new trajectories, so theirs differ where they interact
    let mut sc = scenario("circ_swap_20", 0, 64, 20);
    sc.settings = DmbdSettings::paper();
    // soft weights, so that any change in a robot's costs moves its mean
    sc.settings.temperature = Temperature::TargetEss {
        ess: 30.0,
        floor: false,
    };
    let one_step = |sc: &Scenario| {
        let mut p = Dmbd::new(
            sc,
            backend(),
            DmbdOptions {
                seed: 0,
                history_every: 0,
            },
        );
        p.step();
        p.controls()
    };
    let jacobi = one_step(&sc);
    sc.settings.colours = 2;
    let gauss_seidel = one_step(&sc);
    for k in (0..20).step_by(2) {
        assert_eq!(jacobi[k], gauss_seidel[k], "robot {k}");
    }
    let changed = (1..20)
        .step_by(2)
        .filter(|&k| jacobi[k] != gauss_seidel[k])
        .count();
    assert!(changed >= 3, "{changed} of the 10 odd robots changed");
}

#[test]
fn repair_phase_fixes_plans_the_schedule_left_failing() {
    // small plans of the paper's schedule that fail validation; the same plans followed
    // by the repair phase pass more often, and a plan that passes ends the phase at once
    let mut failed = 0;
    let mut repaired = 0;
    for seed in 0..6 {
        let mut sc = scenario("rect_swap_4", seed, 64, 40);
        sc.attempts = 1;
        sc.settings = DmbdSettings::paper();
        let before = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
        sc.settings.repair = Repair {
            rounds: 10,
            steps: 20,
            growth: 3.0,
            yield_by_index: false,
            uniform: false,
            swept: 3,
            patience: 0,
            restart_stalled: 0,
            deepen: 0,
            deepen_while_failing: false,
            sweep_as_check: false,
            temperature: None,
            relax: 1.0,
            relax_in_the_way: false,
            relax_in_contact: false,
        };
        let after = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
        let extra = after.report.repair_steps.unwrap();
        let log = &after.report.repair_failing;
        if before.validation.success {
            // nothing to repair: the same plan, no extra step, one check that found nothing
            assert_eq!(extra, 0);
            assert_eq!(log, &[0]);
            assert_eq!(hash(&before.controls), hash(&after.controls));
        } else {
            failed += 1;
            assert!(extra > 0 && extra <= 200);
            // one check before each round that ran; only the last may find no failure
            assert_eq!(log.len(), extra / 20 + usize::from(log.last() == Some(&0)));
            assert!(log[0] > 0 && log[0] <= 4, "{log:?}");
            assert!(log[..log.len() - 1].iter().all(|&n| n > 0), "{log:?}");
            repaired += usize::from(after.validation.success);
            // with patience the phase ends at the first check that finds it stalled: the
            // same checks up to there (the plans are the same until then), none after
            sc.settings.repair.patience = 1;
            let early = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
            let e = &early.report.repair_failing;
            let r = sc.settings.repair;
            assert!(
                e.len() <= log.len() && e[..] == log[..e.len()],
                "{e:?} {log:?}"
            );
            assert!((1..e.len()).all(|k| !r.stalled(&e[..k])), "{e:?}");
            assert!(
                e.len() == log.len() || r.stalled(e),
                "stopped without a stall: {e:?} of {log:?}"
            );
        }
    }
    assert!(failed > 0, "the sizes must leave some plans to repair");
    assert!(
        repaired * 2 >= failed,
        "repair fixed {repaired} of {failed} failing plans"
    );
}

#[test]
fn repair_rounds_weight_by_their_own_temperature_rule() {
    // the main phase adapts λ to an ESS of 5, the repair rounds to an ESS of 2: every
    // statistic of the schedule's steps is near 5, every robot that updates in a repair
    // step near 2 (a robot that does not update keeps its last statistic); with no rule
    // of their own the repair steps keep 5
    let target = |ess| Temperature::TargetEss { ess, floor: false };
    let near = |x: f32, t: f32| (x - t).abs() <= 0.1 * t + 1e-3;
    let run = |seed: u64, repair_rule: Option<Temperature>| {
        let mut sc = scenario("rect_swap_4", seed, 64, 20);
        sc.attempts = 1;
        sc.settings = DmbdSettings::paper();
        sc.settings.temperature = target(5.0);
        sc.settings.repair = Repair {
            rounds: 3,
            steps: 5,
            growth: 3.0,
            swept: 3,
            temperature: repair_rule,
            ..Repair::default()
        };
        let mut p = Dmbd::new(
            &sc,
            backend(),
            DmbdOptions {
                seed,
                history_every: 0,
            },
        );
        while !p.finished() {
            p.step();
        }
        p.stats()
    };
    let mut seen = 0;
    for seed in 0..6 {
        let stats = run(seed, Some(target(2.0)));
        // the schedule's M − 1 steps (M = 20), one statistics row each
        let main = 20 - 1;
        if stats.len() == main {
            continue; // passed its first check: no repair step
        }
        for row in &stats[..main] {
            assert!(row.iter().all(|s| near(s.ess, 5.0)), "{row:?}");
        }
        for w in stats[main - 1..].windows(2) {
            for (before, now) in w[0].iter().zip(&w[1]) {
                assert!(
                    near(now.ess, 2.0) || now == before,
                    "{now:?} after {before:?}"
                );
            }
            assert!(w[1].iter().any(|s| near(s.ess, 2.0)), "{:?}", w[1]);
        }
        let same = run(seed, None);
        assert!(same.iter().flatten().all(|s| near(s.ess, 5.0)));
        seen += 1;
    }
    assert!(seen > 0, "the sizes must leave some plans to repair");
}

#[test]
fn deepened_repair_rounds_run_as_deep_as_their_deepest_robot() {
    // robot 0's goal is out of reach, so it fails every check and repairs every round; a
    // round runs from the deepest restart among the robots that repair it, which is robot
    // 0's (the longest streak): `steps` doubled once per `deepen` rounds in a row
    let mut sc = scenario("rect_swap_4", 3, 64, 40);
    sc.attempts = 1;
    sc.robots[0].goal = Some([1000.0, 0.0, 0.0]);
    let mut run = |deepen: usize| {
        sc.settings = DmbdSettings::paper();
        sc.settings.repair = Repair {
            rounds: 4,
            steps: 4,
            growth: 3.0,
            yield_by_index: false,
            uniform: false,
            swept: 3,
            patience: 0,
            restart_stalled: 0,
            deepen,
            deepen_while_failing: false,
            sweep_as_check: false,
            temperature: None,
            relax: 1.0,
            relax_in_the_way: false,
            relax_in_contact: false,
        };
        let out = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
        assert!(!out.validation.success);
        // a check before every round, each finding robot 0 still failing
        assert_eq!(out.report.repair_failing.len(), 4);
        assert!(out.report.repair_failing.iter().all(|&n| n >= 1));
        (out.report.repair_steps.unwrap(), hash(&out.controls))
    };
    let (flat, flat_plan) = run(0);
    assert_eq!(flat, 4 * 4);
    assert_eq!(run(1).0, 4 + 8 + 16 + 32);
    assert_eq!(run(2).0, 4 + 4 + 8 + 8);
    // deepening changes nothing until a robot has repaired `deepen` rounds in a row: with
    // more rounds in a row than the phase has, the plan is the undeepened one
    let (same, same_plan) = run(5);
    assert_eq!((same, same_plan), (flat, flat_plan));
}

#[test]
fn a_stalled_team_restarts_every_robot_from_the_first_noise_level() {
    // robot 0's goal is out of reach, so some robot fails every check and the phase runs
    // all its rounds; with `restart_stalled` a round after a stall runs from the first
    // noise level for every robot, the others as shallow as before
    let mut sc = scenario("rect_swap_4", 3, 64, 40);
    sc.attempts = 1;
    sc.robots[0].goal = Some([1000.0, 0.0, 0.0]);
    let mut run = |restart_stalled: usize| {
        sc.settings = DmbdSettings::paper();
        sc.settings.repair = Repair {
            rounds: 8,
            steps: 4,
            growth: 3.0,
            swept: 3,
            restart_stalled,
            ..Repair::default()
        };
        let out = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
        assert!(!out.validation.success);
        let repair = out.report.repair_steps.unwrap();
        let reverse = out.report.denoising_steps - repair;
        (
            repair,
            reverse,
            out.report.repair_failing.clone(),
            hash(&out.controls),
        )
    };
    let (flat, _, _, flat_plan) = run(0);
    assert_eq!(flat, 8 * 4);
    let (steps, reverse, failing, plan) = run(2);
    assert_eq!(failing.len(), 8, "a check before every round");
    // replay the rule on the checks: after check i, round i restarts when the checks since
    // the last restart stalled
    let rule = Repair {
        restart_stalled: 2,
        ..Repair::default()
    };
    let (mut from, mut expected, mut restarts) = (0, 0, 0);
    for i in 0..failing.len() {
        if rule.restarts(&failing[from..=i]) {
            from = i + 1;
            expected += reverse;
            restarts += 1;
        } else {
            expected += 4;
        }
    }
    assert!(restarts >= 1, "{failing:?}");
    assert_eq!(steps, expected, "{failing:?}");
    assert_ne!(plan, flat_plan);
    // no stall of that length within the phase: the plan of the phase without restarts
    let (same, _, _, same_plan) = run(20);
    assert_eq!((same, same_plan), (flat, flat_plan));
}

#[test]
fn a_start_that_already_collides_is_reported_infeasible() {
    // parking seed 43 draws the blue car overlapping a parked car (obstacle)
    let mut sc = scenario("parking", 43, 16, 3);
    sc.attempts = 1;
    let o = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
    assert!(
        o.report
            .infeasible_start
            .iter()
            .any(|c| c.starts_with("blue × obstacle[")),
        "{:?}",
        o.report.infeasible_start
    );
    assert!(!o.validation.success);
    let sc = scenario("parking", 0, 16, 3);
    let o = plan_world(&sc, PlannerKind::Dmbd, backend()).unwrap();
    assert!(o.report.infeasible_start.is_empty());
}

#[test]
fn large_swaps_have_room_for_their_team() {
    // beyond the paper's grid the start circle grows: no two starts closer than the
    // bodies plus the paper's buffer, and the horizon covers the crossing
    for n in [21usize, 50, 100] {
        let sc =
            world::build(families::circ_swap(n), std::path::Path::new("generated"), 0).unwrap();
        let p: Vec<(f32, f32)> = sc.robots.iter().map(|r| (r.start[0], r.start[1])).collect();
        let closest = p
            .iter()
            .enumerate()
            .flat_map(|(i, a)| p[i + 1..].iter().map(move |b| (a.0 - b.0).hypot(a.1 - b.1)))
            .fold(f32::INFINITY, f32::min);
        assert!(closest > 3.25, "circ_swap_{n}: starts {closest} m apart");
        let across = 2.0 * p[0].0.hypot(p[0].1);
        assert!(sc.horizon as f32 * sc.dt * 5.0 > across, "circ_swap_{n}");
    }
    let sc = world::build(
        families::rect_swap(50),
        std::path::Path::new("generated"),
        0,
    )
    .unwrap();
    assert!(dmbd::validation::initial_overlaps(&sc).is_empty());
}

#[test]
fn multipliers_raise_only_the_weights_of_what_a_robot_touches() {
    let sc = scenario("circ_swap_4", 0, 8, 3);
    let mut p = LocalProblem::from_scenario(&sc, 0);
    let check = PlanCheck {
        goal_missed: true,
        moving: false,
        robots: vec![2],
        obstacles: true,
        outside: false,
        between_steps: false,
    };
    p.raise_multipliers(&check, 3.0, false, 4);
    assert_eq!(p.pair_scale, vec![1.0, 1.0, 3.0, 1.0]);
    assert_eq!(p.obstacle_scale, 3.0);
    // a body beyond its walls raises the same (static geometry) multiplier
    let walls = PlanCheck {
        outside: true,
        ..Default::default()
    };
    p.raise_multipliers(&walls, 3.0, false, 4);
    assert_eq!(p.obstacle_scale, 9.0);
    assert_eq!(p.pair_scale, vec![1.0, 1.0, 3.0, 1.0]);
    // goals are the repair phase's business, not the contact multipliers'
    assert_eq!(p.goal_scale, 1.0);
    assert_eq!(p.speed_scale, 1.0);
    // the repair phase's: a missed goal raises the goal weights, a plan ending too fast
    // its terminal speed terms', and neither the contact multipliers
    let mut e = LocalProblem::from_scenario(&sc, 0);
    e.raise_end_multipliers(&check, 3.0);
    assert_eq!((e.goal_scale, e.speed_scale), (3.0, 1.0));
    let moving = PlanCheck {
        moving: true,
        ..Default::default()
    };
    e.raise_end_multipliers(&moving, 3.0);
    assert_eq!((e.goal_scale, e.speed_scale), (3.0, 3.0));
    e.raise_end_multipliers(&moving, 1.0);
    assert_eq!(e.speed_scale, 3.0);
    assert_eq!((e.obstacle_scale, e.pair_scale.is_empty()), (1.0, true));
    let b = random_broadcast(&sc, &mut Xoshiro256PlusPlus::seed_from_u64(1), 1.0);
    let n = p.neighbours(&b);
    let w: Vec<(usize, f32)> = n.iter().map(|x| (x.index, x.weight)).collect();
    assert_eq!(w, vec![(1, 75.0), (2, 225.0), (3, 75.0)]);
    for _ in 0..20 {
        p.raise_multipliers(&check, 3.0, false, 4);
    }
    assert_eq!(p.pair_scale[2], dmbd::settings::MAX_MULTIPLIER);
    // `uniform`: an overlap with any robot raises the weight of every robot alike, and
    // no overlap raises none
    let mut q = LocalProblem::from_scenario(&sc, 0);
    q.raise_multipliers(&check, 3.0, true, 4);
    assert_eq!(q.pair_scale, vec![3.0; 4]);
    q.raise_multipliers(&walls, 3.0, true, 4);
    assert_eq!(q.pair_scale, vec![3.0; 4]);
    assert_eq!(q.obstacle_scale, 9.0);
    let w: Vec<f32> = q.neighbours(&b).iter().map(|x| x.weight).collect();
    assert_eq!(w, vec![225.0; 3]);
    // the settings' multipliers: due every `every` steps from `start` on
    let m = dmbd::settings::Multipliers {
        every: 10,
        start: 0.5,
        growth: 1.5,
        persist: 1,
    };
    let due: Vec<usize> = (0..100).filter(|&s| m.due(s, 100)).collect();
    assert_eq!(due, vec![59, 69, 79, 89, 99]);
}

#[test]
fn persistent_contacts_keep_only_contacts_seen_at_the_last_checks_in_a_row() {
    let sc = scenario("circ_swap_4", 0, 8, 3);
    let mut p = LocalProblem::from_scenario(&sc, 0);
    let seen = |robots: Vec<usize>, obstacles: bool| PlanCheck {
        goal_missed: true,
        robots,
        obstacles,
        ..Default::default()
    };
    // persist 1: every contact of the check, and nothing but contacts
    let c = p.persistent_contacts(&seen(vec![1, 2], true), 1, 4);
    assert_eq!(
        (c.robots, c.obstacles, c.goal_missed),
        (vec![1, 2], true, false)
    );
    // persist 2: robot 2 and the obstacle were seen at the check before, robot 3 was not
    let mut p = LocalProblem::from_scenario(&sc, 0);
    let c = p.persistent_contacts(&seen(vec![1, 2], true), 2, 4);
    assert_eq!((c.robots.len(), c.obstacles), (0, false));
    let c = p.persistent_contacts(&seen(vec![2, 3], true), 2, 4);
    assert_eq!((c.robots, c.obstacles), (vec![2], true));
    // a check without robot 2 resets its streak; robot 3's goes on
    let c = p.persistent_contacts(&seen(vec![3], false), 2, 4);
    assert_eq!((c.robots, c.obstacles), (vec![3], false));
    let c = p.persistent_contacts(&seen(vec![2, 3], true), 2, 4);
    assert_eq!((c.robots.clone(), c.obstacles), (vec![3], false));
    // raising by the reduced check leaves the weights of the passing contacts alone
    p.raise_multipliers(&c, 2.0, false, 4);
    assert_eq!(p.pair_scale, vec![1.0, 1.0, 1.0, 2.0]);
    assert_eq!(p.obstacle_scale, 1.0);
}

#[test]
fn relaxed_collision_weights_fall_by_the_factor_to_their_floor_and_rise_on_contact() {
    let sc = scenario("circ_swap_4", 0, 8, 3);
    let mut p = LocalProblem::from_scenario(&sc, 1);
    // factor 1: nothing changes, not even the multipliers' length
    p.relax_collisions(1.0, 4, |_| true);
    assert!(p.pair_scale.is_empty());
    // every robot the predicate admits, never the robot itself
    p.relax_collisions(4.0, 4, |j| j != 3);
    assert_eq!(p.pair_scale, vec![0.25, 1.0, 0.25, 1.0]);
    let b = random_broadcast(&sc, &mut Xoshiro256PlusPlus::seed_from_u64(1), 1.0);
    let w: Vec<(usize, f32)> = p
        .neighbours(&b)
        .iter()
        .map(|x| (x.index, x.weight))
        .collect();
    assert_eq!(w, vec![(0, 18.75), (2, 18.75), (3, 75.0)]);
    // never below 1/MAX_MULTIPLIER, however often
    for _ in 0..20 {
        p.relax_collisions(4.0, 4, |_| true);
    }
    let floor = 1.0 / dmbd::settings::MAX_MULTIPLIER;
    assert_eq!(p.pair_scale, vec![floor, 1.0, floor, floor]);
    // a contact raises the touched robot's weight again by the growth
    let check = PlanCheck {
        robots: vec![2],
        ..Default::default()
    };
    p.raise_multipliers(&check, 3.0, false, 4);
    assert_eq!(p.pair_scale[2], floor * 3.0);
}

#[test]
fn a_blocked_robot_relaxes_only_the_robots_near_its_straight_run_to_the_goal() {
    use dmbd::math::Pose;
    let sc = scenario("circ_swap_4", 0, 8, 3);
    let mut p = LocalProblem::from_scenario(&sc, 1);
    p.goal = [10.0, 0.0, 0.0];
    let r = p.footprint.bounding_radius();
    let at = |x: f32, y: f32, z: f32| Pose {
        x,
        y,
        theta: 0.0,
        z,
    };
    // the robot stops at x = 4, 6 m short of its goal at (10, 0)
    let own: Vec<Pose> = (0..5).map(|i| at(i as f32, 0.0, 0.0)).collect();
    let entry = |k: usize, poses: Vec<Pose>| {
        let q = LocalProblem::from_scenario(&sc, k);
        BroadcastEntry::new(q.name.clone(), q.footprint, poses)
    };
    let reach = r + LocalProblem::from_scenario(&sc, 0)
        .footprint
        .bounding_radius();
    let b = Broadcast::new(
        0,
        vec![
            // parked in the lane at one step only, just within reach of the segment
            entry(
                0,
                vec![
                    at(20.0, 20.0, 0.0),
                    at(7.0, 0.99 * reach, 0.0),
                    at(20.0, 20.0, 0.0),
                ],
            ),
            // the robot itself: never in its own way
            entry(1, own.clone()),
            // beside the lane, just out of reach, and beyond the goal's end of the segment
            entry(
                2,
                vec![
                    at(7.0, -1.01 * reach, 0.0),
                    at(10.0 + 1.01 * reach, 0.0, 0.0),
                ],
            ),
            // on the segment, but on another floor
            entry(3, vec![at(6.0, 0.0, 3.0)]),
        ],
    );
    assert_eq!(p.in_the_way(&own, &b), vec![0]);
    // behind the robot's last pose counts only within reach of that pose
    let behind = Broadcast::new(
        0,
        vec![
            entry(0, vec![at(4.0 - 0.99 * reach, 0.0, 0.0)]),
            entry(1, own.clone()),
            entry(2, vec![at(4.0 - 1.01 * reach, 0.0, 0.0)]),
            entry(3, vec![at(4.0, 0.0, 3.0)]),
        ],
    );
    assert_eq!(p.in_the_way(&own, &behind), vec![0]);
    // no goal, or no plan: no robot is in the way
    assert!(p.in_the_way(&[], &b).is_empty());
    p.has_goal = false;
    assert!(p.in_the_way(&own, &b).is_empty());
    p.has_goal = true;

    // the repair's relax after a check: targeted, only a robot that touches nothing and
    // misses its goal relaxes, and only its weight of the robot in its way
    let targeted = Repair {
        relax: 3.0,
        relax_in_the_way: true,
        ..Repair::default()
    };
    let check = |robots: Vec<usize>, obstacles: bool, goal_missed: bool| PlanCheck {
        goal_missed,
        robots,
        obstacles,
        ..Default::default()
    };
    let relaxed = |repair: &Repair, c: &PlanCheck, b: &Broadcast| {
        let mut q = p.clone();
        q.relax_if_blocked(c, repair, &own, b);
        q.pair_scale
    };
    let third = 1.0 / 3.0;
    assert_eq!(
        relaxed(&targeted, &check(vec![], false, true), &b),
        vec![third, 1.0, 1.0, 1.0]
    );
    for c in [
        check(vec![], true, true),
        check(vec![2], false, true),
        check(vec![], false, false),
    ] {
        assert!(
            relaxed(&targeted, &c, &b).iter().all(|&m| m == 1.0),
            "{c:?}"
        );
    }
    // a moving obstacle in the way never yields
    let mut scripted = b.clone();
    scripted.robots[0].moving = true;
    assert!(
        relaxed(&targeted, &check(vec![], false, true), &scripted)
            .iter()
            .all(|&m| m == 1.0)
    );
    // untargeted: an obstacle contact does not stop it, and every other robot yields
    let every = Repair {
        relax_in_the_way: false,
        ..targeted
    };
    assert_eq!(
        relaxed(&every, &check(vec![], true, true), &b),
        vec![third, 1.0, third, third]
    );
    // relax 1: never
    let off = Repair {
        relax: 1.0,
        ..targeted
    };
    assert!(relaxed(&off, &check(vec![], false, true), &b).is_empty());

    // the multipliers after a check: contacts raise (×3), a blocked robot relaxes (÷3);
    // with `relax_in_contact` touching the robot in its way no longer stops the relax, nor
    // raises that weight, while a contact with a robot not in its way still raises it
    let updated = |repair: &Repair, c: &PlanCheck| {
        let mut q = p.clone();
        q.update_multipliers(c, repair, &own, &b);
        q.pair_scale
    };
    let raising = Repair {
        growth: 3.0,
        ..targeted
    };
    let pressing = Repair {
        relax_in_contact: true,
        ..raising
    };
    assert_eq!(
        updated(&pressing, &check(vec![0], false, true)),
        vec![third, 1.0, 1.0, 1.0]
    );
    assert_eq!(
        updated(&pressing, &check(vec![0, 2], false, true)),
        vec![third, 1.0, 3.0, 1.0]
    );
    assert_eq!(
        updated(&pressing, &check(vec![], false, true)),
        vec![third, 1.0, 1.0, 1.0]
    );
    // without it, or at its goal, or touching an obstacle: the contact raises, no relax
    for (repair, c) in [
        (&raising, check(vec![0], false, true)),
        (&pressing, check(vec![0], false, false)),
        (&pressing, check(vec![0], true, true)),
    ] {
        assert_eq!(updated(repair, &c), vec![3.0, 1.0, 1.0, 1.0], "{c:?}");
    }
    // `relax_in_contact` acts only with the targeted relax
    let untargeted = Repair {
        relax_in_the_way: false,
        ..pressing
    };
    assert_eq!(
        updated(&untargeted, &check(vec![0], false, true)),
        vec![3.0, 1.0, 1.0, 1.0]
    );
}

#[test]
fn the_terminal_speed_multiplier_weighs_only_the_windowed_speed_terms() {
    // parking's `arrive` appends a terminal speed term (`Speed` over the last 12 steps) to
    // the world's own whole-horizon `Speed` term; the repair phase's `speed_scale` (raised
    // while a robot's plan ends faster than the final-speed tolerance) weighs the first only
    let load = |no_arrive| {
        world::load(
            &world::resolve("parking"),
            1,
            &Overrides {
                no_arrive,
                ..Overrides::default()
            },
        )
        .unwrap()
    };
    let (with, without) = (load(false), load(true));
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for k in 0..with.robots.len() {
        let mut p = LocalProblem::from_scenario(&with, k);
        let q = LocalProblem::from_scenario(&without, k);
        assert_eq!(p.speed_scale, 1.0);
        let u: Vec<f32> = (0..p.control_len())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut counts = WorkCounts::default();
        let base = q.candidate_cost(&u, &[], &mut counts);
        let terminal = p.candidate_cost(&u, &[], &mut counts) - base;
        assert!(terminal > 0.0, "robot {k}: the plan ends moving");
        p.speed_scale = 27.0;
        let raised = p.candidate_cost(&u, &[], &mut counts) - base;
        assert!(
            (raised - 27.0 * terminal).abs() <= 1e-3 * raised,
            "robot {k}: {raised} against 27 × {terminal}"
        );
    }
}
