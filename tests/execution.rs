//! Plans meet rapier2d: contacts come from the physics engine with the right pair and
//! time, floors separate robots, clearances are exact.

use dmbd::math::Real;
use dmbd::sim::{Disturbances, execute_open_loop};
use dmbd::validation::{rollout_team, team_poses, validate_controls};
use dmbd::world::{Scenario, build, parse};

/// A flat world with bicycles `(name, [x, y, θ], floor)`; every robot drives straight.
fn world(robots: &[(&str, [Real; 3], Real)], obstacles: &str) -> Scenario {
    let mut r = String::new();
    for (name, s, floor) in robots {
        r += &format!(
            "Robot(name: {name:?}, dynamics: Bicycle(wheelbase: 3.0, max_accel: 1.0, \
             max_steer: 0.25, max_speed: 5.0), footprint: Rect(length: 5.0, width: 3.0, \
             rear: 0.8, height: 0.0), start: [{}, {}, {}, 0.0], floor: {floor}, \
             goal: [0.0, 0.0], costs: [ControlEffort(weight: 1.0)], samples: 8, \
             temperature: 0.1),",
            s[0], s[1], s[2]
        );
    }
    let text = format!(
        "World(name: \"t\", dt: 0.1, horizon: 60, \
         diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
         obstacles: [{obstacles}], elevators: [], robots: [{r}], \
         success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
    );
    build(
        parse(&text, "t.ron").unwrap(),
        std::path::Path::new("t.ron"),
        0,
    )
    .unwrap()
}

fn full_throttle(sc: &Scenario) -> Vec<Vec<Real>> {
    sc.robots
        .iter()
        .map(|_| (0..sc.horizon).flat_map(|_| [1.0, 0.0]).collect())
        .collect()
}

#[test]
fn head_on_plan_is_a_rapier_contact_of_the_right_pair_and_time() {
    let sc = world(
        &[
            ("a", [-10.0, 0.0, 0.0], 0.0),
            ("b", [10.0, 0.0, std::f32::consts::PI], 0.0),
        ],
        "",
    );
    let u = full_throttle(&sc);
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    let v = validate_controls(&sc, &u);
    assert_eq!(v.collisions.contacts.len(), 1);
    let model_first = v.collisions.contacts[0].first_step;
    let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
    assert!(!ex.success);
    assert_eq!(ex.robot_robot_contacts, 1, "{:?}", ex.contacts);
    let c = &ex.contacts[0];
    assert_eq!(
        (c.a.as_str(), c.b.as_str(), c.kind),
        ("a", "b", "robot_robot")
    );
    // The fronts sit 1 m ahead of the reference points (rear = 0.8): the gap of 18 m
    // closes when each robot has moved 9 m. The model sees the overlap at its first
    // colliding step; rapier sees it during the substeps leading there.
    assert_eq!(c.first_step, model_first);
    assert!(c.first_time_s <= model_first as Real * sc.dt + 1e-4);
    assert!(c.first_time_s > (model_first - 1) as Real * sc.dt);
    // The plan is the plant: no deviation without disturbances.
    assert!(ex.max_deviation.iter().all(|d| d.position_m < 1e-5));
    assert!(c.max_depth > 0.0);
    // Contact at the midpoint between the robots.
    assert!(c.position[0].abs() < 1.0, "{:?}", c.position);
}

#[test]
fn passing_plan_has_no_contact_and_the_exact_clearance() {
    // Lanes 5 m apart, boxes 3 m wide: 2 m between their sides when they pass.
    let sc = world(
        &[
            ("a", [-10.0, 0.0, 0.0], 0.0),
            ("b", [10.0, 5.0, std::f32::consts::PI], 0.0),
        ],
        "",
    );
    let u = full_throttle(&sc);
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
    assert!(ex.success, "{:?}", ex.contacts);
    assert!(ex.contacts.is_empty());
    let c = ex.min_clearance_robots[0].clearance_m.unwrap();
    assert!((c - 2.0).abs() < 1e-3, "clearance {c}");
    assert!(ex.substeps >= 1);
}

