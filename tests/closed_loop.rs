//! The closed loop past T: a robot whose plant is too weak to reach its goal by T gets
//! there when the world lets the run go on (`horizon_extension`), the run ends when the
//! goals are reached, and without an extension it ends at T as before.

use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::experiment::plan_world;
use dmbd::planner::PlannerKind;
use dmbd::sim::closed_loop::{ClosedLoopOptions, execute_closed_loop};
use dmbd::world::disturbance::{Disturbances, Mismatch};
use dmbd::world::{Scenario, build, parse};

/// One disc robot (double integrator, 1 m/s² in the model) from the origin to (10, 0) in
/// 40 steps of 0.25 s, with `extra` spliced into the world.
fn world(extra: &str) -> Scenario {
    world_text(extra).unwrap()
}

fn world_text(extra: &str) -> Result<Scenario, dmbd::world::WorldError> {
    let text = format!(
        "World(name: \"late\", dt: 0.25, horizon: 40,
         diffusion: DiffusionParams(steps: 30, beta0: 1e-4, beta_t: 0.02),
         robots: [Robot(name: \"a\", dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0),
         footprint: Circle(radius: 0.5), start: [0.0, 0.0, 0.0, 0.0], goal: [10.0, 0.0],
         costs: [GoalSquared(weight: 1.0, last: 1), ControlEffort(weight: 0.01)],
         samples: 256, temperature: 0.1)],
         success: SuccessCriteria(goal_tolerance: 0.5), {extra})"
    );
    build(
        parse(&text, "late.ron").unwrap(),
        std::path::Path::new("late.ron"),
        0,
    )
}

/// The plant accelerates at 15 % of the model's rate: at most 7.5 m in the 10 s of T.
fn weak() -> Disturbances {
    Disturbances {
        mismatch: vec![Mismatch {
            robot: "*".into(),
            parameter: "max_accel".into(),
            factor: 0.15,
        }],
        ..Default::default()
    }
}

fn run(
    sc: &Scenario,
    extension: Option<usize>,
) -> (dmbd::sim::Execution, dmbd::sim::closed_loop::Replanning) {
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let o = plan_world(sc, PlannerKind::Dmbd, backend.clone()).unwrap();
    assert!(o.validation.success, "the first plan: {:?}", o.validation);
    let opts = ClosedLoopOptions {
        every: 5,
        replan_steps: 6,
        extension,
        ..Default::default()
    };
    execute_closed_loop(sc, backend, &o.controls, &o.poses, &weak(), opts)
}

#[test]
fn a_late_robot_reaches_its_goal_past_t_when_the_world_allows_it() {
    let sc = world("horizon_extension: 80");
    assert_eq!(sc.horizon_extension, 80);
    let (ex, rp) = run(&sc, None);
    assert_eq!(rp.extension_limit, 80);
    assert_eq!(rp.horizon, 40);
    assert!(rp.steps_executed > 40, "{}", rp.steps_executed);
    assert!(rp.steps_executed < 120, "{}", rp.steps_executed);
    assert_eq!(rp.ended_by, "goals reached");
    assert_eq!(ex.goal_reached, vec![Some(true)], "{:?}", ex.goal_distance);
    assert!(ex.success);
    // the executed poses cover every step run, and the loop replanned past T
    assert_eq!(ex.poses[0].len(), rp.steps_executed + 1);
    assert!(rp.cycles.iter().any(|c| c.start_step > 40));
    // a replan keeps at least two periods ahead, never past the limit
    for c in &rp.cycles {
        let h = c.poses[0].len() - 1;
        assert!(h >= 10 || c.start_step + h == 120, "{} + {h}", c.start_step);
        assert!(c.start_step + h <= 120);
    }
}

#[test]
fn without_an_extension_the_run_ends_at_t() {
    let sc = world("");
    let (ex, rp) = run(&sc, None);
    assert_eq!((rp.steps_executed, rp.extension_limit), (40, 0));
    assert_eq!(rp.ended_by, "horizon");
    assert_eq!(ex.poses[0].len(), 41);
    assert_eq!(ex.goal_reached, vec![Some(false)], "{:?}", ex.goal_distance);
    // the flag's value replaces the world's
    let (_, rp) = run(&world("horizon_extension: 80"), Some(0));
    assert_eq!((rp.steps_executed, rp.extension_limit), (40, 0));
}

#[test]
fn an_extension_past_the_largest_horizon_is_refused() {
    let e = world_text("horizon_extension: 999999999").unwrap_err();
    assert!(e.to_string().contains("horizon_extension"), "{e}");
}
