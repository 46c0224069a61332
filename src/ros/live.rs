//! `dmbd ros2`: the planner as a ROS 2 node over DDS (ros2-client on RustDDS, no ROS
//! installation needed).
//!
//! # Topics
//!
//! `<robot>` is the robot's name as a ROS token ([`super::convert::ros_names`]).
//!
//! | topic | type | direction | QoS |
//! |---|---|---|---|
//! | `/<robot>/plan` | `nav_msgs/msg/Path` | published after every plan | reliable, transient-local, keep last 1 (late joiners get the current plan) |
//! | `/<robot>/goal_pose` | `geometry_msgs/msg/PoseStamped` | subscribed: a new goal, then a new plan of the team | reliable, volatile, keep last 10 (what RViz's "2D Goal Pose" tool publishes with) |
//! | `/dmbd/status` | `std_msgs/msg/String` holding one JSON object ([`Status`]) | published at every change | reliable, transient-local, keep last 1 |
//! | `/dmbd/markers` | `visualization_msgs/msg/MarkerArray` | published once | reliable, transient-local, keep last 1 |
//!
//! The node plans the whole team from the world's start states (robots are not tracked
//! while they move). A goal replaces the robot's goal position (its z too, for a robot that
//! changes floors) and, when the robot has a `goal_heading`, its heading (the pose's yaw);
//! the team is then planned again with the same seed (should the planner fail with an
//! error, a `failed` status says so and the goals and published plans stay as they were).
//! Goals that arrive while a plan is computed are taken together, the latest per robot. A
//! goal is rejected, with a status saying why and no plan change, when its frame is not
//! `map` (or empty), when it lies outside the map ([`map_bounds`]) or inside an obstacle,
//! or when its z is not a floor the robot can reach. Samples that fail to decode, or hold
//! non-finite numbers, are dropped and counted (`malformed` in the status).

use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::{
    MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    qos::{Durability, History, WhenFull},
};
use serde::Serialize;

use super::RosError;
use super::convert::{self, MAP};
use super::msgs::{MarkerArray, Path, PoseStamped, StringMsg};
use crate::cost::Term;
use crate::math::{Pose, Real};
use crate::world::Scenario;

/// How long the node stays after its last message before it exits.
pub const LINGER: Duration = Duration::from_secs(1);

/// How the node runs.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// DDS domain (ROS_DOMAIN_ID).
    pub domain_id: u16,
    /// Use the loopback interface only (127.0.0.1), for tests and single-machine setups.
    pub loopback: bool,
    /// Stop after this many goals were planned for (None: run until killed).
    pub max_goals: Option<usize>,
    /// Stop after this long (None: run until killed).
    pub run_for: Option<Duration>,
}

/// A plan of the team: planned poses per robot, the verdict and how long it took.
pub struct LivePlan {
    /// Poses `x(0) … x(T)` per robot.
    pub poses: Vec<Vec<Pose>>,
    /// Whether the plan passed validation (and execution, if the planner executes).
    pub success: bool,
    /// Planning wall time (s).
    pub planning_time_s: f64,
}

/// What `/dmbd/status` carries, as JSON.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Status {
    /// `planning`, `planned`, `failed` (the planner returned an error; the published plans
    /// stay), `rejected` (a goal refused), `dropped` (a malformed sample) or `stopped`.
    pub state: &'static str,
    /// The robot a goal came for (`rejected`, and `planning` after a goal).
    pub robot: Option<String>,
    /// Why a goal was rejected.
    pub reason: Option<String>,
    /// `planned`: whether the plan passed validation.
    pub success: Option<bool>,
    /// `planned`: planning wall time (s).
    pub planning_time_s: Option<f64>,
    /// `planned` after a goal: from the goal's arrival to the plan's publication (s).
    pub goal_to_plan_s: Option<f64>,
    /// Plans published so far.
    pub plans: usize,
    /// Goals accepted so far.
    pub goals: usize,
    /// Goals rejected so far.
    pub rejected: usize,
    /// Samples dropped as malformed so far.
    pub malformed: usize,
}

