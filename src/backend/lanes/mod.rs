//! The lane kernel: rollout + cost of [`L`] candidates at once, structure-of-arrays.
//!
//! Candidates of one lane group are stored interleaved, `buf[(t·m + d)·L + lane]`, so every
//! loop below runs over the `L` lanes of one quantity and compiles to SIMD. The arithmetic
//! is the reference path's ([`crate::problem::LocalProblem::candidate_cost`]) term by term;
//! the only numerical difference is that sine, cosine and tangent come from [`sincos`], a
//! branch-free polynomial (max error 2e-7 absolute on |x| ≤ 1e3, see its tests), and
//! [`tan_small`] (relative error below 3e-7 for steering limits up to 0.5) instead of libm. Culling is exact: a skipped pair or obstacle contributes exactly zero.

// Lane loops index several arrays by the same lane; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

mod contact;

pub(crate) use contact::box_dist_sq;
use contact::*;

use crate::cost::{
    Neighbours, Term, boundary_count, boundary_overhang, in_window, rect_extent, speed_weight,
};
use crate::dynamics::Dynamics;
use crate::geometry::Footprint;
use crate::geometry::track::QUERY_WORDS;
use crate::math::Real;
use crate::problem::{LocalProblem, WorkCounts};
use crate::settings::Contact;

/// Steps between checks of the early exit (every step costs more in waiting on the
/// step's cost chain than the rare exit saves; a later exit changes only costs whose
/// softmax weight is 0 either way).
const EXIT_CHECK_EVERY: usize = 8;

/// Candidates per lane group.
pub const L: usize = 16;
/// One value per lane.
pub type V = [Real; L];

#[inline(always)]
fn splat(x: Real) -> V {
    [x; L]
}

#[inline(always)]
fn relu(x: Real) -> Real {
    if x > 0.0 { x } else { 0.0 }
}

/// Sine and cosine without branches: Cody–Waite reduction by π/2 and minimax polynomials
/// on [−π/4, π/4]. Absolute error below 2e-7 for |x| ≤ 1e3 (tested against f64).
#[inline(always)]
pub fn sincos(x: Real) -> (Real, Real) {
    const FRAC_2_PI: Real = std::f32::consts::FRAC_2_PI;
    const PIO2_HI: Real = 1.570_312_5;
    const PIO2_MID: Real = 4.837_513e-4;
    const PIO2_LO: Real = 7.549_789_4e-8;
    const ROUND: Real = 12_582_912.0; // 1.5·2^23: adding and subtracting rounds to an integer
    // x·2/π + 1.5·2^23 holds the nearest integer k in its low mantissa bits (|k| < 2^22)
    let kr = x * FRAC_2_PI + ROUND;
    let k = kr - ROUND;
    let q = kr.to_bits();
    let r = ((x - k * PIO2_HI) - k * PIO2_MID) - k * PIO2_LO;
    let r2 = r * r;
    let s = r + r * r2 * (-1.666_665_5e-1 + r2 * (8.332_161e-3 + r2 * -1.951_529_6e-4));
    let c =
        1.0 - 0.5 * r2 + r2 * r2 * (4.166_664_6e-2 + r2 * (-1.388_731_6e-3 + r2 * 2.443_315_7e-5));
    // quadrant k mod 4 by bit operations (no branches, so the lane loops stay vectorised):
    // odd k swaps sine and cosine; sin(x) is negated for k ≡ 2, 3 and cos(x) for k ≡ 1, 2
    let swap = 0u32.wrapping_sub(q & 1);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let s_out = (sb & !swap) | (cb & swap);
    let c_out = (cb & !swap) | (sb & swap);
    (
        Real::from_bits(s_out ^ ((q & 2) << 30)),
        Real::from_bits(c_out ^ ((q.wrapping_add(1) & 2) << 30)),
    )
}

/// Largest |x| for which [`tan_small`] is used (steering limits up to this value).
pub const TAN_SMALL_MAX: Real = 0.5;

