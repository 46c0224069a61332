//! Robot footprints and the collision primitives between them (SPEC §6).
//!
//! One function per shape pair, named by its operands. Each pair has a *penalty* (what the
//! cost uses while planning) and an exact *collide* test (what validation uses). Poses are
//! reference points: a rectangle spans `[-rear·ℓ, (1-rear)·ℓ]` along its heading and `±w/2`
//! across it, so its centre sits `(0.5 - rear)·ℓ` ahead of the pose.

use serde::{Deserialize, Serialize};

pub mod track;

use crate::math::{Pose, Real, relu};
use crate::settings::Contact;

/// The shape a robot occupies, in its body frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Footprint {
    /// A disc of `radius` centred on the reference point.
    Circle {
        /// Radius (m).
        radius: Real,
    },
    /// An oriented rectangle. `rear` is the fraction of the length behind the reference
    /// point (0.8 for the reference's "front axle" convention, 0.5 for a centred box).
    /// `height` is the box height used against spherical obstacles (0 for flat worlds).
    Rect {
        /// Length along the heading (m).
        length: Real,
        /// Width across the heading (m).
        width: Real,
        /// Fraction of the length behind the reference point, in `[0, 1]`.
        #[serde(default = "default_rear")]
        rear: Real,
        /// Box height for obstacle tests (m).
        #[serde(default)]
        height: Real,
    },
}

fn default_rear() -> Real {
    0.8
}

impl Footprint {
    /// Radius of the smallest disc around the footprint's centre.
    pub fn bounding_radius(&self) -> Real {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rect { length, width, .. } => 0.5 * (length * length + width * width).sqrt(),
        }
    }

    /// The placed shape of a robot at `pose`.
    #[inline]
    pub fn place(&self, pose: &Pose) -> Placed {
        match *self {
            Footprint::Circle { radius } => Placed::Circle(Circle {
                x: pose.x,
                y: pose.y,
                r: radius,
                z: pose.z,
            }),
            Footprint::Rect {
                length,
                width,
                rear,
                height,
            } => Placed::Rect(Obb::from_pose(pose, length, width, rear, height)),
        }
    }

    /// Length along the heading (diameter for a circle).
    pub fn length(&self) -> Real {
        match *self {
            Footprint::Circle { radius } => 2.0 * radius,
            Footprint::Rect { length, .. } => length,
        }
    }

    /// The four corners of the footprint at `pose` (a circle gives its bounding square).
    pub fn corners(&self, pose: &Pose) -> [(Real, Real); 4] {
        match self.place(pose) {
            Placed::Circle(c) => [
                (c.x - c.r, c.y - c.r),
                (c.x + c.r, c.y - c.r),
                (c.x + c.r, c.y + c.r),
                (c.x - c.r, c.y + c.r),
            ],
            Placed::Rect(b) => b.corners(),
        }
    }
}

/// A disc in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    /// Centre x.
    pub x: Real,
    /// Centre y.
    pub y: Real,
    /// Radius.
    pub r: Real,
    /// Height of the disc's floor (a disc robot is a flat cylinder at its floor: it meets
    /// spheres by their distance to that plane).
    pub z: Real,
}

/// An oriented box in the world frame: centre, unit heading `(ux, uy)`, half-extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obb {
    /// Centre x.
    pub cx: Real,
    /// Centre y.
    pub cy: Real,
    /// cos θ.
    pub ux: Real,
    /// sin θ.
    pub uy: Real,
    /// Half length (along the heading).
    pub hl: Real,
    /// Half width (across the heading).
    pub hw: Real,
    /// Floor height of the box bottom.
    pub z: Real,
    /// Box height.
    pub h: Real,
}

impl Obb {
    /// The box of a rectangle footprint at a reference-point pose.
    #[inline]
    pub fn from_pose(pose: &Pose, length: Real, width: Real, rear: Real, height: Real) -> Self {
        let (s, c) = pose.theta.sin_cos();
        let off = (0.5 - rear) * length;
        Obb {
            cx: pose.x + off * c,
            cy: pose.y + off * s,
            ux: c,
            uy: s,
            hl: 0.5 * length,
            hw: 0.5 * width,
            z: pose.z,
            h: height,
        }
    }

