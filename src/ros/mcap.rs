//! A run as an MCAP recording of ROS 2 messages (`--mcap FILE`), which Foxglove, `ros2 bag`
//! and any MCAP reader open: CDR-encoded messages on channels with `ros2msg` schemas.
//!
//! # Topics
//!
//! `<robot>` is the robot's name as a ROS token ([`super::convert::ros_names`]); every pose
//! is in `map`. Time 0 of the run is the recording's start (`start_ns`), step k is at
//! `start_ns + k · dt`; log time = publish time = the message's stamp.
//!
//! | topic | type | when | what |
//! |---|---|---|---|
//! | `/dmbd/markers` | `visualization_msgs/msg/MarkerArray` | start | obstacles, elevator zones, goals, footprints and names ([`super::convert::world_markers`]) |
//! | `/<robot>/plan` | `nav_msgs/msg/Path` | start | the planned poses `x(0) … x(T)` |
//! | `/<robot>/plan/pose` | `geometry_msgs/msg/PoseStamped` | every step | the planned pose of that step |
//! | `/<robot>/executed` | `nav_msgs/msg/Path` | start | the poses rapier2d executed (when the run executed the plan) |
//! | `/<robot>/executed/pose` | `geometry_msgs/msg/PoseStamped` | every step | the executed pose of that step |
//! | `/<robot>/replan` | `nav_msgs/msg/Path` | each replanning cycle | closed loop: the new plan, from the cycle's step to T |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | every step | `map → <robot>/base_link` for every robot: the executed pose when the run executed, else the planned one |
//!
//! A metadata record `dmbd` holds the world, seed, planner and verdicts.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde::Serialize;

use super::RosError;
use super::convert::{self, MAP};
use super::msgs::{self, TfMessage};
use crate::math::{Pose, Real};
use crate::sim::Execution;
use crate::sim::closed_loop::Replanning;
use crate::world::Scenario;

/// What a recording holds: the world, its plan and what happened to it.
pub struct Recording<'a> {
    /// The world (robots, obstacles, zones, dt).
    pub scenario: &'a Scenario,
    /// Planned poses `x(0) … x(T)` per robot.
    pub planned: &'a [Vec<Pose>],
    /// The execution in rapier2d, if one ran.
    pub execution: Option<&'a Execution>,
    /// Closed-loop replanning cycles, if any.
    pub replanning: Option<&'a Replanning>,
    /// Time of step 0 (ns since the Unix epoch).
    pub start_ns: u64,
    /// The `dmbd` metadata record (world, seed, verdicts, …).
    pub metadata: BTreeMap<String, String>,
}

/// A time for step 0 of a recording made now: the current time, whole seconds (a stamp of
/// 0 means "latest" to tf2, so a real time is used).
pub fn now_ns() -> u64 {
    let s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_secs().max(1));
    s * 1_000_000_000
}

/// Channels by topic, and the writer.
struct Out<W: Write + Seek> {
    w: mcap::Writer<W>,
    channels: BTreeMap<String, u16>,
    schemas: BTreeMap<&'static str, u16>,
    sequence: u32,
}

impl<W: Write + Seek> Out<W> {
    fn channel(&mut self, topic: &str, ty: &'static str) -> Result<u16, RosError> {
        if let Some(&c) = self.channels.get(topic) {
            return Ok(c);
        }
        let schema = match self.schemas.get(ty) {
            Some(&s) => s,
            None => {
                let text = msgs::schema(ty).ok_or(RosError::UnknownType(ty))?;
                let s = self
                    .w
                    .add_schema(&msgs::full_name(ty), "ros2msg", text.as_bytes())?;
                self.schemas.insert(ty, s);
                s
            }
        };
        let c = self.w.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), c);
        Ok(c)
    }

    fn put<M: Serialize>(
        &mut self,
        topic: &str,
        ty: &'static str,
        ns: u64,
        msg: &M,
    ) -> Result<(), RosError> {
        let channel_id = self.channel(topic, ty)?;
        let data = msgs::to_cdr(msg)?;
        self.sequence = self.sequence.wrapping_add(1);
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: ns,
                publish_time: ns,
            },
            &data,
        )?;
        Ok(())
    }
}

/// `[x, y, θ, z]` rows of planned poses.
fn rows(p: &[Pose]) -> Vec<[Real; 4]> {
    p.iter().map(|p| [p.x, p.y, p.theta, p.z]).collect()
}

