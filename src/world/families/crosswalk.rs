//! The worlds beyond the paper's scenarios that exercise moving obstacles.

use crate::world::moving::{MovingObstacle, Waypoint};
use crate::world::schema::WorldFile;

/// Not a paper scenario: circ_swap_4 with a pedestrian (a moving obstacle of radius 0.5 m)
/// who crosses the circle at 2 m/s, 2 m beside its centre, passing the middle at t = 6 s,
/// when the robots do. The baselines do not apply (no `centralised`).
pub fn crosswalk() -> WorldFile {
    let mut w = super::circ_swap(4);
    w.name = "crosswalk".into();
    w.description = "Not a paper scenario: circ_swap_4 with a pedestrian (moving obstacle) \
                     crossing the circle at 2 m/s, passing the middle when the robots \
                     do."
    .into();
    w.centralised = None;
    w.moving_obstacles = vec![MovingObstacle {
        name: "pedestrian".into(),
        radius: 0.5,
        z: 0.0,
        path: vec![
            Waypoint {
                t: 0.0,
                x: -12.0,
                y: 2.0,
            },
            Waypoint {
                t: 12.0,
                x: 12.0,
                y: 2.0,
            },
        ],
    }];
    w
}
