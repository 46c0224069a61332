//! Cost terms as plain data (SPEC §7) and their per-step evaluation.
//!
//! A robot's local cost is a list of [`Term`]s with weights. Costs are *positive* (the
//! reference returns rewards = −cost; the planner's weights use −cost/λ). Time windows
//! count the last `K` of the `T` rolled-out steps `t = 1..T` (the initial state is never
//! costed). The evaluation is fused with the rollout: [`CostAccumulator`] takes one step at
//! a time, so a candidate's state trajectory is never stored.

use std::collections::BTreeMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::geometry::track::{Track, TrackGrid};
use crate::geometry::{
    Footprint, Obstacle, ObstacleGrid, Placed, penalty_obstacle_with, penalty_placed_with,
};
use crate::math::{Pose, Real};
use crate::settings::Contact;

/// One weighted term of a robot's cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Term {
    /// `weight · Σ_t Σ_d axes_d (p_d(t) − g_d)²` over the window (default axes `(1, 1, 0)`:
    /// planar squared distance).
    GoalSquared {
        /// Weight.
        weight: Real,
        /// Only the last `last` steps (all steps when absent).
        #[serde(default)]
        last: Option<usize>,
        /// Per-axis scale `(x, y, z)`.
        #[serde(default)]
        axes: Option<[Real; 3]>,
    },
    /// `weight · Σ_t ‖axes ⊙ (p(t) − g)‖` over the window (default axes `(1, 1, 0)`: planar
    /// distance; the scale is applied inside the norm).
    GoalDistance {
        /// Weight.
        weight: Real,
        /// Only the last `last` steps (all steps when absent).
        #[serde(default)]
        last: Option<usize>,
        /// Per-axis scale `(x, y, z)`.
        #[serde(default)]
        axes: Option<[Real; 3]>,
    },
    /// `weight · Σ_t ‖v(t)‖²` on the stored velocity over the window.
    Speed {
        /// Weight.
        weight: Real,
        /// Only the last `last` steps (all steps when absent).
        #[serde(default)]
        last: Option<usize>,
    },
    /// `weight · ‖Y‖_F` on the unclipped controls (Frobenius norm, not squared).
    ControlEffort {
        /// Weight.
        weight: Real,
    },
    /// `Σ_t Σ_{j≠k, same floor} w_j · penalty(k, j)` where `w_j = per_robot[name_j]` if
    /// given, else `weight`. The penalty depends on the footprint pair: circles
    /// `relu((r_k + r_j + buffer)² − d²)`, rectangles 1 per overlapping step (SAT), mixed
    /// `relu((r + buffer)² − d²)`.
    RobotCollision {
        /// Weight for robots not in `per_robot`.
        weight: Real,
        /// Extra clearance for circle pairs (m).
        #[serde(default)]
        buffer: Real,
        /// Per-other-robot weights by robot name.
        #[serde(default)]
        per_robot: BTreeMap<String, Real>,
        /// Extra checks per control step at `swept` evenly spaced poses between `x(t−1)`
        /// and `x(t)` (linear in position and heading, both robots), for `t ≥ 2`, each
        /// with the same penalty and weight: plans that stay clear *between* steps too, as
        /// physics execution needs. 0 (the default, and the reference): only at the steps.
        /// DMBD's local costs only; the centralised baselines ignore it.
        #[serde(default, skip_serializing_if = "is_zero")]
        swept: usize,
    },
    /// `weight · Σ_t Σ_obstacles relu(r² − d²)`, `d` the distance from the obstacle centre
    /// to the footprint.
    ObstacleClearance {
        /// Weight.
        weight: Real,
        /// Extra checks per control step at `swept` evenly spaced poses between `x(t−1)`
        /// and `x(t)` (from the start for `t = 1`), as for `RobotCollision`. 0 (default,
        /// the reference): only at the steps.
        #[serde(default, skip_serializing_if = "is_zero")]
        swept: usize,
    },
    /// `weight · Σ_t (1 − cos(θ(t) − θ_goal))` over the window: the heading error at the
    /// goal, 0 when aligned, 2 when opposite. Needs the robot's `goal_heading`.
    GoalHeading {
        /// Weight.
        weight: Real,
        /// Only the last `last` steps (all steps when absent).
        #[serde(default)]
        last: Option<usize>,
    },
    /// `weight` per step and per violated bound of the reference point (`x ≤ x_min`,
    /// `x ≥ x_max`, `y ≤ y_min`, `y ≥ y_max`; inclusive), plus `body` per step and per
    /// metre that the robot's whole footprint reaches beyond each bound (its axis-aligned
    /// extent: a wall for the body, growing with the overhang).
    Boundary {
        /// Cost per violated bound per step.
        weight: Real,
        /// Cost per metre of body overhang per bound per step; 0 (the default): the
        /// reference point only.
        #[serde(default, skip_serializing_if = "is_zero_real")]
        body: Real,
        /// Lower x bound.
        #[serde(default)]
        x_min: Option<Real>,
        /// Upper x bound.
        #[serde(default)]
        x_max: Option<Real>,
        /// Lower y bound.
        #[serde(default)]
        y_min: Option<Real>,
        /// Upper y bound.
        #[serde(default)]
        y_max: Option<Real>,
    },
}

