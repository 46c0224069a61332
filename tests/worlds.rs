//! World files: the committed `worlds/*.ron` load, equal the generator output, and their
//! seeded initial conditions reproduce the reference generators
//! (`tests/data/initial_conditions.json`, a copy of the reference's precomputed values).

// Golden values are quoted digit for digit from SPEC §12.1.
#![allow(clippy::excessive_precision)]

use std::path::{Path, PathBuf};

use dmbd::dynamics::Dynamics;
use dmbd::world::{Scenario, families, load, parse};
use serde_json::Value;

fn worlds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds")
}

fn world_path(name: &str) -> PathBuf {
    worlds_dir().join(name)
}

fn ron_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(worlds_dir())
        .expect("worlds/ exists")
        .map(|e| e.expect("readable dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    v
}

fn reference() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/initial_conditions.json");
    let text = std::fs::read_to_string(&path).expect("tests/data/initial_conditions.json");
    serde_json::from_str(&text).expect("valid JSON")
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .expect("array of rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        })
        .collect()
}

fn load_seed(name: &str, seed: u64) -> Scenario {
    let path = world_path(name);
    load(&path, seed, &Default::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Compares one value; records a message on mismatch.
struct Checker {
    failures: Vec<String>,
    compared: usize,
    max_err: f64,
}

impl Checker {
    fn new() -> Self {
        Checker {
            failures: Vec::new(),
            compared: 0,
            max_err: 0.0,
        }
    }

    fn value(&mut self, what: &str, got: f32, want: f64, angle: bool) {
        let err = (got as f64 - want).abs();
        let tol = if angle {
            1e-4f64.max(2e-4 * want.abs())
        } else {
            1e-4
        };
        self.compared += 1;
        self.max_err = self.max_err.max(err);
        if err.is_nan() || err > tol {
            self.failures.push(format!(
                "{what}: got {got}, reference {want} (error {err:e})"
            ));
        }
    }

    /// A robot's start against a reference row `[x, y, theta, v]` or `[x, y, z, theta, v]`.
    fn start(&mut self, what: &str, sc: &Scenario, k: usize, row: &[f64]) {
        let r = &sc.robots[k];
        let s = &r.start;
        match (r.dynamics, row.len()) {
            (Dynamics::ElevatorBicycle { .. }, 5) => {
                for (i, (name, angle)) in [
                    ("x", false),
                    ("y", false),
                    ("z", false),
                    ("theta", true),
                    ("v", false),
                ]
                .into_iter()
                .enumerate()
                {
                    self.value(&format!("{what} start.{name}"), s[i], row[i], angle);
                }
            }
            (_, 5) => {
                // Ground robots have a 4-entry state; z is their floor.
                self.value(&format!("{what} start.x"), s[0], row[0], false);
                self.value(&format!("{what} start.y"), s[1], row[1], false);
                self.value(&format!("{what} floor"), r.floor, row[2], false);
                self.value(&format!("{what} start.theta"), s[2], row[3], true);
                self.value(&format!("{what} start.v"), s[3], row[4], false);
            }
            (_, 4) => {
                for (i, (name, angle)) in
                    [("x", false), ("y", false), ("theta", true), ("v", false)]
                        .into_iter()
                        .enumerate()
                {
                    self.value(&format!("{what} start.{name}"), s[i], row[i], angle);
                }
            }
            (d, n) => panic!(
                "{what}: unexpected {} robot with a {n}-entry reference row",
                d.kind()
            ),
        }
    }

    /// A robot's goal against a reference `[x, y]` or `[x, y, z]`.
    fn goal(&mut self, what: &str, sc: &Scenario, k: usize, want: &[f64]) {
        let Some(g) = sc.robots[k].goal else {
            self.failures.push(format!("{what}: no goal"));
            return;
        };
        for (i, name) in ["x", "y", "z"].iter().enumerate().take(want.len()) {
            self.value(&format!("{what} goal.{name}"), g[i], want[i], false);
        }
    }
}

fn seeds() -> Vec<u64> {
    (0..50).collect()
}

#[test]
fn every_world_file_parses_and_loads() {
    let files = ron_files();
    assert!(!files.is_empty(), "no worlds/*.ron");
    for (name, _) in families::all() {
        assert!(
            world_path(&name).exists(),
            "worlds/{name} is missing: run `cargo run --example generate_worlds`"
        );
    }
    for path in files {
        for seed in 0..=5 {
            if let Err(e) = load(&path, seed, &Default::default()) {
                panic!("{} (seed {seed}): {e}", path.display());
            }
        }
    }
}

#[test]
fn committed_files_equal_the_generator_output() {
    for (name, world) in families::all() {
        let path = world_path(&name);
        let committed =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let generated = families::file_text(&world);
        assert!(
            committed == generated,
            "worlds/{name} differs from the generator output: run `cargo run --example generate_worlds`"
        );
        let back = parse(&committed, &name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            back, world,
            "worlds/{name} does not parse back to the generated world"
        );
        assert_eq!(
            format!("{}.ron", world.name),
            name,
            "world name is the file stem"
        );
    }
}

#[test]
fn multi_floor_is_multi_floor_10() {
    let all = families::all();
    let get = |n: &str| {
        all.iter()
            .find(|(name, _)| name == n)
            .map(|(_, w)| w.clone())
            .expect(n)
    };
    let mut a = get("multi_floor.ron");
    a.name = "multi_floor_10".into();
    assert_eq!(a, get("multi_floor_10.ron"));
}

#[test]
fn deterministic_worlds_ignore_the_seed() {
    for name in ["circ_swap_6.ron", "rect_swap_6.ron"] {
        let a = load_seed(name, 0);
        let b = load_seed(name, 17);
        assert!(!a.randomized);
        assert_eq!(a.robots, b.robots, "{name}");
    }
}

#[test]
fn parking_initial_conditions_match_the_reference() {
    let data = reference();
    let mut c = Checker::new();
    for seed in seeds() {
        let sc = load_seed("parking.ron", seed);
        let entry = &data["parking"][seed.to_string()];
        let (states, goals) = (rows(&entry["states"]), rows(&entry["goals"]));
        assert_eq!(states.len(), sc.robots.len());
        for k in 0..sc.robots.len() {
            let what = format!("parking seed {seed} robot {}", sc.robots[k].name);
            c.start(&what, &sc, k, &states[k]);
            c.goal(&what, &sc, k, &goals[k]);
        }
    }
    assert!(
        c.failures.is_empty(),
        "{} of {} values differ:\n{}",
        c.failures.len(),
        c.compared,
        c.failures.join("\n")
    );
    eprintln!(
        "parking: {} values over 50 seeds match (max error {:e})",
        c.compared, c.max_err
    );
}

#[test]
fn rush_hour_initial_conditions_match_the_reference() {
    let data = reference();
    let mut c = Checker::new();
    for seed in seeds() {
        let sc = load_seed("rush_hour.ron", seed);
        let entry = &data["rush_hour"][seed.to_string()];
        let (states, goals) = (rows(&entry["states"]), rows(&entry["goals"]));
        assert_eq!(states.len(), sc.robots.len());
        for k in 0..sc.robots.len() {
            let what = format!("rush_hour seed {seed} robot {}", sc.robots[k].name);
            c.start(&what, &sc, k, &states[k]);
            // The reference gives every car the goal (16, 8); only car 0's is used (SPEC §7.5).
            if k == 0 {
                c.goal(&what, &sc, k, &goals[k]);
            } else {
                assert!(sc.robots[k].goal.is_none(), "{what}: cars 1-3 have no goal");
            }
        }
    }
    assert!(
        c.failures.is_empty(),
        "{} of {} values differ:\n{}",
        c.failures.len(),
        c.compared,
        c.failures.join("\n")
    );
    eprintln!(
        "rush_hour: {} values over 50 seeds match (max error {:e})",
        c.compared, c.max_err
    );
}

#[test]
fn multi_floor_initial_conditions_match_the_reference() {
    let data = reference();
    let mut c = Checker::new();
    for n in [2, 4, 6, 8, 10] {
        for seed in seeds() {
            let sc = load_seed(&format!("multi_floor_{n}.ron"), seed);
            let entry = &data["multi_floor"][format!("N{n}")][seed.to_string()];
            let (states, goals) = (rows(&entry["states"]), rows(&entry["goals"]));
            assert_eq!(states.len(), n);
            for k in 0..n {
                let what = format!("multi_floor N{n} seed {seed} robot {}", sc.robots[k].name);
                c.start(&what, &sc, k, &states[k]);
                c.goal(&what, &sc, k, &goals[k]);
            }
        }
    }
    assert!(
        c.failures.is_empty(),
        "{} of {} values differ:\n{}",
        c.failures.len(),
        c.compared,
        c.failures.join("\n")
    );
    eprintln!(
        "multi_floor: {} values over 5 team sizes x 50 seeds match (max error {:e})",
        c.compared, c.max_err
    );
}

#[test]
fn spec_golden_initial_conditions() {
    // SPEC §12.1, seed 42 and seed 0 spot values.
    let sc = load_seed("parking.ron", 42);
    let s = sc.robots[1].start;
    for (got, want) in s.iter().zip([0.907824f32, 22.957481, 4.192397, 0.0]) {
        assert!((got - want).abs() < 1e-5, "parking seed 42: {s:?}");
    }
    let sc = load_seed("rush_hour.ron", 0);
    let got = [
        sc.robots[1].start[1],
        sc.robots[2].start[0],
        sc.robots[3].start[1],
    ];
    for (g, w) in got.iter().zip([5.940037f32, 5.827562, 4.233018]) {
        assert!((g - w).abs() < 1e-5, "rush_hour seed 0: {got:?}");
    }
    let sc = load_seed("multi_floor_2.ron", 0);
    let g0 = sc.robots[0].goal.expect("goal");
    assert!(
        (g0[0] - 5.478467).abs() < 1e-5 && (g0[1] + 9.208531).abs() < 1e-5 && g0[2] == 5.0,
        "{g0:?}"
    );
    let g1 = sc.robots[1].goal.expect("goal");
    assert!(
        (g1[0] - 4.265431).abs() < 1e-5 && (g1[1] - 9.179862).abs() < 1e-5 && g1[2] == 0.0,
        "{g1:?}"
    );
}

#[test]
fn swap_starts_match_spec_golden_values() {
    use std::f32::consts::{FRAC_PI_2, PI};
    let sc = load_seed("circ_swap_4.ron", 42);
    let p: Vec<(f32, f32)> = sc.robots.iter().map(|r| (r.start[0], r.start[1])).collect();
    assert_eq!(
        p,
        vec![
            (17.5, 0.0),
            (-7.6494928e-07, 17.5),
            (-17.5, -1.5298986e-06),
            (2.0868541e-07, -17.5)
        ]
    );
    // SPEC §12.1 writes the headings of robots 1 and 3 as ∓π/2; the correctly rounded
    // float32 atan2 is one ulp inside them (|θ| = 1.5707963), hence the tolerance.
    let sc = load_seed("rect_swap_4.ron", 42);
    let want = [
        [25.0, 0.0, -PI],
        [-1.0927847e-06, 25.0, -FRAC_PI_2],
        [-25.0, -2.1855694e-06, 8.7422777e-08],
        [2.9812202e-07, -25.0, FRAC_PI_2],
    ];
    for (r, w) in sc.robots.iter().zip(want) {
        assert_eq!([r.start[0], r.start[1]], [w[0], w[1]], "{}", r.name);
        assert!(
            (r.start[2] - w[2]).abs() <= 2e-7,
            "{}: heading {} vs {}",
            r.name,
            r.start[2],
            w[2]
        );
    }
    assert_eq!(
        sc.robots[0].start[2], -PI,
        "robot 0 faces exactly -π (SPEC §13 item 30)"
    );
}
