"""Fleet files: one YAML for a real fleet, read by every planner and the supervisor.

A fleet file is a scenario file (:mod:`apf_multi.core.scenario`: the same top-level keys,
the same validation, the same one-line :class:`ScenarioError` naming file, field and
reason) plus a ``fleet:`` section saying how the robots are wired, and per robot the keys
``odom_origin`` and optional overrides of the wiring (``command``, ``topics``, ``qos``,
``frames``). A robot's ``start`` may be left out: it defaults to its ``odom_origin``.
Gains left out are the scale-free defaults (:mod:`apf_multi.core.scale`) of the robots'
size and speed, as for any scenario::

    name: diff_drive
    fleet:
      frame: map                  # the fleet frame every pose is put in
      pose_source: odom           # odom | localization | mocap
      command: stamped            # twist | stamped (per robot override allowed)
      timeout: 0.5                # s: input older than this (receipt time) is stale
      unknown_neighbour: stop     # stop | cap: what a planner does without fresh data
      topics:                     # absolute; {name} = the robot's name
        odom: /{name}/diff_drive_controller/odom
        cmd_vel: /{name}/diff_drive_controller/cmd_vel
        pose: /{name}/amcl_pose   # localization: PoseWithCovarianceStamped in `frame`
        poses: /robot_poses       # mocap: one PoseArray in `frame`, in `robots` order
      qos: {odom: reliable, pose: reliable, poses: reliable, cmd_vel: reliable}
      frames: {odom: "{name}/odom", base: "{name}/base_link"}
    robots:
      - {name: robot1, master: true, radius: 0.3, v_max: 0.5, odom_origin: [0, 0, 0],
         goal: [6, 0]}

Pose sources: ``odom``: each robot's odometry (frame ``frames.odom``) placed in ``frame``
by its ``odom_origin`` (where the robot started, ``[x, y, yaw]`` in ``frame``): wheel
odometry of independent robots has no common frame unless those start poses are known;
``localization``: ``topics.pose`` per robot (as AMCL's ``amcl_pose``), speeds from odometry;
``mocap``: one ``topics.poses`` PoseArray of every robot, speeds from odometry.

The master's planner (when the supervisor runs a strategy of the supervisor, e.g. the
paper's) publishes on ``/{master}/cmd_vel_nav`` (:meth:`FleetConfig.planner_output`), in
the master's command type; the supervisor reads that and publishes on the master's
``cmd_vel`` topic.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal, cast, get_args

from apf_multi.core import strategies
from apf_multi.core.scenario import (
    _TOP_KEYS as SCENARIO_KEYS,
)
from apf_multi.core.scenario import (
    Scenario,
    ScenarioError,
    _Checker,
    load_yaml_text,
    parse_scenario,
    read_scenario_file,
    with_feasibility_warnings,
)
from apf_multi.wire.names import cmd_vel_nav_topic

PoseSource = Literal["odom", "localization", "mocap"]
Command = Literal["twist", "stamped"]
Reliability = Literal["reliable", "best_effort"]
UnknownNeighbour = Literal["stop", "cap"]
TopicKind = Literal["odom", "cmd_vel", "pose", "poses"]
FrameKind = Literal["odom", "base"]

POSE_SOURCES: tuple[str, ...] = get_args(PoseSource)
COMMANDS: tuple[str, ...] = get_args(Command)
RELIABILITIES: tuple[str, ...] = get_args(Reliability)
UNKNOWN_NEIGHBOUR: tuple[str, ...] = get_args(UnknownNeighbour)
TOPIC_KINDS: tuple[str, ...] = get_args(TopicKind)
FRAME_KINDS: tuple[str, ...] = get_args(FrameKind)

DEFAULT_TOPICS: dict[str, str] = {
    "odom": "/{name}/odom", "cmd_vel": "/{name}/cmd_vel", "pose": "/{name}/amcl_pose",
    "poses": "/robot_poses"}
"""Templates a file leaves out: Nav2's names (``odom``, ``cmd_vel``, ``amcl_pose``)."""
DEFAULT_FRAMES: dict[str, str] = {"odom": "{name}/odom", "base": "{name}/base_link"}
"""Frames a file leaves out: namespace-prefixed, as Jazzy's diff_drive_controller stamps."""
DEFAULT_TIMEOUT = 0.5
"""s: the age at which input is stale (diff_drive_controller's cmd_vel_timeout)."""

_FLEET_KEYS = {"frame", "pose_source", "command", "timeout", "unknown_neighbour", "topics",
               "qos", "frames"}
_WIRING_KEYS = {"odom_origin", "command", "topics", "qos", "frames"}  # per robot
_ROBOT_TOPIC_KINDS = {"odom", "cmd_vel", "pose"}  # `poses` is one topic for the fleet
_TOPIC = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+\Z")
_FRAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*\Z")