impl Term {
    /// Name of the term kind, for reports and messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Term::GoalSquared { .. } => "GoalSquared",
            Term::GoalDistance { .. } => "GoalDistance",
            Term::Speed { .. } => "Speed",
            Term::ControlEffort { .. } => "ControlEffort",
            Term::RobotCollision { .. } => "RobotCollision",
            Term::ObstacleClearance { .. } => "ObstacleClearance",
            Term::Boundary { .. } => "Boundary",
            Term::GoalHeading { .. } => "GoalHeading",
        }
    }

    /// Whether the term needs the robot's goal.
    pub fn needs_goal(&self) -> bool {
        matches!(self, Term::GoalSquared { .. } | Term::GoalDistance { .. })
    }

    /// Whether the term needs the robot's goal heading.
    pub fn needs_goal_heading(&self) -> bool {
        matches!(self, Term::GoalHeading { .. })
    }

    /// All numeric weights/parameters of the term with names, for validation.
    pub fn numbers(&self) -> Vec<(String, Real)> {
        let mut v = Vec::new();
        match self {
            Term::GoalSquared { weight, axes, .. } | Term::GoalDistance { weight, axes, .. } => {
                v.push(("weight".into(), *weight));
                if let Some(a) = axes {
                    for (i, x) in a.iter().enumerate() {
                        v.push((format!("axes[{i}]"), *x));
                    }
                }
            }
            Term::Speed { weight, .. }
            | Term::GoalHeading { weight, .. }
            | Term::ControlEffort { weight }
            | Term::ObstacleClearance { weight, .. } => v.push(("weight".into(), *weight)),
            Term::RobotCollision {
                weight,
                buffer,
                per_robot,
                ..
            } => {
                v.push(("weight".into(), *weight));
                v.push(("buffer".into(), *buffer));
                for (k, x) in per_robot {
                    v.push((format!("per_robot.{k}"), *x));
                }
            }
            Term::Boundary {
                weight,
                body,
                x_min,
                x_max,
                y_min,
                y_max,
            } => {
                v.push(("weight".into(), *weight));
                v.push(("body".into(), *body));
                for (n, x) in [
                    ("x_min", x_min),
                    ("x_max", x_max),
                    ("y_min", y_min),
                    ("y_max", y_max),
                ] {
                    if let Some(x) = x {
                        v.push((n.into(), *x));
                    }
                }
            }
        }
        v
    }

    /// For a [`Term::Boundary`]: its bounds `[x_min, x_max, y_min, y_max]`, an absent side
    /// as NaN (no comparison with NaN holds, so [`boundary_count`] never counts it); `None`
    /// for every other term.
    #[inline]
    pub fn boundary_limits(&self) -> Option<[Real; 4]> {
        match self {
            Term::Boundary {
                x_min,
                x_max,
                y_min,
                y_max,
                ..
            } => Some([x_min, x_max, y_min, y_max].map(|b| b.unwrap_or(Real::NAN))),
            _ => None,
        }
    }

    /// For a [`Term::Boundary`]: how many of its bounds the point `(x, y)` violates
    /// (inclusive); 0 for every other term.
    #[inline]
    pub fn boundary_violations(&self, x: Real, y: Real) -> u32 {
        self.boundary_limits()
            .map_or(0, |lim| boundary_count(&lim, x, y))
    }

    /// Whether the term is a [`Term::Boundary`] with a body part (a wall the success check
    /// keeps the body inside).
    pub fn body_overhang_applies(&self) -> bool {
        matches!(self, Term::Boundary { body, .. } if *body != 0.0)
    }

    /// For a [`Term::Boundary`] with a body part (`body ≠ 0`): how far (m, summed over the
    /// sides) the body `placed` reaches beyond its bounds; 0 for every other term.
    pub fn body_overhang(&self, placed: &Placed) -> Real {
        match self {
            Term::Boundary { body, .. } if *body != 0.0 => {
                let lim = self.boundary_limits().unwrap_or([Real::NAN; 4]);
                let (cx, cy, ex, ey) = placed_extent(placed);
                boundary_overhang(&lim, cx, cy, ex, ey)
            }
            _ => 0.0,
        }
    }

    /// The window length, if the term has one.
    pub fn last(&self) -> Option<usize> {
        match self {
            Term::GoalSquared { last, .. }
            | Term::GoalDistance { last, .. }
            | Term::Speed { last, .. }
            | Term::GoalHeading { last, .. } => *last,
            _ => None,
        }
    }
}

