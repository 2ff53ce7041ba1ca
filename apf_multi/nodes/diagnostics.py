"""Health on ``/diagnostics``: the statuses a node's pure logic reports
(:class:`apf_multi.fleet.health.HealthStatus`) as one ``diagnostic_msgs/DiagnosticArray`` a
second,
the way ``diagnostic_updater`` publishes them, so rqt_robot_monitor, Foxglove's diagnostics
panels and a diagnostic_aggregator read them as they read any ROS 2 driver's.

Each HealthStatus becomes a DiagnosticStatus: level (OK/WARN/ERROR/STALE bytes), ``name`` (as
diagnostic_updater names them, ``NODE: TASK``), ``message``, ``hardware_id`` and the values as
KeyValue pairs. The header is stamped with the node's clock (sim time with ``use_sim_time``);
the period is wall time, so a lockstep simulation running many times faster than real time
does not flood the topic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from apf_multi.fleet.health import HealthStatus

DIAGNOSTICS_TOPIC = "/diagnostics"
PERIOD = 1.0  # s, wall clock (diagnostic_updater's default period)


def to_status(health: HealthStatus) -> Any:
    """The ``diagnostic_msgs/DiagnosticStatus`` of one HealthStatus."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    st = DiagnosticStatus()
    st.level = bytes([int(health.level)])
    st.name = health.name
    st.message = health.message
    st.hardware_id = health.hardware_id
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in health.values]
    return st


def to_array(statuses: Sequence[HealthStatus], stamp: Any = None) -> Any:
    """A DiagnosticArray of ``statuses`` (``stamp`` a builtin_interfaces/Time)."""
    from diagnostic_msgs.msg import DiagnosticArray

    msg = DiagnosticArray()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.status = [to_status(h) for h in statuses]
    return msg


class DiagnosticsPublisher:
    """Publishes ``source()`` on ``/diagnostics`` every :data:`PERIOD` wall seconds (and on
    :meth:`publish`). ``source`` returns the node's current statuses; it is called on the
    node's executor, like every other callback of the node."""

    def __init__(self, node: Any, source: Callable[[], Sequence[HealthStatus]],
                 period: float = PERIOD, topic: str = DIAGNOSTICS_TOPIC) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.node = node
        self.source = source
        self.published = 0
        self.pub = node.create_publisher(
            DiagnosticArray, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        """Publish the statuses now."""
        statuses = list(self.source())
        self.pub.publish(to_array(statuses, self.node.get_clock().now().to_msg()))
        self.published += 1

    def destroy(self) -> None:
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.pub)
