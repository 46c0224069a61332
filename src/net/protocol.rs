//! The wire protocol between `dmbd serve` and `dmbd robot`: versioned, length-checked
//! binary messages, and a [`Checker`] that rejects (and counts) everything that does not
//! fit the run.
//!
//! Every message starts with a fixed header: the magic `DMBD`, the protocol version
//! ([`VERSION`], u16), the message kind (u8), the world hash ([`world_hash`], u64), the
//! round (u32) and the robot id (u32); all little endian. Round 0 carries the robots'
//! initial iterates; round `r ≥ 1` the iterates after denoising step `r − 1`. Floats travel
//! as their IEEE bits, so a plan over the network is bit-identical to one in memory.
//!
//! Decoding never panics and never allocates more than the input could hold: every count
//! is checked against the bytes that remain before anything is reserved.

use crate::math::{Pose, Real};

/// Protocol version; a message of another version is rejected.
pub const VERSION: u16 = 1;
/// The first bytes of every message.
pub const MAGIC: [u8; 4] = *b"DMBD";
/// Header length in bytes.
pub const HEADER_LEN: usize = 4 + 2 + 1 + 8 + 4 + 4;
/// Largest message accepted (bytes): far above any real world, far below harm.
pub const MAX_MESSAGE: usize = 64 << 20;

/// Hash of a run's inputs (world file text, seed and the overrides that change the world),
/// FNV-1a 64: two processes agree on it exactly when they plan the same problem.
pub fn world_hash(text: &str, seed: u64, extra: &[u64]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: &[u8]| {
        for x in b {
            h ^= u64::from(*x);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(text.as_bytes());
    eat(&seed.to_le_bytes());
    for e in extra {
        eat(&e.to_le_bytes());
    }
    h
}

/// The fixed part of every message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Protocol version of the sender.
    pub version: u16,
    /// Hash of the sender's world.
    pub world: u64,
    /// Round number.
    pub round: u32,
    /// Robot id (sender of an update or final; 0 in server messages).
    pub robot: u32,
}

/// What a robot reports with its last iterate.
#[derive(Clone, Debug, PartialEq)]
pub struct FinalReport {
    /// Poses `x(1) … x(T)` of the final iterate (the round's update).
    pub poses: Vec<Pose>,
    /// Final controls (`T × m`, row-major).
    pub controls: Vec<Real>,
    /// Candidate rollouts, rollout steps and pair checks this robot did.
    pub counts: [u64; 3],
    /// Best candidate cost of the last step.
    pub best_cost: Real,
    /// Messages this robot sent again because no answer came in time.
    pub resends: u64,
    /// Per round from 1: seconds from sending the update until the broadcast came.
    pub waits_s: Vec<f64>,
}

/// A message's body.
#[derive(Clone, Debug, PartialEq)]
pub enum Body {
    /// Robot → server: the robot's pose trajectory after the round.
    Update(Vec<Pose>),
    /// Robot → server: the last round's update with the final controls.
    Final(FinalReport),
    /// Server → robots: every robot's pose trajectory of the round, by id.
    Broadcast(Vec<Vec<Pose>>),
    /// Server → robots: all finals are in; stop.
    Done,
}

/// A whole message.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Header.
    pub header: Header,
    /// Body.
    pub body: Body,
}

/// Why bytes did not decode.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than what it announces.
    #[error("truncated message")]
    Truncated,
    /// Not a dmbd message.
    #[error("bad magic")]
    BadMagic,
    /// Unknown message kind.
    #[error("unknown message kind {0}")]
    UnknownKind(u8),
    /// Bytes after the end of the message.
    #[error("{0} trailing bytes")]
    Trailing(usize),
    /// Larger than [`MAX_MESSAGE`].
    #[error("message of {0} bytes is too large")]
    TooLarge(usize),
}

const KIND_UPDATE: u8 = 1;
const KIND_FINAL: u8 = 2;
const KIND_BROADCAST: u8 = 3;
const KIND_DONE: u8 = 4;

fn put_poses(out: &mut Vec<u8>, poses: &[Pose]) {
    out.extend_from_slice(&(poses.len() as u32).to_le_bytes());
    for p in poses {
        for v in [p.x, p.y, p.theta, p.z] {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        }
    }
}

