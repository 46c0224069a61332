//! The lane kernel's contact terms: robot–robot pairs against the broadcast (broad phase
//! by the lanes' bounding box, exact SAT or distance penalties, swept sub-steps) and
//! obstacles (flat lists or the obstacle grid), all over the [`L`] lanes of one group.

// Lane loops index several arrays by the same lane; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

use super::{L, Lanes, Shape, V, relu, splat};
use crate::cost::Neighbour;
use crate::geometry::{Obstacle, ObstacleGrid, Placed};
use crate::math::{Real, SAME_FLOOR_EPS};
use crate::problem::LocalProblem;

/// The lanes' bounding box of centres at one step.
#[derive(Clone, Copy)]
pub(super) struct LaneBox {
    pub(super) x0: Real,
    pub(super) x1: Real,
    pub(super) y0: Real,
    pub(super) y1: Real,
}

/// How far a neighbour of bounding radius `other` may be from a lane and still touch it:
/// the reach of every broad-phase test (the lanes' box, the team table, the per-lane cull).
#[inline(always)]
pub(super) fn pair_reach(shape: &Shape, other: Real, buffer: Real) -> Real {
    shape.bound + other + buffer + shape.margin
}

/// One neighbour at step index `t`: the lanes' box cull, then the exact penalties of the
/// step (and of the swept poses between `t − 1` and `t`) added to `sum`. Returns 1 when
/// the neighbour passed the box of the step or of a swept pose (0 when culled); the lanes
/// that survived the per-lane cull go to `pair_checks`.
///
/// `wide` holds every swept pose's centres of every lane ([`swept_box`]): a neighbour's
/// swept pose out of its reach is culled before the lanes' poses there are interpolated
/// (they come from `mids`, computed once per step for every neighbour).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn neighbour_step(
    shape: &Shape,
    ln: &Lanes,
    prev: &Lanes,
    cx: &V,
    cy: &V,
    b: &LaneBox,
    wide: &LaneBox,
    mids: &mut Mids,
    n: &Neighbour,
    t: usize,
    buffer: Real,
    sum: &mut V,
    pair_checks: &mut u64,
    flops: &mut u64,
) -> u64 {
    let mut passed = 0;
    let (ncx, ncy) = n.track.centers[t];
    let reach = pair_reach(shape, n.track.bound, buffer);
    if !b.out_of_reach(ncx, ncy, reach) {
        *pair_checks += robot_pair(shape, ln, cx, cy, n, t, buffer, sum, flops);
        passed = 1;
    }
    if t > 0 {
        let count = n.swept.len();
        for (k, mid) in n.swept.iter().enumerate() {
            let (mcx, mcy) = mid.track.centers[t];
            if wide.out_of_reach(mcx, mcy, pair_reach(shape, mid.track.bound, buffer)) {
                continue;
            }
            let (lm, mx, my) = mids.get(shape, prev, ln, k + 1, count, flops);
            *pair_checks += robot_pair(shape, lm, mx, my, mid, t, buffer, sum, flops);
            passed = 1;
        }
    }
    passed
}

impl LaneBox {
    /// Whether a point is farther than `reach` from the box along x or y (so farther than
    /// `reach` from everything in it). A NaN box or point is never out of reach.
    #[inline(always)]
    pub(super) fn out_of_reach(&self, x: Real, y: Real, reach: Real) -> bool {
        x < self.x0 - reach || x > self.x1 + reach || y < self.y0 - reach || y > self.y1 + reach
    }
}

/// A box that holds the centres of every lane's poses between `a` and `b` ([`between`],
/// any fraction): a swept pose's reference point lies between the two reference points
/// and its centre `|off|` from it, so the reference points' box grown by `|off|` holds
/// them, and a further 1e-3 m plus 1e-6 of the largest coordinate covers their rounding.
#[inline(always)]
pub(super) fn swept_box(shape: &Shape, a: &Lanes, b: &Lanes) -> LaneBox {
    let (ax0, ax1) = lane_min_max(&a.x);
    let (bx0, bx1) = lane_min_max(&b.x);
    let (ay0, ay1) = lane_min_max(&a.y);
    let (by0, by1) = lane_min_max(&b.y);
    let (x0, x1) = (ax0.min(bx0), ax1.max(bx1));
    let (y0, y1) = (ay0.min(by0), ay1.max(by1));
    let big = x0.abs().max(x1.abs()).max(y0.abs()).max(y1.abs());
    // (the box need not hold a NaN lane: its reach tests fail, so it never adds a penalty;
    // with every lane NaN the bounds are NaN, and a NaN bound culls nothing)
    let e = shape.off.abs() + 1e-3 + 1e-6 * big;
    LaneBox {
        x0: x0 - e,
        x1: x1 + e,
        y0: y0 - e,
        y1: y1 + e,
    }
}

