//! Floating-point operation counts of the CPU lane kernels, counted from their code.
//!
//! The kernels tally, per lane group, which pieces of work they ran (rollout steps, cost
//! terms in their windows, obstacle and robot–robot penalty evaluations, swept
//! sub-poses, candidate noise); this module holds what one lane of each piece costs. The
//! counts are of f32 operations the code executes: every add, subtract, multiply, divide
//! and square root counts 1 (the kernels use no fused multiply-add, so there is nothing to
//! count twice); compares, selects, `min`/`max`/`abs`/`clamp`/ReLU, negations, bit
//! operations and integer arithmetic count 0. Lanes are counted as executed: padded lanes
//! and the lanes of a group whose penalty ran for only some of them count like the others,
//! since the vector unit did that work. Scalar set-up per lane group (broad-phase boxes,
//! grid queries, weights) and the softmax reduction (under 3 % of thread time on the
//! shipped worlds) are left out. The constants were counted by reading the functions named
//! on each and are exact for them up to those rules.
//!
//! `report.json`'s `throughput.gflops` divides the plan's count by its wall time, and
//! [`super::roofline`] measures the machine's peak to compare it with.

use crate::cost::Term;
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, Placed};
use crate::problem::LocalProblem;

/// [`super::lanes::sincos`]: reduction 9, the two polynomials 7 + 9, r² 1.
pub const SINCOS: u64 = 26;
/// [`super::ln`]: mantissa halving 1, f and f² 2, the polynomial 16, the tail 7.
pub const LN: u64 = 26;
/// [`super::lanes::tan_small`]: x² 1, six Horner steps 12, x + x·x²·p 3.
pub const TAN_SMALL: u64 = 16;

/// One Box–Muller pair of the candidate noise ([`super::lane_rng`]'s `normal_pair`): the two
/// uniforms 2, `ln` and the radius 3 + [`LN`], the angle 1 + [`SINCOS`], the two products 2.
pub const NORMAL_PAIR: u64 = 8 + LN + SINCOS;
/// Forming one candidate control from a normal: `σ·ε + centre`.
pub const CANDIDATE_CONTROL: u64 = 2;

/// Interpolating one swept sub-pose of all lanes ([`super::lanes`]' `between`): position 6,
/// heading blend 6, its norm 5, the normalised vector 2, the shape centre 4.
pub const BETWEEN: u64 = 23;
/// The per-lane reach test of one robot–robot check (`robot_pair`): offsets 2, squared
/// distance 3, height gap 1.
pub const PAIR_CULL: u64 = 6;
/// Adding a weighted pair penalty to a lane's sum.
pub const PAIR_ADD: u64 = 2;

/// Lane-group noise of `len` controls: [`NORMAL_PAIR`] per two controls and
/// [`CANDIDATE_CONTROL`] per control, for one lane.
pub fn noise(len: usize) -> u64 {
    len.div_ceil(2) as u64 * NORMAL_PAIR + len as u64 * CANDIDATE_CONTROL
}

/// One lane's dynamics step ([`super::lanes`]' `step`, `climb` when the robot has elevator
/// zones) and, for boxes, the shape centre (4).
pub fn dynamics_step(d: &Dynamics, fp: &Footprint, zones: bool) -> u64 {
    let model = match *d {
        // x, y: 6 each; vx, vy: 2 each
        Dynamics::DoubleIntegrator { .. } => 16,
        Dynamics::Bicycle { max_steer, .. } | Dynamics::ElevatorBicycle { max_steer, .. } => {
            let tan = if max_steer <= super::lanes::TAN_SMALL_MAX {
                TAN_SMALL
            } else {
                SINCOS + 1
            };
            // x, y: 3 each; θ: 4; v: 2; the new heading's sine and cosine
            let climb = if matches!(d, Dynamics::ElevatorBicycle { .. }) && zones {
                // centre 4, axes 4, corners 16 (zone tests are compares)
                24
            } else {
                0
            };
            tan + 12 + SINCOS + climb
        }
        // x, y: 3 each; v: 2
        Dynamics::Longitudinal { .. } => 8,
    };
    let centre = if matches!(fp, Footprint::Rect { .. }) {
        4
    } else {
        0
    };
    model + centre
}

/// How many of the steps `t = 1..=steps` fall in a term's window of the last `last` steps
/// of `horizon` (all with `None`).
pub fn window_steps(steps: usize, horizon: usize, last: Option<usize>) -> u64 {
    match last {
        Some(k) if k < horizon => steps.saturating_sub(horizon - k) as u64,
        _ => steps as u64,
    }
}

