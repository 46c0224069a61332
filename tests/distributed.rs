//! Robots as separate processes over zenoh (issue 6): `world --transport zenoh` spawns a
//! server and one process per robot on loopback, and plans exactly what the in-process
//! team plans, also when messages are dropped; a killed robot is reported lost and the
//! run finishes; a restarted one rejoins.
#![cfg(feature = "zenoh")]

use std::process::{Command, Output};

fn dmbd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dmbd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

/// Plan `world` (32 samples, `steps` steps, seed 1) over `transport` with `extra` flags;
/// the report and the exit code, which must say what validation said.
fn run(transport: &str, world: &str, steps: &str, extra: &[&str]) -> (serde_json::Value, i32) {
    let mut args = vec![
        "world",
        world,
        "--samples",
        "32",
        "--steps",
        steps,
        "--seed",
        "1",
        "--backend",
        "cpu",
        "--execute",
        "none",
        "--json",
        // one attempt: a networked plan makes one, so the in-process plan must too
        "--attempts",
        "1",
        // and no repair phase, which networked robots do not run yet
        "--dmbd",
        "(repair: (rounds: 0, steps: 0))",
        "--transport",
        transport,
    ];
    args.extend_from_slice(extra);
    let o = dmbd(&args);
    let code = o.status.code().unwrap_or(-1);
    assert!(
        code == 0 || code == 1,
        "{transport} {extra:?}: exit {code}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        code == 0,
        r["success"] == true,
        "exit {code} against the report"
    );
    (r, code)
}

fn report(transport: &str, world: &str) -> serde_json::Value {
    run(transport, world, "6", &[]).0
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
        assert_eq!(c["deadline_misses"], 0);
        assert_eq!(c["lost"], serde_json::json!([]));
    }
}

/// 10 % of every process's messages dropped: resends recover them well inside the round
/// deadline, so the plan is still the in-process plan.
#[test]
fn zenoh_plan_with_dropped_messages_equals_inproc_plan() {
    let (a, _) = run("inproc", "circ_swap_4", "12", &[]);
    let (b, _) = run("zenoh", "circ_swap_4", "12", &["--drop", "0.1"]);
    assert_eq!(controls(&a), controls(&b));
    let c = &b["communication"];
    assert!(c["injected"]["dropped"].as_u64().unwrap() > 0, "{c}");
    assert!(c["resent_messages"].as_u64().unwrap() > 0, "{c}");
    assert_eq!(c["faults"]["drop"], 0.1);
    assert_eq!(c["deadline_misses"], 0);
}

/// A robot process killed mid-plan: the run finishes, reports it stale and lost with the
/// step, plans it as its last known iterate, and exits 0 or 1 as validation says.
#[test]
fn killed_robot_is_reported_lost_and_the_run_finishes() {
    let (r, _) = run(
        "zenoh",
        "circ_swap_4",
        "12",
        &[
            "--kill",
            "r1@4",
            "--deadline-ms",
            "600",
            "--lost-after",
            "2",
        ],
    );
    let c = &r["communication"];
    assert_eq!(c["killed"], serde_json::json!(["r1"]));
    // its update of round 4 came, rounds 5 and 6 did not: lost in round 6
    assert_eq!(
        c["lost"],
        serde_json::json!([{ "robot": "r1", "step": 6 }]),
        "{c}"
    );
    assert_eq!(c["missing_finals"], serde_json::json!(["r1"]));
    assert_eq!(c["stale"], serde_json::json!([0, 7, 0, 0]), "{c}");
    assert_eq!(c["deadline_misses"], 2);
    assert!(r["final_cost"][1].is_null());
    assert_eq!(r["trajectories"].as_array().unwrap().len(), 4);
}

/// A killed robot process started again rejoins from the current step and sends its
/// final.
#[test]
fn respawned_robot_rejoins_and_finishes() {
    let (r, _) = run(
        "zenoh",
        "circ_swap_4",
        "20",
        &[
            "--kill",
            "r2@3",
            "--respawn-ms",
            "0",
            "--deadline-ms",
            "400",
            "--lost-after",
            "20",
        ],
    );
    let c = &r["communication"];
    assert_eq!(c["killed"], serde_json::json!(["r2"]));
    assert_eq!(c["respawned"], serde_json::json!(["r2"]));
    assert!(c["resumes"].as_u64().unwrap() >= 1, "{c}");
    assert_eq!(c["missing_finals"], serde_json::json!([]), "{c}");
    assert_eq!(c["lost"], serde_json::json!([]), "{c}");
    // (a restart on loopback often makes it within the round: stale for 0 rounds or a few)
    assert!(r["final_cost"][2].is_number());
}