    /// Corners, counter-clockwise from rear-right.
    pub fn corners(&self) -> [(Real, Real); 4] {
        let (lx, ly) = (self.ux * self.hl, self.uy * self.hl);
        let (wx, wy) = (-self.uy * self.hw, self.ux * self.hw);
        [
            (self.cx - lx - wx, self.cy - ly - wy),
            (self.cx + lx - wx, self.cy + ly - wy),
            (self.cx + lx + wx, self.cy + ly + wy),
            (self.cx - lx + wx, self.cy - ly + wy),
        ]
    }

    /// Squared distance from a point to the box in the plane (0 inside).
    #[inline]
    pub fn dist_sq_point(&self, px: Real, py: Real) -> Real {
        let dx = px - self.cx;
        let dy = py - self.cy;
        let ql = dx * self.ux + dy * self.uy;
        let qw = -dx * self.uy + dy * self.ux;
        let el = relu(ql.abs() - self.hl);
        let ew = relu(qw.abs() - self.hw);
        el * el + ew * ew
    }
}

/// Half extents `(ex, ey)` of the axis-aligned box that holds a `hl × hw` box (half
/// extents, centred) at every heading within half a bin (plus 0.001 rad) of
/// `k·π/bins`: the maximum of `hl·|cos θ| + hw·|sin θ|` and `hl·|sin θ| + hw·|cos θ|` over
/// the range, from 64 samples plus the most the functions can change between samples
/// (their slope is at most the bounding radius), capped at the bounding radius.
fn heading_bin_extent(hl: Real, hw: Real, k: usize, bins: usize) -> (Real, Real) {
    let (hl, hw) = (hl as f64, hw as f64);
    let half = std::f64::consts::PI / bins as f64 / 2.0 + 1e-3;
    let mid = k as f64 * std::f64::consts::PI / bins as f64;
    let bound = (hl * hl + hw * hw).sqrt();
    const SAMPLES: usize = 64;
    let (mut ex, mut ey) = (0.0f64, 0.0f64);
    for j in 0..=SAMPLES {
        let th = mid - half + 2.0 * half * j as f64 / SAMPLES as f64;
        let (s, c) = th.sin_cos();
        ex = ex.max(hl * c.abs() + hw * s.abs());
        ey = ey.max(hl * s.abs() + hw * c.abs());
    }
    let slack = bound * half / SAMPLES as f64 + 1e-4;
    (
        (ex + slack).min(bound + 1e-4) as Real,
        (ey + slack).min(bound + 1e-4) as Real,
    )
}

/// A placed footprint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Placed {
    /// A disc.
    Circle(Circle),
    /// An oriented box.
    Rect(Obb),
}

impl Placed {
    /// Centre of the shape (of its bounding disc).
    #[inline]
    pub fn center(&self) -> (Real, Real) {
        match self {
            Placed::Circle(c) => (c.x, c.y),
            Placed::Rect(b) => (b.cx, b.cy),
        }
    }
}

/// A static obstacle: a sphere (a disc in flat worlds) at `(x, y, z)` of `radius`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Centre x (m).
    pub x: Real,
    /// Centre y (m).
    pub y: Real,
    /// Centre height (m); 0 in flat worlds.
    #[serde(default)]
    pub z: Real,
    /// Radius (m).
    pub radius: Real,
}

/// An axis-aligned elevator zone; a robot fully inside one climbs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// Lower x bound (m).
    pub x_min: Real,
    /// Upper x bound (m).
    pub x_max: Real,
    /// Lower y bound (m).
    pub y_min: Real,
    /// Upper y bound (m).
    pub y_max: Real,
}

impl Zone {
    /// Whether a point lies in the zone (bounds inclusive).
    #[inline]
    pub fn contains(&self, x: Real, y: Real) -> bool {
        self.x_min <= x && x <= self.x_max && self.y_min <= y && y <= self.y_max
    }

