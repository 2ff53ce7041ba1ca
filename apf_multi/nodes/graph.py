"""The ROS graph of a simulated run, described once: a list of :class:`NodeSpec`.

:func:`node_specs` says which nodes a scenario needs (the simulator, a planner per robot in
``/NAME``, the master's supervisor, the recorder), under which executable, node name,
namespace, with which parameters and remappings. Two things read that list:

* ``sim`` (:mod:`apf_multi.nodes.bringup`) hosts every spec in its own process, one node
  object per spec, the parameters as overrides;
* ``launch/apf_multi.launch.py`` turns every spec into a launch_ros ``Node`` action, one
  process per spec (``ros2 run apf_multi EXECUTABLE`` with the same parameters).

So what the planners are told (strategy, output topic, lockstep, ...) cannot drift between
the one-process and the many-process graph. Pure Python: no rclpy, no launch import.

The simulator's spec is the ``sim`` executable with its other hosted nodes off (the bare
simulator of README); in one process, :func:`simulator_parameters` gives the simulator
node's own parameters from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import yaml

from apf_multi.core import strategies
from apf_multi.core.scenario import Scenario
from apf_multi.fleet.fleetfile import FleetConfig
from apf_multi.nodes.params import Param
from apf_multi.wire.names import (
    CLOCK,
    CLOCK_TOPIC,
    DIAGNOSTIC_ARRAY,
    MARKER_ARRAY,
    OBSTACLES_TOPIC,
    ODOMETRY,
    POSE_ARRAY,
    POSE_WITH_COVARIANCE,
    STATUS_TOPIC,
    TWIST,
    TWIST_STAMPED,
)

ParamValue = bool | int | float | str | list[str]


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph, as ``ros2 run apf_multi EXECUTABLE --ros-args -r
    __node:=NAME -r __ns:=NAMESPACE -p KEY:=VALUE ... -r FROM:=TO ...`` would start it.

    ``name`` ``None`` keeps the executable's own node names (``sim`` hosts two nodes, and a
    ``__node`` remap would rename both).
    """

    executable: str
    name: str | None
    namespace: str = ""
    parameters: Mapping[str, ParamValue] = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()

    def ros_arguments(self) -> list[str]:
        """The ``--ros-args`` of the command line that starts this node."""
        out = ["--ros-args"]
        if self.name:
            out += ["-r", f"__node:={self.name}"]
        if self.namespace:
            out += ["-r", f"__ns:={self.namespace}"]
        for key, value in self.parameters.items():
            out += ["-p", f"{key}:={_yaml_value(value)}"]
        for old, new in self.remappings:
            out += ["-r", f"{old}:={new}"]
        return out


def _yaml_value(value: ParamValue) -> str:
    """A parameter value as ``-p`` reads it (YAML, one line; a string that YAML would read
    as something else, or not at all, is quoted)."""
    if isinstance(value, str):
        try:
            plain = yaml.safe_load(value) == value and "\n" not in value
        except yaml.YAMLError:
            plain = False
        return value if plain else "'" + value.replace("'", "''") + "'"
    if isinstance(value, list):
        return "[" + ", ".join("'" + v.replace("'", "''") + "'" for v in value) + "]"
    return yaml.safe_dump(value, default_flow_style=True).splitlines()[0]


GRAPH_PARAMS = [
    Param("scenario", "", "scenario YAML ('' = the package's config/case2.yaml)",
          read_only=True),
    Param("simulator", True, "host the simulator", read_only=True),
    Param("planners", True, "host one planner per robot", read_only=True),
    Param("supervisor", True, "host the master's supervisor", read_only=True),
    Param("record", True, "host the bag recorder", read_only=True),
    Param("real_time_factor", 1.0, "0 = lockstep", lo=0.0, hi=1000.0, read_only=True),
    Param("cmd_vel_stamped", False, "TwistStamped on cmd_vel", read_only=True),
    Param("robot_poses", True, "planners use /robot_poses", read_only=True),
    Param("control_rate", 20.0, "planner rate (Hz)", lo=0.0, hi=1000.0, positive=True,
          read_only=True),
    Param("exit_when_done", True, "end when every robot is done", read_only=True),
    Param("lockstep_timeout", 2.0, "lockstep wait (wall s)", lo=0.0, hi=3600.0,
          positive=True, read_only=True),
    Param("lockstep_resend", 1.0, "lockstep: wall s without every answer before the sample "
          "is published again; 0 = never", lo=0.0, hi=3600.0, read_only=True),
    Param("cmd_timeout", 0.5, "watchdog (sim s), 0 = off", lo=0.0, hi=3600.0, read_only=True),
    Param("bag_dir", "", "recorder: where bags go ('' = its default, bags/)", read_only=True),
    Param("scan", False, "simulate a LaserScan per robot and let the planners take their "
          "obstacles from it (not from /obstacles)", read_only=True),
    Param("startup_wait_for", [], "simulator: nodes that must subscribe to every odometry "
          "before the first sample (default: the graph's recorder, when it records)",
          read_only=True, type_="string_array"),
    Param("fleet", "", "fleet file (config/fleets/*.yaml) instead of a scenario: the "
          "simulator publishes what its robots would (topics, frames, pose source), the "
          "planners and the supervisor read it, the recorder records its topics",
          read_only=True),
]
"""The ``sim`` parameters that shape the graph (names, defaults, descriptions): the fields
of :class:`GraphOptions`, and the launch file's arguments."""