/// Another robot as seen through the broadcast, prepared once per denoising step: its
/// shared [`Track`] (placed footprint, centre and floor height per step) and the collision
/// weight the observer gives it.
#[derive(Clone, Debug, Default)]
pub struct Neighbour {
    /// Its index in the broadcast (its robot id).
    pub index: usize,
    /// Its trajectory as placed footprints (shared with every other observer).
    pub track: Arc<Track>,
    /// Weight of collisions with this robot (from the observer's own `RobotCollision`).
    pub weight: Real,
    /// With `RobotCollision.swept = k`: the same robot at the k intermediate poses between
    /// `x(t−1)` and `x(t)`, one `Neighbour` per fraction `j/(k+1)` (index `t − 1`; entry 0
    /// is unused, its `z` is NaN so that it never counts).
    pub swept: Vec<Neighbour>,
}

/// One robot's neighbours for one denoising step, with the broadcast's broad phase: the
/// list (ascending robot index) and where each robot of the broadcast sits in it.
/// Dereferences to the list.
#[derive(Clone, Debug, Default)]
pub struct Neighbours {
    /// The other robots this robot gives a collision weight, ascending by index.
    pub list: Vec<Neighbour>,
    /// The broadcast's per-step grid over every robot's track (`None`: scan the list).
    pub grid: Option<Arc<TrackGrid>>,
    /// Per broadcast index, the position in `list` (`u32::MAX`: not in it).
    pub slot: Vec<u32>,
    /// With swept neighbours: the flat per-step table of their broad phase
    /// ([`Neighbours::with_swept_table`]).
    pub swept_table: Option<SweptTable>,
}

/// The broad phase of a list with swept neighbours, flat per step so that one vectorised
/// pass tests every neighbour: per step index `t` and list position `s` (at `t·len + s`),
/// the neighbour's centre at `t` (the same floats as its track's) and the bounding box of
/// its swept poses' centres between `t − 1` and `t` (an empty box, `x0 = +∞`, `x1 = −∞`,
/// at `t = 0` and for a neighbour without swept poses).
#[derive(Clone, Debug, Default)]
pub struct SweptTable {
    /// Neighbours per step (the list's length).
    pub len: usize,
    /// Centre x at `t`.
    pub cx: Vec<Real>,
    /// Centre y at `t`.
    pub cy: Vec<Real>,
    /// Smallest x of the swept poses' centres.
    pub x0: Vec<Real>,
    /// Largest x of the swept poses' centres.
    pub x1: Vec<Real>,
    /// Smallest y of the swept poses' centres.
    pub y0: Vec<Real>,
    /// Largest y of the swept poses' centres.
    pub y1: Vec<Real>,
    /// Per list position, the bounding radius of its track (and of its swept poses').
    pub bounds: Vec<Real>,
}

