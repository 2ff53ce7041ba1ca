"""``recorder``: write a run's topics into a rosbag2 MCAP bag as they arrive.

Subscriptions are ``raw=True``: the serialized CDR bytes go into the bag untouched (no
deserialize/serialize round trip). What is recorded:

* from the ``scenario`` parameter (a scenario file): every ``/NAME/odom``, ``/NAME/cmd_vel``,
  ``/NAME/goal_pose``, the master's ``/MASTER/cmd_vel_nav``, ``/obstacles``,
  ``/supervisor/status`` and ``/clock`` (and every ``/NAME/scan`` with ``scan:=true``, as
  ``sim scan:=true`` sets it); the scenario text goes into the bag's
  ``custom_data`` (and the ``apf_multi`` MCAP metadata record) with ``supervisor``;
* from the ``fleet`` parameter (a fleet file, :mod:`apf_multi.fleet`): its topics with their
  types (:func:`apf_multi.nodes.graph.fleet_topics`: odometry, cmd_vel, the master's
  cmd_vel_nav, the localization poses or the tracker's PoseArray, /clock, /obstacles, the
  supervisor's status); the fleet file's text goes into ``custom_data`` as a scenario's
  does, so ``apf-multi analyze`` places the odometry in the fleet frame
  (:mod:`apf_multi.bag.placement`);
* or exactly the ``topics`` parameter (a list of names), if given.

Types: known topics are subscribed at once with their conventional type (cmd_vel: Twist, or
TwistStamped when ``cmd_vel_stamped``; ``/supervisor/status``: DiagnosticArray); every
``discovery_period`` the graph is checked, and a topic whose publishers use another type or
QoS is subscribed again to match them (rosbag2's rule: reliable if every publisher is,
transient-local if every publisher is). ``/obstacles`` is subscribed transient-local from
the start, so the latched MarkerArray is recorded even when the recorder joins late.
A topic enters the bag (channel + metadata.yaml entry) with its
first message; its ``offered_qos_profiles`` are the publishers' QoS read from the graph then.

Log time (and MCAP publish time) of a message = this node's clock when the callback runs:
wall time, or sim time (``/clock``) with ``use_sim_time:=true``; before the first /clock
message a sim-time node reads 0.

Chunks are closed at least every ``flush_period`` seconds (default 0.5), so a SIGKILL loses
at most about that much; ``apf-multi bag repair BAG`` makes such a bag readable. Ctrl-C and
SIGTERM close the bag properly.

Parameters: ``scenario`` (path), ``bag_dir`` (default ``bags/``: a parent folder, the bag is
``<scenario>_<YYYYmmdd-HHMMSS>`` in it; a path that does not exist is the bag itself),
``topics`` (string list), ``supervisor`` (bool, default: the scenario's setting),
``cmd_vel_stamped`` (bool), ``scan`` (bool), ``flush_period`` (s), ``queue_depth``
(subscription history, default 1000, so a busy moment does not drop messages),
``discovery_period`` (s).

Hosting it in another process (``sim``): Fast DDS allows one type per topic within a
process. Construct :class:`RecorderNode` after the host's own publishers/subscriptions and
pass ``cmd_vel_stamped`` as the host uses it; a conventional subscription that clashes with
a type the host already uses is refused, logged, and replaced once the publishers are seen.
Call :meth:`RecorderNode.close` (or ``destroy_node``) at shutdown. The ``recorder``
executable spins rclpy's EventsExecutor (``APF_RECORDER_EXECUTOR=single``: the
SingleThreadedExecutor).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from apf_multi.bag.writer import (
    DEFAULT_QOS,
    LATCHED_QOS,
    BagWriter,
    qos_profile,
    resolve_bag_path,
    run_custom_data,
)
from apf_multi.errors import BagError, UsageError
from apf_multi.nodes.conversions import message_class
from apf_multi.nodes.params import Param, declare
from apf_multi.wire import names as msgs

LATCHED_TOPICS = msgs.LATCHED_TOPICS
_INFINITE_NS = (1 << 63) - 1


@dataclass
class TopicSpec:
    """A topic to record; ``msgtype`` None: take it from the graph."""

    topic: str
    msgtype: str | None = None
    latched: bool = False


def scenario_topics(names: Sequence[str], master: str | None, *,
                    cmd_vel_stamped: bool = False, scan: bool = False) -> list[TopicSpec]:
    """The recorded topics of a run with these robots (see the module doc)."""
    cmd = msgs.TWIST_STAMPED if cmd_vel_stamped else msgs.TWIST
    specs = [TopicSpec(msgs.CLOCK_TOPIC, msgs.CLOCK),
             TopicSpec(msgs.OBSTACLES_TOPIC, msgs.MARKER_ARRAY, True),
             TopicSpec(msgs.STATUS_TOPIC, msgs.DIAGNOSTIC_ARRAY)]
    for name in names:
        specs += [TopicSpec(msgs.odom_topic(name), msgs.ODOMETRY),
                  TopicSpec(msgs.cmd_vel_topic(name), cmd),
                  TopicSpec(msgs.goal_topic(name), msgs.POSE_STAMPED)]
        if scan:
            specs.append(TopicSpec(msgs.scan_topic(name), msgs.LASER_SCAN))
    if master is not None:
        specs.append(TopicSpec(msgs.cmd_vel_nav_topic(master), cmd))
    return specs


def _duration(value: Any) -> dict[str, int]:
    ns = int(getattr(value, "nanoseconds", 0))
    if ns >= _INFINITE_NS or ns < 0:
        ns = _INFINITE_NS
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_dict(profile: QoSProfile) -> dict[str, Any]:
    """An rclpy QoS profile as rosbag2 writes it into ``offered_qos_profiles`` (v9)."""
    return qos_profile(
        history=profile.history.name.lower(), depth=profile.depth,
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(), deadline=_duration(profile.deadline),
        lifespan=_duration(profile.lifespan), liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


@dataclass
class _Recorded:
    """Live state of one recorded topic."""

    spec: TopicSpec
    msgtype: str | None = None
    sub: Any = None
    reliable: bool = True
    transient_local: bool = False
    publishers: int = -1
    channel: int | None = None
    failed: bool = False


def recorder_params(scenario: str = "", bag_dir: str = "bags/", topics: list[str] | None = None,
                    cmd_vel_stamped: bool = False, scan: bool = False,
                    flush_period: float = 0.5, queue_depth: int = 1000,
                    discovery_period: float = 0.5) -> list[Param]:
    """The recorder's parameters (but ``supervisor``, whose default is the scenario's),
    with the given defaults."""
    return [
        Param("scenario", scenario, "scenario YAML: the run's topics and the bag's metadata",
              read_only=True),
        Param("fleet", "", "fleet file: record its topics", read_only=True),
        Param("bag_dir", bag_dir, "bag folder, or a parent ending in / for a new "
              "NAME_STAMP folder", read_only=True),
        Param("topics", list(topics or []), "record these topics instead (types as "
              "discovered)", read_only=True, type_="string_array"),
        Param("cmd_vel_stamped", cmd_vel_stamped, "the scenario's cmd_vel are TwistStamped",
              read_only=True),
        Param("scan", scan, "record the LaserScans too", read_only=True),
        Param("flush_period", float(flush_period), "wall s between chunk flushes",
              lo=0.0, hi=3600.0, positive=True, read_only=True),
        Param("queue_depth", int(queue_depth), "subscription queue depth", lo=1, hi=1_000_000,
              read_only=True),
        Param("discovery_period", float(discovery_period), "wall s between looks for the "
              "types of topics given by name", lo=0.0, hi=3600.0, positive=True,
              read_only=True),
    ]


def supervisor_param(default: bool) -> Param:
    """Declared once the scenario is read: its default is the scenario's."""
    return Param("supervisor", default, "the run had the supervisor (the bag's metadata "
                 "says so; default: the scenario's supervisor.enabled)", read_only=True)


