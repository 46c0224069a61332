"""An MCAP recording of dmbd, read back by third-party ROS 2 tooling and checked against the run.

`dmbd world WORLD --mcap FILE --out DIR` (and `dmbd replan ... --mcap FILE`) writes the run
as CDR-encoded ROS 2 messages with `ros2msg` schemas. This script checks that recording
independently of dmbd's own message code:

* every message is decoded twice: by `mcap-ros2-support` (from the schema text stored in
  the file) and by `rosbags` from its own store of the ROS 2 Jazzy definitions, which
  never sees the file's schemas. Both decodings must agree field by field, rosbags must
  encode the decoded message back to the same bytes, and each schema's fields must be
  Jazzy's. A message laid out differently from what ROS 2 expects cannot pass all three;
* the content is compared with the run's `report.json`, which dmbd writes from its own
  data structures, not from the recording.

Checks (the expected values all come from report.json):

1. decoding: both decoders, the byte round trip, schemas, the `ros2` profile, the
   summary's message counts, log time = publish time = the message's stamp;
2. topics: exactly the expected set, each with its message type and message count
   (`/<robot>/executed*` only with `execution`, `/<robot>/replan` per replanning cycle);
3. `/<robot>/plan` and `/<robot>/plan/pose`: the planned states `x(0) ... x(T)`;
4. `/<robot>/executed` and `/<robot>/executed/pose`: `execution.poses`;
   `/<robot>/replan`: each cycle's poses from its `start_step` to T;
5. `/tf`: one TFMessage per step, `map -> <robot>/base_link` for every robot, at the
   executed pose when the run executed, else the planned one;
6. `/dmbd/markers`: obstacles, footprints, names, goals and elevator zones;
7. the `dmbd` metadata record (robots, frame, dt, world, seed, planner);
8. frames: every Path and PoseStamped is in `map`.

Conventions checked: step k is stamped t0 + round(k dt 1e9) ns with dt as a decimal and
t0 the stamp of `/dmbd/markers`; a pose is (x, y, z) plus the yaw-only quaternion of
theta wrapped to (-pi, pi] (x = y = 0, w >= 0). Values that are f32 in dmbd are compared
within |a - b| <= 1e-6 max(1, |b|); heights that report.json only has rounded to the
millimetre (`scene.poses`, `scene.floors`) within 1e-3.

Usage: python tests/ros_mcap.py FILE.mcap REPORT.json
Prints one summary line and exits 0 when everything matches; prints each mismatch (the
first 20) and their count and exits 1 otherwise; exits 2 on bad usage.
"""

import json
import math
import sys
import traceback
from collections import Counter, namedtuple
from dataclasses import dataclass, field

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg

MAP = "map"
TOL = 1e-6  # relative (and absolute below 1) tolerance of f32 values widened to f64
MM = 1e-3  # tolerance of values report.json rounds to the millimetre
SHOWN = 20  # mismatches printed

# Topics and message types.
MARKERS = "/dmbd/markers"
TF = "/tf"
PATH = "nav_msgs/msg/Path"
POSE = "geometry_msgs/msg/PoseStamped"
TF_TYPE = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

# visualization_msgs/msg/Marker constants.
CUBE, SPHERE, CYLINDER, TEXT_VIEW_FACING, ADD = 1, 2, 3, 9, 0
SHAPES = {
    CUBE: "CUBE",
    SPHERE: "SPHERE",
    CYLINDER: "CYLINDER",
    TEXT_VIEW_FACING: "TEXT_VIEW_FACING",
}

# An expected pose: position, heading (unwrapped, as the planner has it) and the
# tolerance of z (None: TOL).
Row = namedtuple("Row", "x y theta z ztol")


class Problems:
    """The mismatches found so far. `source` names where an expected value comes from:
    report.json, or the conventions (`map`, ...) every recording follows."""

    def __init__(self):
        self.items = []

    def add(self, text):
        self.items.append(text)

    def value(self, where, what, got, want, tol=None, source="report.json"):
        """Add a mismatch unless `got` is within `tol` of `want` (see `close`)."""
        if not close(got, want, tol):
            self.add(f"{where}: {what} is {got!r} in the recording, {want!r} in {source}")

    def equal(self, where, what, got, want, source="report.json"):
        if got != want:
            self.add(f"{where}: {what} is {got!r} in the recording, {want!r} in {source}")