/// Encode a message.
pub fn encode(m: &Message) -> Vec<u8> {
    let h = &m.header;
    let mut out = Vec::with_capacity(HEADER_LEN + 64);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&h.version.to_le_bytes());
    out.push(match m.body {
        Body::Update(_) => KIND_UPDATE,
        Body::Final(_) => KIND_FINAL,
        Body::Broadcast(_) => KIND_BROADCAST,
        Body::Done => KIND_DONE,
    });
    out.extend_from_slice(&h.world.to_le_bytes());
    out.extend_from_slice(&h.round.to_le_bytes());
    out.extend_from_slice(&h.robot.to_le_bytes());
    match &m.body {
        Body::Update(p) => put_poses(&mut out, p),
        Body::Final(f) => {
            put_poses(&mut out, &f.poses);
            out.extend_from_slice(&(f.controls.len() as u32).to_le_bytes());
            for c in &f.controls {
                out.extend_from_slice(&c.to_bits().to_le_bytes());
            }
            for c in f.counts {
                out.extend_from_slice(&c.to_le_bytes());
            }
            out.extend_from_slice(&f.best_cost.to_bits().to_le_bytes());
            out.extend_from_slice(&f.resends.to_le_bytes());
            out.extend_from_slice(&(f.waits_s.len() as u32).to_le_bytes());
            for w in &f.waits_s {
                out.extend_from_slice(&w.to_bits().to_le_bytes());
            }
        }
        Body::Broadcast(rows) => {
            out.extend_from_slice(&(rows.len() as u32).to_le_bytes());
            for r in rows {
                put_poses(&mut out, r);
            }
        }
        Body::Done => {}
    }
    out
}

/// A bounds-checked cursor.
struct Reader<'a> {
    b: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.b.len() < n {
            return Err(DecodeError::Truncated);
        }
        let (a, rest) = self.b.split_at(n);
        self.b = rest;
        Ok(a)
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.arr()?))
    }
    fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_bits(self.u32()?))
    }
    /// A count of items of `size` bytes each, checked against what remains.
    fn count(&mut self, size: usize) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        if n.checked_mul(size).is_none_or(|b| b > self.b.len()) {
            return Err(DecodeError::Truncated);
        }
        Ok(n)
    }
    fn poses(&mut self) -> Result<Vec<Pose>, DecodeError> {
        let n = self.count(16)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(Pose {
                x: self.f32()?,
                y: self.f32()?,
                theta: self.f32()?,
                z: self.f32()?,
            });
        }
        Ok(v)
    }
}

/// Decode bytes into a message (structure only; [`Checker`] judges the content).
pub fn decode(bytes: &[u8]) -> Result<Message, DecodeError> {
    if bytes.len() > MAX_MESSAGE {
        return Err(DecodeError::TooLarge(bytes.len()));
    }
    let mut r = Reader { b: bytes };
    if r.arr::<4>()? != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    let version = u16::from_le_bytes(r.arr()?);
    let kind = r.arr::<1>()?[0];
    let header = Header {
        version,
        world: r.u64()?,
        round: r.u32()?,
        robot: r.u32()?,
    };
    let body = match kind {
        KIND_UPDATE => Body::Update(r.poses()?),
        KIND_FINAL => {
            let poses = r.poses()?;
            let n = r.count(4)?;
            let mut controls = Vec::with_capacity(n);
            for _ in 0..n {
                controls.push(r.f32()?);
            }
            let counts = [r.u64()?, r.u64()?, r.u64()?];
            let best_cost = r.f32()?;
            let resends = r.u64()?;
            let n = r.count(8)?;
            let mut waits_s = Vec::with_capacity(n);
            for _ in 0..n {
                waits_s.push(f64::from_bits(r.u64()?));
            }
            Body::Final(FinalReport {
                poses,
                controls,
                counts,
                best_cost,
                resends,
                waits_s,
            })
        }
        KIND_BROADCAST => {
            let n = r.count(4)?;
            let mut rows = Vec::with_capacity(n);
            for _ in 0..n {
                rows.push(r.poses()?);
            }
            Body::Broadcast(rows)
        }
        KIND_DONE => Body::Done,
        k => return Err(DecodeError::UnknownKind(k)),
    };
    if !r.b.is_empty() {
        return Err(DecodeError::Trailing(r.b.len()));
    }
    Ok(Message { header, body })
}

