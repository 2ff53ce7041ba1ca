"""The recorder node over real DDS: every published message lands in a bag that rosbags and
mcap + mcap-ros2-support read; types/QoS follow the publishers; Ctrl-C and SIGTERM close
the bag; after SIGKILL + repair >= 99 % of what was published > 1 s before the kill is back."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from bag_read import bag_info, mcap_counts, metadata_counts, rosbags_counts, topic_metadata
from nodes_util import REPO, python_module, reliable

from apf_multi.bag import messages as msgs
from apf_multi.bag.repair import repair_bag, scan_bag
from apf_multi.bag.writer import SCENARIO_KEY, SCENARIO_NAME_KEY, SUPERVISOR_KEY

pytestmark = pytest.mark.ros

SCENARIO = """\
name: rec2
step: 0.05
duration: 30.0
robots:
  - {name: r1, start: [0.0, 0.0, 0.0], goal: [10.0, 0.0], master: true}
  - {name: r2, start: [0.0, 5.0, 0.0], goal: [10.0, 5.0]}
obstacles:
  - circle: {center: [5.0, 2.5], radius: 1.0}
supervisor: {enabled: true}
"""


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "rec2.yaml"
    path.write_text(SCENARIO)
    return path


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(dict.fromkeys([sys.prefix, *paths]))
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return env


def bag_counts(bag: Path) -> dict[str, int]:
    """Counts read three ways (rosbags, mcap + decoder, metadata.yaml), which must agree."""
    from_metadata = {topic: n for topic, n in metadata_counts(bag).items() if n}
    assert rosbags_counts(bag) == mcap_counts(next(bag.glob("*.mcap"))) == from_metadata
    return from_metadata


def test_records_every_published_message(ros, scenario: Path, tmp_path: Path) -> None:
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import Marker, MarkerArray

    from apf_multi.nodes.conversions import message_class
    from apf_multi.nodes.recorder import RecorderNode
    from apf_multi.wire.names import DIAGNOSTIC_ARRAY

    status_cls = message_class(DIAGNOSTIC_ARRAY)
    pub = ros.node("publisher")
    latched = pub.create_publisher(MarkerArray, "/obstacles", QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latched.publish(MarkerArray(markers=[Marker(ns="circles", id=0, type=Marker.CYLINDER)]))
    # the latched message was sent before the recorder existed: transient-local gets it
    rec = ros.add(RecorderNode(scenario_path=str(scenario), bag_dir=str(tmp_path / "bag"),
                               context=ros.context))
    pubs = {
        "/clock": (pub.create_publisher(Clock, "/clock", 10), Clock),
        "/r1/odom": (pub.create_publisher(Odometry, "/r1/odom", 10), Odometry),
        "/r2/odom": (pub.create_publisher(Odometry, "/r2/odom", 10), Odometry),
        "/r1/cmd_vel": (pub.create_publisher(Twist, "/r1/cmd_vel", 10), Twist),
        "/r2/cmd_vel": (pub.create_publisher(Twist, "/r2/cmd_vel", 10), Twist),
        "/r1/cmd_vel_nav": (pub.create_publisher(Twist, "/r1/cmd_vel_nav", 10), Twist),
        "/r2/goal_pose": (pub.create_publisher(PoseStamped, "/r2/goal_pose", 10), PoseStamped),
        "/supervisor/status": (pub.create_publisher(status_cls, "/supervisor/status", 10),
                               status_cls),
    }
    assert ros.wait(lambda: all(p.get_subscription_count() >= 1 for p, _ in pubs.values()),
                    20.0), "the recorder never subscribed"
    n = 60
    for k in range(n):
        for p, cls in pubs.values():
            msg = cls()
            if cls is Odometry:
                msg.pose.pose.position.x = float(k)
                msg.header.frame_id = "odom"
            elif cls is status_cls and hasattr(msg, "data"):
                msg.data = json.dumps({"boosts": str(k)})
            p.publish(msg)
        ros.executor.spin_once(timeout_sec=0.0)
    expected = {topic: n for topic in pubs} | {"/obstacles": 1}
    assert ros.wait(lambda: rec.counts() == expected, 20.0), rec.counts()
    bag = rec.close()
    assert bag == tmp_path / "bag"
    assert bag_counts(bag) == expected

    info = bag_info(bag)
    assert info["custom_data"] == {SCENARIO_KEY: SCENARIO, SUPERVISOR_KEY: "true",
                                   SCENARIO_NAME_KEY: "rec2"}
    topics = topic_metadata(info)
    assert topics["/obstacles"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert topics["/r1/odom"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/r1/odom"]["type_description_hash"].startswith("RIHS01_")
    assert topics["/supervisor/status"]["type"] == DIAGNOSTIC_ARRAY
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/r1/odom"]
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in reader.messages(connections=conns)]
    assert xs == [float(k) for k in range(n)]  # raw bytes, in order, untouched


@pytest.fixture
def other_context():
    """A second rclpy context (its own DDS participant), as another process would have."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(args=[], context=context)
    nodes = []
    try:
        yield context, nodes
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def test_follows_the_publishers_types_and_qos(ros, other_context, scenario: Path,
                                              tmp_path: Path) -> None:
    """cmd_vel published as TwistStamped and /clock best-effort: the recorder re-subscribes
    to match them, like rosbag2 adapts its requests to the offers."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from apf_multi.nodes.recorder import RecorderNode

    rec = ros.add(RecorderNode(scenario_path=str(scenario), bag_dir=str(tmp_path / "bag"),
                               discovery_period=0.1, context=ros.context))
    assert rec.subscribed()["/r2/cmd_vel"] == msgs.TWIST  # the convention, until it sees more
    context, nodes = other_context
    pub = Node("publisher", context=context)
    nodes.append(pub)
    cmd = pub.create_publisher(TwistStamped, "/r2/cmd_vel", reliable(100))  # 20 in a burst
    clock = pub.create_publisher(Clock, "/clock", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert ros.wait(lambda: cmd.get_subscription_count() >= 1
                    and clock.get_subscription_count() >= 1, 20.0)
    assert rec.subscribed()["/r2/cmd_vel"] == msgs.TWIST_STAMPED
    sent = 0
    # publish until both topics flow (the recorder's side may match a moment later), then 20
    while not (rec.counts().get("/r2/cmd_vel") and rec.counts().get("/clock")):
        assert sent < 400, rec.counts()
        cmd.publish(TwistStamped())
        clock.publish(Clock())
        sent += 1
        ros.spin_for(0.02)
    before = rec.counts()["/r2/cmd_vel"]
    for _ in range(20):
        cmd.publish(TwistStamped())
        clock.publish(Clock())
    assert ros.wait(lambda: rec.counts()["/r2/cmd_vel"] == before + 20, 20.0), rec.counts()
    bag = rec.close()
    topics = topic_metadata(bag_info(bag))
    assert topics["/r2/cmd_vel"]["type"] == msgs.TWIST_STAMPED
    assert topics["/clock"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    bag_counts(bag)


def test_hosted_next_to_a_conflicting_type(ros, scenario: Path, tmp_path: Path) -> None:
    """In one process Fast DDS allows one type per topic: when the host already uses
    TwistStamped for cmd_vel, the recorder's conventional Twist subscription is refused; it
    carries on and records the publishers' type."""
    from geometry_msgs.msg import TwistStamped

    from apf_multi.nodes.recorder import RecorderNode

    host = ros.node("host")
    cmd = host.create_publisher(TwistStamped, "/r1/cmd_vel", 10)
    rec = ros.add(RecorderNode(scenario_path=str(scenario), bag_dir=str(tmp_path / "bag"),
                               discovery_period=0.1, context=ros.context))
    assert ros.wait(lambda: rec.subscribed().get("/r1/cmd_vel") == msgs.TWIST_STAMPED
                    and cmd.get_subscription_count() >= 1, 20.0), rec.subscribed()
    for _ in range(10):
        cmd.publish(TwistStamped())
    assert ros.wait(lambda: rec.counts().get("/r1/cmd_vel") == 10, 20.0), rec.counts()
    assert bag_counts(rec.close()) == {"/r1/cmd_vel": 10}