    /// Distance from a point to the zone rectangle (0 inside).
    pub fn distance(&self, x: Real, y: Real) -> Real {
        let dx = relu(self.x_min - x).max(relu(x - self.x_max));
        let dy = relu(self.y_min - y).max(relu(y - self.y_max));
        (dx * dx + dy * dy).sqrt()
    }
}

/// Uniform-grid broad phase over static obstacles, for query shapes whose bounding disc
/// has radius at most `reach`. [`ObstacleGrid::near`] returns, in index order, every
/// obstacle that can touch such a shape centred at a point: a superset of the touching
/// ones, so exact checks over it give the same sums as over all obstacles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObstacleGrid {
    x0: Real,
    y0: Real,
    inv_cell: Real,
    nx: usize,
    ny: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
    /// Words per cell of [`ObstacleGrid::masks`]: 1 for up to 64 obstacles,
    /// [`ObstacleGrid::MASK_WORDS`] for up to `64·MASK_WORDS`, 0 (no bit sets) beyond.
    mask_words: usize,
    /// Heading layers of the bit sets (1: headings not used, see
    /// [`ObstacleGrid::for_box`]); the last layer holds the lists for any heading.
    layers: usize,
    /// Per layer and cell, a subset of the cell's obstacles as a bit set of `mask_words`
    /// words (bit `i % 64` of word `i / 64` is obstacle `i`), layer `k`'s cell `c` at
    /// `(1 + k·nx·ny + c)·mask_words`; the first entry is an empty set that points outside
    /// the grid map to.
    masks: Vec<u64>,
}

/// ⌊x⌋ for |x| < 2²² (up to the sign of a zero), by two float additions and a compare:
/// the baseline x86-64 target (SSE2) has no rounding instruction, and `f32::floor` there is
/// a libm call per lane, which keeps a lane loop scalar. Larger or non-finite `x` give some
/// float (callers mask those lanes).
#[inline(always)]
pub fn floor_small(x: Real) -> Real {
    const ROUND: Real = 12_582_912.0; // 1.5·2²³: (x + ROUND) − ROUND rounds x to an integer
    let r = (x + ROUND) - ROUND;
    if r > x { r - 1.0 } else { r }
}

impl ObstacleGrid {
    /// Words of a cell's bit set: grids over up to `64·MASK_WORDS` obstacles have masks.
    pub const MASK_WORDS: usize = 4;

    /// Heading layers of a [`ObstacleGrid::for_box`] grid: bins of 180°/8 = 22.5°.
    pub const HEADING_BINS: usize = 8;
    /// Headings (rad) at or beyond this magnitude use the any-heading lists: below it
    /// the f32 rounding of `θ/π` stays far inside the layers' 0.001 rad margin.
    pub const HEADING_MAX: Real = 1e3;

    /// Most cells of a grid (the cell size doubles until the map fits): small enough that
    /// every cell and layer index of [`ObstacleGrid::mask_union`] is an exact float.
    pub const MAX_CELLS: usize = 65_536;

    /// Build the grid for shapes of bounding radius up to `reach`.
    pub fn new(obstacles: &[Obstacle], reach: Real) -> Self {
        Self::build(obstacles, reach, None)
    }

    /// [`ObstacleGrid::new`] for a box of half extents `hl × hw` (bounding radius
    /// `reach`) centred on the query point, with bit sets per heading: layer `k` of
    /// [`ObstacleGrid::HEADING_BINS`] keeps only the obstacles that can touch the box at
    /// a heading within 11.25° of `k·22.5°` (mod 180°, the box's symmetry), tested
    /// against the box's axis-aligned extent over that range. A box that keeps a steady
    /// heading near walls sees far fewer obstacles than its bounding disc does.
    pub fn for_box(obstacles: &[Obstacle], hl: Real, hw: Real, reach: Real) -> Self {
        Self::build(obstacles, reach, Some((hl, hw)))
    }

