//! Tests of the networked plan that need no zenoh: the whole exchange over the in-memory
//! link, the robot's private state, and the decoder under arbitrary input.

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::faults::{Faults, FaultyLink};
use super::protocol::{
    Body, Checker, FinalReport, Header, Message, Resume, Update, VERSION, decode, encode,
    world_hash,
};
use super::robot::RobotNode;
use super::server::{ServerSpec, run_server};
use super::{Timing, link};
use crate::backend::cpu::{CpuBackend, Kernel};
use crate::math::Pose;
use crate::planner::Planner;
use crate::planner::dmbd::{Dmbd, DmbdOptions};
use crate::world::{self, Overrides, Scenario};

/// A small world with the settings a networked plan runs (so the in-process team plans
/// the same algorithm).
fn small(name: &str) -> Scenario {
    let mut sc = world::load(
        &world::resolve(name),
        3,
        &Overrides {
            samples: Some(32),
            steps: Some(6),
            horizon: None,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap();
    sc.settings = sc.settings.networked().0;
    sc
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
                body: Body::Update(Update {
                    poses: vec![
                        Pose {
                            x,
                            ..Pose::default()
                        };
                        sc.horizon
                    ],
                    controls: vec![0.0; sc.horizon * sc.robots[0].dynamics.control_dim()],
                }),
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
                    node.run(&be, &mut l, Timing::default(), None).unwrap()
                })
            })
            .collect();
        let out = run_server(&spec, &mut server, Timing::default(), Faults::default()).unwrap();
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
        assert_eq!(c.deadline_misses, 0);
        assert!(c.stale.iter().all(|&s| s == 0) && c.lost.is_empty());
        assert!(c.missing_finals.is_empty() && c.resumes == 0);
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

/// A robot that never joins fails the run with a clear error naming the silent robots.
#[test]
fn server_join_timeout_names_missing_robots() {
    let sc = small("rect_swap_2");
    let spec = ServerSpec::from_scenario(&sc, 9);
    let (mut server, _robots) = link::memory(sc.robots.len());
    let t = Timing {
        join: Duration::from_millis(50),
        ..Timing::default()
    };
    let e = run_server(&spec, &mut server, t, Faults::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("round 0") && e.contains(&sc.robots[0].name),
        "{e}"
    );
}

fn bits(v: &[Vec<f32>]) -> Vec<Vec<u32>> {
    v.iter()
        .map(|r| r.iter().map(|x| x.to_bits()).collect())
        .collect()
}

/// Start robot `k` of `sc` on `l` in a thread with its own one-thread backend.
fn spawn_robot<L: link::Link + Send + 'static>(
    sc: &Scenario,
    hash: u64,
    k: usize,
    mut l: L,
    t: Timing,
    crash_at: Option<usize>,
) -> JoinHandle<Result<super::robot::RobotOutcome, super::NetError>> {
    let node = RobotNode::from_scenario(sc.clone(), &sc.robots[k].name, sc.seed, hash).unwrap();
    std::thread::spawn(move || {
        let be = CpuBackend::with_kernel(1, Kernel::Lanes).unwrap();
        node.run(&be, &mut l, t, crash_at)
    })
}

/// 20 % of every process's messages dropped (server and robots): resends recover each
/// loss long before the deadline, so no robot is ever stale and the plan is bit-identical
/// to the in-process one.
#[test]
fn dropped_messages_are_resent_and_the_plan_is_unchanged() {
    let sc = small("circ_swap_4");
    let hash = world_hash("drop", sc.seed, &[]);
    let spec = ServerSpec::from_scenario(&sc, hash);
    let faults = Faults {
        drop: 0.2,
        ..Faults::default()
    };
    let t = Timing {
        resend: Duration::from_millis(5),
        server_timeout: Duration::from_secs(10),
        ..Timing::default()
    };
    let (server, robots) = link::memory(sc.robots.len());
    let handles: Vec<_> = robots
        .into_iter()
        .enumerate()
        .map(|(k, l)| {
            spawn_robot(
                &sc,
                hash,
                k,
                FaultyLink::new(l, faults, 1, k as u64),
                t,
                None,
            )
        })
        .collect();
    let mut server = FaultyLink::new(server, faults, 1, u64::MAX);
    let out = run_server(&spec, &mut server, t, faults).unwrap();
    for h in handles {
        h.join().unwrap().unwrap();
    }
    let served: Vec<Vec<f32>> = out.finals.iter().map(|f| f.controls.clone()).collect();
    assert_eq!(bits(&served), bits(&inproc_controls(&sc)));
    let c = &out.communication;
    assert!(c.injected.dropped > 0, "{:?}", c.injected);
    assert!(c.resent_messages > 0);
    assert_eq!(c.deadline_misses, 0);
    assert!(c.stale.iter().all(|&s| s == 0) && c.lost.is_empty());
    assert_eq!(c.faults, faults);
}

