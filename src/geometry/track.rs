//! Robots' broadcast trajectories prepared for cost evaluation, and a broad phase over all
//! of them per time step.
//!
//! A [`Track`] is one robot's placed footprint, bounding-disc centre and floor height at
//! every step `t = 1..T`, built once per broadcast entry and shared (behind an `Arc`) by
//! every robot that looks at it, so preparing the neighbours of N robots costs `N·T`
//! placements per step instead of `N²·T`. A [`TrackGrid`] buckets the centres of every
//! track per step in a uniform grid; [`TrackGrid::query`] returns, in ascending robot
//! order, every robot whose centre at step t lies in a box: exact culling (a superset of
//! the robots that can touch), with the work growing with the robots nearby rather than
//! with the team.

use crate::math::{Pose, Real};

use super::{Footprint, Placed};

/// One robot's trajectory as its neighbours see it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    /// Placed footprint at `t = 1..T` (index `t − 1`).
    pub placed: Vec<Placed>,
    /// Centre of the bounding disc per step.
    pub centers: Vec<(Real, Real)>,
    /// Floor height per step.
    pub z: Vec<Real>,
    /// Bounding radius of the footprint.
    pub bound: Real,
}

impl Track {
    /// The track of `footprint` along `poses`.
    pub fn new(footprint: &Footprint, poses: &[Pose]) -> Self {
        let placed: Vec<Placed> = poses.iter().map(|p| footprint.place(p)).collect();
        Track {
            centers: placed.iter().map(|p| p.center()).collect(),
            placed,
            z: poses.iter().map(|p| p.z).collect(),
            bound: footprint.bounding_radius(),
        }
    }
}

/// Largest team a [`TrackGrid`] query can return as a bit set (larger teams are not
/// indexed; their costs use the plain scan).
pub const MAX_INDEXED: usize = 64 * QUERY_WORDS;

/// Words of a query's bit set.
pub const QUERY_WORDS: usize = 16;

/// Per time step, a uniform grid over the tracks' centres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrackGrid {
    /// Per step: grid origin, inverse cell size, cells per axis, and where its cell starts
    /// begin in `starts`.
    steps: Vec<StepGrid>,
    /// Cell starts of every step (each step's `nx·ny + 1` entries).
    starts: Vec<u32>,
    /// Robot indices of every step's cells, in cell order, ascending within a cell.
    items: Vec<u16>,
    /// Words of a query's bit set that can be non-zero (`⌈N / 64⌉`).
    words: usize,
    /// Teams of at most [`SCAN_MAX`]: every robot's centre per step (`cx[t·N + k]`), for a
    /// vectorised box test over the whole team instead of a cell query.
    cx: Vec<Real>,
    /// y of the centres, laid out as `cx`.
    cy: Vec<Real>,
    /// Teams of at most [`SCAN_MAX`]: every robot's bounding radius.
    bounds: Vec<Real>,
}

/// Largest team whose centres a [`TrackGrid`] also keeps flat ([`TrackGrid::centres`]).
pub const SCAN_MAX: usize = 64;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct StepGrid {
    x0: Real,
    y0: Real,
    inv: Real,
    nx: u32,
    ny: u32,
    start: u32,
    item: u32,
}

impl StepGrid {
    /// The cell of a point, clamped to the grid (truncating a non-negative value is its
    /// floor, so no rounding call is needed).
    #[inline(always)]
    fn cell(&self, x: Real, y: Real) -> (u32, u32) {
        let cx = ((x - self.x0) * self.inv)
            .max(0.0)
            .min((self.nx - 1) as Real);
        let cy = ((y - self.y0) * self.inv)
            .max(0.0)
            .min((self.ny - 1) as Real);
        (cx as u32, cy as u32)
    }
}