@dataclass(frozen=True)
class RobotWiring:
    """How one robot is reached: its topics, their QoS, its frames and command type."""

    name: str
    master: bool
    odom_topic: str  # nav_msgs/Odometry (every pose source: speeds)
    pose_topic: str  # PoseWithCovarianceStamped in the fleet frame (localization)
    cmd_vel_topic: str  # what its base obeys
    stamped: bool  # TwistStamped (else Twist) on cmd_vel_topic
    odom_frame: str  # header.frame_id of its odometry
    base_frame: str  # child_frame_id of its odometry
    odom_origin: tuple[float, float, float]  # odom_frame's pose in the fleet frame
    reliability: tuple[tuple[str, str], ...]  # (kind, reliable | best_effort)

    def qos(self, kind: str) -> str:
        """``reliable`` or ``best_effort`` for topic ``kind`` (odom, pose, poses,
        cmd_vel)."""
        found = dict(self.reliability).get(kind)
        if found is None:
            raise KeyError(f"no QoS kind {kind!r} (one of {', '.join(TOPIC_KINDS)})")
        return found


@dataclass(frozen=True)
class FleetConfig:
    """A validated fleet file. ``scenario`` is the fleet as a scenario (starts = the odom
    origins unless given, goals, obstacles, gains, strategy) for the core and the runner."""

    scenario: Scenario
    frame: str
    pose_source: str  # one of POSE_SOURCES
    poses_topic: str  # mocap: PoseArray of every robot in `names` order
    poses_qos: str
    timeout: float
    unknown_neighbour: str  # one of UNKNOWN_NEIGHBOUR
    robots: tuple[RobotWiring, ...]

    @property
    def source(self) -> str:
        return self.scenario.source

    @property
    def names(self) -> list[str]:
        return self.scenario.names

    @property
    def master(self) -> RobotWiring | None:
        return next((r for r in self.robots if r.master), None)

    def robot(self, name: str) -> RobotWiring:
        """The wiring of robot ``name`` (KeyError names the fleet's robots)."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(f"{self.source}: no robot {name!r} in the fleet "
                       f"({', '.join(self.names)})")

    @property
    def supervisor_filters(self) -> bool:
        """Does a supervisor node sit between the master's planner and its base? (The
        supervisor is enabled with a strategy that runs in the supervisor node.)"""
        sup = self.scenario.supervisor
        return (sup.enabled and self.master is not None
                and strategies.get(sup.strategy).runs_in == "supervisor")

    def planner_output(self, name: str) -> str:
        """The topic the planner of ``name`` publishes on: ``/{master}/cmd_vel_nav`` for the
        master when the supervisor filters its commands, else the robot's cmd_vel topic."""
        wiring = self.robot(name)
        if wiring.master and self.supervisor_filters:
            return cmd_vel_nav_topic(name)
        return wiring.cmd_vel_topic

    def planner_strategy(self) -> str:
        """The strategy every planner runs itself: the supervisor's when it is enabled and
        runs in planners, else ``none``."""
        sup = self.scenario.supervisor
        if sup.enabled and strategies.get(sup.strategy).in_planners:
            return sup.strategy
        return strategies.NONE


# ---------------------------------------------------------------------------------------
# reading


def load_fleet(path: str | Path) -> FleetConfig:
    """Read and validate a fleet file (ScenarioError: ``file: field: reason``)."""
    fleet = parse_fleet_text(read_scenario_file(path), str(path), default_name=Path(path).stem)
    return replace(fleet, scenario=with_feasibility_warnings(fleet.scenario, str(path)))


def load_scenario_or_fleet(path: str | Path) -> Scenario:
    """A scenario file's scenario, or a fleet file's (a scenario plus a ``fleet:``
    section), the file read and parsed once; with its load-time warnings."""
    found = load_scenario_or_fleet_config(path)
    return found.scenario if isinstance(found, FleetConfig) else found


def load_scenario_or_fleet_config(path: str | Path) -> Scenario | FleetConfig:
    """A scenario file's :class:`Scenario`, or a fleet file's :class:`FleetConfig` (its
    wiring too: a bag's reader places the odometry by it); with load-time warnings."""
    source = str(path)
    scenario, fleet = parse_scenario_or_fleet_text(read_scenario_file(path), source,
                                                   Path(path).stem)
    scenario = with_feasibility_warnings(scenario, source)
    return scenario if fleet is None else replace(fleet, scenario=scenario)


def parse_scenario_or_fleet_text(text: str, source: str, default_name: str
                                 ) -> tuple[Scenario, FleetConfig | None]:
    """The scenario of a scenario file's or a fleet file's text, and the fleet when it is
    one (a ``fleet:`` section): what a bag's reader needs to place the robots' odometry."""
    data = load_yaml_text(text, source)
    if isinstance(data, dict) and "fleet" in data:
        fleet = parse_fleet(data, source, text=text, default_name=default_name)
        return fleet.scenario, fleet
    return parse_scenario(data, source, text=text, default_name=default_name), None