/// Write `rec` to `w` as MCAP (the module doc lists the topics); returns the number of
/// messages written.
pub fn write_mcap<W: Write + Seek>(w: W, rec: &Recording<'_>) -> Result<u64, RosError> {
    let sc = rec.scenario;
    let opts = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("dmbd ", env!("CARGO_PKG_VERSION")))
        .compression(None);
    let mut out = Out {
        w: opts.create(w)?,
        channels: BTreeMap::new(),
        schemas: BTreeMap::new(),
        sequence: 0,
    };
    let names = convert::ros_names(&sc.robots.iter().map(|r| r.name.clone()).collect::<Vec<_>>());
    let t0 = rec.start_ns;
    let planned: Vec<Vec<[Real; 4]>> = rec.planned.iter().map(|p| rows(p)).collect();
    let executed: Option<&[Vec<[Real; 4]>]> = rec.execution.map(|e| e.poses.as_slice());
    out.put(
        "/dmbd/markers",
        "visualization_msgs/MarkerArray",
        t0,
        &convert::world_markers(sc, &names, t0),
    )?;
    for (k, name) in names.iter().enumerate() {
        let plan = planned.get(k).map_or(&[][..], |p| p.as_slice());
        out.put(
            &format!("/{name}/plan"),
            "nav_msgs/Path",
            t0,
            &convert::path(plan, 0, t0, sc.dt),
        )?;
        if let Some(ex) = executed {
            let e = ex.get(k).map_or(&[][..], |p| p.as_slice());
            out.put(
                &format!("/{name}/executed"),
                "nav_msgs/Path",
                t0,
                &convert::path(e, 0, t0, sc.dt),
            )?;
        }
    }
    let cycles = rec.replanning.map_or(&[][..], |r| r.cycles.as_slice());
    let steps = planned
        .iter()
        .chain(executed.into_iter().flatten())
        .map(Vec::len)
        .max()
        .unwrap_or(0);
    for t in 0..steps {
        let ns = t0 + convert::step_nanos(t, sc.dt);
        for c in cycles.iter().filter(|c| c.start_step == t) {
            for (k, name) in names.iter().enumerate() {
                if let Some(p) = c.poses.get(k) {
                    out.put(
                        &format!("/{name}/replan"),
                        "nav_msgs/Path",
                        ns,
                        &convert::path(p, t, t0, sc.dt),
                    )?;
                }
            }
        }
        let mut tf = TfMessage::default();
        for (k, name) in names.iter().enumerate() {
            let p = planned.get(k).and_then(|p| p.get(t));
            let e = executed.and_then(|e| e.get(k)).and_then(|e| e.get(t));
            if let Some(p) = p {
                out.put(
                    &format!("/{name}/plan/pose"),
                    "geometry_msgs/PoseStamped",
                    ns,
                    &convert::pose_stamped(p, ns),
                )?;
            }
            if let Some(e) = e {
                out.put(
                    &format!("/{name}/executed/pose"),
                    "geometry_msgs/PoseStamped",
                    ns,
                    &convert::pose_stamped(e, ns),
                )?;
            }
            let shown = if executed.is_some() { e } else { p };
            if let Some(s) = shown {
                tf.transforms.push(convert::transform(name, s, ns));
            }
        }
        if !tf.transforms.is_empty() {
            out.put("/tf", "tf2_msgs/TFMessage", ns, &tf)?;
        }
    }
    let mut meta = rec.metadata.clone();
    meta.insert("frame".into(), MAP.into());
    meta.insert("robots".into(), names.join(","));
    meta.insert("dt_s".into(), sc.dt.to_string());
    out.w.write_metadata(&mcap::records::Metadata {
        name: "dmbd".into(),
        metadata: meta,
    })?;
    let summary = out.w.finish()?;
    let mut inner = out.w.into_inner();
    inner
        .flush()
        .map_err(|e| RosError::Io("the recording".into(), e))?;
    Ok(summary
        .stats
        .map_or(u64::from(out.sequence), |s| s.message_count))
}

/// [`write_mcap`] into `file` (created or replaced).
pub fn write_mcap_file(file: &std::path::Path, rec: &Recording<'_>) -> Result<u64, RosError> {
    let f = std::fs::File::create(file).map_err(|e| RosError::Io(file.display().to_string(), e))?;
    write_mcap(std::io::BufWriter::new(f), rec)
}
