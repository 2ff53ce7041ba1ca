"""Lifecycle support (nodes/managed.py), driven through the node's lifecycle services as a
lifecycle manager drives them: configure, activate, deactivate (a zero), cleanup, shutdown;
plain mode is active at once with no services; a failed configure says why."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros


def _toy_class():
    """A node commanding 1 m/s on a timer while active, zero while inactive."""
    from geometry_msgs.msg import Twist
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node

    from apf_multi.nodes.managed import MANAGED_PARAM, Managed

    class Toy(Managed, Node):
        def __init__(self, context, managed: bool, fail: bool = False, name: str = "toy"
                     ) -> None:
            Node.__init__(self, name, context=context)
            self.fail = fail
            self.pub = None
            self.declare_parameter(MANAGED_PARAM, managed,
                                   ParameterDescriptor(read_only=True))
            self._init_managed(self.get_parameter(MANAGED_PARAM).value)

        def on_configure_node(self) -> None:
            if self.fail:
                raise ValueError("fleet file: robots: missing")
            self.pub = self.create_publisher(Twist, "/toy/cmd_vel", 10)
            self.timer = self.create_timer(0.05, self.tick)

        def tick(self) -> None:
            self.pub.publish(Twist() if not self.active else _twist(1.0))

        def on_deactivate_node(self) -> None:
            self.pub.publish(Twist())

        def on_cleanup_node(self) -> None:
            if self.pub is not None:
                self.destroy_timer(self.timer)
                self.destroy_publisher(self.pub)
                self.pub = None

    return Toy


def _twist(v: float):
    from geometry_msgs.msg import Twist

    t = Twist()
    t.linear.x = v
    return t


class Manager:
    """What nav2's lifecycle_manager does: ChangeState / GetState service calls."""

    def __init__(self, ros, node_name: str) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.ros = ros
        self.node = ros.node("test_lifecycle_manager")
        self.change = self.node.create_client(ChangeState, f"/{node_name}/change_state")
        self.get = self.node.create_client(GetState, f"/{node_name}/get_state")
        assert ros.wait(lambda: self.change.service_is_ready() and self.get.service_is_ready(),
                        timeout=10)

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.ros.wait(future.done, timeout=10)
        return future.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.srv import ChangeState

        req = ChangeState.Request()
        req.transition.label = label
        return bool(self._call(self.change, req).success)


def test_managed_node_through_its_services(ros) -> None:
    from geometry_msgs.msg import Twist
    from nodes_util import reliable

    toy = ros.add(_toy_class()(ros.context, managed=True))
    manager = Manager(ros, "toy")
    got: list[float] = []
    manager.node.create_subscription(Twist, "/toy/cmd_vel", lambda m: got.append(m.linear.x),
                                     reliable())
    assert manager.state() == "unconfigured"
    ros.spin_for(0.3)
    assert got == [] and toy.count_publishers("/toy/cmd_vel") == 0  # no topics yet
    assert manager.transition("configure") and manager.state() == "inactive"
    assert ros.wait(lambda: len(got) >= 5, timeout=5)
    assert set(got) == {0.0}  # inactive: zero commands
    assert manager.transition("activate") and manager.state() == "active"
    assert ros.wait(lambda: got[-1] == 1.0, timeout=5)
    n = len(got)
    assert manager.transition("deactivate") and manager.state() == "inactive"
    assert ros.wait(lambda: len(got) >= n + 3, timeout=5)
    after = got[n:]
    assert after[0] == 0.0 and set(after) == {0.0}, after  # stops at once, stays stopped
    assert manager.transition("cleanup") and manager.state() == "unconfigured"
    assert toy.pub is None
    assert manager.transition("shutdown") and manager.state() == "finalized"


def test_a_failed_configure_stays_unconfigured_and_says_why(ros) -> None:
    from nodes_util import reliable
    from rcl_interfaces.msg import Log

    logs: list[str] = []
    ros.node("toy_log").create_subscription(Log, "/rosout", lambda m: logs.append(m.msg),
                                            reliable(100))
    ros.add(_toy_class()(ros.context, managed=True, fail=True, name="toy_fail"))
    manager = Manager(ros, "toy_fail")
    assert not manager.transition("configure")
    assert manager.state() == "unconfigured"
    assert ros.wait(lambda: any("configure failed: fleet file: robots: missing" in m
                                for m in logs), timeout=5), logs


def test_plain_node_is_active_at_once_without_lifecycle_services(ros) -> None:
    toy = ros.add(_toy_class()(ros.context, managed=False, name="toy_plain"))
    assert toy.active and toy.lifecycle_state == "active"
    ros.spin_for(0.5)
    services = {name for name, _ in toy.get_service_names_and_types_by_node("toy_plain", "/")}
    assert "/toy_plain/get_parameters" in services, services  # (the graph knows the node)
    assert not any("change_state" in s for s in services), services
    with pytest.raises(ValueError, match="robots: missing"):
        _toy_class()(ros.context, managed=False, fail=True)
