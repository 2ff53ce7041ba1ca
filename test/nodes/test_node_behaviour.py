"""Behaviours of the simulator, planner and supervisor nodes, in this process over DDS.

Each test builds the nodes it needs in its own rclpy context, drives them from a test node
and waits on conditions with timeouts. Robot names differ per test so that nothing from one
test reaches another.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nodes_util import odometry, reliable, write_scenario

pytestmark = pytest.mark.ros


def _param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def test_watchdog_stops_a_robot_without_commands(ros, tmp_path) -> None:
    """cmd_timeout: once the commands stop, the robot comes to rest (and not before)."""
    from geometry_msgs.msg import Twist, Vector3
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "wd", goal=(50.0, 0.0))
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("real_time_factor", 4.0),
        _param("cmd_timeout", 0.5), _param("exit_when_done", False),
        _param("startup_timeout", 0.0)]))
    test = ros.node("wd_test")
    pub = test.create_publisher(Twist, "/wd/cmd_vel", reliable())
    samples: list[tuple[float, float, float]] = []

    def on_odom(msg) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        samples.append((t, msg.pose.pose.position.x, msg.twist.twist.linear.x))
        if t < 2.0:  # command for the first 2 s of sim time, then go silent
            pub.publish(Twist(linear=Vector3(x=1.0)))

    test.create_subscription(Odometry, "/wd/odom", on_odom, reliable())
    assert ros.wait(lambda: bool(samples) and samples[-1][0] >= 4.5, timeout=20), samples[-3:]
    t, x, v = (np.array(c) for c in zip(*samples, strict=True))
    assert v[(t > 1.0) & (t < 2.0)].min() == pytest.approx(1.0), "never drove"
    # last command sent at t < 2.0; it arrives at the step the simulator has reached then
    # (2.0 here; a step or two later on a loaded machine, when the simulator's timer comes
    # before the command in the queue): the watchdog counts from that arrival
    arrived = float(sim.cmd_time[0])
    assert 1.9 <= arrived <= 2.9, arrived  # (samples go to 4.5: rest from 4.1 at most)
    # stale 0.5 s after it; a_max = 2 m/s^2 brings 1 m/s to 0 in 0.5 s; + 0.2 s (4 steps)
    rest = t >= arrived + 1.2
    assert np.all(v[rest] == 0.0), f"still moving after the watchdog: {v[rest][:5]}"
    assert np.ptp(x[rest]) == 0.0
    assert np.all(v[(t >= 2.0) & (t <= arrived + 0.45)] == pytest.approx(1.0)), \
        "stopped too early"
    assert not sim.finished


# the planner's stale-odometry stop over DDS: test/faults/test_stale_data.py


def test_supervisor_stops_boosting_on_stale_master_odometry(ros) -> None:
    """The supervisor boosts while master odometry is fresh and passes through when stale."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.supervisor import SupervisorNode

    sup = ros.add(SupervisorNode(context=ros.context, parameter_overrides=[
        _param("master", "sv"), _param("robots", ["sv"]), _param("goal_x", 20.0),
        _param("goal_y", 0.0), _param("v_min", 0.5), _param("d_min", 1.0),
        # 1 s: a fresh sample must still be fresh when the command after it is relayed, and
        # on a loaded machine this process can be off the CPU for 0.3 s in between
        _param("odom_timeout", 1.0)]))
    test = ros.node("sv_test")
    odom_pub = test.create_publisher(Odometry, "/sv/odom", reliable())
    nav_pub = test.create_publisher(Twist, "/sv/cmd_vel_nav", reliable())
    out: list[float] = []
    test.create_subscription(Twist, "/sv/cmd_vel", lambda m: out.append(m.linear.x),
                             reliable())
    assert ros.wait(lambda: odom_pub.get_subscription_count() > 0
                    and nav_pub.get_subscription_count() > 0
                    and sup.out_pub is not None
                    and sup.out_pub.get_subscription_count() > 0, timeout=10)

    def send(v: float) -> float:
        count = len(out)
        msg = Twist()
        msg.linear.x = v
        nav_pub.publish(msg)
        assert ros.wait(lambda: len(out) > count, timeout=5)
        return out[-1]

    odom_pub.publish(odometry(0.0, 0.0))
    assert ros.wait(lambda: sup.master_received is not None, timeout=5)
    assert send(0.1) == pytest.approx(0.6), "fresh odometry: boost by v_min"
    ros.spin_for(1.5)  # master odometry is now older than odom_timeout
    assert send(0.1) == 0.1, "stale odometry: pass the planner's command through"
    assert sup.status()["boosting"] == "false"
    odom_pub.publish(odometry(0.0, 0.0))
    assert ros.wait(lambda: not sup.master_stale(), timeout=5)
    assert send(0.1) == pytest.approx(0.6), "boosting again once odometry is back"
    assert sup.status()["boosts"] == "2"