#[test]
fn robots_on_different_floors_do_not_touch_and_on_one_floor_do() {
    let apart = world(
        &[("a", [0.0, 0.0, 0.0], 0.0), ("b", [1.0, 0.5, 0.3], 5.0)],
        "",
    );
    let u = full_throttle(&apart);
    let poses = team_poses(&apart, &rollout_team(&apart, &u));
    let ex = execute_open_loop(&apart, &u, &poses, &Disturbances::default());
    assert!(ex.contacts.is_empty(), "{:?}", ex.contacts);
    assert_eq!(ex.min_clearance_robots[0].clearance_m, None);
    let together = world(
        &[("a", [0.0, 0.0, 0.0], 5.0), ("b", [1.0, 0.5, 0.3], 5.0)],
        "",
    );
    let ex = execute_open_loop(&together, &u, &poses, &Disturbances::default());
    assert_eq!(ex.robot_robot_contacts, 1);
    assert_eq!(ex.contacts[0].first_step, 0);
}

#[test]
fn obstacle_in_the_lane_is_hit_at_the_models_step() {
    let sc = world(
        &[("a", [-10.0, 0.0, 0.0], 0.0)],
        "Obstacle(x: 5.0, y: 0.5, z: 0.0, radius: 1.0)",
    );
    let u = full_throttle(&sc);
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    let v = validate_controls(&sc, &u);
    let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
    assert_eq!(ex.robot_obstacle_contacts, 1, "{:?}", ex.contacts);
    assert_eq!(ex.contacts[0].b, "obstacle[0]");
    assert_eq!(
        ex.contacts[0].first_step,
        v.collisions.contacts[0].first_step
    );
    assert_eq!(ex.min_clearance_obstacles[0].clearance_m, Some(0.0));
}

#[test]
fn no_shipped_world_starts_with_overlapping_robots() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds");
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        for seed in 0..10 {
            let sc = dmbd::world::load(&p, seed, &Default::default()).unwrap();
            let o = dmbd::validation::initial_overlaps(&sc);
            assert!(o.is_empty(), "{} seed {seed}: {o:?}", p.display());
            if !sc.randomized {
                break;
            }
        }
    }
}

#[test]
fn elevator_ride_changes_the_collision_group() {
    // `a` climbs in the zone from floor 0 to 5 (1 m/s, dt 0.5: 10 steps); `b` waits on
    // floor 5 right above it. They touch only once `a` has arrived.
    let robot = |name: &str, x: Real, z: Real| {
        format!(
            "Robot(name: {name:?}, dynamics: ElevatorBicycle(wheelbase: 3.0, max_accel: 1.0, \
             max_steer: 0.25, max_speed: 5.0, climb_rate: 1.0, top: 5.0), \
             footprint: Rect(length: 4.5, width: 2.0, rear: 0.8, height: 0.175), \
             start: [{x}, 0.0, {z}, 0.0, 0.0], floor: 0.0, goal: [0.0, 0.0, 5.0], \
             costs: [ControlEffort(weight: 1.0)], samples: 8, temperature: 0.1),"
        )
    };
    let text = format!(
        "World(name: \"lift\", dt: 0.5, horizon: 16, \
         diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
         obstacles: [Obstacle(x: 30.0, y: 0.0, z: 0.0, radius: 1.0)], \
         elevators: [Zone(x_min: -10.0, x_max: 10.0, y_min: -10.0, y_max: 10.0)], \
         robots: [{}{}], \
         success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))",
        robot("a", 0.0, 0.0),
        robot("b", 1.0, 5.0)
    );
    let sc = build(
        parse(&text, "lift.ron").unwrap(),
        std::path::Path::new("lift.ron"),
        0,
    )
    .unwrap();
    let u: Vec<Vec<Real>> = vec![vec![0.0; 2 * sc.horizon]; 2];
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    assert!((poses[0][10].z - 5.0).abs() < 1e-4 && poses[0][9].z < 5.0);
    let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
    assert_eq!(ex.floor_changes.len(), 1, "{:?}", ex.floor_changes);
    let fc = &ex.floor_changes[0];
    assert_eq!((fc.robot.as_str(), fc.zone), ("a", Some(0)));
    assert!((fc.time_s - 5.0).abs() < 1e-4 && fc.from_z == 0.0);
    assert_eq!(ex.robot_robot_contacts, 1, "{:?}", ex.contacts);
    let c = &ex.contacts[0];
    assert_eq!(c.first_step, 10, "contact once a is on floor 5: {c:?}");
    assert!(c.first_time_s > 4.5 - 1e-4 && c.first_time_s <= 5.0 + 1e-4);
    assert_eq!(ex.ungrouped_steps, 0);
}

