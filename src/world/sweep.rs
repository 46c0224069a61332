//! What happens between control steps: the physics substeps of a world (how finely the
//! execution in rapier2d, and with it the success check, looks between two steps) and
//! the exact tests of the poses strictly between two steps, linear in position and
//! heading ([`crate::cost::lerp_pose`]), that the plan check and a robot's own check
//! share.

use crate::cost::lerp_pose;
use crate::dynamics::Dynamics;
use crate::geometry::{Footprint, collide_obstacle, collide_placed};
use crate::math::{Pose, Real};
use crate::world::Scenario;
use crate::world::moving::MovingObstacle;

/// Largest number of physics substeps per control step.
pub const MAX_SUBSTEPS: usize = 64;
/// Fraction of the thinnest feature any point may move per physics substep.
pub const SUBSTEP_FRACTION: Real = 0.25;

/// Substeps that keep every point of every robot within [`SUBSTEP_FRACTION`] of the
/// thinnest feature per physics step, from the models' speed and steering limits, with
/// the reason in words.
pub fn substeps_for(sc: &Scenario, plants: &[Dynamics]) -> (usize, String) {
    let (n, worst, thin) = substep_bounds(sc, plants);
    (
        n,
        format!(
            "a point of a robot moves at most {worst:.3} m per control step (speed and \
             steering limits); {n} substeps keep that within {SUBSTEP_FRACTION} × the \
             thinnest feature ({thin:.3} m) per physics step"
        ),
    )
}

/// [`substeps_for`]'s count, the farthest any point moves per control step (m) and the
/// thinnest feature (m).
fn substep_bounds(sc: &Scenario, plants: &[Dynamics]) -> (usize, Real, Real) {
    let dt = sc.dt;
    let mut thin = Real::INFINITY;
    let mut worst: Real = 0.0;
    for (r, d) in sc.robots.iter().zip(plants) {
        let (half, reach) = match r.footprint {
            Footprint::Circle { radius } => (radius, radius),
            Footprint::Rect {
                length,
                width,
                rear,
                ..
            } => (
                0.5 * width.min(length),
                r.footprint.bounding_radius() + ((0.5 - rear) * length).abs(),
            ),
        };
        thin = thin.min(half);
        let (lin, ang) = match *d {
            Dynamics::DoubleIntegrator {
                max_accel,
                max_speed,
            } => (
                std::f32::consts::SQRT_2 * (max_speed * dt + 0.5 * max_accel * dt * dt),
                0.0,
            ),
            Dynamics::Bicycle {
                wheelbase,
                max_steer,
                max_speed,
                ..
            }
            | Dynamics::ElevatorBicycle {
                wheelbase,
                max_steer,
                max_speed,
                ..
            } => (max_speed * dt, max_speed / wheelbase * max_steer.tan() * dt),
            Dynamics::Longitudinal { max_speed, .. } => (max_speed * dt, 0.0),
        };
        worst = worst.max(lin + ang * reach);
    }
    for o in &sc.obstacles {
        thin = thin.min(o.radius);
    }
    // a moving obstacle adds its fastest announced motion per step to the relative motion
    let mut fastest: Real = 0.0;
    for m in &sc.moving_obstacles {
        thin = thin.min(m.radius);
        for w in m.path.windows(2) {
            let d = ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2)).sqrt();
            fastest = fastest.max(d / (w[1].t - w[0].t) * dt);
        }
    }
    worst += fastest;
    let step = SUBSTEP_FRACTION * thin;
    let n = ((worst / step).ceil() as usize).clamp(1, MAX_SUBSTEPS);
    (n, worst, thin)
}

/// Poses per control step at which the success check and the execution look: the physics
/// substeps of the world's nominal team ([`substeps_for`]); the check
/// tests the `n − 1` poses strictly between two steps, at fractions `k / n`.
pub fn check_substeps(sc: &Scenario) -> usize {
    let nominal: Vec<_> = sc.robots.iter().map(|r| r.dynamics).collect();
    substep_bounds(sc, &nominal).0
}

