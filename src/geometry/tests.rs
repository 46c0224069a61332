use super::*;

fn rect(x: Real, y: Real, th: Real) -> Obb {
    Obb::from_pose(&Pose::new(x, y, th), 5.0, 3.0, 0.8, 0.0)
}

const DEPTH: Contact = Contact {
    depth: true,
    margin: 0.0,
};

#[test]
fn depth_penalties_keep_growing_with_penetration() {
    // two 5 × 3 m boxes on one line: the overlap along the heading is 5 − x
    let a = Placed::Rect(rect(0.0, 0.0, 0.0));
    let mut last = 0.0;
    for x in [4.99, 4.0, 3.0, 2.5] {
        let b = Placed::Rect(rect(x, 0.0, 0.0));
        assert!((sat_overlap(&rect(0.0, 0.0, 0.0), &rect(x, 0.0, 0.0)) - (5.0 - x)).abs() < 1e-5);
        let p = penalty_placed_with(&a, &b, 0.0, &DEPTH);
        assert!(p > last, "x = {x}: {p} after {last}");
        assert!((p - (1.0 + (5.0 - x) / 1.5)).abs() < 1e-5);
        // the paper's model counts every overlap as 1
        assert_eq!(penalty_placed(&a, &b, 0.0), 1.0);
        last = p;
    }
    assert_eq!(
        penalty_placed_with(&a, &Placed::Rect(rect(5.01, 0.0, 0.0)), 0.0, &DEPTH),
        0.0
    );
    // an obstacle of radius 1 moving into the box (rear 4 m, front 1 m): the paper's
    // penalty saturates at r² = 1 once the centre is inside, the depth one grows
    let mut last = 0.0;
    for x in [1.5, 0.9, 0.5, 0.0, -0.5] {
        let o = Obstacle {
            x,
            y: 0.0,
            z: 0.0,
            radius: 1.0,
        };
        let p = penalty_obstacle_with(&a, &o, true);
        assert!(p > last, "x = {x}: {p} after {last}");
        if x < 1.0 {
            assert_eq!(penalty_obstacle(&a, &o), 1.0);
            let e = (1.0 - x).min(1.5);
            assert!((p - (1.0 + e * (2.0 + e))).abs() < 1e-4, "x = {x}: {p}");
        }
        last = p;
    }
}

#[test]
fn margin_counts_near_misses_in_planning_only() {
    let m = Contact {
        depth: false,
        margin: 0.2,
    };
    let a = Placed::Rect(rect(0.0, 0.0, 0.0));
    // 0.1 m apart: no contact for the success check, a contact for the costs
    let near = Placed::Rect(rect(5.1, 0.0, 0.0));
    assert!(!collide_placed(&a, &near));
    assert_eq!(penalty_placed(&a, &near, 0.0), 0.0);
    assert_eq!(penalty_placed_with(&a, &near, 0.0, &m), 1.0);
    let far = Placed::Rect(rect(5.3, 0.0, 0.0));
    assert_eq!(penalty_placed_with(&a, &far, 0.0, &m), 0.0);
    // discs: the margin adds to the buffer
    let c = |x| {
        Placed::Circle(Circle {
            x,
            y: 0.0,
            r: 1.0,
            z: 0.0,
        })
    };
    assert_eq!(penalty_placed(&c(0.0), &c(2.1), 0.0), 0.0);
    assert!(penalty_placed_with(&c(0.0), &c(2.1), 0.0, &m) > 0.0);
}

#[test]
fn rect_sat_matches_reference_primitive_checks() {
    let a = rect(0.0, 0.0, 0.0);
    let pi = std::f32::consts::PI;
    let cases = [
        ((5.0, 0.0, 0.0), true),
        ((5.01, 0.0, 0.0), false),
        ((4.99, 0.0, 0.0), true),
        ((0.0, 3.0, 0.0), true),
        ((0.0, 3.01, 0.0), false),
        ((0.0, 0.0, pi), true),
        ((-2.0, 0.0, pi), true),
        ((3.0, 3.0, pi / 4.0), true),
        ((1.5, 3.2, pi / 2.0), true),
    ];
    for ((x, y, th), want) in cases {
        assert_eq!(collide_rect_rect(&a, &rect(x, y, th)), want, "{x} {y} {th}");
    }
}

