//! `trajectories.csv` (issue 19, "Data out"): small worlds of every dynamics model are
//! planned and executed through the library, written as CSV, read back with an RFC 4180
//! parser and compared with the outcome, the report and the execution.

use std::path::Path;
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::experiment::{Outcome, plan_world};
use dmbd::math::Real;
use dmbd::planner::PlannerKind;
use dmbd::report::csv::{
    HEADER, trajectories_csv, trajectories_csv_max_len, write_trajectories_csv,
};
use dmbd::sim::{Disturbances, Execution, execute_open_loop};
use dmbd::validation::{rollout_team, team_poses};
use dmbd::world::{self, Overrides, Scenario};

/// A shipped world with few samples and denoising steps (and one attempt), so that
/// planning takes a fraction of a second.
fn scenario(name: &str, horizon: Option<usize>) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    let mut sc = world::load(
        &path,
        1,
        &Overrides {
            samples: Some(16),
            steps: Some(4),
            horizon,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap();
    sc.attempts = 1;
    sc
}

fn plan_and_execute(sc: &Scenario) -> (Outcome, Execution) {
    let backend = Arc::new(CpuBackend::new(2).unwrap());
    let o = plan_world(sc, PlannerKind::Dmbd, backend).unwrap();
    let ex = execute_open_loop(sc, &o.controls, &o.poses, &Disturbances::default());
    (o, ex)
}

/// RFC 4180 records of `text` (LF line ends; a quoted field may hold `,`, `""` and LF).
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut row = Vec::new();
    let mut field = String::new();
    let mut chars = text.chars().peekable();
    let mut fresh = true; // at the start of a field
    while let Some(c) = chars.next() {
        match c {
            '"' if fresh => {
                loop {
                    match chars.next().expect("unterminated quoted field") {
                        '"' if chars.peek() == Some(&'"') => {
                            chars.next();
                            field.push('"');
                        }
                        '"' => break,
                        c => field.push(c),
                    }
                }
                assert!(
                    matches!(chars.peek(), Some(',' | '\n')),
                    "text after a closing quote"
                );
                fresh = false;
            }
            '"' => panic!("quote inside an unquoted field: {field}"),
            '\r' => panic!("CR outside a quoted field"),
            ',' => {
                row.push(std::mem::take(&mut field));
                fresh = true;
            }
            '\n' => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
                fresh = true;
            }
            c => {
                field.push(c);
                fresh = false;
            }
        }
    }
    assert!(row.is_empty() && field.is_empty(), "last line has no LF");
    rows
}

/// One data row.
#[derive(Debug)]
struct Row {
    source: String,
    t: Real,
    step: usize,
    robot: String,
    x: Real,
    y: Real,
    theta: Real,
    v: Option<Real>,
    z: Real,
    u: [Option<Real>; 2],
}

fn num(s: &str) -> Real {
    s.parse().unwrap_or_else(|_| panic!("not a number: {s:?}"))
}

fn opt(s: &str) -> Option<Real> {
    (!s.is_empty()).then(|| num(s))
}

fn read(text: &str) -> Vec<Row> {
    let recs = parse_csv(text);
    assert_eq!(recs[0].join(","), HEADER);
    assert_eq!(
        HEADER,
        "source,t_s,step,robot,x_m,y_m,theta_rad,v_mps,z_m,u0,u1"
    );
    recs[1..]
        .iter()
        .map(|r| {
            assert_eq!(r.len(), 11, "{r:?}");
            Row {
                source: r[0].clone(),
                t: num(&r[1]),
                step: r[2].parse().unwrap(),
                robot: r[3].clone(),
                x: num(&r[4]),
                y: num(&r[5]),
                theta: num(&r[6]),
                v: opt(&r[7]),
                z: num(&r[8]),
                u: [opt(&r[9]), opt(&r[10])],
            }
        })
        .collect()
}

