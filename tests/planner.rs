//! Planner integration tests: small worlds planned end to end through the library.

use std::path::Path;
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::planner::dmbd::{Dmbd, DmbdOptions};
use dmbd::planner::{Planner, run};
use dmbd::validation::{final_speeds, rollout_team, team_poses, validate, validate_controls};
use dmbd::world::{self, Overrides, Scenario};

fn scenario(name: &str, seed: u64, samples: usize, steps: usize) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    world::load(
        &path,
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

fn plan(sc: &Scenario, seed: u64, threads: usize) -> (Vec<Vec<f32>>, dmbd::validation::Validation) {
    let backend = Arc::new(CpuBackend::new(threads).unwrap());
    let mut p = Dmbd::new(
        sc,
        backend,
        DmbdOptions {
            seed,
            history_every: 0,
        },
    );
    let r = run(&mut p);
    let total: usize = sc.robots.iter().map(|r| r.samples).sum();
    if sc.settings.repair.rounds == 0 {
        assert_eq!(r.iterations, sc.diffusion.steps - 1);
        assert_eq!(r.counts.rollouts, (total * r.iterations) as u64);
    } else {
        // the repair phase adds steps for the robots that still fail their check
        assert!(r.iterations >= sc.diffusion.steps - 1);
        assert!(r.counts.rollouts <= (total * r.iterations) as u64);
    }
    let states = rollout_team(sc, &r.controls);
    let poses = team_poses(sc, &states);
    let v = validate(sc, &poses, &final_speeds(sc, &states));
    (r.controls, v)
}

#[test]
fn dmbd_two_circular_robots_swap_without_collision() {
    let sc = scenario("circ_swap_2.ron", 0, 128, 60);
    let (_, v) = plan(&sc, 0, 2);
    assert_eq!(v.collisions.robot_robot, 0, "{:?}", v.collisions);
    assert!(v.success, "{v:?}");
    assert!(v.goal_distance.iter().all(|d| d.unwrap() < 2.5));
}

#[test]
fn dmbd_two_cars_swap_without_collision() {
    let sc = scenario("rect_swap_2.ron", 1, 128, 60);
    let (_, v) = plan(&sc, 1, 2);
    assert!(v.success, "{v:?}");
}

#[test]
fn same_seed_gives_identical_plan_for_any_thread_count() {
    // the default settings (adapted temperature, depth contacts, a repair phase) and the
    // paper's
    for paper in [false, true] {
        let mut sc = scenario("rect_swap_4.ron", 3, 96, 12);
        if paper {
            sc.settings = dmbd::settings::DmbdSettings::paper();
        }
        let (a, _) = plan(&sc, 3, 1);
        let (b, _) = plan(&sc, 3, 2);
        let (c, _) = plan(&sc, 3, 3);
        assert_eq!(a, b);
        assert_eq!(a, c);
        let (d, _) = plan(&sc, 4, 2);
        assert_ne!(a, d, "a different seed must give a different plan");
    }
}

#[test]
fn dmbd_steps_denoise_towards_lower_cost() {
    // the best candidate cost of the last step is far below the first step's
    let sc = scenario("circ_swap_4.ron", 0, 64, 40);
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let mut p = Dmbd::new(&sc, backend, DmbdOptions::default());
    run(&mut p);
    let stats = p.stats();
    for k in 0..4 {
        let (first, last) = (stats[0][k].best_cost, stats.last().unwrap()[k].best_cost);
        assert!(last < 0.5 * first, "robot {k}: {first} -> {last}");
    }
}

#[test]
fn validation_counts_collisions_of_a_colliding_plan() {
    // zero controls: circ-swap robots stand still, far apart -> no collisions, goals missed
    let sc = scenario("circ_swap_4.ron", 0, 8, 3);
    let zeros: Vec<Vec<f32>> = sc
        .robots
        .iter()
        .map(|_| vec![0.0; sc.horizon * 2])
        .collect();
    let v = validate_controls(&sc, &zeros);
    assert_eq!(v.collisions.robot_robot, 0);
    assert!(!v.success);
    assert!(v.goal_reached.iter().all(|g| *g == Some(false)));
    // parking with zero controls: red stays in its slot, no overlap; the check passes the
    // collision part and fails on blue's goal
    let sc = scenario("parking.ron", 0, 8, 3);
    let zeros: Vec<Vec<f32>> = sc
        .robots
        .iter()
        .map(|_| vec![0.0; sc.horizon * 2])
        .collect();
    let v = validate_controls(&sc, &zeros);
    assert_eq!(v.collisions.robot_obstacle, 0, "{:?}", v.collisions);
    assert_eq!(v.goal_reached, vec![Some(false), Some(false)]);
    // a colliding plan: the two circ-swap robots (discs of 1.5 m on the x axis, 35 m apart)
    // accelerate straight at each other and pass through each other mid-way
    let sc = scenario("circ_swap_2.ron", 0, 8, 3);
    let head_on: Vec<Vec<f32>> = sc
        .robots
        .iter()
        .map(|r| {
            let toward = if r.start[0] > 0.0 { -1.0 } else { 1.0 };
            (0..sc.horizon).flat_map(|_| [toward, 0.0]).collect()
        })
        .collect();
    let poses = team_poses(&sc, &rollout_team(&sc, &head_on));
    let v = validate_controls(&sc, &head_on);
    assert!(!v.success);
    assert!(v.collisions.robot_robot > 0, "{:?}", v.collisions);
    assert_eq!(v.collisions.contacts.len(), 1, "{:?}", v.collisions);
    let c = &v.collisions.contacts[0];
    assert_eq!((c.a.as_str(), c.b.as_str()), ("r0", "r1"));
    assert_eq!(c.steps, v.collisions.robot_robot);
    // the first colliding step is the first where the centres are closer than 3 m
    let first = (1..=sc.horizon)
        .find(|&t| (poses[0][t].x - poses[1][t].x).hypot(poses[0][t].y - poses[1][t].y) < 3.0)
        .unwrap();
    assert_eq!(c.first_step, first);
}

#[test]
fn broadcast_holds_every_robot_and_neighbours_exclude_self() {
    let sc = scenario("rush_hour.ron", 2, 8, 3);
    let backend = Arc::new(CpuBackend::new(1).unwrap());
    let p = Dmbd::new(
        &sc,
        backend,
        DmbdOptions {
            seed: 2,
            history_every: 0,
        },
    );
    let b = p.broadcast();
    assert_eq!(b.robots.len(), 4);
    assert!(b.robots.iter().all(|e| e.poses.len() == sc.horizon));
    let names: Vec<_> = b.robots.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["exit", "car1", "car2", "car3"]);
    for k in 0..4 {
        let lp = dmbd::problem::LocalProblem::from_scenario(&sc, k);
        // a robot's problem carries only its own terms, and its neighbours are the others
        assert_eq!(lp.costs, sc.robots[k].costs);
        assert_eq!(lp.neighbours(b).len(), 3);
    }
}
