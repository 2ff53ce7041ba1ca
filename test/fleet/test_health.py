"""Health statuses: the fields a DiagnosticStatus is filled from."""

from __future__ import annotations

from apf_multi.fleet.health import HealthStatus, Level, status, worst


def test_levels_are_the_diagnostic_status_bytes():
    assert [int(level) for level in (Level.OK, Level.WARN, Level.ERROR, Level.STALE)] == [
        0, 1, 2, 3]


def test_status_turns_values_into_strings():
    s = status("planner robot1: inputs", Level.WARN, "odometry is stale", "robot1",
               age=0.61234, fresh=False, heard=2, topic="/robot1/odom")
    assert s.values == (("age", "0.612"), ("fresh", "false"), ("heard", "2"),
                        ("topic", "/robot1/odom"))
    assert s.value("heard") == "2" and s.value("missing") is None
    assert s.hardware_id == "robot1" and not s.ok


def test_worst_level():
    ok = HealthStatus("a", Level.OK, "fine")
    assert worst([]) == Level.OK and worst([ok]) == Level.OK and ok.ok
    assert worst([ok, HealthStatus("b", Level.ERROR, "x"), HealthStatus("c", Level.WARN, "y")]
                 ) == Level.ERROR