impl TrackGrid {
    /// Index `tracks` (all of one length T) step by step. Cells are about twice the
    /// largest bounding radius across (larger where the tracks spread widely, so each
    /// step has at most about four cells per robot). `None` for teams over
    /// [`MAX_INDEXED`] or tracks with non-finite centres.
    pub fn new(tracks: &[&Track]) -> Option<Self> {
        let n = tracks.len();
        if n == 0 || n > MAX_INDEXED {
            return None;
        }
        let horizon = tracks[0].centers.len();
        if tracks.iter().any(|t| t.centers.len() != horizon) {
            return None;
        }
        let bound = tracks.iter().map(|t| t.bound).fold(0.0, Real::max);
        let mut grid = TrackGrid {
            steps: Vec::with_capacity(horizon),
            starts: Vec::new(),
            items: Vec::with_capacity(n * horizon),
            words: n.div_ceil(64),
            cx: Vec::new(),
            cy: Vec::new(),
            bounds: Vec::new(),
        };
        if n <= SCAN_MAX {
            grid.cx.reserve(n * horizon);
            grid.cy.reserve(n * horizon);
            grid.bounds = tracks.iter().map(|t| t.bound).collect();
        }
        let mut cells: Vec<u32> = vec![0; n];
        for t in 0..horizon {
            let (mut x0, mut y0) = (Real::INFINITY, Real::INFINITY);
            let (mut x1, mut y1) = (Real::NEG_INFINITY, Real::NEG_INFINITY);
            for tr in tracks {
                let (x, y) = tr.centers[t];
                if !(x.is_finite() && y.is_finite()) {
                    return None;
                }
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
            let area = ((x1 - x0) * (y1 - y0)).max(0.0);
            // the longer side bounds the cell too, so that a thin spread (robots far apart
            // on a line: the area is small) still gets at most about 4n cells a side and
            // 12n + 1 cells in all
            let side = (x1 - x0).max(y1 - y0) / (4 * n) as Real;
            let cell = (2.0 * bound)
                .max((area / (4 * n) as Real).sqrt())
                .max(side)
                .max(1e-3);
            let nx = (((x1 - x0) / cell).floor() as u32 + 1).max(1);
            let ny = (((y1 - y0) / cell).floor() as u32 + 1).max(1);
            let sg = StepGrid {
                x0,
                y0,
                inv: 1.0 / cell,
                nx,
                ny,
                start: grid.starts.len() as u32,
                item: grid.items.len() as u32,
            };
            let ncell = nx as usize * ny as usize;
            let mut count = vec![0u32; ncell + 1];
            for (k, tr) in tracks.iter().enumerate() {
                let (x, y) = tr.centers[t];
                let (cx, cy) = sg.cell(x, y);
                cells[k] = cy * nx + cx;
                count[cells[k] as usize + 1] += 1;
            }
            for c in 0..ncell {
                count[c + 1] += count[c];
            }
            let base = grid.items.len();
            grid.items.resize(base + n, 0);
            let mut fill = count.clone();
            for (k, &c) in cells.iter().enumerate() {
                grid.items[base + fill[c as usize] as usize] = k as u16;
                fill[c as usize] += 1;
            }
            grid.starts.extend_from_slice(&count);
            grid.steps.push(sg);
            if n <= SCAN_MAX {
                grid.cx.extend(tracks.iter().map(|tr| tr.centers[t].0));
                grid.cy.extend(tracks.iter().map(|tr| tr.centers[t].1));
            }
        }
        Some(grid)
    }

    /// For teams of at most [`SCAN_MAX`] robots: their centres at step index `t` (x and y
    /// by robot index; the same values as each track's `centers[t]`) and their bounding
    /// radii. `None` for larger teams or `t` out of range.
    #[inline]
    pub fn centres(&self, t: usize) -> Option<(&[Real], &[Real], &[Real])> {
        let n = self.bounds.len();
        if n == 0 {
            return None;
        }
        let at = t.checked_mul(n)?;
        Some((
            self.cx.get(at..at + n)?,
            self.cy.get(at..at + n)?,
            &self.bounds[..],
        ))
    }

    /// Steps indexed (T).
    pub fn horizon(&self) -> usize {
        self.steps.len()
    }

    /// Words of a query's bit set that can be non-zero (`⌈N / 64⌉`, at most
    /// [`QUERY_WORDS`]); the rest stay zero.
    pub fn words(&self) -> usize {
        self.words
    }

    /// Mark in `bits` (bit `k % 64` of word `k / 64` is robot k; at least
    /// [`TrackGrid::words`] words, zeroed by the caller) every robot whose centre at step
    /// index `t` lies in `[x0, x1] × [y0, y1]`, possibly with some outside it (never
    /// fewer). `false` (nothing marked) when the box is not finite or `t` is out of range.
    #[inline(always)]
    pub fn query(
        &self,
        t: usize,
        x0: Real,
        x1: Real,
        y0: Real,
        y1: Real,
        bits: &mut [u64],
    ) -> bool {
        let Some(sg) = self.steps.get(t) else {
            return false;
        };
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
            return false;
        }
        let (ca, ra) = sg.cell(x0, y0);
        let (cb, rb) = sg.cell(x1, y1);
        let s = sg.start as usize;
        let items = &self.items[sg.item as usize..];
        for row in ra..=rb {
            let c0 = (row * sg.nx + ca) as usize;
            let c1 = (row * sg.nx + cb) as usize;
            let (i0, i1) = (self.starts[s + c0], self.starts[s + c1 + 1]);
            for &k in &items[i0 as usize..i1 as usize] {
                bits[(k >> 6) as usize] |= 1u64 << (k & 63);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::StdRng};

    #[test]
    fn query_never_misses_a_robot_in_the_box() {
        let mut rng = StdRng::seed_from_u64(7);
        let fp = Footprint::Circle { radius: 1.5 };
        for n in [1usize, 2, 7, 40, 150] {
            let spread: Real = if n > 20 { 200.0 } else { 20.0 };
            let tracks: Vec<Track> = (0..n)
                .map(|_| {
                    let poses: Vec<Pose> = (0..12)
                        .map(|_| {
                            Pose::new(
                                rng.random_range(-spread..spread),
                                rng.random_range(-spread..spread),
                                0.0,
                            )
                        })
                        .collect();
                    Track::new(&fp, &poses)
                })
                .collect();
            let refs: Vec<&Track> = tracks.iter().collect();
            let g = TrackGrid::new(&refs).unwrap();
            // the flat centre table of teams up to SCAN_MAX holds each track's centres
            for t in 0..12 {
                match g.centres(t) {
                    Some((xs, ys, bounds)) => {
                        assert!(n <= SCAN_MAX);
                        for (k, tr) in tracks.iter().enumerate() {
                            assert_eq!((xs[k], ys[k]), tr.centers[t]);
                            assert_eq!(bounds[k], tr.bound);
                        }
                    }
                    None => assert!(n > SCAN_MAX, "n {n}"),
                }
            }
            assert!(g.centres(12).is_none());
            for _ in 0..2000 {
                let t = rng.random_range(0..12);
                let (xa, ya) = (
                    rng.random_range(-spread..spread),
                    rng.random_range(-spread..spread),
                );
                let w = rng.random_range(0.0..spread / 2.0);
                let h = rng.random_range(0.0..spread / 2.0);
                let mut bits = [0u64; QUERY_WORDS];
                assert!(g.query(t, xa, xa + w, ya, ya + h, &mut bits));
                for (k, tr) in tracks.iter().enumerate() {
                    let (x, y) = tr.centers[t];
                    let inside = x >= xa && x <= xa + w && y >= ya && y <= ya + h;
                    let set = bits[k / 64] >> (k % 64) & 1 == 1;
                    assert!(
                        !inside || set,
                        "n {n}: robot {k} in the box but not returned"
                    );
                }
            }
        }
        assert!(TrackGrid::new(&[]).is_none());
    }

    #[test]
    fn robots_far_apart_on_a_line_get_few_cells() {
        // a start 1.1e13 m away on the x axis (a mutated world once made this grid ask
        // for 11 GB): the cells stay linear in the team size, the query still finds both
        let fp = Footprint::Circle { radius: 1.5 };
        let near = Track::new(&fp, &[Pose::new(17.5, 0.0, 0.0); 3]);
        let far = Track::new(&fp, &[Pose::new(-1.1e13, 1e-6, 0.0); 3]);
        let g = TrackGrid::new(&[&near, &far]).unwrap();
        assert!(
            g.starts.len() <= 3 * (12 * 2 + 2),
            "{} cell starts",
            g.starts.len()
        );
        let mut bits = [0u64; QUERY_WORDS];
        assert!(g.query(0, -2e13, 100.0, -1.0, 1.0, &mut bits));
        assert_eq!(bits[0] & 3, 3);
    }
}
