"""APF planner node: one per robot, a drop-in velocity source over cmd_vel.

A real fleet: ``planner --ros-args -r __ns:=/NAME -p fleet:=FILE`` is all a robot needs.
The fleet file (:mod:`apf_multi.fleet.fleetfile`) gives every robot's topics, QoS, frames,
command type, the fleet frame, the pose source, obstacles, goals, gains and strategy; the
master's planner publishes on ``FleetConfig.planner_output`` (``/NAME/cmd_vel_nav`` when the
supervisor filters its commands). Pose sources: ``odom`` (each robot's odometry placed in
the fleet frame by its ``odom_origin``), ``localization`` (PoseWithCovarianceStamped per
robot, e.g. AMCL's ``amcl_pose``, speeds from odometry), ``mocap`` (one PoseArray).

Without a fleet file (``-p scenario:=FILE`` or no file), as before: its own ``odom``
(nav_msgs/Odometry), its neighbours' poses (``/robot_poses`` PoseArray when
``robot_poses_topic`` is set, else every other robot's ``/{name}/odom``), the obstacles
(``/obstacles`` MarkerArray) and a goal at run time (``goal_pose`` PoseStamped in
``odom_frame``, e.g. RViz's 2D Goal Pose). Output: ``cmd_vel`` (Twist, or TwistStamped
stamped with the node's current time; in lockstep with the sample it answers).

The decisions are :class:`apf_multi.fleet.planner.PlannerLogic` (pure, unit tested): input
freshness, order and restarts (one :class:`~apf_multi.fleet.streams.OdomStream` rule),
lockstep readiness, goal latching, the command (:func:`apf_multi.core.fleet.plan`, or a
planner-side strategy through :class:`~apf_multi.core.fleet.FleetController`, so a lockstep
run equals the headless one), and the fail-safe: a configured neighbour never heard, stale
or rejected (wrong frame, NaN) stops the robot (or caps its speed, fleet
``unknown_neighbour: cap``), said once with the reason. This node subscribes, decodes
(:mod:`apf_multi.nodes.conversions`), calls the logic and publishes exactly one command per
control tick (zero when stopped), or one per own odometry sample in ``lockstep``. It reports
what it actually received 3 s after start, its health on ``/diagnostics`` (1 Hz), every
incompatible-QoS event (naming topic and policy), and can run as a lifecycle node
(``-p managed:=true``).

Timing: at ``control_rate`` Hz from the latest inputs; with ``lockstep``, exactly one
command per own odometry message instead, computed once the other inputs of that same
time are in. Odometry older than ``odom_timeout`` (receipt time on the node clock; a
negative age counts as stale) -> zero command, said once; also after ``odom_wall_timeout``
wall seconds without odometry (with use_sim_time a dead simulator stops /clock and so the
node clock; the zero then comes from a steady-clock watchdog, never in addition to the
control timer's). Odometry stamped before the last one used is dropped; a step back of a
second or more is a time reset (a restarted simulation): the stamps are forgotten.

Bad input (NaN, infinity, huge values, a frame that is not the configured one, an empty
obstacle list) is dropped with a throttled warning. An empty MarkerArray keeps the last
valid obstacles: "no markers" is what a crashed or misconfigured publisher sends, and
driving as if the walls had vanished is the dangerous reading; a world with no obstacles
is one DELETEALL marker (what the simulator publishes for it). ``wait_for_obstacles``
(without a scenario or fleet file, whose obstacles are known) publishes zero until
obstacles come, and says so once and on /diagnostics.

Lidar input (``obstacle_source: scan``): obstacles come only from a sensor_msgs/LaserScan on
``scan_topic`` (neither ``/obstacles`` nor the scenario's list is used). At each command the
latest scan's valid returns (finite, within [range_min, range_max]; inf/NaN = no return per
REP 117) are placed in the odom frame at the current odometry pose, returns that cannot
push (farther than rho0_obstacle + radius + scan_point_radius) or that lie on a known
robot's disc (radius + ``scan_neighbour_margin``) are dropped, and the rest are reduced
(``scan_selection`` ``minima`` or ``sectors``; at most ``scan_max_points``) to circles of
``scan_point_radius`` for the core field (see :mod:`apf_multi.core.scan`). A malformed scan
is dropped with a throttled warning. In lockstep the planner also waits for the scan of the
sample it answers when one is due.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from apf_multi.core import strategies
from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains
from apf_multi.core.geometry import Obstacles
from apf_multi.fleet.fleetfile import FleetConfig
from apf_multi.fleet.health import HealthStatus
from apf_multi.fleet.planner import Command, PlannerConfig, PlannerLogic, Pose, ScanSettings
from apf_multi.nodes import Rejections
from apf_multi.nodes import conversions as conv
from apf_multi.nodes.diagnostics import DiagnosticsPublisher
from apf_multi.nodes.managed import MANAGED_DESCRIPTION, MANAGED_PARAM, Managed
from apf_multi.nodes.params import (
    Param,
    ParameterError,
    declare,
    fleet_and_scenario,
    names_check,
    ros_name,
)
from apf_multi.nodes.qos import QosWatch, profile

REPORT_AFTER = 3.0
"""Seconds after start at which the planner logs what it has actually received."""
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

GAIN_NAMES = ("k_att", "eta_obstacle", "rho0_obstacle", "eta_robot", "rho0_robot")
CONTROL_NAMES = ("k_v", "k_w", "goal_tolerance")


def _format_check(value: str) -> str | None:
    return None if "{name}" in value else f"must contain {{name}}, got {value!r}"


def _default_strategy(scenario) -> str:
    """The scenario's strategy when it is enabled and runs in planners, else ``none``."""
    if scenario is None or not scenario.supervisor.enabled:
        return strategies.NONE
    strategy = scenario.supervisor.strategy
    return strategy if strategies.get(strategy).in_planners else strategies.NONE


