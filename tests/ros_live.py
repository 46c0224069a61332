"""Live ROS 2 over DDS, checked from a different DDS implementation.

`dmbd ros2 WORLD` runs on RustDDS (ros2-client). This script talks to it from Eclipse
Cyclone DDS (the `cyclonedds` Python package), with the ROS 2 message types written here
as IDL structs under their ROS 2 DDS type names, over loopback only:

1. `dmbd world WORLD --json` gives the expected plan (same world, same seed).
2. `dmbd ros2 WORLD --loopback` starts; this script joins *after* it has published, so the
   transient-local `/<robot>/plan` must reach a late joiner. Every robot's path must equal
   the expected plan (positions, yaw wrapped to (-pi, pi], stamps t0 + k dt, frame map).
3. Bad input: a sample that does not decode as a PoseStamped, a goal with a NaN, a goal
   outside the map and one on a floor the robot cannot reach. Each must give a status
   (`dropped` / `rejected` with a reason) and no new plan.
4. A valid goal for the first robot: a new plan must arrive for every robot, the first
   robot's ending near the new goal when the status says the plan is valid, and the
   status must report the goal-to-plan time. The node must then exit 0 (--max-goals 1).

Usage: python tests/ros_live.py DMBD_BINARY WORLD GOAL_X GOAL_Y [--domain N]
Prints the round trip (goal published -> new plan received) on success; exits 1 on a
failed check, 2 on bad usage.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass

# Cyclone on loopback only, unicast discovery (Linux's lo has no multicast).
os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import float64, int32, sequence, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header
    poses: sequence[PoseStamped]


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


FAILURES = []


def check(ok, what):
    if not ok:
        FAILURES.append(what)
        print("FAIL:", what, flush=True)
    return ok


def wrap(a):
    w = math.fmod(a + math.pi, 2 * math.pi)
    if w <= 0:
        w += 2 * math.pi
    return w - math.pi


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def close(a, b, tol=1e-6):
    return abs(a - b) <= tol * max(1.0, abs(b))


def angle_close(a, b, tol=1e-6):
    d = math.fmod(a - b, 2 * math.pi)
    return min(abs(d), 2 * math.pi - abs(d)) <= tol


def expected_poses(report):
    """Planned [x, y, theta, z] per robot per step from report.json's trajectories."""
    out = []
    for k, tr in enumerate(report["trajectories"]):
        names = tr["state_names"]
        rows = []
        for t, s in enumerate(tr["states"]):
            v = dict(zip(names, s))
            z = v.get("z", report["scene"]["poses"][k][t][3])
            rows.append((v["x"], v["y"], v.get("theta", 0.0), z))
        out.append(rows)
    return out


