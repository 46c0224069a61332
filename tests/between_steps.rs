//! Contacts between control steps: the plan check looks at the poses the execution's
//! bodies pass between two steps (as rapier2d does), so a fast robot that jumps over an
//! obstacle or through another robot between two steps fails the plan check and the
//! execution alike; a robot's own check (the repair phase's) sees the same, and the repair
//! answers with swept costs.

use dmbd::broadcast::{Broadcast, BroadcastEntry};
use dmbd::cost::Term;
use dmbd::math::Real;
use dmbd::problem::LocalProblem;
use dmbd::sim::{Disturbances, execute_open_loop};
use dmbd::validation::{
    check_substeps, rollout_team, segment_min_dist_sq, team_poses, validate_controls,
};
use dmbd::world::{Scenario, build, parse};

/// Discs of radius 0.2 on a longitudinal model at 8 m/s (2 m per step of 0.25 s), zero
/// controls: `robots` are `(name, x, y, heading, speed)`; one obstacle of radius 0.3 at
/// `(ox, oy)` unless `None`.
fn world(robots: &[(&str, Real, Real, Real, Real)], obstacle: Option<(Real, Real)>) -> Scenario {
    let rs: Vec<String> = robots
        .iter()
        .map(|(n, x, y, th, v)| {
            format!(
                "Robot(name: \"{n}\", dynamics: Longitudinal(max_accel: 1.0, max_speed: 8.0),\n\
                 footprint: Circle(radius: 0.2), start: [{x}, {y}, {th}, {v}],\n\
                 costs: [RobotCollision(weight: 1.0), ObstacleClearance(weight: 1.0)],\n\
                 samples: 64, temperature: 0.1)"
            )
        })
        .collect();
    let obs = obstacle
        .map(|(x, y)| format!("Obstacle(x: {x}, y: {y}, radius: 0.3)"))
        .unwrap_or_default();
    let text = format!(
        "World(name: \"between\", dt: 0.25, horizon: 4,\n\
         diffusion: DiffusionParams(steps: 10, beta0: 1e-4, beta_t: 0.02),\n\
         obstacles: [{obs}],\n\
         robots: [{}],\n\
         success: SuccessCriteria(goal_tolerance: 1.0))",
        rs.join(",\n")
    );
    let w = parse(&text, "between.ron").unwrap();
    build(w, std::path::Path::new("between.ron"), 0).unwrap()
}

fn zeros(sc: &Scenario) -> Vec<Vec<Real>> {
    vec![vec![0.0; sc.horizon]; sc.robots.len()]
}

fn execute(sc: &Scenario, u: &[Vec<Real>]) -> dmbd::sim::Execution {
    let planned = team_poses(sc, &rollout_team(sc, u));
    execute_open_loop(sc, u, &planned, &Disturbances::default())
}

#[test]
fn the_substeps_bound_the_motion_per_check() {
    // 2 m per step, thinnest feature 0.2 m: a quarter of it per substep
    let sc = world(&[("a", 0.0, 0.0, 0.0, 8.0)], Some((1.0, 0.0)));
    assert_eq!(check_substeps(&sc), 40);
}

#[test]
fn segment_distance_is_the_closest_approach() {
    // passing the origin at distance 1
    assert!((segment_min_dist_sq((-2.0, 1.0), (2.0, 1.0)) - 1.0).abs() < 1e-6);
    // moving away: the start is closest
    assert!((segment_min_dist_sq((1.0, 0.0), (3.0, 0.0)) - 1.0).abs() < 1e-6);
    // standing still
    assert!((segment_min_dist_sq((0.0, 2.0), (0.0, 2.0)) - 4.0).abs() < 1e-6);
}

