//! Walls: a `Boundary` term with a body part (`body > 0`, what the CL-CBS import gives the
//! map's edges). Its cost grows with how far the body reaches beyond each bound, the
//! success check fails a plan whose body leaves the walls at any step (a start or goal
//! pose that already overhangs may overhang as far), and a robot's own check, which the
//! repair phase acts on, sees it too.

use std::path::Path;

use dmbd::cost::{Term, boundary_overhang, rect_extent, wall_allowance, wall_overhang};
use dmbd::geometry::Footprint;
use dmbd::math::Pose;
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::validation::validate_controls;
use dmbd::world::{self, Scenario};

/// One car (rear axle reference, 1 m behind it, 2 m ahead, 2 m wide) heading east at
/// `start_x`, walls at x ≤ 10 only, no goal.
fn one_car(start_x: f32, body: f32) -> Scenario {
    let w = world::parse(&one_car_text(start_x, body), "walls.ron").unwrap();
    world::build(w, Path::new("walls.ron"), 0).unwrap()
}

/// [`one_car`]'s world file.
fn one_car_text(start_x: f32, body: f32) -> String {
    format!(
        "World(
  name: \"walls\",
  dt: 0.25,
  horizon: 20,
  diffusion: (steps: 10, beta0: 1e-5, beta_t: 0.01),
  robots: [
    Robot(
      name: \"car\",
      dynamics: Bicycle(wheelbase: 1.5, max_accel: 1.0, max_steer: 0.46, max_speed: 5.0),
      footprint: Rect(length: 3.0, width: 2.0, rear: 0.33333334),
      start: [{start_x}, 5.0, 0.0, 0.0],
      costs: [
        Boundary(weight: 0.0, body: {body}, x_max: 10.0),
      ],
      samples: 16,
      temperature: 0.01,
    ),
  ],
  success: (goal_tolerance: 1.0),
)"
    )
}

/// Full throttle, straight ahead, for every step.
fn throttle(sc: &Scenario) -> Vec<Vec<f32>> {
    vec![[1.0f32, 0.0].repeat(sc.horizon)]
}

#[test]
fn overhang_is_the_axis_aligned_extent_beyond_each_bound() {
    // a 3 × 2 m box turned 90°: 1 m half extent along x, 1.5 m along y
    let (ex, ey) = rect_extent(1.5, 1.0, 0.0, 1.0);
    assert!((ex - 1.0).abs() < 1e-6 && (ey - 1.5).abs() < 1e-6);
    // at 45° both extents are (1.5 + 1) / √2
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let (ex, ey) = rect_extent(1.5, 1.0, h, h);
    assert!((ex - 2.5 * h).abs() < 1e-6 && (ey - 2.5 * h).abs() < 1e-6);
    let nan = f32::NAN;
    // [cx ± 1] × [cy ± 1.5] at (9.5, 0) against x ≤ 10 only: 0.5 m beyond x_max
    let lim = [nan, 10.0, nan, nan];
    assert!((boundary_overhang(&lim, 9.5, 0.0, 1.0, 1.5) - 0.5).abs() < 1e-6);
    assert_eq!(boundary_overhang(&lim, 8.0, 0.0, 1.0, 1.5), 0.0);
    // every side adds its own overhang
    let lim = [0.0, 10.0, 0.0, 10.0];
    let o = boundary_overhang(&lim, 0.5, 9.0, 1.0, 1.5);
    assert!((o - (0.5 + 0.5)).abs() < 1e-6, "{o}");
}

#[test]
fn a_body_beyond_its_wall_fails_the_success_check() {
    let sc = one_car(5.0, 10.0);
    // standing still: the front at x = 7 stays inside
    let still = validate_controls(&sc, &[vec![0.0; 2 * sc.horizon]]);
    assert!(still.success, "{:?}", still.collisions);
    assert_eq!(still.collisions.outside, 0);
    // full throttle for 5 s: the rear axle reaches 17.5 m, the body leaves the wall
    let v = validate_controls(&sc, &throttle(&sc));
    assert!(!v.success);
    assert!(v.collisions.outside > 0);
    let c = v
        .collisions
        .contacts
        .iter()
        .find(|c| c.b == "boundary")
        .expect("a boundary contact");
    assert_eq!(c.a, "car");
    assert_eq!(c.steps, v.collisions.outside);
    // the front end (x + 2 m) passes 10 m + 1 mm first at the step where x > 8.001:
    // x(t) = 5 + Σ v, v(t) = 0.25 t (1 m/s², dt 0.25 s)
    let mut x = 5.0f32;
    let mut first = 0;
    for t in 1..=sc.horizon {
        x += 0.25 * (0.25 * t as f32);
        if x + 2.0 > 10.001 {
            first = t;
            break;
        }
    }
    assert!(
        (c.first_step as i64 - first as i64).abs() <= 1,
        "{} vs {first}",
        c.first_step
    );
    // without a body part the same Boundary is a soft point cost: no wall
    let soft = one_car(5.0, 0.0);
    assert!(validate_controls(&soft, &throttle(&soft)).success);
}

