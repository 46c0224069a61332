//! Fault injection for experiments (`--drop P`, `--delay MS±J`): a [`FaultyLink`] wraps
//! any [`Link`] and, on the sending side of each process, drops every message with
//! probability P and holds the others back by a uniform draw in `[MS − J, MS + J]`.
//!
//! What this module owns: the settings ([`Faults`], parsed and validated from the flags'
//! text), the wrapper, and its counters ([`Injected`]). Each process draws from its own
//! generator seeded with (fault seed, process), so an experiment is reproducible up to the
//! operating system's scheduling. A delay blocks the sender (the message waits in the
//! process, order is kept, as on a slow link); receiving is never touched, so what a
//! process hears is exactly what the others' links let through.

use std::time::Duration;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use super::{Link, NetError};

/// Faults to inject on a process's sending side. Defaults: none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Faults {
    /// Probability that a message is dropped, in [0, 1].
    pub drop: f64,
    /// Mean delay of a message that is sent (ms, ≥ 0).
    pub delay_ms: f64,
    /// Half-width of the uniform jitter around the delay (ms, ≥ 0); a draw below 0 is 0.
    pub jitter_ms: f64,
}

/// Bad fault-injection input; the message names the flag.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FaultError {
    /// `--drop` is not a probability.
    #[error("--drop: {0:?} is not a probability in [0, 1] (e.g. 0.1)")]
    Drop(String),
    /// `--delay` is not `MS` or `MS±J`.
    #[error("--delay: {0:?} is not MS or MS±J (milliseconds ≥ 0, e.g. 20±5 or 20+-5)")]
    Delay(String),
}

impl Faults {
    /// True when nothing is injected.
    pub fn is_none(&self) -> bool {
        self.drop == 0.0 && self.delay_ms == 0.0 && self.jitter_ms == 0.0
    }

    /// Parse `--drop P`.
    pub fn parse_drop(text: &str) -> Result<f64, FaultError> {
        match text.trim().parse::<f64>() {
            Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
            _ => Err(FaultError::Drop(text.to_string())),
        }
    }

    /// Parse `--delay MS`, `MS±J` or `MS+-J` into (delay, jitter) in ms.
    pub fn parse_delay(text: &str) -> Result<(f64, f64), FaultError> {
        let bad = || FaultError::Delay(text.to_string());
        let t = text.trim();
        let (ms, j) = match t.split_once('±').or_else(|| t.split_once("+-")) {
            Some((a, b)) => (a, Some(b)),
            None => (t, None),
        };
        let num = |s: &str| -> Result<f64, FaultError> {
            match s.trim().parse::<f64>() {
                Ok(v) if (0.0..=3_600_000.0).contains(&v) => Ok(v),
                _ => Err(bad()),
            }
        };
        Ok((num(ms)?, j.map(num).transpose()?.unwrap_or(0.0)))
    }
}

/// What a process's fault injection did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Injected {
    /// Messages dropped.
    pub dropped: u64,
    /// Messages sent late (a delay above zero was drawn).
    pub delayed: u64,
}

/// A [`Link`] whose sends suffer [`Faults`].
pub struct FaultyLink<L> {
    inner: L,
    faults: Faults,
    rng: Xoshiro256PlusPlus,
    injected: Injected,
}

impl<L: Link> FaultyLink<L> {
    /// Wrap `inner`; `stream` tells the processes apart (the server and each robot id), so
    /// no two draw the same faults.
    pub fn new(inner: L, faults: Faults, seed: u64, stream: u64) -> Self {
        let s = seed ^ stream.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        FaultyLink {
            inner,
            faults,
            rng: Xoshiro256PlusPlus::seed_from_u64(s),
            injected: Injected::default(),
        }
    }

    /// The wrapped link.
    pub fn into_inner(self) -> L {
        self.inner
    }
}

impl<L: Link> Link for FaultyLink<L> {
    fn send(&mut self, bytes: Vec<u8>) -> Result<(), NetError> {
        let f = self.faults;
        if f.drop > 0.0 && self.rng.random::<f64>() < f.drop {
            self.injected.dropped += 1;
            return Ok(());
        }
        if f.delay_ms > 0.0 || f.jitter_ms > 0.0 {
            let d = f.delay_ms + f.jitter_ms * (2.0 * self.rng.random::<f64>() - 1.0);
            if d > 0.0 {
                self.injected.delayed += 1;
                std::thread::sleep(Duration::from_secs_f64(d / 1e3));
            }
        }
        self.inner.send(bytes)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, NetError> {
        self.inner.recv(timeout)
    }

    fn injected(&self) -> Injected {
        self.injected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::link;

    #[test]
    fn flags_parse_and_name_themselves_when_bad() {
        assert_eq!(Faults::parse_drop("0.1"), Ok(0.1));
        assert_eq!(Faults::parse_drop("1"), Ok(1.0));
        for bad in ["-0.1", "1.5", "NaN", "ten", ""] {
            let e = Faults::parse_drop(bad).unwrap_err().to_string();
            assert!(e.starts_with("--drop"), "{e}");
        }
        assert_eq!(Faults::parse_delay("20"), Ok((20.0, 0.0)));
        assert_eq!(Faults::parse_delay("20±5"), Ok((20.0, 5.0)));
        assert_eq!(Faults::parse_delay(" 20 +- 5.5 "), Ok((20.0, 5.5)));
        for bad in ["-1", "20±-5", "20±", "±5", "x", "inf", "20±5±1"] {
            let e = Faults::parse_delay(bad).unwrap_err().to_string();
            assert!(e.starts_with("--delay"), "{bad}: {e}");
        }
    }

    #[test]
    fn drops_at_the_given_rate_reproducibly() {
        let run = |seed| {
            let (server, mut robots) = link::memory(1);
            let faults = Faults {
                drop: 0.2,
                ..Faults::default()
            };
            let mut l = FaultyLink::new(robots.pop().unwrap(), faults, seed, 3);
            for i in 0..2000u32 {
                l.send(i.to_le_bytes().to_vec()).unwrap();
            }
            let mut server = server;
            let mut got = Vec::new();
            while let Some(b) = server.recv(Duration::ZERO).unwrap() {
                got.push(b);
            }
            assert_eq!(got.len() as u64 + l.injected().dropped, 2000);
            got
        };
        let a = run(7);
        assert_eq!(a, run(7), "same seed, same drops");
        assert_ne!(a, run(8));
        let kept = a.len() as f64 / 2000.0;
        assert!((kept - 0.8).abs() < 0.03, "kept {kept}");
    }

    #[test]
    fn delay_holds_the_sender_back() {
        let (_server, mut robots) = link::memory(1);
        let faults = Faults {
            delay_ms: 30.0,
            jitter_ms: 10.0,
            ..Faults::default()
        };
        let mut l = FaultyLink::new(robots.pop().unwrap(), faults, 0, 0);
        let t = std::time::Instant::now();
        for _ in 0..3 {
            l.send(vec![1]).unwrap();
        }
        let ms = t.elapsed().as_secs_f64() * 1e3;
        assert!(ms >= 60.0, "{ms} ms");
        assert_eq!(l.injected().delayed, 3);
    }
}