/// One lane's flops over `steps` rollout steps of `prob` for everything but the contact
/// terms (which the kernel counts as it evaluates them): the dynamics, the control effort
/// (2 per control and step, 3 per candidate for its root), and the goal, speed, heading
/// and boundary terms in their windows (13, 14, 3 or 5, 6 and 2 per step, 15 or 21 with a
/// body part for a disc or a box), and the obstacle
/// term's own arithmetic.
pub fn rollout(prob: &LocalProblem, steps: usize) -> u64 {
    let m = prob.control_dim() as u64;
    let per_step = dynamics_step(&prob.dynamics, &prob.footprint, !prob.zones.is_empty());
    let mut f = steps as u64 * (per_step + 2 * m);
    let horizon = prob.horizon;
    for term in &prob.costs {
        f += match *term {
            Term::GoalSquared { last, .. } => 13 * window_steps(steps, horizon, last),
            Term::GoalDistance { last, .. } => 14 * window_steps(steps, horizon, last),
            Term::Speed { last, .. } => {
                let per = if matches!(prob.dynamics, Dynamics::DoubleIntegrator { .. }) {
                    5
                } else {
                    3
                };
                per * window_steps(steps, horizon, last)
            }
            Term::GoalHeading { last, .. } => 6 * window_steps(steps, horizon, last),
            // the body part: a box's world extent (6), its four sides against the bounds
            // (4 + 4 subtractions, 3 additions of the clamped overhangs) and the weighting
            // (2); a disc's extent is its radius
            Term::Boundary { body, .. } if body != 0.0 => {
                let extent = if matches!(prob.footprint, Footprint::Rect { .. }) {
                    6
                } else {
                    0
                };
                (2 + 13 + extent) * steps as u64
            }
            Term::Boundary { .. } => 2 * steps as u64,
            Term::ControlEffort { .. } => 3,
            // weighting the step's sum 2, and per swept sub-pose adding its sum (the
            // interpolation, computed once per step for every term that uses it, and the
            // look-ups and penalties are counted where they run)
            Term::ObstacleClearance { swept, .. } => steps as u64 * (2 + swept as u64),
            Term::RobotCollision { .. } => 0,
        };
    }
    f
}

/// One lane's obstacle-grid look-up (`ObstacleGrid::mask_union`): the two cell
/// coordinates 4, their floors 6 and offsets 2; with a heading layer 11 more.
pub fn grid_lookup(heading: bool) -> u64 {
    if heading { 23 } else { 12 }
}

/// One lane's clearance penalty against one obstacle (`obstacle_lanes`,
/// `obstacle_depth_lanes`): disc 14 (depth 17), box in a flat world 15, box 19 (depth 25).
pub fn obstacle(circle: bool, flat: bool, depth: bool) -> u64 {
    match (circle, depth) {
        (true, false) => 14,
        (true, true) => 17,
        (false, true) => 25,
        (false, false) if flat => 15,
        (false, false) => 19,
    }
}

/// One lane's robot–robot penalty against a placed neighbour once some lane of the group
/// is within reach (`robot_pair`, `contact_penalties`), [`PAIR_ADD`] included: discs 6,
/// disc and box 14 (13 more with depth terms), two boxes 36 by the separating-axis test
/// (37 for the overlap depth, 3 more with depth terms); a margin adds 1.
pub fn pair_penalty(circle: bool, other: &Placed, plain: bool, depth: bool) -> u64 {
    let base = match (circle, other) {
        (true, Placed::Circle(_)) => 6,
        (true, Placed::Rect(_)) | (false, Placed::Circle(_)) => {
            if depth {
                27
            } else {
                14
            }
        }
        (false, Placed::Rect(_)) => {
            if plain {
                36
            } else if depth {
                40
            } else {
                37
            }
        }
    };
    base + PAIR_ADD + if plain { 0 } else { 1 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_count_the_last_steps_only() {
        assert_eq!(window_steps(10, 10, None), 10);
        assert_eq!(window_steps(10, 10, Some(3)), 3);
        assert_eq!(window_steps(6, 10, Some(3)), 0);
        assert_eq!(window_steps(8, 10, Some(3)), 1);
        assert_eq!(window_steps(10, 10, Some(20)), 10);
    }

    #[test]
    fn noise_counts_one_pair_per_two_controls() {
        assert_eq!(noise(2), NORMAL_PAIR + 4);
        assert_eq!(noise(3), 2 * NORMAL_PAIR + 6);
    }
}