#[test]
fn swept_checks_see_the_pass_through_that_steps_miss_and_rapier_reports() {
    // `a` (r = 0.5) flies at 5 m/s past `b` parked at the origin; with dt = 1 it is at
    // x = −2.5 at t = 1 and +2.5 at t = 2: both steps are clear, the path between is not.
    let robot = |name: &str, x: Real, vx: Real| {
        format!(
            "Robot(name: {name:?}, dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
             footprint: Circle(radius: 0.5), start: [{x}, 0.0, {vx}, 0.0], floor: 0.0, \
             goal: [0.0, 0.0], costs: [RobotCollision(weight: 1.0, buffer: 0.0, swept: SWEPT)], \
             samples: 8, temperature: 0.1),"
        )
    };
    let text = format!(
        "World(name: \"pass\", dt: 1.0, horizon: 3, \
         diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
         robots: [{}{}], \
         success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))",
        robot("a", -7.5, 5.0),
        robot("b", 0.0, 0.0)
    );
    let load = |swept: usize| {
        let t = text.replace("SWEPT", &swept.to_string());
        build(
            parse(&t, "pass.ron").unwrap(),
            std::path::Path::new("pass.ron"),
            0,
        )
        .unwrap()
    };
    let u = vec![vec![0.0; 6]; 2];
    let cost_of_a = |sc: &Scenario| {
        let b = dmbd::team::Broadcast::new(
            0,
            (0..2)
                .map(|k| {
                    let p = dmbd::problem::LocalProblem::from_scenario(sc, k);
                    dmbd::team::BroadcastEntry::new(
                        p.name.clone(),
                        p.footprint,
                        p.rollout_poses(&u[k]),
                    )
                })
                .collect(),
        );
        let p = dmbd::problem::LocalProblem::from_scenario(sc, 0);
        let others = p.neighbours(&b);
        let scalar = p.candidate_cost(&u[0], &others, &mut Default::default());
        let mut lanes = vec![0.0; 6 * dmbd::backend::lanes::L];
        lanes.iter_mut().for_each(|x| *x = 0.0);
        let lane = dmbd::backend::lanes::lane_costs(&p, &lanes, &others, &mut Default::default());
        (scalar, lane[0])
    };
    let (s0, l0) = cost_of_a(&load(0));
    assert_eq!((s0, l0), (0.0, 0.0), "the steps are clear");
    let (s1, l1) = cost_of_a(&load(1));
    // midpoint of t = 1 → 2: a at the origin, on top of b: relu((0.5 + 0.5)² − 0) = 1
    assert!(
        (s1 - 1.0).abs() < 1e-6 && (l1 - 1.0).abs() < 1e-6,
        "{s1} {l1}"
    );
    // no step-wise contact; the plan check sees the pass-through between steps 1 and 2,
    // as rapier does
    let sc = load(0);
    let poses = team_poses(&sc, &rollout_team(&sc, &u));
    let v = validate_controls(&sc, &u);
    assert_eq!(v.collisions.robot_robot, 0);
    assert_eq!(v.collisions.between_steps, 1);
    assert_eq!(
        (
            v.collisions.contacts[0].first_step,
            v.collisions.contacts[0].steps
        ),
        (2, 0)
    );
    assert!(!v.success);
    let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
    assert_eq!(ex.robot_robot_contacts, 1, "{:?}", ex.contacts);
    assert_eq!(ex.contacts[0].first_step, 2);
}

