//! D4orm (SPEC §3.4): iterated MBD over a deformation `D` of a running nominal `u`.
//! `u = 0`; each of the `outer_iterations` outer loops resets `D = 0`, runs the M − 1 MBD
//! reverse steps on `D` with the samples scored at `u + D̂`, then sets `u ← u + D`. The
//! random streams continue across outer loops (one stream tag per reverse step of the run).

use super::Planner;
use super::joint::Core;
use super::mbd::denoise;
use crate::backend::Backend;
use crate::diffusion::Schedule;
use crate::math::Real;
use crate::world::{Centralised, Scenario};

/// Robot slot of D4orm's random streams (no robot uses it).
pub const STREAM_SLOT: usize = usize::MAX - 4;

/// The D4orm planner.
pub struct D4orm {
    core: Core,
    schedule: Schedule,
    temperature: Real,
    outer: usize,
    u: Vec<Real>,
    d: Vec<Real>,
    center: Vec<Real>,
    step: usize,
}

impl D4orm {
    /// D4orm on `sc`'s centralised section, seeded with `seed`, on the backend's threads.
    pub fn new(sc: &Scenario, c: &Centralised, backend: &dyn Backend, seed: u64) -> Self {
        let core = Core::new(sc, c, backend, seed, STREAM_SLOT);
        let len = core.team.len();
        D4orm {
            core,
            schedule: Schedule::new(sc.diffusion.steps, sc.diffusion.beta0, sc.diffusion.beta_t),
            temperature: c.temperature,
            outer: c.outer_iterations,
            u: vec![0.0; len],
            d: vec![0.0; len],
            center: Vec::with_capacity(len),
            step: 0,
        }
    }

    /// Outer deformation iterations.
    pub fn outer_iterations(&self) -> usize {
        self.outer
    }

    /// Peak bytes of the planner's own buffers (see [`Core::peak_memory_bytes`]).
    pub fn peak_memory_bytes(&self) -> u64 {
        // u, D, the sampling centre, the weighted mean, and an evaluation buffer per worker
        // (counted by the sampler)
        self.core.peak_memory_bytes(4, false)
    }
}

impl Planner for D4orm {
    fn name(&self) -> &'static str {
        "d4orm"
    }

    fn iterations(&self) -> usize {
        self.outer * self.schedule.reverse_steps()
    }

    fn step(&mut self) {
        let inner = self.schedule.reverse_steps();
        let i = self.step % inner;
        if i == 0 {
            self.d.iter_mut().for_each(|x| *x = 0.0);
        }
        let p = self.schedule.step(i);
        let ess = denoise(
            &mut self.core,
            &p,
            &mut self.d,
            &mut self.center,
            Some(&self.u),
            self.step as u64,
            self.temperature,
        );
        self.core.record(ess);
        if i + 1 == inner {
            for (u, d) in self.u.iter_mut().zip(self.d.iter_mut()) {
                *u += *d;
                *d = 0.0;
            }
        }
        self.step += 1;
    }

    /// The nominal plus the current deformation (`u` alone after each outer loop).
    fn controls(&self) -> Vec<Vec<Real>> {
        let y: Vec<Real> = self.u.iter().zip(&self.d).map(|(u, d)| u + d).collect();
        self.core.team.split(&y)
    }

    // One entry per reverse step (all outer loops); every robot's entry holds the team's
    // best sample cost.
    core_accessors!();
}