def head_params(robot: str) -> list[Param]:
    """The parameters read first: where the defaults of the others come from, and which
    robot this is (``robot``: the default name, the namespace's last part)."""
    return [
        Param("fleet", "", "fleet file (config/fleets/*.yaml): topics, QoS, frames, "
              "pose source, goals, gains and strategy of a real fleet; '' = none",
              read_only=True),
        Param("scenario", "", "scenario YAML for defaults (goal, gains, limits, robots, "
              "obstacles until /obstacles arrives); '' = none", read_only=True),
        Param("robot", robot, "this robot's name (default: the namespace's last part)",
              read_only=True, check=ros_name),
    ]


def help_text(prog: str) -> str:
    """``planner -h``: the defaults without a scenario or fleet file (which change them)."""
    from apf_multi.nodes import usage

    return usage(prog, "One robot's APF planner: its odometry, the neighbours' poses and the "
                 "obstacles in, cmd_vel out. Run one per robot in its namespace "
                 "(-r __ns:=/NAME); defaults below are without a scenario or fleet file, "
                 "which give their own.",
                 [*head_params("NAME"), *planner_params(None, "NAME")])


def planner_params(scenario, robot: str, fleet: FleetConfig | None = None) -> list[Param]:
    """The planner's parameters, with defaults from ``fleet`` or ``scenario`` (or the
    core's). With a fleet file the topics, QoS, frame, command type, rate, timeout and
    strategy default to the file's."""
    if fleet is not None:
        scenario = fleet.scenario
    spec = None
    if scenario is not None and robot in scenario.names:
        spec = scenario.robots[scenario.names.index(robot)]
    gains = scenario.gains if scenario is not None else Gains()
    control = scenario.control if scenario is not None else ControlGains()
    wiring = fleet.robot(robot) if fleet is not None else None
    pos = {"lo": 0.0, "hi": 1e9, "positive": True}
    params = [
        Param("robots", list(scenario.names) if scenario is not None else [],
              "every robot's name in a fixed order (the scenario's); '' = only this one",
              read_only=True, check=names_check, type_="string_array"),
        Param("radii", [float(r) for r in scenario.radii] if scenario is not None else [],
              "radius of each robot in `robots` order (default: all `radius`)",
              read_only=True, type_="double_array",
              check=lambda v: None if all(math.isfinite(r) and r > 0 for r in v)
              else "radii must be positive numbers"),
        Param("goal_x", float(spec.goal[0]) if spec else math.nan, "goal x in odom_frame (m)",
              lo=-conv.MAX_COORDINATE, hi=conv.MAX_COORDINATE, optional=True),
        Param("goal_y", float(spec.goal[1]) if spec else math.nan, "goal y in odom_frame (m)",
              lo=-conv.MAX_COORDINATE, hi=conv.MAX_COORDINATE, optional=True),
        *[Param(g, float(getattr(gains, g)), f"field gain {g}", **pos) for g in GAIN_NAMES],
        *[Param(g, float(getattr(control, g)), f"control gain {g}", **pos)
          for g in CONTROL_NAMES],
        Param("v_max", float(spec.v_max) if spec else 2.0, "max linear speed (m/s)", **pos),
        Param("w_max", float(spec.w_max) if spec else 2.0, "max angular speed (rad/s)", **pos),
        Param("radius", float(spec.radius) if spec else 1.0, "this robot's radius (m)",
              read_only=True, **pos),
        Param("neighbour_radius", 0.0, "only robots this close (m) enter the field; 0 = all",
              lo=0.0, hi=1e9),
        Param("robot_poses_topic", "", "PoseArray of every robot in `robots` order ('' = "
              "subscribe each neighbour's odometry; a fleet file's pose_source decides)",
              read_only=True),
        Param("neighbour_odom_topic", "/{name}/odom", "neighbour odometry topic pattern "
              "(a fleet file gives each robot's)", read_only=True, check=_format_check),
        Param("odom_topic", wiring.odom_topic if wiring else "odom", "own odometry topic",
              read_only=True),
        Param("cmd_vel_topic", fleet.planner_output(robot) if fleet else "cmd_vel",
              "command topic (the master's planner: cmd_vel_nav, filtered by the "
              "supervisor)", read_only=True),
        Param("goal_topic", "goal_pose", "run-time goal topic (PoseStamped in odom_frame)",
              read_only=True),
        Param("obstacles_topic", "/obstacles", "obstacle MarkerArray topic", read_only=True),
        Param("cmd_vel_stamped", wiring.stamped if wiring else False,
              "publish TwistStamped (stamped with the node's time), else Twist",
              read_only=True),
        Param("odom_frame", fleet.frame if fleet else "odom", "frame of goals and obstacles, "
              "and of odometry without a fleet file (with one: the fleet frame; each "
              "robot's odometry frame is the file's)", read_only=True),
        Param("odom_reliability", wiring.qos("odom") if wiring else "reliable",
              "QoS reliability of odometry subscriptions", read_only=True,
              choices=("reliable", "best_effort")),
        Param("control_rate", 1.0 / scenario.step if fleet and scenario else 20.0,
              "commands per second (without lockstep)", read_only=True, lo=0.0, hi=1000.0,
              positive=True),
        Param("odom_timeout", fleet.timeout if fleet else 0.5, "own and neighbour input "
              "older than this (s, node clock) -> zero command; 0 = never", lo=0.0,
              hi=3600.0),
        Param("odom_wall_timeout", 2.0, "no odometry for this many wall seconds -> zero "
              "command, even when the node clock (sim time) has stopped with a dead "
              "simulator; not in lockstep; 0 = never", lo=0.0, hi=3600.0),
        Param("lockstep", False, "one command per own odometry (for a lockstep simulator)",
              read_only=True),
        Param("strategy", fleet.planner_strategy() if fleet else _default_strategy(scenario),
              "escape strategy run in this planner: none, or one of "
              + ", ".join(strategies.planner_names()) + " (paper runs in the supervisor "
              "node)", read_only=True, choices=(strategies.NONE, *strategies.planner_names())),
        Param("wait_for_obstacles", True, "publish zero until the obstacles are known (a "
              "scenario's or fleet file's are; else the obstacles topic), said once",
              read_only=True),
        Param(MANAGED_PARAM, False, MANAGED_DESCRIPTION, read_only=True),
        *SCAN_PARAMS,
    ]
    return params