    fn build(obstacles: &[Obstacle], reach: Real, boxed: Option<(Real, Real)>) -> Self {
        if obstacles.is_empty() {
            return ObstacleGrid::default();
        }
        let r_max = obstacles.iter().map(|o| o.radius).fold(0.0, Real::max);
        let grow = r_max + reach;
        let x0 = obstacles
            .iter()
            .map(|o| o.x)
            .fold(Real::INFINITY, Real::min)
            - grow;
        let y0 = obstacles
            .iter()
            .map(|o| o.y)
            .fold(Real::INFINITY, Real::min)
            - grow;
        let x1 = obstacles
            .iter()
            .map(|o| o.x)
            .fold(Real::NEG_INFINITY, Real::max)
            + grow;
        let y1 = obstacles
            .iter()
            .map(|o| o.y)
            .fold(Real::NEG_INFINITY, Real::max)
            + grow;
        // small cells keep each list close to the exact neighbourhood
        let mut cell = (grow / 4.0).max(1e-3);
        while ((x1 - x0) / cell).ceil() * ((y1 - y0) / cell).ceil() > Self::MAX_CELLS as Real {
            cell *= 2.0;
        }
        let nx = (((x1 - x0) / cell).ceil() as usize).max(1);
        let ny = (((y1 - y0) / cell).ceil() as usize).max(1);
        // (grow > 0: both extents are at least two cells' worth, so the loop bounded both)
        debug_assert!(nx * ny <= Self::MAX_CELLS, "{nx} × {ny} cells");
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        for (i, o) in obstacles.iter().enumerate() {
            let g = o.radius + reach;
            let cx0 = (((o.x - g - x0) / cell).floor().max(0.0) as usize).min(nx - 1);
            let cx1 = (((o.x + g - x0) / cell).floor().max(0.0) as usize).min(nx - 1);
            let cy0 = (((o.y - g - y0) / cell).floor().max(0.0) as usize).min(ny - 1);
            let cy1 = (((o.y + g - y0) / cell).floor().max(0.0) as usize).min(ny - 1);
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    cells[cy * nx + cx].push(i as u32);
                }
            }
        }
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut items = Vec::new();
        for c in &cells {
            starts.push(items.len() as u32);
            items.extend_from_slice(c);
        }
        starts.push(items.len() as u32);
        let mask_words = match obstacles.len() {
            0..=64 => 1,
            n if n <= 64 * Self::MASK_WORDS => Self::MASK_WORDS,
            _ => 0,
        };
        // heading layers only while they stay small (a few hundred kB at most)
        let extents = match boxed {
            Some((hl, hw)) if cells.len() * (Self::HEADING_BINS + 1) * mask_words <= 1 << 16 => (0
                ..Self::HEADING_BINS)
                .map(|k| heading_bin_extent(hl, hw, k, Self::HEADING_BINS))
                .collect(),
            _ => Vec::new(),
        };
        let layers = extents.len() + 1;
        let mut masks = vec![0u64; (1 + layers * cells.len()) * mask_words];
        if mask_words > 0 {
            for (k, layer) in masks[mask_words..]
                .chunks_exact_mut(cells.len() * mask_words)
                .enumerate()
            {
                for (c, list) in cells.iter().enumerate() {
                    let m = &mut layer[c * mask_words..(c + 1) * mask_words];
                    // the cell's rectangle, grown by the box's extent at this layer's
                    // headings (the any-heading layer keeps the whole list)
                    let (mx, my) = (
                        x0 + ((c % nx) as Real + 0.5) * cell,
                        y0 + ((c / nx) as Real + 0.5) * cell,
                    );
                    for &i in list {
                        let keep = extents.get(k).is_none_or(|&(ex, ey)| {
                            let o = &obstacles[i as usize];
                            let dx = relu((o.x - mx).abs() - (0.5 * cell + ex));
                            let dy = relu((o.y - my).abs() - (0.5 * cell + ey));
                            // margins cover rounding in the exact test
                            let r = o.radius * (1.0 + 1e-4) + 1e-4;
                            dx * dx + dy * dy < r * r
                        });
                        if keep {
                            m[(i >> 6) as usize] |= 1 << (i & 63);
                        }
                    }
                }
            }
        }
        ObstacleGrid {
            x0,
            y0,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            starts,
            items,
            mask_words,
            layers,
            masks,
        }
    }

    /// Words per cell of the bit sets that [`ObstacleGrid::mask_union`] returns: 1 for
    /// grids over at most 64 obstacles, [`ObstacleGrid::MASK_WORDS`] for at most
    /// `64·MASK_WORDS`, 0 when there are no bit sets (more obstacles, or none at all).
    #[inline]
    pub fn mask_words(&self) -> usize {
        self.mask_words
    }

    /// The union over the points `(xs[l], ys[l])` of the obstacles that can touch the
    /// query shape centred there, as a bit set (bit `i % 64` of word `i / 64` is obstacle
    /// `i`); `W` must be [`ObstacleGrid::mask_words`] (any `W` on a grid without
    /// obstacles gives the empty set). With `headings` (radians, any range) on a
    /// [`ObstacleGrid::for_box`] grid each point uses its heading's layer, a subset of
    /// [`ObstacleGrid::near`]; without, or on other grids, the union of `near`.
    /// The indices of all points are computed first, branch-free (points outside the
    /// grid, and NaN, map to the empty first entry), so that pass runs on SIMD lanes; the
    /// ORs then use four independent accumulators.
    #[inline(always)]
    pub fn mask_union<const W: usize, const N: usize>(
        &self,
        xs: &[Real; N],
        ys: &[Real; N],
        headings: Option<&[Real; N]>,
    ) -> [u64; W] {
        debug_assert!(
            W == self.mask_words || self.starts.is_empty(),
            "mask_union::<{W}> on a grid with {} words per cell",
            self.mask_words
        );
        let mut out = [0u64; W];
        if W != self.mask_words {
            return out;
        }
        let (nx, ny) = (self.nx as Real, self.ny as Real);
        let stride = self.nx as u32;
        let cells = (self.nx * self.ny) as u32;
        // 2^23: for 0 ≤ k < 2^23 the low 23 bits of the float k + 2^23 hold the integer k
        const TWO_23: Real = 8_388_608.0;
        const LOW_23: u32 = 0x7f_ffff;
        // the cell index iy·nx + ix + 1 and the layer offset k·cells by float arithmetic,
        // exact below 2^23 (the baseline x86-64 target, SSE2, has no 32-bit lane multiply)
        const { assert!((ObstacleGrid::HEADING_BINS + 1) * (ObstacleGrid::MAX_CELLS + 1) < 1 << 23) };
        let mut idx = [0u32; N];
        let sf = stride as Real;
        for l in 0..N {
            let fx = (xs[l] - self.x0) * self.inv_cell;
            let fy = (ys[l] - self.y0) * self.inv_cell;
            // false for NaN too
            let inside = (fx >= 0.0) & (fy >= 0.0) & (fx < nx) & (fy < ny);
            let c = floor_small(fy) * sf + floor_small(fx) + 1.0;
            let cell = (c + TWO_23).to_bits() & LOW_23;
            idx[l] = if inside { cell } else { 0 };
        }
        let any = (self.layers - 1) as u32;
        match headings {
            Some(th) if any > 0 => {
                // bin k ∋ headings within half a bin of k·π/B (mod π); a heading that is
                // not finite, or so large (|θ| ≥ HEADING_MAX) that rounding in θ/π could
                // pass the layers' 0.001 rad margin, falls back to the any-heading layer
                let bins = any as Real;
                let cf = cells as Real;
                for l in 0..N {
                    let t = th[l] * std::f32::consts::FRAC_1_PI + 0.5 / bins;
                    let f = (t - floor_small(t)) * bins;
                    let ok = (f >= 0.0) & (f < bins) & (th[l].abs() < Self::HEADING_MAX);
                    let k = if ok { floor_small(f) } else { bins };
                    let off = (k * cf + TWO_23).to_bits() & LOW_23;
                    idx[l] = if idx[l] > 0 { idx[l] + off } else { 0 };
                }
            }
            _ => {
                for i in idx.iter_mut() {
                    *i = if *i > 0 { *i + any * cells } else { 0 };
                }
            }
        }
        let mut acc = [[0u64; W]; 4];
        for l in 0..N {
            let at = idx[l] as usize * W;
            let m = &self.masks[at..at + W];
            for w in 0..W {
                acc[l % 4][w] |= m[w];
            }
        }
        for a in acc {
            for w in 0..W {
                out[w] |= a[w];
            }
        }
        out
    }

    /// Indices of the obstacles that may touch a shape centred at `(x, y)`.
    #[inline]
    pub fn near(&self, x: Real, y: Real) -> &[u32] {
        let fx = (x - self.x0) * self.inv_cell;
        let fy = (y - self.y0) * self.inv_cell;
        // also rejects NaN
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as Real && fy < self.ny as Real) {
            return &[];
        }
        let c = fy as usize * self.nx + fx as usize;
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }
}