#[test]
fn a_start_that_overhangs_may_overhang_as_far() {
    // the front end starts 0.5 m beyond the wall
    let sc = one_car(8.5, 10.0);
    let r = &sc.robots[0];
    let start = r.dynamics.pose(&r.start, r.floor);
    let allowed = wall_allowance(&r.costs, &r.footprint, &start, None, None);
    assert!((allowed - 0.501).abs() < 1e-5, "{allowed}");
    assert!(validate_controls(&sc, &[vec![0.0; 2 * sc.horizon]]).success);
    // but not farther: reversing is fine, driving on is not
    let back = vec![[-1.0f32, 0.0].repeat(sc.horizon)];
    assert!(validate_controls(&sc, &back).success);
    assert!(!validate_controls(&sc, &throttle(&sc)).success);
    // a goal pose that overhangs allows as much, at the goal heading (else the start's)
    let goal = Some([9.0, 5.0, 0.0]);
    let inside = one_car(5.0, 10.0);
    let r = &inside.robots[0];
    let start = r.dynamics.pose(&r.start, r.floor);
    let east = wall_allowance(&r.costs, &r.footprint, &start, goal, None);
    assert!((east - 1.001).abs() < 1e-5, "{east}");
    // facing north at the goal, the box reaches 1 m along x: inside x ≤ 10
    let north = wall_allowance(&r.costs, &r.footprint, &start, goal, Some(1.5707964));
    assert!((north - 0.001).abs() < 1e-5, "{north}");
}

#[test]
fn the_cost_grows_with_the_overhang_and_the_own_check_sees_it() {
    let sc = one_car(5.0, 10.0);
    let lp = LocalProblem::from_scenario(&sc, 0);
    let none = lp.neighbours(&Broadcast::new(0, Vec::new()));
    let cost = |u: &[f32]| lp.candidate_cost(u, &none, &mut WorkCounts::default());
    assert_eq!(cost(&vec![0.0; lp.control_len()]), 0.0);
    let full = throttle(&sc).remove(0);
    // the cost is body · Σ_t overhang(t), by the reference rollout
    let poses = lp.rollout_poses(&full);
    let want: f32 = poses
        .iter()
        .map(|p| 10.0 * wall_overhang(&lp.costs, &lp.footprint, p))
        .sum();
    assert!(want > 0.0);
    assert!(
        (cost(&full) - want).abs() <= 1e-4 * want,
        "{} vs {want}",
        cost(&full)
    );
    // half the throttle reaches less far: a smaller cost
    let half: Vec<f32> = full.iter().map(|u| 0.5 * u).collect();
    assert!(cost(&half) < cost(&full));
    // the robot's own check
    let b = |u: &[f32]| {
        Broadcast::new(
            0,
            vec![BroadcastEntry::new(
                lp.name.clone(),
                lp.footprint,
                lp.rollout_poses(u),
            )],
        )
    };
    let check = lp.check_plan(&poses, &b(&full), None);
    assert!(check.outside && check.failed());
    let still = lp.rollout_poses(&vec![0.0; lp.control_len()]);
    let check = lp.check_plan(&still, &b(&vec![0.0; lp.control_len()]), None);
    assert!(!check.outside && !check.failed());
}

#[test]
fn a_negative_body_weight_is_refused_naming_the_field() {
    let text = one_car_text(5.0, -1.0);
    let w = world::parse(&text, "walls.ron").unwrap();
    let e = world::build(w, Path::new("walls.ron"), 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("robots[0].costs[0].Boundary.body"), "{e}");
    assert!(e.contains("must be ≥ 0"), "{e}");
}

#[test]
fn a_disc_uses_its_radius() {
    let fp = Footprint::Circle { radius: 0.5 };
    let walls = [Term::Boundary {
        weight: 0.0,
        body: 1.0,
        x_min: Some(0.0),
        x_max: None,
        y_min: None,
        y_max: Some(4.0),
    }];
    let at = |x: f32, y: f32| Pose {
        x,
        y,
        theta: 1.0,
        z: 0.0,
    };
    assert_eq!(wall_overhang(&walls, &fp, &at(1.0, 1.0)), 0.0);
    assert!((wall_overhang(&walls, &fp, &at(0.25, 1.0)) - 0.25).abs() < 1e-6);
    assert!((wall_overhang(&walls, &fp, &at(0.25, 3.75)) - 0.5).abs() < 1e-6);
}
