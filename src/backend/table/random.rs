//! Counter-based normals: Philox 4×32-10 and Box–Muller, the same on the CPU and the GPU,
//! so a candidate's noise is a pure function of `(seed, robot, step, sample, element)`.

use crate::backend::lanes::sincos;
use crate::math::Real;

const PHILOX_M0: u32 = 0xD251_1F53;
const PHILOX_M1: u32 = 0xCD9E_8D57;
const PHILOX_W0: u32 = 0x9E37_79B9;
const PHILOX_W1: u32 = 0xBB67_AE85;

/// Philox 4×32 with 10 rounds (Salmon et al., SC'11) of `counter` under `key`.
pub fn philox4x32(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for _ in 0..10 {
        let p0 = PHILOX_M0 as u64 * c[0] as u64;
        let p1 = PHILOX_M1 as u64 * c[2] as u64;
        let (hi0, lo0) = ((p0 >> 32) as u32, p0 as u32);
        let (hi1, lo1) = ((p1 >> 32) as u32, p1 as u32);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
        k[0] = k[0].wrapping_add(PHILOX_W0);
        k[1] = k[1].wrapping_add(PHILOX_W1);
    }
    c
}

/// Philox key of a planner seed.
pub fn seed_key(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// Box–Muller on two 32-bit words: `u1 ∈ (0, 1]` from the top 24 bits of `a`,
/// `u2 ∈ [0, 1)` from `b`.
pub fn box_muller(a: u32, b: u32) -> (Real, Real) {
    let u1 = ((a >> 8) + 1) as Real * (1.0 / 16_777_216.0);
    let u2 = (b >> 8) as Real * (1.0 / 16_777_216.0);
    let rad = (-2.0 * u1.ln()).sqrt();
    let (s, c) = sincos(std::f32::consts::TAU * u2);
    (rad * c, rad * s)
}

/// The four standard normals of elements `4q … 4q+3` of candidate `sample` of robot
/// `robot` at reverse step `step`.
pub fn normals4(key: [u32; 2], robot: u32, step: u32, sample: u32, q: u32) -> [Real; 4] {
    let r = philox4x32([sample, q, step, robot], key);
    let (a, b) = box_muller(r[0], r[1]);
    let (c, d) = box_muller(r[2], r[3]);
    [a, b, c, d]
}

/// The standard normal of element `e` of candidate `sample` of robot `robot` at reverse
/// step `step` (what the GPU draws).
pub fn normal(seed: u64, robot: usize, step: usize, sample: usize, e: usize) -> Real {
    normals4(
        seed_key(seed),
        robot as u32,
        step as u32,
        sample as u32,
        (e / 4) as u32,
    )[e % 4]
}