/// A robot that dies at step 2 is rebroadcast with its last known trajectory (stale) for
/// every later round, lost after `lost_after` missed rounds, and the others finish; its
/// plan is its last accepted controls.
#[test]
fn silent_robot_is_stale_then_lost_and_the_others_finish() {
    let sc = small("circ_swap_4");
    let hash = world_hash("lost", sc.seed, &[]);
    let spec = ServerSpec::from_scenario(&sc, hash);
    assert_eq!(spec.iterations, 5);
    // deadlines far above a round's compute, so only the dead robot ever misses one
    let t = Timing {
        deadline: Duration::from_millis(500),
        lost_after: 2,
        ..Timing::default()
    };
    let (mut server, robots) = link::memory(sc.robots.len());
    let handles: Vec<_> = robots
        .into_iter()
        .enumerate()
        .map(|(k, l)| spawn_robot(&sc, hash, k, l, t, (k == 1).then_some(2)))
        .collect();
    let out = run_server(&spec, &mut server, t, Faults::default()).unwrap();
    let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let name = &sc.robots[1].name;
    match &results[1] {
        Err(super::NetError::Crashed { robot, step }) => {
            assert_eq!((robot, *step), (name, 2));
        }
        other => panic!("{other:?}"),
    }
    for (k, r) in results.iter().enumerate() {
        assert_eq!(r.is_ok(), k != 1, "robot {k}: {r:?}");
    }
    let c = &out.communication;
    // it sent the update of round 2, then nothing: stale in rounds 3, 4, 5, lost in 4
    assert_eq!(c.stale, vec![0, 3, 0, 0]);
    assert_eq!(c.deadline_misses, 2);
    assert_eq!(
        c.lost,
        vec![super::server::RobotEvent {
            robot: name.clone(),
            step: 4
        }]
    );
    assert!(c.rejoined.is_empty());
    assert_eq!(c.missing_finals, vec![name.clone()]);
    let f = &out.finals[1];
    assert!(f.best_cost.is_nan() && f.counts == [0; 3]);
    assert_eq!(
        f.controls.len(),
        sc.horizon * sc.robots[1].dynamics.control_dim()
    );
    // the last known trajectory is the rollout of the last known controls
    let node = RobotNode::from_scenario(sc.clone(), name, sc.seed, hash).unwrap();
    assert_eq!(node.problem().rollout_poses(&f.controls), f.poses);
    assert!(
        out.finals
            .iter()
            .enumerate()
            .all(|(k, f)| k == 1 || !f.best_cost.is_nan())
    );
}

/// A robot process that dies and starts again after it was lost rejoins: the server
/// answers its first message with a resume (its last accepted controls and the latest
/// broadcast), it catches up and sends its final.
#[test]
fn restarted_robot_rejoins_from_the_current_step() {
    let sc = world::load(
        &world::resolve("circ_swap_4"),
        3,
        &Overrides {
            samples: Some(32),
            steps: Some(40),
            horizon: None,
            dmbd: None,
            no_arrive: false,
        },
    )
    .unwrap();
    let hash = world_hash("rejoin", sc.seed, &[]);
    let spec = ServerSpec::from_scenario(&sc, hash);
    let t = Timing {
        deadline: Duration::from_millis(400),
        lost_after: 2,
        ..Timing::default()
    };
    // one spare end: the restarted process's link
    let (server, mut robots) = link::memory(sc.robots.len() + 1);
    let mut spare = robots.pop().unwrap();
    let mut handles: Vec<_> = robots
        .into_iter()
        .enumerate()
        .map(|(k, l)| spawn_robot(&sc, hash, k, l, t, (k == 2).then_some(3)))
        .collect();
    // the server holds every send back 40 ms, so the plan outlasts the restart
    let slow = Faults {
        delay_ms: 40.0,
        ..Faults::default()
    };
    let mut server = FaultyLink::new(server, slow, 0, 0);
    let sc2 = sc.clone();
    let crashed = handles.remove(2);
    let restart = std::thread::spawn(move || {
        let e = crashed.join().unwrap();
        assert!(
            matches!(e, Err(super::NetError::Crashed { step: 3, .. })),
            "{e:?}"
        );
        // lost after two deadlines; come back later with a fresh subscription
        std::thread::sleep(Duration::from_millis(1200));
        while link::Link::recv(&mut spare, Duration::ZERO)
            .unwrap()
            .is_some()
        {}
        spawn_robot(&sc2, hash, 2, spare, t, None).join().unwrap()
    });
    let out = run_server(&spec, &mut server, t, slow).unwrap();
    for h in handles {
        h.join().unwrap().unwrap();
    }
    restart.join().unwrap().unwrap();
    let c = &out.communication;
    let name = &sc.robots[2].name;
    assert_eq!(c.lost.len(), 1, "{c:?}");
    // its update of round 3 came, rounds 4 and 5 did not
    assert_eq!((&c.lost[0].robot, c.lost[0].step), (name, 5));
    assert_eq!(c.rejoined.len(), 1, "{c:?}");
    assert!(c.rejoined[0].step > 5 && c.rejoined[0].step < spec.iterations);
    assert!(c.resumes >= 1);
    assert!(c.missing_finals.is_empty(), "{c:?}");
    assert!(!out.finals[2].best_cost.is_nan());
    assert!(c.stale[2] >= 2 && c.stale.iter().enumerate().all(|(k, &s)| k == 2 || s == 0));
}

