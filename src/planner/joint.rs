//! Shared machinery of the centralised baselines (SPEC §3): the team cost of a joint
//! control trajectory ([`TeamCost`]) and a streaming joint sampler ([`JointSampler`]).
//!
//! A joint sample is the concatenation of every robot's `T × m_k` controls (robot order,
//! row-major per robot), `L = Σ_k T·m_k` values. The baselines draw `S_c` of them per
//! iteration, but **never store them all** (S_c·L floats would be 392 MB for circ_swap_20).
//! Instead samples are drawn in chunks of [`CHUNK`], each chunk from its own random stream
//! `stream(seed, slot, step, chunk)`:
//!
//! 1. [`JointSampler::evaluate`] draws every chunk (in parallel), scores each sample with
//!    the team cost and keeps only the `S_c` costs;
//! 2. the planner turns the costs into weights;
//! 3. [`JointSampler::accumulate`] redraws the chunks that carry weight from the same
//!    streams (bit-identical samples) and accumulates `Σ_s w_s x_s` (and `Σ_s w_s x_s²` for
//!    CEM) into per-chunk `f64` partial sums, which are added into the total **in chunk
//!    order**.
//!
//! Every sample's cost and every chunk's partial sum is computed by one thread in a fixed
//! order, and partials are combined in chunk order, so results are bit-identical for any
//! thread count.

use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::backend::{Backend, CHUNK, RobotStepStats, stream};
use crate::cost::Term;
use crate::geometry::{Footprint, Placed, penalty_placed};
use crate::math::{Pose, Real, SAME_FLOOR_EPS};
use crate::problem::{LocalProblem, WorkCounts};
use crate::world::{Centralised, Scenario};

/// The centralised team cost of SPEC §7 ("centralised cost") for a world's
/// [`Centralised`] section: `C(Y) = Σ_k C_k^own(Y_k) + w · s · Σ_t Σ_{i≠j} pen(i, j)`.
#[derive(Clone, Debug)]
pub struct TeamCost {
    /// Per robot: its problem with the team's own terms (collision term removed, or the
    /// section's `replace_terms`).
    robots: Vec<LocalProblem>,
    /// Start of each robot's controls in a joint vector.
    offsets: Vec<usize>,
    /// Total joint length L.
    len: usize,
    /// `collision_weight · (1/N if pairs_divided_by_n)`, applied to the ordered-pair sum.
    pair_scale: Real,
    /// Circle buffer of the pair penalty.
    buffer: Real,
    /// Footprints and bounding radii (for the broad phase).
    footprints: Vec<Footprint>,
    bounds: Vec<Real>,
    horizon: usize,
}

/// Reusable buffers of one [`TeamCost::cost`] caller (one per worker task).
#[derive(Clone, Debug, Default)]
pub struct TeamScratch {
    poses: Vec<Vec<Pose>>,
    placed: Vec<Placed>,
}

impl TeamScratch {
    /// Bytes held by the buffers.
    pub fn bytes(&self) -> usize {
        self.poses
            .iter()
            .map(|p| p.capacity() * std::mem::size_of::<Pose>())
            .sum::<usize>()
            + self.placed.capacity() * std::mem::size_of::<Placed>()
    }
}

impl TeamCost {
    /// The team cost of `sc` under its `centralised` section.
    pub fn new(sc: &Scenario, c: &Centralised) -> Self {
        let n = sc.robots.len();
        let mut offsets = Vec::with_capacity(n);
        let mut len = 0;
        let robots: Vec<LocalProblem> = (0..n)
            .map(|k| {
                let mut p = LocalProblem::from_scenario(sc, k);
                p.costs = match &c.replace_terms {
                    Some(terms) => terms.clone(),
                    None => p.costs.clone(),
                };
                p.costs
                    .retain(|t| !matches!(t, Term::RobotCollision { .. }));
                offsets.push(len);
                len += p.control_len();
                p
            })
            .collect();
        let scale = if c.pairs_divided_by_n && n > 0 {
            1.0 / n as Real
        } else {
            1.0
        };
        let footprints: Vec<Footprint> = sc.robots.iter().map(|r| r.footprint).collect();
        TeamCost {
            robots,
            offsets,
            len,
            pair_scale: c.collision_weight * scale,
            buffer: c.collision_buffer,
            bounds: footprints.iter().map(|f| f.bounding_radius()).collect(),
            footprints,
            horizon: sc.horizon,
        }
    }

