//! Plans bit for bit: a hash of every shipped world's plan (DMBD with both profiles and the
//! four baselines on small budgets, CPU backend; the obstacle worlds' paper-profile plans
//! also at their own size, which the small budgets do not make touch the obstacles) against
//! `tests/data/plan_hashes.txt`.
//!
//! The hashes guard refactors that must not change a single float (issue 22: moving code
//! between modules). A change that is *meant* to alter plans re-records them:
//! `DMBD_BLESS=1 cargo test --test plan_hashes`, and says so in its commit (and reruns or
//! marks stale the affected `results/`). The hashes are of the IEEE bits of every control
//! and pose, so they hold on any x86-64 machine with the same libm (every SIMD build of the
//! kernels computes the same floats, `backend::simd_dispatch`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::experiment::plan_world;
use dmbd::planner::PlannerKind;
use dmbd::settings::{DmbdFile, Profile};
use dmbd::world::{self, Overrides};

/// FNV-1a over 32-bit words.
fn fnv(h: &mut u64, word: u32) {
    for b in word.to_le_bytes() {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

fn worlds() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    v
}

/// One line per (world, planner, profile): the hash of the plan's controls and poses and
/// whether it passed validation.
fn line(path: &Path, planner: PlannerKind, profile: Option<Profile>, threads: usize) -> String {
    line_arrive(path, planner, profile, threads, false)
}

/// [`line`], with the world's `arrive` removed when `no_arrive` (tag `/no-arrive`).
fn line_arrive(
    path: &Path,
    planner: PlannerKind,
    profile: Option<Profile>,
    threads: usize,
    no_arrive: bool,
) -> String {
    let big = path.to_string_lossy().contains("_100") || path.to_string_lossy().contains("_50");
    let (samples, steps) = if big { (16, 3) } else { (64, 8) };
    line_sized(
        path,
        planner,
        profile,
        threads,
        Some(samples),
        Some(steps),
        if no_arrive { "/no-arrive" } else { "" },
    )
}

/// [`line`] with `samples` per robot and a schedule of `steps` (`None`: the world's own);
/// `tag` marks the line's budget in the file.
fn line_sized(
    path: &Path,
    planner: PlannerKind,
    profile: Option<Profile>,
    threads: usize,
    samples: Option<usize>,
    steps: Option<usize>,
    tag: &str,
) -> String {
    let o = Overrides {
        samples,
        steps,
        horizon: None,
        dmbd: profile.map(|p| DmbdFile {
            profile: Some(p),
            ..Default::default()
        }),
        no_arrive: tag.contains("/no-arrive"),
    };
    let mut sc = world::load(path, 0, &o).unwrap();
    sc.attempts = 1;
    let backend = Arc::new(CpuBackend::new(threads).unwrap());
    let name = path.file_name().unwrap().to_string_lossy();
    let out = match plan_world(&sc, planner, backend) {
        Ok(o) => o,
        Err(dmbd::planner::PlannerError::NotApplicable { .. }) => {
            return format!("{name} {} not-applicable", planner.name());
        }
        Err(e) => panic!("{name}: {e}"),
    };
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for u in out.controls.iter().flatten() {
        fnv(&mut h, u.to_bits());
    }
    for p in out.poses.iter().flatten() {
        for x in [p.x, p.y, p.theta] {
            fnv(&mut h, x.to_bits());
        }
    }
    let prof = match profile {
        Some(Profile::Paper) => "paper",
        Some(Profile::Scale) => "scale",
        None => "default",
    };
    format!(
        "{name} {} {prof}{tag} {h:016x} {}",
        planner.name(),
        out.validation.success
    )
}

fn all(threads: usize) -> String {
    let mut s = String::new();
    for w in worlds() {
        let name = w.file_name().unwrap().to_string_lossy().to_string();
        let baselines = matches!(
            name.as_str(),
            "parking.ron" | "circ_swap_4.ron" | "rect_swap_4.ron" | "multi_floor_2.ron"
        );
        writeln!(s, "{}", line(&w, PlannerKind::Dmbd, None, threads)).unwrap();
        writeln!(
            s,
            "{}",
            line(&w, PlannerKind::Dmbd, Some(Profile::Paper), threads)
        )
        .unwrap();
        if baselines {
            for p in [
                PlannerKind::Mbd,
                PlannerKind::Cem,
                PlannerKind::Mppi,
                PlannerKind::D4orm,
            ] {
                writeln!(s, "{}", line(&w, p, None, threads)).unwrap();
            }
        }
        // a world with `arrive`: also the task without it, which `--no-arrive` must plan
        // exactly as the world file did before it had the option
        if world::parse(&std::fs::read_to_string(&w).unwrap(), &name)
            .unwrap()
            .arrive
            .is_some()
        {
            for profile in [None, Some(Profile::Paper)] {
                let l = line_arrive(&w, PlannerKind::Dmbd, profile, threads, true);
                writeln!(s, "{l}").unwrap();
            }
        }
    }
    // the small budgets above barely reach the obstacles: the paper profile's plans of the
    // obstacle worlds at their own size (multi_floor_4 over 30 steps) do, so a change in the
    // obstacle penalties' rounding shows (parking's and rush hour's did not at 30 steps)
    for (w, steps) in [
        ("parking.ron", None),
        ("rush_hour.ron", None),
        ("multi_floor_4.ron", Some(30)),
    ] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds").join(w);
        // the paper's task: parking without its `arrive` (the others have none)
        let tag = format!(
            "/full-M{}/no-arrive",
            steps.map_or("-world".into(), |m: usize| m.to_string())
        );
        let l = line_sized(
            &p,
            PlannerKind::Dmbd,
            Some(Profile::Paper),
            threads,
            None,
            steps,
            &tag,
        );
        writeln!(s, "{l}").unwrap();
    }
    s
}

