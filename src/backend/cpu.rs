//! The CPU backend: rayon over (robot × chunk of samples), flat f32 candidate buffers
//! reused across steps, fused rollout + cost, deterministic reductions.

use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use super::{Backend, CHUNK, RobotJob, RobotStepStats, StepOutcome, stream};
use crate::diffusion::{StepParams, softmax_weights, update};
use crate::math::Real;
use crate::problem::WorkCounts;

/// Parallel CPU denoiser.
pub struct CpuBackend {
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// A backend with `threads` workers (0: one per core).
    pub fn new(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        Ok(CpuBackend { pool })
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn denoise_step(&self, jobs: &mut [RobotJob<'_>], p: &StepParams) -> StepOutcome {
        self.pool.install(|| {
            let results: Vec<(WorkCounts, RobotStepStats)> = jobs
                .par_iter_mut()
                .map(|job| denoise_robot(job, p))
                .collect();
            let mut out = StepOutcome::default();
            for (c, s) in results {
                out.counts.add(&c);
                out.robots.push(s);
            }
            out
        })
    }
}

/// One robot's reverse step (SPEC §2.2 step 3), candidates in parallel chunks.
fn denoise_robot(job: &mut RobotJob<'_>, p: &StepParams) -> (WorkCounts, RobotStepStats) {
    let prob = job.problem;
    let len = prob.control_len();
    let s = prob.samples;
    let sc = &mut *job.scratch;
    sc.candidates.resize(s * len, 0.0);
    sc.costs.resize(s, 0.0);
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
    let (seed, robot, step) = (job.seed, prob.index, p.step as u64);
    let counts = sc
        .candidates
        .par_chunks_mut(CHUNK * len)
        .zip(sc.costs.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(chunk, (cands, costs))| {
            let mut rng = stream(seed, robot, step, chunk);
            let mut counts = WorkCounts::default();
            for (cand, cost) in cands.chunks_exact_mut(len).zip(costs.iter_mut()) {
                for (x, &m) in cand.iter_mut().zip(center.iter()) {
                    let e: Real = StandardNormal.sample(&mut rng);
                    *x = p.sigma * e + m;
                }
                *cost = prob.candidate_cost(cand, neighbours, &mut counts);
            }
            counts
        })
        .reduce(WorkCounts::default, |mut a, b| {
            a.add(&b);
            a
        });
    let ess = softmax_weights(&sc.costs, prob.temperature, &mut sc.weights);
    let best_cost = sc.costs.iter().copied().fold(Real::INFINITY, Real::min);
    // weighted mean in a fixed order (deterministic), skipping underflowed weights
    let mean = &mut sc.mean;
    mean.iter_mut().for_each(|m| *m = 0.0);
    for (cand, &w) in sc.candidates.chunks_exact(len).zip(sc.weights.iter()) {
        if w == 0.0 {
            continue;
        }
        for (m, &x) in mean.iter_mut().zip(cand) {
            *m += w * x;
        }
    }
    update(job.controls, mean, p);
    (counts, RobotStepStats { best_cost, ess })
}
