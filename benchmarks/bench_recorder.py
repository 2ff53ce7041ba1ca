#!/usr/bin/env python3
"""Does the recorder keep up? A fleet's odometry + cmd_vel at a fixed rate, counted in the bag.

For each fleet size: the ``recorder`` node runs in its own process (``python -m
apf_multi.nodes.recorder`` with a generated scenario of N robots); a second process
publishes ``/NAME/odom`` (nav_msgs/Odometry) and ``/NAME/cmd_vel`` (geometry_msgs/Twist) for
every robot, plus ``/clock``, at ``--rate`` Hz for ``--duration`` s (reliable, depth 10: the
QoS of this package's nodes). Then the recorder gets SIGINT, closes the bag, and the bag's
per-topic counts are compared with what was published. A drop is a published message that
is not in the bag. Prints a table; exits 1 if any message was dropped.

    python benchmarks/bench_recorder.py                  # 50 robots, 20 Hz, 10 s
    python benchmarks/bench_recorder.py --robots 10 50 100 --duration 20

Needs the ROS environment (``source scripts/env.sh``); DDS stays on loopback.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def fleet_scenario(n: int) -> str:
    """A scenario with ``n`` robots on a grid (only the names matter to the recorder)."""
    lines = [f"name: fleet{n}", "step: 0.05", "duration: 60.0", "robots:"]
    side = max(1, int(n ** 0.5 + 0.999))
    for i in range(n):
        x, y = 5.0 * (i % side), 5.0 * (i // side)
        lines.append(f"  - {{name: robot{i + 1}, start: [{x}, {y}, 0.0], "
                     f"goal: [{x + 100.0}, {y}]{', master: true' if i == 0 else ''}}}")
    return "\n".join(lines) + "\n"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if env["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST":
        sys.exit("bench_recorder: ROS_AUTOMATIC_DISCOVERY_RANGE must be LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in paths:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *paths])
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep)
    return env


# ---------------------------------------------------------------------------------------
# the publisher process


def publish(n: int, rate: float, duration: float, match_timeout: float) -> int:
    """Publish the fleet's topics; print one JSON line with what was published."""
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    qos = QoSProfile(depth=10)
    names = [f"robot{i + 1}" for i in range(n)]
    odom_pubs = [node.create_publisher(Odometry, f"/{m}/odom", qos) for m in names]
    cmd_pubs = [node.create_publisher(Twist, f"/{m}/cmd_vel", qos) for m in names]
    clock_pub = node.create_publisher(Clock, "/clock", qos)
    pubs = [*odom_pubs, *cmd_pubs, clock_pub]
    deadline = time.monotonic() + match_timeout
    while any(p.get_subscription_count() < 1 for p in pubs):
        if time.monotonic() > deadline:
            missing = sum(p.get_subscription_count() < 1 for p in pubs)
            print(json.dumps({"error": f"{missing} publishers unmatched"}), flush=True)
            return 1
        time.sleep(0.05)
    odoms = []
    for i, m in enumerate(names):
        msg = Odometry()
        msg.header.frame_id = "odom"
        msg.child_frame_id = f"{m}/base_link"
        msg.pose.pose.position.x = float(i)
        msg.pose.pose.orientation.w = 1.0
        odoms.append(msg)
    cmd = Twist()
    clock = Clock()
    period = 1.0 / rate
    ticks = int(round(duration * rate))
    start = time.monotonic()
    late = 0.0
    for k in range(ticks):
        target = start + k * period
        now = time.monotonic()
        if now < target:
            time.sleep(target - now)
        else:
            late = max(late, now - target)
        t_ns = int(k * period * 1e9)
        sec, nsec = divmod(t_ns, 1_000_000_000)
        clock.clock.sec, clock.clock.nanosec = sec, nsec
        clock_pub.publish(clock)
        for msg, pub in zip(odoms, odom_pubs, strict=True):
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            pub.publish(msg)
        cmd.linear.x = 0.01 * k
        for pub in cmd_pubs:
            pub.publish(cmd)
    elapsed = time.monotonic() - start
    print(json.dumps({"ticks": ticks, "per_topic": ticks, "topics": len(pubs),
                      "published": ticks * len(pubs), "elapsed": elapsed,
                      "max_late": late}), flush=True)
    # stay up briefly so reliable retransmissions can complete before the writer goes away
    time.sleep(1.0)
    node.destroy_node()
    rclpy.shutdown()
    return 0