#[test]
fn swept_obstacle_checks_see_a_robot_cutting_through_an_obstacle() {
    // a disc robot at 5 m/s with dt = 1 jumps from x = −2.5 to 2.5 over an obstacle at 0
    let text = |swept: usize| {
        format!(
            "World(name: \"cut\", dt: 1.0, horizon: 3, \
             diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
             obstacles: [Obstacle(x: 0.0, y: 0.0, radius: 0.5)], \
             robots: [Robot(name: \"a\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
             footprint: Circle(radius: 0.5), start: [-7.5, 0.0, 5.0, 0.0], floor: 0.0, \
             goal: [0.0, 0.0], costs: [ObstacleClearance(weight: 1.0, swept: {swept})], \
             samples: 8, temperature: 0.1)], dmbd: (profile: paper), \
             success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
        )
    };
    let cost = |swept: usize| {
        let sc = build(
            parse(&text(swept), "cut.ron").unwrap(),
            std::path::Path::new("cut.ron"),
            0,
        )
        .unwrap();
        let p = dmbd::problem::LocalProblem::from_scenario(&sc, 0);
        let u = vec![0.0; 6];
        let scalar = p.candidate_cost(&u, &[], &mut Default::default());
        let lanes = vec![0.0; 6 * dmbd::backend::lanes::L];
        let lane = dmbd::backend::lanes::lane_costs(
            &p,
            &lanes,
            &Default::default(),
            &mut Default::default(),
        );
        (scalar, lane[0])
    };
    assert_eq!(cost(0), (0.0, 0.0), "the steps are clear");
    // midpoint of t = 1 → 2 sits on the obstacle centre: relu(0.5² − 0) = 0.25
    let (s, l) = cost(1);
    assert!(
        (s - 0.25).abs() < 1e-6 && (l - 0.25).abs() < 1e-6,
        "{s} {l}"
    );
}

/// A disc robot (double integrator) on floor `floor` driving +x from (−10, 0) at full
/// throttle, among `obstacles`.
fn disc_world(floor: Real, obstacles: &str) -> Scenario {
    let text = format!(
        "World(name: \"disc\", dt: 0.1, horizon: 60, \
         diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
         obstacles: [{obstacles}], elevators: [], robots: [\
         Robot(name: \"d\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
         footprint: Circle(radius: 1.0), start: [-10.0, 0.0, 0.0, 0.0], floor: {floor}, \
         goal: [0.0, 0.0], costs: [ObstacleClearance(weight: 1.0), ControlEffort(weight: 1.0)], \
         samples: 8, temperature: 0.1)], \
         success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
    );
    build(
        parse(&text, "disc.ron").unwrap(),
        std::path::Path::new("disc.ron"),
        0,
    )
    .unwrap()
}

/// Regression (issue 17): a disc robot takes its floor's height against obstacles, in
/// validation as in rapier. On the upper floor (z = 3) it drives over a ground-floor
/// sphere on its lane (no contact) into a sphere on its own floor (contact); on the
/// ground floor it is the other way round.
#[test]
fn disc_robot_on_an_upper_floor_meets_only_its_floors_spheres() {
    let obstacles = "Obstacle(x: -4.0, y: 0.0, z: 0.0, radius: 1.0), \
                     Obstacle(x: 4.0, y: 0.5, z: 3.0, radius: 1.0)";
    for (floor, hit) in [(3.0, "obstacle[1]"), (0.0, "obstacle[0]")] {
        let sc = disc_world(floor, obstacles);
        let u: Vec<Vec<Real>> = vec![(0..sc.horizon).flat_map(|_| [1.0, 0.0]).collect()];
        let poses = team_poses(&sc, &rollout_team(&sc, &u));
        let v = validate_controls(&sc, &u);
        let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
        assert_eq!(
            ex.robot_obstacle_contacts, 1,
            "floor {floor}: {:?}",
            ex.contacts
        );
        assert_eq!(ex.contacts[0].b, hit, "floor {floor}");
        assert_eq!(
            v.collisions.contacts.len(),
            1,
            "floor {floor}: {:?}",
            v.collisions.contacts
        );
        let c = &v.collisions.contacts[0];
        assert_eq!(c.first_step, ex.contacts[0].first_step, "floor {floor}");
        assert_eq!(c.b, hit, "floor {floor}");
    }
}
