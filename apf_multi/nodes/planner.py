"""APF planner node: one per robot, a drop-in velocity source over cmd_vel.

Run it namespaced, e.g. ``planner --ros-args -r __ns:=/robot1 -p scenario:=case2.yaml``.

Inputs: its own ``odom`` (nav_msgs/Odometry), its neighbours' poses (``/robot_poses``
PoseArray when ``robot_poses_topic`` is set, else every other robot's ``/{name}/odom``),
the obstacles (``/obstacles`` MarkerArray) and a goal at run time (``goal_pose``
PoseStamped in ``odom_frame``, e.g. RViz's 2D Goal Pose). Output: ``cmd_vel`` (Twist, or
TwistStamped stamped with the odometry it answers).

The command is :func:`apf_multi.core.runner.plan` over the robots this planner knows, in the
fixed ``robots`` order with its own row active, so it equals the headless runner's row. A
robot within ``goal_tolerance`` of its goal stops (latched until a new goal).

Escape strategies (``strategy``, default: the scenario's ``supervisor.strategy`` when the
supervisor is enabled and the registry runs it in planners,
:func:`apf_multi.core.strategies.planner_names`: ``vmin_all``, ``vortex`` and
``vortex_follow``) run here, in every robot's planner, as
:meth:`apf_multi.core.fleet.FleetController.step` over the whole fleet (the poses it
receives, the scenario's goals for the other robots, its own goal) keeping its own row, so a
lockstep run equals the headless one; ``neighbour_radius`` is not used then. ``paper``
belongs to the supervisor node; ``none`` is plain APF.

Timing: at ``control_rate`` Hz from the latest inputs; with ``lockstep``, exactly one
command per own odometry message instead, computed once the neighbour poses of that same
time are in (so a lockstep simulator run is deterministic). Odometry older than
``odom_timeout`` (receipt time on the node clock; a negative age, the clock gone back, counts
as stale) -> zero command, said once; also after ``odom_wall_timeout`` wall seconds without
odometry (with use_sim_time a dead simulator stops /clock and so the node clock). Odometry
stamped before the last one used is dropped (late, out of order); a step back of a second or
more is a time reset (a restarted simulation): the stamps are forgotten and it is used.

Bad input (NaN, infinity, huge values, a goal or obstacles in another frame, an empty
obstacle list) is dropped with a throttled warning. An empty MarkerArray keeps the last
valid obstacles: "no markers" is what a crashed or misconfigured publisher sends, and
driving as if the walls had vanished is the dangerous reading; a world with no obstacles
is one DELETEALL marker (what the simulator publishes for it).

Lidar input (``obstacle_source: scan``): obstacles come only from a sensor_msgs/LaserScan on
``scan_topic`` (neither ``/obstacles`` nor the scenario's list is used). At each command the
latest scan's valid returns (finite, within [range_min, range_max]; inf/NaN = no return per
REP 117) are placed in the odom frame at the current odometry pose, returns that cannot
push (farther than rho0_obstacle + radius + scan_point_radius) or that lie on a known
robot's disc (radius + ``scan_neighbour_margin``; known = in ``robots`` and seen in
odometry / ``/robot_poses``, which repel with the robot gains) are dropped, and the rest
are reduced (``scan_selection`` ``minima``: about one return per surface, its nearest point,
as the core's field takes one repulsion per obstacle; ``sectors``: nearest per sector; at
most ``scan_max_points``) to circles of ``scan_point_radius`` for the core field (see
:mod:`apf_multi.core.scan`). Robots not known from odometry are then ordinary obstacles
(obstacle gains). A malformed scan (non-finite angles or limits, zero increment, a range
count that does not match the angles, ...) is dropped with a throttled warning. In lockstep
the planner also waits for the scan of the sample it answers when one is due.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from apf_multi.core import strategies
from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains
from apf_multi.core.fleet import FleetController, goal_distances, plan, scenario_fleet
from apf_multi.core.geometry import Obstacles
from apf_multi.nodes import Rejections
from apf_multi.nodes import conversions as conv
from apf_multi.nodes.params import Param, declare, load_scenario_param, names_check, ros_name

REWIND_NS = 1_000_000_000  # an odometry stamp this much older than the last: time restarted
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


def planner_params(node: Node, scenario, robot: str) -> list[Param]:
    """The planner's parameters, with defaults from ``scenario`` (or the core's)."""
    spec = None
    if scenario is not None and robot in scenario.names:
        spec = scenario.robots[scenario.names.index(robot)]
    gains = scenario.gains if scenario is not None else Gains()
    control = scenario.control if scenario is not None else ControlGains()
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
              "subscribe each neighbour's odometry)", read_only=True),
        Param("neighbour_odom_topic", "/{name}/odom", "neighbour odometry topic pattern",
              read_only=True, check=_format_check),
        Param("odom_topic", "odom", "own odometry topic", read_only=True),
        Param("cmd_vel_topic", "cmd_vel", "command topic (the master's planner: "
              "cmd_vel_nav, filtered by the supervisor)", read_only=True),
        Param("goal_topic", "goal_pose", "run-time goal topic (PoseStamped)", read_only=True),
        Param("obstacles_topic", "/obstacles", "obstacle MarkerArray topic", read_only=True),
        Param("cmd_vel_stamped", False, "publish TwistStamped (else Twist)", read_only=True),
        Param("odom_frame", "odom", "frame of odometry, goals and obstacles", read_only=True),
        Param("odom_reliability", "reliable", "QoS reliability of odometry subscriptions",
              read_only=True, choices=("reliable", "best_effort")),
        Param("control_rate", 20.0, "commands per second (without lockstep)",
              read_only=True, lo=0.0, hi=1000.0, positive=True),
        Param("odom_timeout", 0.5, "odometry older than this (s, node clock) -> zero "
              "command; 0 = never", lo=0.0, hi=3600.0),
        Param("odom_wall_timeout", 2.0, "no odometry for this many wall seconds -> zero "
              "command, even when the node clock (sim time) has stopped with a dead "
              "simulator; not in lockstep; 0 = never", lo=0.0, hi=3600.0),
        Param("lockstep", False, "one command per own odometry (for a lockstep simulator)",
              read_only=True),
        Param("strategy", _default_strategy(scenario), "escape strategy run in this "
              "planner: none, or one of " + ", ".join(strategies.planner_names()) + " (paper "
              "runs in the supervisor node)", read_only=True,
              choices=(strategies.NONE, *strategies.planner_names())),
        Param("wait_for_obstacles", True, "publish zero until the obstacles are known (from "
              "the scenario or the obstacles topic)", read_only=True),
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


class PlannerNode(Rejections, Node):
    """One robot's APF planner. ``scenario`` (already loaded, e.g. by the bring-up, which
    then parses the file once for all planners) stands in for reading the parameter's file."""

    def __init__(self, *, node_name: str = "planner", namespace: str | None = None,
                 parameter_overrides=None, context=None, scenario=None) -> None:
        super().__init__(node_name, namespace=namespace, context=context,
                         parameter_overrides=parameter_overrides or [])
        head = declare(self, [
            Param("scenario", "", "scenario YAML for defaults (goal, gains, limits, robots, "
                  "obstacles until /obstacles arrives); '' = none", read_only=True),
            Param("robot", _namespace_basename(self.get_namespace()),
                  "this robot's name (default: the namespace's last part)", read_only=True,
                  check=ros_name),
        ])
        self.robot = head["robot"]
        if scenario is None:
            scenario = load_scenario_param(head["scenario"])
        self.scenario = scenario
        p = declare(self, planner_params(self, scenario, self.robot), self._on_param)
        self.p = p
        names = list(p["robots"]) or [self.robot]
        if self.robot not in names:
            from apf_multi.nodes.params import ParameterError
            raise ParameterError(f"{self.get_fully_qualified_name()}: robot {self.robot!r} "
                                 f"is not in robots {names}")
        self.names = names
        self.n = n = len(names)
        self.me = names.index(self.robot)
        radii = list(p["radii"]) or [p["radius"]] * n
        if len(radii) != n:
            from apf_multi.nodes.params import ParameterError
            raise ParameterError(f"{self.get_fully_qualified_name()}: radii has {len(radii)} "
                                 f"values for {n} robots")
        self.radii = np.array(radii, dtype=float)
        self.radii[self.me] = p["radius"]
        self.frame = p["odom_frame"]
        self.lockstep = bool(p["lockstep"])
        self.stamped = bool(p["cmd_vel_stamped"])
        self._rebuild_gains()

        self.goal: np.ndarray | None = None
        if math.isfinite(p["goal_x"]) and math.isfinite(p["goal_y"]):
            self.goal = np.array([p["goal_x"], p["goal_y"]])
        self.active = True
        # a planner-side strategy's fleet state (see _new_controller)
        self.controller: FleetController | None = None
        self.strategy = p["strategy"]
        self.boosted_stamps: set[int] = set()  # samples at which the strategy boosted it
        if self.strategy != "none":
            if scenario is None or list(scenario.names) != names:
                from apf_multi.nodes.params import ParameterError
                raise ParameterError(f"{self.get_fully_qualified_name()}: strategy "
                                     f"{self.strategy!r} needs the scenario of the fleet "
                                     f"(its robots, goals and limits)")
            self._new_controller()
        self.obstacles: Obstacles | None = scenario.obstacles if scenario is not None else None
        self.wait_for_obstacles = bool(p["wait_for_obstacles"])
        self.scan_source = p["obstacle_source"] == "scan"
        self.scan: conv.ScanValues | None = None  # the latest valid scan
        self.scan_stamp = -1
        self.scan_period = -1  # ns between the last two scans (-1: not known yet)
        if self.scan_source:
            self.obstacles = None  # known once the first scan is in

        # Poses of every robot in `names` order; scenario starts until messages come.
        self.pose = np.zeros((n, 3))
        self.seen = np.zeros(n, dtype=bool)
        self.stamps = np.full(n, -1, dtype=np.int64)
        if scenario is not None:
            for i, name in enumerate(names):
                if name in scenario.names:
                    self.pose[i] = scenario.starts[scenario.names.index(name)]
                    self.seen[i] = True
        self.seen[self.me] = False  # own pose only from odometry
        self.snapshot_stamp = -1
        self.own_stamp = -1
        self.prev_own_stamp = -1
        self.own_received: float | None = None  # node-clock seconds
        self.own_wall: float | None = None  # time.monotonic() of the last own odometry
        self.pending: int | None = None  # lockstep: stamp of the odometry to answer
        self.stale_said = False
        self._init_rejections()
        self.commands_sent = 0

        reliability = (ReliabilityPolicy.BEST_EFFORT if p["odom_reliability"] == "best_effort"
                       else ReliabilityPolicy.RELIABLE)
        odom_qos = QoSProfile(depth=10, reliability=reliability)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import Odometry
        from visualization_msgs.msg import MarkerArray

        self.cmd_pub = self.create_publisher(conv.twist_type(self.stamped), p["cmd_vel_topic"],
                                             reliable)
        self.cmd_encoder = conv.CommandEncoder(self.stamped, f"{self.robot}/base_link")
        # raw: decoding the few fields used from CDR is ~10x cheaper than rclpy's messages
        self.create_subscription(Odometry, p["odom_topic"], self._on_own_odom, odom_qos,
                                 raw=True)
        if p["robot_poses_topic"]:
            self.create_subscription(PoseArray, p["robot_poses_topic"], self._on_poses,
                                     reliable, raw=True)
        else:
            for i, name in enumerate(names):
                if i != self.me:
                    self.create_subscription(
                        Odometry, p["neighbour_odom_topic"].format(name=name),
                        lambda data, i=i: self._on_neighbour(i, data), odom_qos, raw=True)
        self.create_subscription(PoseStamped, p["goal_topic"], self._on_goal, reliable)
        if self.scan_source:
            from sensor_msgs.msg import LaserScan

            scan_qos = QoSProfile(depth=5, reliability=(
                ReliabilityPolicy.BEST_EFFORT if p["scan_reliability"] == "best_effort"
                else ReliabilityPolicy.RELIABLE))
            self.create_subscription(LaserScan, p["scan_topic"], self._on_scan, scan_qos)
        else:
            self.create_subscription(MarkerArray, p["obstacles_topic"], self._on_obstacles,
                                     LATCHED)
        self.timer = (None if self.lockstep
                      else self.create_timer(1.0 / p["control_rate"], self._on_timer))
        # a steady-clock watchdog: with use_sim_time a dead simulator also stops /clock, so
        # the control timer (node clock) stops firing and odom_timeout never elapses
        from rclpy.clock import Clock, ClockType
        self._wall_timer = (None if self.lockstep else self.create_timer(
            1.0 / p["control_rate"], self._on_wall_watch,
            clock=Clock(clock_type=ClockType.STEADY_TIME)))
        where = (f"goal ({self.goal[0]:g}, {self.goal[1]:g})" if self.goal is not None
                 else "no goal yet")
        rate = "lockstep" if self.lockstep else "{:g} Hz".format(p["control_rate"])
        if self.strategy != "none":
            rate = f"strategy {self.strategy}, {rate}"
        self.get_logger().info(
            f"{self.robot}: {where}, {n} robots known, {rate} on "
            f"{self.cmd_pub.topic_name} ({conv.twist_type(self.stamped).__name__})")

    # -- parameters -----------------------------------------------------------------------

    def _rebuild_gains(self) -> None:
        p = self.p
        self.gains = Gains(**{g: p[g] for g in GAIN_NAMES})
        if getattr(self, "controller", None) is not None:
            self.controller.gains = self.gains
        self.control = ControlGains(**{g: p[g] for g in CONTROL_NAMES})
        n = self.n
        inf = np.full(n, np.inf)
        self.limits = Limits(np.full(n, p["v_max"]), np.full(n, p["w_max"]), inf, inf)
        self.neighbour_radius = p["neighbour_radius"]

    def _on_param(self, name: str, value) -> None:
        self.p[name] = value
        if name in GAIN_NAMES + CONTROL_NAMES + ("v_max", "w_max", "neighbour_radius"):
            self._rebuild_gains()
        elif name in ("goal_x", "goal_y"):
            x, y = self.p["goal_x"], self.p["goal_y"]
            if math.isfinite(x) and math.isfinite(y):
                self._set_goal(x, y)

    # -- inputs ---------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_own_odom(self, data: bytes) -> None:
        try:
            o = conv.odometry_from_cdr(data, self.frame)
        except conv.BadMessage as exc:
            self._reject("odom", str(exc))
            return
        if o.stamp_ns < self.own_stamp:
            if self.own_stamp - o.stamp_ns < REWIND_NS:
                self._reject("odom", f"out of order (stamp {o.stamp_ns} ns after "
                                     f"{self.own_stamp} ns)")
                return
            self._reject("odom time", f"time jumped back by "
                                      f"{(self.own_stamp - o.stamp_ns) * 1e-9:.3f} s (a "
                                      "restarted simulation?): resetting the stamps")
            self.stamps[:] = -1
            self.snapshot_stamp = self.own_stamp = -1
            self.scan_stamp = -1
            self.pending = None
        self.pose[self.me] = (o.x, o.y, o.yaw)
        self.prev_own_stamp = self.own_stamp
        self.own_stamp = o.stamp_ns
        self.own_received = self._now()
        self.own_wall = time.monotonic()
        if self.stale_said:
            self.stale_said = False
            self.get_logger().info("odometry is back")
        if self.lockstep:
            self.pending = o.stamp_ns  # a newer sample supersedes an unanswered one
            self._try_answer()

    def _on_neighbour(self, i: int, data: bytes) -> None:
        try:
            o = conv.odometry_from_cdr(data, self.frame)
        except conv.BadMessage as exc:
            self._reject(f"{self.names[i]} odom", str(exc))
            return
        if 0 <= self.stamps[i] - o.stamp_ns < REWIND_NS and o.stamp_ns != self.stamps[i]:
            self._reject(f"{self.names[i]} odom", "out of order")
            return
        self.pose[i] = (o.x, o.y, o.yaw)
        self.seen[i] = True
        self.stamps[i] = o.stamp_ns
        if self.pending is not None:
            self._try_answer()

    def _on_poses(self, data: bytes) -> None:
        try:
            stamp, frame, pose = conv.pose_array_from_cdr(data)
            conv.check_frame(frame, self.frame, "robot poses")
            if len(pose) != self.n:
                raise conv.BadMessage(f"robot poses: {len(pose)} poses for {self.n} robots")
        except conv.BadMessage as exc:
            self._reject("robot_poses", str(exc))
            return
        own = self.pose[self.me].copy()
        self.pose[:] = pose
        self.pose[self.me] = own
        self.seen[:] = True
        self.seen[self.me] = False
        self.snapshot_stamp = stamp
        if self.pending is not None:
            self._try_answer()

    def _on_goal(self, msg) -> None:
        try:
            x, y = conv.goal_values(msg, self.frame)
        except conv.BadMessage as exc:
            self._reject("goal_pose", str(exc))
            return
        self._set_goal(x, y)

    def _set_goal(self, x: float, y: float) -> None:
        same = self.goal is not None and self.goal[0] == x and self.goal[1] == y
        self.goal = np.array([x, y], dtype=float)
        self.active = True
        if self.controller is not None and not same:
            self._new_controller()  # a new goal is a new run of the strategy
        self.get_logger().info(f"new goal ({x:g}, {y:g})")

    def _on_obstacles(self, msg) -> None:
        try:
            obstacles = conv.markers_to_obstacles(msg, self.frame)
        except conv.BadMessage as exc:
            self._reject("obstacles", f"{exc}; keeping the previous obstacles")
            return
        self.obstacles = obstacles
        if self.pending is not None:
            self._try_answer()

    def _on_scan(self, msg) -> None:
        try:
            scan = conv.scan_values(msg, self.p["scan_frame"] or None)
        except conv.BadMessage as exc:
            self._reject("scan", f"{exc}; keeping the previous scan")
            return
        if self.scan_stamp >= 0 and scan.stamp_ns > self.scan_stamp:
            self.scan_period = scan.stamp_ns - self.scan_stamp
        self.scan = scan
        self.scan_stamp = scan.stamp_ns
        if self.obstacles is None:
            self.obstacles = Obstacles()  # "known": command() builds them from the scan
        if self.pending is not None:
            self._try_answer()

    def _scan_ready(self, stamp: int) -> bool:
        """Lockstep: is the scan of ``stamp`` in, when one is due? The next scan is expected
        one scan period after the last (the odometry period until two scans came); a scan
        stream that missed its due time does not block."""
        if self.scan_stamp >= stamp:
            return True
        prev = self.prev_own_stamp
        period = self.scan_period if self.scan_period > 0 else (
            stamp - prev if prev >= 0 else 0)
        due = self.scan_stamp + period
        # no scan yet: wait_for_obstacles (checked before) decides whether to wait for one
        return stamp < due or due <= prev if self.scan_stamp >= 0 else True

    def scan_obstacles(self) -> Obstacles:
        """The latest scan's kept returns as small circles around the current odometry pose,
        without the returns on known robots' discs (those repel as robots)."""
        if self.scan is None:
            return Obstacles()
        p = self.p
        others = np.flatnonzero(self.seen)
        radius = self.radii[self.me]
        return conv.scan_to_obstacles(
            self.scan, self.pose[self.me], p["scan_point_radius"],
            use_range=self.gains.rho0_obstacle + radius + p["scan_point_radius"],
            neighbours=self.pose[others, :2],
            neighbour_radii=self.radii[others] + p["scan_neighbour_margin"],
            mode=p["scan_selection"], merge_distance=p["scan_merge_distance"],
            sectors=int(p["scan_sectors"]), max_points=int(p["scan_max_points"]))

    # -- commands -------------------------------------------------------------------------

    def _neighbours_ready(self, stamp: int) -> bool:
        """Lockstep: are the other robots' poses of ``stamp`` in? Only streams that kept up
        with the previous sample are waited for (a dead neighbour does not block)."""
        prev = self.prev_own_stamp
        if self.p["robot_poses_topic"]:
            return self.snapshot_stamp >= stamp or self.snapshot_stamp < prev or prev < 0
        others = np.flatnonzero(self.seen)
        alive = others[self.stamps[others] >= prev] if prev >= 0 else others[:0]
        return bool(np.all(self.stamps[alive] >= stamp))

    def _try_answer(self) -> None:
        stamp = self.pending
        if stamp is None or not self._neighbours_ready(stamp):
            return
        if self.wait_for_obstacles and self.obstacles is None:
            return
        if self.scan_source and not self._scan_ready(stamp):
            return
        self.pending = None
        v, w = self.command()
        self._publish(v, w, stamp)

    def _on_timer(self) -> None:
        if self.own_received is None:
            self._publish(0.0, 0.0, None)
            return
        timeout = self.p["odom_timeout"]
        age = self._now() - self.own_received
        if timeout > 0 and not 0.0 <= age <= timeout:  # negative: the clock went back
            self._stop_stale(f"odometry is stale ({age:.2f} s > odom_timeout {timeout:g} s)")
            return
        v, w = self.command()
        self._publish(v, w, self.own_stamp)

    def _on_wall_watch(self) -> None:
        timeout = self.p["odom_wall_timeout"]
        if self.own_wall is None or timeout <= 0:
            return
        age = time.monotonic() - self.own_wall
        if age <= timeout:
            return
        self._stop_stale(f"no odometry for {age:.2f} wall s (odom_wall_timeout {timeout:g} s; "
                         "the simulator or /clock may be gone)")

    def _stop_stale(self, why: str) -> None:
        """Publish zero for stale odometry, saying why once (until odometry is back)."""
        if not self.stale_said:
            self.stale_said = True
            self.get_logger().warning(f"{why}: publishing zero")
        self._publish(0.0, 0.0, self.own_stamp)

    def _publish(self, v: float, w: float, stamp: int | None) -> None:
        self.cmd_pub.publish(self.cmd_encoder.encode(
            v, w, stamp if stamp is not None and stamp >= 0 else 0))
        self.commands_sent += 1

    def command(self) -> tuple[float, float]:
        """The APF command at the current inputs (zero without goal, odometry, obstacles,
        or once at the goal)."""
        if self.goal is None or self.own_stamp < 0:
            return 0.0, 0.0
        if self.obstacles is None and self.wait_for_obstacles:
            return 0.0, 0.0
        own = self.pose[self.me]
        dx, dy = own[0] - self.goal[0], own[1] - self.goal[1]
        if self.active and math.sqrt(dx * dx + dy * dy) <= self.control.goal_tolerance:
            self.active = False
            self.get_logger().info(f"reached goal ({self.goal[0]:g}, {self.goal[1]:g})")
        if not self.active:
            return 0.0, 0.0
        if self.controller is not None:
            return self._fleet_command()
        use = self.seen.copy()
        use[self.me] = True
        if self.neighbour_radius > 0:
            d = self.pose[:, :2] - own[:2]
            use &= d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self.neighbour_radius ** 2
        idx = np.flatnonzero(use)
        me = int(np.searchsorted(idx, self.me))
        pose = self.pose[idx]
        goals = pose[:, :2].copy()
        goals[me] = self.goal
        active = np.zeros(len(idx), dtype=bool)
        active[me] = True
        lim = self.limits
        limits = Limits(lim.v_max[idx], lim.w_max[idx], lim.a_max[idx], lim.alpha_max[idx])
        obstacles = self.scan_obstacles() if self.scan_source else self.obstacles
        v, w = plan(pose, goals, self.radii[idx], obstacles or Obstacles(), self.gains,
                    self.control, limits, active)
        return float(v[me]), float(w[me])


    def _new_controller(self) -> None:
        """Fresh strategy state for the fleet (also on a new goal)."""
        assert self.scenario is not None
        fleet = replace(scenario_fleet(self.scenario), radii=self.radii)
        self.controller = FleetController(fleet, self.strategy,
                                          self.scenario.supervisor.params(self.strategy))
        self.controller.gains = self.gains
        self.fleet_goals = self.scenario.goals.copy()
        self.fleet_active = np.ones(self.n, dtype=bool)

    def _fleet_command(self) -> tuple[float, float]:
        """The strategy's command: one fleet step over every robot, own row kept."""
        me, ctl = self.me, self.controller
        assert ctl is not None
        goals = self.fleet_goals
        goals[me] = self.goal
        distance = goal_distances(self.pose, goals)
        self.fleet_active &= distance > self.control.goal_tolerance
        ctl.set_obstacles((self.scan_obstacles() if self.scan_source else self.obstacles)
                          or Obstacles())
        t = self.own_stamp * 1e-9
        if self.lockstep:  # sample k of the simulator: the runner's time is k * step
            step = self.scenario.step
            t = round(self.own_stamp / round(step * 1e9)) * step
        ctl.control, ctl.limits = self.control, self.limits
        # speeds: unused by the planner strategies (their rules read poses and goals only)
        out = ctl.step(t, self.pose, goals, self.fleet_active, distance=distance)
        if out.boosted[me]:
            self.boosted_stamps.add(self.own_stamp)
        return float(out.v[me]), float(out.w[me])


def _namespace_basename(namespace: str) -> str:
    base = namespace.rstrip("/").rsplit("/", 1)[-1]
    return base or "robot"


def main(argv: Sequence[str] | None = None) -> int:
    """``planner`` executable: one PlannerNode (use ``--ros-args -r __ns:=/NAME``)."""
    from apf_multi.nodes import run_main

    return run_main(lambda: [PlannerNode()], argv)


if __name__ == "__main__":
    raise SystemExit(main())