/// Why a message was rejected, one counter each.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rejections {
    /// Bytes that did not decode.
    pub malformed: u64,
    /// Another protocol version.
    pub version: u64,
    /// Another world (or seed, or overrides).
    pub world: u64,
    /// A robot id outside the roster.
    pub unknown_robot: u64,
    /// A round already closed (late or replayed).
    pub past_step: u64,
    /// A round not yet open.
    pub future_step: u64,
    /// A trajectory, control vector or roster of the wrong length.
    pub shape: u64,
    /// NaN or infinite numbers.
    pub non_finite: u64,
    /// A kind the receiver never expects (e.g. a broadcast sent to the server).
    pub unexpected: u64,
}

impl Rejections {
    /// All rejections.
    pub fn total(&self) -> u64 {
        self.malformed
            + self.version
            + self.world
            + self.unknown_robot
            + self.past_step
            + self.future_step
            + self.shape
            + self.non_finite
            + self.unexpected
    }
}

/// What a receiver knows about the run, to judge messages against.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Checker {
    /// Hash of this run's world.
    pub world: u64,
    /// Horizon T (poses per trajectory).
    pub horizon: usize,
    /// Control length `T·m` per robot id.
    pub control_len: Vec<usize>,
    /// Counters.
    pub rejected: Rejections,
}

/// A message that passed the [`Checker`].
#[derive(Clone, Debug, PartialEq)]
pub struct Accepted {
    /// Robot id (sender, for robot messages).
    pub robot: usize,
    /// Round.
    pub round: usize,
    /// Body.
    pub body: Body,
}

fn finite_poses(p: &[Pose]) -> bool {
    p.iter()
        .all(|p| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite() && p.z.is_finite())
}

impl Checker {
    /// A checker for a run of `world` with horizon `horizon` and robots of the given
    /// control lengths.
    pub fn new(world: u64, horizon: usize, control_len: Vec<usize>) -> Self {
        Checker {
            world,
            horizon,
            control_len,
            rejected: Rejections::default(),
        }
    }

    /// Server side: accept a robot's update or final for round `round`, or for the round
    /// just before it (`round − 1`, a resend by a robot that missed the broadcast). Anything
    /// else is counted and dropped.
    pub fn robot_message(&mut self, bytes: &[u8], round: usize) -> Option<Accepted> {
        let m = self.common(bytes)?;
        let robot = m.header.robot as usize;
        if robot >= self.control_len.len() {
            self.rejected.unknown_robot += 1;
            return None;
        }
        let r = m.header.round as usize;
        if r + 1 < round {
            self.rejected.past_step += 1;
            return None;
        }
        if r > round {
            self.rejected.future_step += 1;
            return None;
        }
        let ok_shape = match &m.body {
            Body::Update(p) => p.len() == self.horizon,
            Body::Final(f) => {
                f.poses.len() == self.horizon && f.controls.len() == self.control_len[robot]
            }
            Body::Broadcast(_) | Body::Done => {
                self.rejected.unexpected += 1;
                return None;
            }
        };
        if !ok_shape {
            self.rejected.shape += 1;
            return None;
        }
        let finite = match &m.body {
            Body::Update(p) => finite_poses(p),
            Body::Final(f) => {
                finite_poses(&f.poses)
                    && f.controls.iter().all(|c| c.is_finite())
                    && !f.best_cost.is_nan()
                    && f.waits_s.iter().all(|w| w.is_finite())
            }
            _ => true,
        };
        if !finite {
            self.rejected.non_finite += 1;
            return None;
        }
        Some(Accepted {
            robot,
            round: r,
            body: m.body,
        })
    }

    /// Robot side: accept the server's broadcast of exactly `round`, or a `Done`.
    pub fn server_message(&mut self, bytes: &[u8], round: usize) -> Option<Accepted> {
        let m = self.common(bytes)?;
        let r = m.header.round as usize;
        match &m.body {
            Body::Broadcast(rows) => {
                if r < round {
                    self.rejected.past_step += 1;
                    return None;
                }
                if r > round {
                    self.rejected.future_step += 1;
                    return None;
                }
                if rows.len() != self.control_len.len()
                    || rows.iter().any(|p| p.len() != self.horizon)
                {
                    self.rejected.shape += 1;
                    return None;
                }
                if !rows.iter().all(|p| finite_poses(p)) {
                    self.rejected.non_finite += 1;
                    return None;
                }
            }
            Body::Done => {}
            Body::Update(_) | Body::Final(_) => {
                self.rejected.unexpected += 1;
                return None;
            }
        }
        Some(Accepted {
            robot: m.header.robot as usize,
            round: r,
            body: m.body,
        })
    }

