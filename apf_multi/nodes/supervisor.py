"""Master supervisor node: the paper's non-minimum speed algorithm between the master's
planner and its base, Nav2-style (``/MASTER/cmd_vel_nav`` -> supervisor -> ``/MASTER/cmd_vel``).

Every command from the master's planner goes out at once; its linear speed passes through
:class:`apf_multi.core.supervisor.MasterSupervisor` with the master's distance to its goal
from ``/MASTER/odom`` (the odometry with the command's stamp when TwistStamped and still
held, else the latest). The rule is applied only while the master is driving (not yet
within ``goal_tolerance``: the headless runner's order) and ``enabled``; with stale master
odometry (older than ``odom_timeout``, receipt time) it stops boosting and passes the
planner's command through, saying so once. Odometry older than the last master sample
(by < 1 s) is dropped; a bigger step back (a restarted simulation) resets the stuck detector.
It runs ``paper`` only: for a scenario whose strategy runs in the planners (``vmin_all``,
``vortex``, ``vortex_follow``) ``enabled`` defaults to false, a pass-through relay.

If this node dies, nothing reaches ``/MASTER/cmd_vel`` any more and the base's watchdog (the
simulator's ``cmd_timeout``) stops the master: it stops, it does not fall back to the plain
planner command (test/faults/test_node_death.py).

It also follows every robot's odometry and goal to report, on ``/supervisor/status``
(diagnostic_msgs/DiagnosticArray, or std_msgs/String with JSON where that package is
missing), the keys master, enabled, boosting, boosts, done, stuck (names, by
:class:`apf_multi.core.supervisor.StuckDetector`) and reached (names).
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from apf_multi.core import strategies
from apf_multi.core.scenario import SupervisorSpec
from apf_multi.core.supervisor import (
    MasterSupervisor,
    ProgressTracker,
    StuckDetector,
    StuckParams,
)
from apf_multi.nodes import Rejections
from apf_multi.nodes import conversions as conv
from apf_multi.nodes.params import (
    Param,
    ParameterError,
    declare,
    load_scenario_param,
    names_check,
    ros_name,
)

STAMP_HISTORY = 16  # master odometry samples kept to match stamped commands
PROGRESS_STEP = 0.5  # m closer to the goal that counts as progress (status no_progress)


class SupervisorNode(Rejections, Node):
    """The master's supervisor (``scenario``: an already loaded one, as for the planner)."""

    def __init__(self, *, node_name: str = "supervisor", namespace: str | None = None,
                 parameter_overrides=None, context=None, scenario=None) -> None:
        super().__init__(node_name, namespace=namespace, context=context,
                         parameter_overrides=parameter_overrides or [])
        head = declare(self, [Param("scenario", "", "scenario YAML for defaults ('' = none)",
                                    read_only=True)])
        s = scenario if scenario is not None else load_scenario_param(head["scenario"])
        self.scenario = s
        m = s.master_index if s is not None else None
        master_default = s.names[m] if m is not None else "robot1"
        sup = s.supervisor if s is not None else SupervisorSpec()
        stuck = s.stuck if s is not None else StuckParams()
        pos = {"lo": 0.0, "hi": 1e9, "positive": True}
        p = declare(self, [
            Param("master", master_default, "the master robot's name", read_only=True,
                  check=ros_name),
            Param("robots", list(s.names) if s is not None else [], "every robot's name, for "
                  "the status ('' = the master only)", read_only=True, check=names_check,
                  type_="string_array"),
            Param("enabled", bool(sup.enabled and not strategies.get(sup.strategy).in_planners)
                  if s is not None else True,
                  "apply the non-minimum speed rule, else pass the command through "
                  "(default: the scenario's supervisor.enabled, false when its strategy "
                  "runs in the planners)"),
            Param("v_min", float(sup.v_min), "minimum master speed (m/s)", **pos),
            Param("d_min", float(sup.d_min), "the rule ends within this distance (m)", **pos),
            Param("goal_x", math.nan, "master goal x (default: the scenario's)",
                  lo=-conv.MAX_COORDINATE, hi=conv.MAX_COORDINATE, optional=True),
            Param("goal_y", math.nan, "master goal y (default: the scenario's)",
                  lo=-conv.MAX_COORDINATE, hi=conv.MAX_COORDINATE, optional=True),
            Param("goal_tolerance", float(s.control.goal_tolerance) if s else 0.5,
                  "a robot this close to its goal has reached it (m)", **pos),
            Param("odom_timeout", 0.5, "stale master odometry (s, node clock) -> stop "
                  "boosting; 0 = never", lo=0.0, hi=3600.0),
            Param("stuck_speed_fraction", float(stuck.speed_fraction), "stuck: |v| below this "
                  "fraction of v_max ...", lo=0.0, hi=1.0, positive=True),
            Param("stuck_window", float(stuck.window), "... for this long (s)", **pos),
            Param("progress_window", 30.0, "status key no_progress: robots that came no "
                  "PROGRESS_STEP closer to their goal for this long (sim s; e.g. jostled in a "
                  "crowd, never slow enough to count as stuck); 0 = off", lo=0.0, hi=1e6),
            Param("cmd_vel_stamped", False, "commands are TwistStamped (else Twist)",
                  read_only=True),
            Param("odom_frame", "odom", "frame of odometry and goals", read_only=True),
            Param("input_topic", "cmd_vel_nav", "the master planner's command, under /MASTER",
                  read_only=True),
            Param("output_topic", "cmd_vel", "the master base's command, under /MASTER",
                  read_only=True),
            Param("status_topic", "/supervisor/status", "status topic", read_only=True),
            Param("status_rate", 5.0, "status messages per second (node clock)", lo=0.0,
                  hi=1000.0, positive=True, read_only=True),
        ], self._on_param)
        self.p = p
        self.master = p["master"]
        names = list(p["robots"]) or [self.master]
        if self.master not in names:
            raise ParameterError(f"{self.get_fully_qualified_name()}: master {self.master!r} "
                                 f"is not in robots {names}")
        self.names = names
        self.n = n = len(names)
        self.mi = names.index(self.master)
        self.frame = p["odom_frame"]
        self.stamped = bool(p["cmd_vel_stamped"])
        self.goals = np.full((n, 2), np.nan)
        v_max = np.full(n, 2.0)
        if s is not None:
            for i, name in enumerate(names):
                if name in s.names:
                    j = s.names.index(name)
                    self.goals[i] = s.goals[j]
                    v_max[i] = s.robots[j].v_max
        if math.isfinite(p["goal_x"]) and math.isfinite(p["goal_y"]):
            self.goals[self.mi] = (p["goal_x"], p["goal_y"])
        self.rule = MasterSupervisor(p["v_min"], p["d_min"])
        self.detector = StuckDetector(StuckParams(p["stuck_speed_fraction"], p["stuck_window"]),
                                      v_max, p["d_min"])
        self.speed = np.zeros(n)
        self.position = np.full((n, 2), np.nan)
        self.reached = np.zeros(n, dtype=bool)
        self.stuck = np.zeros(n, dtype=bool)
        self.progress = ProgressTracker(n, PROGRESS_STEP)  # odometry stamps, s
        self.no_progress = np.zeros(n, dtype=bool)
        self.master_active = True
        self.master_received: float | None = None
        self.master_distance = math.nan
        self.distance_at: OrderedDict[int, float] = OrderedDict()
        self.boosting = False
        self.stale_said = False
        self._init_rejections()

        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        cmd_type = conv.twist_type(self.stamped)
        base = f"/{self.master}"
        # The output appears once the input has a publisher: a lockstep simulator waits for
        # a publisher on every cmd_vel, so it then waits for the whole chain, not just us.
        self._out_args = (cmd_type, f"{base}/{p['output_topic']}", reliable)
        self.out_pub = None
        self.in_sub = self.create_subscription(cmd_type, f"{base}/{p['input_topic']}",
                                               self._on_cmd, reliable, raw=True)
        self._chain_timer = self.create_timer(0.02, self._chain, clock=Clock(
            clock_type=ClockType.STEADY_TIME))
        for i, name in enumerate(names):
            self.create_subscription(Odometry, f"/{name}/odom",
                                     lambda data, i=i: self._on_odom(i, data), reliable,
                                     raw=True)
            self.create_subscription(PoseStamped, f"/{name}/goal_pose",
                                     lambda msg, i=i: self._on_goal(i, msg), reliable)
        self.status_msg_type = conv.status_type()
        self.status_pub = self.create_publisher(self.status_msg_type, p["status_topic"],
                                                reliable)
        self.create_timer(1.0 / p["status_rate"], self.publish_status)
        self.get_logger().info(
            f"master {self.master}: {base}/{p['input_topic']} -> {base}/{p['output_topic']}, "
            f"v_min {p['v_min']:g} m/s until within d_min {p['d_min']:g} m")

    def _chain(self) -> None:
        if self.in_sub.get_publisher_count() > 0:
            self._open_output()

    def _open_output(self) -> None:
        if self.out_pub is None:
            self.out_pub = self.create_publisher(*self._out_args)
        if self._chain_timer is not None:
            self.destroy_timer(self._chain_timer)
            self._chain_timer = None

    # -- parameters -----------------------------------------------------------------------

    def _on_param(self, name: str, value) -> None:
        self.p[name] = value
        if name == "v_min":
            self.rule.v_min = float(value)
        elif name == "d_min":
            self.rule.d_min = float(value)
            self.detector.d_min = float(value)
        elif name in ("goal_x", "goal_y"):
            x, y = self.p["goal_x"], self.p["goal_y"]
            if math.isfinite(x) and math.isfinite(y):
                self._set_goal(self.mi, x, y)
        elif name == "stuck_speed_fraction":
            self.detector.params = StuckParams(float(value), self.detector.params.window)
        elif name == "stuck_window":
            self.detector.params = StuckParams(self.detector.params.speed_fraction, float(value))

    # -- inputs ---------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, i: int, data: bytes) -> None:
        try:
            o = conv.odometry_from_cdr(data, self.frame)
        except conv.BadMessage as exc:
            self._reject(f"/{self.names[i]}/odom", str(exc))
            return
        self.position[i] = (o.x, o.y)
        self.speed[i] = o.v
        dx, dy = o.x - self.goals[i, 0], o.y - self.goals[i, 1]
        d = math.sqrt(dx * dx + dy * dy)  # as the core's goal_distances (hypot rounds apart)
        tol = self.p["goal_tolerance"]
        if d <= tol:
            self.reached[i] = True
        t = o.stamp_ns * 1e-9
        self.progress.update(t, np.float64(d), rows=i)
        window = self.p["progress_window"]
        self.no_progress[i] = bool(window > 0 and not self.reached[i]
                                   and self.progress.stalled(t)[i] > window)
        if i != self.mi:
            return
        last = next(reversed(self.distance_at), None)
        if last is not None and o.stamp_ns < last:
            if last - o.stamp_ns < 1_000_000_000:
                self._reject(f"/{self.names[i]}/odom", "out of order")
                return
            self._reject(f"/{self.names[i]}/odom time", "time jumped back (a restarted "
                         "simulation?): resetting the stuck detector")
            self.distance_at.clear()
            self.detector.reset()
        self.master_distance = d
        if d <= tol:
            self.master_active = False
        self.distance_at[o.stamp_ns] = d
        while len(self.distance_at) > STAMP_HISTORY:
            self.distance_at.popitem(last=False)
        self.master_received = self._now()
        if self.stale_said:
            self.stale_said = False
            self.get_logger().info("master odometry is back")
        distance = np.linalg.norm(self.position - self.goals, axis=1)
        known = np.isfinite(distance)
        stuck = self.detector.update(o.stamp_ns * 1e-9, self.speed,
                                     np.where(known, distance, 0.0))
        self.stuck = stuck & known

    def _on_goal(self, i: int, msg) -> None:
        try:
            x, y = conv.goal_values(msg, self.frame)
        except conv.BadMessage as exc:
            self._reject(f"/{self.names[i]}/goal_pose", str(exc))
            return
        self._set_goal(i, x, y)

    def _set_goal(self, i: int, x: float, y: float) -> None:
        self.goals[i] = (x, y)
        self.reached[i] = False
        self.progress.forget(i)
        self.no_progress[i] = False
        if i == self.mi:  # a new goal is a new run of the algorithm
            self.master_active = True
            self.rule.done = False
            self.distance_at.clear()
            self.detector.reset()

    def master_stale(self) -> bool:
        timeout = self.p["odom_timeout"]
        if self.master_received is None:
            return True
        # a negative age is a clock that went back (a restarted simulation): stale too
        return timeout > 0 and not 0.0 <= self._now() - self.master_received <= timeout

    def _on_cmd(self, data: bytes) -> None:
        try:
            v, w, stamp = conv.command_from_cdr(data, self.stamped)
        except conv.BadMessage as exc:
            self._reject(f"/{self.master}/{self.p['input_topic']}", str(exc))
            return
        enabled = bool(self.p["enabled"])
        driving = self.master_active and math.isfinite(self.goals[self.mi, 0])
        stale = enabled and driving and self.master_stale()
        if stale and not self.stale_said and self.master_received is not None:
            self.stale_said = True
            self.get_logger().warning("master odometry is stale: not boosting, "
                                      "passing the planner's command through")
        d = self.distance_at.get(stamp, self.master_distance) if stamp is not None \
            else self.master_distance
        v, boosted = self.rule.command(v, d, enabled=enabled, driving=driving and not stale)
        # the planner's message itself, its linear speed replaced when boosted
        out = conv.set_command_cdr(data, self.stamped, v) if boosted else data
        self._open_output()
        self.out_pub.publish(out)
        if boosted != self.boosting:
            self.boosting = boosted
            self.publish_status()

    # -- status ---------------------------------------------------------------------------

    def status(self) -> dict[str, str]:
        names = np.array(self.names)
        return {
            "master": self.master,
            "enabled": str(bool(self.p["enabled"])).lower(),
            "boosting": str(self.boosting).lower(),
            "boosts": str(self.rule.boosts),
            "done": str(self.rule.done).lower(),
            "stuck": ",".join(names[self.stuck]),
            "reached": ",".join(names[self.reached]),
            "no_progress": ",".join(names[self.no_progress]),
        }

    def publish_status(self) -> None:
        values = self.status()
        if self.status_msg_type.__name__ == "String":
            self.status_pub.publish(self.status_msg_type(data=json.dumps(values)))
            return
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus()
        st.name = "apf_multi: supervisor"
        st.hardware_id = self.master
        stuck = values["stuck"]
        st.level = DiagnosticStatus.WARN if stuck else DiagnosticStatus.OK
        st.message = ("stale master odometry" if self.stale_said else
                      "boosting" if self.boosting else "done" if self.rule.done else "watching")
        if stuck:
            st.message += f"; stuck: {stuck}"
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg.status = [st]
        self.status_pub.publish(msg)


def main(argv: Sequence[str] | None = None) -> int:
    """``supervisor`` executable: one SupervisorNode."""
    from apf_multi.nodes import run_main

    return run_main(lambda: [SupervisorNode()], argv)


if __name__ == "__main__":
    raise SystemExit(main())