/// tan x for |x| ≤ [`TAN_SMALL_MAX`]: its odd Taylor polynomial to x¹⁵ (truncation below
/// 5e-9 at 0.5), one multiply-add chain instead of a sine, a cosine and a division.
/// Relative error below 3e-7 (tested against f64).
#[inline(always)]
pub fn tan_small(x: Real) -> Real {
    let x2 = x * x;
    let p = 929_569.0 / 638_512_875.0;
    let p = p * x2 + 21_844.0 / 6_081_075.0;
    let p = p * x2 + 1_382.0 / 155_925.0;
    let p = p * x2 + 62.0 / 2_835.0;
    let p = p * x2 + 17.0 / 315.0;
    let p = p * x2 + 2.0 / 15.0;
    let p = p * x2 + 1.0 / 3.0;
    x + x * x2 * p
}

/// What the lane kernel needs of a robot, resolved once per call.
struct Shape {
    circle: bool,
    radius: Real,
    /// (0.5 − rear)·ℓ: centre offset ahead of the reference point.
    off: Real,
    hl: Real,
    hw: Real,
    h: Real,
    bound: Real,
    /// The settings' contact model: depth-growing penalties.
    depth: bool,
    /// The settings' contact model: clearance margin (m) of robot pairs.
    margin: Real,
}

impl Shape {
    fn of(fp: &Footprint, contact: &Contact) -> Self {
        let (depth, margin) = (contact.depth, contact.margin);
        match *fp {
            Footprint::Circle { radius } => Shape {
                circle: true,
                radius,
                off: 0.0,
                hl: 0.0,
                hw: 0.0,
                h: 0.0,
                bound: radius,
                depth,
                margin,
            },
            Footprint::Rect {
                length,
                width,
                rear,
                height,
            } => Shape {
                circle: false,
                radius: 0.0,
                off: (0.5 - rear) * length,
                hl: 0.5 * length,
                hw: 0.5 * width,
                h: height,
                bound: fp.bounding_radius(),
                depth,
                margin,
            },
        }
    }

    /// Whether the paper's contact model is in force (no margin, no depth terms).
    fn plain(&self) -> bool {
        !self.depth && self.margin == 0.0
    }
}

/// Lane state: `x, y, θ, v, z` and the stored velocity components of a double integrator.
#[derive(Clone, Copy)]
struct Lanes {
    x: V,
    y: V,
    th: V,
    v: V,
    z: V,
    vx: V,
    vy: V,
    /// sin/cos of the current θ.
    s: V,
    c: V,
}

impl Lanes {
    /// Every field 0 in every lane.
    #[inline(always)]
    fn zeroed() -> Self {
        Lanes {
            x: splat(0.0),
            y: splat(0.0),
            th: splat(0.0),
            v: splat(0.0),
            z: splat(0.0),
            vx: splat(0.0),
            vy: splat(0.0),
            s: splat(0.0),
            c: splat(0.0),
        }
    }

    /// Copy the fields of `o` that [`between`] reads of its first argument (position and
    /// heading's sine and cosine), one array at a time: a whole-struct copy compiles to a
    /// `memcpy` call in the 128-bit build.
    #[inline(always)]
    fn set_pose(&mut self, o: &Lanes) {
        self.x = o.x;
        self.y = o.y;
        self.s = o.s;
        self.c = o.c;
    }
}

/// Costs of the `L` candidates of one lane group (`cand[(t·m + d)·L + lane]`), rolled out
/// from the robot's start and scored against `others`.
///
/// On x86-64 CPUs with AVX2 the same code runs compiled for 8-wide vectors (chosen at run
/// time). Rust never contracts `a·b + c` into a fused multiply-add, so both builds compute
/// bit-identical results.
pub fn lane_costs(
    prob: &LocalProblem,
    cand: &[Real],
    others: &Neighbours,
    counts: &mut WorkCounts,
) -> V {
    lane_costs_bounded(prob, cand, others, Real::INFINITY, counts)
}

simd_dispatch! {
    /// [`lane_costs`] that stops as soon as every lane's running cost exceeds `bound`; the
    /// lanes then hold those partial costs (lower bounds of the full ones, all above `bound`).
    /// Every term is non-negative, so a lane above `bound` at some step stays above it.
    pub fn lane_costs_bounded / lane_costs_portable(
        prob: &LocalProblem,
        cand: &[Real],
        others: &Neighbours,
        bound: Real,
        counts: &mut WorkCounts,
    ) -> V = lane_costs_impl, avx2 with ["fma"];
}

