//! Moving obstacles: field errors, the plan check and rapier2d against an obstacle on its
//! path, the planner avoiding the crosswalk's pedestrian, the closed loop replanning as
//! soon as an obstacle leaves its announced path, and the planners that refuse them.

use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::experiment::plan_world;
use dmbd::math::Real;
use dmbd::planner::PlannerKind;
use dmbd::sim::closed_loop::{ClosedLoopOptions, execute_closed_loop};
use dmbd::sim::{Disturbances, execute_open_loop};
use dmbd::validation::{rollout_team, team_poses, validate_controls};
use dmbd::world::disturbance::{parse_obstacle_path, parse_obstacle_stop};
use dmbd::world::{Scenario, WorldError, build, parse};

/// A disc robot standing at the origin and a moving obstacle `extra` (its fields) passing
/// by.
fn text(moving: &str) -> String {
    format!(
        "World(name: \"moving\", dt: 0.25, horizon: 20,\n\
         diffusion: DiffusionParams(steps: 10, beta0: 1e-4, beta_t: 0.02),\n\
         moving_obstacles: [\n  {moving}\n],\n\
         robots: [Robot(name: \"a\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 2.0),\n\
         footprint: Circle(radius: 0.5), start: [0.0, 0.0, 0.0, 0.0],\n\
         costs: [RobotCollision(weight: 1.0)], samples: 64, temperature: 0.1)],\n\
         success: SuccessCriteria(goal_tolerance: 1.0))"
    )
}

fn load(moving: &str) -> Result<Scenario, WorldError> {
    let t = text(moving);
    let w = parse(&t, "moving.ron")?;
    build(w, std::path::Path::new("moving.ron"), 0).map_err(|e| e.located(&t))
}

/// From (−5, y) to (5, y) in 4 s.
fn passing(y: Real) -> String {
    format!(
        "MovingObstacle(name: \"cart\", radius: 0.4, path: [Waypoint(t: 0.0, x: -5.0, y: {y}), \
         Waypoint(t: 4.0, x: 5.0, y: {y})])"
    )
}

fn zeros(sc: &Scenario) -> Vec<Vec<Real>> {
    vec![vec![0.0; 2 * sc.horizon]; sc.robots.len()]
}

#[test]
fn bad_moving_obstacles_name_the_field_and_its_place() {
    for (moving, field, says) in [
        (
            "MovingObstacle(name: \"c\", radius: 0.0, path: [Waypoint(t: 0.0, x: 0.0, y: 5.0)])",
            "moving_obstacles[0].radius",
            "> 0",
        ),
        (
            "MovingObstacle(name: \"c\", radius: 1.0, path: [])",
            "moving_obstacles[0].path",
            "at least one waypoint",
        ),
        (
            "MovingObstacle(name: \"c\", radius: 1.0, path: [Waypoint(t: 1.0, x: 0.0, y: 5.0), \
             Waypoint(t: 1.0, x: 1.0, y: 5.0)])",
            "moving_obstacles[0].path[1].t",
            "increase",
        ),
        (
            "MovingObstacle(name: \"a\", radius: 1.0, path: [Waypoint(t: 0.0, x: 0.0, y: 5.0)])",
            "moving_obstacles[0].name",
            "already the name",
        ),
    ] {
        let e = load(moving).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains(says), "{msg}");
        assert!(
            matches!(e, WorldError::InvalidAt { line, .. } if line >= 3),
            "no position: {msg}"
        );
    }
    // unknown fields are refused by the parser
    assert!(load("MovingObstacle(name: \"c\", radius: 1.0, speed: 2.0, path: [])").is_err());
}

#[test]
fn a_robot_weights_a_moving_obstacle_by_name_or_by_its_largest_collision_weight() {
    use dmbd::broadcast::{Broadcast, BroadcastEntry, Scripted};
    use dmbd::problem::LocalProblem;
    let weight_of_cart = |per_robot: &str| {
        let t = text(&passing(0.0)).replace(
            "RobotCollision(weight: 1.0)",
            &format!("RobotCollision(weight: 1.0, per_robot: {{{per_robot}}})"),
        );
        let sc = build(parse(&t, "m.ron").unwrap(), "m.ron".as_ref(), 0).unwrap();
        let p = LocalProblem::from_scenario(&sc, 0);
        let mut entries = vec![BroadcastEntry::new(
            "a".into(),
            sc.robots[0].footprint,
            p.rollout_poses(&zeros(&sc)[0]),
        )];
        entries.extend(Scripted::announced(&sc, 0, sc.horizon).0);
        let b = Broadcast::new(0, entries);
        let n = p.neighbours(&b);
        let w: Vec<Real> = n.iter().map(|x| x.weight).collect();
        w
    };
    assert_eq!(weight_of_cart(""), vec![1.0]);
    assert_eq!(weight_of_cart("\"cart\": 5.0"), vec![5.0]);
    // unnamed: the largest weight the robot gives any robot (here its own entry's)
    assert_eq!(weight_of_cart("\"a\": 3.0"), vec![3.0]);
    // an unknown name is still an error
    let t = text(&passing(0.0)).replace(
        "RobotCollision(weight: 1.0)",
        "RobotCollision(weight: 1.0, per_robot: {\"bus\": 5.0})",
    );
    let e = build(parse(&t, "m.ron").unwrap(), "m.ron".as_ref(), 0).unwrap_err();
    assert!(
        e.to_string().contains("no robot or moving obstacle named"),
        "{e}"
    );
}

