//! Distributed costs of fixed controls against the reference's golden values (SPEC §12.2):
//! zero controls and the test control u[k, t, d] = 1.5·sin(0.05t + 0.7k + 1.3d), with the
//! broadcast taken from the team rollout of the same controls (state seed 42).

#![allow(clippy::excessive_precision)] // golden values quoted digit for digit from SPEC §12.2

use std::path::Path;

use dmbd::backend::lanes::{L, lane_costs};
use dmbd::problem::{LocalProblem, WorkCounts};
use dmbd::team::{Broadcast, BroadcastEntry};
use dmbd::world::{self, Overrides};

/// A shipped world with the reference's state seed 42 and contact model (the paper
/// profile: 0/1 box contacts, saturating clearance).
fn paper_world(file: &str) -> dmbd::world::Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(file);
    let paper = Overrides {
        dmbd: Some(dmbd::settings::DmbdFile {
            profile: Some(dmbd::settings::Profile::Paper),
            ..Default::default()
        }),
        // the reference's task: parking without the shipped world's stop
        no_arrive: true,
        ..Default::default()
    };
    world::load(&path, 42, &paper).unwrap()
}

/// SPEC §12.2's fixed controls per robot: zeros, or the test control.
fn fixed_controls(sc: &dmbd::world::Scenario, test_control: bool) -> Vec<Vec<f32>> {
    (0..sc.robots.len())
        .map(|k| {
            let m = sc.robots[k].dynamics.control_dim();
            (0..sc.horizon * m)
                .map(|i| {
                    let (t, d) = ((i / m) as f32, (i % m) as f32);
                    if test_control {
                        1.5 * (0.05 * t + 0.7 * k as f32 + 1.3 * d).sin()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

fn costs(file: &str, test_control: bool) -> (Vec<f32>, Vec<f32>) {
    let sc = paper_world(file);
    let problems: Vec<LocalProblem> = (0..sc.robots.len())
        .map(|k| LocalProblem::from_scenario(&sc, k))
        .collect();
    let controls = fixed_controls(&sc, test_control);
    let b = Broadcast::new(
        0,
        problems
            .iter()
            .zip(&controls)
            .map(|(p, u)| BroadcastEntry::new(p.name.clone(), p.footprint, p.rollout_poses(u)))
            .collect(),
    );
    let mut reference = Vec::new();
    let mut lanes = Vec::new();
    for (p, u) in problems.iter().zip(&controls) {
        let others = p.neighbours(&b);
        reference.push(p.candidate_cost(u, &others, &mut WorkCounts::default()));
        let mut buf = vec![0.0; u.len() * L];
        for (j, &x) in u.iter().enumerate() {
            buf[j * L..(j + 1) * L].fill(x);
        }
        lanes.push(lane_costs(p, &buf, &others, &mut WorkCounts::default())[0]);
    }
    (reference, lanes)
}

fn check(file: &str, test_control: bool, want: &[f32]) {
    let (reference, lanes) = costs(file, test_control);
    for (k, &w) in want.iter().enumerate() {
        for (kernel, got) in [("reference", reference[k]), ("lanes", lanes[k])] {
            // the reference's float32 sums, in another order: 2.3e-6 relative at worst
            assert!(
                (got - w).abs() <= 1e-5 * w.abs().max(1.0),
                "{file} test={test_control} robot {k} {kernel}: {got} vs {w}"
            );
        }
    }
}

#[test]
fn circ_swap_costs_match_reference() {
    check("circ_swap_2.ron", false, &[107525.5703, 107525.5703]);
    check("circ_swap_2.ron", true, &[373907.66, 75763.17]);
    check("circ_swap_4.ron", false, &[109506.30; 4]);
    check(
        "circ_swap_4.ron",
        true,
        &[390881.41, 191993.11, 162380.09, 386598.41],
    );
}

#[test]
fn rect_swap_costs_match_reference() {
    check("rect_swap_2.ron", false, &[51073.125, 51073.125]);
    check("rect_swap_2.ron", true, &[26141.174, 67247.672]);
    check("rect_swap_4.ron", false, &[51073.125; 4]);
    check(
        "rect_swap_4.ron",
        true,
        &[31160.627, 69164.430, 99973.469, 57441.762],
    );
}

#[test]
fn parking_costs_match_reference() {
    check("parking.ron", false, &[816.83704, 19683.834]);
    check("parking.ron", true, &[169965.77, 130419.05]);
}

#[test]
fn rush_hour_costs_match_reference() {
    check("rush_hour.ron", false, &[2.16734695, 0.0, 0.0, 0.0]);
    check(
        "rush_hour.ron",
        true,
        &[14.0848255, 7721.7397, 5651.6699, 18524.855],
    );
}

#[test]
fn multi_floor_costs_match_reference() {
    check("multi_floor_2.ron", false, &[1.18573403, 1.06421673]);
    check("multi_floor_2.ron", true, &[2.35230160, 4.28550577]);
    check(
        "multi_floor_4.ron",
        true,
        &[2.16398811, 2.68704820, 4.00568247, 3.75694275],
    );
    check(
        "multi_floor_4.ron",
        false,
        &[1.18573403, 1.58694577, 0.09105280, 5.20090055],
    );
}

/// The verdict of `validation::validate` on the rolled-out fixed controls of SPEC §12.2
/// (state seed 42, paper profile).
fn verdict(file: &str, test_control: bool) -> dmbd::validation::Validation {
    let sc = paper_world(file);
    let controls = fixed_controls(&sc, test_control);
    let states = dmbd::validation::rollout_team(&sc, &controls);
    let poses = dmbd::validation::team_poses(&sc, &states);
    dmbd::validation::validate(&sc, &poses, &dmbd::validation::final_speeds(&sc, &states))
}

/// SPEC §12.2's last column: the reference's `check_results` fails every row and counts
/// robot–robot collisions as *ordered* pairs per step (each contact twice), robot–obstacle
/// contacts not at all; `validate` counts unordered pairs once and obstacle contacts
/// separately (which the reference's success rule does not see: README, docs/reference.md).
#[test]
fn validation_gives_the_reference_verdicts_on_fixed_controls() {
    for file in [
        "circ_swap_2.ron",
        "circ_swap_4.ron",
        "rect_swap_2.ron",
        "rect_swap_4.ron",
        "multi_floor_2.ron",
        "multi_floor_4.ron",
        "parking.ron",
        "rush_hour.ron",
    ] {
        for test_control in [false, true] {
            let v = verdict(file, test_control);
            let reference_count = match (file, test_control) {
                ("rect_swap_4.ron", true) => 40,
                ("parking.ron", true) => 12,
                _ => 0,
            };
            assert!(
                !v.success,
                "{file} test={test_control}: the reference fails it"
            );
            assert_eq!(
                2 * v.collisions.robot_robot,
                reference_count,
                "{file} test={test_control}: {:?}",
                v.collisions
            );
        }
    }
}