/// The box `[x_min, y_min, x_max, y_max]` goals must lie in: the extent of the world's
/// starts, goals, obstacles and elevator zones, grown by 25 % of its larger side (at least
/// 5 m), and cut by the robot's `Boundary` terms where it has any.
pub fn map_bounds(sc: &Scenario, robot: usize) -> [Real; 4] {
    let mut ext = crate::viewer::scene::Bounds::new();
    for r in &sc.robots {
        let p = r.dynamics.pose(&r.start, r.floor);
        ext.grow(p.x, p.y, 0.0);
        if let Some(g) = r.goal {
            ext.grow(g[0], g[1], 0.0);
        }
    }
    for o in &sc.obstacles {
        ext.grow(o.x, o.y, o.radius);
    }
    for z in &sc.elevators {
        ext.grow(z.x_min, z.y_min, 0.0);
        ext.grow(z.x_max, z.y_max, 0.0);
    }
    let b = ext.extent().unwrap_or([0.0; 4]);
    let m = (0.25 * (b[2] - b[0]).max(b[3] - b[1])).max(5.0);
    let mut out = [b[0] - m, b[1] - m, b[2] + m, b[3] + m];
    if let Some(r) = sc.robots.get(robot) {
        for t in &r.costs {
            if let Term::Boundary {
                x_min,
                x_max,
                y_min,
                y_max,
                ..
            } = t
            {
                out[0] = out[0].max(x_min.unwrap_or(Real::NEG_INFINITY));
                out[1] = out[1].max(y_min.unwrap_or(Real::NEG_INFINITY));
                out[2] = out[2].min(x_max.unwrap_or(Real::INFINITY));
                out[3] = out[3].min(y_max.unwrap_or(Real::INFINITY));
            }
        }
    }
    out
}

/// A goal taken from a message: position `[x, y, z]` and, for a robot with a
/// `goal_heading`, the heading.
pub type Goal = ([Real; 3], Option<Real>);

/// Robot `k`'s goal from `msg`, or why it is refused (the module doc lists the rules);
/// `map` is the robot's [`map_bounds`] of the world as loaded.
pub fn goal_from(
    sc: &Scenario,
    k: usize,
    msg: &PoseStamped,
    map: [Real; 4],
) -> Result<Goal, String> {
    let r = &sc.robots[k];
    let frame = msg.header.frame_id.trim_start_matches('/');
    if !(frame.is_empty() || frame == MAP) {
        return Err(format!(
            "goal in frame {:?}; goals are taken in {MAP:?}",
            msg.header.frame_id
        ));
    }
    let Some(old) = r.goal else {
        return Err(format!(
            "robot {} has no goal in this world, so its objective ignores goals",
            r.name
        ));
    };
    let p = &msg.pose.position;
    let (x, y, z) = (p.x as Real, p.y as Real, p.z as Real);
    let b = map;
    if !(x > b[0] && x < b[2] && y > b[1] && y < b[3]) {
        return Err(format!(
            "goal ({x}, {y}) is outside the map x ∈ ({}, {}), y ∈ ({}, {})",
            b[0], b[2], b[1], b[3]
        ));
    }
    let tol = sc.success.floor_tolerance.max(1e-3);
    let floors = convert::floors(sc);
    let gz = if r.goal_has_floor {
        match floors.iter().find(|f| (**f - z).abs() <= tol) {
            Some(f) => *f,
            None => {
                return Err(format!(
                    "goal z = {z} m is not a floor of this world (floors {floors:?})"
                ));
            }
        }
    } else {
        if (z - r.floor).abs() > tol {
            return Err(format!(
                "goal z = {z} m: robot {} stays on its floor z = {} m",
                r.name, r.floor
            ));
        }
        old[2]
    };
    for (i, o) in sc.obstacles.iter().enumerate() {
        let same_floor = (o.z - gz).abs() < o.radius;
        if same_floor && (o.x - x).hypot(o.y - y) < o.radius {
            return Err(format!("goal ({x}, {y}) is inside obstacle {i}"));
        }
    }
    let heading = r.goal_heading.map(|_| msg.pose.orientation.yaw() as Real);
    Ok(([x, y, gz], heading))
}

