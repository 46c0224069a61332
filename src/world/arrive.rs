//! Arrive and stop: what a world's `arrive` option and `success.final_speed_tolerance`
//! must hold ([`check`]), and what `arrive` stands for in the scenario ([`expand`]): a
//! terminal speed term in every robot's private costs and the final-speed tolerance of the
//! success check.

use super::WorldFile;
use crate::cost::Term;

/// The field path and message of the first bad value of the world's `arrive` option or
/// final-speed tolerance.
pub(super) fn check(world: &WorldFile) -> Result<(), (&'static str, String)> {
    let positive = |field: &'static str, v: f32| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err((field, format!("must be a finite number > 0, got {v}")))
        }
    };
    if let Some(v) = world.success.final_speed_tolerance {
        positive("success.final_speed_tolerance", v)?;
    }
    let Some(a) = &world.arrive else {
        return Ok(());
    };
    positive("arrive.speed_tolerance", a.speed_tolerance)?;
    if !a.weight.is_finite() || a.weight < 0.0 {
        return Err((
            "arrive.weight",
            format!("must be a finite number ≥ 0, got {}", a.weight),
        ));
    }
    if a.last == 0 || a.last > world.horizon {
        return Err((
            "arrive.last",
            format!(
                "must be in 1..={} (the horizon), got {}",
                world.horizon, a.last
            ),
        ));
    }
    if world.success.final_speed_tolerance.is_some() {
        return Err((
            "success.final_speed_tolerance",
            "`arrive` sets the final-speed tolerance: give one or the other".into(),
        ));
    }
    Ok(())
}

/// A world with its `arrive` option spelled out (unchanged without one): the terminal
/// speed term appended to every robot's costs and to the team's `replace_terms` (a weight
/// of 0 adds none), and the final-speed tolerance in the success criteria.
pub(super) fn expand(mut world: WorldFile) -> WorldFile {
    let Some(a) = world.arrive else {
        return world;
    };
    let term = Term::Speed {
        weight: a.weight,
        last: Some(a.last),
    };
    if a.weight > 0.0 {
        for r in &mut world.robots {
            r.costs.push(term.clone());
        }
        if let Some(terms) = world
            .centralised
            .as_mut()
            .and_then(|c| c.replace_terms.as_mut())
        {
            terms.push(term);
        }
    }
    world.success.final_speed_tolerance = Some(a.speed_tolerance);
    world
}