def test_bad_input_never_reaches_the_robot(ros) -> None:
    """NaN / infinite / huge values, wrong frames and empty obstacle lists are dropped."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from visualization_msgs.msg import Marker, MarkerArray

    from apf_multi.core.geometry import Obstacles
    from apf_multi.nodes import conversions as conv
    from apf_multi.nodes.planner import PlannerNode

    planner = ros.add(PlannerNode(namespace="/nan", context=ros.context, parameter_overrides=[
        _param("goal_x", 10.0), _param("goal_y", 0.0), _param("control_rate", 50.0),
        _param("odom_timeout", 5.0)]))
    test = ros.node("nan_test")
    odom_pub = test.create_publisher(Odometry, "/nan/odom", reliable())
    goal_pub = test.create_publisher(conv.make_goal(0, 0, "odom").__class__, "/nan/goal_pose",
                                     reliable())
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    obstacles_pub = test.create_publisher(MarkerArray, "/obstacles", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    cmds: list[tuple[float, float]] = []
    test.create_subscription(Twist, "/nan/cmd_vel",
                             lambda m: cmds.append((m.linear.x, m.angular.z)), reliable(100))
    assert ros.wait(lambda: odom_pub.get_subscription_count() > 0
                    and obstacles_pub.get_subscription_count() > 0
                    and goal_pub.get_subscription_count() > 0, timeout=10)

    wall = Obstacles.build([((5.0, 3.0), 1.0)])
    obstacles_pub.publish(conv.obstacles_to_markers(wall, None, "odom"))
    assert ros.wait(lambda: planner.obstacles is not None, timeout=5)
    odom_pub.publish(odometry(1.0, 0.0))
    assert ros.wait(lambda: any(v > 0 for v, _ in cmds), timeout=5)

    def rejected(topic: str, count: int) -> None:
        assert ros.wait(lambda: planner.rejected[topic] >= count, timeout=5), planner.rejected

    for i, (x, y) in enumerate([(math.nan, 0.0), (math.inf, 0.0), (1e12, 0.0)], start=1):
        odom_pub.publish(odometry(x, y))
        rejected("odom", i)
    bad_twist = odometry(2.0, 0.0)
    bad_twist.twist.twist.angular.z = math.nan
    odom_pub.publish(bad_twist)
    rejected("odom", 4)
    odom_pub.publish(odometry(2.0, 0.0, frame="map"))
    rejected("odom", 5)
    assert np.array_equal(planner.pose[planner.me], [1.0, 0.0, 0.0]), planner.pose

    goal_pub.publish(conv.make_goal(math.nan, 3.0, "odom"))
    goal_pub.publish(conv.make_goal(3.0, 3.0, "map"))
    rejected("goal_pose", 2)
    assert planner.goal.tolist() == [10.0, 0.0]

    nan_markers = conv.obstacles_to_markers(Obstacles.build([((5.0, 3.0), 1.0)]), None, "odom")
    nan_markers.markers[0].pose.position.x = math.nan
    obstacles_pub.publish(nan_markers)  # (one at a time: the topic keeps only the last)
    rejected("obstacles", 1)
    obstacles_pub.publish(MarkerArray())  # empty: rejected, the last valid list stays
    rejected("obstacles", 2)
    assert planner.obstacles is not None and planner.obstacles.n_circles == 1
    assert planner.obstacles.circle_centers.tolist() == [[5.0, 3.0]]

    ros.spin_for(0.2)
    assert cmds and all(math.isfinite(v) and math.isfinite(w) for v, w in cmds)
    # a world without obstacles is one DELETEALL marker: accepted
    clear = MarkerArray(markers=[Marker(action=Marker.DELETEALL)])
    clear.markers[0].header.frame_id = "odom"
    obstacles_pub.publish(clear)
    assert ros.wait(lambda: planner.obstacles is not None and planner.obstacles.count == 0,
                    timeout=5)


def test_simulator_drops_bad_commands(ros, tmp_path) -> None:
    """A NaN command is rejected: the robot keeps its last valid command, odometry finite."""
    from geometry_msgs.msg import Twist, Vector3
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "sn", goal=(50.0, 0.0))
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("real_time_factor", 0.0),
        _param("startup_timeout", 5.0), _param("exit_when_done", False)]))
    test = ros.node("sn_test")
    pub = test.create_publisher(Twist, "/sn/cmd_vel", reliable())
    odoms: list[tuple[float, float, float]] = []

    def on_odom(msg) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        odoms.append((t, msg.pose.pose.position.x, msg.twist.twist.linear.x))
        cmd = Twist()
        cmd.linear.x = 0.5 if t < 1.0 else (math.nan if len(odoms) % 2 else math.inf)
        pub.publish(cmd)
        if t >= 1.0:  # the bad one first, then a valid answer so lockstep goes on
            pub.publish(Twist(linear=Vector3(x=0.5)))

    test.create_subscription(Odometry, "/sn/odom", on_odom, reliable())
    assert ros.wait(lambda: bool(odoms) and odoms[-1][0] >= 2.0, timeout=20)
    assert sim.rejected["sn/cmd_vel"] >= 10
    t, x, v = (np.array(c) for c in zip(*odoms, strict=True))
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(v))
    assert np.all(v[t >= 0.5] == pytest.approx(0.5))


def test_goal_changed_at_run_time(ros, tmp_path) -> None:
    """A goal_pose during the run redirects the robot; the run ends at the new goal."""
    from geometry_msgs.msg import PoseStamped

    from apf_multi.nodes import conversions as conv
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "gc", goal=(8.0, 0.0))
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("real_time_factor", 0.0),
        _param("startup_timeout", 10.0)]))
    planner = ros.add(PlannerNode(namespace="/gc", context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("lockstep", True), _param("use_sim_time", True)]))
    test = ros.node("gc_test")
    goal_pub = test.create_publisher(PoseStamped, "/gc/goal_pose", reliable())
    assert ros.wait(lambda: goal_pub.get_subscription_count() >= 2, timeout=10)
    assert ros.wait(lambda: sim.k >= 20, timeout=20)
    goal_pub.publish(conv.make_goal(0.0, -6.0, "odom"))
    assert ros.wait(lambda: sim.finished, timeout=30), (sim.k, sim.base.pose)
    final = sim.base.pose[0, :2]
    assert np.hypot(*(final - [0.0, -6.0])) <= 0.5 + 1e-9, final
    assert planner.goal.tolist() == [0.0, -6.0]
    summary = sim.summary(False).to_dict()
    assert summary["robots"]["gc"]["reached"]


def test_twist_stamped_lockstep(ros, tmp_path) -> None:
    """cmd_vel_stamped: TwistStamped on cmd_vel, each stamped with the odometry it answers."""
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.conversions import stamp_to_ns
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    path = write_scenario(tmp_path, "ts", goal=(4.0, 2.0))
    stamped = [_param("scenario", str(path)), _param("cmd_vel_stamped", True)]
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=stamped + [
        _param("real_time_factor", 0.0), _param("startup_timeout", 10.0),
        _param("lockstep_timeout", 5.0)]))
    ros.add(PlannerNode(namespace="/ts", context=ros.context, parameter_overrides=stamped + [
        _param("lockstep", True), _param("use_sim_time", True)]))
    test = ros.node("ts_test")
    odom_stamps: list[int] = []
    cmd_stamps: list[int] = []
    test.create_subscription(Odometry, "/ts/odom",
                             lambda m: odom_stamps.append(stamp_to_ns(m.header.stamp)),
                             reliable(1000))
    test.create_subscription(TwistStamped, "/ts/cmd_vel",
                             lambda m: cmd_stamps.append(stamp_to_ns(m.header.stamp)),
                             reliable(1000))
    assert ros.wait(lambda: sim.finished, timeout=30), sim.k
    # the answer to the last sample comes after the simulator has finished: wait for it (a
    # fixed 0.2 s spin was a guess), then compare exactly
    ros.wait(lambda: len(odom_stamps) == sim.k + 1 and len(cmd_stamps) == len(odom_stamps),
             10)
    types = dict(test.get_topic_names_and_types())
    assert types["/ts/cmd_vel"] == ["geometry_msgs/msg/TwistStamped"]
    assert sim.summary(False).to_dict()["robots"]["ts"]["reached"]
    assert sim.lockstep_timeouts == 0
    # samples 0..k, the last one answered too (the planner cannot know it is the last)
    assert len(odom_stamps) == sim.k + 1
    assert cmd_stamps == odom_stamps, "one command per sample, stamped with it"
    assert sim.summary(False).to_dict()["sim_time"] == pytest.approx(sim.k * 0.05)


# -- the planner on a fleet file (issue 9): wiring over DDS; the decisions are unit tests in
# test/fleet/test_planner_logic.py


def _fleet_copy(tmp_path, tag: str):
    """config/fleets/diff_drive.yaml with robots renamed TAG1..TAG3 (no cross-talk)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "config/fleets/diff_drive.yaml").read_text()
    path = tmp_path / f"{tag}.yaml"
    path.write_text(re.sub(r"robot(\d)", tag + r"\1", text), encoding="utf-8")
    return path


