//! ROS 2 interoperability (feature `ros2`): dmbd's plans as ROS 2 messages, recorded to
//! MCAP ([`mcap`], `--mcap FILE`) and served live over DDS ([`live`], `dmbd ros2`). An
//! adapter over the world, plan and execution types; nothing else depends on it.
//!
//! # Frames and conventions (REP-103, REP-105)
//!
//! * One fixed frame, `map`: x east, y north, z up, metres. Every pose and path is in it.
//! * Each robot has a frame `<robot>/base_link` at its *reference point*: the point the
//!   dynamics model moves and the goal and validation checks measure, with x along the
//!   heading. For a `Circle` footprint it is the disc's centre. For a `Rect` footprint
//!   the box reaches `rear · length` behind it and `(1 − rear) · length` ahead of it; for
//!   the `Bicycle` and `ElevatorBicycle` models it is the point whose velocity lies along
//!   the heading, i.e. the rear axle of the kinematic bicycle (the reference's worlds draw
//!   the body with `rear = 0.8` around it; see docs/world_format.md). A
//!   `DoubleIntegrator` has no heading: its yaw is 0.
//! * Yaw is counter-clockwise from +x, wrapped to (−π, π] in every message (the planner
//!   never wraps its heading state).
//! * z is the robot's height: the `ElevatorBicycle`'s z state, else its floor (0 in flat
//!   worlds). Obstacles are spheres at their centre height.
//! * Step k of a plan is stamped `t₀ + k · dt`.
//!
//! Robot names become ROS name tokens ([`convert::ros_names`]): `r0` stays `r0`, `blue
//! car` becomes `blue_car`.

pub mod convert;
pub mod live;
pub mod mcap;
pub mod msgs;

/// What can go wrong writing a recording or running the node.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// The MCAP writer failed.
    #[error("MCAP: {0}")]
    Mcap(#[from] ::mcap::McapError),
    /// A message could not be CDR-encoded.
    #[error("CDR encoding: {0}")]
    Cdr(#[from] cdr_encoding::Error),
    /// A message type without a definition here (a bug).
    #[error("no message definition for {0}")]
    UnknownType(&'static str),
    /// Reading or writing a file.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// DDS (RustDDS / ros2-client) refused an operation.
    #[error("DDS: {0}")]
    Dds(String),
    /// The planner failed (not a failed validation: an error).
    #[error("planning: {0}")]
    Plan(String),
}
