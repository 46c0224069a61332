//! Tests of the SVG figures.

use super::*;
use crate::validation::{Contact, validate};

fn world(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name);
    crate::world::load(&path, 0, &crate::world::Overrides::default()).unwrap()
}

/// Every robot standing still at its start over the horizon.
fn standing(sc: &Scenario) -> Vec<Vec<Pose>> {
    sc.robots
        .iter()
        .map(|r| vec![r.dynamics.pose(&r.start, r.floor); sc.horizon + 1])
        .collect()
}

/// The contents of every `<text>` element, in document order.
fn texts(svg: &str) -> Vec<&str> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim())
        })
        .collect()
}

fn count(svg: &str, label: &str) -> usize {
    texts(svg).iter().filter(|t| **t == label).count()
}

#[test]
fn ticks_and_lengths_are_round_numbers() {
    assert_eq!(nice_step(37.0, 8.0), 5.0);
    assert_eq!(nice_step(0.9, 8.0), 0.2);
    assert_eq!(nice_length(7.3), 5.0);
    assert_eq!(nice_length(19.9), 10.0);
    assert_eq!(metres(-10.0, 5.0), "−10");
    assert_eq!(metres(-0.0, 5.0), "0");
    assert_eq!(metres(0.4, 0.2), "0.4");
    assert_eq!(
        ticks(-12.0, 11.0, 5.0).collect::<Vec<_>>(),
        [-10.0, -5.0, 0.0, 5.0, 10.0]
    );
}

#[test]
fn one_panel_per_floor_with_axes_and_a_scale_bar() {
    for (name, floors) in [("parking.ron", 1), ("multi_floor_2.ron", 2)] {
        let sc = world(name);
        let poses = standing(&sc);
        let s = plan_svg(&sc, &poses, &validate(&sc, &poses, &[]), None);
        assert_eq!(s.matches("class=\"panel\"").count(), floors, "{name}");
        assert_eq!(s.matches("class=\"scale-bar\"").count(), floors, "{name}");
        assert_eq!(count(&s, "x (m)"), floors, "{name}");
        assert_eq!(count(&s, "y (m)"), 1, "{name}");
        assert_eq!(
            count(&s, "floor z = 5 m"),
            usize::from(floors == 2),
            "{name}"
        );
        assert!(count(&s, "0") >= floors, "{name}: no tick at 0 m");
        // every robot's start footprint is drawn once (it stands on one floor)
        for r in &sc.robots {
            let mine = s
                .split("data-robot=\"")
                .filter(|g| g.starts_with(&format!("{}\"", r.name)))
                .map(|g| g.matches("data-step=\"0\"").count())
                .sum::<usize>();
            assert_eq!(mine, 1, "{name}: {}", r.name);
        }
    }
}

#[test]
fn obstacles_carry_the_summarys_ids_on_their_floor() {
    let sc = world("multi_floor_2.ron");
    let poses = standing(&sc);
    let s = plan_svg(&sc, &poses, &validate(&sc, &poses, &[]), None);
    for i in 0..sc.obstacles.len() {
        assert_eq!(count(&s, &format!("obstacle[{i}]")), 1, "{i}");
    }
    // obstacle 1 is upstairs (z = 5): its label is in the second panel
    let second = s.split("class=\"panel\"").nth(2).unwrap();
    assert_eq!(count(second, "obstacle[1]"), 1);
    assert_eq!(count(second, "obstacle[0]"), 0);
}

#[test]
fn contact_rings_name_what_touched() {
    let sc = world("parking.ron");
    let poses = standing(&sc);
    let mut v = validate(&sc, &poses, &[]);
    v.collisions.contacts = vec![
        Contact {
            a: "red".into(),
            b: "blue".into(),
            first_step: 2,
            steps: 1,
            between_steps: 0,
        },
        Contact {
            a: "blue".into(),
            b: "obstacle[3]".into(),
            first_step: 3,
            steps: 2,
            between_steps: 0,
        },
    ];
    let s = plan_svg(&sc, &poses, &v, None);
    assert_eq!(count(&s, "red × blue · step 2"), 1);
    assert_eq!(count(&s, "blue × obstacle[3] · step 3"), 1);
    // the obstacle contact sits on obstacle 3's rim
    let m = &validation_markers(&sc, &poses, &v)[1];
    let o = &sc.obstacles[3];
    assert!(((m.x - o.x).hypot(m.y - o.y) - o.radius).abs() < 1e-3);
}

#[test]
fn walls_are_drawn_and_point_bounds_are_not() {
    // parking's Boundary holds the reference point only: no wall
    let mut sc = world("parking.ron");
    let poses = standing(&sc);
    let s = plan_svg(&sc, &poses, &validate(&sc, &poses, &[]), None);
    assert_eq!(s.matches("class=\"wall\"").count(), 0);
    // the same walls for both cars: drawn once, one line per closed side
    for r in &mut sc.robots {
        r.costs.push(crate::cost::Term::Boundary {
            weight: 0.0,
            body: 1.0,
            x_min: Some(-40.0),
            x_max: Some(40.0),
            y_min: Some(-30.0),
            y_max: Some(30.0),
        });
    }
    let s = plan_svg(&sc, &poses, &validate(&sc, &poses, &[]), None);
    assert_eq!(s.matches("class=\"wall\"").count(), 4, "one line per side");
}
