//! Robots as separate processes (issue 6): the wire protocol, the server's and a robot's
//! side of a DMBD plan over any message [`Link`], and (feature `zenoh`) the zenoh link.
//!
//! What this module owns:
//! - [`protocol`]: the versioned, length-checked messages and the [`protocol::Checker`]
//!   that rejects and counts messages for another world or version, unknown robots, past
//!   or future rounds, wrong shapes and non-finite numbers;
//! - [`server`]: `dmbd serve`'s loop, which knows robot ids, names and the schedule (never
//!   an objective), collects every robot's pose trajectory per round and publishes the
//!   aggregate;
//! - [`robot`]: `dmbd robot`'s loop, which keeps only its own [`crate::problem::LocalProblem`]
//!   and the public roster, and denoises its single job with a CPU backend each round;
//! - [`link`]: the [`Link`] trait and an in-memory link (tests, no zenoh needed);
//! - [`faults`]: sender-side fault injection for experiments (`--drop`, `--delay`);
//! - `session` (feature `zenoh`): the zenoh peer sessions, loopback-only by default
//!   (multicast scouting and gossip off) and layered over a user's zenoh configuration
//!   file (TLS, access control), through zenoh's synchronous `Wait` API (no async runtime
//!   in our code).
//!
//! Faults ([`Timing`]): every robot must join (round 0) within `join`; after that a round
//! closes at its `deadline`, a robot whose update is missing is rebroadcast with its last
//! known trajectory and counted stale for that round, one that misses `lost_after`
//! consecutive rounds is reported lost (the server stops waiting for it; its plan is its
//! last known controls), and a robot heard from again rejoins. A restarted robot process
//! gets a [`protocol::Resume`] with its last accepted controls and the latest broadcast and
//! catches up from there. Without faults none of this happens and the plan is bit-identical
//! to the in-process one.

pub mod faults;
pub mod link;
pub mod protocol;
pub mod robot;
pub mod server;
#[cfg(feature = "zenoh")]
pub mod session;

pub use link::Link;

use std::time::Duration;

/// Errors of a networked plan.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The zenoh session failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A zenoh configuration file could not be read or used.
    #[error("zenoh configuration {file}: {message}")]
    Config {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The other side went away.
    #[error("the link is closed")]
    Closed,
    /// Not every robot joined (sent its initial iterate) in time.
    #[error(
        "round 0: no update from {} within {:.1} s (every robot must join before the plan starts)",
        missing.join(", "), timeout.as_secs_f64()
    )]
    Join {
        /// Robots that did not join.
        missing: Vec<String>,
        /// The join timeout.
        timeout: Duration,
    },
    /// The robot stopped itself at a step, as asked (`--crash-at`, fault injection).
    #[error("robot {robot}: crashed on purpose at step {step}")]
    Crashed {
        /// The robot.
        robot: String,
        /// The step.
        step: usize,
    },
    /// A robot waited too long for the server.
    #[error("robot {robot}: no {what} from the server within {:.1} s", deadline.as_secs_f64())]
    NoServer {
        /// The robot.
        robot: String,
        /// What it waited for.
        what: String,
        /// The deadline.
        deadline: Duration,
    },
    /// No robot of that name in the world.
    #[error("no robot named {name:?} in the world (robots: {})", known.join(", "))]
    UnknownRobot {
        /// The name asked for.
        name: String,
        /// The world's robots.
        known: Vec<String>,
    },
}

/// Timing of the exchange and the fault rules, shared by both sides (plain data).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Server: every robot's initial iterate must come within this (round 0). Default 30 s.
    pub join: Duration,
    /// Server: a round closes this long after the previous broadcast even when updates are
    /// missing; the missing robots are stale for the round. Default 1 s.
    pub deadline: Duration,
    /// Server: a robot that misses this many consecutive rounds is lost. Default 5.
    pub lost_after: usize,
    /// Robot: resend the latest message when nothing came for this long (covers dropped
    /// messages and the start, before the peers have seen each other's subscriptions).
    /// Default 20 ms: a lost message costs about this much; a round slower than it costs
    /// one duplicate update per robot (counted and ignored).
    pub resend: Duration,
    /// Robot: give up when the server has said nothing usable for this long. Default 30 s.
    pub server_timeout: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            join: Duration::from_secs(30),
            deadline: Duration::from_secs(1),
            lost_after: 5,
            resend: Duration::from_millis(20),
            server_timeout: Duration::from_secs(30),
        }
    }
}

#[cfg(test)]
mod tests;
