"""Master supervisor node: the paper's non-minimum speed algorithm between the master's
planner and its base, Nav2-style (``/MASTER/cmd_vel_nav`` -> supervisor -> the base's
``cmd_vel``). A thin node: it subscribes, calls :class:`apf_multi.fleet.supervisor.
SupervisorLogic` (every decision: the rule and its gate, freshness, out-of-order and rewound
stamps, inputs that never came, status) and publishes.

Wiring, one of:

* ``fleet:=FILE`` (a fleet file, :mod:`apf_multi.fleet.fleetfile`): the master, the robots,
  goals, gains and strategy, and for each robot its odometry topic, QoS, frame and where
  that frame sits in the fleet frame (``odom_origin``); the master's planner output
  (``FleetConfig.planner_output``) is read and the master's ``cmd_vel`` topic (Twist or
  TwistStamped, its QoS) written. Poses go into the fleet frame by the file's pose source:
  odometry composed with ``odom_origin``, localization (a ``PoseWithCovarianceStamped`` fix in
  the fleet frame places the odometry frame, as AMCL's ``map -> odom``; the odometry carries
  the pose on between fixes) or motion capture (one ``PoseArray``; speeds from odometry).
  When the fleet's strategy runs in the planners (or the supervisor is disabled) the
  master's planner drives its base itself and this node only watches and reports.
* ``scenario:=FILE`` or parameters: ``/NAME/odom`` in ``odom_frame``,
  ``/MASTER/{input_topic}`` -> ``/MASTER/{output_topic}``, reliable QoS (the simulator's).

Every command from the master's planner goes out at once (one out per one in, never a
burst); TwistStamped goes out stamped with this node's clock now. If this node dies, nothing
reaches the master's base any more and its watchdog stops it (test/faults/test_node_death.py).

Reports: ``/supervisor/status`` (diagnostic_msgs/DiagnosticArray, the keys of
:data:`apf_multi.wire.names.STATUS_KEYS`; level WARN and a message saying so when master
odometry or commands are missing or stale, or a robot is stuck), ``/diagnostics`` at 1 Hz
(master odometry, commands, the rule, the fleet, QoS), and the log: no master odometry or no
commands within ``silence`` s (wall), and every incompatible-QoS event naming topic and
policy (:mod:`apf_multi.nodes.qos`).

Lifecycle: ``managed:=true`` makes it a lifecycle node as Nav2's (:mod:`apf_multi.nodes.managed`):
configure creates the topics, activate relays; inactive, it sends zero for every command;
deactivate sends one zero.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from apf_multi.core import strategies
from apf_multi.core.scenario import SupervisorSpec
from apf_multi.core.supervisor import StuckParams
from apf_multi.fleet.fleetfile import FleetConfig
from apf_multi.fleet.health import HealthStatus, Level, status
from apf_multi.fleet.supervisor import (
    Placement,
    SupervisorConfig,
    SupervisorLogic,
    governor_for,
    output_stamp,
)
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
from apf_multi.nodes.qos import QosWatch
from apf_multi.wire.cdr import HEADER_SIZE, byte_order, split_stamp
from apf_multi.wire.names import STATUS_NAME, base_frame
from apf_multi.wire.poses import decode_pose_array, decode_pose_stamped
from apf_multi.wire.twist import CommandEncoder

CHECK_PERIOD = 0.1  # s, wall: how often the inputs' silence is looked at
REJECTED_RECENT = 10.0  # s, wall: rejected input this recent makes /diagnostics WARN


@dataclass(frozen=True)
class Wire:
    """Where one robot's pose and speed come from."""

    odom_topic: str
    odom_qos: str
    odom_frame: str
    origin: tuple[float, float, float]  # the odometry frame's pose in the fleet frame
    pose_topic: str = ""  # localization (PoseWithCovarianceStamped in the fleet frame)
    pose_qos: str = "reliable"


HEAD_PARAMS = [
    Param("scenario", "", "scenario YAML for defaults ('' = none)", read_only=True),
    Param("fleet", "", "fleet file: robots, topics, QoS, frames, goals, strategy "
          "('' = none; then scenario and the topic parameters)", read_only=True),
    Param(MANAGED_PARAM, False, MANAGED_DESCRIPTION, read_only=True),
]
"""The parameters read first: where the defaults of the others come from."""