SCAN_PARAMS = [
    Param("obstacle_source", "markers", "where obstacles come from: markers (the "
          "obstacles topic, else the scenario's) or scan (a LaserScan only; robots "
          "known from odometry are still robots)", read_only=True,
          choices=("markers", "scan")),
    Param("scan_topic", "scan", "LaserScan topic (obstacle_source scan)", read_only=True),
    Param("scan_frame", "", "required frame_id of the scans ('' = any); the sensor is "
          "taken to be at the odometry pose, facing forward (no TF lookup)", read_only=True),
    Param("scan_reliability", "best_effort", "QoS reliability of the scan subscription "
          "(best_effort matches any driver)", read_only=True,
          choices=("reliable", "best_effort")),
    Param("scan_point_radius", 0.05, "radius (m) of the circle each kept return becomes",
          lo=0.0, hi=100.0, positive=True),
    Param("scan_selection", "minima", "minima: keep a return when no nearer one lies "
          "within scan_merge_distance (about one per surface); sectors: nearest return "
          "per angular sector", choices=("minima", "sectors")),
    Param("scan_merge_distance", 1.0, "minima: returns this close (m) count as one surface",
          lo=0.0, hi=1e3, positive=True),
    Param("scan_sectors", 90, "sectors: number of angular sectors", lo=1, hi=100000),
    Param("scan_max_points", 64, "at most this many returns (the nearest) enter the field",
          lo=1, hi=100000),
    Param("scan_neighbour_margin", 0.25, "returns within a known robot's radius plus "
          "this (m) are that robot, not obstacles (no double counting)", lo=0.0, hi=100.0),
]


