//! ROS 2 interoperability (feature `ros2`): MCAP recordings read back by the `mcap` crate
//! here and by independent Python decoders (`tests/ros_mcap.py`: mcap-ros2-support and
//! rosbags' ROS 2 Jazzy definitions), and `dmbd ros2` talking to Eclipse Cyclone DDS
//! (`tests/ros_live.py`) on loopback.
//!
//! The Python checks need an interpreter with `mcap`, `mcap-ros2-support`, `rosbags` and
//! `cyclonedds`: `DMBD_ROS_PYTHON` (which `.ci/run` sets, so CI always runs them), else
//! `target/ros-venv/bin/python`; with neither they say they skipped.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{dmbd, tmpdir};

/// The interpreter for the Python checks, or None (skip) when none is set up. A
/// `DMBD_ROS_PYTHON` that is set must work.
fn ros_python() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("DMBD_ROS_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ros-venv/bin/python");
    if venv.exists() {
        return Some(venv);
    }
    println!("skipped: no DMBD_ROS_PYTHON and no target/ros-venv (see .ci/run)");
    None
}

fn ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(1),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A small closed-loop `replan` run (trial 0 records its replanning cycles).
const REPLAN: &[&str] = &[
    "replan",
    "circ_swap_2.ron",
    "--trials",
    "1",
    "--samples",
    "64",
    "--steps",
    "10",
    "--every",
    "20",
    "--replan-steps",
    "4",
];

/// Equal as an `f32` printed in JSON and the same `f32` widened (within a float's
/// half-ulp, relative).
#[cfg(feature = "ros2")]
fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * b.abs().max(1.0)
}

/// Record `args` (a `world` or `replan` command line) into `dir/run.mcap`.
fn record(dir: &Path, args: &[&str]) -> PathBuf {
    let f = dir.join("run.mcap");
    let mut a: Vec<&str> = args.to_vec();
    let fs = f.to_str().unwrap().to_string();
    let ds = dir.join("out").to_str().unwrap().to_string();
    a.extend(["--mcap", &fs, "--out", &ds]);
    let o = dmbd(&a);
    ok(&o, &format!("{args:?}"));
    f
}

#[cfg(feature = "ros2")]
mod rust_reader {
    use super::*;
    use dmbd::ros::msgs::{MarkerArray, Path as RosPath, PoseStamped, TfMessage, from_cdr};
    use std::collections::BTreeMap;

