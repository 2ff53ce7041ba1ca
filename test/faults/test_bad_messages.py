"""Bad messages: NaN, +-inf and 1e308 in every floating-point field of every subscribed
type, empty and oversized obstacle arrays, a goal in an unknown frame, a 1 kHz cmd_vel flood.

The field lists come from the message classes themselves (``get_fields_and_field_types``),
so a field added to a message type is tried too. First every mutated message goes through
the decoders the nodes use (fast, exhaustive); then the same messages go over DDS into
live nodes, whose outputs (robots, bag) must stay finite and whose warnings are throttled.
"""

from __future__ import annotations

import copy
import math
import time
from collections import defaultdict

import numpy as np
import pytest
from faults_util import LogWatch, drove_on, mark, two_robots
from nodes_util import reliable

pytestmark = pytest.mark.ros

BAD = (math.nan, math.inf, -math.inf, 1e308)
FLOATS = ("double", "float")


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def float_paths(msg, prefix: tuple = ()) -> list[tuple]:
    """Paths to every float / float array field of ``msg`` (sequences: their elements)."""
    out = []
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        base = kind.split("[")[0].split("<")[0].replace("sequence", "")
        sequence_of_floats = kind.startswith("sequence<") and kind[9:-1].split(",")[0] in FLOATS
        if (base in FLOATS and not kind.startswith("sequence")) or sequence_of_floats:
            out.append(prefix + (name,))
        elif hasattr(value, "get_fields_and_field_types"):
            out += float_paths(value, prefix + (name,))
        elif isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            for i, item in enumerate(value):
                out += float_paths(item, prefix + (name, i))
    return out


def mutate(msg, path: tuple, bad: float):
    out = copy.deepcopy(msg)
    obj = out
    for key in path[:-1]:
        obj = obj[key] if isinstance(key, int) else getattr(obj, key)
    current = getattr(obj, path[-1])
    if isinstance(current, float):
        setattr(obj, path[-1], bad)
    else:  # a float array / sequence: every element bad
        setattr(obj, path[-1], [bad] * max(1, len(current)))
    return out


def _messages():
    """(topic kind, valid base message, decoder -> tuple of floats or raise BadMessage)."""
    from geometry_msgs.msg import Pose, PoseArray, Twist
    from nodes_util import odometry
    from rclpy.serialization import serialize_message

    from apf_multi.core.geometry import Obstacles
    from apf_multi.nodes import conversions as conv

    def odom(m):
        o = conv.odometry_from_cdr(serialize_message(m), "odom")
        return (o.x, o.y, o.yaw, o.v, o.w)

    def cmd(stamped):
        def f(m):
            v, w, _ = conv.command_from_cdr(serialize_message(m), stamped)
            return (v, w)
        return f

    def goal(m):
        return conv.goal_values(m, "odom")

    def poses(m):
        _, _, pose = conv.pose_array_from_cdr(serialize_message(m))
        conv.check_frame(m.header.frame_id, "odom", "robot poses")
        return tuple(pose.ravel())

    def obstacles(m):
        o = conv.markers_to_obstacles(m, "odom")
        return tuple(np.concatenate([o.circle_centers.ravel(), o.circle_radii.ravel(),
                                     *[p.ravel() for p in o.polygons()]]))

    twist = conv.make_command(False)
    twist.linear.x, twist.angular.z = 0.5, 0.1
    stamped = conv.make_command(True, "x/base_link")
    stamped.twist.linear.x, stamped.twist.angular.z = 0.5, 0.1
    conv.set_stamp(stamped.header.stamp, 7)
    pa = PoseArray()
    pa.header.frame_id = "odom"
    pa.poses = [Pose(), Pose()]
    pa.poses[1].position.x = 3.0
    for p in pa.poses:
        p.orientation.w = 1.0
    markers = conv.obstacles_to_markers(
        Obstacles.build([((2.0, 3.0), 0.5)], [np.array([[5.0, 0.0], [6.0, 0.0], [6.0, 1.0]])]),
        None, "odom")
    assert isinstance(twist, Twist)
    return [("odom", odometry(1.0, 2.0, 0.3, 5, v=0.2), odom),
            ("cmd_vel", twist, cmd(False)), ("cmd_vel_stamped", stamped, cmd(True)),
            ("goal_pose", conv.make_goal(4.0, 5.0, "odom"), goal),
            ("robot_poses", pa, poses), ("obstacles", markers, obstacles)]