class PlannerNode(Managed, Rejections, Node):
    """One robot's APF planner: subscribes, hands the inputs to :class:`PlannerLogic`,
    publishes what it returns. ``scenario`` (already loaded, e.g. by the bring-up, which
    then parses the file once for all planners) stands in for reading the parameter's file;
    ``fleet`` likewise for the ``fleet`` parameter's."""

    def __init__(self, *, node_name: str = "planner", namespace: str | None = None,
                 parameter_overrides=None, context=None, scenario=None,
                 fleet: FleetConfig | None = None) -> None:
        Node.__init__(self, node_name, namespace=namespace, context=context,
                      parameter_overrides=parameter_overrides or [])
        head = declare(self, head_params(_namespace_basename(self.get_namespace())))
        self.robot = head["robot"]
        fleet, scenario = fleet_and_scenario(self, head, fleet, scenario)
        if fleet is not None and self.robot not in fleet.names:
            raise ParameterError(f"{self.get_fully_qualified_name()}: robot {self.robot!r} "
                                 f"is not in the fleet file {fleet.source} "
                                 f"({', '.join(fleet.names)}); run it with -r __ns:=/NAME "
                                 "or -p robot:=NAME")
        self.fleet, self.scenario = fleet, scenario
        self.p = p = declare(self, planner_params(scenario, self.robot, fleet),
                             self._on_param)
        self._init_rejections()
        self.logic = self._make_logic()
        self.cmd_pub = None
        self._init_managed(bool(p[MANAGED_PARAM]))

    # -- the logic -----------------------------------------------------------------------

    def _make_logic(self) -> PlannerLogic:
        p, fleet, scenario = self.p, self.fleet, self.scenario
        names = list(p["robots"]) or [self.robot]
        if self.robot not in names:
            raise ParameterError(f"{self.get_fully_qualified_name()}: robot {self.robot!r} "
                                 f"is not in robots {names}; run it with -r __ns:=/NAME "
                                 "or -p robot:=NAME")
        n, me = len(names), names.index(self.robot)
        radii = list(p["radii"]) or [p["radius"]] * n
        if len(radii) != n:
            raise ParameterError(f"{self.get_fully_qualified_name()}: radii has {len(radii)} "
                                 f"values for {n} robots")
        radii[me] = p["radius"]
        strategy = p["strategy"]
        if strategy != strategies.NONE and (scenario is None or list(scenario.names) != names):
            raise ParameterError(f"{self.get_fully_qualified_name()}: strategy {strategy!r} "
                                 "needs the scenario of the fleet (its robots, goals and "
                                 "limits)")
        a_max = 1.0
        if scenario is not None and self.robot in scenario.names:
            a_max = scenario.robots[scenario.names.index(self.robot)].a_max
        if fleet is not None:
            wirings = [fleet.robot(name) for name in names]
            config = PlannerConfig(
                names=tuple(names), me=me, frame=fleet.frame,
                pose_source=fleet.pose_source,  # type: ignore[arg-type]
                odom_frames=tuple(w.odom_frame for w in wirings),
                origins=(np.array([w.odom_origin for w in wirings])
                         if fleet.pose_source == "odom" else None),
                neighbour_timeout=p["odom_timeout"],
                unknown_neighbour=fleet.unknown_neighbour,  # type: ignore[arg-type]
                labels={"odom": tuple(w.odom_topic for w in wirings),
                        "pose": tuple(w.pose_topic for w in wirings),
                        "poses": (fleet.poses_topic,), "obstacles": (fleet.source,)},
                **self._common_config(p, a_max, strategy, scenario))
            self.odom_topics = [w.odom_topic for w in wirings]
        else:
            config = PlannerConfig(
                names=tuple(names), me=me, frame=p["odom_frame"],
                pose_source="poses" if p["robot_poses_topic"] else "odom",
                neighbour_timeout=p["odom_timeout"],
                labels={"obstacles": (p["obstacles_topic"],)},
                **self._common_config(p, a_max, strategy, scenario))
            self.odom_topics = [p["odom_topic"] if i == me
                                else p["neighbour_odom_topic"].format(name=name)
                                for i, name in enumerate(names)]
        goal = ((p["goal_x"], p["goal_y"]) if math.isfinite(p["goal_x"])
                and math.isfinite(p["goal_y"]) else None)
        gains, control, limits = self._gains(n)
        clock = self.get_clock()
        return PlannerLogic(
            config, radii=radii, gains=gains, control=control, limits=limits, goal=goal,
            obstacles=scenario.obstacles if scenario is not None else None,
            neighbour_radius=p["neighbour_radius"], scan=self._scan_settings(),
            clock=lambda: clock.now().nanoseconds * 1e-9, wall=time.monotonic,
            notes=_NodeNotes(self))

    @staticmethod
    def _common_config(p, a_max: float, strategy: str, scenario) -> dict:
        # a planner feeding the supervisor (cmd_vel_nav) leaves the governor to it: it
        # governs after its boost, as the headless step does (governing twice differs)
        feeds_supervisor = p["cmd_vel_topic"].rstrip("/").rsplit("/", 1)[-1] == "cmd_vel_nav"
        govern = (scenario is not None and strategy == strategies.NONE
                  and list(scenario.names) == list(p["robots"]) and not feeds_supervisor)
        return {"govern": govern,
                "lockstep": bool(p["lockstep"]), "odom_timeout": p["odom_timeout"],
                "wall_timeout": p["odom_wall_timeout"], "period": 1.0 / p["control_rate"],
                "a_max": a_max, "wait_for_obstacles": bool(p["wait_for_obstacles"]),
                "scan_source": p["obstacle_source"] == "scan", "strategy": strategy,
                "scenario": scenario}

    def _gains(self, n: int) -> tuple[Gains, ControlGains, Limits]:
        p = self.p
        inf = np.full(n, np.inf)
        return (Gains(**{g: p[g] for g in GAIN_NAMES}),
                ControlGains(**{g: p[g] for g in CONTROL_NAMES}),
                Limits(np.full(n, p["v_max"]), np.full(n, p["w_max"]), inf, inf))

    def _scan_settings(self) -> ScanSettings:
        p = self.p
        return ScanSettings(point_radius=p["scan_point_radius"], selection=p["scan_selection"],
                            merge_distance=p["scan_merge_distance"],
                            sectors=int(p["scan_sectors"]), max_points=int(p["scan_max_points"]),
                            neighbour_margin=p["scan_neighbour_margin"])

    def _on_param(self, name: str, value) -> None:
        self.p[name] = value
        logic = getattr(self, "logic", None)
        if logic is None:
            return
        if name in GAIN_NAMES + CONTROL_NAMES + ("v_max", "w_max", "neighbour_radius"):
            logic.set_gains(*self._gains(logic.config.n), self.p["neighbour_radius"])
        elif name in ("goal_x", "goal_y"):
            x, y = self.p["goal_x"], self.p["goal_y"]
            if math.isfinite(x) and math.isfinite(y):
                logic.set_goal(x, y)
        elif name.startswith("scan_"):
            logic.scan_settings = self._scan_settings()

    # -- lifecycle: configure = the endpoints --------------------------------------------

    def on_configure_node(self) -> None:
        p, logic, fleet = self.p, self.logic, self.fleet
        c = logic.config
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import Odometry
        from visualization_msgs.msg import MarkerArray

        self.qos = QosWatch(self, f"{self.get_fully_qualified_name()}: qos")
        wiring = fleet.robot(self.robot) if fleet is not None else None
        self.cmd_pub = self.qos.create_publisher(
            conv.twist_type(bool(p["cmd_vel_stamped"])), p["cmd_vel_topic"],
            wiring.qos("cmd_vel") if wiring else "reliable")
        base = wiring.base_frame if wiring else f"{self.robot}/base_link"
        self.cmd_encoder = conv.CommandEncoder(bool(p["cmd_vel_stamped"]), base)
        odom_qos = QoSProfile(depth=10, reliability=(
            ReliabilityPolicy.BEST_EFFORT if p["odom_reliability"] == "best_effort"
            else ReliabilityPolicy.RELIABLE))
        subs = []
        # raw: decoding the few fields used from CDR is ~10x cheaper than rclpy's messages
        for i, topic in enumerate(self.odom_topics):
            if i != c.me and c.pose_source in ("poses", "mocap"):
                continue
            qos = (profile(fleet.robot(c.names[i]).qos("odom"), topic) if fleet is not None
                   and i != c.me else odom_qos)
            subs.append(self.qos.create_subscription(
                Odometry, topic, lambda data, i=i: self._on_odom(i, data), qos, raw=True))
        if c.pose_source in ("poses", "mocap"):
            topic = fleet.poses_topic if fleet is not None else p["robot_poses_topic"]
            qos = fleet.poses_qos if fleet is not None else "reliable"
            subs.append(self.qos.create_subscription(PoseArray, topic, self._on_poses, qos,
                                                     raw=True))
        if c.pose_source == "localization":
            from geometry_msgs.msg import PoseWithCovarianceStamped

            assert fleet is not None
            for i, name in enumerate(c.names):
                w = fleet.robot(name)
                subs.append(self.qos.create_subscription(
                    PoseWithCovarianceStamped, w.pose_topic,
                    lambda msg, i=i: self._on_fix(i, msg), w.qos("pose")))
        subs.append(self.qos.create_subscription(PoseStamped, p["goal_topic"], self._on_goal,
                                                 "reliable"))
        if c.scan_source:
            from sensor_msgs.msg import LaserScan

            subs.append(self.qos.create_subscription(LaserScan, p["scan_topic"], self._on_scan,
                                                     p["scan_reliability"]))
        elif fleet is None:  # a fleet's obstacles are its file's
            subs.append(self.qos.create_subscription(MarkerArray, p["obstacles_topic"],
                                                     self._on_obstacles, LATCHED))
        self._subs = subs
        self.timer = (None if c.lockstep
                      else self.create_timer(1.0 / p["control_rate"], self._on_timer))
        # a steady-clock watchdog: with use_sim_time a dead simulator also stops /clock, so
        # the control timer (node clock) stops firing and odom_timeout never elapses
        from rclpy.clock import Clock, ClockType

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall_timer = (None if c.lockstep else self.create_timer(
            1.0 / p["control_rate"], self._on_wall_watch, clock=steady))
        self._report_timer = self.create_timer(REPORT_AFTER, self._report, clock=steady)
        self.diagnostics = DiagnosticsPublisher(self, self.health)
        goal = logic.goal
        where = f"goal ({goal[0]:g}, {goal[1]:g})" if goal is not None else "no goal yet"
        rate = "lockstep" if c.lockstep else "{:g} Hz".format(p["control_rate"])
        if c.strategy != strategies.NONE:
            rate = f"strategy {c.strategy}, {rate}"
        source = (f"fleet {fleet.source}, poses from {fleet.pose_source} in {fleet.frame}"
                  if fleet is not None else f"frame {c.frame}")
        self.get_logger().info(
            f"{self.robot}: {where}, {c.n} robots configured ({', '.join(c.names)}), "
            f"{source}, {rate} on {self.cmd_pub.topic_name} "
            f"({conv.twist_type(bool(p['cmd_vel_stamped'])).__name__}); what is received "
            f"is reported in {REPORT_AFTER:g} s")
        if (fleet is not None and c.strategy != fleet.planner_strategy()
                and fleet.supervisor_filters):
            sup = fleet.scenario.supervisor.strategy
            self.get_logger().warning(
                f"{self.robot}: strategy {c.strategy} overrides fleet {fleet.source}'s, "
                f"whose supervisor still runs {sup} on the master's commands: both act on "
                f"the master. To run {c.strategy} alone, set supervisor: {{strategy: "
                f"{c.strategy}}} in the fleet file")

    def on_deactivate_node(self) -> None:
        if self.cmd_pub is not None:
            self._publish(0.0, 0.0, None)

    def on_cleanup_node(self) -> None:
        for timer in (getattr(self, "timer", None), getattr(self, "_wall_timer", None),
                      getattr(self, "_report_timer", None)):
            if timer is not None:
                self.destroy_timer(timer)
        self.timer = self._wall_timer = self._report_timer = None
        for sub in getattr(self, "_subs", []):
            self.destroy_subscription(sub)
        self._subs = []
        if getattr(self, "diagnostics", None) is not None:
            self.diagnostics.destroy()
            self.diagnostics = None
        if self.cmd_pub is not None:
            self.destroy_publisher(self.cmd_pub)
            self.cmd_pub = None

    # -- inputs: decode, hand to the logic, publish what it answers ----------------------

    def _odom_frame(self, i: int) -> str:
        frames = self.logic.config.odom_frames
        return frames[i] if frames is not None else self.logic.config.frame

    def _on_odom(self, i: int, data: bytes) -> None:
        try:
            o = conv.odometry_from_cdr(data, self._odom_frame(i))
        except conv.BadMessage as exc:
            self.logic.reject("odom", i, str(exc))
            return
        self._answer(self.logic.on_odometry(i, Pose(o.stamp_ns, o.frame_id, o.x, o.y, o.yaw)))

    def _on_fix(self, i: int, msg) -> None:
        try:
            stamp, x, y, yaw = conv.pose_with_covariance_values(msg, self.logic.config.frame)
        except conv.BadMessage as exc:
            self.logic.reject("pose", i, str(exc))
            return
        self._answer(self.logic.on_fix(i, Pose(stamp, self.logic.config.frame, x, y, yaw)))

    def _on_poses(self, data: bytes) -> None:
        c = self.logic.config
        try:
            stamp, frame, pose = conv.pose_array_from_cdr(data)
            conv.check_frame(frame, c.frame, "robot poses")
            if len(pose) != c.n:
                raise conv.BadMessage(f"robot poses: {len(pose)} poses for {c.n} robots")
        except conv.BadMessage as exc:
            self.logic.reject("poses", -1, str(exc))
            return
        self._answer(self.logic.on_poses(stamp, pose))

    def _on_goal(self, msg) -> None:
        try:
            x, y = conv.goal_values(msg, self.logic.config.frame)
        except conv.BadMessage as exc:
            self._reject("goal_pose", str(exc))
            return
        self.logic.set_goal(x, y)

    def _on_obstacles(self, msg) -> None:
        try:
            obstacles = conv.markers_to_obstacles(msg, self.logic.config.frame)
        except conv.BadMessage as exc:
            self._reject("obstacles", f"{exc}; keeping the previous obstacles")
            return
        self._answer(self.logic.on_obstacles(obstacles))

    def _on_scan(self, msg) -> None:
        try:
            scan = conv.scan_values(msg, self.p["scan_frame"] or None)
        except conv.BadMessage as exc:
            self._reject("scan", f"{exc}; keeping the previous scan")
            return
        self._answer(self.logic.on_scan(scan))

    # -- commands ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        self._answer(self.logic.tick())

    def _on_wall_watch(self) -> None:
        self._answer(self.logic.wall_tick())

    def _answer(self, cmd: Command | None) -> None:
        if cmd is None:
            return
        # (cmd.repeat: the simulator sent our odometry again, so it has no answer from us:
        # the answer given is sent again)
        self._publish(cmd.v, cmd.w, cmd.stamp_ns)

    def _publish(self, v: float, w: float, stamp: int | None) -> None:
        """One command; zero while the node is not active (lifecycle). TwistStamped carries
        ``stamp`` (the sample answered in lockstep), else the node's current time."""
        if self.cmd_pub is None:
            return
        if not self.active:
            v = w = 0.0
        if stamp is None or stamp < 0:
            stamp = self.get_clock().now().nanoseconds
        self.cmd_pub.publish(self.cmd_encoder.encode(v, w, stamp))
        self.commands_sent += 1

    def _report(self) -> None:
        """Once, a few seconds after start: what was actually received."""
        if self._report_timer is not None:
            self.destroy_timer(self._report_timer)
            self._report_timer = None
        self.get_logger().info(f"{self.robot}: received after {REPORT_AFTER:g} s: "
                               f"{self.logic.received_report()}")

    def health(self) -> list[HealthStatus]:
        """The logic's statuses plus the QoS watch's (for /diagnostics)."""
        return [*self.logic.health(self.get_fully_qualified_name()), self.qos.health()]

    # -- the logic's state, for tests and tools ------------------------------------------

    commands_sent = 0

    @property
    def pose(self) -> np.ndarray:
        return self.logic.pose

    @property
    def me(self) -> int:
        return self.logic.me

    @property
    def names(self) -> list[str]:
        return list(self.logic.config.names)

    @property
    def goal(self) -> np.ndarray | None:
        return self.logic.goal

    @property
    def obstacles(self) -> Obstacles | None:
        return self.logic.obstacles

    @property
    def scan(self):
        return self.logic.scan

    @property
    def scan_stamp(self) -> int:
        return self.logic.scan_stream.stamp

    @property
    def own_stamp(self) -> int:
        return self.logic.odom[self.logic.me].stamp

    @property
    def gains(self) -> Gains:
        return self.logic.gains

    @property
    def limits(self) -> Limits:
        return self.logic.limits

    @property
    def radii(self) -> np.ndarray:
        return self.logic.radii

    @property
    def strategy(self) -> str:
        return self.logic.config.strategy

    @property
    def controller(self):
        return self.logic.controller

    @property
    def boosted_stamps(self) -> set[int]:
        return self.logic.boosted_stamps

    def scan_obstacles(self) -> Obstacles:
        return self.logic.scan_obstacles()

    def command(self) -> tuple[float, float]:
        cmd = self.logic.command()
        return cmd.v, cmd.w


class _NodeNotes:
    """The logic's notes into the node's log (rejections counted and throttled)."""

    def __init__(self, node: PlannerNode) -> None:
        self.node = node

    def info(self, text: str) -> None:
        self.node.get_logger().info(text)

    def warn(self, text: str) -> None:
        self.node.get_logger().warning(text)

    def reject(self, key: str, reason: str) -> None:
        self.node._reject(key, reason)

def _namespace_basename(namespace: str) -> str:
    base = namespace.rstrip("/").rsplit("/", 1)[-1]
    return base or "robot"


def main(argv: Sequence[str] | None = None) -> int:
    """``planner`` executable: one PlannerNode (use ``--ros-args -r __ns:=/NAME``)."""
    from apf_multi.nodes import run_main

    return run_main(lambda: [PlannerNode()], argv, help_text)


if __name__ == "__main__":
    raise SystemExit(main())