    /// Joint length L = Σ_k T·m_k.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the team is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Team size N.
    pub fn robots(&self) -> usize {
        self.robots.len()
    }

    /// Horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Robot `k`'s slice of a joint vector.
    pub fn slice<'a>(&self, joint: &'a [Real], k: usize) -> &'a [Real] {
        let a = self.offsets[k];
        &joint[a..a + self.robots[k].control_len()]
    }

    /// A joint vector split into per-robot control trajectories.
    pub fn split(&self, joint: &[Real]) -> Vec<Vec<Real>> {
        (0..self.robots.len())
            .map(|k| self.slice(joint, k).to_vec())
            .collect()
    }

    /// The team cost of a joint control vector.
    pub fn cost(&self, joint: &[Real], scratch: &mut TeamScratch, counts: &mut WorkCounts) -> Real {
        let (own, pair) = self.parts(joint, scratch, counts);
        own + pair
    }

    /// `(Σ_k own cost, weighted pair term)` of a joint control vector.
    pub fn parts(
        &self,
        joint: &[Real],
        scratch: &mut TeamScratch,
        counts: &mut WorkCounts,
    ) -> (Real, Real) {
        let n = self.robots.len();
        let mut own = 0.0;
        for (k, p) in self.robots.iter().enumerate() {
            own += p.candidate_cost(self.slice(joint, k), &[], counts);
        }
        if n < 2 || self.pair_scale == 0.0 {
            return (own, 0.0);
        }
        scratch.poses.resize_with(n, Vec::new);
        for (k, p) in self.robots.iter().enumerate() {
            scratch.poses[k] = p.rollout_poses(self.slice(joint, k));
        }
        let mut sum = 0.0;
        let mut checks = 0u64;
        for t in 0..self.horizon {
            scratch.placed.clear();
            for k in 0..n {
                scratch
                    .placed
                    .push(self.footprints[k].place(&scratch.poses[k][t]));
            }
            for i in 0..n {
                let pi = &scratch.poses[i][t];
                let ci = scratch.placed[i].center();
                for j in i + 1..n {
                    let pj = &scratch.poses[j][t];
                    if (pi.z - pj.z).abs() >= SAME_FLOOR_EPS {
                        continue;
                    }
                    let cj = scratch.placed[j].center();
                    let (dx, dy) = (ci.0 - cj.0, ci.1 - cj.1);
                    let reach = self.bounds[i] + self.bounds[j] + self.buffer;
                    if dx * dx + dy * dy > reach * reach {
                        continue;
                    }
                    checks += 1;
                    sum += penalty_placed(&scratch.placed[i], &scratch.placed[j], self.buffer);
                }
            }
        }
        counts.pair_checks += checks;
        // every penalty is symmetric: the ordered-pair sum is twice the unordered one
        (own, self.pair_scale * 2.0 * sum)
    }
}

/// How far samples spread around their centre.
#[derive(Clone, Copy, Debug)]
pub enum Spread<'a> {
    /// One standard deviation for every entry.
    Scalar(Real),
    /// A standard deviation per entry (CEM).
    PerEntry(&'a [Real]),
}