/// Whether two oriented boxes overlap, by the separating-axis test on their four axes.
/// Touching (equality on an axis) counts as a collision, as in the reference.
#[inline]
pub fn collide_rect_rect(a: &Obb, b: &Obb) -> bool {
    let dx = a.cx - b.cx;
    let dy = a.cy - b.cy;
    // axes: a.u, a.v, b.u, b.v with v = (-uy, ux)
    let axes = [(a.ux, a.uy), (-a.uy, a.ux), (b.ux, b.uy), (-b.uy, b.ux)];
    for (axx, axy) in axes {
        let ra = a.hl * (a.ux * axx + a.uy * axy).abs() + a.hw * (-a.uy * axx + a.ux * axy).abs();
        let rb = b.hl * (b.ux * axx + b.uy * axy).abs() + b.hw * (-b.uy * axx + b.ux * axy).abs();
        if (dx * axx + dy * axy).abs() > ra + rb {
            return false;
        }
    }
    true
}

/// Whether two discs overlap (strictly closer than the sum of radii).
#[inline]
pub fn collide_circle_circle(a: &Circle, b: &Circle) -> bool {
    let dx = a.x - b.x;
    let dy = a.y - b.y;
    let r = a.r + b.r;
    dx * dx + dy * dy < r * r
}