def close(got, want, tol=None):
    """|got - want| <= tol max(1, |want|) (tol None: TOL); False for a non-number."""
    numbers = (int, float)
    if not isinstance(got, numbers) or not isinstance(want, numbers):
        return False
    if isinstance(got, bool) or isinstance(want, bool):
        return False
    if not (math.isfinite(got) and math.isfinite(want)):
        return False
    return abs(got - want) <= (TOL if tol is None else tol) * max(1.0, abs(want))


def step_ns(k, dt):
    """Nanoseconds of step k after t0: k dt 1e9 rounded half away from zero (as Rust)."""
    x = k * dt * 1e9
    whole = math.floor(x)
    return int(whole) + (1 if x - whole >= 0.5 else 0)


def ros_names(names):
    """Robot names as ROS name tokens, the rule dmbd documents (src/ros/convert.rs):
    every character other than an ASCII letter, digit or `_` becomes `_`, a leading digit
    or an empty name gets `r` in front, and a repeat of an earlier name gets `_<id>`."""
    out = []
    for k, name in enumerate(names):
        s = "".join(c if (c.isascii() and c.isalnum()) or c == "_" else "_" for c in name)
        if not s or s[0].isdigit():
            s = "r" + s
        if s in out:
            s = f"{s}_{k}"
        out.append(s)
    return out


def stamp_ns(header):
    return header["stamp"]["sec"] * 1_000_000_000 + header["stamp"]["nanosec"]


def angle_difference(a, b):
    """a - b as an angle in [-pi, pi]."""
    return math.remainder(a - b, 2.0 * math.pi)


# ---------------------------------------------------------------------------------------
# Reading and decoding (check 1)


@dataclass
class Message:
    """One message as both decoders agree it is, as plain dicts, lists and numbers."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    tree: dict


@dataclass
class Recording:
    """What the file holds."""

    profile: str
    metadata: list  # (name, dict) per metadata record
    channels: dict  # topic -> (message type, message encoding, schema encoding)
    messages: list = field(default_factory=list)  # in file order
    complete: bool = True  # every message decoded, by both decoders alike

    def on(self, topic):
        """The messages on `topic`, in file order."""
        if not hasattr(self, "_by_topic"):
            self._by_topic = {}
            for m in self.messages:
                self._by_topic.setdefault(m.topic, []).append(m)
        return self._by_topic.get(topic, [])


def plain(value, typestore):
    """A decoded message (mcap-ros2-support's objects or rosbags' dataclasses) as dicts,
    lists and Python scalars, fields in declaration order."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if isinstance(value, (list, tuple)):
        return [plain(v, typestore) for v in value]
    msgtype = getattr(value, "__msgtype__", None)
    if isinstance(msgtype, str):  # rosbags: fields from its own (Jazzy) definition
        names = [name for name, _ in typestore.fielddefs[msgtype][1]]
        return {n: plain(getattr(value, n), typestore) for n in names}
    if hasattr(value, "__slots__"):  # mcap-ros2-support: fields from the file's schema
        return {n: plain(getattr(value, n), typestore) for n in value.__slots__}
    if hasattr(value, "tolist"):  # numpy (rosbags) and array.array primitive arrays
        return plain(value.tolist(), typestore)
    if hasattr(value, "item"):  # a numpy scalar
        return value.item()
    raise TypeError(f"cannot compare a decoded {type(value).__name__}")


