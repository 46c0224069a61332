//! Backends evaluate and denoise batches of candidates for all robots at once.
//!
//! The planner hands a backend one [`RobotJob`] per robot (its private problem, its
//! current controls, the neighbours prepared from the broadcast, its scratch buffers) and
//! the step parameters; the backend samples, scores, weights, averages and updates each
//! robot's controls in place. [`cpu::CpuBackend`] is the reference implementation.
//!
//! With the `gpu` feature, [`gpu::GpuBackend`] runs whole DMBD plans on a wgpu device
//! (every robot, every step, back to back); [`table`] is the word table of the robots'
//! private problems that its kernels and the Rust reference interpreter both read.

/// Defines `$name`, which runs the `#[inline(always)]` body `$body` in the widest build the
/// CPU has (AVX-512 F/BW/DQ/VL, else AVX2 plus the listed features, else the baseline
/// target, checked at run time; [`force_simd`] narrows the choice), and `$portable`, the
/// baseline build that tests compare the dispatched ones against bit for bit. Every build
/// computes the same floats: Rust never contracts `a * b + c` into an FMA, and the kernels
/// use no explicit `mul_add` (the baseline x86-64 target has no FMA instruction; libm's
/// exact `fmaf`, one call per element, kept those loops scalar there).
macro_rules! simd_dispatch {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident / $portable:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?
            = $body:ident, avx2 with [$($feature:tt),*];
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                $(#[target_feature(enable = $feature)])*
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                let allowed = $crate::backend::simd_allowed();
                if allowed >= $crate::backend::Simd::Avx512 && $crate::backend::has_avx512() {
                    // SAFETY: the CPU has these AVX-512 subsets, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if allowed >= $crate::backend::Simd::Avx2
                    && std::arch::is_x86_feature_detected!("avx2")
                    $(&& std::arch::is_x86_feature_detected!($feature))*
                {
                    // SAFETY: the CPU has AVX2 and the listed features, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }

        #[doc = concat!("[`", stringify!($name), "`] compiled for the baseline target only (no ",
            "run-time SIMD dispatch): what the dispatched builds are tested against, bit for bit.")]
        $vis fn $portable($($arg: $ty),*) $(-> $ret)? {
            $body($($arg),*)
        }
    };
}

pub mod cpu;
pub mod flops;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod lane_rng;
pub mod lanes;
pub mod roofline;
pub mod table;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::cost::Neighbours;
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
    /// Per-lane partial sums of the weighted mean in the lane layout, `T × m × L`.
    pub lane_mean: Vec<Real>,
    /// Working copy of the costs for the temperature search.
    pub sort: Vec<Real>,
}

/// One robot's share of a denoising step.
pub struct RobotJob<'a> {
    /// The robot's private problem.
    pub problem: &'a LocalProblem,
    /// Its current iterate `Y_k` (`T × m`), updated in place.
    pub controls: &'a mut [Real],
    /// The other robots as seen through the broadcast.
    pub neighbours: &'a Neighbours,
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

/// Where the time of a plan went, in seconds. Parallel phases are summed over threads
/// (thread-seconds), so their total can exceed the wall time.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Profile {
    /// Drawing candidate noise and forming candidates (thread-seconds).
    pub sampling_s: f64,
    /// Fused rollout + cost of candidates (thread-seconds).
    pub rollout_cost_s: f64,
    /// Softmax weights, weighted mean and update (thread-seconds).
    pub reduction_s: f64,
    /// Robots' rollouts of their iterates, the server's aggregation and the preparation
    /// of neighbours from the broadcast (wall seconds).
    pub broadcast_s: f64,
}

impl Profile {
    /// Add another profile.
    pub fn add(&mut self, o: &Profile) {
        self.sampling_s += o.sampling_s;
        self.rollout_cost_s += o.rollout_cost_s;
        self.reduction_s += o.reduction_s;
        self.broadcast_s += o.broadcast_s;
    }
}

/// What a backend reports for one step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// Work done.
    pub counts: WorkCounts,
    /// Per-robot statistics, in job order.
    pub robots: Vec<RobotStepStats>,
    /// Time spent per phase (the broadcast phase is filled in by the team).
    pub profile: Profile,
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
    /// For a device backend: the CPU backend that runs the per-step work of planners
    /// without a device path (the centralised baselines). `None` for CPU backends.
    fn host(&self) -> Option<&dyn Backend> {
        None
    }
    /// The GPU backend, when this backend runs whole DMBD plans on a device.
    #[cfg(feature = "gpu")]
    fn gpu(&self) -> Option<&gpu::GpuBackend> {
        None
    }
}

