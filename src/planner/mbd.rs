//! Centralised Model-Based Diffusion (SPEC §3.1): one joint iterate `Y` of the whole team,
//! initialised at zero, M − 1 reverse steps, each sampling `Ŷ = σ_i·ε + Y/√ᾱ_i` jointly
//! for all robots (S_c samples, streamed: see [`super::joint`]), weighting by
//! `softmax(z-score(reward)/λ)` and applying DMBD's update to the whole `N × T × m` array.

use super::Planner;
use super::joint::{Core, Draw, Spread, mean_std};
use crate::backend::Backend;
use crate::diffusion::{Schedule, StepParams, softmax_weights, update};
use crate::math::Real;
use crate::world::{Centralised, Scenario};

/// Robot slot of MBD's random streams (no robot uses it).
pub const STREAM_SLOT: usize = usize::MAX - 1;

/// One MBD reverse step at `p` on `iterate` (MBD's `Y`, D4orm's deformation `D`): sample
/// `x = σ_i·ε + iterate/√ᾱ_i`, score at `base + x`, weight by the softmax of the
/// (population-std, floored) z-scored reward over `lambda`, update `iterate` with the
/// weighted mean of the `x`. `tag` names the random streams. Returns the ESS.
pub(crate) fn denoise(
    core: &mut Core,
    p: &StepParams,
    iterate: &mut [Real],
    center: &mut Vec<Real>,
    base: Option<&[Real]>,
    tag: u64,
    lambda: Real,
) -> Real {
    let sab = p.alpha_bar.sqrt();
    center.clear();
    center.extend(iterate.iter().map(|y| y / sab));
    let d = Draw {
        step: tag,
        center,
        spread: Spread::Scalar(p.sigma),
        base,
    };
    core.evaluate(&d);
    let (mean, std) = mean_std(&core.costs);
    // reward z-score ρ' = (ρ − mean ρ)/std = −(c − mean c)/std: pass the cost z-score as the
    // softmax "cost", so the weights are softmax(ρ'/λ)
    core.scores.clear();
    core.scores.extend(
        core.costs
            .iter()
            .map(|&c| ((c as f64 - mean) / std) as Real),
    );
    let ess = softmax_weights(&core.scores, lambda, &mut core.weights);
    let sums = core.sampler.accumulate(&d, &core.weights, false);
    let mean: Vec<Real> = sums.first.iter().map(|&v| v as Real).collect();
    update(iterate, &mean, p);
    ess
}

/// The centralised MBD planner.
pub struct Mbd {
    core: Core,
    schedule: Schedule,
    temperature: Real,
    y: Vec<Real>,
    center: Vec<Real>,
    step: usize,
}

impl Mbd {
    /// MBD on `sc`'s centralised section, seeded with `seed`, on the backend's thread count.
    pub fn new(sc: &Scenario, c: &Centralised, backend: &dyn Backend, seed: u64) -> Self {
        let core = Core::new(sc, c, backend, seed, STREAM_SLOT);
        let len = core.team.len();
        Mbd {
            core,
            schedule: Schedule::new(sc.diffusion.steps, sc.diffusion.beta0, sc.diffusion.beta_t),
            temperature: c.temperature,
            y: vec![0.0; len],
            center: Vec::with_capacity(len),
            step: 0,
        }
    }

    /// Peak bytes of the planner's own buffers (see [`Core::peak_memory_bytes`]).
    pub fn peak_memory_bytes(&self) -> u64 {
        // Y, the sampling centre and the weighted mean
        self.core.peak_memory_bytes(3, false)
    }
}

impl Planner for Mbd {
    fn name(&self) -> &'static str {
        "mbd"
    }

    fn iterations(&self) -> usize {
        self.schedule.reverse_steps()
    }

    fn step(&mut self) {
        let p = self.schedule.step(self.step);
        let ess = denoise(
            &mut self.core,
            &p,
            &mut self.y,
            &mut self.center,
            None,
            self.step as u64,
            self.temperature,
        );
        self.core.record(ess);
        self.step += 1;
    }

    fn controls(&self) -> Vec<Vec<Real>> {
        self.core.team.split(&self.y)
    }

    // One entry per iteration; every robot's entry holds the team's best sample cost.
    core_accessors!();
}