def test_every_float_field_of_every_input_type_is_refused_or_unused(faults) -> None:
    """Each bad value in each float field: the decoder raises BadMessage, or returns exactly
    what it returns for the valid message (the field is not used). Never a NaN out."""
    from apf_multi.nodes import conversions as conv

    tried = refused = 0
    for kind, base, decode in _messages():
        good = decode(base)
        paths = float_paths(base)
        assert paths, kind
        for path in paths:
            for bad in BAD:
                tried += 1
                faults.inject()
                try:
                    out = decode(mutate(base, path, bad))
                except conv.BadMessage:
                    refused += 1
                    faults.survive()
                    continue
                assert all(math.isfinite(v) for v in out), (kind, path, bad, out)
                assert out == good, f"{kind} {'.'.join(map(str, path))} = {bad} changed the " \
                                    f"result without being refused: {out} vs {good}"
                faults.survive()
    faults.note = f"{tried} mutated messages, {refused} refused, rest unused fields"
    assert refused > 100


def _graph(ros, tmp_path, name: str, record: bool = False):
    """Simulator + both planners + supervisor (+ recorder) in this process; robots
    NAMEm (master) and NAMEb."""
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode
    from apf_multi.nodes.supervisor import SupervisorNode

    m, b = f"{name}m", f"{name}b"
    path = two_robots(tmp_path, name, m, b, goal_x=200.0, master=True, duration=600.0)
    common = [_p("scenario", str(path))]
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=common + [
        _p("real_time_factor", 4.0), _p("startup_timeout", 20.0),
        _p("publish_robot_poses", True)]))
    planners = [ros.add(PlannerNode(namespace=f"/{r}", context=ros.context,
                                    parameter_overrides=common + [
                                        _p("cmd_vel_topic", topic),
                                        _p("robot_poses_topic", poses)]))
                # the master's planner reads /robot_poses, the other one neighbour odometry
                for r, topic, poses in ((m, "cmd_vel_nav", "/robot_poses"), (b, "cmd_vel", ""))]
    sup = ros.add(SupervisorNode(context=ros.context, parameter_overrides=common))
    rec = None
    if record:
        from apf_multi.nodes.recorder import RecorderNode

        rec = ros.add(RecorderNode(bag_dir=str(tmp_path / "bag"), topics=[
            f"/{m}/cmd_vel", f"/{b}/odom", f"/{m}/cmd_vel_nav"], context=ros.context))
    sent: list[tuple[float, float]] = []
    for pl in planners:
        publish = pl._publish

        def spy(v, w, stamp, publish=publish):
            sent.append((v, w))
            publish(v, w, stamp)
        pl._publish = spy
    return sim, planners, sup, rec, (m, b), sent


def _drove_on(sim, since: tuple[float, float, np.ndarray]) -> None:
    """Over more than 2 sim s since ``since``, the robots drove on (:func:`drove_on`: at rtf
    4 the watchdog brakes for 0.125 wall s whenever a command is late)."""
    assert sim.sim_time - since[1] > 2.0, (sim.sim_time, since[1])
    drove_on(sim, since)


def _throttled(logs: LogWatch) -> dict[tuple[str, str], list[float]]:
    by: dict[tuple[str, str], list[float]] = defaultdict(list)
    for t, node, text in logs.lines:
        if text.startswith("rejected a message on "):
            by[(node, text.split(":")[0])].append(t)
    return by


