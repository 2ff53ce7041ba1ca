"""Bag analysis speed: this package's reader against deserializing every message with rosbags.

    python benchmarks/bench_analysis.py [--messages 1000000] [--robots 10]
                                        [--compression zstd|none] [--keep DIR]

Writes a bare ``.mcap`` of ``--messages`` ``nav_msgs/Odometry`` messages (``--robots``
topics ``/robotK/odom``, one message per robot per 50 ms step, the scenario in an MCAP
metadata record) with the ``mcap`` writer: one message is serialized with rosbags, the
rest are that template with stamp, pose and twist patched in by numpy, so writing is
fast. Then, in the same run, it times:

* ``apf_multi read_topics``: :func:`apf_multi.bag.reader.read_topics` (every odometry
  field this package uses, decoded from raw CDR with numpy);
* ``apf_multi read_run``: the whole ``read_run`` (trace + scenario), and ``+ summarize``;
* ``rosbags raw``: ``AnyReader.messages`` only, bytes not looked at (a floor for any
  per-message reader);
* ``rosbags deserialize``: ``AnyReader.messages`` + ``typestore.deserialize_cdr`` of every
  message, fields copied out (the baseline the issue names).

and prints a table with messages/s and the speed-up over the baseline (target >= 4x). Both
paths are warmed up first on a small bag (imports, type registration). The decoded arrays
of both paths are compared; a mismatch fails the benchmark (exit 1).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_SPEEDUP = 4.0
STEP = 0.05


def scenario_text(robots: int, steps: int) -> str:
    lines = ["name: bench", f"step: {STEP}", f"duration: {steps * STEP:.2f}", "robots:"]
    for k in range(robots):
        master = ", master: true" if k == 0 else ""
        lines.append(f"  - {{name: robot{k}, start: [0, {3 * k}, 0], goal: [50, {3 * k}]"
                     f"{master}}}")
    return "\n".join(lines) + "\n"


def write_bag(path: Path, messages: int, robots: int, compression: str) -> tuple[int, float]:
    """Write the benchmark bag; return (messages written, seconds)."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    began = time.perf_counter()
    store = get_typestore(Stores.ROS2_JAZZY)
    steps = messages // robots
    t = np.arange(steps) * STEP
    ns = np.rint(t * 1e9).astype(np.int64)
    comp = CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE
    msgdef = store.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)[0].encode()
    with path.open("wb") as fh:
        writer = Writer(fh, compression=comp)
        writer.start(profile="ros2", library="apf_multi bench_analysis")
        schema = writer.register_schema("nav_msgs/msg/Odometry", "ros2msg", msgdef)
        blocks = []
        for k in range(robots):
            template = _template(store, f"robot{k}/base_link")
            rows = np.repeat(template[None, :], steps, axis=0)
            x = 0.5 * t
            y = 3.0 * k + np.sin(0.1 * t + k)
            yaw = np.arctan2(0.1 * np.cos(0.1 * t + k), 0.5)
            _patch(rows, template, ns, x, y, yaw, np.full(steps, 0.5), np.gradient(yaw, STEP))
            channel = writer.register_channel(f"/robot{k}/odom", "cdr", schema)
            blocks.append((channel, rows))
        for step in range(steps):
            for channel, rows in blocks:
                writer.add_message(channel, int(ns[step]), rows[step].tobytes(), int(ns[step]))
        writer.add_metadata("apf_multi", {"apf_multi.scenario": scenario_text(robots, steps - 1),
                                          "apf_multi.supervisor": "false"})
        writer.finish()
    return steps * robots, time.perf_counter() - began


_POSE_AT: dict[int, int] = {}


def _template(store, child: str) -> np.ndarray:
    """One serialized Odometry (stamp, pose and twist zero) to copy and patch."""
    types = store.types
    vector3, point = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Point"]
    zero = vector3(x=0.0, y=0.0, z=0.0)
    msg = types["nav_msgs/msg/Odometry"](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="odom"),
        child_frame_id=child,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=point(x=0.0, y=0.0, z=0.0),
                orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36)),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
            covariance=np.zeros(36)))
    raw = np.frombuffer(bytes(store.serialize_cdr(msg, "nav_msgs/msg/Odometry")), np.uint8)
    # where the pose starts: after both strings, 8-aligned relative to the CDR body
    len1 = 5  # "odom\0"
    rel2 = (12 + len1 + 3) & ~3
    len2 = len(child) + 1
    _POSE_AT[len(raw)] = 4 + ((rel2 + 4 + len2 + 7) & ~7)
    return raw.copy()