def first_difference(a, b, path="message"):
    """The first place two plain trees differ, as (path, a's value, b's value), or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return (f"{path} (fields)", list(a), list(b))
        for key in a:
            d = first_difference(a[key], b[key], f"{path}.{key}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return (f"{path} (length)", len(a), len(b))
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    both_nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    if both_nan or (a == b and isinstance(a, bool) == isinstance(b, bool)):
        return None
    return (path, a, b)


def check_schema(p, typestore, name, encoding, text):
    """The schema is `ros2msg` and declares, for its type and every type it uses, the
    fields (names, types, order) of the Jazzy definition."""
    if encoding != "ros2msg":
        p.add(f"schema {name}: encoding {encoding!r}, want 'ros2msg'")
        return
    try:
        declared = get_types_from_msg(text, name)
    except Exception as e:  # noqa: BLE001 - any parse error is a finding
        p.add(f"schema {name}: rosbags cannot parse it: {e}")
        return
    for ty, (_, fields) in declared.items():
        jazzy = typestore.fielddefs.get(ty)
        if jazzy is None:
            p.add(f"schema {name}: uses {ty}, which ROS 2 Jazzy does not define")
            continue
        ours = [(f, type_text(t)) for f, t in fields]
        theirs = [(f, type_text(t)) for f, t in jazzy[1]]
        if [f for f, _ in ours] != [f for f, _ in theirs]:
            p.add(
                f"schema {name}: {ty} has fields {[f for f, _ in ours]}, "
                f"ROS 2 Jazzy's are {[f for f, _ in theirs]}"
            )
            continue
        for (f, a), (_, b) in zip(ours, theirs):
            if a != b:
                p.add(f"schema {name}: {ty}.{f} is {a} in the schema, {b} in ROS 2 Jazzy")


def type_text(t):
    """A rosbags field type in .msg syntax: `float64`, `string<=10`, `pkg/msg/Type[]`."""
    kind, spec = t
    kind = getattr(kind, "name", str(kind))
    if kind == "BASE":
        base, bound = spec
        return f"{base}<={bound}" if bound else base
    if kind == "NAME":
        return spec
    inner, n = spec
    if kind == "ARRAY":
        return f"{type_text(inner)}[{n}]"
    return f"{type_text(inner)}[<={n}]" if n else f"{type_text(inner)}[]"


def check_bytes(p, typestore, where, ty, data, decoded):
    """rosbags encodes its decoding back to the recorded bytes (up to CDR's 3 bytes of
    final padding): nothing is left over and the layout is the one ROS 2 writes."""
    again = bytes(typestore.serialize_cdr(decoded, ty))
    data = bytes(data)
    padding = data[len(again):]
    if not (data[: len(again)] == again and len(padding) <= 3 and not any(padding)):
        p.add(
            f"{where}: rosbags re-encodes the {ty} it decoded as {len(again)} bytes "
            f"different from the {len(data)} recorded"
        )


def read_recording(path, typestore, p):
    """Every message of `path`, decoded by both decoders (check 1)."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None:
            p.add(f"{path}: no summary section")
            return None
        channels = {}
        for c in summary.channels.values():
            schema = summary.schemas.get(c.schema_id)
            if schema is None:
                p.add(f"{c.topic}: channel without a schema")
                continue
            if c.topic in channels:
                p.add(f"{c.topic}: more than one channel")
            channels[c.topic] = (schema.name, c.message_encoding, schema.encoding)
            if c.message_encoding != "cdr":
                p.add(f"{c.topic}: message encoding {c.message_encoding!r}, want 'cdr'")
        for s in summary.schemas.values():
            check_schema(p, typestore, s.name, s.encoding, s.data.decode("utf-8", "replace"))
        rec = Recording(
            profile=header.profile,
            metadata=[(m.name, dict(m.metadata)) for m in reader.iter_metadata()],
            channels=channels,
        )
        per_channel = Counter()
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False
            ):
                per_channel[channel.id] += 1
                where = f"{channel.topic} message {per_channel[channel.id]}"
                try:
                    other = typestore.deserialize_cdr(message.data, schema.name)
                except Exception as e:  # noqa: BLE001
                    p.add(
                        f"{where}: rosbags (ROS 2 Jazzy) cannot decode it as {schema.name}: {e}"
                    )
                    rec.complete = False
                    continue
                ours = plain(decoded, typestore)
                theirs = plain(other, typestore)
                d = first_difference(ours, theirs)
                if d:
                    p.add(
                        f"{where}: the decoders disagree at {d[0]}: "
                        f"mcap-ros2-support {d[1]!r}, rosbags {d[2]!r}"
                    )
                    rec.complete = False
                check_bytes(p, typestore, where, schema.name, message.data, other)
                rec.messages.append(
                    Message(
                        channel.topic, schema.name, message.log_time, message.publish_time, theirs
                    )
                )
        except Exception as e:  # noqa: BLE001 - any decoding error is a finding
            where = failed_message(reader, sum(per_channel.values()))
            p.add(f"{where}: mcap-ros2-support cannot decode it: {type(e).__name__}: {e}")
            rec.complete = False
            return rec  # the counts below would only repeat that the rest was not read
        stats = summary.statistics
        if stats is None:
            p.add("the summary has no statistics record")
        else:
            if stats.message_count != sum(per_channel.values()):
                p.add(
                    f"the summary counts {stats.message_count} messages, "
                    f"{sum(per_channel.values())} were read"
                )
            for cid, n in stats.channel_message_counts.items():
                if per_channel[cid] != n:
                    topic = summary.channels[cid].topic if cid in summary.channels else cid
                    p.add(f"{topic}: the summary counts {n} messages, {per_channel[cid]} were read")
    return rec