/// One iteration's sampling distribution: sample `x_s = centre + spread ⊙ ε_s` with
/// `ε_s ~ N(0, I)` drawn from the streams of `step`, scored at `base + x_s` (or `x_s`).
#[derive(Clone, Copy, Debug)]
pub struct Draw<'a> {
    /// Stream tag (the planner's iteration number, unique over the whole run).
    pub step: u64,
    /// Centre of the samples (length L).
    pub center: &'a [Real],
    /// Spread.
    pub spread: Spread<'a>,
    /// Added to each sample before scoring (MPPI: the nominal U; D4orm: the nominal u).
    pub base: Option<&'a [Real]>,
}

/// What [`JointSampler::accumulate`] returns: `Σ_s w_s x_s` and, if asked, `Σ_s w_s x_s²`.
#[derive(Clone, Debug, Default)]
pub struct Sums {
    /// `Σ_s w_s x_s` per entry.
    pub first: Vec<f64>,
    /// `Σ_s w_s x_s²` per entry (empty unless requested).
    pub second: Vec<f64>,
}

/// Draws, scores and re-draws joint samples chunk by chunk on its own thread pool.
pub struct JointSampler {
    pool: rayon::ThreadPool,
    seed: u64,
    slot: usize,
    samples: usize,
    len: usize,
}