/// Whether a box and a disc overlap (the disc's centre strictly closer than its radius).
#[inline]
pub fn collide_rect_circle(a: &Obb, c: &Circle) -> bool {
    a.dist_sq_point(c.x, c.y) < c.r * c.r
}

/// Smooth circle–circle penalty `relu((ra + rb + buffer)² − d²)` (SPEC §6.1).
#[inline]
pub fn penalty_circle_circle(a: &Circle, b: &Circle, buffer: Real) -> Real {
    let r = a.r + b.r + buffer;
    let dx = a.x - b.x;
    let dy = a.y - b.y;
    relu(r * r - (dx * dx + dy * dy))
}

/// Binary box–box penalty: 1 if the boxes overlap (SAT), else 0 (SPEC §6.2).
#[inline]
pub fn penalty_rect_rect(a: &Obb, b: &Obb) -> Real {
    if collide_rect_rect(a, b) { 1.0 } else { 0.0 }
}

/// Box–disc clearance penalty `relu((r + buffer)² − d²)`, `d` the distance from the disc's
/// centre to the box (SPEC §6.3). Saturates at `(r + buffer)²` once the centre is inside.
#[inline]
pub fn penalty_rect_circle(a: &Obb, c: &Circle, buffer: Real) -> Real {
    let r = c.r + buffer;
    relu(r * r - a.dist_sq_point(c.x, c.y))
}