@dataclass(frozen=True)
class GraphOptions:
    """What the graph is asked to be: one field per :data:`GRAPH_PARAMS` entry, plus
    ``use_sim_time`` for the nodes other than the simulator."""

    scenario: str
    simulator: bool
    planners: bool
    supervisor: bool
    record: bool
    real_time_factor: float
    cmd_vel_stamped: bool
    robot_poses: bool
    control_rate: float
    exit_when_done: bool
    lockstep_timeout: float
    lockstep_resend: float
    cmd_timeout: float
    bag_dir: str
    scan: bool
    startup_wait_for: list[str]
    fleet: str
    use_sim_time: bool = True

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any], **extra: Any) -> GraphOptions:
        """The options among ``values`` (e.g. the ``sim`` node's parameters; a missing one
        takes its :data:`GRAPH_PARAMS` default); ``extra`` overrides."""
        names = {f.name for f in fields(cls)}
        given = {p.name: p.default for p in GRAPH_PARAMS}
        given |= {k: v for k, v in values.items() if k in names}
        return cls(**(given | extra))

    @classmethod
    def from_text(cls, values: Mapping[str, str], **extra: Any) -> GraphOptions:
        """The options from text values (launch arguments: ``true``, ``0.0``), each read
        as its parameter's type."""
        kinds = {p.name: type(p.default) for p in GRAPH_PARAMS}
        typed = {k: _read(kinds[k], v) for k, v in values.items() if k in kinds}
        return cls.from_parameters(typed, **extra)

    @property
    def lockstep(self) -> bool:
        return self.real_time_factor == 0.0


def _read(kind: type, text: str) -> Any:
    if kind is bool:
        value = text.strip().lower()
        if value not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
            raise ValueError(f"not a boolean: {text!r}")
        return value in ("true", "1", "yes", "on")
    return kind(text)


def neighbour_radius(scenario: Scenario) -> float:
    """A distance beyond which no robot can push another: influence + both radii."""
    return float(scenario.gains.rho0_robot + 2.0 * scenario.radii.max() + 1.0)


def escape_roles(scenario: Scenario, supervisor: bool) -> tuple[str, bool]:
    """Who runs the scenario's escape strategy on the graph: ``(strategy, supervisor_node)``.

    ``strategy`` is what every planner runs (``none`` or a strategy the registry runs in
    planners, :func:`apf_multi.core.strategies.planner_names`); ``supervisor_node`` whether
    the master's supervisor node sits in its command chain (``paper``; also the
    pass-through relay of a disabled supervisor).
    """
    strategy = scenario.supervisor.strategy if supervisor and scenario.supervisor.enabled \
        else strategies.NONE
    if strategies.get(strategy).in_planners:
        return strategy, False
    return strategies.NONE, bool(supervisor) and scenario.master_index is not None


SIMULATOR_ONLY = {"simulator": True, "planners": False, "supervisor": False, "record": False}
"""The ``sim`` parameters that make it the bare simulator."""

SIMULATOR_KEYS = ("scenario", "cmd_vel_stamped", "real_time_factor", "exit_when_done",
                  "robot_poses", "lockstep_timeout", "lockstep_resend", "cmd_timeout", "scan",
                  "fleet")
"""The options the simulator's spec carries."""

RECORDER = "recorder"
"""The recorder node's name (relative: in the simulator's namespace): the simulator waits
for it before the first sample."""


def _simulator_spec(o: GraphOptions) -> NodeSpec:
    """The bare simulator (``sim`` with its other nodes off); it waits for the graph's
    recorder, so a recorder in its own process has every sample."""
    values: dict[str, ParamValue] = {k: getattr(o, k) for k in SIMULATOR_KEYS}
    wait = list(o.startup_wait_for) or ([RECORDER] if o.record else [])
    # an empty list is left out: in a parameters file or -p, rcl types [] a byte array
    return NodeSpec("sim", None, parameters=values | SIMULATOR_ONLY
                    | ({"startup_wait_for": wait} if wait else {}))


