//! The early-exit lane kernel with a finite bound (what every plan runs: the bound is the
//! best cost so far) against the full kernel (issue 18 item 5): while any lane can still
//! end at or below the bound, every lane's cost is the full one bit for bit; once every
//! lane is above it, the kernel may stop, and each lane then holds a partial cost above the
//! bound and at most its full cost — so the softmax weights, which are 0 for such lanes
//! either way, do not change.

use std::path::Path;

use dmbd::backend::lanes::{L, lane_costs, lane_costs_bounded, lane_costs_portable};
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::world::{self, Overrides};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

#[test]
fn a_finite_bound_changes_no_cost_that_can_still_win() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let mut exits = 0;
    for name in [
        "parking.ron",
        "circ_swap_4.ron",
        "rush_hour.ron",
        "multi_floor_4.ron",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name);
        let sc = world::load(&path, 0, &Overrides::default()).unwrap();
        let problems: Vec<LocalProblem> = (0..sc.robots.len())
            .map(|k| LocalProblem::from_scenario(&sc, k))
            .collect();
        let b = Broadcast::new(
            0,
            problems
                .iter()
                .map(|p| {
                    let u: Vec<f32> = (0..p.control_len())
                        .map(|_| rng.random_range(-2.0..2.0))
                        .collect();
                    BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(&u))
                })
                .collect(),
        );
        for p in &problems {
            let others = p.neighbours(&b);
            for scale in [0.5f32, 3.0] {
                let len = p.control_len();
                let mut lanes = vec![0.0; len * L];
                for x in lanes.iter_mut() {
                    *x = rng.random_range(-scale..scale);
                }
                let full = lane_costs(p, &lanes, &others, &mut WorkCounts::default());
                let mut sorted = full;
                sorted.sort_by(f32::total_cmp);
                // a bound some lane meets, and one below every lane
                for bound in [sorted[L / 2], sorted[0] * 0.5] {
                    for (build, got) in [
                        (
                            "dispatched",
                            lane_costs_bounded(
                                p,
                                &lanes,
                                &others,
                                bound,
                                &mut WorkCounts::default(),
                            ),
                        ),
                        (
                            "portable",
                            lane_costs_portable(
                                p,
                                &lanes,
                                &others,
                                bound,
                                &mut WorkCounts::default(),
                            ),
                        ),
                    ] {
                        if sorted[0] <= bound {
                            assert_eq!(
                                got.map(f32::to_bits),
                                full.map(f32::to_bits),
                                "{name} {build}: a lane can still win, so every cost is full"
                            );
                        } else {
                            if got != full {
                                exits += 1;
                            }
                            for l in 0..L {
                                assert!(
                                    got[l] > bound && got[l] <= full[l],
                                    "{name} {build} lane {l}: {} vs full {} (bound {bound})",
                                    got[l],
                                    full[l]
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(
        exits > 0,
        "no case exited early: the test would not see a wrong exit"
    );
}