impl JointSampler {
    /// A sampler of `samples` joint samples of length `len` per iteration, on `threads`
    /// workers, drawing from the streams of robot slot `slot` (a value no robot uses).
    pub fn new(threads: usize, seed: u64, slot: usize, samples: usize, len: usize) -> Self {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("cannot start the baseline's worker threads");
        JointSampler {
            pool,
            seed,
            slot,
            samples,
            len,
        }
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Samples per iteration.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Number of chunks per iteration.
    pub fn chunks(&self) -> usize {
        self.samples.div_ceil(CHUNK)
    }

    /// Chunks whose partial sums are held at once by [`Self::accumulate`].
    pub fn group(&self) -> usize {
        2 * self.threads().max(1)
    }

    /// Bytes of the buffers the sampler allocates itself (an upper bound: the evaluation
    /// pass's per-worker sample buffers plus the accumulation pass's per-chunk sample
    /// buffers and partial sums; the two passes do not overlap in time).
    pub fn working_bytes(&self, second_moment: bool) -> usize {
        let real = std::mem::size_of::<Real>();
        let per_task = 2 * self.len * real;
        let partial =
            self.len * (real + std::mem::size_of::<f64>() * if second_moment { 2 } else { 1 });
        self.threads() * per_task + self.group() * partial
    }

    /// Draw sample `ε` of a chunk's stream into `x` as `centre + spread ⊙ ε`.
    #[inline]
    fn draw_into(rng: &mut rand::rngs::Xoshiro256PlusPlus, d: &Draw<'_>, x: &mut [Real]) {
        match d.spread {
            Spread::Scalar(s) => {
                for (xi, &c) in x.iter_mut().zip(d.center) {
                    let e: Real = StandardNormal.sample(rng);
                    *xi = s * e + c;
                }
            }
            Spread::PerEntry(s) => {
                for ((xi, &c), &si) in x.iter_mut().zip(d.center).zip(s) {
                    let e: Real = StandardNormal.sample(rng);
                    *xi = si * e + c;
                }
            }
        }
    }

    /// Draw and score every sample of `d`; writes the `S_c` team costs into `costs`.
    pub fn evaluate(&self, d: &Draw<'_>, team: &TeamCost, costs: &mut Vec<Real>) -> WorkCounts {
        costs.resize(self.samples, 0.0);
        let len = self.len;
        let (seed, slot) = (self.seed, self.slot);
        self.pool.install(|| {
            costs
                .par_chunks_mut(CHUNK)
                .enumerate()
                .map_init(
                    || (vec![0.0; len], vec![0.0; len], TeamScratch::default()),
                    |(x, eval, scratch), (chunk, out)| {
                        let mut rng = stream(seed, slot, d.step, chunk);
                        let mut counts = WorkCounts::default();
                        for c in out.iter_mut() {
                            Self::draw_into(&mut rng, d, x);
                            let y: &[Real] = match d.base {
                                Some(b) => {
                                    for ((e, &xi), &bi) in eval.iter_mut().zip(x.iter()).zip(b) {
                                        *e = bi + xi;
                                    }
                                    eval
                                }
                                None => x,
                            };
                            *c = team.cost(y, scratch, &mut counts);
                        }
                        counts
                    },
                )
                .reduce(WorkCounts::default, |mut a, b| {
                    a.add(&b);
                    a
                })
        })
    }

    /// Redraw the samples of `d` and return `Σ_s w_s x_s` (and `Σ_s w_s x_s²` when
    /// `second_moment`), skipping samples of zero weight and chunks without weight.
    pub fn accumulate(&self, d: &Draw<'_>, weights: &[Real], second_moment: bool) -> Sums {
        let len = self.len;
        let (seed, slot) = (self.seed, self.slot);
        let live: Vec<usize> = weights
            .chunks(CHUNK)
            .enumerate()
            .filter(|(_, w)| w.iter().any(|&x| x != 0.0))
            .map(|(c, _)| c)
            .collect();
        let mut total = Sums {
            first: vec![0.0; len],
            second: if second_moment {
                vec![0.0; len]
            } else {
                Vec::new()
            },
        };
        let group = self.group();
        let mut partials: Vec<(Vec<Real>, Sums)> = (0..group.min(live.len()))
            .map(|_| {
                (
                    vec![0.0; len],
                    Sums {
                        first: vec![0.0; len],
                        second: if second_moment {
                            vec![0.0; len]
                        } else {
                            Vec::new()
                        },
                    },
                )
            })
            .collect();
        self.pool.install(|| {
            for batch in live.chunks(group) {
                partials[..batch.len()]
                    .par_iter_mut()
                    .zip(batch.par_iter())
                    .for_each(|((x, part), &chunk)| {
                        part.first.iter_mut().for_each(|v| *v = 0.0);
                        part.second.iter_mut().for_each(|v| *v = 0.0);
                        let mut rng = stream(seed, slot, d.step, chunk);
                        let w = &weights[chunk * CHUNK..((chunk + 1) * CHUNK).min(weights.len())];
                        for &wi in w {
                            // always draw: the stream must advance past zero-weight samples
                            Self::draw_into(&mut rng, d, x);
                            if wi == 0.0 {
                                continue;
                            }
                            let wi = wi as f64;
                            for (s, &xi) in part.first.iter_mut().zip(x.iter()) {
                                *s += wi * xi as f64;
                            }
                            for (s, &xi) in part.second.iter_mut().zip(x.iter()) {
                                *s += wi * (xi as f64) * (xi as f64);
                            }
                        }
                    });
                // combine in chunk order: independent of the thread count and group size
                for (_, part) in &partials[..batch.len()] {
                    for (t, &p) in total.first.iter_mut().zip(&part.first) {
                        *t += p;
                    }
                    for (t, &p) in total.second.iter_mut().zip(&part.second) {
                        *t += p;
                    }
                }
            }
        });
        total
    }
}

/// State shared by every centralised baseline: the team cost, the sampler, the cost and
/// weight buffers of one iteration, and what the planner reports.
pub struct Core {
    /// The team cost.
    pub team: TeamCost,
    /// The streaming joint sampler.
    pub sampler: JointSampler,
    /// Costs of the current iteration's samples (S_c).
    pub costs: Vec<Real>,
    /// Transformed costs (z-scores) of the current iteration (S_c).
    pub scores: Vec<Real>,
    /// Weights of the current iteration's samples (S_c).
    pub weights: Vec<Real>,
    /// Work done so far.
    pub counts: WorkCounts,
    /// Per iteration: the team's best sample cost and the weights' ESS, repeated in every
    /// robot's entry.
    pub stats: Vec<Vec<RobotStepStats>>,
    /// Backend name.
    pub backend: &'static str,
}

impl Core {
    /// The core of a baseline on `sc`'s centralised section, with the backend's thread
    /// count, drawing from robot slot `slot` of `seed`'s streams.
    pub fn new(
        sc: &Scenario,
        c: &Centralised,
        backend: &dyn Backend,
        seed: u64,
        slot: usize,
    ) -> Self {
        let team = TeamCost::new(sc, c);
        let sampler =
            JointSampler::new(backend.threads(), seed, slot, c.samples_central, team.len());
        Core {
            team,
            sampler,
            costs: Vec::with_capacity(c.samples_central),
            scores: Vec::with_capacity(c.samples_central),
            weights: vec![0.0; c.samples_central],
            counts: WorkCounts::default(),
            stats: Vec::new(),
            backend: backend.name(),
        }
    }

