//! Robots as separate processes over zenoh (issue 6): `world --transport zenoh` spawns a
//! server and one process per robot on loopback, and plans exactly what the in-process
//! team plans.
#![cfg(feature = "zenoh")]

use std::process::{Command, Output};

fn dmbd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn report(transport: &str, world: &str) -> serde_json::Value {
    let o = dmbd(&[
        "world",
        world,
        "--samples",
        "32",
        "--steps",
        "6",
        "--seed",
        "1",
        "--backend",
        "cpu",
        "--execute",
        "none",
        "--json",
        "--transport",
        transport,
    ]);
    let code = o.status.code();
    assert!(
        code == Some(0) || code == Some(1),
        "{transport}: exit {code:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn controls(r: &serde_json::Value) -> Vec<serde_json::Value> {
    r["trajectories"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["controls"].clone())
        .collect()
}

#[test]
fn zenoh_plan_equals_inproc_plan() {
    for world in ["circ_swap_4", "rect_swap_2"] {
        let a = report("inproc", world);
        let b = report("zenoh", world);
        // f32 values print in their shortest round-trip form: equal text is equal bits
        assert_eq!(controls(&a), controls(&b), "{world}");
        assert_eq!(a["success"], b["success"]);
        assert_eq!(a["rollouts"], b["rollouts"]);
        assert_eq!(a["final_cost"], b["final_cost"]);
        assert!(a.get("communication").is_none());
        let c = &b["communication"];
        assert_eq!(c["transport"], "zenoh");
        assert!(
            c["endpoint"]
                .as_str()
                .unwrap()
                .starts_with("tcp/127.0.0.1:")
        );
        assert_eq!(c["rounds"], 6);
        assert!(c["bytes_per_robot_per_step"].as_f64().unwrap() > 0.0);
        assert!(c["round_latency_ms"]["median"].as_f64().unwrap() > 0.0);
        assert_eq!(c["rejected"]["malformed"], 0);
    }
}

#[test]
fn robot_with_unknown_id_is_bad_input() {
    let o = dmbd(&["robot", "rect_swap_2", "--id", "nobody", "--deadline", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no robot named"));
}

#[test]
fn serve_without_robots_fails_at_the_deadline() {
    let o = dmbd(&[
        "serve",
        "rect_swap_2",
        "--listen",
        "tcp/127.0.0.1:0",
        "--deadline",
        "0.3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("round 0") && e.contains("no update"), "{e}");
}
