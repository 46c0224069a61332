//! What robots know of each other: the server's broadcast of every robot's pose
//! trajectory (public information only: names, footprints, poses), each entry prepared
//! once as a shared [`Track`], with a per-step broad phase over all of them.
//!
//! The broadcast sits below the backends and the team: a robot's private problem turns it
//! into its neighbours ([`crate::problem::LocalProblem::neighbours`]), the backends see
//! only those, and the team's server system builds it from the robots' updates.

use std::sync::{Arc, OnceLock};

use bevy_ecs::prelude::Resource;

use crate::geometry::Footprint;
use crate::geometry::track::{Track, TrackGrid};
use crate::math::{Pose, Real};

/// One robot's entry in the broadcast: public information only.
#[derive(Clone, Debug, PartialEq)]
pub struct BroadcastEntry {
    /// Robot name.
    pub name: String,
    /// Footprint.
    pub footprint: Footprint,
    /// Poses `x(1) … x(T)`.
    pub poses: Vec<Pose>,
    /// The poses as placed footprints, shared by every robot that looks at this one
    /// (built from `poses` by [`BroadcastEntry::new`]).
    pub track: Arc<Track>,
    /// A moving obstacle (scripted, after the robots), not a robot.
    pub moving: bool,
    /// The tracks between consecutive poses ([`BroadcastEntry::swept_tracks`]), built once
    /// for every robot that looks at this one.
    pub swept: SweptTracks,
}

/// A cache of one entry's swept tracks, for the first swept count asked of it: derived
/// from the entry's poses, so it never makes two entries differ (`==` is always true).
#[derive(Clone, Debug, Default)]
pub struct SweptTracks(OnceLock<(usize, Vec<Arc<Track>>)>);

impl PartialEq for SweptTracks {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl BroadcastEntry {
    /// The entry of robot `name` with `footprint` along `poses`.
    pub fn new(name: String, footprint: Footprint, poses: Vec<Pose>) -> Self {
        let track = Arc::new(Track::new(&footprint, &poses));
        BroadcastEntry {
            name,
            footprint,
            poses,
            track,
            moving: false,
            swept: SweptTracks::default(),
        }
    }

    /// The entry at the `k` poses between consecutive poses, one [`Track`] per fraction
    /// `j / (k + 1)`, `j = 1 … k`: index `i ≥ 1` is the blend ([`crate::cost::lerp_pose`]) of
    /// poses `i − 1` and `i`; index 0 (no pose before it) holds pose 0 with a NaN height,
    /// so that it never counts. Built once per entry for the first `k` asked (every robot
    /// that looks at this one shares it), anew for any other `k`.
    pub fn swept_tracks(&self, k: usize) -> Vec<Arc<Track>> {
        let build = || {
            (1..=k)
                .map(|j| {
                    let f = j as Real / (k + 1) as Real;
                    let mid: Vec<Pose> = (0..self.poses.len())
                        .map(|i| {
                            if i == 0 {
                                self.poses[0]
                            } else {
                                crate::cost::lerp_pose(&self.poses[i - 1], &self.poses[i], f)
                            }
                        })
                        .collect();
                    let mut track = Track::new(&self.footprint, &mid);
                    if let Some(z0) = track.z.first_mut() {
                        *z0 = Real::NAN;
                    }
                    Arc::new(track)
                })
                .collect::<Vec<_>>()
        };
        let (cached, tracks) = self.swept.0.get_or_init(|| (k, build()));
        if *cached == k {
            tracks.clone()
        } else {
            build()
        }
    }

    /// The entry of moving obstacle `m` along `poses` `x(1) … x(T)`.
    pub fn moving_obstacle(m: &crate::world::moving::MovingObstacle, poses: Vec<Pose>) -> Self {
        BroadcastEntry {
            moving: true,
            ..Self::new(
                m.name.clone(),
                Footprint::Circle { radius: m.radius },
                poses,
            )
        }
    }
}

/// The moving obstacles' entries the server appends to every broadcast after the robots'
/// (their announced paths, or in a closed loop the latest prediction).
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct Scripted(pub Vec<BroadcastEntry>);

impl Scripted {
    /// The announced poses of every moving obstacle of `sc` at steps `from + 1 ..= from + n`.
    pub fn announced(sc: &crate::world::Scenario, from: usize, n: usize) -> Self {
        Scripted(
            sc.moving_obstacles
                .iter()
                .map(|m| BroadcastEntry::moving_obstacle(m, m.step_poses(sc.dt, from, n)))
                .collect(),
        )
    }
}

/// What the server publishes each step: every robot's pose trajectory.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct Broadcast {
    /// Step the trajectories belong to.
    pub step: usize,
    /// One entry per robot, by id.
    pub robots: Vec<BroadcastEntry>,
    /// The broad phase over the entries' tracks ([`Broadcast::reindex`]); `None`: none
    /// (costs then scan every robot, with the same result).
    pub grid: Option<Arc<TrackGrid>>,
}

impl Broadcast {
    /// A broadcast of `robots` at `step`, indexed.
    pub fn new(step: usize, robots: Vec<BroadcastEntry>) -> Self {
        let mut b = Broadcast {
            step,
            robots,
            grid: None,
        };
        b.reindex();
        b
    }

    /// Rebuild the broad phase after entries changed (every entry must have the same
    /// number of poses; otherwise, or for teams too large to index, there is none).
    pub fn reindex(&mut self) {
        let tracks: Vec<&Track> = self.robots.iter().map(|e| e.track.as_ref()).collect();
        self.grid = TrackGrid::new(&tracks).map(Arc::new);
    }
}
