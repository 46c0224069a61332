//! The device tables: every robot's private problem and the public map flattened into one
//! array of 32-bit words, and the Rust reference interpreter of that array.
//!
//! The GPU backend ([`super::gpu`], feature `gpu`) does not compile cost terms into its
//! shader. Each robot's [`LocalProblem`](crate::problem::LocalProblem) becomes *its own
//! rows* of one word table: a fixed robot record (dynamics code and parameters, footprint,
//! start, goal, samples, temperature), one row per cost term (a kind code and its parameters), and one row of
//! collision weights for the other robots. The public map (obstacles, elevator zones) and
//! the public roster (every robot's footprint) follow. The kernel for robot k reads only
//! its own rows, the public map and the broadcast, as robot k does on the CPU.
//!
//! The WGSL kernels (`assets/shaders/dmbd.wgsl`) and [`Interpreter`] below read the *same*
//! words with the *same* layout constants; [`wgsl_prelude`] writes those constants into the
//! shader source, so the layout cannot drift. The interpreter is tested against
//! [`LocalProblem::candidate_cost`](crate::problem::LocalProblem::candidate_cost) (the CPU
//! reference) on every shipped world, and the GPU is tested against both (`tests/gpu.rs`).
//!
//! Randomness is counter based: the normal for element `e` of candidate `s` of robot `k`
//! at reverse step `i` is a pure function of `(seed, k, i, s, e)` ([`normal`], Philox
//! 4×32-10 and Box–Muller), so it does not depend on how work is spread over threads or
//! dispatches, and the weighted mean can regenerate the candidates instead of storing them.
//!
//! The module has three rooms: [`layout`] (the word layout, the codes and [`Tables`], the
//! encoding of problems into words), [`interp`] (the Rust reference interpreter and the
//! reference reverse step) and [`wgsl`] (the layout as WGSL constants); [`random`] holds the
//! counter-based normals both sides draw.

pub mod interp;
pub mod layout;
pub mod random;
pub mod wgsl;