def test_explicit_topics_and_sim_time(ros, tmp_path: Path) -> None:
    """No scenario: just the listed topics, types from the graph; with use_sim_time the
    log time is the /clock time."""
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from apf_multi.nodes.recorder import RecorderNode

    pub = ros.node("publisher")
    chatter = pub.create_publisher(String, "/chatter", 10)
    clock = pub.create_publisher(Clock, "/clock", 10)
    rec = ros.add(RecorderNode(topics=["/chatter"], bag_dir=str(tmp_path / "bags") + "/",
                               discovery_period=0.1, context=ros.context,
                               parameter_overrides=[Parameter("use_sim_time", value=True)]))
    assert rec.topics == ["/chatter"]
    assert rec.bag_path.parent == tmp_path / "bags"
    assert rec.bag_path.name.startswith("recording_")
    assert ros.wait(lambda: chatter.get_subscription_count() >= 1
                    and clock.get_subscription_count() >= 1, 20.0)
    stamp = Clock()
    stamp.clock.sec = 100
    clock.publish(stamp)
    assert ros.wait(lambda: rec.get_clock().now().nanoseconds == 100 * 10**9, 10.0)
    chatter.publish(String(data="hello"))
    assert ros.wait(lambda: rec.counts().get("/chatter") == 1, 10.0)
    bag = rec.close()
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        [(conn, t, raw)] = list(reader.messages())
        assert conn.msgtype == "std_msgs/msg/String" and t == 100 * 10**9
        assert reader.deserialize(raw, conn.msgtype).data == "hello"


