// Golden values are quoted digit for digit from SPEC §12.1.
#![allow(clippy::excessive_precision)]

use super::*;

fn starts(w: &WorldFile) -> Vec<Vec<Real>> {
    w.robots.iter().map(|r| r.start.clone()).collect()
}

#[test]
fn circ_swap_starts_match_golden_values() {
    // SPEC §12.1, bit-exact float32.
    let s = starts(&circ_swap(2));
    assert_eq!(
        s,
        vec![
            vec![17.5, 0.0, 0.0, 0.0],
            vec![-17.5, -1.5298986e-06, 0.0, 0.0]
        ]
    );
    let s = starts(&circ_swap(4));
    assert_eq!(s[0], vec![17.5, 0.0, 0.0, 0.0]);
    assert_eq!(s[1], vec![-7.6494928e-07, 17.5, 0.0, 0.0]);
    assert_eq!(s[2], vec![-17.5, -1.5298986e-06, 0.0, 0.0]);
    assert_eq!(s[3], vec![2.0868541e-07, -17.5, 0.0, 0.0]);
    for r in &circ_swap(4).robots {
        let g = r.goal.as_ref().unwrap();
        assert_eq!(g, &vec![-r.start[0], -r.start[1]]);
    }
}

#[test]
fn rect_swap_starts_match_golden_values() {
    use std::f32::consts::{FRAC_PI_2, PI};
    let s = starts(&rect_swap(4));
    assert_eq!(s[0], vec![25.0, 0.0, -PI, 0.0]);
    assert_eq!(s[2], vec![-25.0, -2.1855694e-06, 8.7422777e-08, 0.0]);
    // SPEC §12.1 writes ∓π/2; the correctly rounded f32 atan2 is one ulp inside.
    let next_below = f32::from_bits(FRAC_PI_2.to_bits() - 1);
    assert_eq!(s[1], vec![-1.0927847e-06, 25.0, -next_below, 0.0]);
    assert_eq!(s[3], vec![2.9812202e-07, -25.0, next_below, 0.0]);
    // SPEC §13 item 30: robot 0 faces −π, not +π.
    assert!(rect_swap(2).robots[0].start[2] < 0.0);
}

#[test]
fn horizons_follow_the_config_tables() {
    let t: Vec<usize> = (2..=20).step_by(2).map(|n| circ_swap(n).horizon).collect();
    assert_eq!(t, vec![200, 205, 210, 215, 220, 225, 230, 235, 240, 245]);
    assert_eq!(
        (2..=20)
            .step_by(2)
            .map(|n| rect_swap(n).horizon)
            .collect::<Vec<_>>(),
        t
    );
    let t: Vec<usize> = (2..=10)
        .step_by(2)
        .map(|n| multi_floor(n).horizon)
        .collect();
    assert_eq!(t, vec![250, 275, 300, 325, 350]);
}

#[test]
fn obstacle_lists_match_the_spec() {
    let p = parking_obstacles();
    assert_eq!(p.len(), 36);
    assert_eq!((p[0].x, p[0].y), (-12.25, 5.25));
    assert_eq!((p[4].x, p[4].y), (-1.75, 5.25));
    assert_eq!((p[35].x, p[35].y), (12.25, -1.75));
    assert!(
        !p.iter().any(|o| o.x == -5.25 && o.y > 0.0),
        "column 2 is the free dead end"
    );
    let w = rush_hour_obstacles();
    assert_eq!(w.len(), 25);
    assert!(!w.iter().any(|o| o.x == 16.0 && o.y == 8.0), "the exit gap");
}

#[test]
fn generators_accept_other_team_sizes() {
    for n in 0..=7 {
        assert_eq!(circ_swap(n).robots.len(), n);
        assert_eq!(rect_swap(n).robots.len(), n);
        assert_eq!(multi_floor(n).robots.len(), n);
    }
}