def _rosout(node, name: str) -> list[str]:
    """The /rosout messages of logger ``name``, as they come."""
    from rcl_interfaces.msg import Log

    lines: list[str] = []
    node.create_subscription(Log, "/rosout", lambda m: lines.append(m.msg) if m.name == name
                             else None, reliable(1000))
    return lines


def test_fleet_planner_wiring_frames_stamps_and_rate(ros, tmp_path) -> None:
    """`-p fleet:=FILE` only: the diff_drive topics, `NAME/odom` frames accepted, a frame
    not configured refused loudly (and the robot stops), TwistStamped stamped with the
    node's current time, one command per control tick (20 Hz) whether driving or stopped."""
    import time

    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry

    from apf_multi.nodes.planner import PlannerNode

    tag = "fw"
    path = _fleet_copy(tmp_path, tag)
    pl = ros.add(PlannerNode(namespace=f"/{tag}2", context=ros.context,
                             parameter_overrides=[_param("fleet", str(path))]))
    test = ros.node("fw_test")
    logs = _rosout(test, pl.get_logger().name)
    pubs = {i: test.create_publisher(Odometry, f"/{tag}{i}/diff_drive_controller/odom",
                                     reliable()) for i in (1, 2, 3)}
    cmds: list[tuple[float, float, float, float]] = []  # wall, stamp, v, w

    def on_cmd(m) -> None:
        cmds.append((time.time(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                     m.twist.linear.x, m.twist.angular.z))

    test.create_subscription(TwistStamped, f"/{tag}2/diff_drive_controller/cmd_vel", on_cmd,
                             reliable(100))
    assert ros.wait(lambda: all(p.get_subscription_count() for p in pubs.values()), 10)
    frames = {1: f"{tag}1/odom", 2: f"{tag}2/odom", 3: f"{tag}3/odom"}
    topic3 = f"/{tag}3/diff_drive_controller/odom"
    refused_at: list[float] = []  # wall time this thread first saw robot3's odometry refused

    def feed(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            stamp = time.time_ns() - 2 * 10**9  # another machine's clock, 2 s behind
            for i, pub in pubs.items():  # each base at its odom origin
                pub.publish(odometry(0.0, 0.0, 0.0, stamp, frame=frames[i]))
            ros.spin_for(0.05)
            if not refused_at and pl.rejected[topic3] > 0:
                refused_at.append(time.time())

    feed(1.0)
    assert cmds and cmds[-1][2] > 0.05, cmds[-3:]  # robot2 heads -y in map, its goal
    assert abs(cmds[-1][1] - cmds[-1][0]) < 0.5, "TwistStamped not stamped with now"
    frames[3] = "odom"  # robot3's controller without tf_frame_prefix: not the configured one
    n0 = len(cmds)
    t0 = time.time()
    feed(1.0)
    assert pl.rejected[topic3] > 0 and refused_at
    # 0.3 s from when the refusal had happened (not from t0: on a loaded machine the first
    # wrong-frame sample can be taken a while after t0, and the commands before it drive)
    late = [c for c in cmds[n0:] if c[0] > refused_at[0] + 0.3]
    assert late and all(c[2] == 0.0 and c[3] == 0.0 for c in late), late[:3]
    assert [m for m in logs if "expected 'fw3/odom'" in m], logs
    assert len([m for m in logs if "unknown neighbours" in m and "fw3" in m]) == 1, logs
    since = [c for c in cmds if c[0] > t0]
    rate = len(since) / (time.time() - t0)
    # one per tick: never more than 20/s, and 50 ms between most consecutive stamps (the
    # node's clock at each tick). Not a lower bound on the count: a tick this process is
    # too loaded to run on time is skipped (rcl timers do not catch up), 0.3 s off the CPU
    # is 6 of 20
    gap = float(np.median(np.diff([c[1] for c in since])))
    assert rate < 26 and gap == pytest.approx(0.05, rel=0.1), \
        f"{rate:.1f} commands/s, median stamp gap {gap * 1e3:.1f} ms: not one per 20 Hz tick"
    frames[3] = f"{tag}3/odom"
    feed(1.0)
    assert cmds[-1][2] > 0.05, "did not resume with the configured frame"


def test_fleet_master_planner_publishes_for_the_supervisor(ros, tmp_path) -> None:
    """The master's planner (supervisor strategy paper) publishes on /MASTER/cmd_vel_nav."""
    from apf_multi.nodes.planner import PlannerNode

    path = _fleet_copy(tmp_path, "fm")
    pl = ros.add(PlannerNode(namespace="/fm1", context=ros.context,
                             parameter_overrides=[_param("fleet", str(path))]))
    assert pl.cmd_pub.topic_name == "/fm1/cmd_vel_nav"
    assert pl.names == ["fm1", "fm2", "fm3"] and pl.goal.tolist() == [6.0, 0.0]


def test_managed_planner_through_its_lifecycle_services(ros, tmp_path) -> None:
    """-p managed:=true: unconfigured (no command topic) until configure; inactive = zero;
    active drives; deactivate stops at once; cleanup removes the topics (as Nav2's
    lifecycle_manager drives it)."""
    import time

    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from test_managed import Manager

    from apf_multi.nodes.planner import PlannerNode

    tag = "lm"
    path = _fleet_copy(tmp_path, tag)
    pl = ros.add(PlannerNode(namespace=f"/{tag}2", context=ros.context, parameter_overrides=[
        _param("fleet", str(path)), _param("managed", True)]))
    manager = Manager(ros, f"{tag}2/planner")
    test = ros.node("lm_test")
    got: list[float] = []
    test.create_subscription(TwistStamped, f"/{tag}2/diff_drive_controller/cmd_vel",
                             lambda m: got.append(m.twist.linear.x), reliable(100))
    pubs = [test.create_publisher(Odometry, f"/{tag}{i}/diff_drive_controller/odom",
                                  reliable()) for i in (1, 2, 3)]
    timer = test.create_timer(0.05, lambda: [p.publish(odometry(
        0.0, 0.0, 0.0, time.time_ns(), frame=f"{tag}{i}/odom")) for i, p in
        zip((1, 2, 3), pubs, strict=True)])
    assert manager.state() == "unconfigured"
    ros.spin_for(0.3)
    assert got == [] and pl.count_publishers(f"/{tag}2/diff_drive_controller/cmd_vel") == 0
    assert manager.transition("configure") and manager.state() == "inactive"
    assert ros.wait(lambda: len(got) >= 5, timeout=5)
    assert set(got) == {0.0}
    assert manager.transition("activate")
    assert ros.wait(lambda: got[-1] > 0.05, timeout=5), got[-5:]
    n = len(got)
    assert manager.transition("deactivate")
    assert ros.wait(lambda: len(got) >= n + 3, timeout=5)
    assert set(got[n:]) == {0.0}, got[n:]
    assert manager.transition("cleanup") and manager.state() == "unconfigured"
    assert pl.cmd_pub is None
    test.destroy_timer(timer)
