//! Tests of the networked plan that need no zenoh: the whole exchange over the in-memory
//! link, the robot's private state, and the decoder under arbitrary input.

use std::sync::Arc;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::protocol::{
    Body, Checker, FinalReport, Header, Message, VERSION, decode, encode, world_hash,
};
use super::robot::RobotNode;
use super::server::{ServerSpec, run_server};
use super::{Timing, link};
use crate::backend::cpu::{CpuBackend, Kernel};
use crate::math::Pose;
use crate::planner::Planner;
use crate::planner::dmbd::{Dmbd, DmbdOptions};
use crate::world::{self, Overrides, Scenario};

fn small(name: &str) -> Scenario {
    world::load(
        &world::resolve(name),
        3,
        &Overrides {
            samples: Some(32),
            steps: Some(6),
            horizon: None,
        },
    )
    .unwrap()
}

fn inproc_controls(sc: &Scenario) -> Vec<Vec<f32>> {
    let backend = Arc::new(CpuBackend::with_kernel(2, Kernel::Lanes).unwrap());
    let mut p = Dmbd::new(
        sc,
        backend,
        DmbdOptions {
            seed: sc.seed,
            history_every: 0,
        },
    );
    for _ in 0..p.iterations() {
        p.step();
    }
    p.controls()
}

/// Server and robots as threads over the in-memory link, every robot with its own
/// one-thread CPU backend: the plan is bit-identical to the in-process team's, also with a
/// hostile peer sending bad messages.
#[test]
fn memory_link_plan_equals_inproc_plan() {
    for name in ["circ_swap_4", "rect_swap_2"] {
        let sc = small(name);
        let hash = world_hash(name, sc.seed, &[]);
        let spec = ServerSpec::from_scenario(&sc, hash);
        let (mut server, mut robots) = link::memory(sc.robots.len() + 1);
        // a hostile peer on the robots' side: garbage, another world, an unknown id, a
        // future round, a NaN trajectory; the server counts them and plans on unharmed
        let mut hostile = robots.pop().unwrap();
        let bad = |world, robot, round, x: f32| {
            encode(&Message {
                header: Header {
                    version: VERSION,
                    world,
                    round,
                    robot,
                },
                body: Body::Update(vec![
                    Pose {
                        x,
                        ..Pose::default()
                    };
                    sc.horizon
                ]),
            })
        };
        for b in [
            b"not a message".to_vec(),
            bad(hash ^ 1, 0, 0, 0.0),
            bad(hash, 99, 0, 0.0),
            bad(hash, 0, 1000, 0.0),
            bad(hash, 1, 0, f32::NAN),
        ] {
            link::Link::send(&mut hostile, b).unwrap();
        }
        let handles: Vec<_> = robots
            .into_iter()
            .zip(&sc.robots)
            .map(|(mut l, r)| {
                let node = RobotNode::from_scenario(sc.clone(), &r.name, sc.seed, hash).unwrap();
                std::thread::spawn(move || {
                    let be = CpuBackend::with_kernel(1, Kernel::Lanes).unwrap();
                    node.run(&be, &mut l, Timing::default()).unwrap()
                })
            })
            .collect();
        let out = run_server(&spec, &mut server, Timing::default()).unwrap();
        let robot_controls: Vec<Vec<f32>> = handles
            .into_iter()
            .map(|h| h.join().unwrap().controls)
            .collect();
        let served: Vec<Vec<f32>> = out.finals.iter().map(|f| f.controls.clone()).collect();
        let bits = |v: &[Vec<f32>]| -> Vec<Vec<u32>> {
            v.iter()
                .map(|r| r.iter().map(|x| x.to_bits()).collect())
                .collect()
        };
        let want = inproc_controls(&sc);
        assert_eq!(bits(&served), bits(&want), "{name}");
        assert_eq!(bits(&robot_controls), bits(&want), "{name}");
        let c = &out.communication;
        assert_eq!(c.rounds, spec.iterations + 1);
        let r = c.rejected;
        assert_eq!(
            [
                r.malformed,
                r.world,
                r.unknown_robot,
                r.future_step,
                r.non_finite
            ],
            [1; 5],
            "{r:?}"
        );
        assert_eq!(r.total(), 5);
        drop(hostile);
        // an update is the header, a count and T poses of 4 f32
        assert!(c.bytes_per_robot_per_step >= (23 + 4 + 16 * sc.horizon) as f64);
        assert!(c.total_bytes > 0);
    }
}

