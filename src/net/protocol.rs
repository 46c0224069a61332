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
//! Version 2 (faults): an update carries the robot's controls next to its pose trajectory,
//! so the server holds every robot's last known iterate (rebroadcast while it is stale, the
//! plan of a lost robot, and the [`Body::Resume`] that lets a restarted robot rejoin).
//!
//! Decoding never panics and never allocates more than the input could hold: every count
//! is checked against the bytes that remain before anything is reserved.

use crate::math::{Pose, Real};

/// Protocol version; a message of another version is rejected.
pub const VERSION: u16 = 2;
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

/// A robot's iterate after a round: its pose trajectory (what the others see) and its
/// controls (what the server keeps for a stale, lost or restarted robot).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Update {
    /// Poses `x(1) … x(T)`.
    pub poses: Vec<Pose>,
    /// Controls (`T × m`, row-major).
    pub controls: Vec<Real>,
}

/// Server → one robot that is behind what the server knows of it (it restarted): its own
/// last accepted iterate and the latest broadcast, so it continues from the current step.
#[derive(Clone, Debug, PartialEq)]
pub struct Resume {
    /// Denoising steps applied to `controls` (the round of the robot's last accepted update).
    pub step: u32,
    /// The robot's last accepted controls.
    pub controls: Vec<Real>,
    /// The latest broadcast (of the header's round), by robot id.
    pub rows: Vec<Vec<Pose>>,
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
    /// Messages this robot's fault injection dropped (`--drop`).
    pub dropped: u64,
    /// Messages this robot's fault injection delayed (`--delay`).
    pub delayed: u64,
    /// Per round from 1: seconds from sending the update until the broadcast came.
    pub waits_s: Vec<f64>,
}

/// A message's body.
#[derive(Clone, Debug, PartialEq)]
pub enum Body {
    /// Robot → server: the robot's iterate after the round.
    Update(Update),
    /// Robot → server: the last round's update with the final controls.
    Final(FinalReport),
    /// Server → robots: every robot's pose trajectory of the round, by id.
    Broadcast(Vec<Vec<Pose>>),
    /// Server → robots: all finals are in; stop.
    Done,
    /// Server → the robot of the header's id: rejoin (see [`Resume`]).
    Resume(Resume),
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
const KIND_RESUME: u8 = 5;

fn put_poses(out: &mut Vec<u8>, poses: &[Pose]) {
    out.extend_from_slice(&(poses.len() as u32).to_le_bytes());
    for p in poses {
        for v in [p.x, p.y, p.theta, p.z] {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        }
    }
}

fn put_reals(out: &mut Vec<u8>, v: &[Real]) {
    out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    for c in v {
        out.extend_from_slice(&c.to_bits().to_le_bytes());
    }
}

fn put_rows(out: &mut Vec<u8>, rows: &[Vec<Pose>]) {
    out.extend_from_slice(&(rows.len() as u32).to_le_bytes());
    for r in rows {
        put_poses(out, r);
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
        Body::Resume(_) => KIND_RESUME,
    });
    out.extend_from_slice(&h.world.to_le_bytes());
    out.extend_from_slice(&h.round.to_le_bytes());
    out.extend_from_slice(&h.robot.to_le_bytes());
    match &m.body {
        Body::Update(u) => {
            put_poses(&mut out, &u.poses);
            put_reals(&mut out, &u.controls);
        }
        Body::Final(f) => {
            put_poses(&mut out, &f.poses);
            put_reals(&mut out, &f.controls);
            for c in f.counts {
                out.extend_from_slice(&c.to_le_bytes());
            }
            out.extend_from_slice(&f.best_cost.to_bits().to_le_bytes());
            out.extend_from_slice(&f.resends.to_le_bytes());
            out.extend_from_slice(&f.dropped.to_le_bytes());
            out.extend_from_slice(&f.delayed.to_le_bytes());
            out.extend_from_slice(&(f.waits_s.len() as u32).to_le_bytes());
            for w in &f.waits_s {
                out.extend_from_slice(&w.to_bits().to_le_bytes());
            }
        }
        Body::Broadcast(rows) => put_rows(&mut out, rows),
        Body::Done => {}
        Body::Resume(r) => {
            out.extend_from_slice(&r.step.to_le_bytes());
            put_reals(&mut out, &r.controls);
            put_rows(&mut out, &r.rows);
        }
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
    fn reals(&mut self) -> Result<Vec<Real>, DecodeError> {
        let n = self.count(4)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(self.f32()?);
        }
        Ok(v)
    }
    fn rows(&mut self) -> Result<Vec<Vec<Pose>>, DecodeError> {
        // every row holds at least its own count
        let n = self.count(4)?;
        let mut rows = Vec::with_capacity(n);
        for _ in 0..n {
            rows.push(self.poses()?);
        }
        Ok(rows)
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
        KIND_UPDATE => Body::Update(Update {
            poses: r.poses()?,
            controls: r.reals()?,
        }),
        KIND_FINAL => {
            let poses = r.poses()?;
            let controls = r.reals()?;
            let counts = [r.u64()?, r.u64()?, r.u64()?];
            let best_cost = r.f32()?;
            let resends = r.u64()?;
            let dropped = r.u64()?;
            let delayed = r.u64()?;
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
                dropped,
                delayed,
                waits_s,
            })
        }
        KIND_BROADCAST => Body::Broadcast(r.rows()?),
        KIND_DONE => Body::Done,
        KIND_RESUME => Body::Resume(Resume {
            step: r.u32()?,
            controls: r.reals()?,
            rows: r.rows()?,
        }),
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
    /// Control length `T·m` per robot id (a robot knows only its own: the others' entries
    /// are not checked where [`Checker::me`] is set).
    pub control_len: Vec<usize>,
    /// The last round (the finals'): the number of denoising steps.
    pub last_round: usize,
    /// Robot side: this robot's id.
    pub me: Option<usize>,
    /// Counters.
    pub rejected: Rejections,
}

