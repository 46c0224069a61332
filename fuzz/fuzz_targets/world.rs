//! Fuzz the world loader: arbitrary text must never panic the RON parser, the checks or
//! the initial-condition draw, and a world that loads with small sizes must plan (a few
//! candidates, three noise levels) within its memory estimate without panicking.
#![no_main]

use std::path::Path;
use std::sync::Arc;

use dmbd::backend::cpu::CpuBackend;
use dmbd::experiment::plan_world;
use dmbd::memory::{Uses, estimate};
use dmbd::planner::PlannerKind;
use dmbd::world::{build, parse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(file) = parse(&text, "fuzz.ron") else {
        return;
    };
    let Ok(mut sc) = build(file, Path::new("fuzz.ron"), 0) else {
        return;
    };
    if sc.horizon > 400 || sc.robots.len() > 6 {
        return;
    }
    for r in &mut sc.robots {
        r.samples = r.samples.min(8);
    }
    sc.diffusion.steps = 3;
    sc.attempts = 1;
    // what `world` would refuse under a 1 GB budget is not planned here either
    if estimate(&sc, &Uses::planning(PlannerKind::Dmbd, 1)).mb() > 1024.0 {
        return;
    }
    let backend = Arc::new(CpuBackend::new(1).unwrap());
    let _ = plan_world(&sc, PlannerKind::Dmbd, backend);
});