#[inline(always)]
fn lane_costs_impl(
    prob: &LocalProblem,
    cand: &[Real],
    others: &Neighbours,
    bound: Real,
    counts: &mut WorkCounts,
) -> V {
    let m = prob.control_dim();
    let horizon = prob.horizon;
    debug_assert_eq!(cand.len(), horizon * m * L);
    let shape = Shape::of(&prob.footprint, &prob.settings.contact);
    let dt = prob.dt;
    let st = &prob.start;
    let mut ln = Lanes {
        x: splat(st[0]),
        y: splat(st[1]),
        th: splat(0.0),
        v: splat(0.0),
        z: splat(prob.floor),
        vx: splat(0.0),
        vy: splat(0.0),
        s: splat(0.0),
        c: splat(1.0),
    };
    match prob.dynamics {
        Dynamics::DoubleIntegrator { .. } => {
            ln.vx = splat(st[2]);
            ln.vy = splat(st[3]);
        }
        Dynamics::ElevatorBicycle { .. } => {
            ln.z = splat(st[2]);
            ln.th = splat(st[3]);
            ln.v = splat(st[4]);
        }
        _ => {
            ln.th = splat(st[2]);
            ln.v = splat(st[3]);
        }
    }
    if !matches!(prob.dynamics, Dynamics::DoubleIntegrator { .. }) {
        let (s, c) = sincos(st_theta(prob));
        ln.s = splat(s);
        ln.c = splat(c);
    }
    let goal = prob.goal;
    let mut total = splat(0.0);
    let mut effort = splat(0.0);
    let mut pair_checks = 0u64;
    // one lane's arithmetic in the contact terms, as they run (super::flops)
    let mut flops = 0u64;
    // neighbour-steps considered and those that passed the lanes' box (per lane group)
    let (mut considered, mut tested) = (0u64, 0u64);
    let grid = others.indexed();
    let scan = others.scan_table();
    let words = grid.map_or(0, |g| g.words());
    let reach_others = others.iter().map(|n| n.track.bound).fold(0.0, Real::max);
    let mut steps = horizon;
    // any term that looks between steps: the previous pose, the swept poses' box and
    // their cache are kept up to date at every step
    let swept = prob.costs.iter().any(|t| {
        matches!(t, Term::ObstacleClearance { swept, .. } | Term::RobotCollision { swept, .. } if *swept > 0)
    }) || others.iter().any(|n| !n.swept.is_empty());
    // a box robot that never changes height, among obstacles all at that height
    let flat = !shape.circle
        && shape.h >= 0.0
        && !matches!(prob.dynamics, Dynamics::ElevatorBicycle { .. })
        && prob.obstacles.iter().all(|o| o.z == prob.floor);
    let mut prev = ln;
    let mut mids = Mids::new();
    let no_box = LaneBox {
        x0: Real::NAN,
        x1: Real::NAN,
        y0: Real::NAN,
        y1: Real::NAN,
    };
    for t in 0..horizon {
        let u0: &[Real] = &cand[(t * m) * L..(t * m + 1) * L];
        let u1: &[Real] = if m > 1 {
            &cand[(t * m + 1) * L..(t * m + 2) * L]
        } else {
            u0
        };
        for l in 0..L {
            effort[l] += u0[l] * u0[l];
        }
        if m > 1 {
            for l in 0..L {
                effort[l] += u1[l] * u1[l];
            }
        }
        if swept {
            prev.set_pose(&ln);
        }
        step(&prob.dynamics, &mut ln, u0, u1, dt);
        if let Dynamics::ElevatorBicycle {
            climb_rate, top, ..
        } = prob.dynamics
        {
            climb(prob, &shape, &mut ln, climb_rate, top, dt);
        }
        // placed shape: centre and axes per lane
        let mut cx = ln.x;
        let mut cy = ln.y;
        if !shape.circle {
            for l in 0..L {
                cx[l] = ln.x[l] + shape.off * ln.c[l];
                cy[l] = ln.y[l] + shape.off * ln.s[l];
            }
        }
        // every swept pose of this step lies in `wide` (unused without swept terms)
        let wide = if swept {
            mids.clear();
            swept_box(&shape, &prev, &ln)
        } else {
            no_box
        };
        let t1 = t + 1;
        for term in &prob.costs {
            match term {
                Term::GoalSquared { weight, last, axes } => {
                    if in_window(t1, horizon, *last) {
                        let weight = weight * prob.goal_scale;
                        let a = axes.unwrap_or([1.0, 1.0, 0.0]);
                        for l in 0..L {
                            let e0 = ln.x[l] - goal[0];
                            let e1 = ln.y[l] - goal[1];
                            let e2 = ln.z[l] - goal[2];
                            total[l] += weight * (a[0] * e0 * e0 + a[1] * e1 * e1 + a[2] * e2 * e2);
                        }
                    }
                }
                Term::GoalDistance { weight, last, axes } => {
                    if in_window(t1, horizon, *last) {
                        let weight = weight * prob.goal_scale;
                        let a = axes.unwrap_or([1.0, 1.0, 0.0]);
                        for l in 0..L {
                            let e0 = a[0] * (ln.x[l] - goal[0]);
                            let e1 = a[1] * (ln.y[l] - goal[1]);
                            let e2 = a[2] * (ln.z[l] - goal[2]);
                            total[l] += weight * (e0 * e0 + e1 * e1 + e2 * e2).sqrt();
                        }
                    }
                }
                Term::Speed { weight, last } => {
                    if in_window(t1, horizon, *last) {
                        let weight = speed_weight(*weight, *last, prob.speed_scale);
                        if let Dynamics::DoubleIntegrator { .. } = prob.dynamics {
                            for l in 0..L {
                                total[l] += weight * (ln.vx[l] * ln.vx[l] + ln.vy[l] * ln.vy[l]);
                            }
                        } else {
                            for l in 0..L {
                                total[l] += weight * (ln.v[l] * ln.v[l]);
                            }
                        }
                    }
                }
                Term::ControlEffort { .. } => {}
                Term::RobotCollision { buffer, .. } => {
                    let mut sum = splat(0.0);
                    // the lanes' bounding box: a neighbour farther than its reach from the
                    // box is out of reach of every lane (a cheap, exact broad phase)
                    let (x0, x1) = lane_min_max(&cx);
                    let (y0, y1) = lane_min_max(&cy);
                    let b = LaneBox { x0, x1, y0, y1 };
                    let r = pair_reach(&shape, reach_others, *buffer);
                    let mut bits = [0u64; QUERY_WORDS];
                    let table = scan.and_then(|(g, members)| Some((g.centres(t)?, members)));
                    let near = if let Some(((xs, ys, bounds), members)) = table {
                        // the box test of `neighbour_step` over the whole team at once, on
                        // SIMD lanes (the same floats, so the same neighbours pass; they
                        // pass it again below), as a one-word set for the loop below
                        let mut pass = 0u64;
                        for j in 0..xs.len() {
                            let reach = pair_reach(&shape, bounds[j], *buffer);
                            let out = (xs[j] < b.x0 - reach)
                                | (xs[j] > b.x1 + reach)
                                | (ys[j] < b.y0 - reach)
                                | (ys[j] > b.y1 + reach);
                            pass |= (!out as u64) << j;
                        }
                        bits[0] = pass & members;
                        true
                    } else {
                        grid.is_some_and(|g| g.query(t, x0 - r, x1 + r, y0 - r, y1 + r, &mut bits))
                    };
                    if near {
                        // ascending robot index, like the scan: the same sums
                        let words = if table.is_some() { 1 } else { words };
                        for (w, &word) in bits.iter().enumerate().take(words) {
                            let mut word = word;
                            while word != 0 {
                                let k = (w << 6) | word.trailing_zeros() as usize;
                                word &= word - 1;
                                let slot = others.slot.get(k).copied().unwrap_or(u32::MAX);
                                if slot == u32::MAX {
                                    continue;
                                }
                                let n = &others.list[slot as usize];
                                tested += neighbour_step(
                                    &shape,
                                    &ln,
                                    &prev,
                                    &cx,
                                    &cy,
                                    &b,
                                    &wide,
                                    &mut mids,
                                    n,
                                    t,
                                    *buffer,
                                    &mut sum,
                                    &mut pair_checks,
                                    &mut flops,
                                );
                            }
                        }
                    } else if let Some((ncx, ncy, [mx0, mx1, my0, my1], bounds)) =
                        others.swept_table.as_ref().and_then(|tab| tab.at(t))
                    {
                        // with swept neighbours: `neighbour_step`'s box tests of the step
                        // and of the swept poses over the whole list at once (the step's on
                        // the same floats, the swept poses' on the box of their centres, which
                        // fails only when each of them fails), as a bit set by list position
                        let mut bits = [0u64; QUERY_WORDS];
                        for (w, word) in bits.iter_mut().enumerate() {
                            let lo = w << 6;
                            if lo >= ncx.len() {
                                break;
                            }
                            let hi = ncx.len().min(lo + 64);
                            let mut pass = 0u64;
                            for j in lo..hi {
                                let reach = pair_reach(&shape, bounds[j], *buffer);
                                let step_out = b.out_of_reach(ncx[j], ncy[j], reach);
                                let mid_out = (mx1[j] < wide.x0 - reach)
                                    | (mx0[j] > wide.x1 + reach)
                                    | (my1[j] < wide.y0 - reach)
                                    | (my0[j] > wide.y1 + reach);
                                pass |= (!(step_out & mid_out) as u64) << (j - lo);
                            }
                            *word = pass;
                        }
                        let overflow = ncx.len() > QUERY_WORDS * 64;
                        for (w, &word) in bits.iter().enumerate() {
                            let mut word = word;
                            while word != 0 {
                                let s = (w << 6) | word.trailing_zeros() as usize;
                                word &= word - 1;
                                tested += neighbour_step(
                                    &shape,
                                    &ln,
                                    &prev,
                                    &cx,
                                    &cy,
                                    &b,
                                    &wide,
                                    &mut mids,
                                    &others.list[s],
                                    t,
                                    *buffer,
                                    &mut sum,
                                    &mut pair_checks,
                                    &mut flops,
                                );
                            }
                        }
                        if overflow {
                            for n in &others.list[QUERY_WORDS * 64..] {
                                tested += neighbour_step(
                                    &shape,
                                    &ln,
                                    &prev,
                                    &cx,
                                    &cy,
                                    &b,
                                    &wide,
                                    &mut mids,
                                    n,
                                    t,
                                    *buffer,
                                    &mut sum,
                                    &mut pair_checks,
                                    &mut flops,
                                );
                            }
                        }
                    } else {
                        for n in others.iter() {
                            tested += neighbour_step(
                                &shape,
                                &ln,
                                &prev,
                                &cx,
                                &cy,
                                &b,
                                &wide,
                                &mut mids,
                                n,
                                t,
                                *buffer,
                                &mut sum,
                                &mut pair_checks,
                                &mut flops,
                            );
                        }
                    }
                    considered += others.len() as u64;
                    for l in 0..L {
                        total[l] += sum[l];
                    }
                }
                Term::ObstacleClearance { weight, swept } => {
                    let mut sum =
                        obstacles(prob, &shape, &ln, &cx, &cy, flat, Some(&ln.th), &mut flops);
                    for k in 1..=*swept {
                        // (between poses carry no heading angle: any-heading lists)
                        let (lm, mx, my) = mids.get(&shape, &prev, &ln, k, *swept, &mut flops);
                        let s = obstacles(prob, &shape, lm, mx, my, flat, None, &mut flops);
                        for l in 0..L {
                            sum[l] += s[l];
                        }
                    }
                    let weight = weight * prob.obstacle_scale;
                    for l in 0..L {
                        total[l] += weight * sum[l];
                    }
                }
                Term::Boundary { weight, body, .. } => {
                    let lim = term.boundary_limits().unwrap_or([Real::NAN; 4]);
                    for l in 0..L {
                        let n = boundary_count(&lim, ln.x[l], ln.y[l]);
                        total[l] += weight * n as Real;
                    }
                    if *body != 0.0 {
                        let body = body * prob.obstacle_scale;
                        // the footprint's axis-aligned extent about its centre
                        for l in 0..L {
                            let (ex, ey) = if shape.circle {
                                (shape.radius, shape.radius)
                            } else {
                                rect_extent(shape.hl, shape.hw, ln.c[l], ln.s[l])
                            };
                            total[l] += body * boundary_overhang(&lim, cx[l], cy[l], ex, ey);
                        }
                    }
                }
                Term::GoalHeading { weight, last } => {
                    if in_window(t1, horizon, *last) {
                        let weight = weight * prob.goal_scale;
                        let (gs, gc) = prob.goal_heading.sin_cos();
                        // ln.s, ln.c hold sin θ, cos θ of the new pose (cos(θ − θ_g) expanded)
                        for l in 0..L {
                            total[l] += weight * (1.0 - (ln.c[l] * gc + ln.s[l] * gs));
                        }
                    }
                }
            }
        }
        if t % EXIT_CHECK_EVERY == EXIT_CHECK_EVERY - 1 && lanes_above(&total, bound) == L {
            steps = t + 1;
            break;
        }
    }
    for term in &prob.costs {
        if let Term::ControlEffort { weight } = term {
            for l in 0..L {
                total[l] += weight * effort[l].sqrt();
            }
        }
    }
    counts.rollouts += L as u64;
    counts.rollout_steps += (L * steps) as u64;
    counts.flops += L as u64 * (flops + super::flops::rollout(prob, steps));
    counts.pair_checks += pair_checks;
    counts.pair_tests += tested;
    counts.pairs_culled += considered - tested;
    total
}

