//! Arrive and stop (a world's `arrive`): the term it adds to every robot's costs, the
//! final-speed check of the plan, of the execution in rapier2d and of a robot's own check
//! (the repair phase's), its field errors, `--no-arrive`, and a plan that stops.

use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::broadcast::{Broadcast, BroadcastEntry};
use dmbd::cost::Term;
use dmbd::math::Real;
use dmbd::planner::dmbd::{Dmbd, DmbdOptions};
use dmbd::planner::run;
use dmbd::problem::LocalProblem;
use dmbd::sim::{Disturbances, execute_open_loop};
use dmbd::validation::{rollout_team, team_poses, validate_controls};
use dmbd::world::{Overrides, Scenario, WorldError, apply_overrides, build, parse};

mod common;

/// One disc robot (double integrator, 1 m/s²) from the origin to (10, 0) in 40 steps of
/// 0.25 s, with `arrive` and `success_extra` spliced into the world's text.
fn text(arrive: &str, success_extra: &str) -> String {
    format!(
        "World(name: \"arrive\", dt: 0.25, horizon: 40,\n\
         diffusion: DiffusionParams(steps: 30, beta0: 1e-4, beta_t: 0.02),\n\
         robots: [Robot(name: \"a\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0),\n\
         footprint: Circle(radius: 0.5), start: [0.0, 0.0, 0.0, 0.0], goal: [10.0, 0.0],\n\
         costs: [GoalSquared(weight: 1.0, last: 1), ControlEffort(weight: 0.01)],\n\
         samples: 256, temperature: 0.1)],\n\
         success: SuccessCriteria(goal_tolerance: 1.0{success_extra}),\n\
         {arrive})"
    )
}

fn load(arrive: &str, success_extra: &str, o: &Overrides) -> Result<Scenario, WorldError> {
    let t = text(arrive, success_extra);
    let mut w = parse(&t, "arrive.ron")?;
    apply_overrides(&mut w, o);
    build(w, std::path::Path::new("arrive.ron"), 0).map_err(|e| e.located(&t))
}

const ARRIVE: &str = "arrive: Arrive(speed_tolerance: 0.25, weight: 2.0, last: 4)";

/// `[ax, ay]` per step: `a` m/s² for `up` steps, coast, `−a` for `down` steps, then rest.
fn profile(sc: &Scenario, a: Real, up: usize, coast: usize, down: usize) -> Vec<Vec<Real>> {
    let u = (0..sc.horizon)
        .flat_map(|t| {
            let ax = if t < up {
                a
            } else if t < up + coast {
                0.0
            } else if t < up + coast + down {
                -a
            } else {
                0.0
            };
            [ax, 0.0]
        })
        .collect();
    vec![u]
}

/// Ends at (10, 0) exactly at rest: 1 m/s² for 2 s (2 m), 3 s at 2 m/s (6 m), −1 m/s² for
/// 2 s (2 m), then 3 s at rest.
fn stops(sc: &Scenario) -> Vec<Vec<Real>> {
    profile(sc, 1.0, 8, 12, 8)
}

/// Accelerate to 1 m/s in 1 s, then coast: 9.5 m at the end, still at 1 m/s.
fn keeps_moving(sc: &Scenario) -> Vec<Vec<Real>> {
    profile(sc, 1.0, 4, 1000, 0)
}

#[test]
fn arrive_adds_the_terminal_speed_term_and_the_tolerance() {
    let sc = load(ARRIVE, "", &Overrides::default()).unwrap();
    assert_eq!(sc.success.final_speed_tolerance, Some(0.25));
    assert_eq!(
        sc.robots[0].costs.last(),
        Some(&Term::Speed {
            weight: 2.0,
            last: Some(4)
        })
    );
    assert_eq!(sc.robots[0].costs.len(), 3);
    // weight 0: the check only
    let sc = load(
        "arrive: Arrive(speed_tolerance: 0.25, weight: 0.0, last: 4)",
        "",
        &Overrides::default(),
    )
    .unwrap();
    assert_eq!(sc.success.final_speed_tolerance, Some(0.25));
    assert_eq!(sc.robots[0].costs.len(), 2);
    // --no-arrive: the world as if it had no `arrive`
    let off = Overrides {
        no_arrive: true,
        ..Default::default()
    };
    assert_eq!(
        load(ARRIVE, "", &off).unwrap(),
        load("", "", &Overrides::default()).unwrap()
    );
    // the tolerance alone checks without a term
    let sc = load("", ", final_speed_tolerance: 0.5", &Overrides::default()).unwrap();
    assert_eq!(sc.success.final_speed_tolerance, Some(0.5));
    assert_eq!(sc.robots[0].costs.len(), 2);
}

#[test]
fn bad_arrive_fields_name_their_path_line_and_column() {
    for (arrive, extra, field, says) in [
        (
            "arrive: Arrive(speed_tolerance: 0.0, weight: 1.0, last: 4)",
            "",
            "arrive.speed_tolerance",
            "> 0",
        ),
        (
            "arrive: Arrive(speed_tolerance: 0.2, weight: -1.0, last: 4)",
            "",
            "arrive.weight",
            "≥ 0",
        ),
        (
            "arrive: Arrive(speed_tolerance: 0.2, weight: 1.0, last: 41)",
            "",
            "arrive.last",
            "1..=40",
        ),
        (
            ARRIVE,
            ", final_speed_tolerance: 0.5",
            "success.final_speed_tolerance",
            "one or the other",
        ),
        (
            "",
            ", final_speed_tolerance: -1.0",
            "success.final_speed_tolerance",
            "> 0",
        ),
    ] {
        let e = load(arrive, extra, &Overrides::default()).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains(says), "{msg}");
        assert!(
            matches!(e, WorldError::InvalidAt { line, .. } if line >= 6),
            "no position: {msg}"
        );
    }
    // an unknown field of Arrive is a parse error
    let e = load(
        "arrive: Arrive(speed_tolerance: 0.2, weight: 1.0, last: 4, stop: true)",
        "",
        &Overrides::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("stop"), "{e}");
}