def test_usage_errors(ros, tmp_path: Path) -> None:
    from apf_multi.errors import UsageError
    from apf_multi.nodes.recorder import RecorderNode

    with pytest.raises(UsageError, match="scenario"):
        RecorderNode(context=ros.context)
    with pytest.raises(UsageError, match="does not exist"):
        RecorderNode(scenario_path=str(tmp_path / "nope.yaml"), context=ros.context)


# ---------------------------------------------------------------------------------------
# the recorder as a process


def start_recorder(procs, scenario: Path, bag: Path, name: str = "recorder"):
    return procs([*python_module("apf_multi.nodes.recorder"), "--ros-args",
                  "-p", f"scenario:={scenario}", "-p", f"bag_dir:={bag}"],
                 env=child_env(), name=name)


def wait_for(condition, timeout: float, what: str, proc=None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}"
                                 + ("\n" + proc.report() if proc is not None else ""))
        if proc is not None and proc.popen.poll() is not None:
            raise AssertionError(f"{proc.name} exited while waiting for {what}\n"
                                 + proc.report())
        time.sleep(0.05)


def on_disk(bag: Path) -> dict[str, int]:
    """Per-topic counts in the finished chunks of a (live) bag; {} before it exists."""
    return scan_bag(bag)[0] if any(bag.glob("*.mcap")) else {}