/// `a` is `b` wrapped to (−π, π].
fn same_heading(a: Real, b: Real) -> bool {
    let pi = std::f64::consts::PI;
    let a64 = f64::from(a);
    let b64 = f64::from(b);
    let in_range = a64 > -pi - 1e-6 && a64 <= pi + 1e-6;
    let d = a64 - b64;
    let unchanged = b64 > -pi && b64 <= pi;
    in_range
        && if unchanged {
            a == b
        } else {
            d.sin().abs() < 1e-5 && d.cos() > 0.0
        }
}

/// `t · dt` with dt's decimal (`0.1`), rounded to `f32`.
fn t_s(sc: &Scenario, t: usize) -> Real {
    let dt: f64 = sc.dt.to_string().parse().unwrap();
    (t as f64 * dt) as Real
}

/// Every check of the CSV of `sc`'s plan (`o`) and execution (`ex`).
fn check(sc: &Scenario, o: &Outcome, ex: Option<&Execution>, text: &str) {
    let rows = read(text);
    let n = sc.robots.len();
    let t_max = sc.horizon;
    let sources = if ex.is_some() { 2 } else { 1 };
    assert_eq!(rows.len(), sources * n * (t_max + 1));
    assert!(text.len() <= trajectories_csv_max_len(sc, ex.is_some()));
    let mut bytes = Vec::new();
    write_trajectories_csv(&mut bytes, sc, &o.controls, ex).unwrap();
    assert_eq!(bytes, text.as_bytes(), "streamed and string CSV differ");
    let mut it = rows.iter();
    for (k, r) in sc.robots.iter().enumerate() {
        let m = r.dynamics.control_dim();
        let tr = &o.report.trajectories[k];
        for t in 0..=t_max {
            let row = it.next().unwrap();
            let p = &o.poses[k][t];
            assert_eq!(
                (row.source.as_str(), row.step, row.robot.as_str()),
                ("plan", t, r.name.as_str())
            );
            assert_eq!(row.t, t_s(sc, t));
            assert!((f64::from(row.t) - t as f64 * f64::from(sc.dt)).abs() < 1e-5);
            assert_eq!((row.x, row.y, row.z), (p.x, p.y, p.z), "{row:?} {p:?}");
            assert!(same_heading(row.theta, p.theta), "{row:?} {p:?}");
            // the speed from the report's states (its state_names say the layout)
            let s = &tr.states[t];
            let v = match tr.state_names {
                ["px", "py", "vx", "vy"] => (f64::from(s[2]).hypot(f64::from(s[3]))) as Real,
                ["x", "y", "z", "theta", "v"] => s[4],
                ["x", "y", "theta", "v"] => s[3],
                other => panic!("unknown layout {other:?}"),
            };
            assert_eq!(row.v, Some(v), "{row:?}");
            for d in 0..2 {
                let want = (t < t_max && d < m).then(|| o.controls[k][t * m + d]);
                assert_eq!(row.u[d], want, "{row:?}");
                if let Some(u) = want {
                    assert_eq!(u, tr.controls[t][d]);
                }
            }
        }
    }
    if let Some(ex) = ex {
        for (k, r) in sc.robots.iter().enumerate() {
            assert_eq!(ex.poses[k].len(), t_max + 1);
            for (t, p) in ex.poses[k].iter().enumerate() {
                let row = it.next().unwrap();
                assert_eq!(
                    (row.source.as_str(), row.step, row.robot.as_str()),
                    ("executed", t, r.name.as_str())
                );
                assert_eq!(row.t, t_s(sc, t));
                assert_eq!((row.x, row.y, row.z), (p[0], p[1], p[3]), "{row:?} {p:?}");
                assert!(same_heading(row.theta, p[2]), "{row:?} {p:?}");
                assert_eq!((row.v, row.u), (None, [None, None]), "{row:?}");
            }
        }
    }
    assert!(it.next().is_none());
}

fn plan_write_check(sc: &Scenario) -> (Outcome, Execution, String) {
    let (o, ex) = plan_and_execute(sc);
    let plan_only = trajectories_csv(sc, &o.controls, None);
    check(sc, &o, None, &plan_only);
    let text = trajectories_csv(sc, &o.controls, Some(&ex));
    check(sc, &o, Some(&ex), &text);
    assert!(text.starts_with(&plan_only));
    (o, ex, text)
}