fn st_theta(prob: &LocalProblem) -> Real {
    match prob.dynamics {
        Dynamics::ElevatorBicycle { .. } => prob.start[3],
        _ => prob.start[2],
    }
}

/// One dynamics step of all lanes; leaves sin/cos of the new heading in `ln.s`, `ln.c`.
#[inline(always)]
fn step(d: &Dynamics, ln: &mut Lanes, u0: &[Real], u1: &[Real], dt: Real) {
    match *d {
        Dynamics::DoubleIntegrator {
            max_accel,
            max_speed,
        } => {
            for l in 0..L {
                let ax = u0[l].clamp(-max_accel, max_accel);
                let ay = u1[l].clamp(-max_accel, max_accel);
                let vx = ln.vx[l].clamp(-max_speed, max_speed);
                let vy = ln.vy[l].clamp(-max_speed, max_speed);
                ln.x[l] += vx * dt + 0.5 * ax * dt * dt;
                ln.y[l] += vy * dt + 0.5 * ay * dt * dt;
                ln.vx[l] = vx + ax * dt;
                ln.vy[l] = vy + ay * dt;
            }
        }
        Dynamics::Bicycle {
            wheelbase,
            max_accel,
            max_steer,
            max_speed,
        }
        | Dynamics::ElevatorBicycle {
            wheelbase,
            max_accel,
            max_steer,
            max_speed,
            ..
        } => {
            let mut tan = [0.0; L];
            if max_steer <= TAN_SMALL_MAX {
                for l in 0..L {
                    tan[l] = tan_small(u1[l].clamp(-max_steer, max_steer));
                }
            } else {
                for l in 0..L {
                    let (sd, cd) = sincos(u1[l].clamp(-max_steer, max_steer));
                    tan[l] = sd / cd;
                }
            }
            for l in 0..L {
                let a = u0[l].clamp(-max_accel, max_accel);
                let v = ln.v[l].clamp(-max_speed, max_speed);
                ln.x[l] += v * ln.c[l] * dt;
                ln.y[l] += v * ln.s[l] * dt;
                ln.th[l] += v / wheelbase * tan[l] * dt;
                ln.v[l] = v + a * dt;
                let (s, c) = sincos(ln.th[l]);
                ln.s[l] = s;
                ln.c[l] = c;
            }
        }
        Dynamics::Longitudinal {
            max_accel,
            max_speed,
        } => {
            for l in 0..L {
                let a = u0[l].clamp(-max_accel, max_accel);
                let v = ln.v[l].clamp(-max_speed, max_speed);
                ln.x[l] += v * ln.c[l] * dt;
                ln.y[l] += v * ln.s[l] * dt;
                ln.v[l] = v + a * dt;
            }
        }
    }
}