#[test]
fn bad_fault_flags_are_bad_input() {
    for (flags, what) in [
        (&["--transport", "zenoh", "--drop", "1.5"][..], "--drop"),
        (&["--transport", "zenoh", "--delay", "20±-1"][..], "--delay"),
        (
            &["--transport", "zenoh", "--kill", "nobody@3"][..],
            "--kill",
        ),
        (&["--transport", "zenoh", "--kill", "r0"][..], "--kill"),
        (
            &["--transport", "zenoh", "--lost-after", "0"][..],
            "--lost-after",
        ),
        (
            &["--transport", "zenoh", "--deadline-ms", "0"][..],
            "--deadline-ms",
        ),
        (&["--drop", "0.1"][..], "--transport zenoh"),
    ] {
        let mut args = vec!["world", "rect_swap_2", "--steps", "3", "--samples", "8"];
        args.extend_from_slice(flags);
        let o = dmbd(&args);
        assert_eq!(o.status.code(), Some(2), "{flags:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(what), "{flags:?}: {e}");
    }
}

#[test]
fn robot_with_unknown_id_is_bad_input() {
    let o = dmbd(&[
        "robot",
        "rect_swap_2",
        "--id",
        "nobody",
        "--server-timeout",
        "1",
    ]);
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
        "--join-timeout",
        "0.3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("round 0") && e.contains("no update"), "{e}");
}

/// The zenoh configuration file passes through: an access-control file that allows the
/// run's key expressions plans as usual; one that denies everything leaves the server
/// deaf, so the robots never join (exit 2 naming them).
#[test]
fn zenoh_config_file_access_control_is_in_force() {
    let dir = std::env::temp_dir().join(format!("dmbd-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let allow = dir.join("allow.json5");
    std::fs::write(
        &allow,
        r#"{
          access_control: {
            enabled: true,
            default_permission: "deny",
            rules: [{ id: "dmbd", messages: ["put", "declare_subscriber"],
                      flows: ["ingress", "egress"], permission: "allow", key_exprs: ["dmbd/**"] }],
            subjects: [{ id: "all" }],
            policies: [{ rules: ["dmbd"], subjects: ["all"] }],
          },
        }"#,
    )
    .unwrap();
    let deny = dir.join("deny.json5");
    std::fs::write(
        &deny,
        r#"{ access_control: { enabled: true, default_permission: "deny" } }"#,
    )
    .unwrap();
    let (a, _) = run("inproc", "circ_swap_4", "4", &[]);
    let (b, _) = run(
        "zenoh",
        "circ_swap_4",
        "4",
        &["--zenoh-config", allow.to_str().unwrap()],
    );
    assert_eq!(controls(&a), controls(&b));
    let o = dmbd(&[
        "world",
        "circ_swap_4",
        "--steps",
        "4",
        "--samples",
        "32",
        "--execute",
        "none",
        "--transport",
        "zenoh",
        "--join-timeout",
        "2",
        "--zenoh-config",
        deny.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("server failed"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `bench-net` writes one line per trial and a summary row per (world, transport, drop),
/// resumes what finished, and names bad drop rates.
#[test]
fn bench_net_writes_trials_and_summary_and_resumes() {
    let dir = std::env::temp_dir().join(format!("dmbd-bench-net-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let args = [
        "bench-net",
        "rect_swap_2",
        "--drops",
        "0,0.1",
        "--trials",
        "1",
        "--steps",
        "4",
        "--samples",
        "8",
        "--out",
        out,
    ];
    let o = dmbd(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines = std::fs::read_to_string(dir.join("trials.jsonl")).unwrap();
    let trials: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(trials.len(), 3, "inproc + 2 drop rates");
    assert!(trials.iter().all(|t| t["status"] == "ok"), "{lines}");
    assert_eq!(trials[2]["transport"], "zenoh");
    assert_eq!(trials[2]["drop"], 0.1);
    assert!(trials[2]["dropped"].as_u64().unwrap() > 0);
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    for row in [
        "| rect_swap_2 | inproc | – | 1 |",
        "| rect_swap_2 | zenoh | 0 % | 1 |",
        "| rect_swap_2 | zenoh | 10 % | 1 |",
    ] {
        assert!(md.contains(row), "{row}\n{md}");
    }
    let again = dmbd(&args);
    assert!(String::from_utf8_lossy(&again.stdout).contains("3 resumed, 0 run now"));
    let bad = dmbd(&["bench-net", "rect_swap_2", "--drops", "0,2", "--out", out]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--drops"));
    std::fs::remove_dir_all(&dir).unwrap();
}