def _patch(rows: np.ndarray, template: np.ndarray, ns: np.ndarray, x, y, yaw, v, w) -> None:
    p = _POSE_AT[len(template)]
    rows[:, 4:8] = (ns // 1_000_000_000).astype("<i4").view(np.uint8).reshape(-1, 4)
    rows[:, 8:12] = (ns % 1_000_000_000).astype("<u4").view(np.uint8).reshape(-1, 4)
    pose = np.column_stack([x, y, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x),
                            np.sin(yaw / 2), np.cos(yaw / 2)]).astype("<f8")
    rows[:, p:p + 56] = pose.view(np.uint8).reshape(len(x), 56)
    twist = np.column_stack([v, np.zeros_like(v), np.zeros_like(v), np.zeros_like(v),
                             np.zeros_like(v), w]).astype("<f8")
    rows[:, p + 344:p + 392] = twist.view(np.uint8).reshape(len(x), 48)


def time_ours(path: Path, topics: set[str]) -> tuple[float, dict]:
    from apf_multi.bag.reader import BagSource, read_topics

    began = time.perf_counter()
    with BagSource(path) as source:
        arrays = read_topics(source, topics)
    return time.perf_counter() - began, arrays


def time_rosbags(path: Path, topics: set[str], deserialize: bool) -> tuple[float, dict]:
    from rosbags.highlevel import AnyReader

    began = time.perf_counter()
    out: dict[str, list] = {t: [] for t in topics}
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        store = reader.typestore
        for conn, _, raw in reader.messages(connections=conns):
            if not deserialize:
                continue
            msg = store.deserialize_cdr(raw, conn.msgtype)
            p, tw = msg.pose.pose, msg.twist.twist
            out[conn.topic].append((msg.header.stamp.sec * 1_000_000_000
                                    + msg.header.stamp.nanosec, p.position.x, p.position.y,
                                    p.orientation.z, p.orientation.w, tw.linear.x, tw.angular.z))
    return time.perf_counter() - began, {t: np.array(v) for t, v in out.items()}


def time_read_run(path: Path) -> tuple[float, float]:
    from apf_multi.bag.reader import read_run
    from apf_multi.core.metrics import summarize

    began = time.perf_counter()
    run = read_run(path, progress=False)
    read = time.perf_counter() - began
    summarize(run.trace, run.scenario, run.supervisor, 0.0, goals=run.goals, boosts=run.boosts)
    return read, time.perf_counter() - began


def same(ours: dict, theirs: dict) -> bool:
    for topic, rows in theirs.items():
        a = ours[topic]
        mine = np.column_stack([a.stamp_ns, a.position[:, 0], a.position[:, 1],
                                a.orientation[:, 2], a.orientation[:, 3], a.linear[:, 0],
                                a.angular[:, 2]])
        if mine.shape != rows.shape or not np.array_equal(mine, rows):
            return False
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--robots", type=int, default=10)
    parser.add_argument("--compression", choices=("zstd", "none"), default="zstd")
    parser.add_argument("--keep", metavar="DIR", help="write the bag here and keep it")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "bench_odometry.mcap"
        path.unlink(missing_ok=True)
        n, t_write = write_bag(path, args.messages, args.robots, args.compression)
        size = path.stat().st_size / 2**20
        print(f"wrote {n} Odometry messages ({args.robots} robots, {args.compression}, "
              f"{size:.0f} MiB) in {t_write:.1f} s: {path}")
        topics = {f"/robot{k}/odom" for k in range(args.robots)}
        # warm up both paths (imports, type registration) on a small bag: time steady state
        small = folder / "warmup.mcap"
        small.unlink(missing_ok=True)
        write_bag(small, 100 * args.robots, args.robots, args.compression)
        time_ours(small, topics), time_read_run(small), time_rosbags(small, topics, True)
        small.unlink()
        t_ours, ours = time_ours(path, topics)
        t_read, t_summary = time_read_run(path)
        t_raw, _ = time_rosbags(path, topics, deserialize=False)
        t_deser, theirs = time_rosbags(path, topics, deserialize=True)
        ok = same(ours, theirs)

    rows = [
        ("apf_multi read_topics", t_ours),
        ("apf_multi read_run", t_read),
        ("apf_multi read_run + summarize", t_summary),
        ("rosbags raw (no decoding)", t_raw),
        ("rosbags deserialize (baseline)", t_deser),
    ]
    print(f"\n{'path':34s} {'seconds':>9s} {'msg/s':>12s} {'vs baseline':>12s}")
    for name, secs in rows:
        print(f"{name:34s} {secs:9.2f} {n / secs:12,.0f} {t_deser / secs:11.1f}x")
    speedup = t_deser / t_read
    verdict = "PASS" if speedup >= TARGET_SPEEDUP and ok else "FAIL"
    print(f"\nread_run speed-up over rosbags deserialization: {speedup:.1f}x "
          f"(target >= {TARGET_SPEEDUP:.0f}x); decoded values identical: {ok}  [{verdict}]")
    return 0 if verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