pub use interp::{Interpreter, ReferenceStep, reference_step};
pub use layout::*;
pub use random::{box_muller, normal, normals4, philox4x32, seed_key};
pub use wgsl::wgsl_prelude;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::broadcast::Broadcast;
    use crate::broadcast::BroadcastEntry;
    use crate::problem::LocalProblem;
    use crate::problem::WorkCounts;
    use crate::world::{self, Overrides};
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    fn scenario(name: &str, seed: u64) -> crate::world::Scenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name);
        // the table backend implements the paper profile only (the GPU refuses others)
        let paper = Overrides {
            dmbd: Some(crate::settings::DmbdFile {
                profile: Some(crate::settings::Profile::Paper),
                ..Default::default()
            }),
            ..Default::default()
        };
        world::load(&path, seed, &paper).unwrap()
    }

    #[test]
    fn philox_matches_the_published_known_answer() {
        // Random123 kat_vectors: philox4x32_10, counter and key all ones-bits / pi digits
        assert_eq!(
            philox4x32([0, 0, 0, 0], [0, 0]),
            [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]
        );
        assert_eq!(
            philox4x32([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]
        );
        assert_eq!(
            philox4x32(
                [0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344],
                [0xa409_3822, 0x299f_31d0]
            ),
            [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
        );
    }

    #[test]
    fn counter_normals_have_unit_moments() {
        let n = 200_000;
        let v: Vec<f64> = (0..n)
            .map(|e| normal(3, 1, 7, e / 400, e % 400) as f64)
            .collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
        assert_ne!(normal(3, 1, 7, 0, 0), normal(3, 1, 8, 0, 0));
        assert_ne!(normal(3, 1, 7, 0, 0), normal(4, 1, 7, 0, 0));
    }

    /// Regression (issue 17): the table's disc robots meet spheres at their floor's height,
    /// as the CPU reference does (a ground-floor sphere costs an upper-floor disc nothing).
    #[test]
    fn interpreter_puts_disc_robots_on_their_floor() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
        for (floor, z, hits) in [(3.0, 0.0, false), (3.0, 3.0, true), (0.0, 0.0, true)] {
            let text = format!(
                "World(name: \"disc\", dt: 0.1, horizon: 30, \
                 diffusion: DiffusionParams(steps: 3, beta0: 1e-4, beta_t: 0.01), \
                 obstacles: [Obstacle(x: 0.0, y: 0.2, z: {z}, radius: 1.5)], elevators: [], \
                 robots: [Robot(name: \"d\", \
                 dynamics: DoubleIntegrator(max_accel: 1.0, max_speed: 5.0), \
                 footprint: Circle(radius: 1.0), start: [-1.5, 0.0, 0.0, 0.0], floor: {floor}, \
                 goal: [0.0, 0.0], costs: [ObstacleClearance(weight: 10.0)], \
                 samples: 8, temperature: 0.1)], dmbd: (profile: paper), \
                 success: SuccessCriteria(goal_tolerance: 100.0, floor_tolerance: 0.01))"
            );
            let path = std::path::Path::new("disc.ron");
            let sc = world::build(world::parse(&text, "disc.ron").unwrap(), path, 0).unwrap();
            let p = LocalProblem::from_scenario(&sc, 0);
            let tables = Tables::build(std::slice::from_ref(&p));
            let it = Interpreter::new(&tables.words);
            let b = Broadcast::new(0, Vec::new());
            let rec = tables.broadcast_records(&b);
            let others = p.neighbours(&b);
            for _ in 0..4 {
                let u: Vec<f32> = (0..p.control_len())
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let want = p.candidate_cost(&u, &others, &mut WorkCounts::default());
                let (got, _) = it.candidate_cost(0, &u, &rec);
                assert_eq!(want > 0.0, hits, "floor {floor}, sphere at z {z}: {want}");
                assert!(
                    (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                    "floor {floor}, sphere at z {z}: {got} vs {want}"
                );
            }
        }
    }

    /// The interpreter over the table gives the CPU reference's costs and poses.
    #[test]
    fn interpreter_matches_cpu_reference_on_every_world_type() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        for (name, seed) in [
            ("circ_swap_4.ron", 0),
            ("rect_swap_4.ron", 0),
            ("multi_floor_4.ron", 3),
            ("parking.ron", 1),
            ("rush_hour.ron", 2),
        ] {
            let sc = scenario(name, seed);
            let probs: Vec<LocalProblem> = (0..sc.robots.len())
                .map(|k| LocalProblem::from_scenario(&sc, k))
                .collect();
            let tables = Tables::build(&probs);
            let it = Interpreter::new(&tables.words);
            for scale in [0.3f32, 2.0, 20.0] {
                let b = Broadcast::new(
                    0,
                    probs
                        .iter()
                        .map(|p| {
                            let u: Vec<f32> = (0..p.control_len())
                                .map(|_| rng.random_range(-scale..scale))
                                .collect();
                            BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(&u))
                        })
                        .collect(),
                );
                let rec = tables.broadcast_records(&b);
                for (k, p) in probs.iter().enumerate() {
                    let others = p.neighbours(&b);
                    for _ in 0..4 {
                        let u: Vec<f32> = (0..p.control_len())
                            .map(|_| rng.random_range(-scale..scale))
                            .collect();
                        let want = p.candidate_cost(&u, &others, &mut WorkCounts::default());
                        let (got, _) = it.candidate_cost(k, &u, &rec);
                        assert!(
                            (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                            "{name} robot {k} scale {scale}: {got} vs {want}"
                        );
                        let poses = p.rollout_poses(&u);
                        let mine = it.rollout(k, &u);
                        for (t, pose) in poses.iter().enumerate() {
                            let r = &mine[t * BCAST_FLOATS..];
                            let tol = 1e-3 * (1.0 + pose.x.abs() + pose.y.abs());
                            assert!(
                                (r[4] - pose.x).abs() < tol
                                    && (r[5] - pose.y).abs() < tol
                                    && (r[7] - pose.z).abs() < 1e-5,
                                "{name} robot {k} t {t}: {:?} vs {pose:?}",
                                &r[..8]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn prelude_declares_every_term_code() {
        let p = wgsl_prelude();
        for t in TermCode::ALL {
            assert!(p.contains(&format!("const {}: u32 = {}u;", t.const_name(), t as u32)));
        }
    }
}
