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
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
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


class StopRequest:
    """SIGINT and SIGTERM as a request to stop, never an exception.

    Installed for the life of a node process (:func:`ros_session`): a signal sets
    :attr:`event`, the spin loop sees it within one poll and the process cleans up (zero
    command, bag closed, nodes destroyed). Further signals while it does so, as a terminal
    under a launcher or ``timeout`` deliver them, are only counted: no ``KeyboardInterrupt``
    can land in the middle of the clean-up. Once a signal asked the process to stop, later
    ones are ignored (:meth:`release`); a run that ended by itself gets the previous
    handlers back.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signals = 0
        self._previous: dict[int, Any] = {}

    def __call__(self, signum: int, frame: Any) -> None:
        self.signals += 1
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()

    def install(self) -> None:
        """Take over SIGINT/SIGTERM (only possible on the main thread; elsewhere a no-op)."""
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self) for s in self.SIGNALS}

    def release(self) -> None:
        """Give the previous handlers back; but once a signal has asked to stop, ignore
        SIGINT/SIGTERM from now on: the process is on its way out, and Python's finalization
        would reset a Python handler to the default one, so a late second Ctrl-C would
        kill it (exit -2) in the middle of DDS teardown."""
        for s, handler in self._previous.items():
            signal.signal(s, signal.SIG_IGN if self.signals else handler)
        self._previous = {}


@contextlib.contextmanager
def ros_session(argv: Sequence[str] | None, context: Any = None) -> Iterator[StopRequest]:
    """rclpy initialised with ``argv`` (ROS arguments included; None = ``sys.argv``) on
    ``context`` (None = the default one) with rclpy's own signal handlers off; yields the
    :class:`StopRequest` that SIGINT/SIGTERM set. Shuts the context down at the end. The one
    place the executables start and end ROS. ROS arguments rcl cannot parse raise
    :class:`~apf_multi.errors.UsageError`."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from apf_multi.errors import UsageError

    stop = StopRequest()
    stop.install()  # before init: a signal during rcl_init is a stop request too
    try:
        try:
            rclpy.init(args=list(sys.argv if argv is None else argv), context=context,
                       signal_handler_options=SignalHandlerOptions.NO)
        except RuntimeError as exc:  # rclpy's RCLError: arguments rcl cannot parse
            raise UsageError(f"ROS arguments: {str(exc).split(', at ')[0]}") from None
        try:
            yield stop
        finally:
            rclpy.try_shutdown(context=context)
    finally:
        stop.release()


HALT_ACK_TIMEOUT = 0.5
"""Wall seconds :func:`halt` waits for reliable subscribers to acknowledge what was sent."""


def halt(nodes: Sequence[Any], timeout: float = HALT_ACK_TIMEOUT) -> int:
    """Send one zero command on every velocity-command publisher of ``nodes``
    (``geometry_msgs/Twist`` or ``TwistStamped``, stamped with the node's clock now), then
    wait up to ``timeout`` in all until every reliable subscriber has acknowledged everything
    the nodes published; returns how many zeros were sent.

    Called by the executables after the spin loop ends (Ctrl-C, SIGTERM, a finished run), so
    the last command a robot sees from this process is a stop (a base keeps its last command
    until its own watchdog fires: 0.5 s on diff_drive_controller, 5 s on Stage), and the last
    messages (a simulator's final sample) reach other processes (a recorder) before the
    writers are destroyed.
    """
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.duration import Duration

    sent = 0
    publishers = []
    for node in nodes:
        if not node.context.ok():
            continue
        for pub in list(node.publishers):
            publishers.append(pub)
            if pub.msg_type not in (Twist, TwistStamped):
                continue
            msg = pub.msg_type()
            if isinstance(msg, TwistStamped):
                msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            sent += 1
    deadline = time.monotonic() + timeout
    for pub in publishers:
        pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
    return sent


HELP_FLAGS = ("-h", "--help")


def usage(prog: str, summary: str, parameters: Iterable[Any]) -> str:
    """The ``-h`` text of a node executable: synopsis, what it does, its parameters
    (:class:`~apf_multi.nodes.params.Param`, one line each)."""
    from apf_multi.nodes.params import parameter_help

    return (f"usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] "
            f"[-r FROM:=TO ...]]\n\n{summary}\n\nparameters (-p NAME:=VALUE or a "
            f"--params-file; `ros2 param describe` gives the same):\n"
            f"{parameter_help(parameters)}")


def plain_arguments(argv: Sequence[str] | None, help_text: Callable[[str], str]) -> int | None:
    """The arguments outside ``--ros-args``: ``-h``/``--help`` prints ``help_text(prog)``
    (exit status 0); anything else is one error line (2), since a node takes its settings as
    ROS parameters and must not start a run on a flag it does not know; none: None (go on).
    ROS arguments rcl cannot parse (a missing --params-file) are one error line too (2).
    """
    from rclpy.utilities import remove_ros_args

    args = list(sys.argv if argv is None else argv)
    prog = args[0].rsplit("/", 1)[-1] if args else "node"
    try:
        rest = remove_ros_args(args)[1:]
    except Exception as exc:  # rclpy's RCLInvalidROSArgsError: say it before rcl_init would
        # (which logs an [ERROR] line of its own besides)
        reason = str(exc).split(", at ")[0].removeprefix("Failed to parse ROS arguments: ")
        print(f"error: ROS arguments: {reason}", file=sys.stderr)
        return 2
    if not rest:
        return None
    if any(a in HELP_FLAGS for a in rest):
        try:
            print(help_text(prog), flush=True)
        except BrokenPipeError:  # `... -h | head`: the reader has what it wanted
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    print(f"{prog}: error: unrecognized arguments: {' '.join(rest)} (settings are ROS "
          f"parameters: {prog} --ros-args -p NAME:=VALUE; {prog} -h lists them)",
          file=sys.stderr)
    return 2


def run_main(build: Callable[[], Sequence[Any]], argv: Sequence[str] | None,
             help_text: Callable[[str], str], executor_kind: str = "events") -> int:
    """Shared ``main`` of the single-node executables: the plain arguments first
    (:func:`plain_arguments`), then init rclpy with ``argv`` (ROS arguments included),
    build the nodes, spin until Ctrl-C, SIGTERM or shutdown, send the robot a zero
    (:func:`halt`), clean up; exit status 0.

    A :class:`~apf_multi.errors.UsageError` (bad ROS arguments, a bad parameter or
    scenario) is printed without a traceback and gives exit status 2.
    """
    from rclpy.executors import ExternalShutdownException

    from apf_multi.errors import UsageError

    status = plain_arguments(argv, help_text)
    if status is not None:
        return status
    try:
        with ros_session(argv) as stop:
            nodes: list[Any] = []
            try:
                nodes = list(build())
                executor = make_executor(executor_kind)
                for node in nodes:
                    executor.add_node(node)
                with contextlib.suppress(ExternalShutdownException):
                    spin_until(executor, lambda: stop.is_set()
                               or any(getattr(n, "finished", False) for n in nodes))
                halt(nodes)
                return 0
            finally:
                for node in nodes:
                    node.destroy_node()
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
