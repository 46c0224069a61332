//! The noise schedule (SPEC §1) and the per-robot reverse step arithmetic (SPEC §2.2).
//!
//! The reverse loop runs over indices `i = M−1 … 1`. At index `i` a robot samples
//! candidates `Ŷ = σ_i·ε + Y/√ᾱ_i`, weights them by `softmax(−cost/λ)`, takes the weighted
//! mean `Ȳ`, and updates `Y ← (Y + (1−ᾱ_i)·ψ)/√α_i` with the score `ψ = (√ᾱ_i·Ȳ − Y)/(1−ᾱ_i)`.

use crate::math::Real;

/// The linear-β schedule, in f32 like the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    /// α_j = 1 − β_j.
    pub alpha: Vec<Real>,
    /// ᾱ_j = ∏_{l ≤ j} α_l.
    pub alpha_bar: Vec<Real>,
}

/// What one reverse step at index `i` needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepParams {
    /// Schedule index i (M−1 … 1).
    pub index: usize,
    /// Sequence number of the step (0 for the first reverse step).
    pub step: usize,
    /// α_i.
    pub alpha: Real,
    /// ᾱ_i.
    pub alpha_bar: Real,
    /// σ_i = sqrt(1/ᾱ_i − 1).
    pub sigma: Real,
}

impl Schedule {
    /// Schedule of length `m` from `beta0` to `beta_t` (linspace with both end points).
    pub fn new(m: usize, beta0: Real, beta_t: Real) -> Self {
        let mut alpha = Vec::with_capacity(m);
        let mut alpha_bar = Vec::with_capacity(m);
        let mut acc: Real = 1.0;
        for j in 0..m {
            let beta = if m > 1 {
                beta0 + j as Real * (beta_t - beta0) / (m - 1) as Real
            } else {
                beta0
            };
            let a = 1.0 - beta;
            acc *= a;
            alpha.push(a);
            alpha_bar.push(acc);
        }
        Schedule { alpha, alpha_bar }
    }

    /// Number of reverse steps (M − 1).
    pub fn reverse_steps(&self) -> usize {
        self.alpha.len().saturating_sub(1)
    }

    /// Parameters of the `step`-th reverse step (index `M−1−step`).
    pub fn step(&self, step: usize) -> StepParams {
        self.at_index(self.alpha.len() - 1 - step, step)
    }

    /// Parameters of a reverse step at schedule index `i` (1 … M−1) that is the run's
    /// `step`-th (which keys its random streams): the repair phase runs the schedule's
    /// tail again with step numbers past M − 2.
    pub fn at_index(&self, i: usize, step: usize) -> StepParams {
        self.at_index_raw(i, step)
    }

    /// A step with the noise level σ_i of index `i` that samples around the iterate itself
    /// and replaces it by the weighted mean (`α = ᾱ = 1`: no scaling between the iterate
    /// and the sampling mean), the run's `step`-th. The repair phase refines plans this
    /// way, so that what a robot broadcasts is its plan.
    pub fn plain_at_index(&self, i: usize, step: usize) -> StepParams {
        let s = self.at_index_raw(i, step);
        StepParams {
            alpha: 1.0,
            alpha_bar: 1.0,
            ..s
        }
    }

    fn at_index_raw(&self, i: usize, step: usize) -> StepParams {
        let ab = self.alpha_bar[i];
        StepParams {
            index: i,
            step,
            alpha: self.alpha[i],
            alpha_bar: ab,
            sigma: (1.0 / ab - 1.0).sqrt(),
        }
    }
}

/// Softmax weights of `−cost/λ` written into `w` (numerically stable: shifted by the best
/// cost). Returns the effective sample size `1/Σw²`.
pub fn softmax_weights(costs: &[Real], temperature: Real, w: &mut [Real]) -> Real {
    let best = costs.iter().copied().fold(Real::INFINITY, Real::min);
    let mut sum = 0.0f64;
    for (wi, &c) in w.iter_mut().zip(costs) {
        let e = if c.is_finite() {
            (-(c - best) / temperature).exp()
        } else {
            0.0
        };
        *wi = e;
        sum += e as f64;
    }
    if sum.is_nan() || sum <= 0.0 {
        // every candidate non-finite: fall back to uniform weights
        let u = 1.0 / w.len() as Real;
        w.iter_mut().for_each(|x| *x = u);
        return w.len() as Real;
    }
    let inv = (1.0 / sum) as Real;
    let mut sq = 0.0f64;
    for wi in w.iter_mut() {
        *wi *= inv;
        sq += (*wi as f64) * (*wi as f64);
    }
    (1.0 / sq) as Real
}

/// The score-and-update of SPEC §2.2 steps 6–7, in place: `y ← (y + (1−ᾱ)ψ)/√α` with
/// `ψ = (√ᾱ·ȳ − y)/(1−ᾱ)`; for a plain step (`ᾱ = 1`) `y ← ȳ`.
pub fn update(y: &mut [Real], mean: &[Real], p: &StepParams) {
    if p.alpha_bar == 1.0 {
        // a plain step ([`Schedule::plain_at_index`]): the iterate becomes the mean
        y.copy_from_slice(mean);
        return;
    }
    let sab = p.alpha_bar.sqrt();
    let sa = p.alpha.sqrt();
    let one_m = 1.0 - p.alpha_bar;
    for (yi, &mi) in y.iter_mut().zip(mean) {
        let score = (sab * mi - *yi) / one_m;
        *yi = (*yi + one_m * score) / sa;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_matches_reference_values() {
        let s = Schedule::new(150, 1e-5, 0.01);
        assert!((s.alpha_bar[0] - 0.99999).abs() < 1e-7);
        assert!((s.alpha_bar[75] - 0.8251673).abs() < 1e-5);
        assert!((s.alpha_bar[149] - 0.47082278).abs() < 1e-5);
        let p = s.step(0);
        assert_eq!(p.index, 149);
        assert!((p.sigma - 1.060161).abs() < 1e-4);
        assert_eq!(s.step(148).index, 1);
        assert!((s.step(148).sigma - 0.009334987).abs() < 1e-5);
        let s = Schedule::new(200, 1e-5, 0.01);
        assert!((s.alpha_bar[199] - 0.36627814).abs() < 1e-5);
    }

    #[test]
    fn update_equals_scaled_mean() {
        let s = Schedule::new(150, 1e-5, 0.01);
        let p = s.step(10);
        let mut y = vec![0.3, -1.2, 4.0];
        let mean = vec![1.0, 2.0, -3.0];
        update(&mut y, &mean, &p);
        let scale = s.alpha_bar[p.index - 1].sqrt();
        for (a, b) in y.iter().zip(&mean) {
            assert!((a - scale * b).abs() < 1e-5);
        }
    }

    #[test]
    fn softmax_is_stable_for_huge_costs() {
        let mut w = vec![0.0; 3];
        let ess = softmax_weights(&[1e6, 1e6 + 1.0, 2e6], 0.5, &mut w);
        assert!((w.iter().sum::<Real>() - 1.0).abs() < 1e-6);
        assert!(w[0] > w[1] && w[2] == 0.0);
        assert!(ess >= 1.0);
    }
}
