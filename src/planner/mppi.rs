//! Model-predictive path integral (SPEC §3.3): nominal joint controls `U = 0`, **M**
//! iterations; each draws perturbations `E = σ_mppi·N(0, I)`, scores `U + E`, weights by
//! `softmax(−(c − min c)/(std(c)·λ_mppi))` (population std, floored: < 1e-4 → 1) and adds
//! `Σ w E` to `U`. The perturbations are streamed (see [`super::joint`]).

use super::Planner;
use super::joint::{Core, Draw, Spread, mean_std};
use crate::backend::Backend;
use crate::diffusion::softmax_weights;
use crate::math::Real;
use crate::world::{Centralised, Scenario};

/// Robot slot of MPPI's random streams (no robot uses it).
pub const STREAM_SLOT: usize = usize::MAX - 3;

/// The MPPI planner.
pub struct Mppi {
    core: Core,
    iterations: usize,
    sigma: Real,
    temperature: Real,
    u: Vec<Real>,
    zeros: Vec<Real>,
    step: usize,
}

impl Mppi {
    /// MPPI on `sc`'s centralised section, seeded with `seed`, on the backend's threads.
    pub fn new(sc: &Scenario, c: &Centralised, backend: &dyn Backend, seed: u64) -> Self {
        let core = Core::new(sc, c, backend, seed, STREAM_SLOT);
        let len = core.team.len();
        Mppi {
            core,
            iterations: sc.diffusion.steps,
            sigma: c.sigma_mppi,
            temperature: c.mppi_temperature,
            u: vec![0.0; len],
            zeros: vec![0.0; len],
            step: 0,
        }
    }

    /// Peak bytes of the planner's own buffers (see [`super::joint::Core::peak_memory_bytes`]).
    pub fn peak_memory_bytes(&self) -> u64 {
        // U and the zero centre, plus an evaluation buffer per worker (counted by the sampler)
        self.core.peak_memory_bytes(2, false)
    }
}

impl Planner for Mppi {
    fn name(&self) -> &'static str {
        "mppi"
    }

    fn iterations(&self) -> usize {
        self.iterations
    }

    fn step(&mut self) {
        let d = Draw {
            step: self.step as u64,
            center: &self.zeros,
            spread: Spread::Scalar(self.sigma),
            base: Some(&self.u),
        };
        self.core.evaluate(&d);
        let (_, std) = mean_std(&self.core.costs);
        // softmax_weights shifts by the lowest cost: exactly −(c − min c)/(std·λ)
        let ess = softmax_weights(
            &self.core.costs,
            std as Real * self.temperature,
            &mut self.core.weights,
        );
        let sums = self.core.sampler.accumulate(&d, &self.core.weights, false);
        for (u, &e) in self.u.iter_mut().zip(&sums.first) {
            *u += e as Real;
        }
        self.core.record(ess);
        self.step += 1;
    }

    fn controls(&self) -> Vec<Vec<Real>> {
        self.core.team.split(&self.u)
    }

    // One entry per iteration; every robot's entry holds the team's best sample cost.
    core_accessors!();
}