    /// Every message of `file` by topic: (schema name, log time, data).
    fn read(file: &Path) -> BTreeMap<String, Vec<(String, u64, Vec<u8>)>> {
        let bytes = std::fs::read(file).unwrap();
        let mut by: BTreeMap<String, Vec<(String, u64, Vec<u8>)>> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.message_encoding, "cdr");
            let s = m
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            assert_eq!(s.encoding, "ros2msg");
            by.entry(m.channel.topic.clone()).or_default().push((
                s.name.clone(),
                m.log_time,
                m.data.to_vec(),
            ));
        }
        by
    }

    fn json(dir: &Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/report.json")).unwrap())
            .unwrap()
    }

    #[test]
    fn a_multi_floor_recording_reads_back_with_the_mcap_crate_and_matches_the_report() {
        let dir = tmpdir("mf");
        let f = record(
            &dir,
            &[
                "world",
                "multi_floor_2.ron",
                "--samples",
                "64",
                "--steps",
                "20",
                "--threads",
                "2",
            ],
        );
        let by = read(&f);
        let r = json(&dir);
        let names: Vec<String> = r["robot_names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap().to_string())
            .collect();
        let horizon = r["horizon"].as_u64().unwrap() as usize;
        // dt as its shortest decimal, as the stamps use it
        let dt: f64 = (r["dt"].as_f64().unwrap() as f32)
            .to_string()
            .parse()
            .unwrap();
        let exec = &r["execution"]["poses"];
        let mut topics = vec!["/dmbd/markers".to_string(), "/tf".to_string()];
        for n in &names {
            for t in ["plan", "plan/pose", "executed", "executed/pose"] {
                topics.push(format!("/{n}/{t}"));
            }
        }
        topics.sort();
        assert_eq!(by.keys().cloned().collect::<Vec<_>>(), topics);
        let t0 = by["/dmbd/markers"][0].1;
        for (k, n) in names.iter().enumerate() {
            let (ty, _, data) = &by[&format!("/{n}/plan")][0];
            assert_eq!(ty, "nav_msgs/msg/Path");
            let path: RosPath = from_cdr(data).unwrap();
            assert_eq!(path.poses.len(), horizon + 1);
            let tr = &r["trajectories"][k];
            let col = |name: &str| {
                tr["state_names"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .position(|n| n == name)
            };
            let (cx, cy, cth) = (col("x").unwrap(), col("y").unwrap(), col("theta").unwrap());
            for (t, p) in path.poses.iter().enumerate() {
                let s: Vec<f64> = tr["states"][t]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                // z: the ElevatorBicycle's state, else the robot's floor (the scene's z)
                let z = col("z")
                    .map_or_else(|| r["scene"]["poses"][k][t][3].as_f64().unwrap(), |c| s[c]);
                assert!(near(p.pose.position.x, s[cx]), "{n} step {t}");
                assert!(near(p.pose.position.y, s[cy]), "{n} step {t}");
                assert!((p.pose.position.z - z).abs() < 1e-3, "{n} step {t}");
                let y = p.pose.orientation.yaw();
                assert!(y > -std::f64::consts::PI && y <= std::f64::consts::PI);
                let d = (y - s[cth]).rem_euclid(std::f64::consts::TAU);
                assert!(
                    d.min(std::f64::consts::TAU - d) < 1e-6,
                    "{n} step {t}: yaw {y} vs {}",
                    s[cth]
                );
                assert_eq!(p.header.frame_id, "map");
                let dt_ns = (t as f64 * dt * 1e9).round() as u64;
                assert_eq!(p.header.stamp.nanos(), t0 + dt_ns, "{n} step {t}");
            }
            let poses = &by[&format!("/{n}/executed/pose")];
            assert_eq!(poses.len(), horizon + 1);
            for (t, (_, log, data)) in poses.iter().enumerate() {
                let p: PoseStamped = from_cdr(data).unwrap();
                let e = &exec[k][t];
                assert!(near(p.pose.position.x, e[0].as_f64().unwrap()));
                assert!(near(p.pose.position.y, e[1].as_f64().unwrap()));
                assert!(near(p.pose.position.z, e[3].as_f64().unwrap()));
                assert_eq!(*log, p.header.stamp.nanos());
            }
        }
        let tf = &by["/tf"];
        assert_eq!(tf.len(), horizon + 1);
        let last: TfMessage = from_cdr(&tf[horizon].2).unwrap();
        assert_eq!(last.transforms.len(), names.len());
        for (k, t) in last.transforms.iter().enumerate() {
            assert_eq!(t.header.frame_id, "map");
            assert_eq!(t.child_frame_id, format!("{}/base_link", names[k]));
            let e = &exec[k][horizon];
            assert!(near(t.transform.translation.x, e[0].as_f64().unwrap()));
        }
        let m: MarkerArray = from_cdr(&by["/dmbd/markers"][0].2).unwrap();
        let count = |ns: &str| m.markers.iter().filter(|k| k.ns == ns).count();
        assert_eq!(
            count("obstacles"),
            r["scene"]["obstacles"].as_array().unwrap().len()
        );
        assert_eq!(count("footprints"), names.len());
        // two floors: each elevator zone on each
        assert_eq!(
            count("elevators"),
            2 * r["scene"]["elevators"].as_array().unwrap().len()
        );
    }

    #[test]
    fn a_plan_without_execution_records_no_executed_topics_and_tf_follows_the_plan() {
        let dir = tmpdir("noexec");
        let f = record(
            &dir,
            &[
                "world",
                "circ_swap_2.ron",
                "--samples",
                "64",
                "--steps",
                "10",
                "--execute",
                "none",
            ],
        );
        let by = read(&f);
        assert!(
            by.keys().all(|t| !t.contains("executed")),
            "{:?}",
            by.keys()
        );
        let plan: RosPath = from_cdr(&by["/r0/plan"][0].2).unwrap();
        let tf: TfMessage = from_cdr(&by["/tf"][3].2).unwrap();
        assert_eq!(
            tf.transforms[0].transform.translation.x,
            plan.poses[3].pose.position.x
        );
    }

    #[test]
    fn a_closed_loop_replan_records_every_cycle() {
        let dir = tmpdir("replan");
        let f = dir.join("run.mcap");
        let out = dir.join("out");
        let mut args = REPLAN.to_vec();
        args.extend([
            "--mcap",
            f.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let o = dmbd(&args);
        ok(&o, "replan");
        let by = read(&f);
        let r: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("out/trial0/report.json")).unwrap(),
        )
        .unwrap();
        let cycles = r["replanning"]["cycles"].as_array().unwrap();
        assert!(!cycles.is_empty());
        assert_eq!(by["/r0/replan"].len(), cycles.len());
        let first: RosPath = from_cdr(&by["/r0/replan"][0].2).unwrap();
        let start = cycles[0]["start_step"].as_u64().unwrap() as usize;
        assert_eq!(
            first.poses.len(),
            r["horizon"].as_u64().unwrap() as usize + 1 - start
        );
    }
}

#[test]
fn mcap_of_a_directory_is_refused_before_planning() {
    let dir = tmpdir("bad");
    let o = dmbd(&["world", "circ_swap_2.ron", "--mcap", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    if cfg!(feature = "ros2") {
        assert!(
            err.contains("--mcap") && err.contains("is a directory"),
            "{err}"
        );
    } else {
        assert!(err.contains("without the `ros2` feature"), "{err}");
    }
}

#[test]
fn recordings_pass_the_independent_python_decoders() {
    if !cfg!(feature = "ros2") {
        return;
    }
    let Some(py) = ros_python() else { return };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros_mcap.py");
    let runs: &[(&str, &[&str], &str)] = &[
        // the acceptance command, at full size
        ("mf", &["world", "multi_floor.ron"], "out/report.json"),
        (
            "pk",
            &[
                "world",
                "parking.ron",
                "--samples",
                "128",
                "--steps",
                "20",
                "--attempts",
                "1",
            ],
            "out/report.json",
        ),
        (
            "c4",
            &[
                "world",
                "circ_swap_4.ron",
                "--samples",
                "64",
                "--steps",
                "10",
                "--execute",
                "none",
            ],
            "out/report.json",
        ),
        ("rp", REPLAN, "out/trial0/report.json"),
    ];
    for (name, args, report) in runs {
        let dir = tmpdir(name);
        let f = record(&dir, args);
        let o = Command::new(&py)
            .arg(&script)
            .arg(&f)
            .arg(dir.join(report))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{name}: {}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        println!("{name}: {}", String::from_utf8_lossy(&o.stdout).trim());
    }
}

#[test]
fn ros2_node_serves_plans_and_takes_goals_from_cyclone_dds() {
    if !cfg!(feature = "ros2") {
        return;
    }
    let Some(py) = ros_python() else { return };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros_live.py");
    // red's goal 1 m further into its slot: plannable, and different from the world's
    let o = Command::new(&py)
        .arg(&script)
        .arg(env!("CARGO_BIN_EXE_dmbd"))
        .args(["parking.ron", "-5.0", "15.0"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    println!("{out}");
}

/// `dmbd serve --mcap`: the server of robots as processes records the final plan it
/// collected (planned topics, no execution), the same poses the in-process plan has.
#[cfg(all(feature = "ros2", feature = "zenoh"))]
#[test]
fn the_networked_server_records_the_plan_it_collected() {
    use dmbd::ros::msgs::{Path as RosPath, from_cdr};
    use std::process::Stdio;
    let dir = tmpdir("serve");
    let f = dir.join("serve.mcap");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let size = ["--samples", "32", "--steps", "5", "--seed", "1"];
    let exe = env!("CARGO_BIN_EXE_dmbd");
    let root = env!("CARGO_MANIFEST_DIR");
    let server = Command::new(exe)
        .args(["serve", "rect_swap_2"])
        .args(size)
        .args(["--listen", &endpoint, "--mcap"])
        .arg(&f)
        .current_dir(root)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let robots: Vec<_> = ["r0", "r1"]
        .iter()
        .map(|id| {
            Command::new(exe)
                .args(["robot", "rect_swap_2"])
                .args(size)
                .args(["--id", id, "--connect", &endpoint])
                .current_dir(root)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let out = server.wait_with_output().unwrap();
    for mut r in robots {
        let _ = r.wait();
    }
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |file: &Path| {
        let bytes = std::fs::read(file).unwrap();
        let mut topics = std::collections::BTreeSet::new();
        let mut plan = None;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == "/r1/plan" {
                plan = Some(from_cdr::<RosPath>(&m.data).unwrap());
            }
            topics.insert(m.channel.topic.clone());
        }
        (topics, plan.expect("a /r1/plan message"))
    };
    let (topics, plan) = read(&f);
    assert!(topics.iter().all(|t| !t.contains("executed")), "{topics:?}");
    assert!(topics.contains("/tf") && topics.contains("/dmbd/markers"));
    // `world --transport zenoh` runs the same server and robots: its recording (and its
    // report) has the same plan
    let g = dir.join("world.mcap");
    let o = dmbd(&[
        "world",
        "rect_swap_2",
        "--samples",
        "32",
        "--steps",
        "5",
        "--seed",
        "1",
        "--execute",
        "none",
        "--json",
        "--transport",
        "zenoh",
        "--mcap",
        g.to_str().unwrap(),
    ]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (_, world_plan) = read(&g);
    let states = &r["trajectories"][1]["states"];
    assert_eq!(plan.poses.len(), world_plan.poses.len());
    for (t, (p, q)) in plan.poses.iter().zip(&world_plan.poses).enumerate() {
        assert_eq!(p.pose, q.pose, "step {t}");
        assert!(
            near(p.pose.position.x, states[t][0].as_f64().unwrap()),
            "step {t}"
        );
        assert!(
            near(p.pose.position.y, states[t][1].as_f64().unwrap()),
            "step {t}"
        );
    }
}