def failed_message(reader, decoded):
    """'<topic> message <i>' of the message after the first `decoded` (in file order): the
    one mcap-ros2-support stopped at."""
    per_channel = Counter()
    for n, (_, channel, _) in enumerate(reader.iter_messages(log_time_order=False)):
        per_channel[channel.topic] += 1
        if n == decoded:
            return f"{channel.topic} message {per_channel[channel.topic]}"
    return f"the message after {decoded}"


# ---------------------------------------------------------------------------------------
# What report.json says the recording holds


class Expected:
    """The run as report.json describes it."""

    def __init__(self, report, p):
        self.report = report
        self.robot_names = list(report.get("robot_names", []))
        self.names = ros_names(self.robot_names)
        if report.get("robots") != len(self.robot_names):
            p.add(
                f"report.json: robots = {report.get('robots')!r} "
                f"but {len(self.robot_names)} robot_names"
            )
        self.dt = report["dt"]
        self.scene = report.get("scene", {})
        if not self.scene:
            p.add("report.json: no scene (obstacles, robots' footprints and floors)")
        self.execution = report.get("execution")
        replanning = report.get("replanning") or {}
        self.cycles = sorted(replanning.get("cycles", []), key=lambda c: c["start_step"])
        trajectories = report.get("trajectories", [])
        if len(trajectories) != len(self.names):
            p.add(f"report.json: {len(trajectories)} trajectories for {len(self.names)} robots")
        self.planned = [self.plan_rows(k, p) for k in range(len(self.names))]
        self.executed = None
        if self.execution is not None:
            poses = self.execution.get("poses", [])
            if len(poses) != len(self.names):
                p.add(
                    f"report.json: execution.poses has {len(poses)} robots, not {len(self.names)}"
                )
            self.executed = [
                [Row(r[0], r[1], r[2], r[3], None) for r in poses[k]] if k < len(poses) else []
                for k in range(len(self.names))
            ]

    def plan_rows(self, k, p):
        """Robot k's planned poses from `trajectories[k].states` (z from `scene.poses`
        when the model has no z state)."""
        trajectories = self.report.get("trajectories", [])
        if k >= len(trajectories):
            return []
        traj = trajectories[k]
        name = self.robot_names[k]
        if traj.get("name") != name:
            p.add(f"report.json: trajectories[{k}] is {traj.get('name')!r}, robot {k} is {name!r}")
        index = {n: i for i, n in enumerate(traj["state_names"])}
        ix, iy = index.get("x", index.get("px")), index.get("y", index.get("py"))
        if ix is None or iy is None:
            p.add(f"report.json: robot {name} has no x/y states in {traj['state_names']}")
            return []
        scene_poses = self.scene.get("poses", [])
        rows = []
        for t, s in enumerate(traj["states"]):
            theta = s[index["theta"]] if "theta" in index else 0.0
            if "z" in index:
                z, ztol = s[index["z"]], None
            elif k < len(scene_poses) and t < len(scene_poses[k]):
                z, ztol = scene_poses[k][t][3], MM
            else:
                z, ztol = None, None  # reported as a mismatch where it is compared
            rows.append(Row(s[ix], s[iy], theta, z, ztol))
        return rows

    def shown(self, k):
        """The poses /tf shows for robot k: executed when the run executed, else planned."""
        return self.executed[k] if self.executed is not None else self.planned[k]

    def replans(self, k):
        """Robot k's replanning cycles, in the order they are published."""
        return [c for c in self.cycles if k < len(c["poses"])]

    def topics(self):
        """topic -> (message type, message count)."""
        out = {MARKERS: (MARKER_ARRAY, 1)}
        for k, r in enumerate(self.names):
            out[f"/{r}/plan"] = (PATH, 1)
            out[f"/{r}/plan/pose"] = (POSE, len(self.planned[k]))
            if self.executed is not None:
                out[f"/{r}/executed"] = (PATH, 1)
                out[f"/{r}/executed/pose"] = (POSE, len(self.executed[k]))
            if self.replans(k):
                out[f"/{r}/replan"] = (PATH, len(self.replans(k)))
        steps = max((len(self.shown(k)) for k in range(len(self.names))), default=0)
        if steps:
            out[TF] = (TF_TYPE, steps)
        return out


@dataclass
class Context:
    rec: Recording
    exp: Expected
    p: Problems
    t0: int

    def stamp(self, step):
        return self.t0 + step_ns(step, self.exp.dt)


# ---------------------------------------------------------------------------------------
# Checks 2 - 8


