"""Health statuses without ROS: what a node reports on ``/diagnostics``.

Each :class:`HealthStatus` becomes one ``diagnostic_msgs/DiagnosticStatus`` (the ROS
publisher, :mod:`apf_multi.nodes.diagnostics`, copies the fields): ``level`` uses the
message's byte values (OK 0, WARN 1, ERROR 2, STALE 3), ``name`` is ``"<node>: <part>"``
as rqt_robot_monitor and Foxglove group them, ``values`` the key/value pairs, as strings.
The logic classes (planner, supervisor) build them; nothing here knows about DDS.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum


class Level(IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels (the same byte values)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class HealthStatus:
    """One part of a node's health: ``name`` (``"<node>: <part>"``), ``level``, a one-line
    ``message`` saying why, ``values`` (key, value) pairs and the ``hardware_id`` (the
    robot's name, or '')."""

    name: str
    level: Level
    message: str
    values: tuple[tuple[str, str], ...] = ()
    hardware_id: str = ""

    @property
    def ok(self) -> bool:
        return self.level == Level.OK

    def value(self, key: str) -> str | None:
        """The value of ``key`` (None when absent)."""
        return dict(self.values).get(key)


def status(name: str, level: Level, message: str, hardware_id: str = "",
           **values: object) -> HealthStatus:
    """A :class:`HealthStatus` with ``values`` given as keywords, each turned into a string
    (floats with 3 significant decimals, booleans as true/false)."""
    return HealthStatus(name, level, message,
                        tuple((k, _text(v)) for k, v in values.items()), hardware_id)


def worst(statuses: Iterable[HealthStatus]) -> Level:
    """The highest level among ``statuses`` (OK when there are none)."""
    return max((s.level for s in statuses), default=Level.OK)


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)
