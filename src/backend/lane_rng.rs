//! Candidate noise drawn straight into the lane layout: [`LaneRng`] runs [`L`] independent
//! xoshiro256++ generators side by side (one per lane, structure-of-arrays, so every step
//! is a handful of 64-bit vector operations), and [`fill_group`] turns one 64-bit draw per
//! lane into two normals per lane by the Box–Muller transform, writing
//! `σ·ε + mean` for a whole lane group (`buf[j·L + lane]`) without a scalar pass.
//!
//! Each lane is exactly the xoshiro256++ generator of [`rand::rngs::Xoshiro256PlusPlus`]
//! seeded with the four SplitMix64 words of its lane seed (a test checks every lane against
//! the crate), so the streams are as good as the scalar ones; they are keyed by (seed,
//! robot, step, chunk, lane), so the candidates do not depend on the thread count.

// Lane loops index several arrays by the same lane; iterator chains would hide that.
#![allow(clippy::needless_range_loop)]

use super::lanes::{L, sincos};
use super::ln;
use crate::math::Real;

/// SplitMix64's output function on `z` (its state advanced by the golden gamma first).
#[inline]
fn splitmix_next(z: &mut u64) -> u64 {
    *z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut x = *z;
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The four state words xoshiro256++ gets from the 64-bit seed `seed` (SplitMix64, as
/// `Xoshiro256PlusPlus::seed_from_u64` does).
pub fn seed_words(seed: u64) -> [u64; 4] {
    let mut z = seed;
    [
        splitmix_next(&mut z),
        splitmix_next(&mut z),
        splitmix_next(&mut z),
        splitmix_next(&mut z),
    ]
}

/// [`L`] xoshiro256++ generators in lanes.
#[derive(Clone, Debug)]
pub struct LaneRng {
    s: [[u64; L]; 4],
}

impl LaneRng {
    /// Lane `l` seeded with `SplitMix64(key ⊕ l)`-derived words (see [`seed_words`]).
    pub fn new(key: u64) -> Self {
        let mut s = [[0u64; L]; 4];
        for l in 0..L {
            let w = seed_words(Self::lane_seed(key, l));
            for (k, word) in w.into_iter().enumerate() {
                s[k][l] = word;
            }
        }
        LaneRng { s }
    }

    /// The seed lane `l` of [`LaneRng::new`]`(key)` expands with [`seed_words`].
    pub fn lane_seed(key: u64, l: usize) -> u64 {
        super::splitmix(key ^ (l as u64).wrapping_mul(0xA24B_AED4_963E_E407))
    }

    /// The next 64-bit output of every lane.
    #[inline(always)]
    pub fn next_u64s(&mut self) -> [u64; L] {
        let [s0, s1, s2, s3] = &mut self.s;
        let mut out = [0u64; L];
        for l in 0..L {
            out[l] = s0[l]
                .wrapping_add(s3[l])
                .rotate_left(23)
                .wrapping_add(s0[l]);
            let t = s1[l] << 17;
            s2[l] ^= s0[l];
            s3[l] ^= s1[l];
            s1[l] ^= s2[l];
            s0[l] ^= s3[l];
            s2[l] ^= t;
            s3[l] = s3[l].rotate_left(45);
        }
        out
    }
}

/// Two standard normals per lane from one 64-bit draw per lane (Box–Muller on the two
/// 23-bit uniforms in its halves: radius from the low half, angle from the high half).
/// Bounded by `sqrt(2·23·ln 2) ≈ 5.65`, a tail probability of 1.6e-8.
#[inline(always)]
fn normal_pair(r: &[u64; L]) -> ([Real; L], [Real; L]) {
    // split the halves first, so the float work below runs on L-wide u32/f32 vectors
    // rather than on the half-width ones a u64 vector converts to
    let mut lo = [0u32; L];
    let mut hi = [0u32; L];
    for l in 0..L {
        lo[l] = r[l] as u32;
        hi[l] = (r[l] >> 32) as u32;
    }
    let mut z0 = [0.0; L];
    let mut z1 = [0.0; L];
    for l in 0..L {
        let (lo, hi) = (lo[l], hi[l]);
        // u1 in (0, 1], u2 in [0, 1)
        let u1 = 2.0 - Real::from_bits((lo >> 9) | 0x3f80_0000);
        let u2 = Real::from_bits((hi >> 9) | 0x3f80_0000) - 1.0;
        let rad = (-2.0 * ln(u1)).sqrt();
        let (s, c) = sincos(std::f32::consts::TAU * u2);
        z0[l] = rad * c;
        z1[l] = rad * s;
    }
    (z0, z1)
}

simd_dispatch! {
    /// Fill one lane group `out` (`len` controls × [`L`] lanes, `out[j·L + lane]`) with
    /// candidates `σ·ε + center[j]`, drawing `⌈len/2⌉` outputs per lane from `rng` (controls
    /// `2p` and `2p + 1` share the draw `p`). Lanes `live..L` are set to `center` (padding that
    /// is never scored) after their draws, so the stream does not depend on `live`. With
    /// `clip = Some([a, b])` every candidate control is clamped to `±a` (even `j`) or `±b`
    /// (odd `j`): the actuator box of a 2-control model (a 1-control model gives `a = b`).
    pub fn fill_group / fill_group_portable(
        rng: &mut LaneRng,
        center: &[Real],
        sigma: Real,
        live: usize,
        clip: Option<[Real; 2]>,
        out: &mut [Real],
    ) = fill_group_impl, avx2 with [];
}

#[inline(always)]
fn fill_group_impl(
    rng: &mut LaneRng,
    center: &[Real],
    sigma: Real,
    live: usize,
    clip: Option<[Real; 2]>,
    out: &mut [Real],
) {
    let len = center.len();
    debug_assert_eq!(out.len(), len * L);
    // controls alternate between the two dimensions of a 2-control model, so even entries
    // take the first limit and odd ones the second (a 1-control model repeats its limit)
    let [c0, c1] = clip.unwrap_or([Real::INFINITY; 2]);
    let mut j = 0;
    while j < len {
        let (z0, z1) = normal_pair(&rng.next_u64s());
        let m0 = center[j];
        let o0 = &mut out[j * L..(j + 1) * L];
        if clip.is_some() {
            for l in 0..L {
                o0[l] = (sigma * z0[l] + m0).clamp(-c0, c0);
            }
        } else {
            for l in 0..L {
                o0[l] = sigma * z0[l] + m0;
            }
        }
        if j + 1 < len {
            let m1 = center[j + 1];
            let o1 = &mut out[(j + 1) * L..(j + 2) * L];
            if clip.is_some() {
                for l in 0..L {
                    o1[l] = (sigma * z1[l] + m1).clamp(-c1, c1);
                }
            } else {
                for l in 0..L {
                    o1[l] = sigma * z1[l] + m1;
                }
            }
        }
        j += 2;
    }
    if live < L {
        for (j, &m) in center.iter().enumerate() {
            out[j * L + live..(j + 1) * L].fill(m);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{Rng, SeedableRng};

    fn crate_lane(key: u64, l: usize) -> Xoshiro256PlusPlus {
        let mut bytes = [0u8; 32];
        for (k, w) in seed_words(LaneRng::lane_seed(key, l))
            .into_iter()
            .enumerate()
        {
            bytes[8 * k..8 * k + 8].copy_from_slice(&w.to_le_bytes());
        }
        Xoshiro256PlusPlus::from_seed(bytes)
    }

    #[test]
    fn every_lane_is_the_crates_xoshiro256plusplus() {
        for key in [0u64, 1, 0xDEAD_BEEF, u64::MAX] {
            let mut lanes = LaneRng::new(key);
            let mut scalar: Vec<Xoshiro256PlusPlus> = (0..L).map(|l| crate_lane(key, l)).collect();
            for _ in 0..1000 {
                let got = lanes.next_u64s();
                for l in 0..L {
                    assert_eq!(got[l], scalar[l].next_u64(), "key {key} lane {l}");
                }
            }
        }
        // seed_words is the crate's own SplitMix64 seeding
        let mut a = Xoshiro256PlusPlus::seed_from_u64(77);
        let mut bytes = [0u8; 32];
        for (k, w) in seed_words(77).into_iter().enumerate() {
            bytes[8 * k..8 * k + 8].copy_from_slice(&w.to_le_bytes());
        }
        let mut c = Xoshiro256PlusPlus::from_seed(bytes);
        for _ in 0..10 {
            assert_eq!(a.next_u64(), c.next_u64());
        }
    }

    #[test]
    fn group_normals_have_unit_moments_and_independent_lanes() {
        let len = 401; // odd: the last draw's second normal is unused
        let mut rng = LaneRng::new(42);
        let center = vec![0.0; len];
        let mut buf = vec![0.0; len * L];
        let mut all = Vec::new();
        let mut cross = 0.0f64; // correlation of neighbouring lanes
        let mut adj = 0.0f64; // correlation of the two normals of one draw
        for _ in 0..60 {
            fill_group(&mut rng, &center, 1.0, L, None, &mut buf);
            for j in 0..len {
                for l in 0..L {
                    let v = buf[j * L + l] as f64;
                    all.push(v);
                    cross += v * buf[j * L + (l + 1) % L] as f64;
                    if j % 2 == 0 && j + 1 < len {
                        adj += v * buf[(j + 1) * L + l] as f64;
                    }
                }
            }
        }
        let n = all.len() as f64;
        let mean = all.iter().sum::<f64>() / n;
        let var = all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let kurt = all.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n / (var * var);
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01 && (kurt - 3.0).abs() < 0.05,
            "{mean} {var} {kurt}"
        );
        assert!((cross / n).abs() < 0.01, "lane correlation {}", cross / n);
        assert!(
            (adj / (n / 2.0)).abs() < 0.015,
            "pair correlation {}",
            adj / (n / 2.0)
        );
        let tail = all.iter().filter(|x| x.abs() > 3.0).count() as f64 / n;
        assert!((tail - 0.0027).abs() < 0.0005, "{tail}");
    }

    #[test]
    fn group_is_sigma_eps_plus_center_and_padding_keeps_the_stream() {
        let center: Vec<Real> = (0..7).map(|j| j as Real - 3.0).collect();
        let mut a = vec![0.0; 7 * L];
        let mut b = vec![0.0; 7 * L];
        let mut unit = vec![0.0; 7 * L];
        let (mut ra, mut rb, mut ru) = (LaneRng::new(5), LaneRng::new(5), LaneRng::new(5));
        fill_group(&mut ra, &center, 0.5, L, None, &mut a);
        fill_group(&mut rb, &center, 0.5, 3, None, &mut b);
        fill_group(&mut ru, &[0.0; 7], 1.0, L, None, &mut unit);
        for j in 0..7 {
            for l in 0..L {
                let want = 0.5 * unit[j * L + l] + center[j];
                assert_eq!(a[j * L + l], want);
                assert_eq!(b[j * L + l], if l < 3 { want } else { center[j] });
            }
        }
        // the padded fill consumed the same draws
        assert_eq!(ra.next_u64s(), rb.next_u64s());
    }
}