def check_profile_and_times(ctx):
    """The `ros2` profile; log time = publish time = the message's own stamp (check 1)."""
    p = ctx.p
    if ctx.rec.profile != "ros2":
        p.add(f"the MCAP profile is {ctx.rec.profile!r}, want 'ros2'")
    if ctx.t0 <= 0:
        p.add(f"step 0 is stamped {ctx.t0} ns (tf2 reads a zero stamp as 'latest')")
    seen = Counter()
    for m in ctx.rec.messages:
        seen[m.topic] += 1
        where = f"{m.topic} message {seen[m.topic]}"
        if m.publish_time != m.log_time:
            p.add(f"{where}: publish time {m.publish_time} != log time {m.log_time}")
        if m.type in (PATH, POSE):
            stamps = [stamp_ns(m.tree["header"])]
        elif m.type == TF_TYPE:
            stamps = [stamp_ns(t["header"]) for t in m.tree["transforms"]]
        elif m.type == MARKER_ARRAY:
            stamps = [stamp_ns(x["header"]) for x in m.tree["markers"]]
        else:
            stamps = []
        for s in stamps:
            if s != m.log_time:
                p.add(f"{where}: header stamp {s} ns != log time {m.log_time} ns")
                break


def check_topics(ctx):
    """Exactly the expected topics, each with its type and message count (check 2)."""
    p, want = ctx.p, ctx.exp.topics()
    counts = Counter(m.topic for m in ctx.rec.messages)
    for topic in sorted(set(want) - set(ctx.rec.channels)):
        ty, n = want[topic]
        p.add(f"{topic}: missing from the recording ({n} {ty} expected)")
    for topic in sorted(set(ctx.rec.channels) - set(want)):
        n = counts[topic]
        p.add(f"{topic}: in the recording ({n} messages) but not expected from report.json")
    for topic in sorted(set(want) & set(ctx.rec.channels)):
        ty, n = want[topic]
        p.equal(topic, "the message type", ctx.rec.channels[topic][0], ty)
        if ctx.rec.complete:
            p.equal(topic, "the number of messages", counts[topic], n)


def check_frames(ctx):
    """Every Path and PoseStamped (and each pose of a Path) is in `map` (check 8)."""
    seen = Counter()
    for m in ctx.rec.messages:
        seen[m.topic] += 1
        if m.type not in (PATH, POSE):
            continue
        frames = [m.tree["header"]["frame_id"]]
        if m.type == PATH:
            frames += [ps["header"]["frame_id"] for ps in m.tree["poses"]]
        bad = [f for f in frames if f != MAP]
        if bad:
            where = f"{m.topic} message {seen[m.topic]}"
            ctx.p.add(f"{where}: frame_id {bad[0]!r}, want {MAP!r} ({len(bad)} such)")


def check_placement(p, where, position, q, row):
    """`position` and quaternion `q` are the pose `row`: x, y, z, and the yaw-only
    quaternion of theta wrapped to (-pi, pi]."""
    for axis, want, tol in (("x", row.x, None), ("y", row.y, None), ("z", row.z, row.ztol)):
        p.value(where, f"position.{axis}", position[axis], want, tol)
    if abs(q["x"]) > 1e-12 or abs(q["y"]) > 1e-12:
        p.add(f"{where}: orientation ({q['x']!r}, {q['y']!r}, ...) is not a yaw-only quaternion")
    norm = math.sqrt(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2)
    if abs(norm - 1.0) > 1e-9:
        p.add(f"{where}: orientation has norm {norm!r}, not 1")
    # yaw in (-pi, pi] means w = cos(yaw / 2) >= 0, and z > 0 at yaw = pi (w = 0)
    if q["w"] < 0 or (q["w"] <= 1e-15 and q["z"] < 0):
        p.add(f"{where}: orientation (z {q['z']!r}, w {q['w']!r}) is a yaw outside (-pi, pi]")
    if not isinstance(row.theta, (int, float)):
        p.add(f"{where}: report.json heading is {row.theta!r}")
        return
    yaw = 2.0 * math.atan2(q["z"], q["w"])
    if abs(angle_difference(yaw, row.theta)) > TOL * max(1.0, abs(row.theta)):
        wrapped = math.atan2(math.sin(row.theta), math.cos(row.theta))
        p.add(
            f"{where}: yaw is {yaw!r} in the recording, report.json's theta {row.theta!r} "
            f"wraps to {wrapped!r}"
        )


def check_pose_stamped(ctx, where, ps, row, step):
    ctx.p.equal(where, "header.stamp (ns)", stamp_ns(ps["header"]), ctx.stamp(step))
    check_placement(ctx.p, where, ps["pose"]["position"], ps["pose"]["orientation"], row)