    /// Record one iteration's statistics.
    pub fn record(&mut self, ess: Real) {
        let s = RobotStepStats {
            best_cost: best(&self.costs),
            ess,
        };
        self.stats.push(vec![s; self.team.robots()]);
    }

    /// Score every sample of `d` into `self.costs`.
    pub fn evaluate(&mut self, d: &Draw<'_>) {
        let c = self.sampler.evaluate(d, &self.team, &mut self.costs);
        self.counts.add(&c);
    }

    /// Peak bytes of the planner's own buffers during an iteration: `vectors` joint-length
    /// `f32` vectors of the planner, the S_c cost/score/weight buffers, the accumulation
    /// total and partial sums, and each worker's sample, evaluation and rollout buffers.
    /// The statistics log (a few bytes per iteration and robot) is not counted.
    pub fn peak_memory_bytes(&self, vectors: usize, second_moment: bool) -> u64 {
        let l = self.team.len();
        let n = self.team.robots();
        let t = self.team.horizon();
        let s = self.sampler.samples();
        let real = std::mem::size_of::<Real>();
        let own = vectors * l * real;
        let per_sample = 3 * s * real + self.sampler.chunks() * std::mem::size_of::<usize>();
        let total = l * std::mem::size_of::<f64>() * if second_moment { 2 } else { 1 };
        // rollout_poses: the pose trajectories kept plus one transient state trajectory
        let rollout = n * t * std::mem::size_of::<Pose>()
            + t * std::mem::size_of::<crate::dynamics::State>()
            + n * std::mem::size_of::<Placed>();
        let workers = self.sampler.threads() * rollout;
        (own + per_sample + total + self.sampler.working_bytes(second_moment) + workers) as u64
    }
}

/// Mean and population standard deviation of the finite entries (f64), with the
/// reference's floor: a standard deviation below 1e-4 becomes 1.
pub fn mean_std(costs: &[Real]) -> (f64, f64) {
    let (mut n, mut s) = (0usize, 0.0f64);
    for &c in costs.iter().filter(|c| c.is_finite()) {
        n += 1;
        s += c as f64;
    }
    if n == 0 {
        return (0.0, 1.0);
    }
    let mean = s / n as f64;
    let var = costs
        .iter()
        .filter(|c| c.is_finite())
        .map(|&c| (c as f64 - mean).powi(2))
        .sum::<f64>()
        / n as f64;
    let std = var.sqrt();
    (mean, if std < 1e-4 { 1.0 } else { std })
}

/// Lowest finite cost (infinity when none).
pub fn best(costs: &[Real]) -> Real {
    costs
        .iter()
        .copied()
        .filter(|c| c.is_finite())
        .fold(Real::INFINITY, Real::min)
}

#[cfg(test)]
// Golden values are quoted digit for digit from SPEC §12.2.
#[allow(clippy::excessive_precision)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::world::{build, families};