@pytest.mark.timeout(90)
def test_bad_messages_over_dds_never_reach_a_robot_or_a_bag(ros, tmp_path, faults) -> None:
    """Every mutated message on every topic a node subscribes, into the live graph: nothing
    crashes, the simulator keeps stepping, no planner/supervisor output and no recorded
    output topic holds a NaN, each topic's rejection is logged at most once a second."""
    from geometry_msgs.msg import PoseArray, PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from visualization_msgs.msg import MarkerArray

    sim, planners, sup, rec, (m, b), sent = _graph(ros, tmp_path, "bm", record=True)
    test = ros.node("bm_test")
    logs = LogWatch(test)
    out: list[tuple[float, float]] = []
    test.create_subscription(Twist, f"/{m}/cmd_vel", lambda x: out.append(
        (x.linear.x, x.angular.z)), reliable(1000))
    assert ros.wait(lambda: sim.sim_time > 1.0, timeout=30), "graph did not start"
    kinds = {k: (base, paths) for k, base, _ in _messages() for paths in [float_paths(base)]}
    targets = {  # topic kind -> (type, topics of the graph that take it)
        "odom": (Odometry, [f"/{m}/odom"]),  # own (m), neighbour (b), supervisor
        "cmd_vel": (Twist, [f"/{b}/cmd_vel", f"/{m}/cmd_vel_nav"]),
        "goal_pose": (PoseStamped, [f"/{m}/goal_pose", f"/{b}/goal_pose"]),
        "robot_poses": (PoseArray, ["/robot_poses"]),
        "obstacles": (MarkerArray, ["/obstacles"]),
    }
    pubs = {}
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    for kind, (cls, topics) in targets.items():
        for topic in topics:
            pubs[topic] = test.create_publisher(cls, topic, latched if kind == "obstacles"
                                                else reliable(1000))
    assert ros.wait(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10)
    before = {k: dict(n.rejected) for k, n in (("sim", sim), ("sup", sup))}
    since = mark(sim)
    n_sent = 0
    for kind, (_cls, topics) in targets.items():
        base, paths = kinds[kind]
        for path in paths:
            for bad in BAD:
                msg = mutate(base, path, bad)
                for topic in topics:
                    pubs[topic].publish(msg)
                    n_sent += 1
            ros.wait(lambda: False, 0.01)
    # frames: a goal in an unknown frame, obstacles in another frame
    wrong = copy.deepcopy(kinds["goal_pose"][0])
    wrong.header.frame_id = "map"
    for topic in targets["goal_pose"][1]:
        pubs[topic].publish(wrong)
        n_sent += 1
    faults.inject(n_sent)
    ros.spin_for(2.5)
    assert not sim.finished and sim.sim_time > 5.0
    tr = sim.trace()
    assert np.all(np.isfinite(tr.pose)) and np.all(np.isfinite(tr.v))
    assert np.all(np.isfinite(sim.cmd_v)) and np.all(np.isfinite(sim.cmd_w))
    assert sent and all(math.isfinite(v) and math.isfinite(w) for v, w in sent)
    assert out and all(math.isfinite(v) and math.isfinite(w) for v, w in out)
    for pl in planners:
        assert np.all(np.isfinite(pl.pose)) and np.all(np.isfinite(pl.goal))
    assert np.all(np.isfinite(sup.goals))
    # the robots still drive towards the scenario's goals (+x), not to a bogus one
    _drove_on(sim, since)
    # rejected where used, and each kind of rejection said at most once a second
    assert sum(sim.rejected.values()) > sum(before["sim"].values())
    assert any("goal_pose" in k for k in planners[0].rejected)
    assert planners[0].rejected["obstacles"] > 0 and planners[0].rejected["robot_poses"] > 0
    assert sum(planners[1].rejected.values()) > 0
    warned = _throttled(logs)
    assert warned, "no rejection was logged"
    for key, times in warned.items():
        gaps = np.diff(times)
        assert np.all(gaps >= 0.9), f"{key} warned {len(times)} times, gaps {gaps}"
    # what the recorder wrote of the outputs is finite and readable
    rec.close()
    from apf_multi.bag.reader import BagSource, read_topics

    with BagSource(rec.bag_path) as src:
        arrays = read_topics(src, {f"/{m}/cmd_vel", f"/{b}/odom"})
    total = 0
    for topic, arr in arrays.items():
        for key in ("linear", "angular", "position", "orientation"):
            values = getattr(arr, key)
            if values is not None:
                assert np.all(np.isfinite(values)), (topic, key)
                total += values.size
    assert total > 0
    faults.survive(n_sent)
    faults.note = (f"{n_sent} bad messages; warnings: {sum(len(t) for t in warned.values())} "
                   f"over {len(warned)} topics")