/// Elevator climb: lanes whose whole footprint is inside a zone rise.
fn climb(prob: &LocalProblem, shape: &Shape, ln: &mut Lanes, rate: Real, top: Real, dt: Real) {
    if prob.zones.is_empty() {
        return;
    }
    for l in 0..L {
        let (s, c) = (ln.s[l], ln.c[l]);
        let (cx, cy) = (ln.x[l] + shape.off * c, ln.y[l] + shape.off * s);
        let (lx, ly) = (c * shape.hl, s * shape.hl);
        let (wx, wy) = (-s * shape.hw, c * shape.hw);
        let corners = [
            (cx - lx - wx, cy - ly - wy),
            (cx + lx - wx, cy + ly - wy),
            (cx + lx + wx, cy + ly + wy),
            (cx - lx + wx, cy - ly + wy),
        ];
        let inside = prob
            .zones
            .iter()
            .any(|z| corners.iter().all(|&(px, py)| z.contains(px, py)));
        if inside {
            ln.z[l] = (ln.z[l] + rate * dt).min(top);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tan_small_relative_error_is_below_three_e_minus_seven() {
        let mut worst: f64 = 0.0;
        for i in -500_000..=500_000 {
            let x = i as f32 * (TAN_SMALL_MAX / 500_000.0);
            let want = (x as f64).tan();
            let got = tan_small(x) as f64;
            if x != 0.0 {
                worst = worst.max((got - want).abs() / want.abs());
            }
        }
        assert!(worst < 3e-7, "max rel error {worst}");
    }

    #[test]
    fn swept_box_holds_every_swept_pose_of_every_lane() {
        // the box that culls a swept neighbour before the lanes' swept poses exist must
        // hold each of those poses' centres, as `between` computes them, for any fraction
        // (random poses near the origin and 10 km out, every heading, box and disc shapes)
        use rand::rngs::Xoshiro256PlusPlus;
        use rand::{RngExt, SeedableRng};
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let rect = Footprint::Rect {
            length: 4.5,
            width: 1.8,
            rear: 0.2,
            height: 0.0,
        };
        let disc = Footprint::Circle { radius: 0.7 };
        let contact = Contact::default();
        for (fp, far) in [(rect, 1.0f32), (rect, 1e4), (disc, 1.0), (disc, 1e4)] {
            let shape = Shape::of(&fp, &contact);
            for _ in 0..2000 {
                let mut pose = || {
                    let mut ln = Lanes::zeroed();
                    for l in 0..L {
                        ln.x[l] = far + rng.random_range(-3.0f32..3.0);
                        ln.y[l] = -far + rng.random_range(-3.0f32..3.0);
                        let (s, c) = sincos(rng.random_range(-10.0f32..10.0));
                        (ln.s[l], ln.c[l]) = (s, c);
                    }
                    ln
                };
                let (a, b) = (pose(), pose());
                let wide = contact::swept_box(&shape, &a, &b);
                for f in [1e-3f32, 0.25, 1.0 / 3.0, 0.5, 0.75, 0.999] {
                    let (_, mx, my) = contact::between(&shape, &a, &b, f);
                    for l in 0..L {
                        assert!(
                            wide.x0 <= mx[l] && mx[l] <= wide.x1,
                            "x {} not in [{}, {}]",
                            mx[l],
                            wide.x0,
                            wide.x1
                        );
                        assert!(wide.y0 <= my[l] && my[l] <= wide.y1, "y {}", my[l]);
                    }
                }
            }
        }
    }

    #[test]
    fn sincos_error_is_below_two_e_minus_seven() {
        let mut worst: f64 = 0.0;
        for i in -2_000_000..=2_000_000 {
            let x = i as f32 * 5e-4; // |x| ≤ 1000
            let (s, c) = sincos(x);
            let xd = x as f64;
            worst = worst
                .max((s as f64 - xd.sin()).abs())
                .max((c as f64 - xd.cos()).abs());
        }
        assert!(worst < 2e-7, "max abs error {worst}");
    }
}
