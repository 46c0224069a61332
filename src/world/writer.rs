//! The RON writer of world files ([`to_ron`]): one obstacle, zone and cost term per line,
//! one field of each robot per line, so written worlds stay readable and editable.

use super::{WorldFile, ron_opts};

/// One value on one line, with spaces after separators.
fn inline<T: serde::Serialize>(v: &T) -> String {
    let cfg = ron::ser::PrettyConfig::new()
        .depth_limit(0)
        .struct_names(true)
        .new_line("\n".to_string());
    ron_opts()
        .to_string_pretty(v, cfg)
        .expect("world values always serialise")
}

/// A list written one element per line at `indent`.
fn list<T: serde::Serialize>(out: &mut String, indent: &str, key: &str, items: &[T]) {
    use std::fmt::Write;
    if items.is_empty() {
        let _ = writeln!(out, "{indent}{key}: [],");
        return;
    }
    let _ = writeln!(out, "{indent}{key}: [");
    for it in items {
        let _ = writeln!(out, "{indent}  {},", inline(it));
    }
    let _ = writeln!(out, "{indent}],");
}

/// Serialise a world file to RON that [`parse`](super::parse) reads back: one obstacle, zone and cost
/// term per line, one field of each robot per line.
pub fn to_ron(world: &WorldFile) -> String {
    use std::fmt::Write;
    let mut s = String::from("World(\n");
    let _ = writeln!(s, "  name: {},", inline(&world.name));
    let _ = writeln!(s, "  description: {},", inline(&world.description));
    let _ = writeln!(s, "  dt: {},", inline(&world.dt));
    let _ = writeln!(s, "  horizon: {},", world.horizon);
    let _ = writeln!(s, "  diffusion: {},", inline(&world.diffusion));
    list(&mut s, "  ", "obstacles", &world.obstacles);
    list(&mut s, "  ", "elevators", &world.elevators);
    if !world.moving_obstacles.is_empty() {
        list(&mut s, "  ", "moving_obstacles", &world.moving_obstacles);
    }
    s.push_str("  robots: [\n");
    for r in &world.robots {
        s.push_str("    Robot(\n");
        let _ = writeln!(s, "      name: {},", inline(&r.name));
        let _ = writeln!(s, "      dynamics: {},", inline(&r.dynamics));
        let _ = writeln!(s, "      footprint: {},", inline(&r.footprint));
        let _ = writeln!(s, "      start: {},", inline(&r.start));
        let _ = writeln!(s, "      floor: {},", inline(&r.floor));
        if let Some(g) = &r.goal {
            let _ = writeln!(s, "      goal: {},", inline(g));
        }
        if let Some(h) = &r.goal_heading {
            let _ = writeln!(s, "      goal_heading: {},", inline(h));
        }
        list(&mut s, "      ", "costs", &r.costs);
        let _ = writeln!(s, "      samples: {},", r.samples);
        let _ = writeln!(s, "      temperature: {},", inline(&r.temperature));
        s.push_str("    ),\n");
    }
    s.push_str("  ],\n");
    let _ = writeln!(s, "  success: {},", inline(&world.success));
    if let Some(e) = world.horizon_extension {
        let _ = writeln!(s, "  horizon_extension: {e},");
    }
    if let Some(a) = &world.arrive {
        let _ = writeln!(s, "  arrive: {},", inline(a));
    }
    if let Some(k) = world.attempts {
        let _ = writeln!(s, "  attempts: {k},");
    }
    if let Some(d) = &world.dmbd {
        let _ = writeln!(s, "  dmbd: {},", inline(d));
    }
    if let Some(c) = &world.centralised {
        s.push_str("  centralised: Centralised(\n");
        let _ = writeln!(s, "    samples_central: {},", c.samples_central);
        let _ = writeln!(s, "    temperature: {},", inline(&c.temperature));
        let _ = writeln!(s, "    elite_frac: {},", inline(&c.elite_frac));
        let _ = writeln!(s, "    sigma_mppi: {},", inline(&c.sigma_mppi));
        let _ = writeln!(s, "    mppi_temperature: {},", inline(&c.mppi_temperature));
        let _ = writeln!(s, "    outer_iterations: {},", c.outer_iterations);
        let _ = writeln!(s, "    collision_weight: {},", inline(&c.collision_weight));
        let _ = writeln!(s, "    collision_buffer: {},", inline(&c.collision_buffer));
        let _ = writeln!(s, "    pairs_divided_by_n: {},", c.pairs_divided_by_n);
        if let Some(terms) = &c.replace_terms {
            list(&mut s, "    ", "replace_terms", terms);
        }
        s.push_str("  ),\n");
    }
    if let Some(rz) = &world.randomize {
        let cfg = ron::ser::PrettyConfig::new()
            .depth_limit(2)
            .struct_names(true)
            .indentor("  ".to_string());
        let text = ron_opts()
            .to_string_pretty(rz, cfg)
            .expect("world values always serialise");
        let _ = writeln!(s, "  randomize: {},", text.replace('\n', "\n  "));
    }
    s.push_str(")\n");
    s
}
