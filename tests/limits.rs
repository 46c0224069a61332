//! Hostile world files and flags (issue 17): every size a file or flag sets is bounded
//! before anything is allocated, iteration counts are bounded, `check` refuses what
//! `world` refuses, and outputs are checked before planning. Each case must end with
//! exit 2 naming the field, quickly and under 200 MB of peak memory: a case still running
//! after 60 s is killed and fails.

mod common;
use common::{dmbd_measured, tmpdir, world_text};
use std::time::{Duration, Instant};

/// Peak memory every refused or quickly failing case must stay under (MB): a refusal
/// comes before any large allocation.
const PEAK_MB: f64 = 200.0;

/// Run `dmbd args…`, killed after 60 s; returns (exit code, stdout, stderr) once it has
/// checked the run stayed under [`PEAK_MB`] and was not killed.
fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let m = dmbd_measured(args, Duration::from_secs(60));
    assert!(!m.timed_out, "{args:?}: still running after 60 s");
    assert!(
        m.peak_mb.is_finite() && m.peak_mb < PEAK_MB,
        "{args:?}: peak RSS {:.0} MB: {}",
        m.peak_mb,
        m.stderr
    );
    (m.code, m.stdout, m.stderr)
}

/// `text` as a world file in a scratch directory.
fn file(tag: &str, text: &str) -> String {
    let d = tmpdir(tag);
    let f = d.join("w.ron");
    std::fs::write(&f, text).unwrap();
    f.to_string_lossy().into_owned()
}

/// `dmbd check` and `dmbd world` (with `extra` flags) both exit 2 naming `field`.
fn both_refuse(tag: &str, text: &str, extra: &[&str], field: &str) {
    let f = file(tag, text);
    let (code, _, err) = run(&["check", &f]);
    assert_eq!(code, Some(2), "{tag}: check: {err}");
    assert!(err.contains(field), "{tag}: check: {err}");
    let mut args = vec!["world", f.as_str(), "--execute", "none"];
    args.extend_from_slice(extra);
    let (code, _, err) = run(&args);
    assert_eq!(code, Some(2), "{tag}: world: {err}");
    assert!(err.contains(field), "{tag}: world: {err}");
    assert!(!err.contains("panicked"), "{tag}: {err}");
}

