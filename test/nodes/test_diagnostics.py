"""/diagnostics from health statuses: one DiagnosticArray a second, as diagnostic_updater's."""

from __future__ import annotations

import time

import pytest

from apf_multi.fleet.health import HealthStatus, Level

pytestmark = pytest.mark.ros


def test_health_becomes_a_diagnostic_status() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus

    from apf_multi.nodes.diagnostics import to_array

    msg = to_array([HealthStatus("apf_multi: supervisor", Level.WARN, "no master odometry",
                           (("odom", "/robot1/odom"), ("age", "inf")), "robot1"),
                    HealthStatus("apf_multi: qos", Level.ERROR, "incompatible")])
    a, b = msg.status
    assert a.level == DiagnosticStatus.WARN and b.level == DiagnosticStatus.ERROR
    assert (a.name, a.message, a.hardware_id) == ("apf_multi: supervisor",
                                                  "no master odometry", "robot1")
    assert [(kv.key, kv.value) for kv in a.values] == [("odom", "/robot1/odom"),
                                                      ("age", "inf")]


def test_published_at_one_hertz_wall_time_with_the_current_statuses(ros) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from nodes_util import reliable

    from apf_multi.nodes.diagnostics import DiagnosticsPublisher

    node = ros.node("diag_test")
    level = [Level.OK]
    DiagnosticsPublisher(node, lambda: [HealthStatus("diag_test: input", level[0], "m")])
    got: list[tuple[float, int, int]] = []
    probe = ros.node("diag_probe")
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: got.append(
        (time.monotonic(), m.status[0].level[0], m.header.stamp.sec)), reliable())
    assert ros.wait(lambda: len(got) >= 2, timeout=5), got
    level[0] = Level.ERROR
    assert ros.wait(lambda: len(got) >= 4, timeout=5), got
    gaps = [b[0] - a[0] for a, b in zip(got, got[1:], strict=False)]
    assert all(0.7 < g < 1.3 for g in gaps), gaps
    assert got[0][1] == Level.OK and got[-1][1] == Level.ERROR
    assert abs(got[-1][2] - time.time()) < 5  # stamped with the node's (wall) clock