@pytest.mark.timeout(60)
def test_empty_and_oversized_obstacle_arrays(ros, tmp_path, faults) -> None:
    """An empty MarkerArray keeps the last obstacles (warned); 20 000 markers are taken or
    refused (more than conversions.MAX_OBSTACLES) so the planner keeps its rate."""
    from visualization_msgs.msg import Marker, MarkerArray

    from apf_multi.nodes import conversions as conv

    sim, planners, sup, rec, (m, b), sent = _graph(ros, tmp_path, "ob")
    pl = planners[1]
    assert ros.wait(lambda: sim.sim_time > 1.0, timeout=30)
    test = ros.node("ob_test")
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    pub = test.create_publisher(MarkerArray, "/obstacles", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert ros.wait(lambda: pub.get_subscription_count() > 0, 10)
    known = pl.obstacles
    pub.publish(MarkerArray())
    faults.inject()
    assert ros.wait(lambda: pl.rejected["obstacles"] >= 1, 5)
    assert pl.obstacles is known
    faults.survive()
    big = MarkerArray()
    template = conv.obstacles_to_markers(
        __import__("apf_multi.core.geometry", fromlist=["Obstacles"]).Obstacles.build(
            [((0.0, -500.0), 0.5)], []), None, "odom").markers[0]
    for i in range(20000):
        mk = copy.copy(template)
        mk.id = i
        mk.pose = copy.deepcopy(template.pose)
        mk.pose.position.x = float(i)
        big.markers.append(mk)
    assert all(x.action == Marker.ADD for x in big.markers[:3])
    n0 = len(sent)
    t0 = time.monotonic()
    pub.publish(big)
    faults.inject()
    # both planners decode the 20k markers (in this one thread): the rate is measured once
    # both have refused them, or the other one's decoding stalls the window
    assert ros.wait(lambda: all(p.rejected["obstacles"] >= 2 for p in planners), 20), \
        ("20 000 markers were taken", [p.rejected["obstacles"] for p in planners])
    assert pl.obstacles is known
    n0, t0 = len(sent), time.monotonic()
    since = mark(sim)
    ros.spin_for(2.0)
    rate = (len(sent) - n0) / (time.monotonic() - t0)
    # the planners' control timers run on the wall clock (no use_sim_time): 2 x 20 Hz = 40/s
    # nominal, and this process hosts the simulator at rtf 4 too; 3/4 of nominal allows for a
    # loaded 2-core machine (a stalled planner gives ~0)
    assert rate > 30, f"planners stalled: {rate:.1f} commands/s (2 x 20 Hz expected)"
    assert np.all(np.isfinite(sim.base.pose))
    _drove_on(sim, since)
    faults.survive()
    faults.note = f"commands kept at {rate:.0f}/s (2 planners) with 20k markers"


@pytest.mark.timeout(60)
def test_cmd_vel_flood_at_1khz(ros, tmp_path, faults) -> None:
    """1000 commands/s for 2 s on a robot's cmd_vel: the simulator keeps stepping at its
    real-time factor and uses the latest command; nothing crashes."""
    from geometry_msgs.msg import Twist, Vector3

    sim, planners, sup, rec, (m, b), sent = _graph(ros, tmp_path, "fl")
    assert ros.wait(lambda: sim.sim_time > 1.0, timeout=30)
    test = ros.node("fl_test")
    pub = test.create_publisher(Twist, f"/{b}/cmd_vel", reliable(1000))
    assert ros.wait(lambda: pub.get_subscription_count() > 0, 10)
    msg = Twist(linear=Vector3(x=0.25))
    count = [0]

    def fire() -> None:
        for _ in range(10):
            pub.publish(msg)
            count[0] += 1

    timer = test.create_timer(0.01, fire)
    n0, k0, t0 = sim.cmd_count[1], sim.k, time.monotonic()
    # 2000 messages, however long they take (2 s at 1 kHz): a timer tick this loaded process
    # misses is skipped, not made up, so a fixed 2 s window held 1500 only if it was on the
    # CPU for 3/4 of it
    assert ros.wait(lambda: count[0] >= 2000, 20), count[0]
    test.destroy_timer(timer)
    wall = time.monotonic() - t0
    got = int(sim.cmd_count[1] - n0)
    rtf = (sim.k - k0) * sim.dt / wall
    faults.inject(count[0])
    faults.lost = max(0, count[0] - got)  # flood messages beyond the history depth
    assert count[0] / wall >= 500, f"not a flood: {count[0] / wall:.0f}/s"
    assert rtf > 2.0, f"simulator slowed to real-time factor {rtf:.2f} (asked 4)"
    assert got > count[0] // 4, (got, count[0])
    assert np.all(np.isfinite(sim.base.pose)) and not sim.finished
    faults.survive(count[0])
    faults.note = f"{count[0]} sent in {wall:.1f}s, sim rtf {rtf:.1f} (asked 4)"