def live_odom_x(bag: Path, topic: str) -> list[float]:
    """pose.position.x of every odometry message in the finished chunks of a live bag."""
    from apf_multi.bag.repair import ScanState, iter_recoverable

    if not any(bag.glob("*.mcap")):
        return []
    return [msgs.deserialize(m.data, msgs.ODOMETRY).pose.pose.position.x
            for c, m in iter_recoverable(next(bag.glob("*.mcap")), ScanState())
            if c.topic == topic]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_closes_the_bag(ros, procs, scenario: Path, tmp_path: Path, sig) -> None:
    from mcap.reader import SeekingReader
    from nav_msgs.msg import Odometry

    bag = tmp_path / "bag"
    rec = start_recorder(procs, scenario, bag)
    # depth 200: the 100 below go out in a burst to another process, and a keep-last-10
    # writer drops the oldest of them, acknowledged or not, if the recorder is slow to ack
    pub = ros.node("publisher").create_publisher(Odometry, "/r1/odom", reliable(200))
    assert ros.wait(lambda: pub.get_subscription_count() >= 1, 30.0), rec.report()
    probe = Odometry()
    probe.pose.pose.position.x = -1.0

    def probed() -> bool:  # a probe on disk: the recorder's side has matched as well
        pub.publish(probe)
        return bool(live_odom_x(bag, "/r1/odom"))

    wait_for(probed, 15.0, "a probe message on disk", rec)
    n = 100
    for k in range(n):
        msg = Odometry()
        msg.pose.pose.position.x = float(k)
        pub.publish(msg)
    # delivered = on disk in a finished chunk (the recorder flushes every 0.5 s)
    wait_for(lambda: sum(x >= 0 for x in live_odom_x(bag, "/r1/odom")) == n, 15.0,
             "the messages", rec)
    os.killpg(rec.popen.pid, sig)
    assert rec.wait(20.0) == 0, rec.report()
    assert "bag closed:" in rec.stderr + rec.stdout
    with next(bag.glob("*.mcap")).open("rb") as fh:
        summary = SeekingReader(fh).get_summary()  # a complete file: footer + summary
    assert summary is not None
    counts = bag_counts(bag)
    assert summary.statistics.message_count == counts["/r1/odom"]
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in reader.messages()]
    assert [x for x in xs if x >= 0] == [float(k) for k in range(n)]
    assert not repair_bag(bag).repaired


PUBLISHER = r"""
import json, os, sys, time
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

# Ctrl-C ends the loop below with KeyboardInterrupt; rclpy's own handler would shut the
# context down under a publish() instead ("publisher's context is invalid", exit 1)
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("rates")
# (topic, class, Hz): 2 robots' odometry and commands at 50 Hz, /clock at 100 Hz
plan = [("/r1/odom", Odometry, 50), ("/r2/odom", Odometry, 50), ("/r1/cmd_vel", Twist, 50),
        ("/r2/cmd_vel", Twist, 50), ("/clock", Clock, 100)]
pubs = [(t, node.create_publisher(cls, t, 10), cls, hz) for t, cls, hz in plan]
deadline = time.monotonic() + 30
while any(p.get_subscription_count() < 1 for _, p, _, _ in pubs):
    if time.monotonic() > deadline:
        sys.exit("recorder never subscribed")
    time.sleep(0.02)
# warm-up: marked messages on every topic until the test has seen each on disk (so the
# recorder's side has matched every publisher) and creates the go file
warm = {Odometry: Odometry(), Twist: Twist(), Clock: Clock()}
warm[Odometry].pose.pose.position.x = -1.0
warm[Twist].linear.x = -1.0
warm[Clock].clock.sec = 1
while not os.path.exists(sys.argv[2]):
    for _, pub, cls, _ in pubs:
        pub.publish(warm[cls])
    time.sleep(0.05)
print("publishing", flush=True)
log = {t: [] for t, *_ in plan}  # publish wall time of seq k at index k
# each message's line goes out before it is published ("TOPIC K NS"): the log is complete
# even if this process must be killed (a writer may block on a SIGKILLed peer's port)
out = open(sys.argv[1], "w", buffering=1)
start = time.monotonic()
tick = 0
try:
    while rclpy.ok():
        target = start + tick / 100
        now = time.monotonic()
        if target > now:
            time.sleep(target - now)
        for topic, pub, cls, hz in pubs:
            if tick % (100 // hz):
                continue
            k = len(log[topic])
            msg = cls()
            if cls is Odometry:
                msg.pose.pose.position.x = float(k)
            elif cls is Twist:
                msg.linear.x = float(k)
            else:
                msg.clock.nanosec = k
            log[topic].append(time.time_ns())
            out.write(f"{topic} {k} {log[topic][-1]}\n")
            pub.publish(msg)
        tick += 1
except KeyboardInterrupt:
    pass
out.close()
print("done", flush=True)
"""


