//! The CPU backend: rayon over (robot × chunk of samples), flat f32 candidate buffers
//! reused across steps, fused rollout + cost, deterministic reductions.

use rayon::prelude::*;

use super::lanes::{L, lane_costs, lane_costs_bounded};
use std::time::Instant;

use super::lane_rng::{LaneRng, fill_group};
use super::{
    Backend, CHUNK, Profile, RobotJob, RobotStepStats, StepOutcome, fill_normals, stream,
    stream_key,
};
use crate::diffusion::{StepParams, softmax_weights, update};
use crate::math::Real;
use crate::problem::WorkCounts;
use crate::settings::{Temperature, ess_at, temperature_for_ess};

/// A candidate whose cost exceeds the best by more than this many temperatures has a
/// softmax weight `exp(−120)`, which is exactly 0 in f32 (the smallest positive f32 is
/// `exp(−103.3)`); 120 rather than 104 leaves room for rounding in `(c − best)/λ`.
pub const EXIT_MARGIN: Real = 120.0;

/// Which candidate kernel the CPU backend runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel {
    /// [`super::lanes`]: `L` candidates at a time in structure-of-arrays lanes (default).
    #[default]
    Lanes,
    /// The straightforward per-candidate path, [`crate::problem::LocalProblem::candidate_cost`]:
    /// the reference the lane kernel is tested against.
    Reference,
}

/// Parallel CPU denoiser.
pub struct CpuBackend {
    pool: rayon::ThreadPool,
    kernel: Kernel,
}

impl CpuBackend {
    /// A backend with `threads` workers (0: one per core) and the default kernel.
    pub fn new(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        Self::with_kernel(threads, Kernel::default())
    }

