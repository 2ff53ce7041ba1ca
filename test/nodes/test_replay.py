"""``replay``: a bag published back onto the graph, byte for byte, at its rate, with /clock.

The bags are written here with ``rosbags`` (MCAP storage); the replay runs as a child
process (``python -m apf_multi.nodes.replay``) and this test listens with raw
subscriptions, so what arrives is compared with the recorded bytes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

STEP = 0.05
ODOM = ("/robot1/odom", "/robot2/odom")


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def make(store: Any, msgtype: str, values: dict | None = None) -> Any:
    """A rosbags message with every field defaulted, ``values`` (nested dicts) filled in."""
    values = values or {}
    kwargs = {}
    for name, (kind, spec) in store.fielddefs[msgtype][1]:
        kind = int(kind)
        v = values.get(name)
        if kind == 2:
            kwargs[name] = make(store, spec, v)
        elif kind == 1:
            base = spec[0]
            kwargs[name] = v if v is not None else ("" if base == "string" else
                                                    False if base == "bool" else
                                                    0.0 if base.startswith("float") else 0)
        elif kind == 3:
            kwargs[name] = np.asarray(v if v is not None else np.zeros(spec[1]), dtype=float)
        else:  # sequence
            (sub_kind, sub), _ = spec
            if int(sub_kind) == 2:
                kwargs[name] = [make(store, sub, e) for e in (v or [])]
            else:
                kwargs[name] = np.asarray(v or [], dtype=np.uint8 if sub[0] in (
                    "uint8", "byte", "char") else float)
    return store.types[msgtype](**kwargs)


def write_bag(path: Path, steps: int, with_clock: bool = True) -> dict[str, list]:
    """Odometry of two robots every 50 ms, /clock, and /obstacles (offered transient-local)
    at t = 0. Returns, per topic, the recorded ``(log time ns, raw bytes)`` in order."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store()
    never = QosTime(sec=0, nsec=0)
    latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                  QosDurability.TRANSIENT_LOCAL, never, never, QosLiveliness.AUTOMATIC, never,
                  False)
    types = {"/obstacles": "visualization_msgs/msg/MarkerArray",
             "/robot1/odom": "nav_msgs/msg/Odometry", "/robot2/odom": "nav_msgs/msg/Odometry"}
    if with_clock:
        types["/clock"] = "rosgraph_msgs/msg/Clock"
    recorded: dict[str, list] = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {topic: writer.add_connection(
            topic, msgtype, typestore=store,
            offered_qos_profiles=[latched] if topic == "/obstacles" else [])
            for topic, msgtype in types.items()}

        def put(topic: str, log: int, values: dict) -> None:
            raw = bytes(store.serialize_cdr(make(store, types[topic], values), types[topic]))
            writer.write(conns[topic], log, raw)
            recorded.setdefault(topic, []).append((log, raw))

        put("/obstacles", 0, {"markers": [{
            "header": {"frame_id": "odom"}, "ns": "circles", "type": 3,
            "pose": {"position": {"x": 5.0, "y": 3.0}, "orientation": {"w": 1.0}},
            "scale": {"x": 2.0, "y": 2.0, "z": 1.0}}]})
        for k in range(steps):
            ns = int(round(k * STEP * 1e9))
            stamp = {"sec": ns // 10**9, "nanosec": ns % 10**9}
            if with_clock:
                put("/clock", ns, {"clock": stamp})
            for i, topic in enumerate(ODOM):
                put(topic, ns, {
                    "header": {"stamp": stamp, "frame_id": "odom"},
                    "child_frame_id": f"robot{i + 1}/base_link",
                    "pose": {"pose": {"position": {"x": 0.1 * k, "y": float(i)},
                                      "orientation": {"w": 1.0}}},
                    "twist": {"twist": {"linear": {"x": 2.0}}}})
    return recorded


def same_payload(received: bytes, recorded: bytes) -> bool:
    """The recorded bytes, as DDS delivers them: padded with zeros to a multiple of 4."""
    pad = received[len(recorded):]
    return received[:len(recorded)] == recorded and len(pad) < 4 and not any(pad)


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in paths:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *paths])
    return env


def start_replay(bag: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "apf_multi.nodes.replay", str(bag), *args],
                            env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


