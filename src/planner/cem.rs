//! The cross-entropy method (SPEC §3.2): elementwise Gaussian `N(μ, σ²)` over the joint
//! controls, `μ = 0`, `σ = 1`, M − 1 iterations; each keeps the top `floor(elite_frac·S_c)`
//! samples by reward and replaces `μ` by their mean and `σ` by `max(their population std,
//! 1e-5)`. Only the elite samples are redrawn for the statistics (see [`super::joint`]).

use super::Planner;
use super::joint::{Core, Draw, Spread};
use crate::backend::Backend;
use crate::math::Real;
use crate::world::{Centralised, Scenario, elite_count};

/// Robot slot of CEM's random streams (no robot uses it).
pub const STREAM_SLOT: usize = usize::MAX - 2;

/// Floor of the elite standard deviation.
pub const MIN_STD: Real = 1e-5;

/// The CEM planner.
pub struct Cem {
    core: Core,
    iterations: usize,
    elites: usize,
    mu: Vec<Real>,
    sigma: Vec<Real>,
    order: Vec<usize>,
    step: usize,
}

impl Cem {
    /// CEM on `sc`'s centralised section, seeded with `seed`, on the backend's thread count.
    pub fn new(sc: &Scenario, c: &Centralised, backend: &dyn Backend, seed: u64) -> Self {
        let core = Core::new(sc, c, backend, seed, STREAM_SLOT);
        let len = core.team.len();
        Cem {
            core,
            iterations: sc.diffusion.steps - 1,
            elites: elite_count(c).clamp(1, c.samples_central),
            mu: vec![0.0; len],
            sigma: vec![1.0; len],
            order: Vec::with_capacity(c.samples_central),
            step: 0,
        }
    }

    /// Number of elites per iteration.
    pub fn elites(&self) -> usize {
        self.elites
    }

    /// Peak bytes of the planner's own buffers (see [`super::joint::Core::peak_memory_bytes`]).
    pub fn peak_memory_bytes(&self) -> u64 {
        // μ, σ, plus the sort order
        self.core.peak_memory_bytes(2, true)
            + (self.order.capacity() * std::mem::size_of::<usize>()) as u64
    }
}

impl Planner for Cem {
    fn name(&self) -> &'static str {
        "cem"
    }

    fn iterations(&self) -> usize {
        self.iterations
    }

    fn step(&mut self) {
        let d = Draw {
            step: self.step as u64,
            center: &self.mu,
            spread: Spread::PerEntry(&self.sigma),
            base: None,
        };
        self.core.evaluate(&d);
        // the reference's stable ascending argsort of the reward, keeping the last N_elite
        // (ties: the later sample wins); non-finite costs rank lowest
        let reward = |c: Real| {
            if c.is_finite() {
                -c
            } else {
                Real::NEG_INFINITY
            }
        };
        let costs = &self.core.costs;
        self.order.clear();
        self.order.extend(0..costs.len());
        self.order
            .sort_by(|&a, &b| reward(costs[a]).total_cmp(&reward(costs[b])));
        let w = &mut self.core.weights;
        w.iter_mut().for_each(|x| *x = 0.0);
        for &i in &self.order[costs.len() - self.elites..] {
            w[i] = 1.0;
        }
        let sums = self.core.sampler.accumulate(&d, w, true);
        let n = self.elites as f64;
        for (((mu, sigma), &s1), &s2) in self
            .mu
            .iter_mut()
            .zip(self.sigma.iter_mut())
            .zip(&sums.first)
            .zip(&sums.second)
        {
            let m = s1 / n;
            let var = (s2 / n - m * m).max(0.0);
            *mu = m as Real;
            *sigma = (var.sqrt() as Real).max(MIN_STD);
        }
        self.core.record(self.elites as Real);
        self.step += 1;
    }

    fn controls(&self) -> Vec<Vec<Real>> {
        self.core.team.split(&self.mu)
    }

    // One entry per iteration; every robot's entry holds the team's best sample cost (the
    // ESS is the elite count).
    core_accessors!();
}