impl SweptTable {
    /// Centres, swept boxes and bounding radii at step index `t`, by list position.
    #[allow(clippy::type_complexity)]
    #[inline]
    pub fn at(&self, t: usize) -> Option<(&[Real], &[Real], [&[Real]; 4], &[Real])> {
        let n = self.len;
        let r = t.checked_mul(n)?..t.checked_mul(n)?.checked_add(n)?;
        Some((
            self.cx.get(r.clone())?,
            self.cy.get(r.clone())?,
            [
                self.x0.get(r.clone())?,
                self.x1.get(r.clone())?,
                self.y0.get(r.clone())?,
                self.y1.get(r)?,
            ],
            &self.bounds[..],
        ))
    }
}

impl Neighbours {
    /// A list without a broad phase (costs scan it).
    pub fn plain(list: Vec<Neighbour>) -> Self {
        Neighbours {
            list,
            grid: None,
            slot: Vec::new(),
            swept_table: None,
        }
    }

    /// The list with its [`SweptTable`] built, when any neighbour has swept poses and
    /// every track is as long as the first (otherwise unchanged: the costs test the list
    /// one by one).
    pub fn with_swept_table(mut self) -> Self {
        self.swept_table = None;
        let Some(first) = self.list.first() else {
            return self;
        };
        let horizon = first.track.centers.len();
        let uniform = self.list.iter().all(|n| {
            n.track.centers.len() == horizon
                && n.swept
                    .iter()
                    .all(|m| m.track.centers.len() == horizon && m.track.bound == n.track.bound)
        });
        if !uniform || self.list.iter().all(|n| n.swept.is_empty()) {
            return self;
        }
        let len = self.list.len();
        let cells = horizon * len;
        let mut tab = SweptTable {
            len,
            cx: Vec::with_capacity(cells),
            cy: Vec::with_capacity(cells),
            x0: Vec::with_capacity(cells),
            x1: Vec::with_capacity(cells),
            y0: Vec::with_capacity(cells),
            y1: Vec::with_capacity(cells),
            bounds: self.list.iter().map(|n| n.track.bound).collect(),
        };
        for t in 0..horizon {
            for n in &self.list {
                let (x, y) = n.track.centers[t];
                tab.cx.push(x);
                tab.cy.push(y);
                let (mut x0, mut x1) = (Real::INFINITY, Real::NEG_INFINITY);
                let (mut y0, mut y1) = (Real::INFINITY, Real::NEG_INFINITY);
                if t > 0 {
                    for m in &n.swept {
                        let (mx, my) = m.track.centers[t];
                        // (a NaN centre makes the whole box NaN: it then culls nothing)
                        if mx.is_nan() || my.is_nan() {
                            (x0, x1, y0, y1) = (Real::NAN, Real::NAN, Real::NAN, Real::NAN);
                            break;
                        }
                        (x0, x1) = (x0.min(mx), x1.max(mx));
                        (y0, y1) = (y0.min(my), y1.max(my));
                    }
                }
                tab.x0.push(x0);
                tab.x1.push(x1);
                tab.y0.push(y0);
                tab.y1.push(y1);
            }
        }
        self.swept_table = Some(tab);
        self
    }

    /// Neighbours below which the costs scan the list rather than query the grid (a query
    /// costs about as much as scanning this many).
    pub const GRID_MIN: usize = 12;

    /// The broad phase, when it can stand in for the scan: at least [`Self::GRID_MIN`]
    /// neighbours, a grid over as many steps as the tracks have and no swept neighbours
    /// (checks between steps are not indexed).
    pub fn indexed(&self) -> Option<&TrackGrid> {
        if self.list.len() < Self::GRID_MIN {
            return None;
        }
        let g = self.grid.as_deref()?;
        let horizon = self.list.first().map_or(0, |n| n.track.centers.len());
        (g.horizon() == horizon && self.list.iter().all(|n| n.swept.is_empty())).then_some(g)
    }

    /// Neighbours below which the costs test them one by one rather than over the table
    /// (measured, AVX2 build: with the table for every team, parking (one neighbour) and
    /// rush hour (three) plan 3–5 % slower; from 4 on the table wins, 15 % on the
    /// 20-robot swaps).
    pub const SCAN_MIN: usize = 4;

