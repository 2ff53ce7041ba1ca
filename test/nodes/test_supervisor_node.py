"""The supervisor node's wiring over DDS (its decisions: test/fleet/test_supervisor_logic.py):
a fleet file's topics, frames and TwistStamped restamped with the node's clock; a managed
supervisor driven through its lifecycle services."""

from __future__ import annotations

import pytest
from nodes_util import odometry, reliable
from test_managed import Manager

from apf_multi.fleet import load_fleet

pytestmark = pytest.mark.ros

S = 1_000_000_000
FLEET = "config/fleets/diff_drive.yaml"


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
    from apf_multi.nodes.supervisor import SupervisorNode

    fleet = _fleet()
    sup = ros.add(SupervisorNode(context=ros.context, fleet=fleet))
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