/// Swept poses the step's cache of [`Mids`] holds (more are recomputed at each use).
const MIDS_CACHED: usize = 4;

/// The lanes' swept poses of one step ([`between`] at `k / (count + 1)`, `k = 1 … count`),
/// each computed at most once per step however many neighbours and obstacle terms use it:
/// every user gets the same floats as its own call would.
pub(super) struct Mids {
    /// The swept count of the cached poses.
    count: usize,
    /// Bit `k − 1`: pose `k` is cached for this step.
    done: u32,
    poses: [(Lanes, V, V); MIDS_CACHED],
    /// A pose beyond the cache, recomputed at each use.
    spill: (Lanes, V, V),
}

impl Mids {
    /// An empty cache.
    #[inline(always)]
    pub(super) fn new() -> Self {
        let p = (Lanes::zeroed(), splat(0.0), splat(0.0));
        Mids {
            count: 0,
            done: 0,
            poses: [p; MIDS_CACHED],
            spill: p,
        }
    }

    /// Forget the poses: the lanes moved on a step.
    #[inline(always)]
    pub(super) fn clear(&mut self) {
        self.done = 0;
    }

    /// Swept pose `k` of `count` between `prev` and `ln` (computed, and its arithmetic
    /// added to `flops`, unless this step already has it).
    #[inline(always)]
    pub(super) fn get(
        &mut self,
        shape: &Shape,
        prev: &Lanes,
        ln: &Lanes,
        k: usize,
        count: usize,
        flops: &mut u64,
    ) -> (&Lanes, &V, &V) {
        let f = k as Real / (count + 1) as Real;
        if count != self.count {
            self.count = count;
            self.done = 0;
        }
        let slot = if k <= MIDS_CACHED {
            let bit = 1u32 << (k - 1);
            let p = &mut self.poses[k - 1];
            if self.done & bit == 0 {
                *p = between(shape, prev, ln, f);
                *flops += crate::backend::flops::BETWEEN;
                self.done |= bit;
            }
            p
        } else {
            self.spill = between(shape, prev, ln, f);
            *flops += crate::backend::flops::BETWEEN;
            &self.spill
        };
        (&slot.0, &slot.1, &slot.2)
    }
}

/// The smallest and the largest lane value, by a halving tree of compares (which runs on
/// SIMD lanes; `f32::min`'s NaN rule compiles to one scalar step per lane). Exact without
/// NaN; with a NaN lane the result may be NaN, and a NaN bound culls nothing.
#[inline(always)]
pub(super) fn lane_min_max(v: &V) -> (Real, Real) {
    let (mut lo, mut hi) = (*v, *v);
    let mut w = L / 2;
    while w > 0 {
        for i in 0..w {
            lo[i] = if lo[i + w] < lo[i] { lo[i + w] } else { lo[i] };
            hi[i] = if hi[i + w] > hi[i] { hi[i + w] } else { hi[i] };
        }
        w /= 2;
    }
    (lo[0], hi[0])
}

/// How many lanes exceed `bound` (a count rather than a short-circuit `all`, so the
/// compare runs on SIMD lanes).
#[inline(always)]
pub(super) fn lanes_above(v: &V, bound: Real) -> usize {
    let mut n = 0;
    for l in 0..L {
        n += (v[l] > bound) as usize;
    }
    n
}