def check_path(ctx, where, msg, rows, first):
    """A Path of `rows` at steps first, first + 1, ...: stamped at step `first`."""
    ctx.p.equal(where, "log time (ns)", msg.log_time, ctx.stamp(first))
    ctx.p.equal(where, "header.stamp (ns)", stamp_ns(msg.tree["header"]), ctx.stamp(first))
    poses = msg.tree["poses"]
    ctx.p.equal(where, "the number of poses", len(poses), len(rows))
    for i, (ps, row) in enumerate(zip(poses, rows)):
        check_pose_stamped(ctx, f"{where} pose of step {first + i}", ps, row, first + i)


def check_pose_topic(ctx, topic, rows):
    """One PoseStamped per step, in step order."""
    msgs = ctx.rec.on(topic)
    for t, (m, row) in enumerate(zip(msgs, rows)):
        where = f"{topic} step {t}"
        ctx.p.equal(where, "log time (ns)", m.log_time, ctx.stamp(t))
        check_pose_stamped(ctx, where, m.tree, row, t)


def check_single_path(ctx, topic, rows):
    msgs = ctx.rec.on(topic)
    if msgs:
        check_path(ctx, topic, msgs[0], rows, 0)


def check_plans(ctx):
    """`/<robot>/plan` and `/<robot>/plan/pose` are the planned poses (check 3)."""
    for k, r in enumerate(ctx.exp.names):
        check_single_path(ctx, f"/{r}/plan", ctx.exp.planned[k])
        check_pose_topic(ctx, f"/{r}/plan/pose", ctx.exp.planned[k])


def check_executed(ctx):
    """`/<robot>/executed` and `/<robot>/executed/pose` are `execution.poses` (check 4)."""
    if ctx.exp.executed is None:
        return
    for k, r in enumerate(ctx.exp.names):
        check_single_path(ctx, f"/{r}/executed", ctx.exp.executed[k])
        check_pose_topic(ctx, f"/{r}/executed/pose", ctx.exp.executed[k])


def check_replans(ctx):
    """`/<robot>/replan`: one Path per cycle, its poses from the cycle's step to T."""
    for k, r in enumerate(ctx.exp.names):
        topic = f"/{r}/replan"
        for m, c in zip(ctx.rec.on(topic), ctx.exp.replans(k)):
            rows = [Row(x[0], x[1], x[2], x[3], None) for x in c["poses"][k]]
            check_path(ctx, f"{topic} (cycle at step {c['start_step']})", m, rows, c["start_step"])


def check_tf(ctx):
    """`/tf`: per step, `map -> <robot>/base_link` for every robot with a pose at that step,
    at the executed pose when the run executed, else the planned one (check 5)."""
    exp, p = ctx.exp, ctx.p
    source = "executed" if exp.executed is not None else "planned"
    for t, m in enumerate(ctx.rec.on(TF)):
        where = f"/tf step {t}"
        p.equal(where, "log time (ns)", m.log_time, ctx.stamp(t))
        want = {f"{r}/base_link": k for k, r in enumerate(exp.names) if t < len(exp.shown(k))}
        seen = set()
        for tr in m.tree["transforms"]:
            child = tr["child_frame_id"]
            here = f"{where} {child}"
            if child not in want:
                p.add(f"{here}: a transform to a frame that is no robot's base_link at this step")
                continue
            if child in seen:
                p.add(f"{here}: more than one transform")
            seen.add(child)
            p.equal(here, "header.frame_id", tr["header"]["frame_id"], MAP, "the convention")
            p.equal(here, "header.stamp (ns)", stamp_ns(tr["header"]), ctx.stamp(t))
            row, transform = exp.shown(want[child])[t], tr["transform"]
            check_placement(
                p, f"{here} ({source} pose)", transform["translation"], transform["rotation"], row
            )
        for child in sorted(set(want) - seen):
            p.add(f"{where}: no transform map -> {child}")