    fn common(&mut self, bytes: &[u8]) -> Option<Message> {
        let Ok(m) = decode(bytes) else {
            self.rejected.malformed += 1;
            return None;
        };
        if m.header.version != VERSION {
            self.rejected.version += 1;
            return None;
        }
        if m.header.world != self.world {
            self.rejected.world += 1;
            return None;
        }
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(i: usize) -> Pose {
        Pose {
            x: i as Real * 0.5,
            y: -(i as Real),
            theta: 0.1,
            z: 0.0,
        }
    }

    fn header(round: u32, robot: u32) -> Header {
        Header {
            version: VERSION,
            world: 42,
            round,
            robot,
        }
    }

    fn samples() -> Vec<Message> {
        let poses: Vec<Pose> = (0..3).map(pose).collect();
        vec![
            Message {
                header: header(2, 1),
                body: Body::Update(poses.clone()),
            },
            Message {
                header: header(2, 0),
                body: Body::Final(FinalReport {
                    poses: poses.clone(),
                    controls: vec![0.25, -1.0, f32::MIN_POSITIVE, 3.0, 4.0, 5.0],
                    counts: [1, 2, 3],
                    best_cost: 7.5,
                    resends: 1,
                    waits_s: vec![0.001, 0.002],
                }),
            },
            Message {
                header: header(2, 0),
                body: Body::Broadcast(vec![poses.clone(), poses]),
            },
            Message {
                header: header(2, 0),
                body: Body::Done,
            },
        ]
    }

    fn checker() -> Checker {
        Checker::new(42, 3, vec![6, 6])
    }

    #[test]
    fn round_trips_bit_for_bit() {
        for m in samples() {
            assert_eq!(decode(&encode(&m)), Ok(m));
        }
    }

    #[test]
    fn checker_rejects_and_counts() {
        let good = &samples()[0];
        let mut c = checker();
        assert!(c.robot_message(&encode(good), 2).is_some());
        assert!(
            c.robot_message(&encode(good), 3).is_some(),
            "resend of the previous round"
        );
        let mut m = good.clone();
        m.header.version = 2;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.header.world = 43;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.header.robot = 2;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        assert!(c.robot_message(&encode(good), 4).is_none(), "past step");
        assert!(c.robot_message(&encode(good), 1).is_none(), "future step");
        let mut m = good.clone();
        m.body = Body::Update(vec![pose(0)]);
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.body = Body::Update(vec![
            pose(0),
            pose(1),
            Pose {
                x: f32::NAN,
                ..pose(2)
            },
        ]);
        assert!(c.robot_message(&encode(&m), 2).is_none());
        assert!(c.robot_message(&encode(&samples()[2]), 2).is_none());
        assert!(c.robot_message(b"DMBD", 2).is_none());
        let r = c.rejected;
        assert_eq!(
            [
                r.version,
                r.world,
                r.unknown_robot,
                r.past_step,
                r.future_step,
                r.shape,
                r.non_finite,
                r.unexpected,
                r.malformed
            ],
            [1; 9]
        );
        // the robot side
        let mut c = checker();
        assert!(c.server_message(&encode(&samples()[2]), 2).is_some());
        assert!(c.server_message(&encode(&samples()[2]), 3).is_none());
        assert!(c.server_message(&encode(&samples()[0]), 2).is_none());
        assert_eq!(c.rejected.total(), 2);
    }

    #[test]
    fn huge_counts_do_not_allocate() {
        let mut b = encode(&samples()[2]);
        // the robot count sits right after the header
        b[HEADER_LEN..HEADER_LEN + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(decode(&b), Err(DecodeError::Truncated));
    }

    #[test]
    fn world_hash_sees_text_seed_and_overrides() {
        let h = world_hash("a", 0, &[]);
        assert_ne!(h, world_hash("b", 0, &[]));
        assert_ne!(h, world_hash("a", 1, &[]));
        assert_ne!(h, world_hash("a", 0, &[32]));
        assert_eq!(h, world_hash("a", 0, &[]));
    }
}