/// The lanes a fraction `f` of the way from `a` to `b` (position linear, heading by the
/// normalised linear blend of the unit vectors, height of `b`) and their shape centres.
#[inline(always)]
pub(super) fn between(shape: &Shape, a: &Lanes, b: &Lanes, f: Real) -> (Lanes, V, V) {
    // built field by field rather than as a copy of `b` with four fields overwritten: the
    // copy compiled to a `memcpy` call in the 128-bit build (perf put 8 % of a swept
    // portable plan's samples in it)
    let mut m = Lanes {
        x: splat(0.0),
        y: splat(0.0),
        th: b.th,
        v: b.v,
        z: b.z,
        vx: b.vx,
        vy: b.vy,
        s: splat(0.0),
        c: splat(0.0),
    };
    let mut cx = splat(0.0);
    let mut cy = splat(0.0);
    for l in 0..L {
        m.x[l] = a.x[l] + f * (b.x[l] - a.x[l]);
        m.y[l] = a.y[l] + f * (b.y[l] - a.y[l]);
        let c = a.c[l] + f * (b.c[l] - a.c[l]);
        let s = a.s[l] + f * (b.s[l] - a.s[l]);
        let inv = 1.0 / (c * c + s * s).sqrt().max(1e-12);
        m.c[l] = c * inv;
        m.s[l] = s * inv;
        cx[l] = m.x[l] + shape.off * m.c[l];
        cy[l] = m.y[l] + shape.off * m.s[l];
    }
    if shape.circle {
        cx = m.x;
        cy = m.y;
    }
    (m, cx, cy)
}

/// Add the weighted penalty against neighbour `n` at step index `t` to `sum`; returns the
/// number of lanes that survived culling. `flops` counts one lane's arithmetic
/// ([`crate::backend::flops`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn robot_pair(
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    n: &Neighbour,
    t: usize,
    buffer: Real,
    sum: &mut V,
    flops: &mut u64,
) -> u64 {
    let tr = &n.track;
    let (ncx, ncy) = tr.centers[t];
    let nz = tr.z[t];
    let reach = pair_reach(shape, tr.bound, buffer);
    let reach2 = reach * reach;
    let mut live = [false; L];
    let mut any = 0u64;
    for l in 0..L {
        let dx = ncx - cx[l];
        let dy = ncy - cy[l];
        live[l] = (dx * dx + dy * dy <= reach2) & ((nz - ln.z[l]).abs() < SAME_FLOOR_EPS);
        any += live[l] as u64;
    }
    *flops += crate::backend::flops::PAIR_CULL;
    if any == 0 {
        return 0;
    }
    *flops += crate::backend::flops::pair_penalty(
        shape.circle,
        &tr.placed[t],
        shape.plain(),
        shape.depth,
    );
    let w = n.weight;
    let mut pen = splat(0.0);
    if !shape.plain() {
        contact_penalties(
            shape,
            ln,
            cx,
            cy,
            &tr.placed[t],
            buffer + shape.margin,
            &mut pen,
        );
        for l in 0..L {
            if live[l] {
                sum[l] += w * pen[l];
            }
        }
        return any;
    }
    match (&tr.placed[t], shape.circle) {
        (Placed::Circle(o), true) => {
            let r = shape.radius + o.r + buffer;
            for l in 0..L {
                let dx = ln.x[l] - o.x;
                let dy = ln.y[l] - o.y;
                pen[l] = relu(r * r - (dx * dx + dy * dy));
            }
        }
        (Placed::Circle(o), false) => {
            let r = o.r + buffer;
            for l in 0..L {
                let d2 = box_dist_sq(cx[l], cy[l], ln.c[l], ln.s[l], shape.hl, shape.hw, o.x, o.y);
                pen[l] = relu(r * r - d2);
            }
        }
        (Placed::Rect(b), true) => {
            let r = shape.radius + buffer;
            for l in 0..L {
                let d2 = box_dist_sq(b.cx, b.cy, b.ux, b.uy, b.hl, b.hw, ln.x[l], ln.y[l]);
                pen[l] = relu(r * r - d2);
            }
        }
        (Placed::Rect(b), false) => {
            for l in 0..L {
                pen[l] = sat(
                    cx[l], cy[l], ln.c[l], ln.s[l], shape.hl, shape.hw, b.cx, b.cy, b.ux, b.uy,
                    b.hl, b.hw,
                );
            }
        }
    }
    for l in 0..L {
        if live[l] {
            sum[l] += w * pen[l];
        }
    }
    any
}

