//! Scalar type and the planar pose shared by every module.
//!
//! Everything numeric in the planner is `f32` ([`Real`]), matching the reference
//! implementation's float32 arithmetic. A [`Pose`] is what one robot broadcasts per time
//! step: its reference point, heading and floor height.

use serde::{Deserialize, Serialize};

/// The planner's scalar type (the reference computes in float32).
pub type Real = f32;

/// A robot's pose at one time step: reference point `(x, y)`, heading `theta` (radians,
/// never wrapped) and floor height `z` (0 on the ground floor).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x of the reference point (m).
    pub x: Real,
    /// y of the reference point (m).
    pub y: Real,
    /// Heading (rad), counter-clockwise from +x.
    pub theta: Real,
    /// Floor height (m); robots interact only when their heights agree within [`SAME_FLOOR_EPS`].
    pub z: Real,
}

/// Two robots are on the same floor when their heights differ by less than this (m).
pub const SAME_FLOOR_EPS: Real = 1e-3;

impl Pose {
    /// A pose on the ground floor.
    pub fn new(x: Real, y: Real, theta: Real) -> Self {
        Pose {
            x,
            y,
            theta,
            z: 0.0,
        }
    }

    /// Squared planar distance between the reference points.
    #[inline]
    pub fn dist_sq(&self, other: &Pose) -> Real {
        let dx = self.x - other.x;
        let dy = self.y - other.y;
        dx * dx + dy * dy
    }

    /// Whether two poses are on the same floor.
    #[inline]
    pub fn same_floor(&self, other: &Pose) -> bool {
        (self.z - other.z).abs() < SAME_FLOOR_EPS
    }
}

/// `max(0, a)`.
#[inline]
pub fn relu(a: Real) -> Real {
    if a > 0.0 { a } else { 0.0 }
}

/// A length or coordinate for people: at most two decimals, no trailing zeros.
pub fn num(v: Real) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// Three significant digits (temperatures, weights).
pub fn sig3(v: Real) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// The heading error `a − b` wrapped to [−π, π] (rad).
#[inline]
pub fn angle_diff(a: Real, b: Real) -> Real {
    let d = a - b;
    d.sin().atan2(d.cos())
}

/// Whether heading `theta` is within `tolerance` of `goal` (|wrap(θ − θ_goal)| ≤ tolerance);
/// always true without a tolerance.
#[inline]
pub fn heading_within(theta: Real, goal: Real, tolerance: Option<Real>) -> bool {
    tolerance.is_none_or(|tol| angle_diff(theta, goal).abs() <= tol)
}

/// An angle wrapped to (−π, π] in `f64`; an angle already there (or not finite) unchanged.
pub fn wrap_pi(theta: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if !theta.is_finite() || (theta > -PI && theta <= PI) {
        return theta;
    }
    let w = theta.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// [`wrap_pi`] of a planner angle: wrapped in `f64`, rounded to `f32`; a heading already in
/// (−π, π] is returned unchanged (bit for bit).
pub fn wrap_pi_real(theta: Real) -> Real {
    wrap_pi(f64::from(theta)) as Real
}

/// A planner number as the shortest decimal that gives its `f32`, in `f64` (`0.1`, not
/// the `f32` 0.100000001…): what the outputs print and compute times from.
pub fn shortest_decimal(x: Real) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}