#[test]
fn the_plan_check_fails_a_robot_that_ends_moving() {
    let sc = load(ARRIVE, "", &Overrides::default()).unwrap();
    let v = validate_controls(&sc, &stops(&sc));
    assert!(v.success, "{v:?}");
    assert_eq!(v.stopped, vec![Some(true)]);
    assert!(v.final_speed[0].abs() < 1e-5, "{:?}", v.final_speed);
    let v = validate_controls(&sc, &keeps_moving(&sc));
    assert_eq!(v.goal_reached, vec![Some(true)], "{v:?}");
    assert!(!v.success);
    assert_eq!(v.stopped, vec![Some(false)]);
    assert!((v.final_speed[0] - 1.0).abs() < 1e-5, "{:?}", v.final_speed);
    // without `arrive` the same plan succeeds and its speed is not judged
    let sc = load("", "", &Overrides::default()).unwrap();
    let v = validate_controls(&sc, &keeps_moving(&sc));
    assert!(v.success);
    assert_eq!(v.stopped, vec![None]);
}

#[test]
fn the_execution_in_rapier_fails_a_robot_that_ends_moving() {
    let sc = load(ARRIVE, "", &Overrides::default()).unwrap();
    for (u, at_rest) in [(stops(&sc), true), (keeps_moving(&sc), false)] {
        let poses = team_poses(&sc, &rollout_team(&sc, &u));
        let ex = execute_open_loop(&sc, &u, &poses, &Disturbances::default());
        assert!(ex.contacts.is_empty());
        assert_eq!(ex.goal_reached, vec![Some(true)]);
        assert_eq!(ex.stopped, vec![Some(at_rest)], "{:?}", ex.final_speed);
        assert_eq!(ex.success, at_rest);
        // the plan check and the execution agree on the speed (no model mismatch here)
        let v = validate_controls(&sc, &u);
        assert!((ex.final_speed[0] - v.final_speed[0]).abs() < 1e-4);
    }
}

#[test]
fn a_robots_own_check_sees_that_it_ends_moving() {
    let sc = load(ARRIVE, "", &Overrides::default()).unwrap();
    let p = LocalProblem::from_scenario(&sc, 0);
    for (u, moving) in [(stops(&sc), false), (keeps_moving(&sc), true)] {
        let poses = p.rollout_poses(&u[0]);
        let b = Broadcast::new(
            0,
            vec![BroadcastEntry::new(
                p.name.clone(),
                p.footprint,
                poses.clone(),
            )],
        );
        let speed = p.checked_final_speed(&u[0]);
        let c = p.check_plan(&poses, &b, speed);
        assert_eq!(c.moving, moving);
        assert_eq!(c.failed(), moving);
        assert!(!c.goal_missed);
    }
    // a world without the tolerance: no rollout, nothing to fail
    let sc = load("", "", &Overrides::default()).unwrap();
    let p = LocalProblem::from_scenario(&sc, 0);
    assert_eq!(p.checked_final_speed(&keeps_moving(&sc)[0]), None);
}

#[test]
fn dmbd_plans_a_stop_at_the_goal_when_the_world_asks_for_it() {
    // one seed at a small size: with the term the plan ends at rest and passes; the same
    // world without it ends the plan faster than the tolerance on this seed (the goal term
    // looks only at the last step)
    let plan = |arrive: &str| {
        let sc = load(arrive, "", &Overrides::default()).unwrap();
        let backend = Arc::new(CpuBackend::new(2).unwrap());
        let mut p = Dmbd::new(
            &sc,
            backend,
            DmbdOptions {
                seed: 3,
                history_every: 0,
            },
        );
        let r = run(&mut p);
        validate_controls(&sc, &r.controls)
    };
    let on = plan(ARRIVE);
    assert!(on.success, "{on:?}");
    assert!(on.final_speed[0] <= 0.25, "{:?}", on.final_speed);
    let off = plan("arrive: Arrive(speed_tolerance: 0.25, weight: 0.0, last: 4)");
    assert_eq!(off.goal_reached, vec![Some(true)], "{off:?}");
    assert!(off.final_speed[0] > 0.25, "{:?}", off.final_speed);
}

#[test]
fn the_summary_says_which_robot_still_moves() {
    // the CLI on the world file: exit 1, the final-speed column says MOVING
    let d = common::tmpdir("summary");
    let path = d.join("moving.ron");
    // a tolerance no plan of this size meets: the robot must reach 10 m in 10 s
    std::fs::write(
        &path,
        text(
            "arrive: Arrive(speed_tolerance: 0.000001, weight: 0.0, last: 4)",
            "",
        ),
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "world",
            path.to_str().unwrap(),
            "--threads",
            "2",
            "--execute",
            "none",
        ];
        args.extend(extra);
        let out = common::dmbd(&args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (code, s) = run(&[]);
    assert_eq!(code, Some(1), "{s}");
    assert!(s.contains("MOVING"), "{s}");
    // --no-arrive: the same world's plan is not judged by its speed
    let (code, s) = run(&["--no-arrive"]);
    assert_ne!(code, Some(2), "{s}");
    assert!(!s.contains("MOVING") && !s.contains("at rest"), "{s}");
}