/// The robot–robot penalties of every lane against one placed neighbour under a contact
/// model with a margin or depth terms ([`crate::geometry::penalty_placed_with`], lane by
/// lane; `buffer` already holds the margin).
#[inline(always)]
pub(super) fn contact_penalties(
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    other: &Placed,
    buffer: Real,
    pen: &mut V,
) {
    match (other, shape.circle) {
        (Placed::Circle(o), true) => {
            let r = shape.radius + o.r + buffer;
            for l in 0..L {
                let dx = ln.x[l] - o.x;
                let dy = ln.y[l] - o.y;
                pen[l] = relu(r * r - (dx * dx + dy * dy));
            }
        }
        (Placed::Circle(o), false) => {
            let r = o.r + buffer;
            for l in 0..L {
                let d2 = box_dist_sq(cx[l], cy[l], ln.c[l], ln.s[l], shape.hl, shape.hw, o.x, o.y);
                let mut p = relu(r * r - d2);
                if shape.depth {
                    let e =
                        box_inside(cx[l], cy[l], ln.c[l], ln.s[l], shape.hl, shape.hw, o.x, o.y);
                    p += e * (2.0 * r + e);
                }
                pen[l] = p;
            }
        }
        (Placed::Rect(b), true) => {
            let r = shape.radius + buffer;
            for l in 0..L {
                let d2 = box_dist_sq(b.cx, b.cy, b.ux, b.uy, b.hl, b.hw, ln.x[l], ln.y[l]);
                let mut p = relu(r * r - d2);
                if shape.depth {
                    let e = box_inside(b.cx, b.cy, b.ux, b.uy, b.hl, b.hw, ln.x[l], ln.y[l]);
                    p += e * (2.0 * r + e);
                }
                pen[l] = p;
            }
        }
        (Placed::Rect(b), false) => {
            let inv = 1.0 / shape.hw.min(b.hw);
            for l in 0..L {
                let o = sat_overlap(
                    cx[l], cy[l], ln.c[l], ln.s[l], shape.hl, shape.hw, b.cx, b.cy, b.ux, b.uy,
                    b.hl, b.hw,
                ) + shape.margin;
                let hit = if o >= 0.0 { 1.0 } else { 0.0 };
                pen[l] = if shape.depth {
                    hit * (1.0 + o * inv)
                } else {
                    hit
                };
            }
        }
    }
}

/// How deep a point is inside a box (centre, axis, half extents): the distance to the
/// nearest side, 0 outside.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn box_inside(
    cx: Real,
    cy: Real,
    ux: Real,
    uy: Real,
    hl: Real,
    hw: Real,
    px: Real,
    py: Real,
) -> Real {
    let dx = px - cx;
    let dy = py - cy;
    let ql = dx * ux + dy * uy;
    let qw = -dx * uy + dy * ux;
    let a = hl - ql.abs();
    let b = hw - qw.abs();
    relu(if a < b { a } else { b })
}

/// The smallest separating-axis overlap of two boxes (≥ 0: they touch, by that depth;
/// negative: apart), the quantity [`sat`] tests the sign of, on the same four axes.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn sat_overlap(
    acx: Real,
    acy: Real,
    aux: Real,
    auy: Real,
    ahl: Real,
    ahw: Real,
    bcx: Real,
    bcy: Real,
    bux: Real,
    buy: Real,
    bhl: Real,
    bhw: Real,
) -> Real {
    let dx = acx - bcx;
    let dy = acy - bcy;
    let c = (aux * bux + auy * buy).abs();
    let s = (aux * buy - auy * bux).abs();
    let o1 = ahl + bhl * c + bhw * s - (dx * aux + dy * auy).abs();
    let o2 = ahw + bhl * s + bhw * c - (-dx * auy + dy * aux).abs();
    let o3 = bhl + ahl * c + ahw * s - (dx * bux + dy * buy).abs();
    let o4 = bhw + ahl * s + ahw * c - (-dx * buy + dy * bux).abs();
    let a = if o1 < o2 { o1 } else { o2 };
    let b = if o3 < o4 { o3 } else { o4 };
    if a < b { a } else { b }
}

