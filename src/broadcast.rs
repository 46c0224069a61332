//! What robots know of each other: the server's broadcast of every robot's pose
//! trajectory (public information only: names, footprints, poses), each entry prepared
//! once as a shared [`Track`], with a per-step broad phase over all of them.
//!
//! The broadcast sits below the backends and the team: a robot's private problem turns it
//! into its neighbours ([`crate::problem::LocalProblem::neighbours`]), the backends see
//! only those, and the team's server system builds it from the robots' updates.

use std::sync::Arc;

use bevy_ecs::prelude::Resource;

use crate::geometry::Footprint;
use crate::geometry::track::{Track, TrackGrid};
use crate::math::Pose;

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