def parse_fleet_text(text: str, source: str = "<fleet>", default_name: str = "fleet"
                     ) -> FleetConfig:
    """A fleet from YAML text (the scenario's safe loader: no tags, no duplicate keys)."""
    return parse_fleet(load_yaml_text(text, source), source, text=text,
                       default_name=default_name)


def parse_fleet(data: Any, source: str = "<fleet>", text: str = "",
                default_name: str = "fleet") -> FleetConfig:
    """Validate a fleet already loaded as plain data."""
    c = _Checker(source)
    if data is None:
        raise c.fail("file", "is empty")
    data = c.mapping(data, "", SCENARIO_KEYS | {"fleet"})
    if "fleet" not in data:
        raise c.fail("fleet", "is required (a fleet file is a scenario plus a fleet: section; "
                              "a plain scenario is run with scenario:=FILE)")
    section = c.mapping(data["fleet"] if data["fleet"] is not None else {}, "fleet",
                        _FLEET_KEYS)
    frame = _frame(c, section.get("frame", "map"), "fleet.frame")
    pose_source = _choice(c, section.get("pose_source", "odom"), "fleet.pose_source",
                          POSE_SOURCES)
    command = _choice(c, section.get("command", "twist"), "fleet.command", COMMANDS)
    timeout = c.number(section.get("timeout", DEFAULT_TIMEOUT), "fleet.timeout",
                       positive=True, limit=3600.0)
    unknown = _choice(c, section.get("unknown_neighbour", "stop"), "fleet.unknown_neighbour",
                      UNKNOWN_NEIGHBOUR)
    topics = {**DEFAULT_TOPICS, **_templates(c, section.get("topics"), "fleet.topics",
                                             set(TOPIC_KINDS))}
    qos = {k: "reliable" for k in TOPIC_KINDS}
    qos.update(_qos(c, section.get("qos"), "fleet.qos", set(TOPIC_KINDS)))
    frames = {**DEFAULT_FRAMES, **_templates(c, section.get("frames"), "fleet.frames",
                                             set(FRAME_KINDS))}
    poses_topic = _topic(c, topics["poses"], "fleet.topics.poses", "")

    robots_raw = data.get("robots")
    if not isinstance(robots_raw, list) or not robots_raw:
        raise c.fail("robots", "must be a non-empty list")
    plain: list[Any] = []  # the robots as the scenario parser takes them
    wiring_raw: list[dict[str, Any]] = []
    defaulted_start: set[int] = set()
    for i, raw in enumerate(robots_raw):
        if not isinstance(raw, dict):
            plain.append(raw)  # the scenario parser says what is wrong with it
            wiring_raw.append({})
            continue
        own = {k: raw[k] for k in _WIRING_KEYS if k in raw}
        robot = {k: v for k, v in raw.items() if k not in _WIRING_KEYS}
        if "odom_origin" in own:
            origin = c.vector(own["odom_origin"], f"robots[{i}].odom_origin", (3,))
            if "start" not in robot:
                robot["start"] = list(origin)
                defaulted_start.add(i)
        elif pose_source == "odom":
            raise c.fail(f"robots[{i}].odom_origin",
                         "is required with pose_source odom: the pose [x, y, yaw] in "
                         f"{frame} where this robot's odometry started (independent wheel "
                         "odometry has no shared frame without it)")
        elif "start" not in robot:
            raise c.fail(f"robots[{i}].start", "is required (or odom_origin)")
        plain.append(robot)
        wiring_raw.append(own)
    scenario_data = {k: v for k, v in data.items() if k != "fleet"}
    scenario_data["robots"] = plain
    try:
        scenario = parse_scenario(scenario_data, source, text=text, default_name=default_name)
    except ScenarioError as exc:  # a start the file did not write is its odom_origin
        match = re.fullmatch(r"robots\[(\d+)\]\.start", exc.field)
        if match and int(match.group(1)) in defaulted_start:
            raise ScenarioError(source, f"robots[{match.group(1)}].odom_origin",
                                f"{exc.reason} (the start defaults to odom_origin)") from None
        raise

    wirings = tuple(
        _wiring(c, i, spec.name, spec.master, wiring_raw[i], command, topics, qos, frames)
        for i, spec in enumerate(scenario.robots))
    _check_distinct(c, wirings, pose_source)
    return FleetConfig(scenario=scenario, frame=frame, pose_source=pose_source,
                       poses_topic=poses_topic, poses_qos=qos["poses"], timeout=timeout,
                       unknown_neighbour=unknown, robots=wirings)