/// Squared distance from a point to a box (centre, axis, half extents).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn box_dist_sq(
    cx: Real,
    cy: Real,
    ux: Real,
    uy: Real,
    hl: Real,
    hw: Real,
    px: Real,
    py: Real,
) -> Real {
    let dx = px - cx;
    let dy = py - cy;
    let ql = dx * ux + dy * uy;
    let qw = -dx * uy + dy * ux;
    let el = relu(ql.abs() - hl);
    let ew = relu(qw.abs() - hw);
    el * el + ew * ew
}

/// SAT overlap of two boxes as 1.0 / 0.0 (touching overlaps), branch-free. On each box's
/// own axes its projected radius is its half extent, and the other box's is
/// `h_l·|cos Δ| + h_w·|sin Δ|` (or swapped), with Δ the heading difference: the same test as
/// [`crate::geometry::collide_rect_rect`] with a third of the arithmetic.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn sat(
    acx: Real,
    acy: Real,
    aux: Real,
    auy: Real,
    ahl: Real,
    ahw: Real,
    bcx: Real,
    bcy: Real,
    bux: Real,
    buy: Real,
    bhl: Real,
    bhw: Real,
) -> Real {
    let dx = acx - bcx;
    let dy = acy - bcy;
    let c = (aux * bux + auy * buy).abs();
    let s = (aux * buy - auy * bux).abs();
    let on_au = (dx * aux + dy * auy).abs() <= ahl + bhl * c + bhw * s;
    let on_av = (-dx * auy + dy * aux).abs() <= ahw + bhl * s + bhw * c;
    let on_bu = (dx * bux + dy * buy).abs() <= bhl + ahl * c + ahw * s;
    let on_bv = (-dx * buy + dy * bux).abs() <= bhw + ahl * s + ahw * c;
    (on_au & on_av & on_bu & on_bv) as u32 as Real
}

/// Σ over obstacles of the clearance penalty, per lane: the union of the lanes' grid cells
/// (one bit-set OR per lane) is evaluated for every lane, in index order (an obstacle out of
/// a lane's reach adds exactly zero to it).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn obstacles(
    prob: &LocalProblem,
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    flat: bool,
    th: Option<&V>,
    flops: &mut u64,
) -> V {
    if flat {
        obstacles_with::<true>(prob, shape, ln, cx, cy, th, flops)
    } else {
        obstacles_with::<false>(prob, shape, ln, cx, cy, th, flops)
    }
}

/// [`obstacles`]; `FLAT`: every obstacle is at the robot's (constant) height, so the
/// vertical gap is exactly 0 and is left out (the same sums: adding 0 is exact).
#[inline(always)]
pub(super) fn obstacles_with<const FLAT: bool>(
    prob: &LocalProblem,
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    th: Option<&V>,
    flops: &mut u64,
) -> V {
    let grid = &prob.obstacle_grid;
    let mut sum = splat(0.0);
    match grid.mask_words() {
        1 => obstacle_set::<FLAT, 1>(prob, shape, ln, cx, cy, th, &mut sum, flops),
        ObstacleGrid::MASK_WORDS => obstacle_set::<FLAT, { ObstacleGrid::MASK_WORDS }>(
            prob, shape, ln, cx, cy, th, &mut sum, flops,
        ),
        _ => {
            let each = crate::backend::flops::obstacle(shape.circle, FLAT, shape.depth);
            *flops += prob.obstacles.len() as u64 * each;
            for i in 0..prob.obstacles.len() as u32 {
                obstacle_lanes::<FLAT>(prob, shape, ln, cx, cy, i, &mut sum);
            }
        }
    }
    sum
}

