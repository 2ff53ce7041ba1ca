"""``replay BAG [--rate R]``: publish a recorded bag back onto the ROS graph.

Every topic of the bag whose message type can be imported (the ``ros-jazzy-*-msgs``
packages) gets a publisher, and every message is published as the serialized bytes read
from the bag (``Publisher.publish(bytes)`` -> ``publish_raw``: nothing is deserialized; a
raw subscriber receives those bytes, padded by DDS with zeros to a multiple of 4), at the
recorded rate (the bag's receive times) scaled by ``--rate``.

* QoS: a topic recorded from a transient-local publisher (``offered_qos_profiles``), and
  ``/obstacles`` always, is re-published transient-local, reliable, depth 1 (late joiners
  such as RViz still get the obstacles); a topic offered only best-effort stays best-effort;
  everything else is reliable, volatile, depth 100.
* ``/clock``: the recorded ``/clock`` messages if the bag has them (they carry the sim time
  the run's stamps use); otherwise a ``rosgraph_msgs/Clock`` synthesized from the bag's
  receive times before every message whose time advanced. Subscribers use
  ``use_sim_time:=true`` to follow it.
* ``--wait-for TOPIC`` (repeatable): before playing, wait until each of these topics has a
  subscriber (at most ``--wait-timeout`` seconds, then play anyway), then :data:`SETTLE`
  seconds more, so that nothing a known listener wants is lost to discovery (the
  publisher sees the match first; a reliable volatile subscriber gets only what is sent
  after its own side has matched too). Latched topics need no waiting.
* Ctrl-C / SIGTERM (once or twice) stop playback cleanly (exit status 0, no traceback);
  each replayed Twist/TwistStamped topic then gets one zero command, so a robot that obeyed
  the replayed ``cmd_vel`` stops. A bag that cannot be read exits with status 2 and one
  line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apf_multi.errors import BagError, UsageError
from apf_multi.wire.names import CLOCK_TOPIC as CLOCK
from apf_multi.wire.names import OBSTACLES_TOPIC as OBSTACLES

DEPTH = 100
EXIT_BAD_INPUT = 2
SETTLE = 0.5
"""Wall seconds between every ``--wait-for`` topic's match and the first message (the
simulator's ``startup_settle``)."""


def _qos(topic: str, offered: list[Any]) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    durabilities = {getattr(q.durability, "name", str(q.durability)) for q in offered}
    reliabilities = {getattr(q.reliability, "name", str(q.reliability)) for q in offered}
    if topic == OBSTACLES or "TRANSIENT_LOCAL" in durabilities:
        depth = max([1] + [int(q.depth) for q in offered if q.depth])
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reliability = (ReliabilityPolicy.BEST_EFFORT if reliabilities == {"BEST_EFFORT"}
                   else ReliabilityPolicy.RELIABLE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=reliability,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class ReplayOptions:
    """What to replay and how (the command line's arguments, typed)."""

    bag: str
    rate: float = 1.0
    wait_for: tuple[str, ...] = ()
    wait_timeout: float = 30.0
    quiet: bool = False


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The replay arguments, shared by ``replay`` and ``apf-multi replay``."""
    p.add_argument("bag", help="bag folder, .mcap or .db3")
    p.add_argument("--rate", type=float, default=1.0, help="playback rate (1.0 = recorded)")
    p.add_argument("--wait-for", action="append", default=[], metavar="TOPIC",
                   help="wait for a subscriber on TOPIC before playing (repeatable)")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                   help="longest wait for --wait-for subscribers (seconds, default 30)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def options_from(args: argparse.Namespace) -> ReplayOptions:
    return ReplayOptions(args.bag, float(args.rate), tuple(args.wait_for),
                         float(args.wait_timeout), bool(args.quiet))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``replay`` executable; returns the exit status."""
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args, ros_args = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))
    try:
        return replay_bag(options_from(args), ros_args)
    except UsageError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def replay_bag(options: ReplayOptions, ros_args: Sequence[str] = ()) -> int:
    """Publish the bag onto the graph (see the module doc); returns the exit status.
    Bad input raises :class:`~apf_multi.errors.UsageError`."""
    from apf_multi.bag.sources import RosbagsSource, identify

    if not options.rate > 0:
        raise UsageError(f"--rate must be positive, got {options.rate}")
    path = Path(options.bag)
    with RosbagsSource(path, identify(path)) as source:
        conns = source.reader.connections
        if not conns:
            raise BagError(f"{options.bag}: the bag has no topics")
        import rclpy
        from rclpy.context import Context

        from apf_multi.nodes import halt, ros_session

        context = Context()
        with ros_session(["replay", *ros_args], context=context) as stop:
            node = rclpy.create_node("apf_multi_replay", context=context)
            try:
                code = _play(node, source, conns, options, stop.event)
                halt([node])  # a robot that obeyed a replayed cmd_vel stops
                return code
            finally:
                node.destroy_node()