#[test]
fn an_obstacle_that_runs_into_a_standing_robot_fails_the_check_and_the_execution() {
    let sc = load(&passing(0.0)).unwrap();
    let u = zeros(&sc);
    let v = validate_controls(&sc, &u);
    assert!(!v.success);
    assert!(v.collisions.robot_obstacle > 0);
    assert!(v.collisions.contacts.iter().any(|c| c.b == "cart"));
    let planned = team_poses(&sc, &rollout_team(&sc, &u));
    let ex = execute_open_loop(&sc, &u, &planned, &Disturbances::default());
    assert!(!ex.success);
    assert!(
        ex.contacts.iter().any(|c| c.b == "cart"),
        "{:?}",
        ex.contacts
    );
    // where it really went
    assert_eq!(ex.moving_obstacles[0][0], [-5.0, 0.0]);
    assert_eq!(ex.moving_obstacles[0][16], [5.0, 0.0]);
    // 1 m beside the robot's centre it passes 0.1 m clear, in the check and in rapier2d
    let sc = load(&passing(1.0)).unwrap();
    let v = validate_controls(&sc, &u);
    assert!(v.success, "{:?}", v.collisions);
    let ex = execute_open_loop(&sc, &u, &planned, &Disturbances::default());
    assert!(ex.success, "{:?}", ex.contacts);
}

#[test]
fn a_real_path_that_differs_from_the_announced_one_is_what_rapier_sees() {
    let sc = load(&passing(1.0)).unwrap();
    let u = zeros(&sc);
    let planned = team_poses(&sc, &rollout_team(&sc, &u));
    // it turns onto the robot instead
    let d = Disturbances {
        obstacle_paths: vec![parse_obstacle_path("cart:0,-5,1;2,0,0").unwrap()],
        ..Default::default()
    };
    d.validate(&sc).unwrap();
    let ex = execute_open_loop(&sc, &u, &planned, &d);
    assert!(!ex.success);
    // the plan check keeps the announced path
    assert!(validate_controls(&sc, &u).success);
}

#[test]
fn obstacle_flags_parse_and_name_what_is_wrong() {
    let sc = load(&passing(1.0)).unwrap();
    let p = parse_obstacle_stop("cart:2", &sc).unwrap();
    assert_eq!(p.path.len(), 2);
    assert_eq!((p.path[1].t, p.path[1].x, p.path[1].y), (2.0, 0.0, 1.0));
    assert!(
        parse_obstacle_stop("bus:2", &sc)
            .unwrap_err()
            .to_string()
            .contains("cart")
    );
    assert!(parse_obstacle_path("cart:0,1").is_err());
    assert!(parse_obstacle_path("cart").is_err());
    let d = Disturbances {
        obstacle_paths: vec![parse_obstacle_path("bus:0,1,2").unwrap()],
        ..Default::default()
    };
    assert!(d.validate(&sc).unwrap_err().to_string().contains("bus"));
    let d = Disturbances {
        obstacle_paths: vec![parse_obstacle_path("cart:1,0,0;0,1,1").unwrap()],
        ..Default::default()
    };
    assert!(
        d.validate(&sc)
            .unwrap_err()
            .to_string()
            .contains("increase")
    );
}

fn crosswalk() -> Scenario {
    let t = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/crosswalk.ron"),
    )
    .unwrap();
    let mut sc = build(
        parse(&t, "crosswalk.ron").unwrap(),
        "crosswalk.ron".as_ref(),
        0,
    )
    .unwrap();
    sc.attempts = 1;
    sc
}

#[test]
fn dmbd_plans_around_the_pedestrian_that_the_same_swap_without_it_runs_into() {
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let sc = crosswalk();
    let mut blind = sc.clone();
    blind.moving_obstacles.clear();
    let seen = plan_world(&sc, PlannerKind::Dmbd, backend.clone()).unwrap();
    let unseen = plan_world(&blind, PlannerKind::Dmbd, backend).unwrap();
    assert!(seen.validation.success, "{:?}", seen.validation.collisions);
    assert!(unseen.validation.success);
    // the plan made without the pedestrian runs into it
    let v = validate_controls(&sc, &unseen.controls);
    assert!(
        v.collisions.contacts.iter().any(|c| c.b == "pedestrian"),
        "{:?}",
        v.collisions
    );
}

#[test]
fn the_closed_loop_replans_when_the_pedestrian_stops() {
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let sc = crosswalk();
    let o = plan_world(&sc, PlannerKind::Dmbd, backend.clone()).unwrap();
    let d = Disturbances {
        obstacle_paths: vec![parse_obstacle_stop("pedestrian:3.5", &sc).unwrap()],
        ..Default::default()
    };
    let opts = ClosedLoopOptions {
        every: 10,
        replan_steps: 6,
        ..Default::default()
    };
    let (ex, rp) = execute_closed_loop(&sc, backend, &o.controls, &o.poses, &d, opts);
    let starts: Vec<usize> = rp.cycles.iter().map(|c| c.start_step).collect();
    // stopped at step 35: 0.2 m behind its forecast at step 36, a replan then and not
    // only at the period's 40
    assert!(starts.contains(&36), "{starts:?}");
    assert!(starts.contains(&10) && starts.contains(&20));
    // where it stood from then on
    assert_eq!(ex.moving_obstacles[0][35], ex.moving_obstacles[0][100]);
}

#[test]
fn baselines_refuse_moving_obstacles() {
    let mut sc = crosswalk();
    sc.centralised = dmbd::world::parse(&common_centralised(), "c.ron")
        .ok()
        .and_then(|w| w.centralised);
    let backend = Arc::new(CpuBackend::new(1).unwrap());
    let e = match plan_world(&sc, PlannerKind::Mbd, backend) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("mbd planned a world with moving obstacles"),
    };
    assert!(e.contains("moving obstacles"), "{e}");
}

/// circ_swap_4's world text (for its `centralised` section).
fn common_centralised() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/circ_swap_4.ron"),
    )
    .unwrap()
}
