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
//! - `session` (feature `zenoh`): the zenoh peer sessions, loopback-only by default
//!   (multicast scouting and gossip off), through zenoh's synchronous `Wait` API (no async
//!   runtime in our code).
//!
//! Not built yet: round deadlines that mark robots stale or lost (a missed deadline fails
//! the run), rejoin, fault injection, TLS/ACL configuration passthrough.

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
    /// The other side went away.
    #[error("the link is closed")]
    Closed,
    /// A round's deadline passed without every robot's update.
    #[error(
        "round {round}: no update from {} within {:.1} s (stale and lost robots are not handled yet)",
        missing.join(", "), deadline.as_secs_f64()
    )]
    Deadline {
        /// The round.
        round: usize,
        /// Robots whose update did not come.
        missing: Vec<String>,
        /// The deadline.
        deadline: Duration,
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

/// Timing of the exchange, shared by both sides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// A round fails when not complete within this.
    pub deadline: Duration,
    /// A robot resends its latest message when nothing came for this long (covers the
    /// start, before the peers have seen each other's subscriptions).
    pub resend: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            deadline: Duration::from_secs(30),
            resend: Duration::from_secs(1),
        }
    }
}

#[cfg(test)]
mod tests;
