"""Bag analysis speed: ``apf-multi analyze`` against rosbags deserializing every message.

    python benchmarks/bench_analysis.py [--messages 1000000] [--robots 10]
                                        [--chunking live,1mib] [--keep DIR]

For each chunking it writes a bare ``.mcap`` (zstd chunks, ``mcap``'s writer) of
``--messages`` ``nav_msgs/Odometry`` messages (``--robots`` topics ``/robotK/odom``, one
message per robot per 50 ms step, encoded by the wire layer's numpy encoder; the scenario
in an ``apf_multi`` metadata record):

* ``live``: a chunk every 0.5 s of recorded time, as the recorder writes while recording
  (its ``flush_period``) - 100 messages per chunk at 10 robots;
* ``1mib``: 1 MiB chunks (rosbag2's and rosbags' default).

Then, in one run, per chunking:

* ``apf-multi analyze (process)``: the whole command as a user runs it, in a new process
  (start-up, imports, reading, decoding, summary, JSON out);
* ``rosbags deserialize (process)``: a new process that opens the bag with rosbags'
  ``AnyReader`` and deserializes every message with its typestore, copying out the fields
  the analysis uses (the baseline the issue names);
* ``apf-multi analyze (process, no bytecode cache)``: the command once more with
  ``PYTHONDONTWRITEBYTECODE=1`` (as the development sandbox sets it): installed packages'
  ``.pyc`` are used, but this package's modules, installed editable from a tree without
  ``__pycache__``, are compiled from source at every start;
* in this process: ``read_run`` (fast MCAP path), ``generic path`` (rosbags' iteration +
  this package's numpy decode: what the fast path itself gains), ``rosbags raw`` (iteration
  only, bytes not looked at) and ``rosbags deserialize``.

The processes run as an installed package runs: with Python's bytecode cache (kept in a
temporary folder, ``PYTHONPYCACHEPREFIX``, filled by a warm-up run of each command), for
apf-multi and rosbags alike. It prints a table per chunking and the ratios the issue asks
for (whole processes: >= 8x on ``live`` (aim 10x), >= 20x on ``1mib``), by wall time and
by the processes' CPU seconds (user + system; steadier on a loaded machine). The decoded
values of this package and of rosbags are compared; a mismatch fails the benchmark
(exit 1). Ratios measured on a loaded machine are indicative only.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STEP = 0.05
TARGETS = {"live": 8.0, "1mib": 20.0}
AIM = {"live": 10.0}


def scenario_text(robots: int, steps: int) -> str:
    lines = ["name: bench", f"step: {STEP}", f"duration: {max(steps, 1) * STEP:.2f}",
             "robots:"]
    for k in range(robots):
        master = ", master: true" if k == 0 else ""
        lines.append(f"  - {{name: robot{k}, start: [0, {3 * k}, 0], goal: [50, {3 * k}]"
                     f"{master}}}")
    return "\n".join(lines) + "\n"


def write_bag(path: Path, messages: int, robots: int, chunking: str) -> tuple[int, float]:
    """Write the benchmark bag; return (messages written, seconds)."""
    from mcap.writer import CompressionType, Writer

    from apf_multi.bag.writer import message_definition
    from apf_multi.wire.odometry import encode_batch

    began = time.perf_counter()
    steps = max(1, messages // robots)
    t = np.arange(steps) * STEP
    ns = np.rint(t * 1e9).astype(np.int64)
    msgdef = message_definition("nav_msgs/msg/Odometry")[0].encode()
    flush_every = int(round(0.5 / STEP)) if chunking == "live" else 0
    chunk_size = 1 << 40 if chunking == "live" else 1 << 20
    with path.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD, chunk_size=chunk_size)
        writer.start(profile="ros2", library="apf_multi bench_analysis")
        writer.add_metadata("apf_multi", {"apf_multi.scenario": scenario_text(robots, steps - 1),
                                          "apf_multi.supervisor": "false"})
        schema = writer.register_schema("nav_msgs/msg/Odometry", "ros2msg", msgdef)
        blocks = []
        for k in range(robots):
            x = 0.5 * t
            y = 3.0 * k + np.sin(0.1 * t + k)
            yaw = np.arctan2(0.1 * np.cos(0.1 * t + k), 0.5)
            rows = encode_batch(ns, x, y, yaw, np.full(steps, 0.5), np.gradient(yaw, STEP),
                                "odom", f"robot{k}/base_link")
            channel = writer.register_channel(f"/robot{k}/odom", "cdr", schema)
            blocks.append((channel, rows))
        for step in range(steps):
            stamp = int(ns[step])
            for channel, rows in blocks:
                writer.add_message(channel, stamp, rows[step], stamp)
            if flush_every and (step + 1) % flush_every == 0:
                writer.flush()  # the recorder closes its chunk every flush_period
        writer.finish()
    return steps * robots, time.perf_counter() - began


def rosbags_deserialize(path: Path, topics: set[str]) -> tuple[float, dict[str, np.ndarray]]:
    from rosbags.highlevel import AnyReader

    began = time.perf_counter()
    out: dict[str, list[tuple[float, ...]]] = {t: [] for t in topics}
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        store = reader.typestore
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            p, tw = msg.pose.pose, msg.twist.twist
            out[conn.topic].append((msg.header.stamp.sec * 1_000_000_000
                                    + msg.header.stamp.nanosec, p.position.x, p.position.y,
                                    p.orientation.z, p.orientation.w, tw.linear.x,
                                    tw.angular.z))
    return time.perf_counter() - began, {t: np.array(v) for t, v in out.items()}


def rosbags_raw(path: Path, topics: set[str]) -> float:
    from rosbags.highlevel import AnyReader

    began = time.perf_counter()
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for _ in reader.messages(connections=conns):
            pass
    return time.perf_counter() - began


def ours(path: Path, topics: set[str], generic: bool) -> tuple[float, dict]:
    from apf_multi.bag.decode import read_topics
    from apf_multi.bag.sources import RosbagsSource, identify, open_bag

    began = time.perf_counter()
    source = RosbagsSource(path, identify(path)) if generic else open_bag(path)
    try:
        arrays = read_topics(source, topics)
    finally:
        source.close()
    return time.perf_counter() - began, arrays


def time_read_run(path: Path) -> float:
    from apf_multi.bag.run import read_run

    began = time.perf_counter()
    read_run(path, progress=False)
    return time.perf_counter() - began


CPU: dict[str, float] = {}  # CPU seconds (user + sys) of each process row
CACHED_ENV: dict[str, str] = {}  # bytecode cached (set in main: a temporary prefix)
UNCACHED_ENV: dict[str, str] = {}


def process(name: str, argv: list[str], env: dict[str, str] | None = None) -> float:
    """Wall seconds of a new process running ``argv``; its CPU seconds go to ``CPU``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=env or CACHED_ENV or None)
    wall = time.perf_counter() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU[name] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall


def same(mine: dict, theirs: dict) -> bool:
    for topic, rows in theirs.items():
        a = mine[topic]
        got = np.column_stack([a.stamp_ns, a.position[:, 0], a.position[:, 1],
                               a.orientation[:, 2], a.orientation[:, 3], a.linear[:, 0],
                               a.angular[:, 2]])
        if got.shape != rows.shape or not np.array_equal(got, rows):
            return False
    return True


_EXE = Path(sys.executable).parent / "apf-multi"
CLI = [str(_EXE)] if _EXE.exists() else [sys.executable, "-m", "apf_multi.cli"]


def bench(folder: Path, chunking: str, messages: int, robots: int) -> tuple[dict, bool]:
    path = folder / f"bench_{chunking}.mcap"
    path.unlink(missing_ok=True)
    n, t_write = write_bag(path, messages, robots, chunking)
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        chunks = len(make_reader(fh).get_summary().chunk_indexes)
    print(f"\n== {chunking}: {n} Odometry messages, {robots} robots, {chunks} zstd chunks, "
          f"{path.stat().st_size / 2**20:.0f} MiB, written in {t_write:.1f} s")
    topics = {f"/robot{k}/odom" for k in range(robots)}
    rows = {
        "apf-multi analyze (process)": process(f"analyze {chunking}",
                                               [*CLI, "analyze", str(path), "--json"]),
        "rosbags deserialize (process)": process(f"rosbags {chunking}", [
            sys.executable, __file__, "--baseline", str(path), "--robots", str(robots)]),
        "apf-multi analyze (process, no bytecode cache)": process(
            f"analyze uncached {chunking}", [*CLI, "analyze", str(path), "--json"],
            UNCACHED_ENV),
        "read_run (fast MCAP path)": time_read_run(path),
    }
    t_fast, fast = ours(path, topics, generic=False)
    rows["read_topics (fast MCAP path)"] = t_fast
    t_generic, generic = ours(path, topics, generic=True)
    rows["generic path (rosbags iteration + numpy decode)"] = t_generic
    rows["rosbags raw (no decoding)"] = rosbags_raw(path, topics)
    t_deser, theirs = rosbags_deserialize(path, topics)
    rows["rosbags deserialize"] = t_deser
    ok = same(fast, theirs) and same(generic, theirs)
    base = rows["rosbags deserialize (process)"]
    print(f"{'path':50s} {'seconds':>8s} {'msg/s':>12s} {'vs baseline':>12s}")
    for name, secs in rows.items():
        print(f"{name:50s} {secs:8.2f} {n / secs:12,.0f} {base / secs:11.1f}x")
    path.unlink()
    return rows, ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--robots", type=int, default=10)
    parser.add_argument("--chunking", default="live,1mib", help="live, 1mib or both")
    parser.add_argument("--keep", metavar="DIR", help="write the bags here")
    parser.add_argument("--baseline", metavar="BAG", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.baseline:  # the baseline as a whole process
        rosbags_deserialize(Path(args.baseline), {f"/robot{k}/odom" for k in range(args.robots)})
        return 0
    verdicts = []
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as pycache:
        folder = Path(args.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        CACHED_ENV.update(base, PYTHONPYCACHEPREFIX=pycache)
        UNCACHED_ENV.update({k: v for k, v in base.items() if k != "PYTHONPYCACHEPREFIX"},
                            PYTHONDONTWRITEBYTECODE="1")
        warm = folder / "warmup.mcap"  # imports and caches warm, in this process and in
        write_bag(warm, 100 * args.robots, args.robots, "live")  # the processes' bytecode
        ours(warm, {f"/robot{k}/odom" for k in range(args.robots)}, False)
        process("warm-up", [*CLI, "analyze", str(warm), "--json"])
        process("warm-up", [sys.executable, __file__, "--baseline", str(warm), "--robots",
                            str(args.robots)])
        warm.unlink()
        results = {c: bench(folder, c, args.messages, args.robots)
                   for c in args.chunking.split(",")}
    print()
    for chunking, (rows, ok) in results.items():
        ratio = rows["rosbags deserialize (process)"] / rows["apf-multi analyze (process)"]
        fast_gain = (rows["generic path (rosbags iteration + numpy decode)"]
                     / rows["read_topics (fast MCAP path)"])
        target = TARGETS.get(chunking, 8.0)
        good = ratio >= target and ok
        verdicts.append(good)
        aim = f", aim {AIM[chunking]:.0f}x" if chunking in AIM else ""
        cpu = CPU[f"rosbags {chunking}"] / CPU[f"analyze {chunking}"]
        cold = CPU[f"rosbags {chunking}"] / CPU[f"analyze uncached {chunking}"]
        print(f"{chunking}: apf-multi analyze {ratio:.1f}x faster than rosbags deserializing "
              f"every message, whole processes (target >= {target:.0f}x{aim}; CPU seconds "
              f"{CPU[f'analyze {chunking}']:.2f} against {CPU[f'rosbags {chunking}']:.2f}: "
              f"{cpu:.1f}x, the steadier figure on a loaded machine; without bytecode cache "
              f"{CPU[f'analyze uncached {chunking}']:.2f} s: {cold:.1f}x); fast path "
              f"{fast_gain:.1f}x the generic path; values identical: {ok}  "
              f"[{'PASS' if good else 'FAIL'}]")
    return 0 if all(verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