/// The obstacles of the lanes' cells, from bit sets of `W` words (of the lanes' heading
/// layers with `th`, the lanes' heading angles).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn obstacle_set<const FLAT: bool, const W: usize>(
    prob: &LocalProblem,
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    th: Option<&V>,
    sum: &mut V,
    flops: &mut u64,
) {
    let each = crate::backend::flops::obstacle(shape.circle, FLAT, shape.depth);
    *flops += crate::backend::flops::grid_lookup(th.is_some() && !shape.circle);
    for (w, mut b) in prob
        .obstacle_grid
        .mask_union::<W, L>(cx, cy, th)
        .into_iter()
        .enumerate()
    {
        *flops += b.count_ones() as u64 * each;
        while b != 0 {
            let i = b.trailing_zeros();
            b &= b - 1;
            obstacle_lanes::<FLAT>(prob, shape, ln, cx, cy, (w as u32) << 6 | i, sum);
        }
    }
}

/// Add obstacle `i`'s clearance penalty `relu(r² − d²)` to every lane.
#[inline(always)]
pub(super) fn obstacle_lanes<const FLAT: bool>(
    prob: &LocalProblem,
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    i: u32,
    sum: &mut V,
) {
    let o = prob.obstacles[i as usize];
    let r2 = o.radius * o.radius;
    if shape.depth {
        obstacle_depth_lanes(shape, ln, cx, cy, &o, sum);
        return;
    }
    if shape.circle {
        // a disc robot is a flat cylinder at its floor's height
        for l in 0..L {
            let ez = o.z - ln.z[l];
            let dx = o.x - cx[l];
            let dy = o.y - cy[l];
            let d = relu((dx * dx + dy * dy).sqrt() - shape.radius);
            sum[l] += relu(r2 - (d * d + ez * ez));
        }
    } else {
        let (hl, hw, h) = (shape.hl, shape.hw, shape.h);
        for l in 0..L {
            let dx = o.x - cx[l];
            let dy = o.y - cy[l];
            let ql = dx * ln.c[l] + dy * ln.s[l];
            let qw = dy * ln.c[l] - dx * ln.s[l];
            let el = relu(ql.abs() - hl);
            let ew = relu(qw.abs() - hw);
            if FLAT {
                // the general case's sum with its exact zero ez² left out
                sum[l] += relu(r2 - (el * el + ew * ew));
            } else {
                let qz = o.z - ln.z[l];
                let lo = relu(-qz);
                let hi = relu(qz - h);
                let ez = if lo > hi { lo } else { hi };
                sum[l] += relu(r2 - (el * el + ew * ew + ez * ez));
            }
        }
    }
}

/// [`obstacle_lanes`] with depth terms ([`crate::geometry::penalty_obstacle_with`], lane
/// by lane): an obstacle whose centre is inside a lane's body (in the plane, at a height
/// the body covers) adds `e·(2r + e)` for the inside depth `e`.
#[inline(always)]
pub(super) fn obstacle_depth_lanes(
    shape: &Shape,
    ln: &Lanes,
    cx: &V,
    cy: &V,
    o: &Obstacle,
    sum: &mut V,
) {
    let r = o.radius;
    let r2 = r * r;
    if shape.circle {
        for l in 0..L {
            let ez = o.z - ln.z[l];
            let dx = o.x - cx[l];
            let dy = o.y - cy[l];
            let dist = (dx * dx + dy * dy).sqrt();
            let d = relu(dist - shape.radius);
            let mut p = relu(r2 - (d * d + ez * ez));
            let e = relu(shape.radius - dist);
            if ez == 0.0 {
                p += e * (2.0 * r + e);
            }
            sum[l] += p;
        }
    } else {
        let (hl, hw, h) = (shape.hl, shape.hw, shape.h);
        for l in 0..L {
            let dx = o.x - cx[l];
            let dy = o.y - cy[l];
            let ql = dx * ln.c[l] + dy * ln.s[l];
            let qw = dy * ln.c[l] - dx * ln.s[l];
            let el = relu(ql.abs() - hl);
            let ew = relu(qw.abs() - hw);
            let qz = o.z - ln.z[l];
            let lo = relu(-qz);
            let hi = relu(qz - h);
            let ez = if lo > hi { lo } else { hi };
            let mut p = relu(r2 - (el * el + ew * ew + ez * ez));
            let a = hl - ql.abs();
            let b = hw - qw.abs();
            let e = relu(if a < b { a } else { b });
            if ez == 0.0 {
                p += e * (2.0 * r + e);
            }
            sum[l] += p;
        }
    }
}
