//! The machine's roofline for the CPU kernels: the measured f32 arithmetic peak of each
//! kernel build and the memory bandwidth, to set a plan's counted GFLOP/s
//! ([`super::flops`]) against.
//!
//! The arithmetic probe runs independent multiply-add chains that never leave the
//! registers (enough of them to cover the units' latency), on every worker thread at once:
//! fused multiply-adds of the build's vector width for AVX-512 (16 lanes) and AVX2
//! (8 lanes), and for the baseline build the operations its target has: separate 4-lane
//! multiplies and adds on x86-64 (SSE2 has no FMA), 4-lane fused multiply-adds on aarch64.
//! A fused multiply-add counts 2 flops, as in every published peak. Values stay normal
//! (no denormal slow paths). The bandwidth probe streams a triad `a = b + s·c` over arrays
//! larger than the last-level cache.

use rayon::prelude::*;
use serde::Serialize;

use super::Simd;

/// Independent accumulators per probe: covers 2 units × 4 cycles of FMA latency with room
/// to spare, and leaves registers for the constants (16 on SSE2/AVX2).
const CHAINS: usize = 12;

/// A measured arithmetic peak.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Peak {
    /// The kernel build the probe ran as.
    pub simd: Simd,
    /// f32 lanes per vector operation.
    pub lanes: usize,
    /// The operation timed: `"fma"` (2 flops) or `"mul+add"` (1 + 1).
    pub op: &'static str,
    /// Worker threads that ran the probe at once.
    pub threads: usize,
    /// GFLOP/s of all threads together.
    pub gflops: f64,
}

impl Peak {
    /// GFLOP/s per thread.
    pub fn per_thread(&self) -> f64 {
        self.gflops / self.threads.max(1) as f64
    }
}

/// The probe's shape in build `simd`: (lanes, op).
pub fn probe_shape(simd: Simd) -> (usize, &'static str) {
    match simd {
        Simd::Avx512 => (16, "fma"),
        Simd::Avx2 => (8, "fma"),
        Simd::Portable if cfg!(target_arch = "aarch64") => (4, "fma"),
        Simd::Portable => (4, "mul+add"),
    }
}

/// `iters` rounds of the probe in build `simd` (which the CPU must have); returns a value
/// that depends on every chain, so that nothing is optimised away.
#[cfg(target_arch = "x86_64")]
fn probe(simd: Simd, iters: u64, a: f32, b: f32) -> f32 {
    match simd {
        // SAFETY: callers pass only builds in `supported_simd()`, checked at run time.
        Simd::Avx512 => unsafe { x86::fma512(iters, a, b) },
        Simd::Avx2 => unsafe { x86::fma256(iters, a, b) },
        // SAFETY: SSE2 is part of the x86-64 baseline.
        Simd::Portable => unsafe { x86::muladd128(iters, a, b) },
    }
}