/// Whether every number of a goal is finite (else it is dropped as malformed).
fn finite(msg: &PoseStamped) -> bool {
    let p = &msg.pose;
    [
        p.position.x,
        p.position.y,
        p.position.z,
        p.orientation.x,
        p.orientation.y,
        p.orientation.z,
        p.orientation.w,
    ]
    .iter()
    .all(|v| v.is_finite())
}

/// The node's DDS entities.
struct Endpoints {
    plans: Vec<Publisher<Path>>,
    goals: Vec<Subscription<PoseStamped>>,
    status: Publisher<StringMsg>,
    markers: Publisher<MarkerArray>,
}

fn latched() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

fn goal_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn dds(e: impl std::fmt::Display) -> RosError {
    RosError::Dds(e.to_string())
}

fn endpoints(node: &mut Node, names: &[String]) -> Result<Endpoints, RosError> {
    let topic = |node: &mut Node, ns: &str, base: &str, pkg: &str, ty: &str, q: &QosProfile| {
        let name = Name::new(ns, base).map_err(dds)?;
        node.create_topic(&name, MessageTypeName::new(pkg, ty), q)
            .map_err(dds)
    };
    let mut plans = Vec::new();
    let mut goals = Vec::new();
    for n in names {
        let ns = format!("/{n}");
        let t = topic(node, &ns, "plan", "nav_msgs", "Path", &latched())?;
        plans.push(node.create_publisher(&t, None).map_err(dds)?);
        let t = topic(
            node,
            &ns,
            "goal_pose",
            "geometry_msgs",
            "PoseStamped",
            &goal_qos(),
        )?;
        goals.push(node.create_subscription(&t, None).map_err(dds)?);
    }
    let t = topic(node, "/dmbd", "status", "std_msgs", "String", &latched())?;
    let status = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        node,
        "/dmbd",
        "markers",
        "visualization_msgs",
        "MarkerArray",
        &latched(),
    )?;
    let markers = node.create_publisher(&t, None).map_err(dds)?;
    Ok(Endpoints {
        plans,
        goals,
        status,
        markers,
    })
}