#[test]
fn rect_circle_obstacle_penalty_matches_reference() {
    let pose = Pose::new(0.0, 0.0, 0.0);
    let cases = [
        ((0.0, 0.0), 2.25, 2.25),
        ((1.0, 0.0), 2.25, 2.25),
        ((2.0, 0.0), 1.25, 2.25),
        ((2.4, 0.0), 0.29, 2.25),
        ((-4.5, 0.0), 2.0, 0.0),
        ((-5.5, 0.0), 0.0, 0.0),
        ((0.0, 2.5), 1.25, 1.25),
        ((0.0, 3.0), 0.0, 0.0),
    ];
    for ((ox, oy), p08, p05) in cases {
        let o = Obstacle {
            x: ox,
            y: oy,
            z: 0.0,
            radius: 1.5,
        };
        for (rear, want) in [(0.8, p08), (0.5, p05)] {
            let b = Placed::Rect(Obb::from_pose(&pose, 5.0, 3.0, rear, 0.0));
            let got = penalty_obstacle(&b, &o);
            assert!(
                (got - want).abs() < 1e-5,
                "{ox},{oy} rear {rear}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn sphere_box_penalty_matches_reference() {
    let b = Placed::Rect(Obb::from_pose(
        &Pose::new(0.0, 0.0, 0.0),
        4.5,
        2.0,
        0.8,
        0.175,
    ));
    for (z, want) in [(0.0, 1.0), (5.0, 0.0), (1.0, 0.319375), (-0.5, 0.75)] {
        let o = Obstacle {
            x: 0.0,
            y: 0.0,
            z,
            radius: 1.0,
        };
        let got = penalty_obstacle(&b, &o);
        assert!((got - want).abs() < 1e-5, "z {z}: {got} vs {want}");
    }
}

#[test]
fn obstacle_grid_returns_every_obstacle_that_can_touch() {
    let obstacles: Vec<Obstacle> = (0..40)
        .map(|i| Obstacle {
            x: (i * 7 % 23) as Real - 11.0,
            y: (i * 5 % 17) as Real - 8.0,
            z: 0.0,
            radius: 0.5 + (i % 3) as Real * 0.5,
        })
        .collect();
    let reach = 2.9;
    let grid = ObstacleGrid::new(&obstacles, reach);
    for k in 0..4000 {
        let x = (k % 80) as Real * 0.4 - 16.0;
        let y = (k / 80) as Real * 0.5 - 12.0;
        let near = grid.near(x, y);
        assert!(near.windows(2).all(|w| w[0] < w[1]), "index order");
        for (i, o) in obstacles.iter().enumerate() {
            let d = ((o.x - x).powi(2) + (o.y - y).powi(2)).sqrt();
            if d < o.radius + reach {
                assert!(
                    near.contains(&(i as u32)),
                    "obstacle {i} missing at ({x}, {y})"
                );
            }
        }
    }
    assert!(grid.near(100.0, 0.0).is_empty() && grid.near(Real::NAN, 0.0).is_empty());
    // the bit sets hold the same obstacles as the lists
    assert_eq!(grid.mask_words(), 1);
    check_masks::<1>(&grid);
    // more than 64 obstacles: four words per cell
    let many: Vec<Obstacle> = (0..150)
        .map(|i| Obstacle {
            x: (i % 15) as Real * 2.0 - 15.0,
            y: (i / 15) as Real * 2.0 - 10.0,
            z: 0.0,
            radius: 0.5,
        })
        .collect();
    let grid = ObstacleGrid::new(&many, reach);
    assert_eq!(grid.mask_words(), ObstacleGrid::MASK_WORDS);
    check_masks::<{ ObstacleGrid::MASK_WORDS }>(&grid);
    let none = ObstacleGrid::new(&[], reach);
    assert_eq!(none.mask_words(), 0);
    assert_eq!(none.mask_union::<1, 1>(&[0.0], &[0.0], None), [0]);
}

#[test]
fn heading_layers_keep_every_touching_obstacle_and_drop_some() {
    // a corridor of wall discs, like rush hour's
    let mut obstacles = Vec::new();
    for k in 0..12 {
        for y in [0.0, 8.0] {
            obstacles.push(Obstacle {
                x: 2.0 * k as Real,
                y,
                z: 0.0,
                radius: 1.0,
            });
        }
    }
    let (hl, hw) = (2.8, 0.625);
    let bound = (hl * hl + hw * hw as Real).sqrt();
    let grid = ObstacleGrid::for_box(&obstacles, hl, hw, bound);
    let plain = ObstacleGrid::new(&obstacles, bound);
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as Real / (1u64 << 24) as Real
    };
    let (mut layered, mut any) = (0u32, 0u32);
    for _ in 0..20_000 {
        let (x, y) = (uniform() * 26.0 - 2.0, uniform() * 12.0 - 2.0);
        // headings far outside [0, π) too: the layers repeat every π
        let th = (uniform() - 0.5) * 40.0;
        // beyond HEADING_MAX, the any-heading lists
        let far = th + ObstacleGrid::HEADING_MAX.copysign(th);
        assert_eq!(
            grid.mask_union::<1, 1>(&[x], &[y], Some(&[far]))[0],
            plain.mask_union::<1, 1>(&[x], &[y], None)[0]
        );
        let mask = grid.mask_union::<1, 1>(&[x], &[y], Some(&[th]))[0];
        let all = plain.mask_union::<1, 1>(&[x], &[y], None)[0];
        assert_eq!(
            mask & !all,
            0,
            "a layer holds an obstacle its cell does not"
        );
        assert_eq!(grid.mask_union::<1, 1>(&[x], &[y], None)[0], all);
        let (s, c) = th.sin_cos();
        for (i, o) in obstacles.iter().enumerate() {
            let d2 = crate::backend::lanes::box_dist_sq(x, y, c, s, hl, hw, o.x, o.y);
            if d2 < o.radius * o.radius {
                assert!(
                    mask >> i & 1 == 1,
                    "obstacle {i} touches the box at ({x}, {y}, {th})"
                );
            }
        }
        layered += mask.count_ones();
        any += all.count_ones();
    }
    assert!(
        (layered as f64) < 0.8 * any as f64,
        "layers kept {layered} of {any} obstacle candidates"
    );
    // a heading that is not finite uses the any-heading lists
    let nan = grid.mask_union::<1, 1>(&[5.0], &[1.0], Some(&[Real::NAN]))[0];
    assert_eq!(nan, plain.mask_union::<1, 1>(&[5.0], &[1.0], None)[0]);
}

/// `mask_union` equals the union of the cells' index lists, also off the grid.
fn check_masks<const W: usize>(grid: &ObstacleGrid) {
    for k in 0..500 {
        let xs = [0.0, 1.0, 2.0, 3.0, 40.0].map(|d| (k % 40) as Real * 0.8 - 16.0 + d);
        let ys = [0.0, -1.5, 0.5, 2.0, -3.0].map(|d| (k / 40) as Real * 2.0 - 12.0 + d);
        let mask = grid.mask_union::<W, 5>(&xs, &ys, None);
        let mut want = [0u64; W];
        for l in 0..5 {
            for &i in grid.near(xs[l], ys[l]) {
                want[(i >> 6) as usize] |= 1 << (i & 63);
            }
        }
        assert_eq!(mask, want, "at {xs:?}, {ys:?}");
    }
    let far = [Real::NAN, -1e30, 1e30, Real::INFINITY];
    assert_eq!(
        grid.mask_union::<W, 4>(&far, &[0.0, 0.0, 0.0, Real::NAN], None),
        [0; W]
    );
    assert_eq!(grid.mask_union::<W, 4>(&[0.0; 4], &far, None), [0; W]);
}

#[test]
fn circle_penalty_and_strict_contact() {
    let a = Circle {
        x: 0.0,
        y: 0.0,
        r: 1.5,
        z: 0.0,
    };
    let b = Circle {
        x: 3.0,
        y: 0.0,
        r: 1.5,
        z: 0.0,
    };
    assert!((penalty_circle_circle(&a, &b, 0.25) - 1.5625).abs() < 1e-5);
    assert!(!collide_circle_circle(&a, &b));
    let c = Circle {
        x: 2.99,
        y: 0.0,
        r: 1.5,
        z: 0.0,
    };
    assert!(collide_circle_circle(&a, &c));
}

#[test]
fn clearances_are_exact_distances_between_shapes() {
    let c = |x, y, r| Placed::Circle(Circle { x, y, r, z: 0.0 });
    assert!((clearance_placed(&c(0.0, 0.0, 1.0), &c(3.0, 4.0, 1.0)) - 3.0).abs() < 1e-6);
    // two axis-aligned 5 × 3 boxes centred 7 m apart along x: 2 m between them
    let b = |x: Real| Placed::Rect(Obb::from_pose(&Pose::new(x, 0.0, 0.0), 5.0, 3.0, 0.5, 0.0));
    assert!((clearance_placed(&b(0.0), &b(7.0)) - 2.0).abs() < 1e-5);
    assert_eq!(clearance_placed(&b(0.0), &b(4.0)), 0.0);
    // corner to corner: boxes offset diagonally by (6, 4): gap (1, 1) → √2
    let d = Placed::Rect(Obb::from_pose(
        &Pose::new(6.0, 4.0, 0.0),
        5.0,
        3.0,
        0.5,
        0.0,
    ));
    assert!((clearance_placed(&b(0.0), &d) - 2f32.sqrt()).abs() < 1e-5);
    // box and disc: 1 m from the box's face to the disc's rim
    assert!((clearance_placed(&b(0.0), &c(4.5, 0.0, 1.0)) - 1.0).abs() < 1e-5);
    let o = Obstacle {
        x: 5.0,
        y: 0.0,
        z: 0.0,
        radius: 1.0,
    };
    assert!((clearance_obstacle(&b(0.0), &o) - 1.5).abs() < 1e-5);
    assert_eq!(clearance_obstacle(&b(4.0), &o), 0.0);
}

#[test]
fn floor_small_is_floor_below_two_to_the_22() {
    use rand::{RngExt, SeedableRng, rngs::StdRng};
    let mut rng = StdRng::seed_from_u64(3);
    let edges = [
        0.0,
        -0.0,
        0.5,
        -0.5,
        1.5,
        -1.5,
        2.5,
        0.999_999_94,
        -0.999_999_94,
        4_194_303.5,
    ];
    let randoms = (0..200_000).map(|i| {
        let scale = [1.0, 10.0, 1e3, 4e6][i % 4];
        rng.random_range(-scale..scale)
    });
    for x in edges.into_iter().chain(randoms) {
        let (got, want) = (super::floor_small(x), x.floor());
        // equal as numbers (a zero may come back as +0 where floor gives −0)
        assert!(got == want, "floor_small({x}) = {got}, floor = {want}");
    }
    // integers up to the limit and their float neighbours
    for k in [-4_194_303i32, -3, -1, 0, 1, 2, 4_194_303] {
        let x = k as Real;
        for y in [
            x,
            f32::from_bits(x.to_bits() + 1),
            f32::from_bits(x.to_bits().wrapping_sub(1)),
        ] {
            if y.is_finite() && y.abs() < 4_194_304.0 {
                assert!(super::floor_small(y) == y.floor(), "{y}");
            }
        }
    }
}