/// The baseline probe where no intrinsics are written (aarch64 compiles the fused
/// `mul_add`s on 4-lane arrays to NEON `fmla`); the only build there.
#[cfg(not(target_arch = "x86_64"))]
fn probe(_simd: Simd, iters: u64, a: f32, b: f32) -> f32 {
    let mut acc = [[1.0f32; 4]; CHAINS];
    for _ in 0..iters {
        for c in acc.iter_mut() {
            for x in c.iter_mut() {
                *x = x.mul_add(a, b);
            }
        }
    }
    acc.iter().flatten().sum()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::CHAINS;
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f")]
    pub(super) fn fma512(iters: u64, a: f32, b: f32) -> f32 {
        let (va, vb) = (_mm512_set1_ps(a), _mm512_set1_ps(b));
        let mut acc = [_mm512_set1_ps(1.0); CHAINS];
        for _ in 0..iters {
            for c in acc.iter_mut() {
                *c = _mm512_fmadd_ps(*c, va, vb);
            }
        }
        let mut s = _mm512_setzero_ps();
        for c in acc {
            s = _mm512_add_ps(s, c);
        }
        _mm512_reduce_add_ps(s)
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn fma256(iters: u64, a: f32, b: f32) -> f32 {
        let (va, vb) = (_mm256_set1_ps(a), _mm256_set1_ps(b));
        let mut acc = [_mm256_set1_ps(1.0); CHAINS];
        for _ in 0..iters {
            for c in acc.iter_mut() {
                *c = _mm256_fmadd_ps(*c, va, vb);
            }
        }
        let mut s = _mm256_setzero_ps();
        for c in acc {
            s = _mm256_add_ps(s, c);
        }
        let mut out = [0.0f32; 8];
        // SAFETY: `out` holds 8 floats.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), s) };
        out.iter().sum()
    }

    /// SSE2: half the chains multiply, half add (independent, so both kinds of unit are
    /// busy, as a baseline-build kernel's separate multiplies and adds keep them).
    #[target_feature(enable = "sse2")]
    pub(super) fn muladd128(iters: u64, a: f32, b: f32) -> f32 {
        let (va, vb) = (_mm_set1_ps(a), _mm_set1_ps(b));
        let mut mul = [_mm_set1_ps(1.0); CHAINS / 2];
        let mut add = [_mm_set1_ps(1.0); CHAINS / 2];
        for _ in 0..iters {
            for (m, s) in mul.iter_mut().zip(add.iter_mut()) {
                *m = _mm_mul_ps(*m, va);
                *s = _mm_add_ps(*s, vb);
            }
        }
        let mut s = _mm_setzero_ps();
        for (m, a) in mul.into_iter().zip(add) {
            s = _mm_add_ps(s, _mm_add_ps(m, a));
        }
        let mut out = [0.0f32; 4];
        // SAFETY: `out` holds 4 floats.
        unsafe { _mm_storeu_ps(out.as_mut_ptr(), s) };
        out.iter().sum()
    }
}

/// Flops of `iters` probe rounds in build `simd`.
fn probe_flops(simd: Simd, iters: u64) -> f64 {
    let (lanes, op) = probe_shape(simd);
    let per_chain = if op == "fma" { 2 } else { 1 };
    (iters * (CHAINS * lanes * per_chain) as u64) as f64
}

/// Measure the arithmetic peak of build `simd` on `threads` workers (0: one per core) for
/// about `seconds` (the fastest of five passes). `None` when the CPU lacks the build or no
/// pool can be made.
pub fn arithmetic_peak(simd: Simd, threads: usize, seconds: f64) -> Option<Peak> {
    if !super::supported_simd().contains(&simd) {
        return None;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .ok()?;
    let workers = pool.current_num_threads();
    // multiplier 1 for the multiplies and a tiny increment keep every value normal
    let (a, b) = (std::hint::black_box(1.0f32), std::hint::black_box(1e-7f32));
    // rounds for about `seconds`, from a short calibration on one thread
    let calib = 1u64 << 16;
    let t = std::time::Instant::now();
    std::hint::black_box(probe(simd, calib, a, b));
    let per_round = t.elapsed().as_secs_f64() / calib as f64;
    // the best of five passes: a peak is what the machine can do, and a pass that another
    // process or an interrupt shared the cores with says less
    const PASSES: usize = 5;
    let iters = ((seconds / PASSES as f64 / per_round.max(1e-12)) as u64).clamp(calib, 1 << 34);
    let mut elapsed = f64::INFINITY;
    for _ in 0..PASSES {
        let start = std::time::Instant::now();
        let sink: f32 = pool.install(|| {
            (0..workers)
                .into_par_iter()
                .map(|_| probe(simd, iters, a, b))
                .sum()
        });
        elapsed = elapsed.min(start.elapsed().as_secs_f64());
        std::hint::black_box(sink);
    }
    let (lanes, op) = probe_shape(simd);
    Some(Peak {
        simd,
        lanes,
        op,
        threads: workers,
        gflops: workers as f64 * probe_flops(simd, iters) / elapsed / 1e9,
    })
}

/// Memory bandwidth in GB/s (10⁹ bytes) of a triad `a[i] = b[i] + s·c[i]` over three
/// arrays of `mb` MiB each (choose them well above the last-level cache), split over
/// `threads` workers (0: one per core), best of `reps` passes; bytes counted are the three
/// arrays' (the write-allocate read of `a` is not).
pub fn memory_bandwidth(mb: usize, threads: usize, reps: usize) -> Option<f64> {
    let n = mb * (1 << 20) / 4;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .ok()?;
    let mut a = vec![0.0f32; n];
    let b = vec![1.0f32; n];
    let c = vec![2.0f32; n];
    let s = std::hint::black_box(0.5f32);
    let chunk = n.div_ceil(pool.current_num_threads() * 8).max(1024);
    let mut best = f64::INFINITY;
    for _ in 0..reps.max(1) {
        let t = std::time::Instant::now();
        pool.install(|| {
            a.par_chunks_mut(chunk)
                .zip(b.par_chunks(chunk))
                .zip(c.par_chunks(chunk))
                .for_each(|((a, b), c)| {
                    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                        *a = b + s * c;
                    }
                })
        });
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(&a);
    }
    Some((3 * n * 4) as f64 / best / 1e9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_build_probe_returns_a_positive_peak_and_its_shape() {
        for simd in super::super::supported_simd() {
            let p = arithmetic_peak(simd, 1, 0.01).unwrap();
            assert!(p.gflops > 0.0 && p.gflops.is_finite(), "{p:?}");
            assert_eq!((p.lanes, p.op), probe_shape(simd));
            assert_eq!(p.threads, 1);
        }
    }

    #[test]
    fn probes_compute_their_chains() {
        // 12 chains of x ← x·1 + 1e-7 (or the split multiply/add chains) from 1, per lane
        for simd in super::super::supported_simd() {
            let (lanes, op) = probe_shape(simd);
            let got = probe(simd, 1000, 1.0, 1e-3) as f64;
            let want = if op == "fma" {
                (CHAINS * lanes) as f64 * (1.0 + 1000.0 * 1e-3)
            } else {
                (CHAINS / 2 * lanes) as f64 * (1.0 + 1.0 + 1000.0 * 1e-3)
            };
            assert!(
                (got - want).abs() < 1e-3 * want,
                "{simd:?}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn bandwidth_is_positive() {
        let bw = memory_bandwidth(4, 1, 2).unwrap();
        assert!(bw > 0.0 && bw.is_finite());
    }
}