    /// The broadcast's flat centre table ([`TrackGrid::centres`]) and which of its robots
    /// are in the list (bit `j`: broadcast index `j`), when the box test can run over the
    /// whole team at once: at least [`Self::SCAN_MIN`] neighbours in a team of at most
    /// [`crate::geometry::track::SCAN_MAX`] robots, tracks as long as the list's and no
    /// swept neighbours (those have their own table, [`Neighbours::swept_table`]).
    pub fn scan_table(&self) -> Option<(&TrackGrid, u64)> {
        let g = self.grid.as_deref()?;
        let first = self.list.first()?;
        if self.list.len() < Self::SCAN_MIN
            || g.centres(0).is_none()
            || g.horizon() != first.track.centers.len()
            || self.list.iter().any(|n| !n.swept.is_empty())
        {
            return None;
        }
        let members = self
            .list
            .iter()
            .try_fold(0u64, |m, n| (n.index < 64).then(|| m | 1 << n.index))?;
        Some((g, members))
    }
}

impl std::ops::Deref for Neighbours {
    type Target = [Neighbour];

    fn deref(&self) -> &[Neighbour] {
        &self.list
    }
}

/// Pose a fraction `f` of the way from `a` to `b` (heading along the shorter arc).
#[inline]
pub fn lerp_pose(a: &Pose, b: &Pose, f: Real) -> Pose {
    let d = b.theta - a.theta;
    let d = d.sin().atan2(d.cos());
    Pose {
        x: a.x + f * (b.x - a.x),
        y: a.y + f * (b.y - a.y),
        theta: a.theta + f * d,
        z: b.z,
    }
}

/// `serde` skip test for zero counts (`skip_serializing_if`).
pub(crate) fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_zero_real(v: &Real) -> bool {
    *v == 0.0
}

/// Per-step view of the things a term can look at.
#[derive(Clone, Copy, Debug)]
pub struct StepView<'a> {
    /// 1-based time step.
    pub t: usize,
    /// Own pose.
    pub pose: Pose,
    /// Own squared speed.
    pub speed_sq: Real,
    /// Own placed footprint.
    pub placed: Placed,
    /// Centre of own bounding disc.
    pub center: (Real, Real),
    /// Own bounding radius.
    pub bound: Real,
    /// Own pose at the step before (`x(t−1)`; the start for `t = 1`).
    pub prev: Pose,
    /// Own footprint.
    pub footprint: Footprint,
    /// Obstacles of the world.
    pub obstacles: &'a [Obstacle],
    /// Broad phase over the obstacles for this robot's footprint.
    pub grid: &'a ObstacleGrid,
    /// The robot's multiplier of its obstacle weights (1 unless the repair phase raised it).
    pub obstacle_scale: Real,
    /// How the planning costs measure contacts (the settings' `contact`).
    pub contact: Contact,
    /// The robot's multiplier of its goal weights (1 unless the repair phase raised it).
    pub goal_scale: Real,
    /// The robot's multiplier of its terminal speed terms, those with a `last` window (1
    /// unless the repair phase raised it).
    pub speed_scale: Real,
    /// The goal heading θ_goal (rad) that [`Term::GoalHeading`] reads (0 without one).
    pub goal_heading: Real,
    /// Other robots.
    pub others: &'a [Neighbour],
}

/// Running cost of one candidate, fed one rolled-out step at a time.
#[derive(Clone, Copy, Debug, Default)]
pub struct CostAccumulator {
    /// Accumulated cost so far.
    pub total: Real,
    /// Accumulated sum of squared controls (for the effort term).
    pub control_sq: Real,
    /// Number of robot–robot pair checks evaluated exactly.
    pub pair_checks: u64,
}

/// Goal as `(x, y, z)`.
pub type Goal3 = [Real; 3];

/// Whether 1-based step `t` of `horizon` lies in a term's window of its `last` steps (every
/// step without one).
#[inline(always)]
pub(crate) fn in_window(t: usize, horizon: usize, last: Option<usize>) -> bool {
    match last {
        Some(k) => t + k > horizon,
        None => true,
    }
}

/// A [`Term::Speed`]'s weight under the robot's terminal speed multiplier: a term with a
/// `last` window (a terminal speed term, e.g. `arrive`'s) is scaled, a whole-horizon one
/// is not.
#[inline(always)]
pub(crate) fn speed_weight(weight: Real, last: Option<usize>, speed_scale: Real) -> Real {
    if last.is_some() {
        weight * speed_scale
    } else {
        weight
    }
}