#[test]
fn a_jump_over_an_obstacle_fails_the_plan_check_and_the_execution() {
    // x(0) = 0, x(1) = 2: 1 m from the obstacle at both steps (0.5 m would touch),
    // straight through it in between
    let sc = world(&[("a", 0.0, 0.0, 0.0, 8.0)], Some((1.0, 0.0)));
    let u = zeros(&sc);
    let v = validate_controls(&sc, &u);
    assert_eq!(
        v.collisions.robot_obstacle, 0,
        "no contact at a control step"
    );
    assert_eq!(v.collisions.between_steps, 1);
    assert!(!v.success);
    let c = &v.collisions.contacts[0];
    assert_eq!(
        (c.b.as_str(), c.first_step, c.steps, c.between_steps),
        ("obstacle[0]", 1, 0, 1)
    );
    let ex = execute(&sc, &u);
    assert!(!ex.success, "rapier2d sees the same contact");
    assert!(ex.robot_obstacle_contacts > 0);
}

#[test]
fn passing_clear_of_an_obstacle_passes_both() {
    // 0.6 m beside the path: 0.1 m of clearance all the way
    let sc = world(&[("a", 0.0, 0.0, 0.0, 8.0)], Some((1.0, 0.6)));
    let u = zeros(&sc);
    let v = validate_controls(&sc, &u);
    assert_eq!(v.collisions.between_steps, 0);
    assert!(v.success);
    let ex = execute(&sc, &u);
    assert!(ex.success, "{:?}", ex.contacts);
}

/// `a` at 2 m per step from x = −5 (steps at −3, −1, 1, 3), `b` standing at the origin.
fn crossing() -> Scenario {
    world(
        &[("a", -5.0, 0.0, 0.0, 8.0), ("b", 0.0, 0.0, 0.0, 0.0)],
        None,
    )
}

#[test]
fn robots_that_pass_through_each_other_between_steps_fail() {
    let sc = crossing();
    let u = zeros(&sc);
    let v = validate_controls(&sc, &u);
    assert_eq!(v.collisions.robot_robot, 0);
    assert_eq!(v.collisions.between_steps, 1);
    assert!(!v.success);
    let ex = execute(&sc, &u);
    assert!(!ex.success);
    assert!(ex.robot_robot_contacts > 0);
}

#[test]
fn a_robots_own_check_sees_contacts_between_steps() {
    let sc = crossing();
    let u = zeros(&sc);
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    let b = Broadcast::new(
        0,
        sc.robots
            .iter()
            .zip(&poses)
            .map(|(r, p)| BroadcastEntry::new(r.name.clone(), r.footprint, p[1..].to_vec()))
            .collect(),
    );
    for k in 0..2 {
        let p = LocalProblem::from_scenario(&sc, k);
        let c = p.check_plan(&b.robots[k].poses, &b, None);
        assert_eq!(c.robots, vec![1 - k], "robot {k}");
        assert!(c.between_steps && c.failed());
    }
    // the obstacle case, from the robot's start on
    let sc = world(&[("a", 0.0, 0.0, 0.0, 8.0)], Some((1.0, 0.0)));
    let poses = team_poses(&sc, &rollout_team(&sc, &zeros(&sc)));
    let b = Broadcast::new(
        0,
        vec![BroadcastEntry::new(
            "a".into(),
            sc.robots[0].footprint,
            poses[0][1..].to_vec(),
        )],
    );
    let c = LocalProblem::from_scenario(&sc, 0).check_plan(&b.robots[0].poses, &b, None);
    assert!(c.obstacles && c.between_steps);
}

#[test]
fn sweeping_raises_the_collision_and_obstacle_terms_only() {
    let sc = crossing();
    let mut p = LocalProblem::from_scenario(&sc, 0);
    p.sweep_contacts(3);
    for t in &p.costs {
        match t {
            Term::RobotCollision { swept, .. } | Term::ObstacleClearance { swept, .. } => {
                assert_eq!(*swept, 3)
            }
            _ => {}
        }
    }
    // never lowers a world's own swept count
    p.sweep_contacts(1);
    assert!(p.costs.iter().all(|t| !matches!(
        t,
        Term::RobotCollision { swept: 1, .. } | Term::ObstacleClearance { swept: 1, .. }
    )));
}