def published_log(path: Path) -> dict[str, list[int]]:
    """The publisher's log: per topic, the wall time (ns) at which seq k was published."""
    log: dict[str, list[int]] = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) != 3:  # a line cut by a kill
            continue
        topic, k, t = parts[0], int(parts[1]), int(parts[2])
        assert k == len(log.setdefault(topic, [])), (topic, k)
        log[topic].append(t)
    return log


def seq_of(msgtype: str, msg) -> int:
    if msgtype == msgs.ODOMETRY:
        return int(msg.pose.pose.position.x)
    if msgtype == msgs.TWIST:
        return int(msg.linear.x)
    return -1 if msg.clock.sec == 1 else int(msg.clock.nanosec)


def test_sigkill_then_repair_recovers_99_percent(procs, scenario: Path,
                                                  tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    log_file = tmp_path / "published.txt"
    rec = start_recorder(procs, scenario, bag)
    go = tmp_path / "go"
    pub = procs([sys.executable, "-c", PUBLISHER, str(log_file), str(go)], env=child_env(),
                name="publisher")
    wait_for(lambda: len(on_disk(bag)) == 5, 30.0, "warm-up messages on every topic",
             rec)
    go.touch()
    wait_for(lambda: "publishing" in pub.stdout, 30.0, "the publisher", pub)
    warm = sum(on_disk(bag).values())
    # kill once ~3 s are on disk (300 msg/s): an event, not a fixed sleep ...
    wait_for(lambda: sum(on_disk(bag).values()) >= warm + 900, 30.0, "3 s on disk", rec)
    # ... which happens just after a flush: 3 flush periods later (the recorder's default,
    # 0.5 s) the last one is at most a period old, unless the recorder flushes too rarely
    time.sleep(3 * 0.5)
    kill_ns = time.time_ns()
    os.kill(rec.popen.pid, signal.SIGKILL)
    assert rec.wait(10.0) == -signal.SIGKILL
    os.killpg(pub.popen.pid, signal.SIGINT)
    if pub.wait(20.0) is None:
        # not what is tested (the recorder's bag is): a Fast DDS writer may block for a while
        # on the SIGKILLed reader's shared-memory port (README, "SIGKILLed peers"); its log
        # is written line by line before each publish, so nothing of it is lost
        os.killpg(pub.popen.pid, signal.SIGKILL)
        print("\nthe publisher did not end within 20 s of Ctrl-C: killed (its log is whole)")
    else:
        assert pub.popen.returncode == 0, pub.report()
    published = published_log(log_file)

    with pytest.raises(Exception), AnyReader([bag]) as reader:  # noqa: B017 - killed: no summary
        list(reader.messages())
    report = repair_bag(bag)
    recovered: dict[str, set[int]] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            k = seq_of(conn.msgtype, reader.deserialize(raw, conn.msgtype))
            if k >= 0:  # not a warm-up message
                recovered.setdefault(conn.topic, set()).add(k)
    cutoff = kill_ns - 1_000_000_000
    early = [(topic, k) for topic, times in published.items()
             for k, t in enumerate(times) if t < cutoff]
    got = sum(1 for topic, k in early if k in recovered.get(topic, ()))
    fraction = got / len(early)
    after = sum(1 for times in published.values() for t in times if t >= cutoff)
    print(f"\nrecorder SIGKILLed: repaired bag has {report.messages} messages from "
          f"{report.chunks} chunks; recovered {got}/{len(early)} = {fraction:.2%} of the "
          f"messages published more than 1 s before the kill ({after} published later)")
    assert len(early) > 500
    assert fraction >= 0.99, f"only {fraction:.2%} recovered"
    assert bag_counts(bag) == report.topics
