//! Every trajectory of a run as one CSV table (`trajectories.csv` of `world --out`).
//!
//! This doc is the reference of the format.
//!
//! # Rows
//!
//! One row per robot per control step `t = 0 … T`: first every robot's *planned*
//! trajectory (`source` = `plan`), robot by robot in id order, steps ascending; then, when
//! the plan was executed in rapier2d, every robot's *executed* poses (`source` =
//! `executed`) in the same order. A plan of N robots over horizon T therefore has
//! N·(T + 1) rows per source.
//!
//! The planned trajectory is the robot's own dynamics model rolled out from its start
//! state with its planned controls (exactly the states `report.json` lists under
//! `trajectories`, and the poses the validation checks). The executed rows are the poses
//! of `report.json`'s `execution.poses`.
//!
//! # Columns
//!
//! Header: `source,t_s,step,robot,x_m,y_m,theta_rad,v_mps,z_m,u0,u1` ([`HEADER`]).
//!
//! | column | unit | meaning |
//! |---|---|---|
//! | `source` | | `plan` or `executed` |
//! | `t_s` | s | `step · dt` |
//! | `step` | | control step `t`, `0 … T` (an integer) |
//! | `robot` | | the robot's name (unique in a world) |
//! | `x_m`, `y_m` | m | the robot's reference point |
//! | `theta_rad` | rad | heading, counter-clockwise from +x, wrapped to (−π, π] (the planner never wraps it); `0` for a `DoubleIntegrator`, which has no heading (as in `report.json`'s poses) |
//! | `v_mps` | m/s | speed, see below; empty in `executed` rows |
//! | `z_m` | m | height: an `ElevatorBicycle`'s `z` state, else the robot's fixed floor (the world file's `floor`, 0 unless set) |
//! | `u0`, `u1` | see below | the planned control applied *from* this step to the next, `u(t)`; empty at the last step `t = T`, `u1` empty for models with one control, both empty in `executed` rows |
//!
//! `v_mps` per dynamics model, always the *stored* velocity state (each model clips its
//! velocity at the start of the next step, so a stored value may exceed `max_speed`):
//!
//! | model | `v_mps` | `u0` | `u1` |
//! |---|---|---|---|
//! | `DoubleIntegrator` | `√(vx² + vy²)` (in `f64`, rounded to `f32`), ≥ 0 | `ax` (m/s²) | `ay` (m/s²) |
//! | `Bicycle`, `ElevatorBicycle` | the speed state `v`, signed (< 0 when reversing) | `a` (m/s²) | steering `δ` (rad) |
//! | `Longitudinal` | the speed state `v`, signed | `a` (m/s²) | empty |
//!
//! Controls are as planned, unclipped (the model clips them to its actuator box when it
//! steps), as `report.json`'s `trajectories[k].controls`. Executed rows carry no speed or
//! controls: the execution records poses only, and under disturbances or replanning the
//! applied controls differ from the plan's.
//!
//! # Conventions
//!
//! * Numbers are the planner's `f32` values printed as the shortest decimal that parses
//!   back to the same `f32` (at most 9 significant digits), so reading a column as
//!   `float32` gives exactly the planner's numbers (as `float64`: within 6·10⁻⁸
//!   relative). Plain notation (`12.5`, `-0.031`), exponent notation (`1.5e-7`) for
//!   magnitudes below 10⁻⁴ or from 10⁹ on; zero is `0` (also −0); infinities are `inf`
//!   and `-inf`.
//! * An empty field is a missing value: `v_mps`, `u0`, `u1` where the table above says
//!   so, and a NaN anywhere. In pandas, `read_csv(…, dtype={"robot": str},
//!   keep_default_na=False, na_values=[""])` reads exactly the empty fields as NaN and
//!   keeps every name as text.
//! * `theta_rad` is wrapped in `f64` and then rounded to `f32` (a heading already in
//!   (−π, π] is printed unchanged).
//! * `t_s` is `step · dt` computed in `f64` from dt's decimal (`0.1` as the world file and
//!   `report.json`'s `dt` give it, not the `f32` 0.100000001…) and rounded to `f32`: step
//!   198 of dt = 0.1 is `19.8`.
//! * Fields are quoted per RFC 4180: a name that contains a comma, a double quote, CR or
//!   LF is enclosed in double quotes with its double quotes doubled (`"a,""b"""`). Numbers
//!   and empty fields are never quoted.
//! * Lines end in LF (`\n`), the last one included; the text is UTF-8 without BOM.
//!
//! Memory: the text itself plus one robot's rollout (`O(T)`) at a time;
//! [`write_trajectories_csv`] streams robot by robot and keeps only one robot's rows.

use std::fmt::Write as _;

use crate::dynamics::{Dynamics, State, StepContext};
use crate::math::{Pose, Real, shortest_decimal, wrap_pi_real};
use crate::sim::Execution;
use crate::world::{RobotSpec, Scenario};

