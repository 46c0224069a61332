//! Bit-exact reproductions of the random generators used by the reference
//! (JAX) implementation, so the world loader can regenerate the authors'
//! initial conditions from their seeds.
//!
//! Two generators are provided:
//!
//! * [`JaxKey`] / [`threefry2x32`]: JAX's default PRNG (Threefry-2x32 with
//!   20 rounds, partitionable mode, 32-bit floats) covering `random.split`,
//!   `random.bits` and `random.uniform` for `f32`.
//! * [`Pcg64`]: `numpy.random.default_rng(seed)`, i.e. PCG64 (XSL-RR output)
//!   seeded through numpy's `SeedSequence`.

/// Threefry key-schedule parity constant.
const THREEFRY_PARITY: u32 = 0x1BD1_1BDA;
/// Rotation set used by odd-numbered blocks.
const ROT_A: [u32; 4] = [13, 15, 26, 6];
/// Rotation set used by even-numbered blocks.
const ROT_B: [u32; 4] = [17, 29, 16, 24];

/// Threefry-2x32 block function with 20 rounds, as used by JAX.
///
/// All arithmetic wraps modulo 2^32. Returns the two output words.
pub fn threefry2x32(key: [u32; 2], counter: [u32; 2]) -> [u32; 2] {
    let ks = [key[0], key[1], key[0] ^ key[1] ^ THREEFRY_PARITY];
    let mut x0 = counter[0].wrapping_add(ks[0]);
    let mut x1 = counter[1].wrapping_add(ks[1]);
    for b in 1..=5u32 {
        let rots = if b % 2 == 1 { ROT_A } else { ROT_B };
        for r in rots {
            x0 = x0.wrapping_add(x1);
            x1 = x1.rotate_left(r);
            x1 ^= x0;
        }
        x0 = x0.wrapping_add(ks[(b % 3) as usize]);
        x1 = x1.wrapping_add(ks[((b + 1) % 3) as usize]).wrapping_add(b);
    }
    [x0, x1]
}

/// A JAX threefry PRNG key (the two `uint32` words of `jax.random.PRNGKey`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JaxKey(pub [u32; 2]);

impl JaxKey {
    /// Equivalent of `jax.random.PRNGKey(seed)` for a non-negative seed.
    pub fn from_seed(seed: u64) -> Self {
        JaxKey([(seed >> 32) as u32, (seed & 0xFFFF_FFFF) as u32])
    }

    /// Equivalent of `jax.random.split(key, n)`.
    pub fn split(self, n: usize) -> Vec<JaxKey> {
        (0..n)
            .map(|i| JaxKey(threefry2x32(self.0, [0, i as u32])))
            .collect()
    }

    /// The 32 random bits of flat element `i` of `jax.random.bits(key, shape)`.
    pub fn bits(self, i: u64) -> u32 {
        let [y0, y1] = threefry2x32(self.0, [(i >> 32) as u32, i as u32]);
        y0 ^ y1
    }

    /// Flat element `i` of `jax.random.uniform(key, shape, float32, low, high)`.
    pub fn uniform(self, i: u64, low: f32, high: f32) -> f32 {
        let f = f32::from_bits((self.bits(i) >> 9) | 0x3F80_0000) - 1.0;
        f.mul_add(high - low, low).max(low)
    }
}

/// `SeedSequence` pool size in 32-bit words.
const POOL_SIZE: usize = 4;
/// Initial hash constant for entropy mixing.
const INIT_A: u32 = 0x43b0_d7e5;
/// Hash-constant multiplier for entropy mixing.
const MULT_A: u32 = 0x931e_8875;
/// Initial hash constant for state generation.
const INIT_B: u32 = 0x8b51_f9dd;
/// Hash-constant multiplier for state generation.
const MULT_B: u32 = 0x58f3_8ded;
/// Left multiplier of the pool mixing function.
const MIX_MULT_L: u32 = 0xca01_f9dd;
/// Right multiplier of the pool mixing function.
const MIX_MULT_R: u32 = 0x4973_f715;
/// Xor-shift amount used throughout `SeedSequence`.
const XSHIFT: u32 = 16;
/// PCG64 LCG multiplier.
const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

/// numpy's `SeedSequence` hash; `hash_const` is carried state.
fn hashmix(mut value: u32, hash_const: &mut u32) -> u32 {
    value ^= *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    value = value.wrapping_mul(*hash_const);
    value ^ (value >> XSHIFT)
}

/// numpy's `SeedSequence` pool mixing function.
fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// Builds the entropy pool of `SeedSequence(entropy=seed)` (no spawn key).
fn seed_sequence_pool(seed: u64) -> [u32; POOL_SIZE] {
    let mut entropy = vec![seed as u32];
    if seed >> 32 != 0 {
        entropy.push((seed >> 32) as u32);
    }
    let mut hash_const = INIT_A;
    let mut pool = [0u32; POOL_SIZE];
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hash_const);
    }
    for i_src in 0..POOL_SIZE {
        for i_dst in 0..POOL_SIZE {
            if i_src != i_dst {
                let h = hashmix(pool[i_src], &mut hash_const);
                pool[i_dst] = mix(pool[i_dst], h);
            }
        }
    }
    for &word in entropy.iter().skip(POOL_SIZE) {
        for slot in pool.iter_mut() {
            let h = hashmix(word, &mut hash_const);
            *slot = mix(*slot, h);
        }
    }
    pool
}