#[inline]
fn goal_err(pose: &Pose, goal: &Goal3, axes: &Option<[Real; 3]>) -> [Real; 3] {
    let a = axes.unwrap_or([1.0, 1.0, 0.0]);
    [
        a[0] * (pose.x - goal[0]),
        a[1] * (pose.y - goal[1]),
        a[2] * (pose.z - goal[2]),
    ]
}

/// Σ over the obstacles near `center` of the clearance penalty of `placed`.
#[inline]
fn obstacle_sum(v: &StepView<'_>, placed: &Placed, center: (Real, Real)) -> Real {
    let mut sum = 0.0;
    for &i in v.grid.near(center.0, center.1) {
        let o = &v.obstacles[i as usize];
        let dx = o.x - center.0;
        let dy = o.y - center.1;
        let reach = v.bound + o.radius;
        if dx * dx + dy * dy >= reach * reach {
            continue;
        }
        sum += penalty_obstacle_with(placed, o, v.contact.depth);
    }
    sum
}

impl CostAccumulator {
    /// Weighted penalty of own `placed` footprint (at height `z`, bounding radius `bound`)
    /// against neighbour `n` at index `i`, after the bounding-disc and floor cull (a NaN
    /// height never shares a floor).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn pair(
        &mut self,
        z: Real,
        placed: &Placed,
        bound: Real,
        n: &Neighbour,
        i: usize,
        buffer: Real,
        contact: &Contact,
    ) -> Real {
        let tr = &n.track;
        let (cx, cy) = tr.centers[i];
        let (ox, oy) = placed.center();
        let dx = cx - ox;
        let dy = cy - oy;
        let reach = bound + tr.bound + buffer + contact.margin;
        let dz = (tr.z[i] - z).abs();
        if dx * dx + dy * dy > reach * reach || dz.is_nan() || dz >= crate::math::SAME_FLOOR_EPS {
            return 0.0;
        }
        self.pair_checks += 1;
        n.weight * penalty_placed_with(placed, &tr.placed[i], buffer, contact)
    }

    /// Add the cost of one step for the given terms.
    #[inline]
    pub fn add_step(&mut self, terms: &[Term], goal: &Goal3, horizon: usize, v: &StepView<'_>) {
        for term in terms {
            match term {
                Term::GoalSquared { weight, last, axes } => {
                    if in_window(v.t, horizon, *last) {
                        let a = axes.unwrap_or([1.0, 1.0, 0.0]);
                        let e = [v.pose.x - goal[0], v.pose.y - goal[1], v.pose.z - goal[2]];
                        self.total += weight
                            * v.goal_scale
                            * (a[0] * e[0] * e[0] + a[1] * e[1] * e[1] + a[2] * e[2] * e[2]);
                    }
                }
                Term::GoalDistance { weight, last, axes } => {
                    if in_window(v.t, horizon, *last) {
                        let e = goal_err(&v.pose, goal, axes);
                        self.total += weight
                            * v.goal_scale
                            * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                    }
                }
                Term::Speed { weight, last } => {
                    if in_window(v.t, horizon, *last) {
                        self.total += speed_weight(*weight, *last, v.speed_scale) * v.speed_sq;
                    }
                }
                Term::ControlEffort { .. } => {}
                Term::RobotCollision { buffer, .. } => {
                    let i = v.t - 1;
                    let mut sum = 0.0;
                    for n in v.others {
                        sum += self.pair(v.pose.z, &v.placed, v.bound, n, i, *buffer, &v.contact);
                        if i == 0 {
                            continue;
                        }
                        for (k, mid) in n.swept.iter().enumerate() {
                            let f = (k + 1) as Real / (n.swept.len() + 1) as Real;
                            let pose = lerp_pose(&v.prev, &v.pose, f);
                            let placed = v.footprint.place(&pose);
                            sum += self.pair(pose.z, &placed, v.bound, mid, i, *buffer, &v.contact);
                        }
                    }
                    self.total += sum;
                }
                Term::ObstacleClearance { weight, swept } => {
                    let mut sum = obstacle_sum(v, &v.placed, v.center);
                    for k in 1..=*swept {
                        let f = k as Real / (*swept + 1) as Real;
                        let placed = v.footprint.place(&lerp_pose(&v.prev, &v.pose, f));
                        sum += obstacle_sum(v, &placed, placed.center());
                    }
                    self.total += weight * v.obstacle_scale * sum;
                }
                Term::Boundary { weight, body, .. } => {
                    self.total += weight * term.boundary_violations(v.pose.x, v.pose.y) as Real;
                    if *body != 0.0 {
                        self.total += body * v.obstacle_scale * term.body_overhang(&v.placed);
                    }
                }
                Term::GoalHeading { weight, last } => {
                    if in_window(v.t, horizon, *last) {
                        let (s, c) = v.pose.theta.sin_cos();
                        let (gs, gc) = v.goal_heading.sin_cos();
                        // cos(θ − θ_g) = cos θ cos θ_g + sin θ sin θ_g
                        self.total += weight * v.goal_scale * (1.0 - (c * gc + s * gs));
                    }
                }
            }
        }
    }

    /// Close the candidate: add the control-effort terms. Returns the total cost.
    #[inline]
    pub fn finish(&mut self, terms: &[Term]) -> Real {
        for term in terms {
            if let Term::ControlEffort { weight } = term {
                self.total += weight * self.control_sq.sqrt();
            }
        }
        self.total
    }
}