    /// The SPEC §12.2 test control `u[k, t, d] = 1.5·sin(0.05·t + 0.7·k + 1.3·d)` in f32.
    fn test_control(team: &TeamCost, sc: &Scenario) -> Vec<Real> {
        let mut y = Vec::with_capacity(team.len());
        for (k, r) in sc.robots.iter().enumerate() {
            let m = r.dynamics.control_dim();
            for t in 0..sc.horizon {
                for d in 0..m {
                    let a = 0.05f32 * t as f32 + 0.7f32 * k as f32 + 1.3f32 * d as f32;
                    y.push(1.5f32 * a.sin());
                }
            }
        }
        y
    }

    fn check(world: crate::world::WorldFile, zeros: f64, test: f64) {
        let name = world.name.clone();
        let sc = build(world, Path::new("test.ron"), 42).unwrap();
        let team = TeamCost::new(&sc, sc.centralised.as_ref().unwrap());
        let mut scratch = TeamScratch::default();
        let mut counts = WorkCounts::default();
        let z = team.cost(&vec![0.0; team.len()], &mut scratch, &mut counts) as f64;
        let u = test_control(&team, &sc);
        let t = team.cost(&u, &mut scratch, &mut counts) as f64;
        // SPEC §12.2 lists rewards (−cost)
        for (what, got, want) in [("zeros", z, -zeros), ("test", t, -test)] {
            let rel = (got - want).abs() / want.abs();
            eprintln!(
                "{name} {what}: reward {:.6} (reference {:.6}, rel {rel:.1e})",
                -got, -want
            );
            // float32 sums in another order than JAX's: 2.6e-6 relative at worst measured
            assert!(
                rel < 5e-6,
                "{name} {what}: cost {got}, reference {want} (rel {rel:e})"
            );
        }
        assert_eq!(counts.rollouts, 2 * sc.robots.len() as u64);
    }

    #[test]
    fn circ_swap_team_cost_matches_reference() {
        check(families::circ_swap(2), -215051.09, -449670.78);
        check(families::circ_swap(4), -438025.5, -1131853.0);
    }

    #[test]
    fn rect_swap_team_cost_matches_reference() {
        check(families::rect_swap(2), -4085.8499, -16098.110);
        check(families::rect_swap(4), -8171.6997, -35785.25);
    }

    #[test]
    fn multi_floor_team_cost_matches_reference() {
        check(families::multi_floor(2), -2.24995089, -6.63780737);
        check(families::multi_floor(4), -8.06463337, -12.61365986);
    }

    #[test]
    fn circle_pair_term_uses_the_buffer_on_each_radius() {
        // SPEC §12.3: robots at (0,0), (3,0), (10,0), r = 1.5, buffer 0.25 on each radius
        // → ordered-pair penalty 2·(3.5² − 9) = 6.5 at the step where they sit there.
        let mut w = families::circ_swap(3);
        w.horizon = 1;
        for (r, x) in w.robots.iter_mut().zip([0.0, 3.0, 10.0]) {
            r.start = vec![x, 0.0, 0.0, 0.0];
            r.goal = Some(vec![x, 0.0]);
            r.costs.retain(|t| matches!(t, Term::RobotCollision { .. }));
        }
        let c = w.centralised.as_mut().unwrap();
        c.collision_weight = 1.0;
        let sc = build(w, Path::new("t.ron"), 0).unwrap();
        let team = TeamCost::new(&sc, sc.centralised.as_ref().unwrap());
        let (own, pair) = team.parts(
            &vec![0.0; team.len()],
            &mut TeamScratch::default(),
            &mut WorkCounts::default(),
        );
        assert_eq!(own, 0.0);
        assert!((pair - 6.5).abs() < 1e-4, "{pair}");
    }

    #[test]
    fn mean_std_floors_tiny_spread() {
        assert_eq!(mean_std(&[2.0, 2.0, 2.0]), (2.0, 1.0));
        let (m, s) = mean_std(&[1.0, 3.0, Real::INFINITY]);
        assert_eq!((m, s), (2.0, 1.0));
        let (m, s) = mean_std(&[0.0, 4.0]);
        assert_eq!((m, s), (2.0, 2.0));
    }
}