/// A robot process keeps its own objective only: the other robots' goals (private, in
/// their cost terms' reach) are nowhere in its state.
#[test]
fn robot_node_holds_no_other_robots_objective() {
    let mut sc = small("circ_swap_4");
    // mark every robot's goal with a number found nowhere else
    for (i, r) in sc.robots.iter_mut().enumerate() {
        r.goal = Some([1234.5 + i as f32, -987.25, 0.0]);
    }
    for k in 0..sc.robots.len() {
        let name = sc.robots[k].name.clone();
        let node = RobotNode::from_scenario(sc.clone(), &name, 0, 1).unwrap();
        assert_eq!(node.id(), k);
        assert_eq!(node.problem().costs, sc.robots[k].costs);
        let state = format!("{node:?}");
        for j in 0..sc.robots.len() {
            let mark = format!("{}", 1234.5 + j as f32);
            assert_eq!(state.contains(&mark), j == k, "robot {k} sees goal {j}");
        }
    }
    let err = RobotNode::from_scenario(sc, "nobody", 0, 1).unwrap_err();
    assert!(err.to_string().contains("no robot named"));
}

/// A deadline miss fails the run with a clear error naming the silent robots.
#[test]
fn server_deadline_names_missing_robots() {
    let sc = small("rect_swap_2");
    let spec = ServerSpec::from_scenario(&sc, 9);
    let (mut server, _robots) = link::memory(sc.robots.len());
    let t = Timing {
        deadline: std::time::Duration::from_millis(50),
        ..Timing::default()
    };
    let e = run_server(&spec, &mut server, t).unwrap_err().to_string();
    assert!(
        e.contains("round 0") && e.contains(&sc.robots[0].name),
        "{e}"
    );
}

fn valid_messages() -> Vec<Message> {
    let poses: Vec<Pose> = (0..5)
        .map(|i| Pose {
            x: i as f32,
            y: 0.5,
            theta: -0.25,
            z: 0.0,
        })
        .collect();
    let h = |robot| Header {
        version: VERSION,
        world: 7,
        round: 1,
        robot,
    };
    vec![
        Message {
            header: h(0),
            body: Body::Update(poses.clone()),
        },
        Message {
            header: h(1),
            body: Body::Final(FinalReport {
                poses: poses.clone(),
                controls: vec![0.5; 10],
                counts: [1, 2, 3],
                best_cost: 1.0,
                resends: 0,
                waits_s: vec![0.01],
            }),
        },
        Message {
            header: h(0),
            body: Body::Broadcast(vec![poses.clone(), poses]),
        },
        Message {
            header: h(0),
            body: Body::Done,
        },
        // well formed, wrong shapes: the checkers must reject these and their mutations
        Message {
            header: h(1),
            body: Body::Update(vec![Pose::default(); 4]),
        },
        Message {
            header: h(0),
            body: Body::Broadcast(vec![vec![Pose::default(); 5]]),
        },
    ]
}

/// Property test: arbitrary bytes and random mutations of valid messages never panic
/// the decoder or the checkers, and every message either passes or is counted.
#[test]
fn decoder_survives_arbitrary_and_mutated_input() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x5eed);
    let valid: Vec<Vec<u8>> = valid_messages().iter().map(encode).collect();
    let mut server = Checker::new(7, 5, vec![10, 10]);
    let mut robot = Checker::new(7, 5, vec![10, 10]);
    let (mut passed, mut seen) = (0u64, 0u64);
    for i in 0..60_000 {
        let bytes: Vec<u8> = if i % 3 == 0 {
            let n = rng.random_range(0..200);
            (0..n).map(|_| rng.random()).collect()
        } else {
            let mut b = valid[rng.random_range(0..valid.len())].clone();
            for _ in 0..rng.random_range(1..6) {
                match rng.random_range(0..4) {
                    0 if !b.is_empty() => {
                        let j = rng.random_range(0..b.len());
                        b[j] = rng.random();
                    }
                    1 if !b.is_empty() => {
                        let j = rng.random_range(0..b.len());
                        b.truncate(j);
                    }
                    2 => b.push(rng.random()),
                    _ if b.len() >= 4 => {
                        // overwrite a random 4-byte word with a NaN, ∞ or a huge count
                        let j = rng.random_range(0..b.len() - 3);
                        let w = [f32::NAN.to_bits(), f32::INFINITY.to_bits(), u32::MAX, 3]
                            [rng.random_range(0..4)];
                        b[j..j + 4].copy_from_slice(&w.to_le_bytes());
                    }
                    _ => {}
                }
            }
            b
        };
        let _ = decode(&bytes);
        for (c, p) in [(&mut server, 0), (&mut robot, 1)] {
            seen += 1;
            let before = c.rejected.total();
            let ok = if p == 0 {
                c.robot_message(&bytes, 1).is_some()
            } else {
                c.server_message(&bytes, 1).is_some()
            };
            passed += u64::from(ok);
            assert_eq!(c.rejected.total(), before + u64::from(!ok));
        }
    }
    let rejected = server.rejected.total() + robot.rejected.total();
    assert_eq!(passed + rejected, seen);
    // every kind of rejection shows up
    let r = server.rejected;
    assert!(
        r.malformed > 0 && r.version > 0 && r.world > 0 && r.shape > 0,
        "{r:?}"
    );
    assert!(
        r.non_finite > 0 && r.unknown_robot > 0 && r.future_step > 0,
        "{r:?}"
    );
}