#[test]
fn huge_schedule_is_refused_in_the_file_and_on_the_flag() {
    let base = world_text("circ_swap_2.ron");
    let text = base.replacen("steps: 150", "steps: 1000000000000", 1);
    assert_ne!(text, base);
    both_refuse("steps", &text, &[], "diffusion.steps");
    let (code, _, err) = run(&[
        "world",
        "circ_swap_2.ron",
        "--steps",
        "1000000000000",
        "--execute",
        "none",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("diffusion.steps"), "{err}");
}

#[test]
fn huge_central_sample_count_is_refused() {
    let base = world_text("circ_swap_2.ron");
    let text = base.replacen("samples_central: 1000", "samples_central: 1000000000000", 1);
    assert_ne!(text, base);
    both_refuse("central", &text, &["--planner", "mbd"], "samples_central");
    let out = tmpdir("central-bench");
    let (code, _, err) = run(&[
        "bench",
        "circ_swap",
        "--n",
        "2",
        "--planners",
        "mbd",
        "--trials",
        "1",
        "--samples-central",
        "1000000000000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("samples_central"), "{err}");
}

#[test]
fn long_horizon_with_few_samples_is_refused_by_the_planning_estimate() {
    let base = world_text("circ_swap_2.ron");
    let text = base
        .replacen("horizon: 200", "horizon: 1000000", 1)
        .replace("samples: 500", "samples: 400");
    both_refuse("horizon", &text, &[], "planning needs about");
    // the row: one sample per robot passed the candidate guard, then grew to 14 GB
    let text = base
        .replacen("horizon: 200", "horizon: 100000000", 1)
        .replace("samples: 500", "samples: 1");
    both_refuse("horizon-max", &text, &[], "horizon");
}

#[test]
fn swept_checks_in_a_file_are_bounded_like_the_flag() {
    let base = world_text("circ_swap_2.ron");
    let text = base.replacen("per_robot: {})", "per_robot: {}, swept: 1000000000)", 1);
    assert_ne!(text, base);
    both_refuse("swept", &text, &[], "RobotCollision.swept");
}

#[test]
fn attempts_and_redraws_are_bounded() {
    let base = world_text("circ_swap_2.ron");
    let text = base.replacen("  success:", "  attempts: 1000000000000,\n  success:", 1);
    assert_ne!(text, base);
    both_refuse("attempts", &text, &[], "attempts");
    let base = world_text("rush_hour.ron");
    let text = base.replacen("attempts: 1000,", "attempts: 1000000000000,", 1);
    assert_ne!(text, base);
    both_refuse("redraws", &text, &[], "redraw.attempts");
    let (code, _, err) = run(&["world", "rush_hour.ron", "--attempts", "1000000000000"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--attempts"), "{err}");
}

#[test]
fn check_refuses_robots_that_overlap_at_the_start_as_world_does() {
    let base = world_text("circ_swap_2.ron");
    let text = base.replacen("start: [-17.5, -1.5298986e-6,", "start: [16.0, 0.0,", 1);
    assert_ne!(text, base);
    both_refuse("overlap", &text, &[], "overlap at t = 0");
}

#[test]
fn negative_weights_are_refused_with_their_path() {
    let base = world_text("circ_swap_2.ron");
    for (tag, from, to, field) in [
        (
            "neg-collision",
            "RobotCollision(weight: 75.0",
            "RobotCollision(weight: -75.0",
            "robots[0].costs[4].RobotCollision.weight",
        ),
        (
            "neg-effort",
            "ControlEffort(weight: 4.555906e-5)",
            "ControlEffort(weight: -1.0)",
            "robots[0].costs[5].ControlEffort.weight",
        ),
    ] {
        let text = base.replacen(from, to, 1);
        assert_ne!(text, base, "{tag}");
        both_refuse(tag, &text, &[], field);
    }
}

#[test]
fn outputs_are_checked_before_planning() {
    let d = tmpdir("outputs");
    let blocker = d.join("a-file");
    std::fs::write(&blocker, "x").unwrap();
    let under = blocker.join("out");
    let gif = blocker.join("plan.gif");
    for (flag, path) in [("--out", &under), ("--gif", &gif)] {
        // a large schedule: planning it would take minutes, the refusal must not
        let t0 = Instant::now();
        let (code, out, err) = run(&[
            "world",
            "circ_swap_20.ron",
            "--steps",
            "100000",
            "--json",
            flag,
            path.to_str().unwrap(),
        ]);
        assert_eq!(code, Some(2), "{flag}: {err}");
        assert!(err.contains(flag), "{flag}: {err}");
        assert!(out.is_empty(), "{flag}: {out}");
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "{flag}: planned first"
        );
    }
    // a writable place is left as it was found
    let ok = d.join("fresh").join("plan.gif");
    let (code, _, err) = run(&[
        "world",
        "circ_swap_2.ron",
        "--samples",
        "4",
        "--steps",
        "3",
        "--execute",
        "none",
        "--gif",
        ok.to_str().unwrap(),
    ]);
    assert!(code == Some(0) || code == Some(1), "{err}");
    assert!(ok.exists());
}

#[test]
fn negative_seed_gets_a_plain_message() {
    for cmd in ["world", "check"] {
        let (code, _, err) = run(&[cmd, "circ_swap_2.ron", "--seed", "-1"]);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(err.contains("a seed is a whole number"), "{cmd}: {err}");
        assert!(!err.contains("-- -1"), "{cmd}: {err}");
    }
}

/// Seeded stable counterpart of the `world` fuzz target (`fuzz/`): shipped worlds with
/// bytes flipped, numbers replaced by extreme values and tokens cut or repeated must load
/// or fail with an error, never panic; those that load with small sizes must plan within
/// their memory estimate without panicking.
#[test]
fn mutated_worlds_load_or_fail_cleanly() {
    use dmbd::backend::cpu::CpuBackend;
    use dmbd::experiment::plan_world;
    use dmbd::memory::{Uses, estimate};
    use dmbd::planner::PlannerKind;
    use dmbd::world::{build, parse};
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};
    use std::path::Path;
    use std::sync::Arc;

    const EXTREMES: [&str; 10] = [
        "0",
        "-1",
        "1e38",
        "-1e38",
        "NaN",
        "inf",
        "18446744073709551615",
        "1e-45",
        "1000000000000",
        "-0.0",
    ];
    let backend = Arc::new(CpuBackend::new(1).unwrap());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
    let (mut loaded, mut planned, mut refused) = (0, 0, 0);
    for name in [
        "circ_swap_2.ron",
        "rect_swap_2.ron",
        "multi_floor_2.ron",
        "parking.ron",
        "rush_hour.ron",
    ] {
        let base = world_text(name);
        for _ in 0..300 {
            let mut text = base.clone().into_bytes();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..text.len());
                match rng.random_range(0..4) {
                    // flip a byte
                    0 => text[at] = rng.random_range(0..128u8),
                    // a number replaced by an extreme value
                    1 => {
                        let s = String::from_utf8_lossy(&text).into_owned();
                        let digits: Vec<usize> = s
                            .char_indices()
                            .filter(|(_, c)| c.is_ascii_digit())
                            .map(|(i, _)| i)
                            .collect();
                        if digits.is_empty() {
                            continue;
                        }
                        let i = digits[rng.random_range(0..digits.len())];
                        let end = s[i..]
                            .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e'))
                            .map_or(s.len(), |k| i + k);
                        let v = EXTREMES[rng.random_range(0..EXTREMES.len())];
                        text = format!("{}{v}{}", &s[..i], &s[end..]).into_bytes();
                    }
                    // cut a span
                    2 => {
                        let end = (at + rng.random_range(1..40)).min(text.len());
                        text.drain(at..end);
                    }
                    // repeat a span
                    _ => {
                        let end = (at + rng.random_range(1..40)).min(text.len());
                        let span = text[at..end].to_vec();
                        text.splice(at..at, span);
                    }
                }
                if text.is_empty() {
                    break;
                }
            }
            let s = String::from_utf8_lossy(&text);
            let Ok(file) = parse(&s, name) else {
                refused += 1;
                continue;
            };
            let Ok(mut sc) = build(file, Path::new(name), 0) else {
                refused += 1;
                continue;
            };
            loaded += 1;
            if sc.horizon > 400 || sc.robots.len() > 6 {
                continue;
            }
            for r in &mut sc.robots {
                r.samples = r.samples.min(4);
            }
            sc.diffusion.steps = 3;
            sc.attempts = 1;
            // what `world` would refuse under a 1 GB budget is not planned here either
            if estimate(&sc, &Uses::planning(PlannerKind::Dmbd, 1)).mb() > 1024.0 {
                continue;
            }
            if plan_world(&sc, PlannerKind::Dmbd, backend.clone()).is_ok() {
                planned += 1;
            }
        }
    }
    // the mutations reach both sides of the loader
    assert!(
        loaded > 50 && refused > 50,
        "loaded {loaded}, refused {refused}"
    );
    assert!(planned > 20, "planned {planned}");
}

#[test]
fn a_run_over_the_memory_budget_is_refused_by_world_and_check() {
    for cmd in ["world", "check"] {
        let (code, _, err) = run(&[
            cmd,
            "circ_swap_20.ron",
            "--samples",
            "20000",
            "--budget-mb",
            "500",
        ]);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(err.contains("--budget-mb"), "{cmd}: {err}");
        assert!(err.contains("robots[].samples × horizon"), "{cmd}: {err}");
        for bad in ["0", "-5", "NaN", "lots"] {
            let (code, _, err) = run(&[cmd, "circ_swap_2.ron", "--budget-mb", bad]);
            assert_eq!(code, Some(2), "{cmd} {bad}: {err}");
            assert!(err.contains("a memory budget"), "{cmd} {bad}: {err}");
        }
    }
    // check reports the estimate part by part
    let (code, out, err) = run(&["check", "circ_swap_2.ron"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("memory: about"), "{out}");
    assert!(out.contains("candidates"), "{out}");
}