/// A message that passed the [`Checker`].
#[derive(Clone, Debug, PartialEq)]
pub struct Accepted {
    /// Robot id (the sender of robot messages, the addressee of a resume).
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

fn finite_reals(v: &[Real]) -> bool {
    v.iter().all(|c| c.is_finite())
}

impl Checker {
    /// A checker for a run of `world` with horizon `horizon`, robots of the given control
    /// lengths and `last_round` denoising steps.
    pub fn new(world: u64, horizon: usize, control_len: Vec<usize>, last_round: usize) -> Self {
        Checker {
            world,
            horizon,
            control_len,
            last_round,
            me: None,
            rejected: Rejections::default(),
        }
    }

    /// Server side: accept a robot's update or final of round `round` or of any earlier
    /// round (a late update, a resend by a robot that missed a broadcast, or a restarted
    /// robot's first message: the server decides). Updates belong to rounds before the
    /// last, finals to the last. Anything else is counted and dropped.
    pub fn robot_message(&mut self, bytes: &[u8], round: usize) -> Option<Accepted> {
        let m = self.common(bytes)?;
        let robot = m.header.robot as usize;
        if robot >= self.control_len.len() {
            self.rejected.unknown_robot += 1;
            return None;
        }
        let r = m.header.round as usize;
        if r > round || r > self.last_round {
            self.rejected.future_step += 1;
            return None;
        }
        let (poses, controls) = match &m.body {
            Body::Update(u) if r < self.last_round => (&u.poses, &u.controls),
            Body::Final(f) if r == self.last_round => (&f.poses, &f.controls),
            _ => {
                self.rejected.unexpected += 1;
                return None;
            }
        };
        if poses.len() != self.horizon || controls.len() != self.control_len[robot] {
            self.rejected.shape += 1;
            return None;
        }
        let finite = finite_poses(poses)
            && finite_reals(controls)
            && match &m.body {
                Body::Final(f) => !f.best_cost.is_nan() && f.waits_s.iter().all(|w| w.is_finite()),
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

    /// Robot side: accept the server's broadcast of round `round` or later (a robot that
    /// fell behind catches up), a `Done`, or a resume (for any robot; the robot keeps its
    /// own). Broadcast rounds lie before the last round.
    pub fn server_message(&mut self, bytes: &[u8], round: usize) -> Option<Accepted> {
        let m = self.common(bytes)?;
        let r = m.header.round as usize;
        let robot = m.header.robot as usize;
        let rows = match &m.body {
            Body::Broadcast(rows) => rows,
            Body::Resume(x) => {
                if robot >= self.control_len.len() {
                    self.rejected.unknown_robot += 1;
                    return None;
                }
                if x.step as usize > r + 1 {
                    self.rejected.future_step += 1;
                    return None;
                }
                if self.me == Some(robot) && x.controls.len() != self.control_len[robot] {
                    self.rejected.shape += 1;
                    return None;
                }
                if !finite_reals(&x.controls) {
                    self.rejected.non_finite += 1;
                    return None;
                }
                &x.rows
            }
            Body::Done => {
                return Some(Accepted {
                    robot,
                    round: r,
                    body: m.body,
                });
            }
            Body::Update(_) | Body::Final(_) => {
                self.rejected.unexpected += 1;
                return None;
            }
        };
        if r < round && matches!(m.body, Body::Broadcast(_)) {
            self.rejected.past_step += 1;
            return None;
        }
        if r >= self.last_round {
            self.rejected.future_step += 1;
            return None;
        }
        if rows.len() != self.control_len.len() || rows.iter().any(|p| p.len() != self.horizon) {
            self.rejected.shape += 1;
            return None;
        }
        if !rows.iter().all(|p| finite_poses(p)) {
            self.rejected.non_finite += 1;
            return None;
        }
        Some(Accepted {
            robot,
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

    /// One valid message of every kind (for a checker of horizon 3, control length 6, two
    /// robots and 4 rounds): update, final, broadcast, done, resume.
    fn samples() -> Vec<Message> {
        let poses: Vec<Pose> = (0..3).map(pose).collect();
        let controls = vec![0.25, -1.0, f32::MIN_POSITIVE, 3.0, 4.0, 5.0];
        vec![
            Message {
                header: header(2, 1),
                body: Body::Update(Update {
                    poses: poses.clone(),
                    controls: controls.clone(),
                }),
            },
            Message {
                header: header(4, 0),
                body: Body::Final(FinalReport {
                    poses: poses.clone(),
                    controls: controls.clone(),
                    counts: [1, 2, 3],
                    best_cost: 7.5,
                    resends: 1,
                    dropped: 2,
                    delayed: 3,
                    waits_s: vec![0.001, 0.002],
                }),
            },
            Message {
                header: header(2, 0),
                body: Body::Broadcast(vec![poses.clone(), poses.clone()]),
            },
            Message {
                header: header(2, 0),
                body: Body::Done,
            },
            Message {
                header: header(2, 1),
                body: Body::Resume(Resume {
                    step: 2,
                    controls,
                    rows: vec![poses.clone(), poses],
                }),
            },
        ]
    }

    fn checker() -> Checker {
        Checker::new(42, 3, vec![6, 6], 4)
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
            "a late update is the server's to judge"
        );
        assert!(c.robot_message(&encode(&samples()[1]), 4).is_some());
        let mut m = good.clone();
        m.header.version = VERSION + 1;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.header.world = 43;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.header.robot = 2;
        assert!(c.robot_message(&encode(&m), 2).is_none());
        assert!(c.robot_message(&encode(good), 1).is_none(), "future step");
        let mut m = good.clone();
        m.body = Body::Update(Update {
            poses: vec![pose(0)],
            controls: vec![0.0; 6],
        });
        assert!(c.robot_message(&encode(&m), 2).is_none());
        let mut m = good.clone();
        m.body = Body::Update(Update {
            poses: vec![pose(0), pose(1), pose(2)],
            controls: vec![f32::INFINITY; 6],
        });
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
            [1, 1, 1, 0, 1, 1, 1, 1, 1]
        );
        // an update in the last round and a final before it are unexpected
        let mut m = good.clone();
        m.header.round = 4;
        assert!(c.robot_message(&encode(&m), 4).is_none());
        let mut m = samples()[1].clone();
        m.header.round = 3;
        assert!(c.robot_message(&encode(&m), 3).is_none());
        assert_eq!(c.rejected.unexpected, 3);
        // the robot side
        let mut c = checker();
        c.me = Some(1);
        assert!(c.server_message(&encode(&samples()[2]), 2).is_some());
        assert!(
            c.server_message(&encode(&samples()[2]), 1).is_some(),
            "a later broadcast: catch up"
        );
        assert!(c.server_message(&encode(&samples()[2]), 3).is_none());
        assert!(c.server_message(&encode(&samples()[0]), 2).is_none());
        assert!(c.server_message(&encode(&samples()[4]), 3).is_some());
        let mut m = samples()[4].clone();
        if let Body::Resume(x) = &mut m.body {
            x.controls.pop();
        }
        assert!(
            c.server_message(&encode(&m), 0).is_none(),
            "my resume, short"
        );
        m.header.robot = 0;
        assert!(
            c.server_message(&encode(&m), 0).is_some(),
            "another robot's resume is not checked against my shape"
        );
        let mut m = samples()[2].clone();
        m.header.round = 4;
        assert!(
            c.server_message(&encode(&m), 0).is_none(),
            "no broadcast in the last round"
        );
        assert_eq!(c.rejected.total(), 4);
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