#[test]
fn csv_of_bicycles_in_parking_reads_back_as_plan_and_execution() {
    let sc = scenario("parking.ron", None);
    let (_, _, text) = plan_write_check(&sc);
    assert!(text.lines().nth(1).unwrap().starts_with("plan,0,0,"));
}

#[test]
fn csv_of_double_integrators_reads_back_and_names_round_trip() {
    let mut sc = scenario("circ_swap_2.ron", None);
    let (o, ex) = plan_and_execute(&sc);
    // names with a comma, quotes and a line break: the planner never reads names here
    sc.robots[0].name = "a,\"b\"".into();
    sc.robots[1].name = "two\nlines".into();
    let text = trajectories_csv(&sc, &o.controls, Some(&ex));
    assert!(text.contains("\"a,\"\"b\"\"\""), "{}", &text[..300]);
    check(&sc, &o, Some(&ex), &text);
    // a double integrator has no heading: 0, and its speed is the velocity's norm
    let rows = read(&text);
    assert!(rows.iter().all(|r| r.theta == 0.0));
    assert!(rows.iter().filter_map(|r| r.v).all(|v| v >= 0.0));
    assert!(rows.iter().filter_map(|r| r.v).any(|v| v > 0.0));
}

#[test]
fn csv_of_elevator_robots_has_their_height() {
    let sc = scenario("multi_floor_2.ron", None);
    plan_write_check(&sc);
    // a robot that starts inside an elevator zone and stands still climbs to the top
    let mut sc = scenario("multi_floor_2.ron", Some(30));
    // (x, y, z, θ, v): in the zone at (−20…−10)², on the ground floor, standing
    let s = &mut sc.robots[0].start;
    (s[0], s[1], s[2], s[4]) = (-15.0, -15.0, 0.0, 0.0);
    let controls: Vec<Vec<Real>> = sc
        .robots
        .iter()
        .map(|r| vec![0.0; sc.horizon * r.dynamics.control_dim()])
        .collect();
    let poses = team_poses(&sc, &rollout_team(&sc, &controls));
    let rows = read(&trajectories_csv(&sc, &controls, None));
    let z: Vec<Real> = rows
        .iter()
        .filter(|r| r.robot == "r0")
        .map(|r| r.z)
        .collect();
    let want: Vec<Real> = poses[0].iter().map(|p| p.z).collect();
    assert_eq!(z, want);
    assert_eq!((z[0], z[1], z[20], z[30]), (0.0, 0.25, 5.0, 5.0));
}

#[test]
fn csv_of_longitudinal_robots_has_one_control() {
    let sc = scenario("rush_hour.ron", None);
    let (_, _, text) = plan_write_check(&sc);
    let rows = read(&text);
    assert!(
        rows.iter()
            .filter(|r| r.source == "plan" && r.step < sc.horizon)
            .all(|r| r.u[0].is_some() && r.u[1].is_none())
    );
}

#[test]
fn csv_headings_are_wrapped() {
    // a bicycle that circles at full lock turns through several multiples of π
    let sc = scenario("parking.ron", Some(120));
    let controls: Vec<Vec<Real>> = sc
        .robots
        .iter()
        .map(|_| (0..sc.horizon).flat_map(|_| [1.0, 0.25]).collect())
        .collect();
    let poses = team_poses(&sc, &rollout_team(&sc, &controls));
    let turned = poses[0].last().unwrap().theta - poses[0][0].theta;
    assert!(turned > 3.0 * std::f32::consts::PI, "{turned}");
    let rows = read(&trajectories_csv(&sc, &controls, None));
    let pi = std::f64::consts::PI;
    for (row, p) in rows.iter().zip(poses.iter().flatten()) {
        assert!(f64::from(row.theta) > -pi - 1e-6 && f64::from(row.theta) <= pi + 1e-6);
        assert!(same_heading(row.theta, p.theta), "{row:?} {p:?}");
    }
}