#[test]
fn shipped_world_plans_are_bit_identical_to_the_recorded_ones() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/plan_hashes.txt");
    let got = all(2);
    if std::env::var_os("DMBD_BLESS").is_some() {
        std::fs::write(&file, &got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&file).unwrap();
    for (g, w) in got.lines().zip(want.lines()) {
        assert_eq!(
            g, w,
            "a plan changed (re-record with DMBD_BLESS=1 if meant)"
        );
    }
    assert_eq!(got.lines().count(), want.lines().count());
}

#[test]
fn plans_do_not_depend_on_the_thread_count() {
    // a cheap subset: the determinism promise, checked on one thread against two
    for w in ["parking.ron", "circ_swap_8.ron", "multi_floor_4.ron"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds").join(w);
        assert_eq!(
            line(&p, PlannerKind::Dmbd, None, 1),
            line(&p, PlannerKind::Dmbd, None, 2)
        );
    }
}

#[test]
fn every_simd_build_this_cpu_has_makes_the_recorded_plans() {
    // process-wide: the other tests of this binary may run under a forced build meanwhile,
    // which is harmless exactly when this test passes (every build computes the same floats)
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/plan_hashes.txt");
    let want = std::fs::read_to_string(file).unwrap();
    let builds = dmbd::backend::supported_simd();
    for simd in &builds {
        dmbd::backend::force_simd(Some(*simd)).unwrap();
        assert_eq!(dmbd::backend::simd_in_use(), *simd);
        for w in [
            "parking.ron",
            "rush_hour.ron",
            "multi_floor_4.ron",
            "rect_swap_4.ron",
        ] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds").join(w);
            for profile in [None, Some(Profile::Paper)] {
                let got = line(&p, PlannerKind::Dmbd, profile, 2);
                assert!(
                    want.lines().any(|l| l == got),
                    "{} build: {got} is not the recorded plan",
                    simd.name()
                );
            }
        }
    }
    dmbd::backend::force_simd(None).unwrap();
    eprintln!(
        "checked builds: {:?}",
        builds.iter().map(|s| s.name()).collect::<Vec<_>>()
    );
}

#[test]
fn a_build_the_cpu_lacks_is_refused() {
    let all = [
        dmbd::backend::Simd::Portable,
        dmbd::backend::Simd::Avx2,
        dmbd::backend::Simd::Avx512,
    ];
    let have = dmbd::backend::supported_simd();
    assert!(have.contains(&dmbd::backend::Simd::Portable));
    for s in all.iter().filter(|s| !have.contains(s)) {
        let e = dmbd::backend::force_simd(Some(*s)).unwrap_err();
        assert!(e.contains("cannot run"), "{e}");
    }
}
