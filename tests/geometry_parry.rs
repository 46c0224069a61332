//! Our collision primitives against parry2d's queries on random poses.
//!
//! Random poses are drawn so that many pairs are near contact; pairs within a tiny band of
//! touching are skipped (the two libraries may round differently there).

use dmbd::geometry::{Circle, Footprint, Obb, Obstacle, Placed, collide_placed, penalty_obstacle};
use dmbd::math::Pose;
use parry2d::math::{Pose as PPose, Vector};
use parry2d::query;
use parry2d::shape::{Ball, Cuboid};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn random_pose(rng: &mut Xoshiro256PlusPlus, spread: f32) -> Pose {
    Pose::new(
        rng.random_range(-spread..spread),
        rng.random_range(-spread..spread),
        rng.random_range(-4.0..4.0),
    )
}

fn cuboid(b: &Obb) -> (PPose, Cuboid) {
    (
        PPose::new(Vector::new(b.cx, b.cy), b.uy.atan2(b.ux)),
        Cuboid::new(Vector::new(b.hl, b.hw)),
    )
}

#[test]
fn rect_rect_sat_agrees_with_parry_intersection() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let (mut hits, mut checked) = (0, 0);
    for _ in 0..20_000 {
        let (la, wa) = (rng.random_range(1.0..7.0f32), rng.random_range(0.5..3.0f32));
        let (lb, wb) = (rng.random_range(1.0..7.0f32), rng.random_range(0.5..3.0f32));
        let fa = Footprint::Rect {
            length: la,
            width: wa,
            rear: rng.random_range(0.0..1.0),
            height: 0.0,
        };
        let fb = Footprint::Rect {
            length: lb,
            width: wb,
            rear: rng.random_range(0.0..1.0),
            height: 0.0,
        };
        let (pa, pb) = (random_pose(&mut rng, 6.0), random_pose(&mut rng, 6.0));
        let (a, b) = (fa.place(&pa), fb.place(&pb));
        let (Placed::Rect(ra), Placed::Rect(rb)) = (a, b) else {
            unreachable!()
        };
        let ((p1, c1), (p2, c2)) = (cuboid(&ra), cuboid(&rb));
        let d = query::distance(&p1, &c1, &p2, &c2).unwrap().distance;
        if d > 0.0 && d < 1e-3 {
            continue;
        }
        let parry = query::intersection_test(&p1, &c1, &p2, &c2)
            .unwrap()
            .intersecting;
        // deep inside or clearly apart: both must agree
        let depth = query::contact(&p1, &c1, &p2, &c2, 0.0)
            .unwrap()
            .map_or(0.0, |c| -c.dist);
        if parry && depth < 1e-3 {
            continue;
        }
        checked += 1;
        hits += parry as u32;
        assert_eq!(
            collide_placed(&a, &b),
            parry,
            "{pa:?} {fa:?} vs {pb:?} {fb:?}"
        );
    }
    assert!(
        checked > 15_000 && hits > 2_000 && hits < checked - 2_000,
        "{checked} checked, {hits} overlapping"
    );
}

#[test]
fn rect_circle_clearance_agrees_with_parry_distance() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    for _ in 0..20_000 {
        let (l, w) = (rng.random_range(1.0..7.0f32), rng.random_range(0.5..3.0f32));
        let fp = Footprint::Rect {
            length: l,
            width: w,
            rear: rng.random_range(0.0..1.0),
            height: 0.0,
        };
        let pose = random_pose(&mut rng, 5.0);
        let o = Obstacle {
            x: rng.random_range(-8.0..8.0),
            y: rng.random_range(-8.0..8.0),
            z: 0.0,
            radius: rng.random_range(0.3..2.0),
        };
        let placed = fp.place(&pose);
        let Placed::Rect(b) = placed else {
            unreachable!()
        };
        let (p1, c1) = cuboid(&b);
        // parry: distance from the box to the obstacle's centre point (a zero-radius ball)
        let d = query::distance(
            &p1,
            &c1,
            &PPose::new(Vector::new(o.x, o.y), 0.0),
            &Ball::new(0.0),
        )
        .unwrap()
        .distance;
        let want = (o.radius * o.radius - d * d).max(0.0);
        let got = penalty_obstacle(&placed, &o);
        assert!(
            (got - want).abs() < 1e-3 * (1.0 + want),
            "{pose:?} {o:?}: {got} vs {want}"
        );
        // the exact robot-robot test of a box against a disc robot agrees with parry too
        if (d - o.radius).abs() > 1e-3 {
            let disc = Placed::Circle(Circle {
                x: o.x,
                y: o.y,
                r: o.radius,
                z: 0.0,
            });
            let parry = query::intersection_test(
                &p1,
                &c1,
                &PPose::new(Vector::new(o.x, o.y), 0.0),
                &Ball::new(o.radius),
            )
            .unwrap()
            .intersecting;
            assert_eq!(collide_placed(&placed, &disc), parry, "{pose:?} {o:?}");
        }
    }
}

#[test]
fn circle_circle_agrees_with_parry() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for _ in 0..10_000 {
        let a = Circle {
            x: rng.random_range(-4.0..4.0),
            y: rng.random_range(-4.0..4.0),
            r: rng.random_range(0.2..2.0),
            z: 0.0,
        };
        let b = Circle {
            x: rng.random_range(-4.0..4.0),
            y: rng.random_range(-4.0..4.0),
            r: rng.random_range(0.2..2.0),
            z: 0.0,
        };
        let (pa, pb) = (
            PPose::new(Vector::new(a.x, a.y), 0.0),
            PPose::new(Vector::new(b.x, b.y), 0.0),
        );
        let d = query::distance(&pa, &Ball::new(a.r), &pb, &Ball::new(b.r))
            .unwrap()
            .distance;
        if d < 1e-4 && d > 0.0 {
            continue;
        }
        let parry = query::intersection_test(&pa, &Ball::new(a.r), &pb, &Ball::new(b.r))
            .unwrap()
            .intersecting;
        let deep = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt() < a.r + b.r - 1e-4;
        if parry && !deep {
            continue;
        }
        assert_eq!(
            collide_placed(&Placed::Circle(a), &Placed::Circle(b)),
            parry
        );
    }
}