def node_specs(scenario: Scenario, o: GraphOptions,
               fleet: FleetConfig | None = None) -> list[NodeSpec]:
    """The nodes of the graph for ``scenario`` (loaded from ``o.scenario``), in start order:
    simulator, planners (scenario order), supervisor, recorder. With ``fleet`` (loaded from
    ``o.fleet``; ``scenario`` is its scenario): :func:`fleet_node_specs`."""
    if fleet is not None:
        return fleet_node_specs(fleet, o)
    strategy, supervised = escape_roles(scenario, o.supervisor)
    master = scenario.master_index
    common: dict[str, ParamValue] = {"scenario": o.scenario,
                                     "cmd_vel_stamped": o.cmd_vel_stamped}
    clocked = common | {"use_sim_time": o.use_sim_time}
    specs: list[NodeSpec] = []
    if o.simulator:
        specs.append(_simulator_spec(o))
    if o.planners:
        # scan: the planners take their obstacles from the simulated scans, reliable
        # (nothing may be lost in lockstep)
        scan: dict[str, ParamValue] = ({"obstacle_source": "scan",
                                        "scan_reliability": "reliable"} if o.scan else {})
        for i, name in enumerate(scenario.names):
            specs.append(NodeSpec("planner", "planner", f"/{name}", clocked | {
                "robot": name,
                "strategy": strategy,
                "lockstep": o.lockstep,
                "cmd_vel_topic": "cmd_vel_nav" if supervised and i == master else "cmd_vel",
                "control_rate": float(o.control_rate),
                "neighbour_radius": neighbour_radius(scenario),
                "robot_poses_topic": "/robot_poses" if o.robot_poses else "",
            } | scan))
    if supervised:
        specs.append(NodeSpec("supervisor", "supervisor", parameters=clocked))
    if o.record:
        bag: dict[str, ParamValue] = {"bag_dir": o.bag_dir} if o.bag_dir else {}
        specs.append(NodeSpec("recorder", "recorder", parameters=clocked | bag | {
            "supervisor": supervised or strategy != strategies.NONE, "scan": o.scan}))
    return specs


def fleet_node_specs(fleet: FleetConfig, o: GraphOptions) -> list[NodeSpec]:
    """The graph of a fleet file on the simulator: the simulator publishing what the
    fleet's robots would, one planner per robot in ``/NAME`` and the supervisor, each
    reading the fleet file (every topic, QoS, frame and the strategy come from it, as on
    the real fleet), and a recorder of the fleet's topics."""
    timed: dict[str, ParamValue] = {"fleet": o.fleet, "use_sim_time": o.use_sim_time}
    specs: list[NodeSpec] = []
    if o.simulator:
        specs.append(_simulator_spec(o))
    if o.planners:
        specs += [NodeSpec("planner", "planner", f"/{name}", timed | {
            "lockstep": o.lockstep, "control_rate": float(o.control_rate)})
            for name in fleet.names]
    if o.supervisor and fleet.supervisor_filters:
        specs.append(NodeSpec("supervisor", "supervisor", parameters=timed))
    if o.record:
        bag: dict[str, ParamValue] = {"bag_dir": o.bag_dir} if o.bag_dir else {}
        specs.append(NodeSpec("recorder", "recorder", parameters=bag | timed))
    return specs


def fleet_topics(fleet: FleetConfig) -> dict[str, str]:
    """What a run of ``fleet`` carries, topic -> message type: /clock, /obstacles, the
    supervisor's status and per robot odometry, cmd_vel (and the master's cmd_vel_nav when
    the supervisor filters it: the master's command type), the localization pose or the one
    PoseArray of the pose source. The recorder's ``fleet`` parameter records these."""
    topics = {CLOCK_TOPIC: CLOCK, OBSTACLES_TOPIC: MARKER_ARRAY, STATUS_TOPIC: DIAGNOSTIC_ARRAY}
    for r in fleet.robots:
        command = TWIST_STAMPED if r.stamped else TWIST
        topics[r.odom_topic] = ODOMETRY
        topics[r.cmd_vel_topic] = command
        topics[fleet.planner_output(r.name)] = command
        if fleet.pose_source == "localization":
            topics[r.pose_topic] = POSE_WITH_COVARIANCE
    if fleet.pose_source == "mocap":
        topics[fleet.poses_topic] = POSE_ARRAY
    return topics


def simulator_parameters(spec: NodeSpec, scenario: Scenario) -> dict[str, ParamValue]:
    """The simulator node's own parameters (:mod:`apf_multi.nodes.simulator`) for the
    simulator's spec, as ``sim`` hosts it."""
    p = spec.parameters
    out: dict[str, ParamValue] = {
        "scenario": p["scenario"], "cmd_vel_stamped": p["cmd_vel_stamped"],
        "real_time_factor": float(p["real_time_factor"]),
        "exit_when_done": p["exit_when_done"],
        "publish_robot_poses": p["robot_poses"],
        "lockstep_timeout": float(p["lockstep_timeout"]),
        "lockstep_resend": float(p["lockstep_resend"]),
        "cmd_timeout": float(p["cmd_timeout"]), "fleet": p["fleet"]}
    if p.get("startup_wait_for"):  # (an empty list would be typed a byte array)
        out["startup_wait_for"] = list(p["startup_wait_for"])
    if p["scan"]:
        # one scan per step, so a lockstep planner answers every sample with its scan
        out |= {"publish_scan": True, "scan_rate": 1.0 / scenario.step}
    return out
