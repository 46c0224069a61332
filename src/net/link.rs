//! The [`Link`] trait (one side's way to send and receive raw messages) and [`memory`], an
//! in-memory star of links for tests.

use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::Duration;

use super::NetError;
use super::faults::Injected;

/// One side's connection: the server's to all robots, or a robot's to the server.
pub trait Link {
    /// Send one message (the server's reach every robot).
    fn send(&mut self, bytes: Vec<u8>) -> Result<(), NetError>;
    /// Wait up to `timeout` for the next message (`None` when none came).
    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, NetError>;
    /// What fault injection did to this side's sends (nothing, unless it is a
    /// [`super::faults::FaultyLink`]).
    fn injected(&self) -> Injected {
        Injected::default()
    }
}

/// The server's end of an in-memory star.
pub struct MemoryServer {
    inbox: Receiver<Vec<u8>>,
    robots: Vec<Sender<Vec<u8>>>,
}

/// A robot's end of an in-memory star.
pub struct MemoryRobot {
    inbox: Receiver<Vec<u8>>,
    server: Sender<Vec<u8>>,
}

/// An in-memory server and `n` robot links connected to it.
pub fn memory(n: usize) -> (MemoryServer, Vec<MemoryRobot>) {
    let (to_server, inbox) = channel();
    let mut robots = Vec::with_capacity(n);
    let mut ends = Vec::with_capacity(n);
    for _ in 0..n {
        let (tx, rx) = channel();
        robots.push(tx);
        ends.push(MemoryRobot {
            inbox: rx,
            server: to_server.clone(),
        });
    }
    (MemoryServer { inbox, robots }, ends)
}

fn recv(rx: &Receiver<Vec<u8>>, timeout: Duration) -> Result<Option<Vec<u8>>, NetError> {
    match rx.recv_timeout(timeout) {
        Ok(b) => Ok(Some(b)),
        Err(RecvTimeoutError::Timeout) => Ok(None),
        Err(RecvTimeoutError::Disconnected) => Err(NetError::Closed),
    }
}

impl Link for MemoryServer {
    fn send(&mut self, bytes: Vec<u8>) -> Result<(), NetError> {
        // a robot that already finished has dropped its end: not an error for a broadcast
        for r in &self.robots {
            let _ = r.send(bytes.clone());
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, NetError> {
        recv(&self.inbox, timeout)
    }
}

impl Link for MemoryRobot {
    fn send(&mut self, bytes: Vec<u8>) -> Result<(), NetError> {
        self.server.send(bytes).map_err(|_| NetError::Closed)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Vec<u8>>, NetError> {
        recv(&self.inbox, timeout)
    }
}
