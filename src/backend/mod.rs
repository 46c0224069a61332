//! Backends evaluate and denoise batches of candidates for all robots at once.
//!
//! The planner hands a backend one [`RobotJob`] per robot (its private problem, its
//! current controls, the neighbours prepared from the broadcast, its scratch buffers) and
//! the step parameters; the backend samples, scores, weights, averages and updates each
//! robot's controls in place. [`cpu::CpuBackend`] is the reference implementation.

pub mod cpu;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::cost::Neighbour;
use crate::diffusion::StepParams;
use crate::math::Real;
use crate::problem::{LocalProblem, WorkCounts};

/// Reusable per-robot buffers (allocated once, reused every step).
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    /// Candidate controls, `S × T × m`, row-major per candidate.
    pub candidates: Vec<Real>,
    /// Candidate costs, `S`.
    pub costs: Vec<Real>,
    /// Softmax weights, `S`.
    pub weights: Vec<Real>,
    /// Weighted mean, `T × m`.
    pub mean: Vec<Real>,
}

/// One robot's share of a denoising step.
pub struct RobotJob<'a> {
    /// The robot's private problem.
    pub problem: &'a LocalProblem,
    /// Its current iterate `Y_k` (`T × m`), updated in place.
    pub controls: &'a mut [Real],
    /// The other robots as seen through the broadcast.
    pub neighbours: &'a [Neighbour],
    /// Its scratch buffers.
    pub scratch: &'a mut Scratch,
    /// Planner seed.
    pub seed: u64,
}

/// Per-robot statistics of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotStepStats {
    /// Lowest candidate cost.
    pub best_cost: Real,
    /// Effective sample size of the weights.
    pub ess: Real,
}

/// What a backend reports for one step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// Work done.
    pub counts: WorkCounts,
    /// Per-robot statistics, in job order.
    pub robots: Vec<RobotStepStats>,
}

/// A place where local denoisers run.
pub trait Backend: Send + Sync {
    /// Name for reports (`cpu`, `gpu`).
    fn name(&self) -> &'static str;
    /// Worker threads used.
    fn threads(&self) -> usize;
    /// One reverse step for every robot: sample around `Y_k/√ᾱ_i`, score, weight by
    /// `softmax(−cost/λ_k)`, average, update `Y_k` in place.
    fn denoise_step(&self, jobs: &mut [RobotJob<'_>], params: &StepParams) -> StepOutcome;
}

/// Samples per random stream: candidates are drawn in fixed-size chunks, each from its own
/// stream, so the result does not depend on how chunks are spread over threads.
pub const CHUNK: usize = 64;

/// Stream tag of the initial-noise draw.
pub const INIT_STEP: u64 = u64::MAX;

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of (seed, robot, step, chunk).
pub fn stream(seed: u64, robot: usize, step: u64, chunk: usize) -> Xoshiro256PlusPlus {
    let h = splitmix(splitmix(splitmix(splitmix(seed) ^ robot as u64) ^ step) ^ chunk as u64);
    Xoshiro256PlusPlus::seed_from_u64(h)
}

/// Initial iterate `Y_k ~ N(0, I)` of robot `robot` (DMBD starts from noise).
pub fn initial_controls(seed: u64, robot: usize, len: usize) -> Vec<Real> {
    use rand_distr::Distribution;
    let mut rng = stream(seed, robot, INIT_STEP, 0);
    (0..len)
        .map(|_| rand_distr::StandardNormal.sample(&mut rng))
        .collect()
}
