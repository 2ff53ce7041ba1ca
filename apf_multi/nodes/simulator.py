"""Kinematic simulator node: N unicycle robots of a scenario over ROS 2.

Per robot NAME (scenario order) it subscribes ``NAME/cmd_vel`` (Twist, or TwistStamped with
``cmd_vel_stamped``) and ``NAME/goal_pose`` (to know when a robot is done), and publishes
``NAME/odom`` every step; it publishes ``/clock``, the obstacles once on ``/obstacles``
(transient local: latched) and, with ``publish_robot_poses``, every robot's pose in one
``/robot_poses`` PoseArray per step, so a planner needs one subscription for all its
neighbours instead of N-1.

Stepping, recording and the end are :class:`apf_multi.core.runner.Simulation`, the loop the
headless runner drives (speed and acceleration limits, unicycle, who is under way, the
:class:`~apf_multi.core.trace.Trace`), so :func:`apf_multi.core.metrics.summarize` gives
comparable numbers.

Stepping:

* ``real_time_factor > 0``: one step every ``step / real_time_factor`` wall seconds, with the
  latest command of each robot; a robot whose last command is older than ``cmd_timeout``
  (sim time) is commanded to stop, like a real base's watchdog.
* ``real_time_factor = 0``, lockstep: after publishing sample k the simulator waits until
  every robot has answered it (TwistStamped: a command stamped with sample k's time; Twist:
  any command received after sample k went out), then steps at once. After
  ``lockstep_timeout`` wall seconds it steps anyway and says which robots did not answer;
  every ``lockstep_resend`` seconds before that it publishes the sample again (a message
  lost on a connection still matching), and then waits for a Twist robot's answer to each
  copy it sent (up to ``lockstep_resend`` more), so that no copy is taken for the next
  sample's answer. The order of one step is the headless runner's, so
  a lockstep run reproduces it.

With ``publish_scan`` it also publishes a simulated sensor_msgs/LaserScan per robot on
``NAME/scan`` every ``1 / scan_rate`` sim seconds (whole steps), before that sample's
odometry: ``scan_beams`` beams over 360 deg from -pi relative to the heading, frame
``NAME/base_link``, each range the distance from the robot centre to the nearest obstacle
surface or other robot disc (:func:`apf_multi.core.scan.simulate_scans`), +inf (REP 117)
beyond ``scan_range_max``, as Stage's ranger does.

With ``fleet`` (a fleet file, :mod:`apf_multi.fleet`) it simulates that fleet's robots
as they would appear: each robot's odometry on its fleet topic, in its odometry frame
relative to its ``odom_origin`` (child: its base frame), its commands on its cmd_vel topic
(Twist or TwistStamped, the file's reliability), and the fleet's pose source in the fleet
frame, stamped like that sample's odometry and published before it: ``localization``, one
geometry_msgs/PoseWithCovarianceStamped per robot on its pose topic (as AMCL's
``amcl_pose``); ``mocap``, the PoseArray on the poses topic. Goals, obstacles and
``/robot_poses`` are in the fleet frame.

Before the first sample it waits (at most ``startup_timeout`` wall seconds) until every
``odom`` has a subscriber and every ``cmd_vel`` a publisher, so no planner misses sample 0.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from apf_multi.core.frames import yaw_to_quaternion
from apf_multi.core.metrics import RunSummary, summarize
from apf_multi.core.runner import Base, Simulation
from apf_multi.core.scan import beam_angles, simulate_scans
from apf_multi.core.scenario import Scenario
from apf_multi.core.trace import Trace
from apf_multi.fleet import se2
from apf_multi.fleet.fleetfile import FleetConfig
from apf_multi.nodes import Rejections
from apf_multi.nodes import conversions as conv
from apf_multi.nodes.params import Param, declare, load_scenario_param
from apf_multi.wire import odometry as wire_odometry
from apf_multi.wire.names import ROBOT_POSES_TOPIC, base_frame

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

PARAMS = [
    Param("scenario", "", "scenario YAML file ('' = the package's config/case2.yaml)",
          read_only=True),
    Param("real_time_factor", 1.0, "sim seconds per wall second; 0 = lockstep", lo=0.0,
          hi=1000.0, read_only=True),
    Param("lockstep_timeout", 2.0, "lockstep: wall seconds to wait for every robot's "
          "command before stepping anyway", lo=0.0, hi=3600.0, positive=True),
    Param("lockstep_resend", 1.0, "lockstep: wall seconds without every answer after which "
          "the current sample is published again (a message lost while a connection was "
          "still matching must not stall the run); again each period until "
          "lockstep_timeout; 0 = never", lo=0.0, hi=3600.0),
    Param("startup_timeout", 30.0, "wall seconds to wait for every robot's planner before "
          "the first sample (0 = do not wait)", lo=0.0, hi=3600.0, read_only=True),
    Param("startup_wait_for", [], "nodes (e.g. /recorder; a relative name is in this "
          "node's namespace) that must also "
          "subscribe to every robot's odometry before the first sample (a recorder in its "
          "own process would miss the first samples otherwise)", read_only=True,
          type_="string_array"),
    Param("startup_settle", 0.5, "wall seconds between 'every planner matched' and the "
          "first sample (lets both ends of each connection finish matching: a publisher "
          "sees the match before its subscriber does)", lo=0.0,
          hi=60.0, read_only=True),
    Param("cmd_timeout", 0.5, "a robot with no command for this long (sim s) stops; 0 = "
          "never", lo=0.0, hi=3600.0),
    Param("cmd_vel_stamped", False, "cmd_vel is geometry_msgs/TwistStamped (else Twist)",
          read_only=True),
    Param("odom_frame", "odom", "world-fixed frame of odometry, goals and obstacles",
          read_only=True),
    Param("publish_robot_poses", True, "publish /robot_poses (PoseArray, scenario order)",
          read_only=True),
    Param("fleet", "", "fleet file (config/fleets/*.yaml) to simulate instead of a scenario: "
          "its robots on its topics (odometry, cmd_vel Twist or TwistStamped, QoS), frames "
          "(odometry relative to each odom_origin) and pose source (localization: NAME's "
          "pose topic, PoseWithCovarianceStamped; mocap: the poses topic, PoseArray; both in "
          "the fleet frame)", read_only=True),
    Param("exit_when_done", True, "finish when every robot is at its goal or at duration"),
    Param("duration", 0.0, "sim seconds to run; 0 = the scenario's duration", lo=0.0,
          hi=1e7, read_only=True),
    Param("publish_scan", False, "publish a simulated sensor_msgs/LaserScan per robot on "
          "NAME/scan (frame NAME/base_link)", read_only=True),
    Param("scan_rate", 10.0, "scans per sim second (rounded to a whole number of steps, "
          "at most one per step)", lo=0.0, hi=1000.0, positive=True, read_only=True),
    Param("scan_beams", 360, "beams per scan, evenly over 360 deg from -pi", lo=1,
          hi=100000, read_only=True),
    Param("scan_range_max", 30.0, "range (m) beyond which a beam reads +inf (no return)",
          lo=0.0, hi=1e6, positive=True, read_only=True),
]


@dataclass(frozen=True)
class SimulatedRobot:
    """The topics and frames of one simulated robot."""

    odom_topic: str
    cmd_vel_topic: str
    stamped: bool  # cmd_vel is TwistStamped
    cmd_vel_reliability: ReliabilityPolicy
    odom_frame: str
    base_frame: str
    odom_origin: tuple[float, float, float]  # odom_frame's pose in the world frame
    pose_topic: str  # '' = none; else a PoseWithCovarianceStamped per sample


def wiring(scenario: Scenario, p: dict, fleet: FleetConfig | None) -> list[SimulatedRobot]:
    """Per robot: the scenario's defaults (``NAME/odom``, ``NAME/cmd_vel``, every odometry
    in ``odom_frame``), or what ``fleet`` says its robots use."""
    if fleet is None:
        reliable = ReliabilityPolicy.RELIABLE
        return [SimulatedRobot(f"{name}/odom", f"{name}/cmd_vel", bool(p["cmd_vel_stamped"]),
                               reliable, p["odom_frame"], base_frame(name), (0.0, 0.0, 0.0),
                               "") for name in scenario.names]
    return [SimulatedRobot(
        r.odom_topic, r.cmd_vel_topic, r.stamped,
        ReliabilityPolicy.BEST_EFFORT if r.qos("cmd_vel") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        r.odom_frame, r.base_frame, tuple(r.odom_origin),
        r.pose_topic if fleet.pose_source == "localization" else "")
        for r in (fleet.robot(name) for name in scenario.names)]


LIVE_PARAMS = {"lockstep_timeout": float, "lockstep_resend": float, "cmd_timeout": float,
               "exit_when_done": bool}
"""The parameters that may change while the simulator runs (the node's attribute of the same
name follows each), with their conversion."""


class SimulatorNode(Rejections, Node):
    """The simulator. ``scenario`` (an already loaded Scenario) overrides the parameter;
    ``remappings`` (``(from, to)`` topic names) apply to this node only, as ``-r`` would."""

    def __init__(self, *, node_name: str = "simulator", namespace: str | None = None,
                 parameter_overrides=None, context=None, scenario: Scenario | None = None,
                 remappings: Sequence[tuple[str, str]] = (),
                 fleet: FleetConfig | None = None) -> None:
        cli_args = ["--ros-args", *(a for old, new in remappings for a in ("-r", f"{old}:={new}"))]
        super().__init__(node_name, namespace=namespace, context=context,
                         parameter_overrides=parameter_overrides or [],
                         cli_args=cli_args if remappings else None)
        p = declare(self, PARAMS, self._on_param)
        if fleet is None and p["fleet"]:
            from apf_multi.fleet import load_fleet

            fleet = load_fleet(p["fleet"])
        self.fleet = fleet
        self.scenario = (fleet.scenario if fleet is not None
                         else scenario or load_scenario_param(p["scenario"], default=True))
        s = self.scenario
        self.rtf = float(p["real_time_factor"])
        self.lockstep = self.rtf == 0.0
        self.lockstep_timeout = float(p["lockstep_timeout"])
        self.lockstep_resend = float(p["lockstep_resend"])
        self.cmd_timeout = float(p["cmd_timeout"])
        self.exit_when_done = bool(p["exit_when_done"])
        self.names = s.names
        self.robots = wiring(s, p, fleet)
        # the world frame: goals, obstacles, /robot_poses, localization poses
        self.frame = fleet.frame if fleet is not None else p["odom_frame"]
        self.n = n = len(self.names)
        self.dt = s.step
        self.dt_ns = int(round(s.step * 1e9))
        duration = p["duration"] or s.duration
        self.steps = int(round(duration / self.dt))
        # the stepping loop of the headless runner; its trace has no v_nav (the planners'
        # commands before the supervisor are not seen here)
        self.sim = Simulation(s, steps=self.steps, record_nav=False)
        self.cmd_v = np.zeros(n)
        self.cmd_w = np.zeros(n)
        self.cmd_time = np.zeros(n)  # sim time each robot's last command arrived
        self.stale = np.zeros(n, dtype=bool)  # watchdog has stopped this robot
        self.answered = np.zeros(n, dtype=bool)
        # lockstep, per robot: copies of the current sample's odometry sent to it (1 + its
        # resends) and Twist answers heard (a planner answers each copy it gets; an
        # unstamped copy of an answer must not be taken for the next sample's)
        self.copies_sent = np.ones(n, dtype=np.int64)
        self.answers_heard = np.zeros(n, dtype=np.int64)
        self.unstamped = np.array([not r.stamped for r in self.robots], dtype=bool)
        self.cmd_count = np.zeros(n, dtype=np.int64)  # valid commands received per robot
        self.started = False
        self.finished = False
        self.finish_reason = ""
        self._init_rejections()
        self.lockstep_timeouts = 0
        self.lockstep_resends = 0  # samples published again for want of an answer
        self._resent_at = 0.0  # wall time the current sample was last (re)published
        self._wall_start = 0.0
        self._wall_end: float | None = None
        self._sample_wall = 0.0
        self._ready_since: float | None = None
        self._created = time.monotonic()
        self.startup_timeout = float(p["startup_timeout"])
        self.startup_settle = float(p["startup_settle"])
        namespace = self.get_namespace().rstrip("/")
        self.wait_for = [n if n.startswith("/") else f"{namespace}/{n}"
                         for n in map(str, p["startup_wait_for"])]
        self._setup_scans(p)

        self.clock_pub = self.create_publisher(_clock_type(), "/clock", RELIABLE)
        self.odom_pubs = [self.create_publisher(_odom_type(), r.odom_topic, RELIABLE)
                          for r in self.robots]
        self.odom_encoders = [wire_odometry.OdometryEncoder(r.odom_frame, r.base_frame)
                              for r in self.robots]
        # odometry is each robot's pose in its own odometry frame (None: the world frame)
        self.odom_origins = (None if fleet is None else
                             np.array([r.odom_origin for r in self.robots], dtype=float))
        self.cmd_subs = [
            self.create_subscription(conv.twist_type(r.stamped), r.cmd_vel_topic,
                                     lambda data, i=i: self._on_cmd(i, data),
                                     QoSProfile(depth=10, reliability=r.cmd_vel_reliability),
                                     raw=True)
            for i, r in enumerate(self.robots)]
        self.pose_pubs = [(i, self.create_publisher(_pose_cov_type(), r.pose_topic, RELIABLE))
                          for i, r in enumerate(self.robots) if r.pose_topic]
        self.goal_subs = [
            self.create_subscription(_goal_type(), f"{name}/goal_pose",
                                     lambda msg, i=i: self._on_goal(i, msg), RELIABLE)
            for i, name in enumerate(self.names)]
        poses_topic = fleet.poses_topic if fleet is not None else ROBOT_POSES_TOPIC
        self.poses_pub = (self.create_publisher(_pose_array_type(), poses_topic, RELIABLE)
                          if p["publish_robot_poses"] else None)
        self.obstacles_pub = self.create_publisher(_marker_array_type(), "/obstacles", LATCHED)
        self.obstacles_pub.publish(conv.obstacles_to_markers(
            s.obstacles, s.obstacle_specs, self.frame))
        self._clock_msg = _clock_type()()
        self.supervisor_boosts: int | None = None  # from /supervisor/status, if one runs
        self.supervisor_enabled = False  # ... and whether it applies the rule
        self.create_subscription(conv.status_type(), "/supervisor/status", self._on_status,
                                 RELIABLE)

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._steady = steady
        self._start_timer = self.create_timer(0.02, self._try_start, clock=steady)
        self._step_timer = None
        self._watch_timer = None
        self.get_logger().info(
            f"scenario {s.name!r} ({s.source}): {n} robots, step {self.dt} s, "
            f"{'lockstep' if self.lockstep else f'real-time factor {self.rtf:g}'}, "
            f"cmd_vel {'/'.join(sorted({_command_name(r.stamped) for r in self.robots}))}"
            + (f", fleet {fleet.source} (poses: {fleet.pose_source})" if fleet is not None
               else ""))

    # -- simulated lidar ------------------------------------------------------------------

    def _setup_scans(self, p: dict) -> None:
        """Publishers and reused messages of the simulated scans (publish_scan)."""
        self.scan_pubs: list = []
        self.scan_every = max(1, int(round(1.0 / (float(p["scan_rate"]) * self.dt))))
        if not p["publish_scan"]:
            return
        from sensor_msgs.msg import LaserScan

        self.scan_angles, inc = beam_angles(int(p["scan_beams"]))
        self.scan_range_max = float(p["scan_range_max"])
        self.scan_pubs = [self.create_publisher(LaserScan, f"{name}/scan", RELIABLE)
                          for name in self.names]
        self.scan_msgs = [conv.make_scan(f"{name}/base_link", float(self.scan_angles[0]), inc,
                                         len(self.scan_angles), 0.0, self.scan_range_max,
                                         self.scan_every * self.dt) for name in self.names]
        self.scans_published = 0

    def _publish_scans(self, pose: np.ndarray, t_ns: int) -> None:
        """Every robot's scan at ``pose`` (one vectorised ray cast), before its odometry."""
        ranges = simulate_scans(pose, self.scenario.radii, self.scenario.obstacles,
                                self.scan_angles, self.scan_range_max)
        for pub, msg, row in zip(self.scan_pubs, self.scan_msgs, ranges, strict=True):
            conv.fill_scan(msg, t_ns, row)
            pub.publish(msg)
        self.scans_published += 1

    # -- parameters -----------------------------------------------------------------------

    def _on_param(self, name: str, value) -> None:
        """A parameter set at run time: the attribute of the same name follows it."""
        convert = LIVE_PARAMS.get(name)
        if convert is not None:
            setattr(self, name, convert(value))
        if name == "exit_when_done" and value and self.started:
            self._check_end()

    # -- start-up -------------------------------------------------------------------------

    def graph_ready(self) -> bool:
        """Every robot's odometry has a matched subscriber and cmd_vel a matched publisher,
        and every ``startup_wait_for`` node subscribes to every odometry."""
        return (all(pub.get_subscription_count() > 0 for pub in self.odom_pubs)
                and all(sub.get_publisher_count() > 0 for sub in self.cmd_subs)
                and not self.absent_nodes())

    def absent_nodes(self) -> list[str]:
        """The ``startup_wait_for`` nodes not (yet) subscribed to every robot's odometry."""
        if not self.wait_for:
            return []
        subscribed = [{f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                       for i in self.get_subscriptions_info_by_topic(pub.topic_name)}
                      for pub in self.odom_pubs]
        return [n for n in self.wait_for if not all(n in names for names in subscribed)]

    def _try_start(self) -> None:
        now = time.monotonic()
        waited = now - self._created
        if self.startup_timeout > 0 and waited < self.startup_timeout:
            if not self.graph_ready():
                self._ready_since = None
                return
            if self._ready_since is None:
                self._ready_since = now
            if now - self._ready_since < self.startup_settle:
                return
        elif self.startup_timeout > 0 and not self.graph_ready():
            missing = [name for name, pub, sub in zip(self.names, self.odom_pubs,
                                                      self.cmd_subs, strict=True)
                       if pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0]
            absent = self.absent_nodes()
            self.get_logger().warning(
                f"starting without planners for {', '.join(missing) or '-'}"
                f"{' and without ' + ', '.join(absent) if absent else ''} after "
                f"{self.startup_timeout:g} s (startup_timeout)")
        self._start_timer.cancel()
        self.destroy_timer(self._start_timer)
        self.started = True
        self._wall_start = time.monotonic()
        if self.lockstep:
            period = max(0.005, min(0.05, self.lockstep_timeout / 4,
                                    self.lockstep_resend / 4 or math.inf))
            self._watch_timer = self.create_timer(period, self._lockstep_watch,
                                                  clock=self._steady)
        else:
            self._step_timer = self.create_timer(self.dt / self.rtf, self._advance,
                                                 clock=self._steady)
        self._publish_sample()

    # -- inputs ---------------------------------------------------------------------------

    def _on_cmd(self, i: int, data: bytes) -> None:
        try:
            v, w, stamp = conv.command_from_cdr(data, self.robots[i].stamped)
        except conv.BadMessage as exc:
            self._reject(self.robots[i].cmd_vel_topic, str(exc))
            return
        self.cmd_v[i] = v
        self.cmd_w[i] = w
        self.cmd_count[i] += 1
        self.cmd_time[i] = self.k * self.dt
        if self.stale[i]:
            self.stale[i] = False
            self.get_logger().info(f"{self.names[i]}: commands again")
        if not (self.lockstep and self.started) or self.finished:
            return
        if stamp is not None and stamp != self.k * self.dt_ns:
            return  # answers another sample
        if stamp is None:
            self.answers_heard[i] += 1
        elif self.answered[i]:
            return
        self.answered[i] = True
        self._step_if_answered()

    def _step_if_answered(self) -> None:
        """Lockstep: step once every robot has answered the sample, and every Twist robot
        the sample was sent to again has sent its copies too (one per copy it got), or
        ``lockstep_resend`` has passed since the last resend (a copy of the odometry lost
        as well): a copy that came after the step would be taken for the next answer."""
        if not self.answered.all():
            return
        copies_due = self.unstamped & (self.answers_heard < self.copies_sent)
        if copies_due.any() and time.monotonic() - self._resent_at < self.lockstep_resend:
            return
        self._advance()

    def _on_goal(self, i: int, msg) -> None:
        try:
            x, y = conv.goal_values(msg, self.frame)
        except conv.BadMessage as exc:
            self._reject(f"{self.names[i]}/goal_pose", str(exc))
            return
        self.sim.set_goal(i, (x, y))
        self.get_logger().info(f"{self.names[i]}: new goal ({x:g}, {y:g})")

    def _on_status(self, msg) -> None:
        try:
            values = conv.status_values(msg)
            self.supervisor_boosts = int(values["boosts"])
            self.supervisor_enabled = values.get("enabled", "true") == "true"
        except (conv.BadMessage, KeyError, ValueError) as exc:
            self._reject("/supervisor/status", f"no boosts count ({exc})")

    # -- stepping -------------------------------------------------------------------------

    def _lockstep_watch(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if now - self._sample_wall >= self.lockstep_timeout:
            missing = [self.names[i] for i in np.flatnonzero(~self.answered)]
            self.lockstep_timeouts += 1
            self._warn("lockstep", f"lockstep: no answer to t = {self.k * self.dt:.3f} s "
                                   f"within {self.lockstep_timeout:g} s from "
                                   f"{', '.join(missing)}; stepping without them "
                                   f"({self.lockstep_timeouts} so far)")
            self._advance()
        elif self.answered.all():
            self._step_if_answered()  # waiting only for copies of answers given
        elif self.lockstep_resend > 0 and now - self._resent_at >= self.lockstep_resend:
            self._resend()

    def _resend(self) -> None:
        """Publish the current sample again, the odometry only of the robots that have not
        answered: a reliable message is lost when it is sent before both ends of a new
        connection have matched (the planner -> supervisor link, say), and lockstep would
        otherwise wait for an answer that cannot come. A planner whose own odometry comes
        again sends the answer it gave again
        (:meth:`apf_multi.fleet.planner.PlannerLogic.on_odometry`: nothing computed twice),
        or answers without the neighbours' samples it still misses (they are not sent again);
        the robots that answered get no odometry again, so they send no copy that could be
        taken for the next sample's answer. A Twist robot's answer that was only slow then
        comes twice; the step waits for the copy (:meth:`_step_if_answered`)."""
        missing = np.flatnonzero(~self.answered)
        self.lockstep_resends += 1
        self.copies_sent[missing] += 1
        self._resent_at = time.monotonic()
        self._warn("lockstep resend", (
            f"lockstep: no answer to t = {self.k * self.dt:.3f} s from "
            f"{', '.join(self.names[i] for i in missing)} after "
            f"{self._resent_at - self._sample_wall:.1f} s: publishing the sample again "
            f"({self.lockstep_resends} resends so far)"))
        self._publish_state(missing)

    def _advance(self) -> None:
        """Apply the commands (after the watchdog), step the bases, publish the next sample."""
        if self.finished or not self.started:
            return
        t = self.k * self.dt
        v, w = self.cmd_v.copy(), self.cmd_w.copy()
        if self.cmd_timeout > 0:
            late = (t - self.cmd_time > self.cmd_timeout + 1e-9) & ~self.stale
            for i in np.flatnonzero(late):
                self.get_logger().warning(
                    f"{self.names[i]}: no cmd_vel for {self.cmd_timeout:g} s: stopping")
            self.stale |= late
            v[self.stale] = 0.0
            w[self.stale] = 0.0
        self.sim.step(v, w)
        self._publish_sample()

    def _publish_sample(self) -> None:
        """Sample k (recorded by the Simulation): /clock, /robot_poses, every odometry;
        check for the end."""
        self._publish_state()
        self._sample_wall = self._resent_at = time.monotonic()
        self.answered[:] = False
        self.copies_sent[:] = 1
        self.answers_heard[:] = 0
        self._check_end()

    def _publish_state(self, odometry_of: np.ndarray | None = None) -> None:
        """The current sample: /clock, the scans (when due), /robot_poses, every
        localization pose, and the odometry of ``odometry_of`` (robot indices; None: all)."""
        k = self.k
        t_ns = k * self.dt_ns
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_pub.publish(self._clock_msg)
        pose, v, w = self.base.pose, self.base.v, self.base.w
        if self.scan_pubs and k % self.scan_every == 0:
            self._publish_scans(pose, t_ns)
        if self.poses_pub is not None:
            self.poses_pub.publish(conv.pose_array_cdr(pose, t_ns, self.frame))
        odom = pose if self.odom_origins is None else se2.relative(self.odom_origins, pose)
        _, _, qz, qw = yaw_to_quaternion(odom[:, 2])
        rows = zip(self.odom_pubs, self.odom_encoders, odom[:, 0].tolist(),
                   odom[:, 1].tolist(), qz.tolist(), qw.tolist(), v.tolist(), w.tolist(),
                   strict=True)
        chosen = None if odometry_of is None else set(odometry_of.tolist())
        for i, (pub, enc, x, y, z_, w_, vv, ww) in enumerate(rows):
            if chosen is None or i in chosen:
                pub.publish(enc.encode(t_ns, x, y, z_, w_, vv, ww))
        for i, pub in self.pose_pubs:
            pub.publish(conv.make_pose_with_covariance(
                float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 2]), self.frame, t_ns))

    def _check_end(self) -> None:
        if self.finished or not self.exit_when_done:
            return
        if self.sim.end is not None:
            self._finish(self.sim.end)

    def _finish(self, reason: str) -> None:
        self.finished = True
        self.finish_reason = reason
        self._wall_end = time.monotonic()
        for timer in (self._step_timer, self._watch_timer):
            if timer is not None:
                timer.cancel()
        self.get_logger().info(f"finished at t = {self.k * self.dt:.2f} s: {reason}")

    # -- the run's state (the Simulation's) ------------------------------------------------

    @property
    def k(self) -> int:
        """The current sample."""
        return self.sim.k

    @property
    def base(self) -> Base:
        return self.sim.base

    @property
    def active(self) -> np.ndarray:
        """The robots still under way."""
        return self.sim.active

    @property
    def goals(self) -> np.ndarray:
        return self.sim.goals

    # -- results --------------------------------------------------------------------------

    @property
    def sim_time(self) -> float:
        return self.k * self.dt

    @property
    def wall_time(self) -> float:
        if not self.started:
            return 0.0
        end = self._wall_end if self._wall_end is not None else time.monotonic()
        return end - self._wall_start

    def measured_rtf(self) -> float:
        """Sim seconds per wall second since the first sample."""
        wall = self.wall_time
        return self.sim_time / wall if wall > 0 else 0.0

    def trace(self) -> Trace:
        """The samples so far, as the headless runner's Trace (boosted: all False; the
        supervisor's count comes separately)."""
        return self.sim.trace()

    def summary(self, supervisor: bool, boosts: int | None = None) -> RunSummary:
        """:func:`apf_multi.core.metrics.summarize` of the run (goals: the current ones)."""
        return summarize(self.trace(), self.scenario, supervisor, self.wall_time,
                         goals=self.goals, boosts=boosts)


def _command_name(stamped: bool) -> str:
    return "TwistStamped" if stamped else "Twist"


def _clock_type():
    from rosgraph_msgs.msg import Clock as ClockMsg

    return ClockMsg


def _odom_type():
    from nav_msgs.msg import Odometry

    return Odometry


def _goal_type():
    from geometry_msgs.msg import PoseStamped

    return PoseStamped


def _pose_cov_type():
    from geometry_msgs.msg import PoseWithCovarianceStamped

    return PoseWithCovarianceStamped


def _pose_array_type():
    from geometry_msgs.msg import PoseArray

    return PoseArray


def _marker_array_type():
    from visualization_msgs.msg import MarkerArray

    return MarkerArray