def _play(node: Any, source: Any, conns: list[Any], args: ReplayOptions,
          stop: threading.Event) -> int:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    from apf_multi.nodes.conversions import message_class

    say = (lambda msg: None) if args.quiet else (lambda msg: print(f"replay: {msg}",
                                                                   file=sys.stderr))
    publishers: dict[int, Any] = {}
    by_topic: dict[str, Any] = {}
    for conn in conns:
        if conn.topic in by_topic:
            publishers[conn.id] = by_topic[conn.topic]
            continue
        try:
            cls = message_class(conn.msgtype)
        except UsageError:
            cls = None
        if cls is None:
            say(f"skipping {conn.topic}: message type {conn.msgtype} cannot be imported")
            continue
        offered = list(getattr(conn.ext, "offered_qos_profiles", []) or [])
        qos = _qos(conn.topic, offered)
        by_topic[conn.topic] = publishers[conn.id] = node.create_publisher(cls, conn.topic, qos)
    synth_clock = CLOCK not in by_topic
    clock_pub = node.create_publisher(Clock, CLOCK, 10) if synth_clock else None
    if not publishers:
        raise BagError(f"{args.bag}: none of the bag's message types can be imported")

    reader = source.reader
    duration = reader.duration / 1e9
    say(f"{args.bag}: {reader.message_count} messages on {len(by_topic)} topics, "
        f"{duration:.2f} s at rate {args.rate:g}"
        f"{', /clock synthesized' if synth_clock else ''}")
    clock_topic = {CLOCK: clock_pub} if clock_pub is not None else {}
    missing = _wait_for_subscribers({**by_topic, **clock_topic}, list(args.wait_for),
                                    args.wait_timeout, stop)
    if missing:
        say(f"no subscriber on {', '.join(missing)} after {args.wait_timeout:g} s; playing")
    elif args.wait_for:
        stop.wait(SETTLE)  # the subscribers' side of the match

    sent = 0
    first_log: int | None = None
    last_clock = -1
    began = time.monotonic()
    for conn, log_ns, data in reader.messages(connections=[c for c in conns
                                                           if c.id in publishers]):
        if stop.is_set():
            break
        if first_log is None:
            first_log = log_ns
        delay = began + (log_ns - first_log) / 1e9 / args.rate - time.monotonic()
        if delay > 0 and stop.wait(delay):
            break
        if clock_pub is not None and log_ns > last_clock:
            clock_pub.publish(Clock(clock=Time(sec=log_ns // 1_000_000_000,
                                               nanosec=log_ns % 1_000_000_000)))
            last_clock = log_ns
        publishers[conn.id].publish(bytes(data))
        sent += 1
    from rclpy.duration import Duration

    for pub in by_topic.values():
        pub.wait_for_all_acked(Duration(seconds=1.0))
    say(f"{'stopped' if stop.is_set() else 'done'}: published {sent} messages in "
        f"{time.monotonic() - began:.2f} s")
    return 0


def _wait_for_subscribers(publishers: dict[str, Any], topics: list[str], timeout: float,
                          stop: threading.Event) -> list[str]:
    """Until each of ``topics`` has a matched subscription (at most ``timeout`` seconds);
    returns the topics still without one."""
    unknown = [t for t in topics if t not in publishers]
    if unknown:
        raise UsageError(f"--wait-for: the bag has no topic {', '.join(unknown)}")
    deadline = time.monotonic() + timeout
    pending = list(dict.fromkeys(topics))
    while pending and not stop.is_set() and time.monotonic() < deadline:
        pending = [t for t in pending if publishers[t].get_subscription_count() == 0]
        if pending:
            stop.wait(0.02)
    return pending


if __name__ == "__main__":
    sys.exit(main())
