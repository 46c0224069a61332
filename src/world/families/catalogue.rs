//! The catalogue of committed worlds: which generator writes which `worlds/*.ron` file,
//! and the exact text of a generated file.

use super::{HEADER, circ_swap, multi_floor, parking, rect_swap, rush_hour};
use crate::world::schema::WorldFile;

/// Every committed world as `(file name, world)`: `circ_swap_{2,4,…,20}.ron`,
/// `rect_swap_{2,…,20}.ron`, `multi_floor_{2,4,6,8,10}.ron`, `multi_floor.ron` (N = 10),
/// `parking.ron`, `rush_hour.ron` and `crosswalk.ron`. Each world's `name` is its file stem.
pub fn all() -> Vec<(String, WorldFile)> {
    let mut v = Vec::new();
    for n in (2..=20).step_by(2) {
        v.push((format!("circ_swap_{n}.ron"), circ_swap(n)));
    }
    for n in (2..=20).step_by(2) {
        v.push((format!("rect_swap_{n}.ron"), rect_swap(n)));
    }
    for n in LARGE_TEAMS {
        v.push((format!("circ_swap_{n}.ron"), circ_swap(n)));
    }
    v.push(("rect_swap_50.ron".into(), rect_swap(50)));
    for n in (2..=10).step_by(2) {
        v.push((format!("multi_floor_{n}.ron"), multi_floor(n)));
    }
    let mut mf = multi_floor(10);
    mf.name = "multi_floor".into();
    v.push(("multi_floor.ron".into(), mf));
    v.push(("parking.ron".into(), parking()));
    v.push(("rush_hour.ron".into(), rush_hour()));
    v.push(("crosswalk.ron".into(), super::crosswalk::crosswalk()));
    v
}

/// The circle swaps beyond the paper's grid that ship as files (`rect_swap_50` ships too).
pub const LARGE_TEAMS: [usize; 2] = [50, 100];

/// The text of a generated world file: [`HEADER`], then [`crate::world::to_ron`].
pub fn file_text(world: &WorldFile) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    s.push_str(&crate::world::to_ron(world));
    if !s.ends_with('\n') {
        s.push('\n');
    }
    s
}