/// The device of a GPU plan and what crossed between host and device (`--backend gpu`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct GpuReport {
    /// Adapter name.
    pub adapter: String,
    /// Driver name.
    pub driver: String,
    /// Driver details (version).
    pub driver_info: String,
    /// Graphics API (`Vulkan`, `Metal`, `Dx12`, `Gl`).
    pub api: String,
    /// Device type (`DiscreteGpu`, `IntegratedGpu`, `Cpu` for software drivers, …).
    pub device_type: String,
    /// Queue submits of the plan (the whole plan is one unless asked otherwise).
    pub gpu_submits: u64,
    /// Bytes read back to the host (final controls, per-step statistics, history).
    pub gpu_readback_bytes: u64,
    /// Bytes uploaded (problem tables, initial controls, step parameters).
    pub gpu_upload_bytes: u64,
    /// Compute dispatches recorded (4 per denoising step, plus the initial broadcast).
    pub dispatches: u64,
}

/// Samples per random stream: candidates are drawn in fixed-size chunks, each from its own
/// stream, so the result does not depend on how chunks are spread over threads.
pub const CHUNK: usize = 64;

/// Stream tag of the initial-noise draw.
pub const INIT_STEP: u64 = u64::MAX;

pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of (seed, robot, step, chunk).
pub fn stream(seed: u64, robot: usize, step: u64, chunk: usize) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(stream_key(seed, robot, step, chunk))
}

/// The 64-bit key of the random stream of (seed, robot, step, chunk): [`stream`] seeds a
/// scalar generator with it, [`lane_rng::LaneRng::new`] one generator per lane.
pub fn stream_key(seed: u64, robot: usize, step: u64, chunk: usize) -> u64 {
    splitmix(splitmix(splitmix(splitmix(seed) ^ robot as u64) ^ step) ^ chunk as u64)
}

/// Initial iterate `Y_k ~ N(0, I)` of robot `robot` (DMBD starts from noise).
pub fn initial_controls(seed: u64, robot: usize, len: usize) -> Vec<Real> {
    let mut rng = stream(seed, robot, INIT_STEP, 0);
    let mut y = vec![0.0; len];
    fill_normals(&mut rng, &mut y);
    y
}

/// The initial iterate `Y_k ~ N(0, I)` of robot `problem` for planner seed `seed`
/// ([`initial_controls`]), clamped to the actuator box when the settings clip candidates.
pub fn initial_iterate(problem: &LocalProblem, seed: u64) -> Vec<Real> {
    let mut y = initial_controls(seed, problem.index, problem.control_len());
    // the widest clamp of the plan: at the first noise level (σ ≈ 1 on the usual schedules)
    if let Some(c) = problem.candidate_clip(1.0) {
        for (j, u) in y.iter_mut().enumerate() {
            let lim = c[j % problem.control_dim()];
            *u = u.clamp(-lim, lim);
        }
    }
    y
}

/// Natural logarithm of `x` in (0, ∞) without branches: exponent split and a minimax
/// polynomial for the mantissa on [√½, √2) (relative error below 2e-7).
#[inline(always)]
pub fn ln(x: Real) -> Real {
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = Real::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
    let big = m > std::f32::consts::SQRT_2;
    if big {
        m *= 0.5;
        e += 1;
    }
    let f = m - 1.0;
    let f2 = f * f;
    let p = 7.037_683_6e-2;
    let p = p * f - 1.151_461e-1;
    let p = p * f + 1.167_699_9e-1;
    let p = p * f - 1.242_014_1e-1;
    let p = p * f + 1.424_932_3e-1;
    let p = p * f - 1.666_805_8e-1;
    let p = p * f + 2.000_071_4e-1;
    let p = p * f - 2.499_999_4e-1;
    let p = p * f + 3.333_333e-1;
    let y = f * f2 * p - 0.5 * f2;
    e as Real * std::f32::consts::LN_2 + (f + y)
}

/// A build of the SIMD kernels, narrowest first (the order is "at most this wide").
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Simd {
    /// The baseline target (SSE2 on x86-64; what other architectures run).
    Portable,
    /// AVX2 with FMA.
    Avx2,
    /// AVX-512 F/BW/DQ/VL.
    Avx512,
}

impl Simd {
    /// Lower-case name (`avx512`, `avx2`, `portable`).
    pub fn name(self) -> &'static str {
        match self {
            Simd::Portable => "portable",
            Simd::Avx2 => "avx2",
            Simd::Avx512 => "avx512",
        }
    }
}

/// The widest build dispatch may pick (`Avx512`: no limit): set by [`force_simd`].
static SIMD_LIMIT: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(2);

/// The widest build the kernels may run now.
#[inline]
pub fn simd_allowed() -> Simd {
    match SIMD_LIMIT.load(std::sync::atomic::Ordering::Relaxed) {
        0 => Simd::Portable,
        1 => Simd::Avx2,
        _ => Simd::Avx512,
    }
}