/// The smallest overlap of two boxes over the four separating axes: ≥ 0 when they touch
/// (the penetration depth along the best axis), negative when apart (minus the gap along
/// the axis that separates them most).
#[inline]
pub fn sat_overlap(a: &Obb, b: &Obb) -> Real {
    let dx = a.cx - b.cx;
    let dy = a.cy - b.cy;
    let axes = [(a.ux, a.uy), (-a.uy, a.ux), (b.ux, b.uy), (-b.uy, b.ux)];
    let mut least = Real::INFINITY;
    for (axx, axy) in axes {
        let ra = a.hl * (a.ux * axx + a.uy * axy).abs() + a.hw * (-a.uy * axx + a.ux * axy).abs();
        let rb = b.hl * (b.ux * axx + b.uy * axy).abs() + b.hw * (-b.uy * axx + b.ux * axy).abs();
        least = least.min(ra + rb - (dx * axx + dy * axy).abs());
    }
    least
}

/// How deep the point `(px, py)` is inside the box in the plane: the distance to the
/// nearest side, 0 outside.
#[inline]
pub fn inside_depth(b: &Obb, px: Real, py: Real) -> Real {
    let dx = px - b.cx;
    let dy = py - b.cy;
    let ql = dx * b.ux + dy * b.uy;
    let qw = -dx * b.uy + dy * b.ux;
    relu((b.hl - ql.abs()).min(b.hw - qw.abs()))
}

/// Robot–robot penalty of two placed footprints on the same floor under the contact model
/// `c` of the planning costs ([`Contact`]): [`penalty_placed`] with `c.margin` added to
/// the buffer (box pairs: counted while their separating-axis gap is below it), and with
/// `c.depth` box pairs cost `1 + depth / w` (`w` the smaller half width) and a disc whose
/// centre is inside a box adds `e·(2r + e)` for its inside depth `e`.
#[inline]
pub fn penalty_placed_with(a: &Placed, b: &Placed, buffer: Real, c: &Contact) -> Real {
    if !c.depth && c.margin == 0.0 {
        return penalty_placed(a, b, buffer);
    }
    let buffer = buffer + c.margin;
    match (a, b) {
        (Placed::Circle(a), Placed::Circle(b)) => penalty_circle_circle(a, b, buffer),
        (Placed::Rect(a), Placed::Rect(b)) => {
            let o = sat_overlap(a, b) + c.margin;
            if o < 0.0 {
                0.0
            } else if c.depth {
                1.0 + o / a.hw.min(b.hw)
            } else {
                1.0
            }
        }
        (Placed::Rect(a), Placed::Circle(k)) | (Placed::Circle(k), Placed::Rect(a)) => {
            let r = k.r + buffer;
            let mut p = penalty_rect_circle(a, k, buffer);
            if c.depth {
                let e = inside_depth(a, k.x, k.y);
                p += e * (2.0 * r + e);
            }
            p
        }
    }
}

/// Robot–robot penalty between two placed footprints on the same floor, by shape pair.
#[inline]
pub fn penalty_placed(a: &Placed, b: &Placed, buffer: Real) -> Real {
    match (a, b) {
        (Placed::Circle(a), Placed::Circle(b)) => penalty_circle_circle(a, b, buffer),
        (Placed::Rect(a), Placed::Rect(b)) => penalty_rect_rect(a, b),
        (Placed::Rect(a), Placed::Circle(c)) | (Placed::Circle(c), Placed::Rect(a)) => {
            penalty_rect_circle(a, c, buffer)
        }
    }
}

/// [`penalty_obstacle`], and with `depth` an obstacle whose centre is inside the body (in
/// the plane, at a height the body covers) adds `e·(2r + e)` for its inside depth `e`, so
/// the penalty keeps growing past the `r²` it saturates at.
#[inline]
pub fn penalty_obstacle_with(a: &Placed, o: &Obstacle, depth: bool) -> Real {
    let p = penalty_obstacle(a, o);
    if !depth {
        return p;
    }
    let (e, z, h) = match a {
        Placed::Circle(c) => {
            let dx = o.x - c.x;
            let dy = o.y - c.y;
            (relu(c.r - (dx * dx + dy * dy).sqrt()), c.z, 0.0)
        }
        Placed::Rect(b) => (inside_depth(b, o.x, o.y), b.z, b.h),
    };
    let qz = o.z - z;
    if e > 0.0 && qz >= 0.0 && qz <= h {
        p + e * (2.0 * o.radius + e)
    } else {
        p
    }
}