    /// A backend with `threads` workers (0: one per core) running `kernel`.
    pub fn with_kernel(
        threads: usize,
        kernel: Kernel,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        Ok(CpuBackend { pool, kernel })
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        match self.kernel {
            Kernel::Lanes => "cpu",
            Kernel::Reference => "cpu-reference",
        }
    }

    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn denoise_step(&self, jobs: &mut [RobotJob<'_>], p: &StepParams) -> StepOutcome {
        let kernel = self.kernel;
        self.pool.install(|| {
            let results: Vec<(WorkCounts, RobotStepStats, Profile)> = jobs
                .par_iter_mut()
                .map(|job| denoise_robot(job, p, kernel))
                .collect();
            let mut out = StepOutcome::default();
            for (c, s, p) in results {
                out.counts.add(&c);
                out.robots.push(s);
                out.profile.add(&p);
            }
            out
        })
    }
}

// the lane layout treats a chunk as whole lane groups: the candidate buffer is one block
// of `len·L` values per group, groups in candidate order
const _: () = assert!(CHUNK.is_multiple_of(L));

/// One robot's reverse step (SPEC §2.2 step 3), candidates in parallel chunks. Both
/// kernels draw the same normals ([`fill_group`]: one lane generator per candidate of a
/// group of [`L`], one [`LaneRng`] per chunk); they differ only in buffer layout and
/// evaluation.
fn denoise_robot(
    job: &mut RobotJob<'_>,
    p: &StepParams,
    kernel: Kernel,
) -> (WorkCounts, RobotStepStats, Profile) {
    let prob = job.problem;
    let len = prob.control_len();
    let s = prob.samples;
    let chunks = s.div_ceil(CHUNK);
    let sc = &mut *job.scratch;
    sc.candidates.resize(chunks * CHUNK * len, 0.0);
    sc.costs.resize(chunks * CHUNK, 0.0);
    sc.weights.resize(s, 0.0);
    sc.mean.resize(len, 0.0);
    let inv_sab = 1.0 / p.alpha_bar.sqrt();
    // the sampling mean Y/√ᾱ_i, computed once
    sc.mean
        .iter_mut()
        .zip(job.controls.iter())
        .for_each(|(m, y)| *m = y * inv_sab);
    let center = &sc.mean;
    let neighbours = job.neighbours;
    let clip = prob.candidate_clip(p.sigma);
    // an adapted temperature is known only once every cost is: no early exit then (a cap
    // above the last step's λ would not prune either: the ESS-5 temperatures keep most
    // candidates within EXIT_MARGIN·λ of the best)
    let adaptive = !matches!(prob.settings.temperature, Temperature::Fixed);
    let (seed, robot, step) = (job.seed, prob.index, p.step as u64);
    let (counts, mut profile) = sc
        .candidates
        .par_chunks_mut(CHUNK * len)
        .zip(sc.costs.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(chunk, (cands, costs))| {
            let mut rng = LaneRng::new(stream_key(seed, robot, step, chunk));
            let mut counts = WorkCounts::default();
            let mut prof = Profile::default();
            let live = (s - chunk * CHUNK).min(CHUNK);
            let groups = live.div_ceil(L);
            match kernel {
                Kernel::Reference => {
                    // the lane kernel's candidates, one group at a time, de-interleaved
                    let mut group = vec![0.0; len * L];
                    for (g, (cands, costs)) in cands
                        .chunks_mut(len * L)
                        .zip(costs.chunks_mut(L))
                        .enumerate()
                        .take(groups)
                    {
                        let t0 = Instant::now();
                        let real = (live - g * L).min(L);
                        fill_group(&mut rng, center, p.sigma, real, clip, &mut group);
                        for (r, cand) in cands.chunks_exact_mut(len).enumerate().take(real) {
                            for (j, x) in cand.iter_mut().enumerate() {
                                *x = group[j * L + r];
                            }
                        }
                        let t1 = Instant::now();
                        prof.sampling_s += (t1 - t0).as_secs_f64();
                        for (cand, cost) in cands.chunks_exact(len).zip(costs.iter_mut()).take(real)
                        {
                            *cost = prob.candidate_cost(cand, neighbours, &mut counts);
                        }
                        prof.rollout_cost_s += t1.elapsed().as_secs_f64();
                    }
                }
                Kernel::Lanes => {
                    let t0 = Instant::now();
                    for (g, group) in cands.chunks_exact_mut(len * L).enumerate() {
                        if g < groups {
                            let real = (live - g * L).min(L);
                            fill_group(&mut rng, center, p.sigma, real, clip, group);
                            counts.flops += L as u64 * super::flops::noise(len);
                        } else {
                            for (j, &m) in center.iter().enumerate() {
                                group[j * L..(j + 1) * L].fill(m);
                            }
                        }
                    }
                    let t1 = Instant::now();
                    prof.sampling_s += (t1 - t0).as_secs_f64();
                    // exact early exit: a candidate whose running cost exceeds the best
                    // full cost of this chunk by EXIT_MARGIN·λ gets softmax weight exactly 0
                    let mut best = Real::INFINITY;
                    for (g, (group, cost)) in cands
                        .chunks_exact(len * L)
                        .zip(costs.chunks_exact_mut(L))
                        .enumerate()
                    {
                        if g >= groups {
                            break;
                        }
                        let mut c = WorkCounts::default();
                        let bound = if adaptive {
                            Real::INFINITY
                        } else {
                            best + EXIT_MARGIN * prob.temperature
                        };
                        cost.copy_from_slice(&lane_costs_bounded(
                            prob, group, neighbours, bound, &mut c,
                        ));
                        // padded lanes are not real candidates
                        let real = (live - g * L).min(L);
                        best = cost[..real].iter().copied().fold(best, Real::min);
                        c.rollouts = real as u64;
                        c.rollout_steps = c.rollout_steps / L as u64 * real as u64;
                        counts.add(&c);
                    }
                    prof.rollout_cost_s += t1.elapsed().as_secs_f64();
                }
            }
            (counts, prof)
        })
        .reduce(
            || (WorkCounts::default(), Profile::default()),
            |mut a, b| {
                a.0.add(&b.0);
                a.1.add(&b.1);
                a
            },
        );
    let t_reduce = Instant::now();
    let costs = &sc.costs[..s];
    let temperature = step_temperature(
        &prob.settings.temperature,
        costs,
        prob.temperature,
        &mut sc.sort,
    );
    let ess = softmax_weights(costs, temperature, &mut sc.weights);
    let best_cost = costs.iter().copied().fold(Real::INFINITY, Real::min);
    // weighted mean in a fixed order (deterministic), skipping underflowed weights
    let mean = &mut sc.mean;
    mean.iter_mut().for_each(|m| *m = 0.0);
    match kernel {
        Kernel::Reference => {
            for (i, &w) in sc.weights.iter().enumerate() {
                if w == 0.0 {
                    continue;
                }
                let cand = &sc.candidates[i * len..(i + 1) * len];
                for (m, &x) in mean.iter_mut().zip(cand) {
                    *m += w * x;
                }
            }
        }
        Kernel::Lanes => lane_weighted_mean(&sc.candidates, &sc.weights, mean, &mut sc.lane_mean),
    }
    update(job.controls, mean, p);
    profile.reduction_s += t_reduce.elapsed().as_secs_f64();
    (counts, RobotStepStats { best_cost, ess }, profile)
}

/// The softmax temperature of one robot's step: the world's λ_k, or the λ whose weights
/// over `costs` reach the settings' target effective sample size.
pub fn step_temperature(
    rule: &Temperature,
    costs: &[Real],
    world: Real,
    scratch: &mut Vec<Real>,
) -> Real {
    match *rule {
        Temperature::Fixed => world,
        Temperature::TargetEss { ess, floor } => {
            if floor {
                // the world's λ is the lower bound: keep it when it is soft enough already
                let best = costs.iter().copied().fold(Real::INFINITY, Real::min);
                if ess_at(costs, best, world) >= ess {
                    return world;
                }
            }
            let lam = temperature_for_ess(costs, ess, world, scratch);
            if floor { lam.max(world) } else { lam }
        }
    }
}

/// Groups with at most this many non-zero weights are summed candidate by candidate.
const SPARSE_GROUP: usize = 3;

/// Σ_i w_i·x_i over the lane-layout candidates (one block of `len·L` per group, in
/// candidate order) into `mean` (zeroed by the caller). A group whose weights all
/// underflowed is skipped; one with a few non-zero weights adds those candidates straight
/// into `mean` (strided reads, one per control); denser groups accumulate per lane in
/// `acc` with contiguous reads, and the lanes are added to `mean` at the end in lane order.
/// The order depends only on the weights, so the result is deterministic.
fn lane_weighted_mean(
    candidates: &[Real],
    weights: &[Real],
    mean: &mut [Real],
    acc: &mut Vec<Real>,
) {
    let len = mean.len();
    acc.clear();
    acc.resize(len * L, 0.0);
    let mut dense = false;
    for (group, w) in candidates.chunks_exact(len * L).zip(weights.chunks(L)) {
        let live = w.iter().filter(|&&x| x != 0.0).count();
        if live == 0 {
            continue;
        }
        if live <= SPARSE_GROUP {
            for (l, &wl) in w.iter().enumerate() {
                if wl != 0.0 {
                    for (j, m) in mean.iter_mut().enumerate() {
                        *m += wl * group[j * L + l];
                    }
                }
            }
        } else {
            dense = true;
            let mut wl = [0.0; L];
            wl[..w.len()].copy_from_slice(w);
            for (a, c) in acc.chunks_exact_mut(L).zip(group.chunks_exact(L)) {
                for l in 0..L {
                    a[l] += wl[l] * c[l];
                }
            }
        }
    }
    if dense {
        for (m, a) in mean.iter_mut().zip(acc.chunks_exact(L)) {
            *m += a.iter().sum::<Real>();
        }
    }
}

/// Peak throughput of the lane kernel in candidate dynamics steps per second: every robot
/// of `scenario` evaluates random candidates with no other robots around, on `threads`
/// workers (0: one per core), for about `seconds`.
pub fn kernel_peak(scenario: &crate::world::Scenario, threads: usize, seconds: f64) -> f64 {
    use crate::problem::LocalProblem;
    let problems: Vec<LocalProblem> = (0..scenario.robots.len())
        .map(|k| LocalProblem::from_scenario(scenario, k))
        .collect();
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(threads).build() else {
        return 0.0;
    };
    let workers = pool.current_num_threads();
    let start = std::time::Instant::now();
    let steps: u64 = pool.install(|| {
        (0..workers)
            .into_par_iter()
            .map(|w| {
                let mut rng = stream(0x5EED, w, 0, 0);
                let mut done = 0u64;
                let mut k = 0;
                let mut buf = Vec::new();
                let empty = crate::cost::Neighbours::default();
                while start.elapsed().as_secs_f64() < seconds {
                    let p = &problems[k % problems.len()];
                    k += 1;
                    buf.resize(p.control_len() * L, 0.0);
                    fill_normals(&mut rng, &mut buf);
                    let mut c = WorkCounts::default();
                    std::hint::black_box(lane_costs(p, &buf, &empty, &mut c));
                    done += c.rollout_steps;
                }
                done
            })
            .sum()
    });
    steps as f64 / start.elapsed().as_secs_f64()
}
