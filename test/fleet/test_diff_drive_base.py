"""The diff_drive_controller stand-in (diff_drive_base.py) does what the controller does:
stale TwistStamped ignored and counted, braking 0.5 s after the last accepted command's
stamp, odometry /NAME/diff_drive_controller/odom in NAME/odom -> NAME/base_link."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from diff_drive_base import NS, Base  # noqa: E402

HERE = Path(__file__).resolve().parent


def test_commands_older_than_the_timeout_are_ignored_and_counted() -> None:
    base = Base(0.5, math.nan, math.nan, math.nan, (0.0, 0.0, 0.0))
    now = 100 * NS
    assert not base.receive(1.0, 0.0, now - NS // 2, now)  # exactly 0.5 s old: ignored
    assert base.stale == 1 and base.stale_after_start == 0  # (before the first accepted)
    assert base.receive(1.0, 0.0, now - NS // 2 + 1, now)
    assert not base.receive(1.0, 0.0, now - 3 * NS, now)
    assert (base.accepted, base.stale, base.stale_after_start) == (1, 2, 1)
    assert base.receive(0.5, 0.0, 0, now) and base.zero_stamp == 1  # zero stamp = now


def test_brakes_when_the_last_command_is_older_than_the_timeout() -> None:
    base = Base(0.5, math.nan, math.nan, math.nan, (0.0, 0.0, 0.0))
    t0 = 10 * NS
    base.receive(1.0, 0.0, t0, t0)
    for k in range(1, 26):  # 0.02 s steps up to 0.5 s: driving
        base.update(t0 + k * NS // 50, 0.02)
    assert base.v == 1.0 and base.x == pytest.approx(0.5)
    base.update(t0 + NS // 2 + NS // 50, 0.02)
    assert base.v == 0.0 and base.x == pytest.approx(0.5)


def test_unicycle_and_limits() -> None:
    base = Base(0.0, 0.5, 1.0, 1.0, (0.0, 0.0, 0.0))  # timeout 0 = disabled
    base.receive(2.0, 3.0, 1, 10 * NS)
    for k in range(200):
        base.update(k, 0.01)
    assert base.v == 0.5 and base.w == 1.0  # limited
    circle = Base(0.0, math.nan, math.nan, math.nan, (0.0, 0.0, 0.0))
    circle.receive(1.0, 1.0, 1, 1)
    for k in range(100):
        circle.update(k, math.pi / 100)  # half a circle of radius 1
    assert circle.x == pytest.approx(0.0, abs=1e-9) and circle.y == pytest.approx(2.0)


@pytest.mark.ros
def test_the_process_speaks_the_controllers_topics_and_frames(ros, procs, tmp_path) -> None:
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    report = tmp_path / "ddb.json"
    base = procs([sys.executable, str(HERE / "diff_drive_base.py"), "--name", "ddb",
                  "--report", str(report)], name="ddb")
    node = ros.node("ddb_test")
    odom: list = []
    node.create_subscription(Odometry, "/ddb/diff_drive_controller/odom", odom.append,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    # reliable, as the planner sends: the counts below are exact only if nothing is dropped
    # (CI under load once lost 5 of 10 best-effort commands between the two processes)
    pub = node.create_publisher(TwistStamped, "/ddb/diff_drive_controller/cmd_vel",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert ros.wait(lambda: odom and pub.get_subscription_count() > 0, 15), base.report()
    assert (odom[-1].header.frame_id, odom[-1].child_frame_id) == ("ddb/odom", "ddb/base_link")
    assert odom[-1].pose.pose.position.x == 0.0

    def command(v: float, age: float) -> float:
        msg = TwistStamped()
        now = node.get_clock().now().nanoseconds
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now - int(age * NS), NS)
        msg.twist.linear.x = v
        pub.publish(msg)
        return now

    fresh = []
    for _ in range(20):  # 20 fresh commands at ~20 Hz (a count, not a time: a slow loop
        fresh.append(command(0.4, 0.0))  # under load sends fewer in 1 s, each still fresh)
        ros.spin_for(0.05)
    assert ros.wait(lambda: odom[-1].twist.twist.linear.x == 0.4, 2)
    for _ in range(10):  # 0.6 s old: ignored; the base brakes 0.5 s after the last good one
        command(1.0, 0.6)
        ros.spin_for(0.05)
    assert ros.wait(lambda: odom[-1].twist.twist.linear.x == 0.0, 5), \
        "did not brake after cmd_vel_timeout"
    x = odom[-1].pose.pose.position.x

    def reported() -> dict:
        try:
            return json.loads(report.read_text())
        except (OSError, ValueError):  # not written yet, or caught mid-write
            return {}

    # 0.4 m/s from when the base took the first fresh command (its report: under load a
    # command can arrive a few tenths of a second after its stamp, CI once measured 0.11 m
    # short of the stamps' span) to 0.5 s after the last one's stamp, however long the loop
    # took (the old fixed bound, x < 0.7 for 1 s + 0.5 s, failed with the base right). The
    # stale ones, applied, would add 1 m/s for 0.5 s (+0.5 m), braking at once -0.2 m; the
    # base integrates over each measured period at 50 Hz (0.008 m a period; a late period
    # more), so a tenth of a metre either way and still far from the stale ones' half
    assert ros.wait(lambda: reported().get("first_accepted_ns"), 5), reported()
    want = 0.4 * ((fresh[-1] - reported()["first_accepted_ns"]) / NS + 0.5)
    assert want - 0.1 < x < want + 0.1, (x, want)

    # The counts are not exact over DDS: the first fresh commands can be lost while the
    # base's side of the link is still matching (the publisher sees the match first: CI
    # lost 4 and 5 of them), and under load a reliable keep-last-10 history can overflow
    # (CI lost one fresh command after the first was taken, and in another run one stale
    # command). What the base must do holds whatever is lost: it takes fresh commands
    # (at least half of the 20), none stamped before the first it took; it refuses every
    # stale one that arrives (at least half of the 10, all after the start), and no
    # odometry ever shows the stale commands' 1.0 m/s. Wait for the stale ones (its
    # report is written every second), then stop it, which writes the last report.
    first = reported()["first_accepted_stamp_ns"]
    delivered = sum(1 for stamp in fresh if stamp >= first)
    ros.wait(lambda: reported().get("stale", 0) >= 10, 5)  # all 10, or what arrived by then
    assert base.interrupt() == 0, base.report()
    counts = json.loads(report.read_text())
    assert 5 <= counts["stale"] <= 10 and counts["stale_after_start"] == counts["stale"], counts
    assert 10 <= counts["accepted"] <= delivered, (counts, delivered)
    assert all(o.twist.twist.linear.x != 1.0 for o in odom), "a stale command was applied"
    assert "Ignoring the received message" in base.stderr