# ---------------------------------------------------------------------------------------
# the driver


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench(n: int, rate: float, duration: float, work: Path) -> dict:
    from apf_multi.bag.repair import scan_bag

    env = _env()
    scenario = work / f"fleet{n}.yaml"
    scenario.write_text(fleet_scenario(n))
    bag = work / f"fleet{n}_bag"
    rec = subprocess.Popen(
        [sys.executable, "-m", "apf_multi.nodes.recorder", "--ros-args",
         "-p", f"scenario:={scenario}", "-p", f"bag_dir:={bag}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pub = subprocess.run(
            [sys.executable, __file__, "--publish", str(n), "--rate", str(rate),
             "--duration", str(duration)],
            env=env, capture_output=True, text=True, timeout=duration + 120)
        lines = [ln for ln in pub.stdout.splitlines() if ln.startswith("{")]
        if pub.returncode != 0 or not lines:
            raise RuntimeError(f"publisher failed ({pub.returncode}): {pub.stdout}{pub.stderr}")
        published = json.loads(lines[-1])
        expected = published["published"]
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:  # every message in a finished chunk?
            if sum(scan_bag(bag)[0].values()) >= expected:
                break
            time.sleep(0.25)
        cpu = _cpu_seconds(rec.pid)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    if rec.returncode != 0:
        raise RuntimeError(f"recorder exited {rec.returncode}: {rec.stderr.read()}")
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    counts: dict[str, int] = {}
    for cid, count in summary.statistics.channel_message_counts.items():
        counts[summary.channels[cid].topic] = count
    recorded = sum(counts.values())
    per_topic = published["per_topic"]
    short = {t: per_topic - c for t, c in counts.items() if c < per_topic}
    missing_topics = published["topics"] - len(counts)
    return {"robots": n, "rate": rate, "duration": duration,
            "published": expected, "recorded": recorded,
            "dropped": expected - recorded, "topics_short": len(short) + missing_topics,
            "pub_rate": expected / published["elapsed"], "max_late": published["max_late"],
            "recorder_cpu": cpu / (published["elapsed"] + 1.0),
            "bag_mb": sum(f.stat().st_size for f in bag.iterdir()) / 1e6}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[50])
    parser.add_argument("--rate", type=float, default=20.0, help="Hz per topic")
    parser.add_argument("--duration", type=float, default=10.0, help="s of publishing")
    parser.add_argument("--publish", type=int, metavar="N", help=argparse.SUPPRESS)
    parser.add_argument("--match-timeout", type=float, default=60.0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.publish is not None:
        return publish(args.publish, args.rate, args.duration, args.match_timeout)

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        for n in args.robots:
            rows.append(bench(n, args.rate, args.duration, Path(tmp)))
    header = (f"{'robots':>6} {'Hz':>5} {'s':>5} {'published':>10} {'recorded':>10} "
              f"{'dropped':>8} {'msg/s':>8} {'pub late':>9} {'rec CPU':>8} {'bag MB':>7}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['robots']:>6} {r['rate']:>5.0f} {r['duration']:>5.0f} {r['published']:>10} "
              f"{r['recorded']:>10} {r['dropped']:>8} {r['pub_rate']:>8.0f} "
              f"{r['max_late'] * 1e3:>7.1f}ms {r['recorder_cpu'] * 100:>7.0f}% "
              f"{r['bag_mb']:>7.1f}")
    return 1 if any(r["dropped"] for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