def expected_markers(exp):
    """(namespace, id) -> what the marker must be, from report.json's scene."""
    sc, out = exp.scene, {}
    for i, o in enumerate(sc.get("obstacles", [])):
        d = 2.0 * o["radius"]
        out[("obstacles", i)] = dict(
            type=SPHERE, frame=MAP, position=(o["x"], o["y"], o["z"]), scale=(d, d, d)
        )
    floors = sc.get("floors", [])
    for i, z in enumerate(sc.get("elevators", [])):
        for f, h in enumerate(floors):
            centre = (0.5 * (z["x_min"] + z["x_max"]), 0.5 * (z["y_min"] + z["y_max"]), (h, MM))
            out[("elevators", i * len(floors) + f)] = dict(
                type=CUBE,
                frame=MAP,
                position=centre,
                scale=(z["x_max"] - z["x_min"], z["y_max"] - z["y_min"], None),
            )
    for k, (r, name) in enumerate(zip(sc.get("robots", []), exp.names)):
        if r.get("name") != exp.robot_names[k]:
            error = f"scene.robots[{k}] is {r.get('name')!r}, robot {k} is {exp.robot_names[k]!r}"
            out[("report", k)] = dict(error=error)
        if r.get("goal") is not None:
            g, d = r["goal"], 2.0 * sc["goal_tolerance"]
            z = g[2] if r.get("goal_has_floor") else None  # the floor: not in report.json
            out[("goals", k)] = dict(
                type=CYLINDER, frame=MAP, position=(g[0], g[1], z), scale=(d, d, None)
            )
        frame, fp = f"{name}/base_link", r["footprint"]
        if fp["shape"] == "rect":
            dx = (0.5 - fp["rear"]) * fp["length"] if "rear" in fp else None
            scale = (fp["length"], fp["width"], None)
            body = dict(type=CUBE, position=(dx, 0.0, None), scale=scale)
        else:
            d = 2.0 * fp["radius"]
            body = dict(type=CYLINDER, position=(0.0, 0.0, None), scale=(d, d, None))
        out[("footprints", k)] = dict(body, frame=frame, frame_locked=True)
        out[("names", k)] = dict(
            type=TEXT_VIEW_FACING, frame=frame, frame_locked=True, text=r["name"]
        )
    return out


def check_marker(p, where, m, want, t0):
    """Marker `m` is `want` (an `expected_markers` entry): shape, frame, position, scale."""
    p.equal(where, "type", SHAPES.get(m["type"], m["type"]), SHAPES[want["type"]])
    p.equal(where, "action", m["action"], ADD, "the convention (ADD)")
    p.equal(where, "header.frame_id", m["header"]["frame_id"], want["frame"])
    p.equal(where, "header.stamp (ns)", stamp_ns(m["header"]), t0, "the convention (t0)")
    p.equal(where, "frame_locked", m["frame_locked"], want.get("frame_locked", False))
    if "text" in want:
        p.equal(where, "text", m["text"], want["text"])
    vectors = (
        ("pose.position", m["pose"]["position"], want.get("position")),
        ("scale", m["scale"], want.get("scale")),
    )
    for what, got, values in vectors:
        for axis, v in zip("xyz", values or ()):
            want_v, tol = v if isinstance(v, tuple) else (v, None)
            if want_v is not None:
                p.value(where, f"{what}.{axis}", got[axis], want_v, tol)


def check_markers(ctx):
    """`/dmbd/markers`: one marker per obstacle, elevator zone and floor, goal, footprint
    and name, each in its namespace with its id (check 6)."""
    msgs = ctx.rec.on(MARKERS)
    if not msgs:
        return
    want = expected_markers(ctx.exp)
    for key in [k for k in want if k[0] == "report"]:
        ctx.p.add(f"report.json: {want.pop(key)['error']}")
    got = {}
    for m in msgs[0].tree["markers"]:
        key = (m["ns"], m["id"])
        if key in got:
            ctx.p.add(f"{MARKERS}: two markers {key[0]}/{key[1]}")
        got[key] = m
    namespaces_got, namespaces_want = {k[0] for k in got}, {k[0] for k in want}
    if namespaces_got != namespaces_want:
        ctx.p.add(f"{MARKERS}: namespaces {sorted(namespaces_got)}, want {sorted(namespaces_want)}")
    for ns in sorted(namespaces_got | namespaces_want):
        ids_got = sorted(i for n, i in got if n == ns)
        ids_want = sorted(i for n, i in want if n == ns)
        if ids_got != ids_want:
            ctx.p.add(f"{MARKERS} {ns}: marker ids {ids_got}, want {ids_want}")
    for key in sorted(set(got) & set(want)):
        check_marker(ctx.p, f"{MARKERS} {key[0]}/{key[1]}", got[key], want[key], ctx.t0)