/// The header line of the CSV (without its line end).
pub const HEADER: &str = "source,t_s,step,robot,x_m,y_m,theta_rad,v_mps,z_m,u0,u1";

/// The longest text one number takes (sign, 9 digits, point, leading zeros or exponent).
const NUMBER_MAX: usize = 16;

/// The CSV of every robot's planned trajectory and, when `execution` is given, its
/// executed poses (the format is this module's doc). `controls[k]` is robot k's planned
/// `T × m_k` controls, row-major (as `Outcome::controls`); a robot with fewer control rows
/// gets that many steps.
pub fn trajectories_csv(
    sc: &Scenario,
    controls: &[Vec<Real>],
    execution: Option<&Execution>,
) -> String {
    let mut out = String::with_capacity(typical_len(sc, execution.is_some()));
    let mut states = Vec::with_capacity(sc.horizon);
    let dt = shortest_decimal(sc.dt);
    out.push_str(HEADER);
    out.push('\n');
    for (r, u) in sc.robots.iter().zip(controls) {
        plan_rows(&mut out, sc, dt, r, u, &mut states);
    }
    if let Some(ex) = execution {
        for (r, p) in sc.robots.iter().zip(&ex.poses) {
            executed_rows(&mut out, dt, r, p);
        }
    }
    out
}

/// [`trajectories_csv`] written to `w` robot by robot, keeping one robot's rows in memory
/// at a time (the same bytes).
pub fn write_trajectories_csv<W: std::io::Write>(
    w: &mut W,
    sc: &Scenario,
    controls: &[Vec<Real>],
    execution: Option<&Execution>,
) -> std::io::Result<()> {
    let mut buf = String::new();
    let mut states = Vec::with_capacity(sc.horizon);
    let dt = shortest_decimal(sc.dt);
    writeln!(w, "{HEADER}")?;
    for (r, u) in sc.robots.iter().zip(controls) {
        buf.clear();
        plan_rows(&mut buf, sc, dt, r, u, &mut states);
        w.write_all(buf.as_bytes())?;
    }
    if let Some(ex) = execution {
        for (r, p) in sc.robots.iter().zip(&ex.poses) {
            buf.clear();
            executed_rows(&mut buf, dt, r, p);
            w.write_all(buf.as_bytes())?;
        }
    }
    Ok(())
}

/// An upper bound of the length in bytes of [`trajectories_csv`]'s text for `sc` (with
/// the executed rows when `executed`), for memory estimates.
pub fn trajectories_csv_max_len(sc: &Scenario, executed: bool) -> usize {
    let sources = if executed { 2 } else { 1 };
    let step_digits = sc.horizon.max(1).ilog10() as usize + 1;
    let rows: usize = sc
        .robots
        .iter()
        // "executed," + t_s + step + quoted name + 7 numbers, their commas and the line end
        .map(|r| 9 + NUMBER_MAX + 1 + step_digits + 1 + 2 * r.name.len() + 3 + 7 * NUMBER_MAX + 7)
        .sum();
    HEADER.len() + 1 + sources * (sc.horizon + 1) * rows
}

/// What the text usually takes (about 90 bytes a row), to reserve once.
fn typical_len(sc: &Scenario, executed: bool) -> usize {
    let sources = if executed { 2 } else { 1 };
    let names: usize = sc.robots.iter().map(|r| r.name.len()).sum();
    HEADER.len() + 1 + sources * (sc.horizon + 1) * (80 * sc.robots.len() + names)
}

/// Robot `r`'s planned rows: its model rolled out from its start (as
/// [`crate::validation::rollout_team`] does), `states` a reused buffer; `dt` from
/// [`shortest_decimal`].
fn plan_rows(
    out: &mut String,
    sc: &Scenario,
    dt: f64,
    r: &RobotSpec,
    u: &[Real],
    states: &mut Vec<State>,
) {
    let ctx = StepContext {
        dt: sc.dt,
        zones: &sc.elevators,
        footprint: r.footprint,
    };
    r.dynamics.rollout(&r.start, u, &ctx, states);
    let m = r.dynamics.control_dim();
    let steps = states.len();
    for t in 0..=steps {
        let s = if t == 0 { &r.start } else { &states[t - 1] };
        let pose = r.dynamics.pose(s, r.floor);
        row_start(out, "plan", dt, t, r, &pose);
        number(out, speed(&r.dynamics, s));
        out.push(',');
        number(out, pose.z);
        let c = u.get(t * m..(t + 1) * m).filter(|_| t < steps);
        for d in 0..2 {
            out.push(',');
            if let Some(&x) = c.and_then(|c| c.get(d)) {
                number(out, x);
            }
        }
        out.push('\n');
    }
}