/// `SeedSequence.generate_state(n, dtype=uint64)` for the given pool.
fn generate_state_u64(pool: &[u32; POOL_SIZE], n: usize) -> Vec<u64> {
    let mut hash_const = INIT_B;
    let words: Vec<u32> = (0..2 * n)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        })
        .collect();
    words
        .chunks_exact(2)
        .map(|w| u64::from(w[0]) | (u64::from(w[1]) << 32))
        .collect()
}

/// numpy's PCG64 bit generator (128-bit LCG with XSL-RR output).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pcg64 {
    /// Current 128-bit LCG state.
    state: u128,
    /// LCG increment (always odd).
    inc: u128,
}

impl Pcg64 {
    /// Exactly what `numpy.random.default_rng(seed)` builds for a
    /// non-negative integer seed.
    pub fn from_seed(seed: u64) -> Self {
        let val = generate_state_u64(&seed_sequence_pool(seed), 4);
        let initstate = (u128::from(val[0]) << 64) | u128::from(val[1]);
        let initseq = (u128::from(val[2]) << 64) | u128::from(val[3]);
        let mut rng = Pcg64 {
            state: 0,
            inc: (initseq << 1) | 1,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    /// Advances the LCG by one step.
    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// Next 64 random bits (`bit_generator.random_raw()`).
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let xored = ((self.state >> 64) as u64) ^ (self.state as u64);
        xored.rotate_right((self.state >> 122) as u32)
    }

    /// Next double in `[0, 1)` (`Generator.random()`).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// Next draw of `Generator.uniform(low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(keys: &[JaxKey]) -> Vec<[u32; 2]> {
        keys.iter().map(|k| k.0).collect()
    }

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn threefry_raw_vectors() {
        let y0 = [1832780943, 64467757, 2465931498];
        let y1 = [270669613, 2916123636, 255383827];
        for i in 0..3 {
            assert_eq!(threefry2x32([0, 42], [0, i as u32]), [y0[i], y1[i]]);
        }
    }

    #[test]
    fn split_vectors() {
        let k = JaxKey::from_seed(42);
        assert_eq!(
            words(&k.split(2)),
            vec![[1832780943, 270669613], [64467757, 2916123636]]
        );
        assert_eq!(
            words(&k.split(4)),
            vec![
                [1832780943, 270669613],
                [64467757, 2916123636],
                [2465931498, 255383827],
                [3134548294, 894150801]
            ]
        );
        assert_eq!(
            words(&JaxKey::from_seed(10).split(2)),
            vec![[383913478, 485898927], [1146805254, 434127389]]
        );
    }

    #[test]
    fn bits_and_uniform_vectors() {
        let k = JaxKey::from_seed(42);
        let bits = [
            2098992034, 2919706841, 2646866425, 2409546199, 1935504149, 2516274904,
        ];
        let unif = [
            0.48870957, 0.6797972, 0.6162715, 0.5610161, 0.4506446, 0.58586586,
        ];
        for i in 0..6 {
            assert_eq!(k.bits(i as u64), bits[i]);
            assert!(close(k.uniform(i as u64, 0.0, 1.0), unif[i], 1e-7));
        }
    }

    #[test]
    fn parking_scenario() {
        let two_pi = (2.0 * std::f64::consts::PI) as f32;
        let cases = [
            (0, [10.269423, 17.554703, 5.670258]),
            (1, [6.078458, 20.527348, 3.504661]),
            (42, [0.907824, 22.957481, 4.192397]),
        ];
        for (seed, want) in cases {
            let ks = JaxKey::from_seed(seed).split(3);
            let got = [
                ks[0].uniform(0, -15.0, 15.0),
                ks[1].uniform(0, 17.5, 25.0),
                ks[2].uniform(0, 0.0, two_pi),
            ];
            for (g, w) in got.iter().zip(want) {
                assert!(close(*g, w, 2e-5), "seed {seed}: {got:?} vs {want:?}");
            }
        }
    }

    /// The reference redraws until the start is collision-free; these seeds
    /// are accepted on iterations 28, 17 and 4 (0-based) of the key chain.
    #[test]
    fn rush_hour_accepted_draw() {
        let cases = [
            (0, 28, [5.940037, 5.827562, 4.233018]),
            (1, 17, [6.307671, 6.988567, 3.868054]),
            (42, 4, [6.109477, 6.756752, 4.733739]),
        ];
        for (seed, iteration, want) in cases {
            let mut key = JaxKey::from_seed(seed);
            let mut ks = key.split(4);
            for _ in 0..iteration {
                key = ks[0];
                ks = key.split(4);
            }
            let got = [
                ks[1].uniform(0, 3.0, 6.5),
                ks[2].uniform(0, 2.5, 10.5),
                ks[3].uniform(0, 3.0, 6.5),
            ];
            for (g, w) in got.iter().zip(want) {
                assert!(close(*g, w, 2e-5), "seed {seed}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn numpy_default_rng_uniform() {
        let mut rng = Pcg64::from_seed(42);
        let want = [16.437362913357802, -3.6672936148768613, 21.51587519468295];
        for w in want {
            let g = rng.uniform(-30.0, 30.0);
            assert!((g - w).abs() <= 1e-12, "{g} vs {w}");
        }
    }
}