def _wiring(c: _Checker, i: int, name: str, master: bool, own: dict[str, Any], command: str,
            topics: dict[str, str], qos: dict[str, str], frames: dict[str, str]
            ) -> RobotWiring:
    where = f"robots[{i}]"
    origin = (c.vector(own["odom_origin"], f"{where}.odom_origin", (3,))
              if "odom_origin" in own else (0.0, 0.0, 0.0))
    command = (_choice(c, own["command"], f"{where}.command", COMMANDS)
               if "command" in own else command)
    topics = {**topics, **_templates(c, own.get("topics"), f"{where}.topics",
                                     _ROBOT_TOPIC_KINDS)}
    qos = {**qos, **_qos(c, own.get("qos"), f"{where}.qos", _ROBOT_TOPIC_KINDS)}
    frames = {**frames, **_templates(c, own.get("frames"), f"{where}.frames",
                                     set(FRAME_KINDS))}
    # a template from the fleet section is named there when it does not fit this robot
    def topic(kind: str) -> str:
        at = f"{where}.topics.{kind}" if kind in (own.get("topics") or {}) \
            else f"fleet.topics.{kind}"
        return _topic(c, topics[kind], at, name)

    def frame_id(kind: str) -> str:
        at = f"{where}.frames.{kind}" if kind in (own.get("frames") or {}) \
            else f"fleet.frames.{kind}"
        return _frame(c, _fill(c, frames[kind], at, name), at)

    return RobotWiring(
        name=name, master=master, odom_topic=topic("odom"), pose_topic=topic("pose"),
        cmd_vel_topic=topic("cmd_vel"), stamped=command == "stamped",
        odom_frame=frame_id("odom"), base_frame=frame_id("base"),
        odom_origin=(origin[0], origin[1], origin[2]),
        reliability=tuple(sorted(qos.items())))


def _check_distinct(c: _Checker, wirings: tuple[RobotWiring, ...], pose_source: str) -> None:
    """Two robots on one odometry, pose or command topic would read or drive each other."""
    kinds = ["odom_topic", "cmd_vel_topic"] + (["pose_topic"] if pose_source == "localization"
                                               else [])
    for attr in kinds:
        seen: dict[str, str] = {}
        for i, w in enumerate(wirings):
            value = cast(str, getattr(w, attr))
            if value in seen:
                kind = attr.removesuffix("_topic")
                raise c.fail(f"robots[{i}].topics.{kind}",
                             f"{value} is also {seen[value]}'s (use {{name}} in the template)")
            seen[value] = w.name
    seen_topics: dict[str, str] = {}
    for i, w in enumerate(wirings):
        for attr in ("odom_topic", "cmd_vel_topic"):
            value = cast(str, getattr(w, attr))
            other = seen_topics.get(value)
            if other is not None and other != attr:
                raise c.fail(f"robots[{i}].topics.{attr.removesuffix('_topic')}",
                             f"{value} is used both for odometry and for commands")
            seen_topics[value] = attr


def _choice(c: _Checker, value: Any, where: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed or not isinstance(value, str):
        raise c.fail(where, f"must be one of {', '.join(allowed)}, got {value!r}")
    return value


def _templates(c: _Checker, value: Any, where: str, allowed: set[str]) -> dict[str, str]:
    if value is None:
        return {}
    raw = c.mapping(value, where, allowed)
    for key, template in raw.items():
        if not isinstance(template, str) or not template:
            raise c.fail(f"{where}.{key}", f"must be a non-empty string, got {template!r}")
    return cast(dict[str, str], dict(raw))


def _qos(c: _Checker, value: Any, where: str, allowed: set[str]) -> dict[str, str]:
    if value is None:
        return {}
    raw = c.mapping(value, where, allowed)
    return {k: _choice(c, v, f"{where}.{k}", RELIABILITIES) for k, v in raw.items()}


def _fill(c: _Checker, template: str, where: str, name: str) -> str:
    """``template`` with ``{name}`` replaced (no other placeholder)."""
    try:
        return template.format(name=name)
    except (KeyError, IndexError, ValueError) as exc:
        raise c.fail(where, f"only {{name}} may appear in braces, got {template!r} "
                            f"({type(exc).__name__}: {exc})") from None


def _topic(c: _Checker, template: str, where: str, name: str) -> str:
    topic = _fill(c, template, where, name)
    if not _TOPIC.match(topic):
        raise c.fail(where, f"must be an absolute ROS topic name (/a/b, letters, digits, _), "
                            f"got {topic!r}")
    return topic


def _frame(c: _Checker, value: Any, where: str) -> str:
    if not isinstance(value, str) or not _FRAME.match(value):
        raise c.fail(where, "must be a frame id (letters, digits, _ and /, no leading /), "
                            f"got {value!r}")
    return value