/// Run the node on `sc` until `opts` says stop: plan with `plan`, publish, take goals,
/// replan. `log` receives one line per event (for the terminal). Returns the last status.
pub fn run_node(
    mut sc: Scenario,
    opts: &LiveOptions,
    plan: &mut dyn FnMut(&Scenario) -> Result<LivePlan, String>,
    log: &mut dyn FnMut(&str),
) -> Result<Status, RosError> {
    let mut b = DomainParticipantBuilder::new(opts.domain_id);
    if opts.loopback {
        b = b
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .same_host_loopback(true);
    }
    let ctx = Context::from_domain_participant(b.build().map_err(dds)?).map_err(dds)?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", "dmbd").map_err(dds)?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(dds)?;
    let names = convert::ros_names(&sc.robots.iter().map(|r| r.name.clone()).collect::<Vec<_>>());
    let ep = endpoints(&mut node, &names)?;
    let started = Instant::now();
    let mut st = Status::default();
    let say = |st: &Status| -> Result<(), RosError> {
        let data = serde_json::to_string(st).unwrap_or_default();
        ep.status.publish(StringMsg { data }).map_err(dds)
    };
    ep.markers
        .publish(convert::world_markers(&sc, &names, super::mcap::now_ns()))
        .map_err(dds)?;
    let maps: Vec<[Real; 4]> = (0..names.len()).map(|k| map_bounds(&sc, k)).collect();
    let mut pending: Vec<Option<(Goal, Instant)>> = vec![None; names.len()];
    let mut first = true;
    loop {
        let arrived = pending.iter().flatten().map(|(_, t)| *t).min();
        if first || arrived.is_some() {
            let robot = pending
                .iter()
                .position(Option::is_some)
                .map(|k| sc.robots[k].name.clone());
            let before: Vec<_> = sc.robots.iter().map(|r| (r.goal, r.goal_heading)).collect();
            for (k, p) in pending.iter_mut().enumerate() {
                if let Some(((g, h), _)) = p.take() {
                    sc.robots[k].goal = Some(g);
                    if h.is_some() {
                        sc.robots[k].goal_heading = h;
                    }
                }
            }
            st = Status {
                state: "planning",
                robot,
                ..status_counts(&st)
            };
            say(&st)?;
            log(&format!(
                "planning{}",
                st.robot
                    .as_ref()
                    .map_or(String::new(), |r| format!(" (new goal for {r})"))
            ));
            let p = match plan(&sc) {
                Ok(p) => p,
                // the first plan must exist; a later failure keeps the published plans
                Err(e) if first => return Err(RosError::Plan(e)),
                Err(e) => {
                    log(&format!("planning failed ({e}); the published plans stay"));
                    for (r, (g, h)) in sc.robots.iter_mut().zip(before) {
                        r.goal = g;
                        r.goal_heading = h;
                    }
                    st = Status {
                        state: "failed",
                        robot: st.robot.clone(),
                        reason: Some(e),
                        ..status_counts(&st)
                    };
                    say(&st)?;
                    continue;
                }
            };
            let t0 = super::mcap::now_ns();
            for (k, pubr) in ep.plans.iter().enumerate() {
                let rows: Vec<[Real; 4]> = p.poses[k]
                    .iter()
                    .map(|q| [q.x, q.y, q.theta, q.z])
                    .collect();
                pubr.publish(convert::path(&rows, 0, t0, sc.dt))
                    .map_err(dds)?;
            }
            st = Status {
                state: "planned",
                success: Some(p.success),
                planning_time_s: Some(p.planning_time_s),
                goal_to_plan_s: arrived.map(|t| t.elapsed().as_secs_f64()),
                plans: st.plans + 1,
                ..status_counts(&st)
            };
            say(&st)?;
            log(&format!(
                "planned    {} in {:.2} s{}",
                if p.success {
                    "valid"
                } else {
                    "FAILED validation"
                },
                p.planning_time_s,
                st.goal_to_plan_s
                    .map_or(String::new(), |s| format!(", {s:.2} s after the goal"))
            ));
            first = false;
            if opts.max_goals.is_some_and(|m| st.goals >= m) {
                break;
            }
        }
        if opts.run_for.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
        for (k, sub) in ep.goals.iter().enumerate() {
            loop {
                match sub.take() {
                    Ok(Some((msg, _))) => {
                        if !finite(&msg) {
                            dropped(
                                &mut st,
                                &names[k],
                                "a goal with non-finite numbers",
                                log,
                                &say,
                            )?;
                            continue;
                        }
                        match goal_from(&sc, k, &msg, maps[k]) {
                            Ok(g) => {
                                st.goals += 1;
                                pending[k] = Some((g, Instant::now()));
                            }
                            Err(reason) => {
                                st.rejected += 1;
                                log(&format!("rejected a goal for {}: {reason}", names[k]));
                                let r = Status {
                                    state: "rejected",
                                    robot: Some(sc.robots[k].name.clone()),
                                    reason: Some(reason),
                                    ..status_counts(&st)
                                };
                                say(&r)?;
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(e) => dropped(
                        &mut st,
                        &names[k],
                        &format!("a malformed goal: {e}"),
                        log,
                        &say,
                    )?,
                }
            }
        }
    }
    st.state = "stopped";
    say(&st)?;
    // reliable writers resend what a reader has not acknowledged only while they exist
    // (ros2-client offers no wait for acknowledgements): give the last plans and statuses
    // time to arrive before the node's writers go away
    std::thread::sleep(LINGER);
    Ok(st)
}

/// Count a dropped sample, log it and say so on `/dmbd/status`.
fn dropped(
    st: &mut Status,
    robot: &str,
    why: &str,
    log: &mut dyn FnMut(&str),
    say: &dyn Fn(&Status) -> Result<(), RosError>,
) -> Result<(), RosError> {
    st.malformed += 1;
    log(&format!("dropped {why} for {robot}"));
    say(&Status {
        state: "dropped",
        robot: Some(robot.to_string()),
        reason: Some(why.to_string()),
        ..status_counts(st)
    })
}

/// The running counts of `st` with every other field empty.
fn status_counts(st: &Status) -> Status {
    Status {
        plans: st.plans,
        goals: st.goals,
        rejected: st.rejected,
        malformed: st.malformed,
        ..Status::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{Header, Point, Pose as RosPose, Quaternion};

    fn world(name: &str) -> Scenario {
        crate::world::load(&crate::world::resolve(name), 0, &Default::default()).unwrap()
    }

    fn goal(x: f64, y: f64, z: f64, frame: &str) -> PoseStamped {
        PoseStamped {
            header: Header {
                frame_id: frame.into(),
                ..Header::default()
            },
            pose: RosPose {
                position: Point { x, y, z },
                orientation: Quaternion::from_yaw(1.0),
            },
        }
    }

    #[test]
    fn goals_for_a_floor_changing_robot_must_name_a_floor() {
        let sc = world("multi_floor.ron");
        let k = sc.robots.iter().position(|r| r.goal_has_floor).unwrap();
        let map = map_bounds(&sc, k);
        let floors = convert::floors(&sc);
        assert_eq!(floors, [0.0, 5.0]);
        let g = sc.robots[k].goal.unwrap();
        let (x, y) = (f64::from(g[0]), f64::from(g[1]));
        // the other floor is reachable, a height between floors is not
        let (ok, _) = goal_from(&sc, k, &goal(x, y, 0.0, "map"), map).unwrap();
        assert_eq!(ok[2], 0.0);
        let (ok, _) = goal_from(&sc, k, &goal(x, y, 5.0, ""), map).unwrap();
        assert_eq!(ok[2], 5.0);
        let e = goal_from(&sc, k, &goal(x, y, 2.5, "map"), map).unwrap_err();
        assert!(e.contains("not a floor"), "{e}");
        let e = goal_from(&sc, k, &goal(x, y, 5.0, "base_link"), map).unwrap_err();
        assert!(e.contains("frame"), "{e}");
        let e = goal_from(&sc, k, &goal(f64::from(map[2]) + 1.0, y, 5.0, "map"), map).unwrap_err();
        assert!(e.contains("outside the map"), "{e}");
        let o = sc.obstacles[0];
        let e = goal_from(
            &sc,
            k,
            &goal(f64::from(o.x), f64::from(o.y), f64::from(o.z), "map"),
            map,
        );
        assert!(e.unwrap_err().contains("inside obstacle 0"));
    }

    #[test]
    fn planar_robots_keep_their_floor_and_headings_come_from_the_yaw() {
        let mut sc = world("parking.ron");
        let map = map_bounds(&sc, 0);
        // the robot's Boundary terms cut the map: x within (−15, 15)
        assert_eq!((map[0], map[2]), (-15.0, 15.0));
        let e = goal_from(&sc, 0, &goal(-5.0, 15.0, 1.0, "map"), map).unwrap_err();
        assert!(e.contains("stays on its floor"), "{e}");
        let (g, h) = goal_from(&sc, 0, &goal(-5.0, 15.0, 0.0, "/map"), map).unwrap();
        assert_eq!(g, [-5.0, 15.0, 0.0]);
        assert_eq!(h, None, "parking has no goal headings");
        sc.robots[0].goal_heading = Some(0.0);
        let (_, h) = goal_from(&sc, 0, &goal(-5.0, 15.0, 0.0, "map"), map).unwrap();
        assert!((h.unwrap() - 1.0).abs() < 1e-6);
    }
}
