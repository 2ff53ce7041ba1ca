"""The ROS 2 graph of apf_multi: thin rclpy nodes around :mod:`apf_multi.core`.

Nodes: :mod:`~apf_multi.nodes.simulator` (kinematic simulator), :mod:`~apf_multi.nodes.planner`
(one APF planner per robot), :mod:`~apf_multi.nodes.supervisor` (the master's non-minimum
speed filter) and :mod:`~apf_multi.nodes.bringup` (the ``sim`` executable hosting them all in
one process). Message <-> array conversion lives in :mod:`~apf_multi.nodes.conversions`.

Importing this package does not import rclpy (the CLI imports submodules lazily); the helpers
below import it when called.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

WARN_PERIOD = 5.0
"""Seconds between two warnings about the same kind of rejected input."""


class Rejections:
    """Mixin for the nodes: count rejected input per topic and warn about it at most once
    per :data:`WARN_PERIOD` per topic, so a flood of bad messages cannot flood the log."""

    def _init_rejections(self) -> None:
        self.rejected: Counter[str] = Counter()
        self._last_warn: dict[str, float] = {}

    def _warn(self, key: str, text: str) -> None:
        """A warning at most every WARN_PERIOD seconds per ``key``."""
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= WARN_PERIOD:
            self._last_warn[key] = now
            self.get_logger().warning(text)

    def _reject(self, topic: str, reason: str) -> None:
        self.rejected[topic] += 1
        self._warn(topic, f"rejected a message on {topic}: {reason} "
                          f"({self.rejected[topic]} so far)")


EXECUTORS = ("events", "single")
"""``events``: rclpy.experimental.EventsExecutor (C++ event queue, several times fewer
microseconds per callback); ``single``: rclpy's SingleThreadedExecutor (the fallback)."""


def make_executor(kind: str = "events", context: Any = None) -> Any:
    """An executor of ``kind``; falls back to SingleThreadedExecutor when the events executor
    is not available in this rclpy."""
    from rclpy.executors import SingleThreadedExecutor

    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor(context=context)
        return EventsExecutor(context=context)
    if kind != "single":
        raise ValueError(f"executor must be one of {EXECUTORS}, got {kind!r}")
    return SingleThreadedExecutor(context=context)


def spin_until(executor: Any, done: Callable[[], bool], context: Any = None,
               timeout: float | None = None, poll: float = 0.25) -> bool:
    """Spin ``executor`` until ``done()`` is true, the context shuts down or ``timeout``
    (wall seconds) passes; returns ``done()``. Every wait has a timeout (the events
    executor would otherwise block in C++ and never see Ctrl-C or ``done``)."""
    import time

    import rclpy

    deadline = None if timeout is None else time.monotonic() + timeout
    context = context or rclpy.get_default_context()
    while context.ok() and not done():
        if deadline is not None and time.monotonic() >= deadline:
            break
        try:
            executor.spin_once(timeout_sec=poll)
        except RuntimeError:
            # rclpy's events executor can fail to hand one last message to Python while
            # Ctrl-C shuts the context down ("Unable to convert call argument '0' to Python
            # object"): that is the shutdown, not an error; anything else is raised
            if context.ok():
                raise
            break
    return done()


def run_main(build: Callable[[], Sequence[Any]], argv: Sequence[str] | None,
             executor_kind: str = "events") -> int:
    """Shared ``main`` of the single-node executables: init rclpy with ``argv`` (ROS
    arguments included), build the nodes, spin until Ctrl-C or shutdown, clean up.

    A :class:`~apf_multi.errors.UsageError` while building (a bad parameter or scenario) is
    printed without a traceback and gives exit status 2.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from apf_multi.errors import UsageError

    rclpy.init(args=list(sys.argv if argv is None else argv))
    nodes: list[Any] = []
    try:
        try:
            nodes = list(build())
        except UsageError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        executor = make_executor(executor_kind)
        for node in nodes:
            executor.add_node(node)
        with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
            spin_until(executor, lambda: any(getattr(n, "finished", False) for n in nodes))
        return 0
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
