"""The planner's decisions, without ROS: :class:`PlannerLogic`.

One robot's planner holds an input stream per robot (:class:`~apf_multi.fleet.streams.
OdomStream`: order, restarts, freshness), its goal (latched at arrival until a new one), the
obstacles, and computes one command per control tick, or in ``lockstep`` one per own
odometry sample once the other inputs of that sample are in. The node
(:mod:`apf_multi.nodes.planner`) decodes messages, hands the values here, and publishes
what comes back; time comes from an injected clock, so every decision is a plain unit test.

Poses are kept in one fleet frame. A robot's pose comes from (``pose_source``):

- ``odom``: its odometry, placed in the fleet frame by ``origins[i]`` (its odometry frame's
  pose there; :func:`~apf_multi.fleet.se2.compose`); no origins: odometry *is* the frame;
- ``localization``: its odometry composed with the offset the latest localization fix gives
  (``fix ∘ inverse(odometry at the fix's stamp)``, what AMCL's map -> odom transform is);
  the robot is unknown until the first fix;
- ``mocap``: one PoseArray of every robot (own included); odometry only paces lockstep;
- ``poses``: neighbours from the PoseArray, own pose from odometry (the simulator's
  ``/robot_poses``).

Fail safe: a configured neighbour never heard, stale (by receipt time, ``neighbour_timeout``)
or whose last message was rejected (frame, NaN, ...) is *unknown*. With
``unknown_neighbour`` ``stop`` the command is zero while any neighbour is unknown; with
``cap`` a never-heard neighbour still stops the robot, and one heard before caps its speed
at what can stop within the gap it may have left: the neighbour is taken to have driven
straight at us at its v_max since it was last heard, ``g = d - r_i - r_j - v_max_j * age``,
and ``v <= a (sqrt(T^2 + 2 g / a) - T)`` (brake at ``a_max`` after one control period
``T``); this does not protect against a neighbour that keeps driving at us after that.
Each change of the set of unknown neighbours is said once, with the reasons.

The command: :func:`apf_multi.core.fleet.plan` over the known robots with the own row
active, then (``govern``: strategy ``none`` with a scenario) the scenario's braking governor
(:func:`apf_multi.core.strategies.governor.apply`) on the own row among every robot, as the
headless step does; a master whose planner feeds the supervisor leaves that to the
supervisor (it governs after the boost). A planner-side strategy runs as
:meth:`~apf_multi.core.fleet.FleetController.step` over the whole fleet, own row kept.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, Protocol

import numpy as np

from apf_multi.core import strategies
from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains
from apf_multi.core.fleet import FleetController, goal_distances, plan, scenario_fleet
from apf_multi.core.geometry import Obstacles
from apf_multi.core.scenario import Scenario
from apf_multi.core.strategies import StrategyParams, governor
from apf_multi.core.types import BoolArray, FloatArray
from apf_multi.fleet import se2
from apf_multi.fleet.health import HealthStatus, Level, status
from apf_multi.fleet.streams import OdomStream, Offer
from apf_multi.wire.scan import ScanValues, scan_to_obstacles

PoseSource = Literal["odom", "localization", "mocap", "poses"]
HISTORY = 64
"""Odometry samples kept per robot to match a localization fix to the odometry of its stamp."""


class Notes(Protocol):
    """Where the logic says things (the node: its logger and rejection counter)."""

    def info(self, text: str) -> None: ...

    def warn(self, text: str) -> None: ...

    def reject(self, key: str, reason: str) -> None: ...


@dataclass
class NoteList:
    """:class:`Notes` kept in lists (tests, and anything without a logger)."""

    infos: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    rejections: list[tuple[str, str]] = field(default_factory=list)

    def info(self, text: str) -> None:
        self.infos.append(text)

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def reject(self, key: str, reason: str) -> None:
        self.rejections.append((key, reason))


@dataclass(frozen=True)
class Pose:
    """One decoded pose input: stamp (ns), frame id, x, y, yaw."""

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Command:
    """One command to publish: ``stamp_ns`` the sample it answers (lockstep) or None (stamp
    with the node's current time); ``reason`` why it is zero ('' when driving). ``repeat``:
    the answer given already to a sample whose own odometry came again (lockstep: the
    simulator sends it again only to the robots it has no answer from); sent again."""

    v: float
    w: float
    stamp_ns: int | None = None
    reason: str = ""
    repeat: bool = False


@dataclass(frozen=True)
class ScanSettings:
    """How scan returns become obstacles (the planner's ``scan_*`` parameters)."""

    point_radius: float = 0.05
    selection: str = "minima"
    merge_distance: float = 1.0
    sectors: int = 90
    max_points: int = 64
    neighbour_margin: float = 0.25


@dataclass(frozen=True)
class PlannerConfig:
    """What does not change while a planner runs.

    ``names``/``me``: the fleet in a fixed order and this robot's index; ``frame``: the
    fleet frame (goals, obstacles, poses); ``odom_frames``: each robot's odometry frame id
    (None: not checked here); ``origins`` (N, 3): where each odometry frame sits in the fleet
    frame (None: it is the fleet frame). ``odom_timeout`` (own input, s; 0 never stale),
    ``wall_timeout`` (monotonic s without own input; 0 never), ``neighbour_timeout``.
    ``period``: control period (s). ``strategy``: a planner-side strategy (needs
    ``scenario``) or ``none``.
    """

    names: tuple[str, ...]
    me: int
    frame: str = "odom"
    pose_source: PoseSource = "odom"
    odom_frames: tuple[str, ...] | None = None
    origins: FloatArray | None = None
    lockstep: bool = False
    odom_timeout: float = 0.5
    wall_timeout: float = 2.0
    neighbour_timeout: float = 0.5
    unknown_neighbour: Literal["stop", "cap"] = "stop"
    period: float = 0.05
    a_max: float = 1.0
    wait_for_obstacles: bool = True
    scan_source: bool = False
    strategy: str = strategies.NONE
    scenario: Scenario | None = None
    govern: bool = False
    """Strategy ``none``: put the own command through the scenario's braking governor (as
    the headless runner does); False for a master whose supervisor governs after its boost."""
    labels: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Names of the inputs for messages and rejection counts: kind (odom, pose, poses,
    obstacles) -> one per robot (poses, obstacles: one); default odom / NAME odom /
    robot_poses / obstacles."""

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def robot(self) -> str:
        return self.names[self.me]


class PlannerLogic:
    """One robot's planner state and decisions (see the module docstring).

    ``clock``: the node's clock (s; sim time when the node uses it); ``wall``: a monotonic
    clock (s) for the watchdog that works when the node clock stops with a dead simulator.
    """

    def __init__(self, config: PlannerConfig, *, radii: Sequence[float] | FloatArray,
                 gains: Gains, control: ControlGains, limits: Limits,
                 goal: tuple[float, float] | None, obstacles: Obstacles | None,
                 neighbour_radius: float = 0.0, scan: ScanSettings = ScanSettings(),
                 clock: Callable[[], float], wall: Callable[[], float],
                 notes: Notes | None = None) -> None:
        self.config = c = config
        self.clock, self.wall = clock, wall
        self.notes: Notes = notes if notes is not None else NoteList()
        n, me = c.n, c.me
        self.me = me
        self.radii = np.array(radii, dtype=float)
        self.gains, self.control, self.limits = gains, control, limits
        self.neighbour_radius = neighbour_radius
        self.scan_settings = scan
        self.goal: FloatArray | None = None if goal is None else np.array(goal, dtype=float)
        self.active = True
        self.obstacles = None if c.scan_source else obstacles
        self.scan: ScanValues | None = None
        self.scan_stream = OdomStream("scan")
        self.scan_period = -1  # ns between the last two scans (-1: not known yet)
        # per robot: odometry (own: paces lockstep), localization fixes; the PoseArray
        self.odom = [OdomStream(f"{name} odometry") for name in c.names]
        self.fixes = [OdomStream(f"{name} pose") for name in c.names]
        self.snapshot = OdomStream("robot poses")
        self.raw = np.zeros((n, 3))  # latest odometry pose, in each robot's odometry frame
        self.origins = (np.zeros((n, 3)) if c.origins is None
                        else np.array(c.origins, dtype=float).reshape(n, 3))
        self._identity = c.origins is None or not np.any(self.origins)
        self.history: list[deque[tuple[int, float, float, float]]] = [
            deque(maxlen=HISTORY) for _ in range(n)]
        self.pose = np.zeros((n, 3))  # every robot in the fleet frame (valid where known)
        # what lockstep waits for besides the PoseArray: the others' odometry (and fixes)
        self._lockstep_streams = [s for i, s in enumerate(self.odom) if i != me] + (
            self.fixes if c.pose_source == "localization" else [])
        self.pending: int | None = None  # lockstep: stamp of the own odometry to answer
        self.resent = False  # lockstep: the pending sample's own odometry came again
        self.stale_said = False
        self.unknown_said: tuple[str, ...] | None = None  # the unknown set last said
        self.waiting_said = ""
        self.commands_sent = 0
        self.zeros_sent = 0
        self.last_command: Command | None = None
        self.last_command_wall: float | None = None
        self.boosted = array("q")  # stamps of the own samples the strategy boosted (8 B each)
        self.controller: FleetController | None = None
        self.fix_pending: list[Pose | None] = [None] * n  # a fix newer than the odometry
        self.placed = np.zeros(n, dtype=bool)  # localization: odometry frame placed by a fix
        fleet_scenario = c.scenario is not None and list(c.scenario.names) == list(c.names)
        if (c.strategy != strategies.NONE or c.govern) and not fleet_scenario:
            raise ValueError(f"strategy {c.strategy!r} (or the governor) needs the scenario of "
                             "the fleet (its robots, goals and limits)")
        self.governor: StrategyParams | None = None
        if c.strategy != strategies.NONE:
            self._new_controller()
        elif c.govern and c.scenario is not None:
            self.governor = c.scenario.supervisor.params(strategies.NONE)
            self.a_max = c.scenario.limits.a_max

    # -- settings changed at run time ----------------------------------------------------

    def set_gains(self, gains: Gains, control: ControlGains, limits: Limits,
                  neighbour_radius: float) -> None:
        self.gains, self.control, self.limits = gains, control, limits
        self.neighbour_radius = neighbour_radius
        if self.controller is not None:
            self.controller.gains = gains

    def set_goal(self, x: float, y: float) -> None:
        """A new goal: the robot is under way again (a new strategy run if it moved)."""
        same = self.goal is not None and self.goal[0] == x and self.goal[1] == y
        self.goal = np.array([x, y], dtype=float)
        self.active = True
        if self.controller is not None and not same:
            self._new_controller()
        self.notes.info(f"new goal ({x:g}, {y:g})")

    # -- inputs --------------------------------------------------------------------------

    def on_odometry(self, i: int, odom: Pose) -> Command | None:
        """Robot ``i``'s odometry (checked, in its odometry frame); the command to publish
        now (lockstep), else None."""
        c = self.config
        now = self.clock()
        stream = self.odom[i]
        verdict = stream.offer(odom.stamp_ns, now, self.wall())
        own = i == self.me
        if verdict is Offer.LATE:
            self.notes.reject(self._topic("odom", i), f"out of order (stamp "
                              f"{odom.stamp_ns} ns after {stream.stamp} ns)")
            return None
        if verdict is Offer.RESTART and own:
            self.notes.reject(f"{self._topic('odom', i)} time", "time jumped back (a "
                              "restarted simulation?): resetting the stamps")
            for s in (*self.odom, *self.fixes, self.snapshot, self.scan_stream):
                if s is not stream:
                    s.forget()
            self.pending = None
        last = self.last_command
        if own and c.lockstep and last is not None and last.stamp_ns == odom.stamp_ns:
            # the sample answered already, again: a lockstep simulator publishes a sample
            # again when an answer did not come (lost on a connection still matching). The
            # answer given, flagged: nothing is computed twice (strategy state steps once)
            return replace(last, repeat=True)
        self.raw[i] = (odom.x, odom.y, odom.yaw)
        self.history[i].append((odom.stamp_ns, odom.x, odom.y, odom.yaw))
        pending = self.fix_pending[i]
        if pending is not None and odom.stamp_ns >= pending.stamp_ns:
            self._apply_fix(i, pending)
        if c.pose_source != "mocap" and (own or c.pose_source != "poses"):
            self.pose[i] = self._place(i, self.raw[i])
        if own and self.stale_said:
            self.stale_said = False
            self.notes.info("odometry is back")
        if own and c.lockstep:
            # the simulator sent the unanswered sample again: it waits for this answer, so
            # it is given with what has come (see _try_answer)
            self.resent = self.pending == odom.stamp_ns
            self.pending = odom.stamp_ns  # a newer sample supersedes an unanswered one
        return self._try_answer()

    def on_fix(self, i: int, fix: Pose) -> Command | None:
        """Robot ``i``'s localization (a pose in the fleet frame, e.g. amcl_pose): the
        offset of its odometry frame is updated from the odometry of the fix's stamp."""
        stream = self.fixes[i]
        if stream.offer(fix.stamp_ns, self.clock(), self.wall()) is Offer.LATE:
            self.notes.reject(self._topic("pose", i), "out of order")
            return None
        if fix.stamp_ns > self.odom[i].stamp:
            self.fix_pending[i] = fix  # placed when the odometry of its stamp comes
        else:
            self._apply_fix(i, fix)
        return self._try_answer()

    def _apply_fix(self, i: int, fix: Pose) -> None:
        """Place robot ``i``'s odometry frame so that its odometry of the fix's stamp is the
        fix (``fix ∘ inverse(odometry)``)."""
        at = self._odometry_at(i, fix.stamp_ns)
        self.origins[i] = se2.compose((fix.x, fix.y, fix.yaw), se2.inverse(at))
        self._identity = False
        self.placed[i] = True
        self.fix_pending[i] = None
        self.pose[i] = self._place(i, self.raw[i])

    def on_poses(self, stamp_ns: int, pose: FloatArray) -> Command | None:
        """The PoseArray of every robot (checked: fleet frame, one pose per robot)."""
        if self.snapshot.offer(stamp_ns, self.clock(), self.wall()) is Offer.LATE:
            self.notes.reject(self._topic("poses", -1), "out of order")
            return None
        if self.config.pose_source == "mocap":
            self.pose[:] = pose
        else:
            own = self.pose[self.me].copy()
            self.pose[:] = pose
            self.pose[self.me] = own
        return self._try_answer()

    def reject(self, kind: str, i: int, reason: str) -> None:
        """A message that could not be used (``kind`` odom, pose, poses; ``i`` the robot,
        -1 for the PoseArray): counted; a neighbour's makes it unknown until a good one."""
        self.notes.reject(self._topic(kind, i), reason)
        stream = (self.snapshot if kind == "poses" else
                  self.fixes[i] if kind == "pose" else self.odom[i])
        if kind == "poses" or i != self.me:
            stream.reject(reason)

    def on_obstacles(self, obstacles: Obstacles) -> Command | None:
        self.obstacles = obstacles
        return self._try_answer()

    def on_scan(self, scan: ScanValues) -> Command | None:
        stream = self.scan_stream
        if stream.stamp >= 0 and scan.stamp_ns > stream.stamp:
            self.scan_period = scan.stamp_ns - stream.stamp
        stream.stamp = scan.stamp_ns
        stream.received = self.clock()
        self.scan = scan
        if self.obstacles is None:
            self.obstacles = Obstacles()  # "known": the command builds them from the scan
        return self._try_answer()

    # -- ticks ---------------------------------------------------------------------------

    def tick(self) -> Command:
        """The control timer (not lockstep): exactly one command."""
        now = self.clock()
        own = self._own_stream()
        if not own.heard:
            return self._emit(Command(0.0, 0.0, None, self._own_missing()))
        timeout = self.config.odom_timeout
        age = own.age(now)
        assert age is not None
        if timeout > 0 and not 0.0 <= age <= timeout:  # negative: the clock went back
            return self._stop_stale(f"{own.name} is stale ({age:.2f} s > odom_timeout "
                                    f"{timeout:g} s)")
        wall_age = self._own_wall_age()
        if wall_age is not None:
            return self._stop_stale(wall_age)
        return self._emit(self.command())

    def wall_tick(self) -> Command | None:
        """The steady-clock watchdog: with use_sim_time a dead simulator also stops the
        node clock, so :meth:`tick` stops; then (and only then: never two commands per
        period) this sends the zero."""
        why = self._own_wall_age()
        if why is None:
            return None
        last = self.last_command_wall
        if last is not None and self.wall() - last < 1.5 * self.config.period:
            return None  # the control timer is alive and has sent this period's zero
        return self._stop_stale(why)

    def _own_wall_age(self) -> str | None:
        timeout = self.config.wall_timeout
        age = self._own_stream().wall_age(self.wall())
        if self.config.lockstep or timeout <= 0 or age is None or age <= timeout:
            return None
        return (f"no {self._own_stream().name} for {age:.2f} wall s (odom_wall_timeout "
                f"{timeout:g} s; the simulator or /clock may be gone)")

    def _stop_stale(self, why: str) -> Command:
        if not self.stale_said:
            self.stale_said = True
            self.notes.warn(f"{why}: publishing zero")
        return self._emit(Command(0.0, 0.0, None, why))

    def _emit(self, cmd: Command) -> Command:
        self.commands_sent += 1
        self.zeros_sent += cmd.v == 0.0 and cmd.w == 0.0
        self.last_command = cmd
        self.last_command_wall = self.wall()
        return cmd

    # -- lockstep ------------------------------------------------------------------------

    def _try_answer(self) -> Command | None:
        """Lockstep: the answer to the pending sample once its inputs are in. A sample the
        simulator sent again is answered with what has come: an input lost on a connection
        still matching (a reliable first sample can be) is not sent again, and a neighbour
        whose sample is missing counts as unknown (never heard: the robot stops) or at its
        previous pose."""
        stamp = self.pending
        if stamp is None:
            return None
        if self.config.wait_for_obstacles and self.obstacles is None:
            self._say_waiting()
            return None
        waiting = self._missing_inputs(stamp)
        if waiting and not self.resent:
            return None
        if waiting:
            self.notes.warn(f"lockstep: t = {stamp / 1e9:.3f} s came again; answering "
                            f"without {', '.join(waiting)} of it")
        self.pending = None
        self.resent = False
        cmd = self.command()
        return self._emit(replace(cmd, stamp_ns=stamp))

    def _missing_inputs(self, stamp: int) -> list[str]:
        """Lockstep: the inputs of sample ``stamp`` still to come (stream names)."""
        streams = (self.snapshot,) if self.config.pose_source in ("poses", "mocap") else (
            self._lockstep_streams)
        missing = [s.name for s in streams if not self._keeps_up(s, stamp)]
        if self.config.scan_source and not self._scan_ready(stamp):
            missing.append(self.scan_stream.name)
        return missing

    def _keeps_up(self, stream: OdomStream, stamp: int) -> bool:
        """Has ``stream`` brought sample ``stamp``, or is it not waited for? A stream is
        waited for at the first sample, and later only while it keeps up (a dead one does
        not block)."""
        prev = self.odom[self.me].prev_stamp
        return stream.stamp >= stamp or (prev >= 0 and stream.stamp < prev)

    def _scan_ready(self, stamp: int) -> bool:
        """Lockstep: is the scan of ``stamp`` in, when one is due? The next scan is expected
        one scan period after the last (the odometry period until two scans came); a scan
        stream that missed its due time does not block."""
        last = self.scan_stream.stamp
        if last >= stamp:
            return True
        prev = self.odom[self.me].prev_stamp
        period = self.scan_period if self.scan_period > 0 else (
            stamp - prev if prev >= 0 else 0)
        due = last + period
        return stamp < due or due <= prev if last >= 0 else True

    # -- the command ---------------------------------------------------------------------

    def command(self) -> Command:
        """The command at the current inputs: zero without goal, own pose or obstacles, at
        the goal (latched), or while a neighbour is unknown (see the module docstring)."""
        if self.goal is None:
            return Command(0.0, 0.0, None, "no goal")
        if not self._own_known():
            return Command(0.0, 0.0, None, self._own_missing())
        if self.obstacles is None and self.config.wait_for_obstacles:
            return Command(0.0, 0.0, None, self._say_waiting())
        own = self.pose[self.me]
        dx, dy = own[0] - self.goal[0], own[1] - self.goal[1]
        if self.active and math.sqrt(dx * dx + dy * dy) <= self.control.goal_tolerance:
            self.active = False
            self.notes.info(f"reached goal ({self.goal[0]:g}, {self.goal[1]:g})")
        if not self.active:
            return Command(0.0, 0.0, None, "at the goal")
        known, cap, why = self._neighbour_state()
        if cap <= 0.0:
            return Command(0.0, 0.0, None, why)
        if self.controller is not None:
            v, w = self._fleet_command()
        else:
            v, w = self._field_command(known)
        if cap < math.inf and abs(v) > cap:
            v = math.copysign(cap, v)
        return Command(v, w, None, "")

    def _field_command(self, known: BoolArray) -> tuple[float, float]:
        use = known.copy()
        use[self.me] = True
        own = self.pose[self.me]
        if self.neighbour_radius > 0:
            d = self.pose[:, :2] - own[:2]
            use &= d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self.neighbour_radius ** 2
        idx = np.flatnonzero(use)
        me = int(np.searchsorted(idx, self.me))
        pose = self.pose[idx]
        goals = pose[:, :2].copy()
        assert self.goal is not None
        goals[me] = self.goal
        active = np.zeros(len(idx), dtype=bool)
        active[me] = True
        lim = self.limits
        limits = Limits(lim.v_max[idx], lim.w_max[idx], lim.a_max[idx], lim.alpha_max[idx])
        obstacles = self._obstacles()
        v, w = plan(pose, goals, self.radii[idx], obstacles, self.gains,
                    self.control, limits, active)
        if self.governor is None or v[me] <= 0.0:
            return float(v[me]), float(w[me])
        # the braking governor on the own row, among every robot (as the headless step)
        n = self.config.n
        v_all, w_all = np.zeros(n), np.zeros(n)
        v_all[self.me], w_all[self.me] = v[me], w[me]
        own = np.zeros(n, dtype=bool)
        own[self.me] = True
        governor.apply(self.governor, v_all, w_all, self.pose, self.radii, self.a_max,
                       obstacles, own)
        return float(v_all[self.me]), float(w_all[self.me])

    def _new_controller(self) -> None:
        """Fresh strategy state for the fleet (also on a new goal)."""
        scenario = self.config.scenario
        assert scenario is not None
        fleet = replace(scenario_fleet(scenario), radii=self.radii)
        strategy = self.config.strategy
        self.controller = FleetController(fleet, strategy, scenario.supervisor.params(strategy))
        self.controller.gains = self.gains
        self.fleet_goals = scenario.goals.copy()
        self.fleet_active = np.ones(self.config.n, dtype=bool)

    def _fleet_command(self) -> tuple[float, float]:
        """The strategy's command: one fleet step over every robot, own row kept."""
        me, ctl, scenario = self.me, self.controller, self.config.scenario
        assert ctl is not None and scenario is not None and self.goal is not None
        goals = self.fleet_goals
        goals[me] = self.goal
        distance = goal_distances(self.pose, goals)
        self.fleet_active &= distance > self.control.goal_tolerance
        ctl.set_obstacles(self._obstacles())
        own_stamp = self.odom[me].stamp
        t = own_stamp * 1e-9
        if self.config.lockstep:  # sample k of the simulator: the runner's time is k * step
            step = scenario.step
            t = round(own_stamp / round(step * 1e9)) * step
        ctl.control, ctl.limits = self.control, self.limits
        # speeds: unused by the planner strategies (their rules read poses and goals only)
        out = ctl.step(t, self.pose, goals, self.fleet_active, distance=distance)
        if out.boosted[me] and (not self.boosted or self.boosted[-1] != own_stamp):
            self.boosted.append(own_stamp)  # (a republished sample once)
        return float(out.v[me]), float(out.w[me])

    @property
    def boosted_stamps(self) -> set[int]:
        """The stamps of the own samples the strategy boosted, each once (a restarted run's
        samples of the same time too): a run's boosts are the union over its planners."""
        return set(self.boosted)

    @property
    def boosts(self) -> int:
        """How many distinct own samples the strategy boosted."""
        return int(np.unique(np.frombuffer(self.boosted, dtype=np.int64)).size)

    def _obstacles(self) -> Obstacles:
        if self.config.scan_source:
            return self.scan_obstacles()
        return self.obstacles if self.obstacles is not None else Obstacles()

    def scan_obstacles(self) -> Obstacles:
        """The latest scan's kept returns as small circles around the own pose, without the
        returns on known robots' discs (those repel as robots)."""
        if self.scan is None:
            return Obstacles()
        s = self.scan_settings
        known, _, _ = self._neighbour_state(say=False)
        others = np.flatnonzero(known)
        radius = self.radii[self.me]
        return scan_to_obstacles(
            self.scan, self.pose[self.me], s.point_radius,
            use_range=self.gains.rho0_obstacle + radius + s.point_radius,
            neighbours=self.pose[others, :2],
            neighbour_radii=self.radii[others] + s.neighbour_margin,
            mode=s.selection, merge_distance=s.merge_distance,
            sectors=int(s.sectors), max_points=int(s.max_points))

    # -- what is known -------------------------------------------------------------------

    def _own_stream(self) -> OdomStream:
        return self.snapshot if self.config.pose_source == "mocap" else self.odom[self.me]

    def _own_known(self) -> bool:
        c = self.config
        if c.pose_source == "mocap":
            return self.snapshot.heard
        if c.pose_source == "localization" and not self.placed[self.me]:
            return False
        return self.odom[self.me].heard

    def _own_missing(self) -> str:
        c = self.config
        if c.pose_source == "mocap" and not self.snapshot.heard:
            return f"no pose of {c.robot} yet on {self._topic('poses', -1)}"
        if not self.odom[self.me].heard and c.pose_source != "mocap":
            return f"no odometry yet on {self._topic('odom', self.me)}"
        if c.pose_source == "localization" and not self.placed[self.me]:
            return f"no pose yet on {self._topic('pose', self.me)}"
        return "no own pose yet"

    def neighbour_heard(self, j: int) -> bool:
        c = self.config
        if c.pose_source in ("poses", "mocap"):
            return self.snapshot.heard
        heard = self.odom[j].heard
        return heard and bool(self.placed[j]) if c.pose_source == "localization" else heard

    def _neighbour_problem(self, j: int, now: float) -> str:
        """Why neighbour ``j`` is unknown ('' when it is known). A localization fix needs
        no freshness (a localizer may publish only when the robot moves; odometry carries
        the pose on), only to have come and not been refused since."""
        c = self.config
        stream = self.snapshot if c.pose_source in ("poses", "mocap") else self.odom[j]
        why = stream.why_not_fresh(now, c.neighbour_timeout)
        if why:
            return f"{stream.name}: {why}"
        fix = self.fixes[j]
        if c.pose_source == "localization" and (not self.placed[j] or fix.rejected is not None):
            return f"{fix.name}: " + ("never heard" if not fix.heard else
                                      "no odometry of its stamp yet" if not self.placed[j]
                                      else f"last message rejected: {fix.rejected}")
        return ""

    def _unknown(self, now: float) -> list[int]:
        """The neighbours that are unknown now (the fast check; reasons on demand)."""
        c, timeout = self.config, self.config.neighbour_timeout
        if c.pose_source in ("poses", "mocap"):
            if self.snapshot.fresh(now, timeout):
                return []
            return [j for j in range(c.n) if j != self.me]
        bad = [j for j, s in enumerate(self.odom) if j != self.me and not s.fresh(now, timeout)]
        if c.pose_source == "localization":
            bad += [j for j, f in enumerate(self.fixes) if j != self.me and j not in bad
                    and (not self.placed[j] or f.rejected is not None)]
        return bad

    def _neighbour_state(self, say: bool = True) -> tuple[BoolArray, float, str]:
        """``(known, cap, why)``: which robots' poses may enter the field, the speed cap
        (inf: none; 0: stop) and why it is not inf."""
        c = self.config
        now = self.clock()
        known = np.ones(c.n, dtype=bool)
        known[self.me] = False
        unknown = self._unknown(now)
        if not unknown:
            if say and self.unknown_said:
                self._say_unknown((), "")
            return known, math.inf, ""
        known[unknown] = False
        cap = 0.0
        if c.unknown_neighbour == "cap":
            cap = math.inf
            for j in unknown:
                if self.neighbour_heard(j):
                    known[j] = True  # its last pose still repels
                cap = min(cap, self._cap(j, now))
        action = ("stopping" if cap <= 0.0 else f"speed capped at {cap:.3g} m/s"
                  if cap < math.inf else "going on (far enough)")
        problems = [self._neighbour_problem(j, now) for j in unknown]
        why = "unknown neighbours: " + "; ".join(problems) + f" -> {action}"
        if say:
            self._say_unknown(tuple(c.names[j] for j in unknown), why)
        return known, cap, why

    def _cap(self, j: int, now: float) -> float:
        """The speed from which the robot can stop before a neighbour that may have come
        straight at it at its v_max since it was last heard (0: never heard)."""
        if not self.neighbour_heard(j):
            return 0.0
        c = self.config
        stream = self.snapshot if c.pose_source in ("poses", "mocap") else self.odom[j]
        age = max(0.0, stream.age(now) or 0.0)
        me = self.me
        d = float(np.hypot(*(self.pose[j, :2] - self.pose[me, :2])))
        gap = d - self.radii[me] - self.radii[j] - float(self.limits.v_max[j]) * age
        if gap <= 0.0:
            return 0.0
        a, period = c.a_max, c.period
        return a * (math.sqrt(period * period + 2.0 * gap / a) - period)

    def _say_unknown(self, names: tuple[str, ...], why: str) -> None:
        if names == (self.unknown_said or ()):
            return
        if names:
            self.notes.warn(why)
        elif self.unknown_said:
            self.notes.info("every neighbour is heard again")
        self.unknown_said = names

    def _say_waiting(self) -> str:
        why = (f"waiting for obstacles on {self._topic('obstacles', -1)} "
               "(wait_for_obstacles): publishing zero")
        if self.waiting_said != why:
            self.waiting_said = why
            self.notes.warn(why)
        return why

    # -- poses ---------------------------------------------------------------------------

    def _place(self, i: int, odom_pose: FloatArray) -> FloatArray:
        """Robot ``i``'s odometry pose in the fleet frame."""
        if self._identity:
            return odom_pose
        return se2.compose(self.origins[i], odom_pose)

    def _odometry_at(self, i: int, stamp_ns: int) -> tuple[float, float, float]:
        """Robot ``i``'s odometry pose nearest in stamp to ``stamp_ns`` (its latest when
        none is kept)."""
        hist = self.history[i]
        if not hist:
            return 0.0, 0.0, 0.0
        best = min(hist, key=lambda h: abs(h[0] - stamp_ns))
        return best[1], best[2], best[3]

    def _topic(self, kind: str, i: int) -> str:
        """The name of an input, for messages and rejection counts."""
        labels = self.config.labels.get(kind)
        if labels:
            return labels[i] if 0 <= i < len(labels) else labels[0]
        if kind == "poses":
            return "robot_poses"
        return kind if i < 0 or i == self.me else f"{self.config.names[i]} {kind}"

    # -- reports -------------------------------------------------------------------------

    def received_report(self) -> str:
        """What has actually been received (the start-up report), one line."""
        c = self.config
        now = self.clock()
        parts = []
        own = self._own_stream()
        parts.append(f"own pose: {'heard' if self._own_known() else self._own_missing()}")
        if c.pose_source == "localization":
            parts.append(f"own odometry {self.odom[self.me].count} msgs, poses "
                         f"{self.fixes[self.me].count}")
        else:
            parts.append(f"{own.name}: {own.count} msgs")
        for j in range(c.n):
            if j == self.me:
                continue
            why = self._neighbour_problem(j, now)
            parts.append(f"{c.names[j]}: {why if why else 'heard'}")
        if self.obstacles is None:
            parts.append("obstacles: none yet" + (" (waiting)" if c.wait_for_obstacles
                                                  else ""))
        else:
            parts.append(f"obstacles: {self.obstacles.count}")
        parts.append("goal: " + ("none" if self.goal is None
                                 else f"({self.goal[0]:g}, {self.goal[1]:g})"))
        return "; ".join(parts)

    def health(self, node: str) -> list[HealthStatus]:
        """Inputs, neighbours, commands (and boosting with a strategy), for /diagnostics."""
        c = self.config
        now = self.clock()
        hw = c.robot
        own = self._own_stream()
        own_age = own.age(now)
        if not self._own_known():
            inputs = status(f"{node}: inputs", Level.ERROR, self._own_missing(), hw)
        elif not own.fresh(now, c.odom_timeout) and not c.lockstep:
            inputs = status(f"{node}: inputs", Level.ERROR,
                            f"{own.name}: {own.why_not_fresh(now, c.odom_timeout)}", hw,
                            age=own_age if own_age is not None else -1.0)
        elif self.obstacles is None and c.wait_for_obstacles:
            inputs = status(f"{node}: inputs", Level.WARN, "waiting for obstacles", hw)
        else:
            inputs = status(f"{node}: inputs", Level.OK, "own pose fresh", hw,
                            age=own_age if own_age is not None else -1.0,
                            obstacles=self.obstacles.count if self.obstacles else 0)
        problems = {c.names[j]: self._neighbour_problem(j, now)
                    for j in range(c.n) if j != self.me}
        bad = {k: v for k, v in problems.items() if v}
        heard = sum(self.neighbour_heard(j) for j in range(c.n) if j != self.me)
        neighbours = status(
            f"{node}: neighbours", Level.ERROR if bad and c.unknown_neighbour == "stop"
            else Level.WARN if bad else Level.OK,
            "; ".join(f"{k}: {v}" for k, v in bad.items()) or
            f"all {len(problems)} neighbours heard", hw, configured=len(problems),
            heard=heard, unknown=len(bad))
        last = self.last_command
        if last is None:
            commands = status(f"{node}: commands", Level.WARN, "no command sent yet", hw,
                              sent=0)
        else:
            level = Level.OK if last.reason in ("", "at the goal") else Level.WARN
            commands = status(f"{node}: commands", level,
                              last.reason or f"driving at {last.v:.3g} m/s", hw,
                              sent=self.commands_sent, zeros=self.zeros_sent, v=last.v,
                              w=last.w)
        out = [inputs, neighbours, commands]
        if self.controller is not None:
            out.append(status(f"{node}: boosting", Level.OK,
                              f"strategy {c.strategy}: {self.boosts} boosted samples", hw,
                              strategy=c.strategy, boosts=self.boosts))
        return out