def supervisor_params(s: Any, fleet: FleetConfig | None) -> list[Param]:
    """The supervisor's parameters, with defaults from scenario ``s`` (None: the core's)
    and ``fleet``."""
    m = s.master_index if s is not None else None
    master_default = s.names[m] if m is not None else "robot1"
    sup = s.supervisor if s is not None else SupervisorSpec()
    stuck = s.stuck if s is not None else StuckParams()
    pos = {"lo": 0.0, "hi": 1e9, "positive": True}
    enabled_default = (bool(sup.enabled and not strategies.get(sup.strategy).in_planners)
                       if s is not None else True)
    return [
        Param("master", master_default, "the master robot's name", read_only=True,
              check=ros_name),
        Param("robots", list(s.names) if s is not None else [], "every robot's name, for "
              "the status ('' = the master only)", read_only=True, check=names_check,
              type_="string_array"),
        Param("enabled", enabled_default,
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
        Param("odom_timeout", float(fleet.timeout) if fleet is not None else 0.5,
              "stale master odometry (s, node clock) -> stop boosting; 0 = never "
              "(default: the fleet's timeout, else 0.5)", lo=0.0, hi=3600.0),
        Param("silence", 1.0, "no master odometry or no command for this long (s, wall) "
              "is reported on the status and in the log", lo=0.05, hi=3600.0,
              read_only=True),
        Param("stuck_speed_fraction", float(stuck.speed_fraction), "stuck: |v| below this "
              "fraction of v_max ...", lo=0.0, hi=1.0, positive=True),
        Param("stuck_window", float(stuck.window), "... for this long (s)", **pos),
        Param("progress_window", 30.0, "status key no_progress: robots that came no "
              "PROGRESS_STEP closer to their goal for this long (sim s; e.g. jostled in a "
              "crowd, never slow enough to count as stuck); 0 = off", lo=0.0, hi=1e6),
        Param("cmd_vel_stamped", False, "commands are TwistStamped (else Twist; with "
              "fleet: the master's command type)", read_only=True),
        Param("odom_frame", "odom", "frame of odometry and goals (with fleet: the "
              "fleet's frames)", read_only=True),
        Param("input_topic", "cmd_vel_nav", "the master planner's command, under /MASTER "
              "(with fleet: the fleet's planner output)", read_only=True),
        Param("output_topic", "cmd_vel", "the master base's command, under /MASTER "
              "(with fleet: the master's cmd_vel topic)", read_only=True),
        Param("status_topic", "/supervisor/status", "status topic", read_only=True),
        Param("status_rate", 5.0, "status messages per second (node clock)", lo=0.0,
              hi=1000.0, positive=True, read_only=True),
    ]


def help_text(prog: str) -> str:
    """``supervisor -h``: the defaults without a scenario or fleet file."""
    from apf_multi.nodes import usage

    return usage(prog, "The master robot's supervisor: the paper's non-minimum speed rule "
                 "between the master's planner (input_topic) and its base (output_topic), "
                 "and the fleet's status. Defaults below are without a scenario or fleet "
                 "file, which give their own.",
                 [*HEAD_PARAMS, *supervisor_params(None, None)])


class SupervisorNode(Managed, Rejections, Node):
    """The master's supervisor (``scenario`` / ``fleet``: already loaded ones, for tests and
    the bring-up)."""

    def __init__(self, *, node_name: str = "supervisor", namespace: str | None = None,
                 parameter_overrides: Any = None, context: Any = None, scenario: Any = None,
                 fleet: FleetConfig | None = None) -> None:
        Node.__init__(self, node_name, namespace=namespace, context=context,
                      parameter_overrides=parameter_overrides or [])
        head = declare(self, HEAD_PARAMS)
        fleet, s = fleet_and_scenario(self, head, fleet, scenario)
        self.fleet, self.scenario = fleet, s
        if fleet is not None and fleet.master is None:
            raise ParameterError(f"{fleet.source}: robots: no robot is the master "
                                 "(master: true): nothing to supervise")
        p = declare(self, supervisor_params(s, fleet), self._on_param)
        self.p = p
        self.master = p["master"]
        names = list(p["robots"]) or [self.master]
        if self.master not in names:
            raise ParameterError(f"{self.get_fully_qualified_name()}: master {self.master!r} "
                                 f"is not in robots {names}")
        if fleet is not None:
            unknown = [n for n in [*names, self.master] if n not in fleet.names]
            if unknown:
                raise ParameterError(f"{self.get_fully_qualified_name()}: {unknown} not in "
                                     f"the fleet {fleet.source} ({', '.join(fleet.names)})")
        self.names = names
        self.n = len(names)
        self.mi = names.index(self.master)
        self._wire_up()
        self.logic: SupervisorLogic | None = None
        self._entities: list[Any] = []
        self._last_rejected = -math.inf
        self._init_rejections()
        self._init_managed(bool(head[MANAGED_PARAM]))

    # -- wiring from the fleet file or the parameters -----------------------------------

    def _wire_up(self) -> None:
        p, fleet, master = self.p, self.fleet, self.master
        if fleet is None:
            self.frame = p["odom_frame"]
            self.stamped = bool(p["cmd_vel_stamped"])
            self.pose_source = "odom"
            self.wires = [Wire(f"/{name}/odom", "reliable", self.frame, (0.0, 0.0, 0.0))
                          for name in self.names]
            self.input_topic = f"/{master}/{p['input_topic']}"
            self.output_topic = f"/{master}/{p['output_topic']}"
            self.cmd_qos = "reliable"
            self.cmd_frame = base_frame(master)
            self.poses_topic, self.poses_qos = "", "reliable"
            return
        self.frame = fleet.frame
        mw = fleet.robot(master)
        self.stamped = mw.stamped
        self.pose_source = fleet.pose_source
        self.wires = [Wire(w.odom_topic, w.qos("odom"), w.odom_frame, tuple(w.odom_origin),
                           w.pose_topic, w.qos("pose"))
                      for w in (fleet.robot(name) for name in self.names)]
        self.input_topic = fleet.planner_output(master)
        self.output_topic = mw.cmd_vel_topic
        self.cmd_qos = mw.qos("cmd_vel")
        self.cmd_frame = mw.base_frame
        self.poses_topic, self.poses_qos = fleet.poses_topic, fleet.poses_qos
        # the order of PoseArray poses is the fleet's robots' order
        self.pose_rows = [fleet.names.index(name) for name in self.names]

    @property
    def relay(self) -> bool:
        """False when the master's planner publishes on the base's topic itself."""
        return self.input_topic != self.output_topic

    def _config(self) -> SupervisorConfig:
        p, s = self.p, self.scenario
        goals = np.full((self.n, 2), np.nan)
        v_max = np.full(self.n, 2.0)
        if s is not None:
            for i, name in enumerate(self.names):
                if name in s.names:
                    j = s.names.index(name)
                    goals[i] = s.goals[j]
                    v_max[i] = s.robots[j].v_max
        if math.isfinite(p["goal_x"]) and math.isfinite(p["goal_y"]):
            goals[self.mi] = (p["goal_x"], p["goal_y"])
        pose_topic = {"odom": self.wires[self.mi].odom_topic,
                      "localization": self.wires[self.mi].pose_topic,
                      "mocap": self.poses_topic}.get(self.pose_source, "")
        return SupervisorConfig(
            tuple(self.names), self.master, goals, v_max, enabled=bool(p["enabled"]),
            v_min=p["v_min"], d_min=p["d_min"], goal_tolerance=p["goal_tolerance"],
            odom_timeout=p["odom_timeout"],
            stuck=StuckParams(p["stuck_speed_fraction"], p["stuck_window"]),
            progress_window=p["progress_window"], silence=p["silence"],
            pose_topic=pose_topic,
            pose_kind="odometry" if self.pose_source == "odom" else "pose",
            input_topic=self.input_topic, output_topic=self.output_topic, relay=self.relay,
            governor=governor_for(self.scenario, self.names))

    # -- lifecycle ------------------------------------------------------------------------

    def on_configure_node(self) -> None:
        from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.logic = SupervisorLogic(self._config(), self._now)
        self.placement = Placement([w.origin for w in self.wires],
                                   localized=self.pose_source == "localization")
        self.qos = QosWatch(self, f"{self.get_name()}: qos")
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        cmd_type = conv.twist_type(self.stamped)
        self.zero = CommandEncoder(self.stamped, self.cmd_frame)
        self.out_pub: Any = None
        self._chain_timer: Any = None
        add = self._entities.append
        if self.relay:
            self.in_sub = self.qos.create_subscription(cmd_type, self.input_topic, self._on_cmd,
                                                       self.cmd_qos, raw=True)
            add(self.in_sub)
            # The output appears once the input has a publisher: a lockstep simulator waits
            # for a publisher on every cmd_vel, so it then waits for the whole chain.
            self._chain_timer = self.create_timer(0.02, self._chain, clock=steady)
            add(self._chain_timer)
        for i, w in enumerate(self.wires):
            add(self.qos.create_subscription(
                Odometry, w.odom_topic, lambda data, i=i: self._on_odom(i, data), w.odom_qos,
                raw=True))
            if self.pose_source == "localization":
                add(self.qos.create_subscription(
                    PoseWithCovarianceStamped, w.pose_topic,
                    lambda data, i=i: self._on_pose(i, data), w.pose_qos, raw=True))
            add(self.create_subscription(PoseStamped, f"/{self.names[i]}/goal_pose",
                                         lambda msg, i=i: self._on_goal(i, msg),
                                         _reliable()))
        if self.pose_source == "mocap":
            add(self.qos.create_subscription(PoseArray, self.poses_topic, self._on_poses,
                                             self.poses_qos, raw=True))
        self.status_msg_type = conv.status_type()
        # transient local: a monitor started later still gets the current status at once
        self.status_pub = self.create_publisher(self.status_msg_type, self.p["status_topic"],
                                                _reliable(latched=True))
        add(self.status_pub)
        add(self.create_timer(1.0 / self.p["status_rate"], self.publish_status))
        add(self.create_timer(CHECK_PERIOD, self._check, clock=steady))
        self.diagnostics = DiagnosticsPublisher(self, self.health)
        add(self.diagnostics.timer)
        add(self.diagnostics.pub)
        chain = (f"{self.input_topic} -> {self.output_topic}" if self.relay else
                 f"watching only ({self.input_topic} is the base's topic: the planners run "
                 f"the strategy {self.scenario.supervisor.strategy if self.scenario else '?'})")
        pose = {"odom": f"odometry {self.wires[self.mi].odom_topic} "
                        f"({self.wires[self.mi].odom_qos}, frame {self.wires[self.mi].odom_frame})",
                "localization": f"pose {self.wires[self.mi].pose_topic} "
                                f"({self.wires[self.mi].pose_qos}, frame {self.frame})",
                "mocap": f"poses {self.poses_topic} ({self.poses_qos}, frame {self.frame})"
                }[self.pose_source]
        self.get_logger().info(
            f"master {self.master}: {chain} ({conv.twist_type(self.stamped).__name__}, "
            f"{self.cmd_qos}); master {pose}; v_min {self.p['v_min']:g} m/s until within "
            f"d_min {self.p['d_min']:g} m" + ("" if self.p["enabled"] else " (rule disabled)"))

    def on_activate_node(self) -> None:
        pass

    def on_deactivate_node(self) -> None:
        if self.relay:
            self._send_zero()

    def on_cleanup_node(self) -> None:
        for entity in reversed(self._entities):
            self._destroy(entity)
        self._entities.clear()
        if getattr(self, "out_pub", None) is not None:
            self.destroy_publisher(self.out_pub)
        self.out_pub = None
        self._chain_timer = None
        self.logic = None

    def _destroy(self, entity: Any) -> None:
        from rclpy.publisher import Publisher
        from rclpy.subscription import Subscription
        from rclpy.timer import Timer

        if isinstance(entity, Timer):
            self.destroy_timer(entity)
        elif isinstance(entity, Subscription):
            self.destroy_subscription(entity)
        elif isinstance(entity, Publisher):
            self.destroy_publisher(entity)

    # -- the output ---------------------------------------------------------------------

    def _chain(self) -> None:
        if self.in_sub.get_publisher_count() > 0:
            self._open_output()

    def _open_output(self) -> Any:
        if self.out_pub is None:
            self.out_pub = self.qos.create_publisher(conv.twist_type(self.stamped),
                                                     self.output_topic, self.cmd_qos)
        if self._chain_timer is not None:
            self.destroy_timer(self._chain_timer)
            self._chain_timer = None
        return self.out_pub

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _send_zero(self) -> None:
        self._open_output().publish(self.zero.encode(0.0, 0.0, self._now_ns()))
        if self.logic is not None:
            self.logic.sent()

    # -- parameters -----------------------------------------------------------------------

    def _on_param(self, name: str, value: Any) -> None:
        """A runtime parameter change: stored, and handed to the logic by its setter."""
        self.p[name] = value
        logic = self.logic
        if logic is not None and name in _SETTERS:
            _SETTERS[name](logic, self.p)

    # -- inputs ---------------------------------------------------------------------------

    def _now(self) -> float:
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def _on_odom(self, i: int, data: bytes) -> None:
        logic, w = self.logic, self.wires[i]
        if logic is None:
            return
        try:
            o = conv.odometry_from_cdr(data, w.odom_frame)
        except conv.BadMessage as exc:
            self._reject(w.odom_topic, str(exc))
            if self.pose_source == "odom":
                logic.reject(i, str(exc))
            return
        if self.pose_source == "mocap":
            logic.on_speed(i, o.v)
            return
        placed = self.placement.place(i, o.stamp_ns, o.x, o.y, o.yaw)
        if placed is None:  # localization: no fix yet
            logic.on_speed(i, o.v)
            return
        self._pose_result(i, w.odom_topic,
                          logic.on_odom(i, placed[0], placed[1], o.v, o.stamp_ns, placed[2]))

    def _on_pose(self, i: int, data: bytes) -> None:
        """Localization: PoseWithCovarianceStamped (its pose laid out as PoseStamped's): a
        fix that places the robot's odometry frame; the odometry carries the pose on."""
        logic, topic = self.logic, self.wires[i].pose_topic
        if logic is None:
            return
        try:
            stamp, _, x, y, yaw = decode_pose_stamped(data, self.frame)
        except conv.BadMessage as exc:
            self._reject(topic, str(exc).replace("goal", "pose", 1))
            logic.reject(i, str(exc))
            return
        self.placement.fix(i, stamp, x, y, yaw)

    def _on_poses(self, data: bytes) -> None:
        """Motion capture: one PoseArray in the fleet frame, the fleet's robots in order."""
        logic = self.logic
        if logic is None:
            return
        try:
            stamp, frame, pose = decode_pose_array(data)
            conv.check_frame(frame, self.frame, "poses")
            if len(pose) != len(self.fleet.names if self.fleet else self.names):
                raise conv.BadMessage(f"poses: {len(pose)} poses for "
                                      f"{len(self.fleet.names if self.fleet else self.names)} "
                                      "robots")
        except conv.BadMessage as exc:
            self._reject(self.poses_topic, str(exc))
            logic.reject(self.mi, str(exc))
            return
        for i, row in enumerate(self.pose_rows):
            self._pose_result(i, self.poses_topic, logic.on_pose(
                i, float(pose[row, 0]), float(pose[row, 1]), stamp, float(pose[row, 2])))

    def _pose_result(self, i: int, topic: str, reason: str | None) -> None:
        logic = self.logic
        assert logic is not None
        if reason is not None:
            self._reject(topic, reason)
        if logic.rewinds != getattr(self, "_rewinds_seen", 0):
            self._rewinds_seen = logic.rewinds
            self.rejected[f"{topic} time"] += 1
        self._flush()

    def _on_goal(self, i: int, msg: Any) -> None:
        if self.logic is None:
            return
        try:
            x, y = conv.goal_values(msg, self.frame)
        except conv.BadMessage as exc:
            self._reject(f"/{self.names[i]}/goal_pose", str(exc))
            return
        self.logic.set_goal(i, x, y)

    def _on_cmd(self, data: bytes) -> None:
        logic = self.logic
        if logic is None:
            return
        try:
            v, w, stamp = conv.command_from_cdr(data, self.stamped)
        except conv.BadMessage as exc:
            self._reject(self.input_topic, str(exc))
            return
        decision = logic.on_command(v, stamp, w)
        if not self.active:  # a managed node that is inactive: the base stays stopped
            out = self.zero.encode(0.0, 0.0, self._now_ns())
        else:
            # the planner's message itself, its linear speed replaced when boosted
            out = conv.set_command_cdr(data, self.stamped, decision.v) \
                if decision.v != v else data
            if self.stamped:
                out = restamp(out, output_stamp(stamp, self._now_ns(), self.sim_time))
        self._open_output().publish(out)
        logic.sent()
        self._flush()
        if decision.changed:
            self.publish_status()

    def _check(self) -> None:
        if self.logic is None:
            return
        changed = self.logic.check()
        self._flush()  # the log says it first, then the status
        if changed:
            self.publish_status()

    def _flush(self) -> None:
        """Log what the logic has to say."""
        if self.logic is None:
            return
        for notice in self.logic.drain_notices():
            # (rclpy refuses two severities from one call site: two calls)
            if notice.level == "warning":
                self.get_logger().warning(notice.text)
            else:
                self.get_logger().info(notice.text)

    # -- compatibility views of the logic's state (tests, the bring-up) --------------------

    @property
    def rule(self) -> Any:
        """The paper's rule with its counters (MasterSupervisor)."""
        assert self.logic is not None
        return self.logic.rule

    @property
    def boosting(self) -> bool:
        return self.logic is not None and self.logic.boosting

    @property
    def master_received(self) -> float | None:
        return self.logic.master_received if self.logic is not None else None

    def master_stale(self) -> bool:
        return self.logic.master_stale() if self.logic is not None else True

    @property
    def stuck(self) -> np.ndarray:
        return self.logic.stuck if self.logic is not None else np.zeros(self.n, bool)

    @property
    def no_progress(self) -> np.ndarray:
        return self.logic.no_progress if self.logic is not None else np.zeros(self.n, bool)

    @property
    def goals(self) -> np.ndarray:
        return self.logic.goals if self.logic is not None else self._config().goals

    # -- status ---------------------------------------------------------------------------

    def status(self) -> dict[str, str]:
        """``/supervisor/status`` key/values."""
        assert self.logic is not None
        return self.logic.status_values()

    def status_message(self) -> str:
        assert self.logic is not None
        message = self.logic.status_message()
        if self.qos.latest:
            message += "; " + self.qos.health().message
        if self.managed and not self.active:
            message += f"; {self.lifecycle_state}: sending zero"
        return message

    def publish_status(self) -> None:
        if self.logic is None:
            return
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        values = self.status()
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus()
        st.name = STATUS_NAME
        st.hardware_id = self.master
        level = max(self.logic.status_level(), Level.ERROR if self.qos.latest else Level.OK)
        st.level = bytes([int(level)])
        st.message = self.status_message()
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg.status = [st]
        self.status_pub.publish(msg)

    def health(self) -> list[HealthStatus]:
        """The ``/diagnostics`` statuses."""
        if self.logic is None:
            return []
        out = self.logic.health(prefix=self.get_name())
        out.append(self.qos.health())
        if self.managed:
            out.append(status(f"{self.get_name()}: lifecycle",
                              Level.OK if self.active else Level.WARN, self.lifecycle_state,
                              self.master, state=self.lifecycle_state))
        if self.rejected:
            recent = time.monotonic() - self._last_rejected <= REJECTED_RECENT
            out.append(status(f"{self.get_name()}: rejected input",
                              Level.WARN if recent else Level.OK,
                              f"{sum(self.rejected.values())} message(s) rejected so far"
                              + (f", the last {REJECTED_RECENT:g} s ago or less" if recent
                                 else ""), self.master,
                              **{k: v for k, v in self.rejected.items()}))
        return out

    def _reject(self, topic: str, reason: str) -> None:
        super()._reject(topic, reason)
        self._last_rejected = time.monotonic()


def _set_goal(logic: SupervisorLogic, p: dict[str, Any]) -> None:
    x, y = p["goal_x"], p["goal_y"]
    if math.isfinite(x) and math.isfinite(y):
        logic.set_goal(logic.mi, x, y)


def _set_stuck(logic: SupervisorLogic, p: dict[str, Any]) -> None:
    logic.set_stuck(StuckParams(p["stuck_speed_fraction"], p["stuck_window"]))


def _set_float(name: str) -> Callable[[SupervisorLogic, dict[str, Any]], None]:
    return lambda logic, p: setattr(logic, name, float(p[name]))


_SETTERS: dict[str, Callable[[SupervisorLogic, dict[str, Any]], None]] = {
    "v_min": lambda logic, p: logic.set_v_min(p["v_min"]),
    "d_min": lambda logic, p: logic.set_d_min(p["d_min"]),
    "enabled": lambda logic, p: setattr(logic, "enabled", bool(p["enabled"])),
    "goal_tolerance": _set_float("goal_tolerance"),
    "odom_timeout": _set_float("odom_timeout"),
    "progress_window": _set_float("progress_window"),
    "goal_x": _set_goal,
    "goal_y": _set_goal,
    "stuck_speed_fraction": _set_stuck,
    "stuck_window": _set_stuck,
}
"""What a runtime change of each parameter does to the logic (given the node's parameter
values ``p``, the change in)."""


def _reliable(latched: bool = False) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def restamp(data: bytes, stamp_ns: int) -> bytes:
    """A serialized TwistStamped (any message starting with a Header) with its stamp set."""
    order = byte_order(data, "velocity command")
    buf = bytearray(data)
    struct.pack_into(order + "iI", buf, HEADER_SIZE, *split_stamp(stamp_ns))
    return bytes(buf)


def main(argv: Sequence[str] | None = None) -> int:
    """``supervisor`` executable: one SupervisorNode."""
    from apf_multi.nodes import run_main

    return run_main(lambda: [SupervisorNode()], argv, help_text)


if __name__ == "__main__":
    raise SystemExit(main())