/// Least squared distance over `s ∈ [0, 1]` of the point `d0 + s·(d1 − d0)` from the
/// origin (two reference points moving linearly between control steps: `d` is their
/// difference).
pub fn segment_min_dist_sq(d0: (Real, Real), d1: (Real, Real)) -> Real {
    let (ex, ey) = (d1.0 - d0.0, d1.1 - d0.1);
    let len = ex * ex + ey * ey;
    let s = if len > 0.0 {
        (-(d0.0 * ex + d0.1 * ey) / len).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (x, y) = (d0.0 + s * ex, d0.1 + s * ey);
    x * x + y * y
}

/// Whether a robot of footprint `fp` moving from `p0` to `p1` touches obstacle `ob` at one
/// of the `sub − 1` poses strictly between (`bound`: the footprint's bounding radius).
pub fn between_obstacle(
    fp: &Footprint,
    p0: &Pose,
    p1: &Pose,
    ob: &crate::geometry::Obstacle,
    sub: usize,
    bound: Real,
) -> bool {
    between_disc(fp, [p0, p1], [*ob, *ob], sub, bound)
}

/// Whether a robot of footprint `fp` moving from `p[0]` to `p[1]` touches moving obstacle
/// `m`, itself moving from `path[0]` to `path[1]`, at one of the `sub − 1` poses strictly
/// between (both linear; `bound`: the footprint's bounding radius).
pub fn between_moving(
    fp: &Footprint,
    p: [&Pose; 2],
    m: &MovingObstacle,
    path: [Pose; 2],
    sub: usize,
    bound: Real,
) -> bool {
    between_disc(fp, p, [m.at(&path[0]), m.at(&path[1])], sub, bound)
}

/// Whether a robot of footprint `fp` moving from `p[0]` to `p[1]` touches an obstacle
/// moving from `ob[0]` to `ob[1]` (same radius and height; a fixed one: twice the same) at
/// one of the `sub − 1` poses strictly between, both linear.
fn between_disc(
    fp: &Footprint,
    p: [&Pose; 2],
    ob: [crate::geometry::Obstacle; 2],
    sub: usize,
    bound: Real,
) -> bool {
    let d0 = (p[0].x - ob[0].x, p[0].y - ob[0].y);
    let d1 = (p[1].x - ob[1].x, p[1].y - ob[1].y);
    any_between(d0, d1, sub, 2.0 * bound + ob[0].radius, |f| {
        let o = crate::geometry::Obstacle {
            x: ob[0].x + f * (ob[1].x - ob[0].x),
            y: ob[0].y + f * (ob[1].y - ob[0].y),
            ..ob[0]
        };
        collide_obstacle(&fp.place(&lerp_pose(p[0], p[1], f)), &o)
    })
}

/// Whether two bodies of footprints `fa` and `fb`, moving from `a[0]` to `a[1]` and from
/// `b[0]` to `b[1]`, touch at one of the `sub − 1` poses strictly between (both linear in
/// position and heading); `reach`: the largest reference-point distance at which they can
/// touch (pairs that never come that close are not tested).
pub fn between_bodies(
    (fa, a): (&Footprint, [&Pose; 2]),
    (fb, b): (&Footprint, [&Pose; 2]),
    sub: usize,
    reach: Real,
) -> bool {
    let d0 = (a[0].x - b[0].x, a[0].y - b[0].y);
    let d1 = (a[1].x - b[1].x, a[1].y - b[1].y);
    any_between(d0, d1, sub, reach, |f| {
        collide_placed(
            &fa.place(&lerp_pose(a[0], a[1], f)),
            &fb.place(&lerp_pose(b[0], b[1], f)),
        )
    })
}

/// Whether `hit(k / sub)` holds for some `k` in `1 .. sub`, testing nothing when the two
/// reference points (their difference going linearly from `d0` to `d1`) never come within
/// `reach` of each other, or when `sub` < 2 (no pose between the steps).
fn any_between(
    d0: (Real, Real),
    d1: (Real, Real),
    sub: usize,
    reach: Real,
    hit: impl Fn(Real) -> bool,
) -> bool {
    sub >= 2
        && segment_min_dist_sq(d0, d1) <= reach * reach
        && (1..sub).any(|k| hit(k as Real / sub as Real))
}
