"""The supervisor node's wiring over DDS (its decisions: test/fleet/test_supervisor_logic.py):
a fleet file's topics, frames and TwistStamped restamped with the node's clock; a managed
supervisor driven through its lifecycle services."""

from __future__ import annotations

import numpy as np
import pytest
from nodes_util import odometry, reliable
from test_managed import Manager

from apf_multi.fleet import load_fleet

pytestmark = pytest.mark.ros

S = 1_000_000_000
FLEET = "config/fleets/diff_drive.yaml"


# the boost needs every robot's odometry fresh when the command after it is relayed: the
# fleet's 0.5 s timeout would fail a check here whenever this process is off the CPU for
# 0.45 s between the two (a loaded machine), so the tests that expect a boost allow 2 s
FRESH = 2.0


def _fleet():
    from pathlib import Path

    return load_fleet(Path(__file__).resolve().parents[2] / FLEET)


def _stamped(v: float, stamp_ns: int):
    from geometry_msgs.msg import TwistStamped

    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, S)
    msg.twist.linear.x = v
    return msg


class Rig:
    """A test node feeding the fleet's odometry and the master planner's commands."""

    def __init__(self, ros, sup, fleet) -> None:
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry

        self.ros, self.sup, self.fleet = ros, sup, fleet
        self.node = ros.node("sup_rig")
        self.odom = {name: self.node.create_publisher(
            Odometry, fleet.robot(name).odom_topic, reliable()) for name in fleet.names}
        self.nav = self.node.create_publisher(TwistStamped, fleet.planner_output("robot1"),
                                              reliable())
        self.out: list[tuple[float, int]] = []
        self.node.create_subscription(
            TwistStamped, fleet.robot("robot1").cmd_vel_topic,
            lambda m: self.out.append((m.twist.linear.x,
                                       m.header.stamp.sec * S + m.header.stamp.nanosec)),
            reliable())

    def now(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def feed_odometry(self) -> None:
        for name in self.fleet.names:
            w = self.fleet.robot(name)
            msg = odometry(0.0, 0.0, 0.0, self.now(), frame=w.odom_frame)
            msg.child_frame_id = w.base_frame
            self.odom[name].publish(msg)

    def send(self, v: float, stamp_ns: int | None = None) -> tuple[float, int]:
        count = len(self.out)
        self.feed_odometry()
        self.ros.spin_for(0.05)
        self.nav.publish(_stamped(v, self.now() if stamp_ns is None else stamp_ns))
        assert self.ros.wait(lambda: len(self.out) > count, timeout=5), "nothing relayed"
        return self.out[-1]

    def wait_matched(self) -> None:
        assert self.ros.wait(lambda: self.nav.get_subscription_count() > 0
                             and all(p.get_subscription_count() > 0 for p in self.odom.values())
                             and self.sup.out_pub is not None
                             and self.sup.out_pub.get_subscription_count() > 0, timeout=10)


def test_fleet_wiring_boosts_and_restamps_with_the_node_clock(ros) -> None:
    from rclpy.parameter import Parameter

    from apf_multi.nodes.supervisor import SupervisorNode

    fleet = _fleet()
    sup = ros.add(SupervisorNode(context=ros.context, fleet=fleet, parameter_overrides=[
        Parameter("odom_timeout", value=FRESH)]))
    assert (sup.input_topic, sup.output_topic) == ("/robot1/cmd_vel_nav",
                                                  "/robot1/diff_drive_controller/cmd_vel")
    rig = Rig(ros, sup, fleet)
    rig.wait_matched()
    v_min = fleet.scenario.supervisor.v_min
    assert sup.p["v_min"] == v_min
    old = rig.now() - 3 * S  # a planner stamping with old odometry (issue 9, item 6)
    v, stamp = rig.send(0.0, old)
    assert v == pytest.approx(v_min), "a fresh fleet: the master is boosted"
    assert abs(stamp - rig.now()) < 0.5 * S, "output not stamped with the node's clock"
    # an odometry frame other than the fleet's is refused, named, and the rule stops
    bad = odometry(0.0, 0.0, 0.0, rig.now(), frame="odom")
    rig.odom["robot1"].publish(bad)
    assert ros.wait(lambda: sup.rejected[fleet.robot("robot1").odom_topic] == 1, timeout=5)
    rig.nav.publish(_stamped(0.0, rig.now()))
    assert ros.wait(lambda: rig.out[-1][0] == 0.0, timeout=5), rig.out[-3:]


def test_managed_supervisor_through_its_lifecycle_services(ros) -> None:
    from rclpy.parameter import Parameter

    from apf_multi.nodes.supervisor import SupervisorNode

    fleet = _fleet()
    sup = ros.add(SupervisorNode(context=ros.context, fleet=fleet, node_name="msup",
                                 parameter_overrides=[Parameter("managed", value=True)]))
    manager = Manager(ros, "msup")
    assert manager.state() == "unconfigured" and sup.logic is None
    assert sup.count_subscribers(fleet.robot("robot1").odom_topic) == 0
    assert manager.transition("configure") and manager.state() == "inactive"
    rig = Rig(ros, sup, fleet)
    rig.wait_matched()
    assert rig.send(0.3)[0] == 0.0, "inactive: zero"
    assert manager.transition("activate") and manager.state() == "active"
    assert rig.send(0.3)[0] == pytest.approx(0.3)
    n = len(rig.out)
    assert manager.transition("deactivate") and manager.state() == "inactive"
    assert ros.wait(lambda: len(rig.out) > n, timeout=5) and rig.out[n][0] == 0.0, \
        "deactivate did not stop the robot"
    assert len(rig.out) == n + 1  # one zero, not a stream
    assert manager.transition("cleanup") and manager.state() == "unconfigured"
    assert sup.logic is None and sup.out_pub is None
    assert manager.transition("shutdown") and manager.state() == "finalized"


@pytest.mark.parametrize("example", ["nav2", "mocap"])
def test_localization_and_mocap_pose_sources(ros, example) -> None:
    """nav2.yaml: amcl_pose fixes place each robot's odometry (a robot without a fix is
    unknown: no boost); mocap.yaml: one best-effort PoseArray places them all."""
    from pathlib import Path

    from geometry_msgs.msg import Pose, PoseArray, PoseWithCovarianceStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from apf_multi.nodes.supervisor import SupervisorNode

    fleet = load_fleet(Path(__file__).resolve().parents[2] / f"config/fleets/{example}.yaml")
    from rclpy.parameter import Parameter

    sup = ros.add(SupervisorNode(context=ros.context, fleet=fleet, node_name=f"sup_{example}",
                                 parameter_overrides=[Parameter("odom_timeout", value=FRESH)]))
    node = ros.node(f"rig_{example}")
    odom = {n: node.create_publisher(Odometry, fleet.robot(n).odom_topic, reliable())
            for n in fleet.names}
    amcl = {n: node.create_publisher(PoseWithCovarianceStamped, fleet.robot(n).pose_topic,
                                     reliable()) for n in fleet.names}
    poses = node.create_publisher(PoseArray, fleet.poses_topic, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    nav = node.create_publisher(Twist, fleet.planner_output("robot1"), reliable())
    out: list[float] = []
    node.create_subscription(Twist, fleet.robot("robot1").cmd_vel_topic,
                             lambda m: out.append(m.linear.x), reliable())
    assert ros.wait(lambda: nav.get_subscription_count() > 0 and sup.out_pub is not None
                    and sup.out_pub.get_subscription_count() > 0, timeout=10)
    starts = {r.name: r.start for r in fleet.scenario.robots}

    def feed(fixed: list[str]) -> None:
        now = node.get_clock().now().nanoseconds
        for n in fleet.names:
            msg = odometry(0.0, 0.0, 0.0, now, frame=fleet.robot(n).odom_frame)
            odom[n].publish(msg)
        if example == "nav2":
            for n in fixed:
                fix = PoseWithCovarianceStamped()
                fix.header.frame_id = fleet.frame
                fix.header.stamp.sec, fix.header.stamp.nanosec = divmod(now, S)
                fix.pose.pose.position.x, fix.pose.pose.position.y = starts[n][:2]
                fix.pose.pose.orientation.w = 1.0
                amcl[n].publish(fix)
        else:
            msg = PoseArray()
            msg.header.frame_id = fleet.frame
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, S)
            for n in fleet.names:
                p = Pose()
                p.position.x, p.position.y = starts[n][:2]
                p.orientation.w = 1.0
                msg.poses.append(p)
            poses.publish(msg)

    def send() -> float:
        count = len(out)
        nav.publish(Twist())
        assert ros.wait(lambda: len(out) > count, timeout=5)
        return out[-1]

    if example == "nav2":
        feed(["robot1", "robot3"])  # robot2 has no fix: unknown
        ros.spin_for(0.1)
        feed([])
        ros.spin_for(0.1)
        assert send() == 0.0, "boosted although robot2 was never placed"
    for _ in range(3):
        feed(list(fleet.names))
        ros.spin_for(0.1)
    assert send() == pytest.approx(fleet.scenario.supervisor.v_min), sup.logic.status_message()
    assert np.allclose(sup.logic.position[:, :2], [starts[n][:2] for n in fleet.names])


def test_runtime_parameters_reach_the_logic(ros) -> None:
    """Every parameter that may change at run time changes the logic's setting (the node's
    table of setters), and nothing else does."""
    from rclpy.parameter import Parameter

    from apf_multi.nodes.supervisor import SupervisorNode

    sup = ros.add(SupervisorNode(context=ros.context, parameter_overrides=[
        Parameter("master", value="rp"), Parameter("goal_x", value=30.0),
        Parameter("goal_y", value=0.0)]))
    logic = sup.logic
    changes = {"v_min": 0.7, "d_min": 2.5, "enabled": False, "goal_tolerance": 0.25,
               "odom_timeout": 1.5, "progress_window": 12.0, "stuck_speed_fraction": 0.2,
               "stuck_window": 3.0, "goal_x": 4.0, "goal_y": -2.0}
    for name, value in changes.items():
        assert sup.set_parameters([Parameter(name, value=value)])[0].successful, name
    assert (logic.rule.v_min, logic.rule.d_min, logic.detector.d_min) == (0.7, 2.5, 2.5)
    assert (logic.enabled, logic.goal_tolerance, logic.odom_timeout,
            logic.progress_window) == (False, 0.25, 1.5, 12.0)
    assert (logic.detector.params.speed_fraction, logic.detector.params.window) == (0.2, 3.0)
    assert tuple(logic.goals[logic.mi]) == (4.0, -2.0)
    assert sup.logic is logic