/// Robot `r`'s executed rows from its `[x, y, θ, z]` poses.
fn executed_rows(out: &mut String, dt: f64, r: &RobotSpec, poses: &[[Real; 4]]) {
    for (t, p) in poses.iter().enumerate() {
        let pose = Pose {
            x: p[0],
            y: p[1],
            theta: p[2],
            z: p[3],
        };
        row_start(out, "executed", dt, t, r, &pose);
        out.push(','); // no speed
        number(out, pose.z);
        out.push_str(",,\n");
    }
}

/// `source,t_s,step,robot,x_m,y_m,theta_rad,` of one row.
fn row_start(out: &mut String, source: &str, dt: f64, t: usize, r: &RobotSpec, p: &Pose) {
    out.push_str(source);
    out.push(',');
    number(out, (t as f64 * dt) as Real);
    let _ = write!(out, ",{t},");
    field(out, &r.name);
    for x in [p.x, p.y, wrap_pi_real(p.theta)] {
        out.push(',');
        number(out, x);
    }
    out.push(',');
}

/// The `v_mps` of a state (see the module doc).
fn speed(d: &Dynamics, s: &State) -> Real {
    match d {
        Dynamics::DoubleIntegrator { .. } => f64::from(s[2]).hypot(f64::from(s[3])) as Real,
        Dynamics::ElevatorBicycle { .. } => s[4],
        Dynamics::Bicycle { .. } | Dynamics::Longitudinal { .. } => s[3],
    }
}

/// A number as the shortest decimal that round-trips its `f32` (see the module doc).
fn number(out: &mut String, x: Real) {
    let a = x.abs();
    let _ = if x.is_nan() {
        Ok(())
    } else if x == 0.0 {
        write!(out, "0")
    } else if a.is_finite() && !(1e-4..1e9).contains(&a) {
        write!(out, "{x:e}")
    } else {
        write!(out, "{x}")
    };
}

/// A text field, quoted per RFC 4180 when it needs to be.
fn field(out: &mut String, s: &str) {
    if s.contains([',', '"', '\r', '\n']) {
        out.push('"');
        for c in s.chars() {
            if c == '"' {
                out.push('"');
            }
            out.push(c);
        }
        out.push('"');
    } else {
        out.push_str(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn num(x: Real) -> String {
        let mut s = String::new();
        number(&mut s, x);
        s
    }

    #[test]
    fn csv_numbers_round_trip_their_f32_and_stay_short() {
        assert_eq!(num(0.0), "0");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(12.5), "12.5");
        assert_eq!(num(-0.031), "-0.031");
        assert_eq!(num(1.5e-7), "1.5e-7");
        assert_eq!(num(3e9), "3e9");
        assert_eq!(num(Real::NAN), "");
        assert_eq!(num(Real::INFINITY), "inf");
        assert_eq!(num(Real::NEG_INFINITY), "-inf");
        let mut x: Real = -1.234_567_9e-38;
        while x.is_finite() {
            let s = num(x);
            assert_eq!(s.parse::<Real>().unwrap(), x, "{s}");
            assert!(s.len() <= NUMBER_MAX, "{s}");
            assert_eq!(num(-x).parse::<Real>().unwrap(), -x);
            x *= -3.7;
        }
        for x in [
            1e-4,
            9.999_999e-5,
            999_999_940.0,
            1e9,
            0.000_123_456_79,
            -0.000_100_000_01,
        ] {
            let s = num(x);
            assert_eq!(s.parse::<Real>().unwrap(), x, "{s}");
            assert!(s.len() <= NUMBER_MAX, "{s}");
        }
    }

    #[test]
    fn csv_headings_wrap_to_minus_pi_exclusive_pi_inclusive() {
        use std::f32::consts::PI;
        assert_eq!(wrap_pi_real(0.5), 0.5);
        assert_eq!(wrap_pi_real(-3.0), -3.0);
        assert!((wrap_pi_real(0.5 + 4.0 * PI) - 0.5).abs() < 1e-6);
        assert!((wrap_pi_real(-0.5 - 6.0 * PI) + 0.5).abs() < 1e-5);
        // 3π in f32 lies within rounding of ±π: either end is right
        assert!((wrap_pi_real(3.0 * PI).abs() - PI).abs() < 1e-6);
        for k in -50..50 {
            let w = f64::from(wrap_pi_real(k as Real * 0.37));
            assert!(w > -std::f64::consts::PI - 1e-7 && w <= std::f64::consts::PI + 1e-7);
        }
    }

    #[test]
    fn csv_fields_are_quoted_only_when_needed() {
        let q = |s: &str| {
            let mut o = String::new();
            field(&mut o, s);
            o
        };
        assert_eq!(q("r0"), "r0");
        assert_eq!(q("a,\"b\""), "\"a,\"\"b\"\"\"");
        assert_eq!(q("two\nlines"), "\"two\nlines\"");
        assert_eq!(q("ü r"), "ü r");
    }
}