def compare_path(robot, path, rows, dt):
    if not check(len(path.poses) == len(rows), f"/{robot}/plan: {len(path.poses)} poses, expected {len(rows)}"):
        return
    check(path.header.frame_id == "map", f"/{robot}/plan frame {path.header.frame_id!r}")
    t0 = path.poses[0].header.stamp.sec * 10**9 + path.poses[0].header.stamp.nanosec
    bad = 0
    for t, (ps, (x, y, th, z)) in enumerate(zip(path.poses, rows)):
        p, q = ps.pose.position, ps.pose.orientation
        ns = ps.header.stamp.sec * 10**9 + ps.header.stamp.nanosec
        ok = (
            close(p.x, x) and close(p.y, y) and abs(p.z - z) <= 1e-3
            and angle_close(yaw(q), wrap(th))
            and -math.pi < yaw(q) <= math.pi + 1e-12
            and ps.header.frame_id == "map"
            and abs((ns - t0) - round(t * dt * 1e9)) <= 1
        )
        if not ok and bad < 5:
            check(False, f"/{robot}/plan step {t}: got ({p.x}, {p.y}, {p.z}, yaw {yaw(q)}) "
                         f"at +{(ns - t0) / 1e9} s, expected ({x}, {y}, {z}, yaw {wrap(th)}) at +{t * dt} s")
        bad += not ok


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dmbd")
    ap.add_argument("world")
    ap.add_argument("goal_x", type=float)
    ap.add_argument("goal_y", type=float)
    ap.add_argument("--domain", type=int, default=int(os.environ.get("DMBD_TEST_DOMAIN", "37")))
    ap.add_argument("--timeout", type=float, default=240.0)
    a = ap.parse_args()

    common = ["--threads", "2"]
    expected = json.loads(subprocess.run(
        [a.dmbd, "world", a.world, "--json", *common], check=False, capture_output=True, text=True
    ).stdout)
    names = expected["robot_names"]
    rows = expected_poses(expected)
    dt = float(str(expected["dt"]))

    node = subprocess.Popen(
        [a.dmbd, "ros2", a.world, "--loopback", "--domain-id", str(a.domain),
         "--max-goals", "1", "--run-for", str(a.timeout), *common],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        # join late: wait until the node says it planned, so the plans are only there for
        # a late joiner (transient-local)
        log = []
        for line in node.stdout:
            log.append(line)
            if line.startswith("planned"):
                break
        print("node:", "".join(log).strip().replace("\n", " | "), flush=True)

        dp = DomainParticipant(a.domain)
        latched = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                      Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
        volatile = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                       Policy.Durability.Volatile, Policy.History.KeepLast(10))
        plan_readers = [DataReader(dp, Topic(dp, f"rt/{n}/plan", Path, qos=latched), qos=latched) for n in names]
        # the node keeps its last status for late joiners; this reader keeps every one it gets
        status_qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                         Policy.Durability.TransientLocal, Policy.History.KeepLast(64))
        status_reader = DataReader(dp, Topic(dp, "rt/dmbd/status", String, qos=latched), qos=status_qos)
        goal_writer = DataWriter(dp, Topic(dp, f"rt/{names[0]}/goal_pose", PoseStamped, qos=volatile), qos=volatile)

        statuses = []

        # a reader also hands out invalid samples (no data: an instance-state change, e.g.
        # the node's writers going away when it exits); only real messages count
        def poll_status():
            for s in status_reader.take(64):
                if isinstance(s, String):
                    statuses.append(json.loads(s.data))

        def take_plans(readers, deadline):
            got = [None] * len(readers)
            while time.time() < deadline and any(g is None for g in got):
                for i, r in enumerate(readers):
                    for s in r.take(4):
                        if isinstance(s, Path):
                            got[i] = s
                poll_status()
                time.sleep(0.02)
            return got

        first = take_plans(plan_readers, time.time() + 30)
        for n, p, r in zip(names, first, rows):
            if check(p is not None, f"no plan on /{n}/plan within 30 s (late joiner, transient-local)"):
                compare_path(n, p, r, dt)

        # wait until the goal writer has matched the node's reader
        t_end = time.time() + 20
        while time.time() < t_end and goal_writer.get_matched_subscriptions() == []:
            time.sleep(0.05)
        check(goal_writer.get_matched_subscriptions() != [], f"/{names[0]}/goal_pose never matched the node")

        def goal(x, y, z=0.0, frame="map", nan=False):
            stamp = Time(sec=int(time.time()), nanosec=0)
            v = float("nan") if nan else x
            return PoseStamped(Header(stamp, frame), Pose(Point(v, y, z), Quaternion(0.0, 0.0, 0.0, 1.0)))

        def wait_status(pred, what, secs=15):
            t_end = time.time() + secs
            while time.time() < t_end:
                poll_status()
                for s in statuses:
                    if pred(s):
                        return s
                time.sleep(0.02)
            check(False, f"no status {what} within {secs} s; statuses: {statuses[-5:]}")
            return None

        # a sample that is not a PoseStamped (a Header alone under its type name) on another
        # participant: it cannot decode, and must be dropped and counted
        bad_dp = DomainParticipant(a.domain)

        @dataclass
        class Truncated(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
            header: Header

        bad_writer = DataWriter(bad_dp, Topic(bad_dp, f"rt/{names[0]}/goal_pose", Truncated, qos=volatile), qos=volatile)
        t_end = time.time() + 20
        while time.time() < t_end and bad_writer.get_matched_subscriptions() == []:
            time.sleep(0.05)
        bad_writer.write(Truncated(Header(Time(1, 0), "map")))
        wait_status(lambda s: s["state"] == "dropped" and "malformed" in (s.get("reason") or ""),
                    "dropped (undecodable sample)")
        goal_writer.write(goal(a.goal_x, a.goal_y, nan=True))
        wait_status(lambda s: s["state"] == "dropped" and "non-finite" in (s.get("reason") or ""),
                    "dropped (NaN)")
        goal_writer.write(goal(1e4, 1e4))
        wait_status(lambda s: s["state"] == "rejected" and "outside the map" in (s.get("reason") or ""),
                    "rejected (outside the map)")
        goal_writer.write(goal(a.goal_x, a.goal_y, z=7.0))
        wait_status(lambda s: s["state"] == "rejected" and "floor" in (s.get("reason") or ""),
                    "rejected (unreachable floor)")
        goal_writer.write(goal(a.goal_x, a.goal_y, frame="odom"))
        wait_status(lambda s: s["state"] == "rejected" and "frame" in (s.get("reason") or ""),
                    "rejected (frame odom)")
        # none of these may have changed a plan
        for n, r in zip(names, plan_readers):
            changed = [p for p in r.take(4) if isinstance(p, Path)]
            check(not changed, f"/{n}/plan changed after refused goals")

        sent = time.time()
        goal_writer.write(goal(a.goal_x, a.goal_y))
        second = take_plans(plan_readers, time.time() + 120)
        round_trip = time.time() - sent
        for n, p in zip(names, second):
            check(p is not None, f"no new plan on /{n}/plan within 120 s of the goal")
        done = wait_status(lambda s: s["state"] == "planned" and s.get("goal_to_plan_s") is not None,
                           "planned after the goal", secs=30)
        if done is not None and second[0] is not None:
            check(done["goals"] == 1 and done["rejected"] == 3 and done["malformed"] == 2,
                  f"status counts after the goal: {done}")
            end = second[0].poses[-1].pose.position
            dist = math.hypot(end.x - a.goal_x, end.y - a.goal_y)
            tol = expected["scene"]["goal_tolerance"]
            if done["success"]:
                check(dist <= tol, f"valid plan ends {dist:.2f} m from the new goal (tolerance {tol})")
            old_end = first[0].poses[-1].pose.position if first[0] else None
            if old_end is not None:
                check((end.x, end.y) != (old_end.x, old_end.y), "the new plan ends where the old one did")
            print(f"goal -> new plan: {round_trip:.2f} s round trip here, node's own goal_to_plan_s "
                  f"{done['goal_to_plan_s']:.2f}, planning {done['planning_time_s']:.2f} s, "
                  f"valid {done['success']}, ends {dist:.2f} m from the goal", flush=True)
        code = node.wait(timeout=60)
        rest = node.stdout.read()
        check(code == 0, f"dmbd ros2 exited {code}: {rest}")
    finally:
        if node.poll() is None:
            node.kill()
    if FAILURES:
        print(f"{len(FAILURES)} failed checks", flush=True)
        sys.exit(1)
    print("ok: plans, refusals and the goal round trip over Cyclone DDS", flush=True)


if __name__ == "__main__":
    main()