/// The builds this CPU can run, narrowest first.
pub fn supported_simd() -> Vec<Simd> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut v = vec![Simd::Portable];
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            v.push(Simd::Avx2);
        }
        if has_avx512() {
            v.push(Simd::Avx512);
        }
        v
    }
    #[cfg(not(target_arch = "x86_64"))]
    vec![Simd::Portable]
}

/// The build the kernels run: the widest this CPU has within [`simd_allowed`].
pub fn simd_in_use() -> Simd {
    let allowed = simd_allowed();
    supported_simd()
        .into_iter()
        .filter(|s| *s <= allowed)
        .max()
        .unwrap_or(Simd::Portable)
}

/// Run the kernels in build `simd` (`None`: the widest the CPU has), process-wide, for
/// measuring and testing every build on one machine (`--simd`). Every build computes the
/// same floats, so plans do not change. Fails when the CPU cannot run `simd`.
pub fn force_simd(simd: Option<Simd>) -> Result<(), String> {
    let limit = match simd {
        None => Simd::Avx512,
        Some(s) if supported_simd().contains(&s) => s,
        Some(s) => {
            return Err(format!(
                "this CPU cannot run the {} build (it has: {})",
                s.name(),
                supported_simd()
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    };
    SIMD_LIMIT.store(limit as u8, std::sync::atomic::Ordering::Relaxed);
    Ok(())
}

/// Whether the CPU has the AVX-512 subsets (F, BW, DQ, VL) that the kernels' AVX-512
/// builds are compiled for (checked at run time, cached by `std`).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512vl")
}

simd_dispatch! {
    /// Fill `out` with standard normals from `rng` by the Box–Muller transform on 23-bit
    /// uniforms, 16 values per block of eight 64-bit draws (leftovers of the last block are
    /// dropped, so the stream depends only on `out.len()`). Values are bounded by
    /// `sqrt(2·23·ln 2) ≈ 5.65`, a tail probability of 1.6e-8; the branch-free polynomials
    /// vectorise, about 4× faster than a ziggurat here.
    pub fn fill_normals / fill_normals_portable(rng: &mut Xoshiro256PlusPlus, out: &mut [Real])
        = fill_normals_impl, avx2 with [];
}

#[inline(always)]
fn fill_normals_impl(rng: &mut Xoshiro256PlusPlus, out: &mut [Real]) {
    use rand::Rng;
    const B: usize = 16;
    let mut u = [0u32; B];
    let mut z = [0.0 as Real; B];
    for block in out.chunks_mut(B) {
        for pair in u.chunks_exact_mut(2) {
            let r = rng.next_u64();
            pair[0] = r as u32;
            pair[1] = (r >> 32) as u32;
        }
        let mut rad = [0.0 as Real; B / 2];
        let mut ang = [0.0 as Real; B / 2];
        for i in 0..B / 2 {
            // u1 in (0, 1], u2 in [0, 1)
            let u1 = 2.0 - Real::from_bits((u[2 * i] >> 9) | 0x3f80_0000);
            let u2 = Real::from_bits((u[2 * i + 1] >> 9) | 0x3f80_0000) - 1.0;
            rad[i] = (-2.0 * ln(u1)).sqrt();
            ang[i] = std::f32::consts::TAU * u2;
        }
        for i in 0..B / 2 {
            let (s, c) = lanes::sincos(ang[i]);
            z[2 * i] = rad[i] * c;
            z[2 * i + 1] = rad[i] * s;
        }
        block.copy_from_slice(&z[..block.len()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_is_accurate() {
        let mut worst: f64 = 0.0;
        let mut x: f32 = 1e-30;
        while x < 1e30 {
            worst = worst
                .max(((ln(x) as f64) - (x as f64).ln()).abs() / (x as f64).ln().abs().max(1.0));
            x *= 1.0007;
        }
        assert!(worst < 3e-7, "{worst}");
    }

    #[test]
    fn normals_have_unit_moments_and_depend_only_on_length() {
        let mut rng = stream(1, 2, 3, 4);
        let mut v = vec![0.0; 200_003];
        fill_normals(&mut rng, &mut v);
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        let kurt = v.iter().map(|&x| (x as f64 - mean).powi(4)).sum::<f64>() / n / (var * var);
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01 && (kurt - 3.0).abs() < 0.05,
            "{mean} {var} {kurt}"
        );
        let tail = v.iter().filter(|x| x.abs() > 3.0).count() as f64 / n;
        assert!((tail - 0.0027).abs() < 0.0005, "{tail}");
        let mut again = vec![0.0; 200_003];
        fill_normals(&mut stream(1, 2, 3, 4), &mut again);
        assert_eq!(v, again);
        // the run-time SIMD build matches the baseline one bit for bit
        let mut base = vec![0.0; 200_003];
        fill_normals_portable(&mut stream(1, 2, 3, 4), &mut base);
        assert!(v.iter().zip(&base).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