class Listener:
    """Raw subscriptions in this process, spun by a background thread."""

    def __init__(self, topics: dict[str, Any]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node("replay_listener", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got: dict[str, list[tuple[float, bytes]]] = {t: [] for t in topics}
        self.lock = threading.Lock()
        self.matched: dict[str, int] = {}  # key -> publishers matched (this reader's side)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls in topics.items():
            self.subscribe(topic, cls, qos)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def subscribe(self, topic: str, cls: Any, qos: Any, key: str | None = None) -> None:
        """A raw subscription; what it receives is ``got[key]`` (``key`` default: topic)."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        key = key or topic
        self.got.setdefault(key, [])

        def on_message(data: bytes, key: str = key) -> None:
            with self.lock:
                self.got[key].append((time.monotonic(), bytes(data)))

        def on_matched(info, key: str = key) -> None:
            with self.lock:
                self.matched[key] = info.current_count

        self.node.create_subscription(cls, topic, on_message, qos, raw=True,
                                      event_callbacks=SubscriptionEventCallbacks(
                                          matched=on_matched))

    def readers_matched(self, keys) -> bool:
        """Each of these readers has matched a publisher on its own side of the connection.
        A publisher's subscription count is only the other side: in Fast DDS a volatile
        reader drops the samples that come before it has matched the writer, so a replay
        that starts when it sees a subscriber can lose its first message."""
        with self.lock:
            return all(self.matched.get(k, 0) >= 1 for k in keys)

    def _spin(self) -> None:
        while self.running:
            self.executor.spin_once(timeout_sec=0.02)

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.got[topic])

    def wait(self, condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        done = threading.Event()
        while not condition():
            if time.monotonic() > deadline:
                return bool(condition())
            done.wait(0.02)
        return True

    def close(self) -> None:
        import rclpy

        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=self.context)


GATE = "/obstacles"  # latched: a reader that joins late gets it anyway, so it can be the gate


def wait_for_all(counted) -> list[str]:
    """``--wait-for`` each counted topic and the gate."""
    return [arg for topic in (*counted, GATE) for arg in ("--wait-for", topic)]


def open_gate(listener: Listener, counted, latched, cls) -> None:
    """Subscribe the gate once every counted reader has matched the replay's writers on its
    own side: the replay (``--wait-for`` all of them and the gate) plays only when it sees
    the gate's subscriber, i.e. when both sides of every counted topic have matched, so an
    exact count cannot miss a first message to discovery."""
    assert listener.wait(lambda: listener.readers_matched(counted), 30), listener.matched
    listener.subscribe(GATE, cls, latched, key="gate")


@pytest.fixture
def listener_factory():
    made: list[Listener] = []

    def make_listener(topics: dict[str, Any]) -> Listener:
        made.append(Listener(topics))
        return made[-1]

    yield make_listener
    for item in made:
        item.close()


@pytest.fixture
def children():
    started: list[subprocess.Popen] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def test_replay_publishes_the_recorded_bytes_at_the_recorded_rate(tmp_path, listener_factory,
                                                                  children):
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    steps = 60  # 2.95 s of recording
    recorded = write_bag(tmp_path / "bag", steps)
    counted = (ODOM[0], ODOM[1], "/clock")
    listener = listener_factory({ODOM[0]: Odometry, ODOM[1]: Odometry, "/clock": Clock})
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    proc = start_replay(tmp_path / "bag", "--rate", "1.0", *wait_for_all(counted))
    children.append(proc)
    open_gate(listener, counted, latched, MarkerArray)
    assert listener.wait(lambda: listener.count(ODOM[0]) >= 1, 30), "no odometry replayed"
    # a late joiner still gets the obstacles: they are re-published transient-local
    listener.subscribe("/obstacles", MarkerArray, latched)
    assert listener.wait(lambda: listener.count("/obstacles") == 1, 20), "no latched obstacles"
    assert listener.wait(lambda: all(listener.count(t) == steps for t in ODOM + ("/clock",)),
                         30), {t: listener.count(t) for t in listener.got}
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    for topic in ODOM + ("/clock", "/obstacles"):
        got = [raw for _, raw in listener.got[topic]]
        want = [raw for _, raw in recorded[topic]]
        assert [same_payload(a, b) for a, b in zip(got, want, strict=True)] == [True] * len(want)
    # paced like the recording: 59 intervals of 50 ms
    arrival = [when for when, _ in listener.got[ODOM[0]]]
    span = arrival[-1] - arrival[0]
    assert 0.8 * (steps - 1) * STEP <= span <= 2.0 * (steps - 1) * STEP


def test_rate_scales_playback(tmp_path, listener_factory, children):
    from nav_msgs.msg import Odometry

    steps = 60
    write_bag(tmp_path / "bag", steps)
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    listener = listener_factory({ODOM[0]: Odometry, ODOM[1]: Odometry})
    began = time.monotonic()
    proc = start_replay(tmp_path / "bag", "--rate", "4", *wait_for_all(ODOM), "--quiet")
    children.append(proc)
    open_gate(listener, ODOM, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL),
              MarkerArray)
    assert listener.wait(lambda: listener.count(ODOM[1]) == steps, 30)
    proc.communicate(timeout=30)
    assert proc.returncode == 0
    arrival = [when for when, _ in listener.got[ODOM[0]]]
    span = arrival[-1] - arrival[0]
    assert span <= 0.7 * (steps - 1) * STEP  # 4x: about 0.74 s instead of 2.95 s
    assert span >= 0.8 * (steps - 1) * STEP / 4
    assert time.monotonic() - began < 30


def test_synthesized_clock_and_clean_ctrl_c(tmp_path, listener_factory, children):
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    recorded = write_bag(tmp_path / "bag", steps=400, with_clock=False)  # 20 s
    listener = listener_factory({"/clock": Clock})
    proc = start_replay(tmp_path / "bag", "--wait-for", "/clock")
    children.append(proc)
    assert listener.wait(lambda: listener.count("/clock") >= 5, 30)
    proc.send_signal(signal.SIGINT)  # twice, as a terminal under a launcher may deliver it
    time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in err
    clocks = [deserialize_message(raw, Clock).clock for _, raw in listener.got["/clock"]]
    ns = [c.sec * 10**9 + c.nanosec for c in clocks]
    assert ns == sorted(ns) and len(set(ns)) == len(ns)
    times = {log for log, _ in recorded["/robot1/odom"]}
    assert set(ns) <= times | {0}
    assert len(ns) < 400  # interrupted long before the end


def test_bad_bag_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "apf_multi.nodes.replay",
                           str(tmp_path / "missing")], env=child_env(), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith("replay: error:") and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "apf_multi.nodes.replay", str(tmp_path),
                           "--rate", "0"], env=child_env(), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "--rate must be positive" in proc.stderr