def check_metadata(ctx):
    """The `dmbd` metadata record: robots, frame, dt, world, seed, planner (check 7)."""
    p, exp, report = ctx.p, ctx.exp, ctx.exp.report
    records = [m for name, m in ctx.rec.metadata if name == "dmbd"]
    if len(records) != 1:
        p.add(f"{len(records)} metadata records named 'dmbd', want 1")
        return
    meta = records[0]
    missing = [k for k in ("robots", "frame", "dt_s", "world", "seed", "planner") if k not in meta]
    if missing:
        p.add(f"metadata dmbd: no {', '.join(missing)}")
    robots = meta.get("robots", "").split(",") if meta.get("robots") else []
    if len(robots) != report.get("robots"):
        n = report.get("robots")
        p.add(f"metadata dmbd: {len(robots)} robots {robots}, report.json has {n}")
    else:
        p.equal("metadata dmbd", "robots", robots, exp.names)
    p.equal("metadata dmbd", "frame", meta.get("frame"), MAP, "the convention")
    try:
        dt = float(meta.get("dt_s"))
    except (TypeError, ValueError):
        dt = meta.get("dt_s")
    p.equal("metadata dmbd", "dt_s", dt, exp.dt)
    p.equal("metadata dmbd", "world", meta.get("world"), report.get("world"))
    p.equal("metadata dmbd", "seed", meta.get("seed"), str(report.get("seed")))
    p.equal("metadata dmbd", "planner", meta.get("planner"), report.get("planner"))
    if exp.scene.get("dt", exp.dt) != exp.dt:
        p.add(f"report.json: dt {exp.dt} but scene.dt {exp.scene.get('dt')}")


# ---------------------------------------------------------------------------------------


def summary_line(rec):
    """'ok: N messages on M topics (...)', the messages counted per kind of topic."""
    kinds = Counter()
    for m in rec.messages:
        parts = m.topic.split("/")
        kind = m.topic if m.topic in (MARKERS, TF) else "/".join(parts[2:])
        kinds[kind] += 1
    order = [MARKERS, "plan", "plan/pose", "executed", "executed/pose", "replan", TF]
    listed = [k for k in order if k in kinds] + sorted(set(kinds) - set(order))
    per_kind = ", ".join(f"{kinds[k]} {k}" for k in listed)
    return (
        f"ok: {len(rec.messages)} messages on {len(rec.channels)} topics ({per_kind}), "
        "decoded by mcap-ros2-support and rosbags (ROS 2 Jazzy), match report.json"
    )


def run_checks(rec, report, p):
    """Checks 2 - 8 of `rec` against `report` (check 1 ran while reading)."""
    exp = Expected(report, p)
    markers = rec.on(MARKERS)
    first = min((m.log_time for m in rec.messages), default=0)
    t0 = markers[0].log_time if markers else first
    ctx = Context(rec, exp, p, t0)
    check_profile_and_times(ctx)
    check_topics(ctx)
    check_frames(ctx)
    check_metadata(ctx)
    if rec.complete:  # else what was decoded is not worth comparing message by message
        check_plans(ctx)
        check_executed(ctx)
        check_replans(ctx)
        check_tf(ctx)
        check_markers(ctx)


def main(argv):
    if len(argv) != 3:
        print("usage: python tests/ros_mcap.py FILE.mcap REPORT.json", file=sys.stderr)
        return 2
    mcap_path, report_path = argv[1], argv[2]
    try:
        with open(report_path, encoding="utf-8") as f:
            report = json.load(f)
        open(mcap_path, "rb").close()
    except (OSError, ValueError) as e:
        print(f"usage: python tests/ros_mcap.py FILE.mcap REPORT.json: {e}", file=sys.stderr)
        return 2
    p = Problems()
    typestore = get_typestore(Stores.ROS2_JAZZY)
    try:
        rec = read_recording(mcap_path, typestore, p)
    except Exception as e:  # noqa: BLE001 - a file the reader refuses is a failed check
        p.add(f"{mcap_path}: not a readable MCAP file: {type(e).__name__}: {e}")
        rec = None
    if rec is not None:
        try:
            run_checks(rec, report, p)
        except (KeyError, IndexError, TypeError, ValueError) as e:
            # a field missing from report.json (or of the wrong kind): it cannot be compared
            where = traceback.extract_tb(e.__traceback__)[-1]
            p.add(
                f"cannot compare further: {type(e).__name__} {e} "
                f"(report.json lacks a field? in {where.name}, line {where.lineno})"
            )
    if p.items:
        for text in p.items[:SHOWN]:
            print("FAIL:", text)
        if len(p.items) > SHOWN:
            print(f"... and {len(p.items) - SHOWN} more")
        print(f"{len(p.items)} mismatches between {mcap_path} and {report_path}")
        return 1
    print(summary_line(rec))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