/// A robot's walls: how far (m) the body `fp` at `pose` reaches beyond the bounds of its
/// [`Term::Boundary`] terms with a body part, summed over the terms and sides (0: none, or
/// inside them all).
pub fn wall_overhang(costs: &[Term], fp: &Footprint, pose: &Pose) -> Real {
    let placed = fp.place(pose);
    costs.iter().map(|t| t.body_overhang(&placed)).sum()
}

/// How far beyond its walls ([`wall_overhang`]) a robot may reach without failing the
/// success check: what its start pose and its goal pose (`goal` at `goal_heading`, else at
/// the start's heading) already overhang, plus 1 mm.
pub fn wall_allowance(
    costs: &[Term],
    fp: &Footprint,
    start: &Pose,
    goal: Option<Goal3>,
    goal_heading: Option<Real>,
) -> Real {
    let at_goal = goal.map_or(0.0, |g| {
        let pose = Pose {
            x: g[0],
            y: g[1],
            theta: goal_heading.unwrap_or(start.theta),
            z: g[2],
        };
        wall_overhang(costs, fp, &pose)
    });
    wall_overhang(costs, fp, start).max(at_goal) + 1e-3
}

/// Centre and half extents `(c_x, c_y, e_x, e_y)` along the world axes of a placed body.
#[inline]
pub fn placed_extent(placed: &Placed) -> (Real, Real, Real, Real) {
    match placed {
        Placed::Circle(c) => (c.x, c.y, c.r, c.r),
        Placed::Rect(b) => {
            let (ex, ey) = rect_extent(b.hl, b.hw, b.ux, b.uy);
            (b.cx, b.cy, ex, ey)
        }
    }
}

/// Half extents `(e_x, e_y)` along the world axes of a box of half length `hl` (along the
/// heading `(c, s) = (cos θ, sin θ)`) and half width `hw`.
#[inline(always)]
pub fn rect_extent(hl: Real, hw: Real, c: Real, s: Real) -> (Real, Real) {
    (hl * c.abs() + hw * s.abs(), hl * s.abs() + hw * c.abs())
}

/// How far (m, summed over the sides) the axis-aligned box `[cx ± ex] × [cy ± ey]` reaches
/// beyond the bounds `lim = [x_min, x_max, y_min, y_max]` of [`Term::boundary_limits`];
/// NaN bounds (absent sides) add nothing.
#[inline(always)]
pub fn boundary_overhang(lim: &[Real; 4], cx: Real, cy: Real, ex: Real, ey: Real) -> Real {
    (lim[0] - (cx - ex)).max(0.0)
        + ((cx + ex) - lim[1]).max(0.0)
        + (lim[2] - (cy - ey)).max(0.0)
        + ((cy + ey) - lim[3]).max(0.0)
}

/// How many of the bounds `lim = [x_min, x_max, y_min, y_max]` of
/// [`Term::boundary_limits`] the point `(x, y)` violates (inclusive; NaN bounds never
/// count). Branch-free, so lane loops over it vectorise.
#[inline(always)]
pub fn boundary_count(lim: &[Real; 4], x: Real, y: Real) -> u32 {
    (x <= lim[0]) as u32 + (x >= lim[1]) as u32 + (y <= lim[2]) as u32 + (y >= lim[3]) as u32
}