def help_text(prog: str) -> str:
    """``recorder -h``."""
    from apf_multi.nodes import usage

    return usage(prog, "Records a run's topics into a rosbag2 MCAP bag as they arrive (a "
                 "scenario, a fleet file or a list of topics says which); Ctrl-C closes it.",
                 [*recorder_params(), supervisor_param(False)])


class RecorderNode(Node):
    """Records the run's topics into one bag; call :meth:`close` (idempotent) to finish it.

    Constructor arguments are the parameters' defaults; ``--ros-args -p`` / the node's
    ``parameter_overrides`` win. ``node_kwargs`` go to :class:`rclpy.node.Node` (e.g.
    ``context``, ``parameter_overrides``, ``namespace``).
    """

    def __init__(self, scenario_path: str | None = None, bag_dir: str | None = None,
                 topics: Sequence[str] | None = None, *, supervisor: bool | None = None,
                 cmd_vel_stamped: bool = False, scan: bool = False, flush_period: float = 0.5,
                 queue_depth: int = 1000, discovery_period: float = 0.5,
                 node_name: str = "recorder", **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._bag: BagWriter | None = None
        self._closed = False
        self.failure: str | None = None  # why recording stopped early (disk full, ...)
        self._topics: dict[str, _Recorded] = {}
        p = declare(self, recorder_params(scenario_path or "", bag_dir or "bags/",
                                          list(topics or []), cmd_vel_stamped, scan,
                                          flush_period, queue_depth, discovery_period))
        scenario_file, fleet_file, out_dir = p["scenario"], p["fleet"], p["bag_dir"]
        explicit = list(p["topics"])
        stamped, with_scan = bool(p["cmd_vel_stamped"]), bool(p["scan"])
        period, discovery = float(p["flush_period"]), float(p["discovery_period"])
        self._depth = int(p["queue_depth"])

        scenario = None
        fleet_scenario = None  # a fleet file's: its text goes into the bag, as a scenario's
        fleet_specs: list[TopicSpec] = []
        if fleet_file:
            from apf_multi.fleet import load_fleet
            from apf_multi.nodes.graph import fleet_topics

            fleet = load_fleet(fleet_file)
            fleet_specs = [TopicSpec(t, msgtype, t in LATCHED_TOPICS)
                           for t, msgtype in fleet_topics(fleet).items()]
            fleet_scenario = fleet.scenario
        elif scenario_file:
            from apf_multi.core.scenario import load_scenario

            scenario = load_scenario(scenario_file)
        described = scenario if scenario is not None else fleet_scenario
        default_sup = described.supervisor.enabled if described is not None else False
        use_sup = bool(declare(self, [supervisor_param(
            default_sup if supervisor is None else bool(supervisor))])["supervisor"])
        if scenario is None and not fleet_specs and not explicit:
            raise UsageError("recorder: give a scenario file (parameter scenario), a fleet "
                             "file (parameter fleet) or a list of topics (parameter topics)")

        known: dict[str, TopicSpec] = {s.topic: s for s in fleet_specs}
        if scenario is not None:
            master = scenario.master_index
            known = {s.topic: s for s in scenario_topics(
                scenario.names, None if master is None else scenario.names[master],
                cmd_vel_stamped=stamped, scan=with_scan)}
        specs = ([known.get(t, TopicSpec(t, None, t in LATCHED_TOPICS)) for t in
                  (self.resolve_topic_name(t) for t in explicit)] if explicit
                 else list(known.values()))
        name = described.name if described is not None else "recording"
        custom = (run_custom_data(described.text, use_sup, described.name)
                  if described is not None else {})
        self.bag_path: Path = resolve_bag_path(out_dir, name)
        self._bag = BagWriter(self.bag_path, custom_data=custom, flush_period=period)
        try:
            for spec in specs:
                state = _Recorded(spec, transient_local=spec.latched)
                self._topics[spec.topic] = state
                if spec.msgtype is not None:
                    self._subscribe(state, spec.msgtype)
            self._discover()
            self._timer = self.create_timer(discovery, self._discover)
        except BaseException:
            self.close()  # a complete (if empty) bag rather than a dangling writer thread
            raise
        self.get_logger().info(f"recording {len(specs)} topics to {self.bag_path}")

    # -- public -------------------------------------------------------------------------

    @property
    def topics(self) -> list[str]:
        """The topic names this node records."""
        return list(self._topics)

    def subscribed(self) -> dict[str, str]:
        """Topic -> type of the live subscriptions."""
        return {t: s.msgtype for t, s in self._topics.items() if s.sub is not None
                and s.msgtype is not None}

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic that has had one."""
        return {} if self._bag is None else self._bag.counts()

    def close(self) -> Path | None:
        """Stop recording and finish the bag (summary, metadata.yaml). Idempotent."""
        if self._closed:
            return self.bag_path if self._bag is not None else None
        self._closed = True
        timer = getattr(self, "_timer", None)
        if timer is not None:
            self.destroy_timer(timer)
        for state in self._topics.values():
            if state.sub is not None:
                self.destroy_subscription(state.sub)
                state.sub = None
        if self._bag is not None:
            try:
                self._bag.close()
            except (OSError, BagError) as exc:  # the disk is still full / the folder gone
                self.failure = self.failure or f"{type(exc).__name__}: {exc}"
                print(f"recorder: could not finish {self.bag_path}: {exc} (recording had "
                      f"stopped: {self.failure}); run apf-multi bag repair on it",
                      file=sys.stderr, flush=True)
                return self.bag_path
            text = f"bag closed: {self._bag.message_count} messages in {self.bag_path}"
            if self.context.ok():
                self.get_logger().info(text)
            else:  # after Ctrl-C the context is gone: rosout cannot take the log
                print(f"recorder: {text}", file=sys.stderr, flush=True)
            return self.bag_path
        return None

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()

    # -- subscriptions --------------------------------------------------------------------

    def _qos(self, state: _Recorded) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._depth,
            reliability=(ReliabilityPolicy.RELIABLE if state.reliable
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if state.transient_local
                        else DurabilityPolicy.VOLATILE))

    def _subscribe(self, state: _Recorded, msgtype: str) -> None:
        try:
            cls = message_class(msgtype)
        except UsageError as exc:
            if not state.failed:
                self.get_logger().warning(f"not recording {state.spec.topic}: {exc}")
            state.failed = True
            return
        if state.sub is not None:
            self.destroy_subscription(state.sub)
        state.msgtype = msgtype
        state.failed = False

        def on_message(data: bytes, state: _Recorded = state) -> None:
            self._record(state, data)

        try:
            state.sub = self.create_subscription(cls, state.spec.topic, on_message,
                                                 self._qos(state), raw=True)
        except Exception as exc:  # noqa: BLE001 - rclpy's RCLError: e.g. another entity of
            # this process already uses the topic with another type (Fast DDS allows one type
            # per topic and participant); discovery subscribes with the publishers' type.
            state.sub, state.msgtype = None, None
            self.get_logger().warning(f"cannot subscribe {state.spec.topic} as {msgtype} yet: "
                                      f"{str(exc).splitlines()[0]}")

    def _discover(self) -> None:
        """Match types and QoS to the graph's publishers (see the module doc)."""
        if self._closed or self.failure is not None:
            return
        if not self.bag_path.is_dir():  # writes would go on into a deleted file, unseen
            self._fail(BagError(f"the bag folder {self.bag_path} was removed"))
            return
        graph = dict(self.get_topic_names_and_types())
        for topic, state in self._topics.items():
            types = graph.get(topic)
            if not types:
                continue
            count = self.count_publishers(topic)
            if count == state.publishers and state.sub is not None:
                continue
            state.publishers = count
            # only publishers decide (the graph also lists topics that only have subscribers,
            # this node's own included)
            infos = self.get_publishers_info_by_topic(topic) if count else []
            if not infos:
                continue
            msgtype = infos[0].topic_type
            if infos and any(i.topic_type != msgtype for i in infos):
                self.get_logger().warning(f"{topic}: publishers of several types; "
                                          f"recording {msgtype}")
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in infos)
            if (msgtype != state.msgtype or reliable != state.reliable
                    or latched != state.transient_local or state.sub is None):
                if state.channel is not None and msgtype != state.msgtype:
                    self.get_logger().error(f"{topic}: type changed from {state.msgtype} to "
                                            f"{msgtype}; keeping {state.msgtype}")
                    continue
                state.reliable, state.transient_local = reliable, latched
                self._subscribe(state, msgtype)

    def _record(self, state: _Recorded, data: bytes) -> None:
        if self._closed or self._bag is None or self.failure is not None:
            return
        now = self.get_clock().now().nanoseconds
        try:
            if state.channel is None:
                state.channel = self._register(state)
            self._bag.write(state.channel, now, data)
        except (OSError, BagError) as exc:
            if not self._closed:  # a recorder failure must never stop the run it records
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        """Stop recording (disk full, bag folder removed, ...), say so once, keep the node
        (and the run hosting it) alive; chunks flushed before stay readable."""
        self.failure = f"{type(exc).__name__}: {exc}"
        for state in self._topics.values():
            if state.sub is not None:
                self.destroy_subscription(state.sub)
                state.sub = None
        self.get_logger().error(
            f"recording stopped: {self.failure}; the run goes on without a bag; what was "
            f"written to {self.bag_path} before is readable (apf-multi bag repair "
            f"{self.bag_path})")

    def _register(self, state: _Recorded) -> int:
        topic = state.spec.topic
        assert self._bag is not None and state.msgtype is not None
        infos = [i for i in self.get_publishers_info_by_topic(topic)
                 if i.topic_type == state.msgtype]
        offered = ([qos_dict(i.qos_profile) for i in infos] if infos
                   else [LATCHED_QOS if state.transient_local else DEFAULT_QOS])
        type_hash = next((str(i.topic_type_hash) for i in infos
                          if str(i.topic_type_hash).startswith("RIHS01_")), None)
        return self._bag.add_topic(topic, state.msgtype, offered, type_hash=type_hash)


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run apf_multi recorder --ros-args -p scenario:=FILE [-p bag_dir:=DIR]``.

    Spins until Ctrl-C / SIGTERM (rclpy's handlers shut the context down), then closes the
    bag. Prints ``recorder: bag PATH`` on stdout once the bag exists."""
    from apf_multi.nodes import run_main

    def build() -> list[RecorderNode]:
        node = RecorderNode()
        print(f"recorder: bag {node.bag_path}", flush=True)
        return [node]

    return run_main(build, argv, help_text,
                    executor_kind=os.environ.get("APF_RECORDER_EXECUTOR", "events"))


if __name__ == "__main__":
    sys.exit(main())