/// Exact robot–robot collision test between two placed footprints, by shape pair.
#[inline]
pub fn collide_placed(a: &Placed, b: &Placed) -> bool {
    match (a, b) {
        (Placed::Circle(a), Placed::Circle(b)) => collide_circle_circle(a, b),
        (Placed::Rect(a), Placed::Rect(b)) => collide_rect_rect(a, b),
        (Placed::Rect(a), Placed::Circle(c)) | (Placed::Circle(c), Placed::Rect(a)) => {
            collide_rect_circle(a, c)
        }
    }
}

/// Obstacle clearance penalty `relu(r² − d²)` between a placed footprint and a spherical
/// obstacle (SPEC §6.3, §6.4): `d` is the 3-D distance from the sphere's centre to the box
/// `[z, z + h]` (a disc robot is a flat cylinder of height 0 at its floor's height).
#[inline]
pub fn penalty_obstacle(a: &Placed, o: &Obstacle) -> Real {
    let r2 = o.radius * o.radius;
    let (dxy2, z, h) = match a {
        Placed::Circle(c) => {
            let dx = o.x - c.x;
            let dy = o.y - c.y;
            let d = relu((dx * dx + dy * dy).sqrt() - c.r);
            (d * d, c.z, 0.0)
        }
        Placed::Rect(b) => (b.dist_sq_point(o.x, o.y), b.z, b.h),
    };
    let qz = o.z - z;
    let ez = relu(-qz).max(relu(qz - h));
    relu(r2 - (dxy2 + ez * ez))
}

/// Exact obstacle contact test: the clearance penalty is positive.
#[inline]
pub fn collide_obstacle(a: &Placed, o: &Obstacle) -> bool {
    penalty_obstacle(a, o) > 0.0
}

/// Distance between two placed footprints in the plane (m), 0 when they touch or overlap.
/// Exact: two disjoint convex polygons are closest at a vertex of one of them, so for boxes
/// it is the least corner-to-box distance both ways.
pub fn clearance_placed(a: &Placed, b: &Placed) -> Real {
    if collide_placed(a, b) {
        return 0.0;
    }
    match (a, b) {
        (Placed::Circle(a), Placed::Circle(b)) => {
            relu(((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt() - a.r - b.r)
        }
        (Placed::Rect(a), Placed::Rect(b)) => {
            let one_way = |p: &Obb, q: &Obb| {
                p.corners()
                    .iter()
                    .map(|&(x, y)| q.dist_sq_point(x, y))
                    .fold(Real::INFINITY, Real::min)
            };
            one_way(a, b).min(one_way(b, a)).sqrt()
        }
        (Placed::Rect(b), Placed::Circle(c)) | (Placed::Circle(c), Placed::Rect(b)) => {
            relu(b.dist_sq_point(c.x, c.y).sqrt() - c.r)
        }
    }
}

/// Distance between a placed footprint and a spherical obstacle (m), measured as
/// [`penalty_obstacle`] measures overlap: from the sphere's centre to the body (a box of
/// height `h` above its floor, a disc at its floor), minus the radius; 0 when they touch.
pub fn clearance_obstacle(a: &Placed, o: &Obstacle) -> Real {
    let (dxy2, z, h) = match a {
        Placed::Circle(c) => {
            let d = relu(((o.x - c.x).powi(2) + (o.y - c.y).powi(2)).sqrt() - c.r);
            (d * d, c.z, 0.0)
        }
        Placed::Rect(b) => (b.dist_sq_point(o.x, o.y), b.z, b.h),
    };
    let qz = o.z - z;
    let ez = relu(-qz).max(relu(qz - h));
    relu((dxy2 + ez * ez).sqrt() - o.radius)
}

#[cfg(test)]
mod tests;