/// A resume for another robot is ignored, one for this robot carries it forward.
#[test]
fn robot_takes_only_its_own_resume() {
    let sc = small("rect_swap_2");
    let hash = 5;
    let (mut server, mut robots) = link::memory(1);
    let h = spawn_robot(
        &sc,
        hash,
        0,
        robots.pop().unwrap(),
        Timing {
            server_timeout: Duration::from_secs(5),
            ..Timing::default()
        },
        None,
    );
    let recv = |s: &mut link::MemoryServer| loop {
        if let Some(b) = link::Link::recv(s, Duration::from_secs(5)).unwrap() {
            return decode(&b).unwrap();
        }
    };
    let first = recv(&mut server);
    assert_eq!(first.header.round, 0);
    let rows = vec![vec![Pose::default(); sc.horizon]; 2];
    let m = sc.horizon * sc.robots[0].dynamics.control_dim();
    let send = |s: &mut link::MemoryServer, robot, step| {
        let msg = Message {
            header: Header {
                version: VERSION,
                world: hash,
                round: 3,
                robot,
            },
            body: Body::Resume(Resume {
                step,
                controls: vec![0.0; m],
                rows: rows.clone(),
            }),
        };
        link::Link::send(s, encode(&msg)).unwrap();
    };
    // robot 1's resume: not for us; then ours, at step 3 with the broadcast of round 3
    send(&mut server, 1, 3);
    send(&mut server, 0, 3);
    let next = loop {
        let m = recv(&mut server);
        if m.header.round != 0 {
            break m;
        }
    };
    // one step (3) from the resumed iterate: the update of round 4
    assert_eq!(next.header.round, 4);
    let done = Message {
        header: Header {
            version: VERSION,
            world: hash,
            round: 5,
            robot: 0,
        },
        body: Body::Done,
    };
    link::Link::send(&mut server, encode(&done)).unwrap();
    let out = h.join().unwrap().unwrap();
    assert_eq!(out.resumed, 1);
    assert_eq!(out.counts.rollouts, 32, "one denoising step of 32 samples");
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
    // the last round (2) is the finals'
    let last = |robot| Header {
        round: 2,
        ..h(robot)
    };
    vec![
        Message {
            header: h(0),
            body: Body::Update(Update {
                poses: poses.clone(),
                controls: vec![0.25; 10],
            }),
        },
        Message {
            header: last(1),
            body: Body::Final(FinalReport {
                poses: poses.clone(),
                controls: vec![0.5; 10],
                counts: [1, 2, 3],
                best_cost: 1.0,
                resends: 0,
                dropped: 1,
                delayed: 2,
                waits_s: vec![0.01],
            }),
        },
        Message {
            header: h(0),
            body: Body::Broadcast(vec![poses.clone(), poses.clone()]),
        },
        Message {
            header: h(0),
            body: Body::Done,
        },
        Message {
            header: h(1),
            body: Body::Resume(Resume {
                step: 1,
                controls: vec![-0.5; 10],
                rows: vec![poses.clone(), poses.clone()],
            }),
        },
        // well formed, wrong shapes: the checkers must reject these and their mutations
        Message {
            header: h(1),
            body: Body::Update(Update {
                poses: vec![Pose::default(); 4],
                controls: vec![0.0; 10],
            }),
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
    let mut server = Checker::new(7, 5, vec![10, 10], 2);
    let mut robot = Checker::new(7, 5, vec![10, 10], 2);
    robot.me = Some(1);
    let (mut passed, mut seen) = (0u64, 0u64);
    // accepted messages by kind: update, final, broadcast, done, resume
    let mut kinds = [0u64; 5];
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
        // the encoding is canonical: whatever decodes encodes back to the same bytes
        if let Ok(m) = decode(&bytes) {
            assert_eq!(encode(&m), bytes);
        }
        for (c, p) in [(&mut server, 0), (&mut robot, 1)] {
            seen += 1;
            let before = c.rejected.total();
            let a = if p == 0 {
                c.robot_message(&bytes, 2)
            } else {
                // a robot that needs round 1 or already round 2 (then round 1 is past)
                c.server_message(&bytes, rng.random_range(1..=2))
            };
            let ok = a.is_some();
            if let Some(a) = a {
                kinds[match a.body {
                    Body::Update(_) => 0,
                    Body::Final(_) => 1,
                    Body::Broadcast(_) => 2,
                    Body::Done => 3,
                    Body::Resume(_) => 4,
                }] += 1;
            }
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
        r.non_finite > 0 && r.unknown_robot > 0 && r.future_step > 0 && r.unexpected > 0,
        "{r:?}"
    );
    let r = robot.rejected;
    assert!(r.past_step > 0 && r.shape > 0 && r.non_finite > 0, "{r:?}");
    // every message kind went through the checkers (intact or mutated harmlessly)
    assert!(kinds.iter().all(|&k| k > 0), "{kinds:?}");
}
