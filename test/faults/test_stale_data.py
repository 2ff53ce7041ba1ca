"""Stale and disordered data: odometry that stops, arrives out of order (late), carries a
stamp from the future; /clock jumping backwards (a restarted simulation)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from faults_util import LogWatch
from nodes_util import odometry, reliable

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]

S = 1_000_000_000


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def _planner(ros, ns: str, **extra):
    from apf_multi.nodes.planner import PlannerNode

    params = {"goal_x": 10.0, "goal_y": 0.0, "wait_for_obstacles": False,
              "control_rate": 50.0, "odom_timeout": 0.3, **extra}
    return ros.add(PlannerNode(namespace=ns, context=ros.context, parameter_overrides=[
        _p(k, v) for k, v in params.items()]))


def _io(ros, ns: str):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    test = ros.node(f"{ns.strip('/')}_test")
    pub = test.create_publisher(Odometry, f"{ns}/odom", reliable(100))
    cmds: list[tuple[float, float, float]] = []
    test.create_subscription(Twist, f"{ns}/cmd_vel", lambda m: cmds.append(
        (time.monotonic(), m.linear.x, m.angular.z)), reliable(1000))
    assert ros.wait(lambda: pub.get_subscription_count() > 0, 10)
    return test, pub, cmds


def test_odometry_that_stops_gives_zero_once_said(ros, faults) -> None:
    """Odometry stops: within odom_timeout the command is zero (published, not silence),
    said once, and it comes back when odometry does. (The one DDS test of this rule.)"""
    # 1 s, not 0.3 s: the 20 samples below must all be fresh when the next comes, and on a
    # loaded machine this process can be off the CPU for 0.3 s between two of them (a stale
    # phase said during the feed would be a second warning)
    timeout = 1.0
    pl = _planner(ros, "/sd1", odom_timeout=timeout)
    test, pub, cmds = _io(ros, "/sd1")
    logs = LogWatch(test, {pl.get_logger().name})
    for k in range(20):
        pub.publish(odometry(0.1 * k, 0.0, 0.0, k * S // 20))
        ros.spin_for(0.02)
    assert ros.wait(lambda: cmds and cmds[-1][1] > 0.1, 5)
    t_stop = time.monotonic()
    faults.inject()

    def late() -> list[tuple[float, float]]:
        return [(v, w) for t, v, w in cmds if t > t_stop + timeout + 0.1]

    # 20 commands past the timeout (0.4 s of the 50 Hz control rate), however long that takes
    assert ros.wait(lambda: len(late()) >= 20, 10), \
        f"stopped publishing instead of publishing zero: {len(late())}"
    assert all(v == 0.0 and w == 0.0 for v, w in late()), late()[:5]
    assert len([m for _, _, m in logs.lines if "stale" in m]) == 1, logs.lines
    pub.publish(odometry(2.0, 0.0, 0.0, 2 * S))
    assert ros.wait(lambda: cmds[-1][1] > 0.1, 5), "did not resume"
    faults.survive()


def test_out_of_order_odometry_is_dropped(ros, faults) -> None:
    """A late sample (older stamp than the last one used) must not move the robot back."""
    pl = _planner(ros, "/sd2")
    test, pub, cmds = _io(ros, "/sd2")
    pub.publish(odometry(1.0, 0.0, 0.0, 10 * S))
    pub.publish(odometry(1.1, 0.0, 0.0, 10 * S + S // 10))
    assert ros.wait(lambda: pl.pose[pl.me, 0] == pytest.approx(1.1), 5)
    pub.publish(odometry(-5.0, 3.0, 1.0, 10 * S + S // 20))  # late: arrives after 10.1 s
    faults.inject()
    assert ros.wait(lambda: pl.rejected["odom"] >= 1, 5)
    assert pl.pose[pl.me, 0] == pytest.approx(1.1) and pl.own_stamp == 10 * S + S // 10
    faults.survive()


def test_future_stamp_does_not_lock_out_real_odometry(ros, faults) -> None:
    """One odometry stamped far in the future: later, correctly stamped odometry is still
    used (the planner treats the step back as a time reset, said once), not refused as old."""
    pl = _planner(ros, "/sd3")
    test, pub, cmds = _io(ros, "/sd3")
    pub.publish(odometry(1.0, 0.0, 0.0, 10 * S))
    assert ros.wait(lambda: pl.own_stamp == 10 * S, 5)
    pub.publish(odometry(1.0, 0.0, 0.0, 10**6 * S))
    faults.inject()
    assert ros.wait(lambda: pl.own_stamp == 10**6 * S, 5)
    for k in range(1, 6):
        pub.publish(odometry(1.0 + 0.1 * k, 0.0, 0.0, 10 * S + k * S // 20))
    assert ros.wait(lambda: pl.pose[pl.me, 0] == pytest.approx(1.5), 5), pl.pose
    assert pl.rejected["odom time"] == 1
    assert ros.wait(lambda: cmds and cmds[-1][1] > 0.1, 5)
    faults.survive()


def test_clock_jumping_back_resets_instead_of_using_a_negative_age(ros, faults) -> None:
    """use_sim_time, /clock at 100 s, then back to 10 s (a restarted simulation) with no
    odometry yet: the planner must not keep commanding from the old pose (an age of -90 s
    is not 'fresh'); once odometry of the new run comes it drives again."""
    from rosgraph_msgs.msg import Clock

    pl = _planner(ros, "/sd4", use_sim_time=True)
    test, pub, cmds = _io(ros, "/sd4")
    clock = test.create_publisher(Clock, "/clock", reliable())
    assert ros.wait(lambda: clock.get_subscription_count() > 0, 10)

    def tick(t_ns: int, with_odom: bool = True) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, S)
        clock.publish(msg)
        if with_odom:
            pub.publish(odometry(1.0, 0.0, 0.0, t_ns))
        ros.spin_for(0.02)

    for k in range(40):
        tick(100 * S + k * S // 20)
    assert ros.wait(lambda: cmds and cmds[-1][1] > 0.1, 5)
    n0 = len(cmds)
    for k in range(40):  # the clock restarts; odometry not yet
        tick(10 * S + k * S // 20, with_odom=False)
    faults.inject()
    after = [v for _, v, _ in cmds[n0 + 3:]]
    assert after and all(v == 0.0 for v in after), f"drove on a stale pose: {after[:5]}"
    for k in range(40, 50):
        tick(10 * S + k * S // 20)
    assert ros.wait(lambda: cmds[-1][1] > 0.1, 5), "did not resume after the restart"
    assert pl.rejected["odom time"] == 1
    faults.survive()


def test_supervisor_counts_a_rewind_and_a_late_sample_of_its_odometry_topic(ros, faults) -> None:
    """The wiring of the supervisor's odometry input (the decisions themselves are
    SupervisorLogic's unit tests, test/fleet/test_supervisor_logic.py): stamps from 50 s,
    then from 1 s (a restarted simulation) reach the logic over DDS, which restarts its stuck
    detector (stuck `window` s after the restart, not after t passes 50 s again); the node
    counts the rewind under ``TOPIC time`` and a late sample of the same run under ``TOPIC``."""
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.supervisor import SupervisorNode

    sup = ros.add(SupervisorNode(context=ros.context, parameter_overrides=[
        _p("master", "sdm"), _p("goal_x", 30.0), _p("goal_y", 0.0), _p("stuck_window", 5.0)]))
    test = ros.node("sdm_test")
    pub = test.create_publisher(Odometry, "/sdm/odom", reliable(100))
    assert ros.wait(lambda: pub.get_subscription_count() > 0, 10)
    topic = f"/{sup.master}/odom"

    def feed(times) -> None:
        for t in times:
            pub.publish(odometry(0.0, 0.0, 0.0, int(round(t * S)), v=0.0))
            ros.spin_for(0.005)

    feed(np.arange(50.0, 52.0, 0.1))
    assert ros.wait(lambda: sup.logic.stream.count == 20, 5), sup.logic.stream
    assert not sup.stuck[sup.mi]
    faults.inject()
    feed(np.arange(1.0, 7.05, 0.1))
    assert ros.wait(lambda: sup.logic.stream.count == 20 + 61, 5), sup.logic.stream
    assert sup.stuck[sup.mi], "stuck detector computed with the old (later) start time"
    assert sup.rejected[f"{topic} time"] == 1
    feed([6.95])  # a late sample within the same run is dropped, not a reset
    assert ros.wait(lambda: sup.rejected[topic] == 1, 5), sup.rejected
    assert sup.rejected[f"{topic} time"] == 1
    faults.survive()
