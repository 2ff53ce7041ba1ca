"""The supervisor's decisions without ROS: :class:`SupervisorLogic`.

The node (:mod:`apf_multi.nodes.supervisor`) decodes messages, calls this and publishes what
it returns; everything it decides is here, with the clocks injected so a test drives it in
microseconds:

* **The paper's rule** on the master's command: :class:`~apf_multi.core.supervisor.
  MasterSupervisor` through its one gate (``enabled``, the master short of its goal
  tolerance, fresh master odometry), with the master's distance to its goal at the
  command's stamp when it is TwistStamped and that sample is still held, else the latest.
* **Master odometry freshness**, by the node clock (receipt time; a negative age, a clock
  that went back, is stale too): stale odometry stops the boosting (the planner's command
  passes), said once, and "back" said once. Out-of-order samples (older than the last by
  less than :data:`~apf_multi.fleet.streams.REWIND_NS`) are refused; a bigger step back (a
  restarted simulation) resets the stuck detector: the rules of
  :class:`~apf_multi.fleet.streams.OdomStream`, the planners' too. A rejected message (wrong
  frame, NaN) leaves the master's pose stale until a good one comes.
* **Inputs that never came**, by the wall clock: no master odometry, or no command from the
  master's planner, within :attr:`SupervisorConfig.silence` seconds of start (or since the
  last one) is said once in the log (a notice) and on the status, so a supervisor whose
  inputs are mis-wired is never quietly "watching".
* **Output stamps**: a TwistStamped the node sends carries the node's current time
  (:func:`output_stamp`), so a controller's ``cmd_vel_timeout`` judges it by when it was
  sent.
* **Status**: ``/supervisor/status`` values (the keys of
  :data:`apf_multi.wire.names.STATUS_KEYS`), its level and message, and the
  ``/diagnostics`` statuses (:meth:`SupervisorLogic.health`).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from apf_multi.core.supervisor import (
    MasterSupervisor,
    ProgressTracker,
    StuckDetector,
    StuckParams,
)
from apf_multi.core.types import FloatArray
from apf_multi.fleet.health import HealthStatus, Level, status
from apf_multi.fleet.se2 import compose, inverse
from apf_multi.fleet.streams import OdomStream, Offer
from apf_multi.wire.status import status_values

STAMP_HISTORY = 16  # master odometry samples kept to match stamped commands
PROGRESS_STEP = 0.5  # m closer to the goal that counts as progress (status no_progress)
MAX_CLOCK_LAG_S = 1.0  # sim time: a command stamped this much ahead of our clock keeps it


@dataclass(frozen=True)
class SupervisorConfig:
    """What the supervisor watches and how (topics only to name them in messages)."""

    names: tuple[str, ...]
    master: str
    goals: FloatArray  # (n, 2), NaN where unknown
    v_max: FloatArray  # (n,)
    enabled: bool = True
    v_min: float = 0.5
    d_min: float = 1.0
    goal_tolerance: float = 0.5
    odom_timeout: float = 0.5  # s, node clock; 0 = never stale
    stuck: StuckParams = field(default_factory=StuckParams)
    progress_window: float = 30.0  # s; 0 = off
    silence: float = 1.0  # s, wall: an input not heard for this long is reported
    pose_topic: str = ""  # where the master's pose comes from
    pose_kind: str = "odometry"  # odometry | pose (localization, motion capture)
    input_topic: str = ""
    output_topic: str = ""
    relay: bool = True  # False: the planner drives the base itself; we only watch

    @property
    def master_index(self) -> int:
        return self.names.index(self.master)


@dataclass(frozen=True)
class Decision:
    """What to do with one command from the master's planner."""

    v: float  # the linear speed to send (the planner's, or boosted)
    boosted: bool
    changed: bool  # the boosting state changed: publish the status now


@dataclass(frozen=True)
class Notice:
    """A line for the node's log (said once per change of condition)."""

    level: str  # "info" | "warning"
    text: str


def output_stamp(input_ns: int | None, now_ns: int, sim_time: bool) -> int:
    """The stamp of a command the node sends: its current time. With sim time, a command
    stamped ahead of our clock by less than :data:`MAX_CLOCK_LAG_S` keeps its stamp: our
    ``/clock`` has not caught up with the sample the planner answered (a lockstep simulator
    matches commands to samples by stamp)."""
    if sim_time and input_ns is not None and 0 < input_ns - now_ns <= MAX_CLOCK_LAG_S * 1e9:
        return input_ns
    return now_ns


class Placement:
    """Where each robot's odometry frame sits in the fleet frame: fixed (``odom_origin``), or
    corrected by localization fixes as AMCL's ``map -> odom`` does (``fix ∘ inverse(odometry
    at the fix's stamp)``), so the odometry carries the pose on between fixes. A robot with
    localization and no fix yet has no place (None)."""

    def __init__(self, origins: Sequence[tuple[float, float, float]],
                 localized: bool = False, history: int = STAMP_HISTORY) -> None:
        self.origins: list[tuple[float, float, float] | None] = (
            [None] * len(origins) if localized
            else [(float(o[0]), float(o[1]), float(o[2])) for o in origins])
        self.history: list[deque[tuple[int, float, float, float]]] = [
            deque(maxlen=history) for _ in origins]
        self.identity = not localized and all(o == (0.0, 0.0, 0.0) for o in self.origins)

    def place(self, i: int, stamp_ns: int, x: float, y: float, yaw: float
              ) -> tuple[float, float, float] | None:
        """Robot ``i``'s odometry pose in the fleet frame (None: not placed yet)."""
        self.history[i].append((stamp_ns, x, y, yaw))
        origin = self.origins[i]
        if origin is None:
            return None
        if self.identity:
            return x, y, yaw
        px, py, pyaw = (float(c) for c in compose(origin, (x, y, yaw)))
        return px, py, pyaw

    def fix(self, i: int, stamp_ns: int, x: float, y: float, yaw: float) -> None:
        """A localization fix of robot ``i`` in the fleet frame."""
        hist = self.history[i]
        at = min(hist, key=lambda h: abs(h[0] - stamp_ns))[1:] if hist else (0.0, 0.0, 0.0)
        ox, oy, oyaw = (float(c) for c in compose((x, y, yaw), inverse(np.asarray(at))))
        self.origins[i] = (ox, oy, oyaw)


class SupervisorLogic:
    """The master supervisor's state and decisions (see the module docstring).

    ``clock``: the node clock in seconds (sim time with ``use_sim_time``); ``wall``: a
    monotonic wall clock in seconds (for inputs that never come, whatever the sim does)."""

    def __init__(self, config: SupervisorConfig, clock: Callable[[], float],
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.clock = clock
        self.wall = wall
        n = len(config.names)
        self.n = n
        self.mi = config.master_index
        self.enabled = bool(config.enabled)
        self.goal_tolerance = float(config.goal_tolerance)
        self.odom_timeout = float(config.odom_timeout)
        self.progress_window = float(config.progress_window)
        self.goals = np.array(config.goals, dtype=float).reshape(n, 2)
        self.rule = MasterSupervisor(float(config.v_min), float(config.d_min))
        self.detector = StuckDetector(config.stuck, np.asarray(config.v_max, dtype=float),
                                      float(config.d_min))
        self.speed = np.zeros(n)
        self.position = np.full((n, 2), np.nan)
        self.reached = np.zeros(n, dtype=bool)
        self.stuck = np.zeros(n, dtype=bool)
        self.progress = ProgressTracker(n, PROGRESS_STEP)
        self.no_progress = np.zeros(n, dtype=bool)
        self.master_active = True
        # every robot's pose: order, restarts, freshness (the master's gates the rule; an
        # unknown neighbour stops the boost, as it stops the planners)
        self.streams = [OdomStream(name) for name in config.names]
        self.stream = self.streams[self.mi]
        self.unknown_said: tuple[str, ...] = ()
        self.master_distance = math.nan
        self.distance_at: OrderedDict[int, float] = OrderedDict()
        self.boosting = False
        self.stale_said = False
        self.started_wall = wall()
        self.cmd_wall: float | None = None  # ... of the last command in
        self.cmd_in = 0
        self.cmd_out = 0
        self.silent: dict[str, bool] = {"odom": False, "cmd": False}
        self.notices: list[Notice] = []
        self.rewinds = 0  # master time resets seen

    # -- settings (runtime parameter changes) ------------------------------------------

    def set_v_min(self, v_min: float) -> None:
        self.rule.v_min = float(v_min)

    def set_d_min(self, d_min: float) -> None:
        self.rule.d_min = float(d_min)
        self.detector.d_min = float(d_min)

    def set_stuck(self, params: StuckParams) -> None:
        self.detector.params = params

    # -- inputs -------------------------------------------------------------------------

    def on_odom(self, i: int, x: float, y: float, v: float, stamp_ns: int) -> str | None:
        """One odometry sample of robot ``i`` (pose in the fleet frame, forward speed).
        Returns why it was refused (None: used)."""
        self.speed[i] = v
        return self.on_pose(i, x, y, stamp_ns)

    def on_speed(self, i: int, v: float) -> None:
        """Robot ``i``'s forward speed (its odometry, when the pose comes from elsewhere)."""
        self.speed[i] = v

    def on_pose(self, i: int, x: float, y: float, stamp_ns: int) -> str | None:
        """Robot ``i``'s pose in the fleet frame at ``stamp_ns`` (odometry, localization or
        motion capture). Returns why it was refused (None: used)."""
        stream = self.streams[i]
        last = stream.stamp
        verdict = stream.offer(stamp_ns, self.clock(), self.wall())
        if verdict is Offer.LATE:
            return "out of order"
        self.position[i] = (x, y)
        dx, dy = x - self.goals[i, 0], y - self.goals[i, 1]
        d = math.sqrt(dx * dx + dy * dy)  # as the core's goal_distances (hypot rounds apart)
        tol = self.goal_tolerance
        if d <= tol:
            self.reached[i] = True
        t = stamp_ns * 1e-9
        self.progress.update(t, np.array(d), rows=i)
        window = self.progress_window
        self.no_progress[i] = bool(window > 0 and not self.reached[i]
                                   and self.progress.stalled(t)[i] > window)
        if i != self.mi:
            return None
        if verdict is Offer.RESTART:
            self.rewinds += 1
            self._say("warning", f"master {self.config.pose_kind} time jumped back "
                                 f"{(last - stamp_ns) * 1e-9:.3f} s (a restarted simulation?): "
                                 "resetting the stuck detector")
            self.distance_at.clear()
            self.detector.reset()
        self.master_distance = d
        if d <= tol:
            self.master_active = False
        self.distance_at[stamp_ns] = d
        while len(self.distance_at) > STAMP_HISTORY:
            self.distance_at.popitem(last=False)
        if self.stale_said:
            self.stale_said = False
            self._say("info", "master odometry is back")
        self._heard("odom")
        distance = np.linalg.norm(self.position - self.goals, axis=1)
        known = np.isfinite(distance)
        stuck = self.detector.update(t, self.speed, np.where(known, distance, 0.0))
        self.stuck = stuck & known
        return None

    @property
    def master_received(self) -> float | None:
        """Node-clock time the last master pose was used (None: never)."""
        return self.stream.received

    def reject(self, i: int, reason: str) -> None:
        """Robot ``i``'s pose message could not be used (the node's decoder said why): the
        robot is then unknown (stale) until a good one comes."""
        self.streams[i].reject(reason)

    def set_goal(self, i: int, x: float, y: float) -> None:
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
        # never heard, rejected since, older than odom_timeout, or a negative age (the
        # clock went back: a restarted simulation)
        return not self.stream.fresh(self.clock(), self.odom_timeout)

    def on_command(self, v: float, stamp_ns: int | None) -> Decision:
        """The master planner's command (linear speed ``v``, stamp if TwistStamped)."""
        self.cmd_in += 1
        self.cmd_wall = self.wall()
        self._heard("cmd")
        enabled = self.enabled
        driving = self.master_active and math.isfinite(self.goals[self.mi, 0])
        stale = enabled and driving and self.master_stale()
        if stale and not self.stale_said and self.stream.heard:
            self.stale_said = True
            self._say("warning", "master odometry is stale: not boosting, passing the "
                                 "planner's command through")
        unknown = self.unknown_robots() if enabled and driving and not stale else []
        self._say_unknown(unknown)
        d = (self.distance_at.get(stamp_ns, self.master_distance) if stamp_ns is not None
             else self.master_distance)
        out, boosted = self.rule.command(v, d, enabled=enabled,
                                         driving=driving and not stale and not unknown)
        changed = boosted != self.boosting
        self.boosting = boosted
        return Decision(out, boosted, changed)

    def unknown_robots(self) -> list[tuple[str, str]]:
        """The other robots whose pose is not fresh (never heard, stale, rejected), with
        why: the master's planner stops (or slows) for them, so the rule must not push it."""
        now, timeout = self.clock(), self.odom_timeout
        return [(s.name, s.why_not_fresh(now, timeout)) for j, s in enumerate(self.streams)
                if j != self.mi and not s.fresh(now, timeout)]

    def _say_unknown(self, unknown: list[tuple[str, str]]) -> None:
        names = tuple(name for name, _ in unknown)
        if names == self.unknown_said:
            return
        if names:
            self._say("warning", "not boosting: " + "; ".join(f"{n} {why}" for n, why in unknown)
                      + " (the master's planner stops for unknown neighbours)")
        else:
            self._say("info", "every robot heard again: the rule may boost")
        self.unknown_said = names

    def sent(self) -> None:
        """The node published a command to the master's base."""
        self.cmd_out += 1

    # -- silence (wall clock) ---------------------------------------------------------

    def _heard(self, what: str) -> None:
        if self.silent[what]:
            self.silent[what] = False
            self._say("info", f"{self._input_name(what)}: receiving again")

    def _input_name(self, what: str) -> str:
        c = self.config
        if what == "odom":
            return f"master {c.pose_kind}" + (f" on {c.pose_topic}" if c.pose_topic else "")
        return "commands from the master's planner" + (f" on {c.input_topic}"
                                                        if c.input_topic else "")

    def silence(self, what: str) -> float:
        """Wall seconds since input ``what`` (odom | cmd) was last heard (since start when
        never)."""
        last = self.stream.received_wall if what == "odom" else self.cmd_wall
        return self.wall() - (self.started_wall if last is None else last)

    def check(self) -> bool:
        """Look at the inputs' silence (call it a few times a second); True when a
        condition changed (publish the status now). Notices say what changed."""
        changed = False
        for what in ("odom", "cmd"):
            if what == "cmd" and not self.config.relay:
                continue
            quiet = self.silence(what) > self.config.silence
            if quiet and not self.silent[what]:
                self.silent[what] = True
                changed = True
                never = (self.stream.count if what == "odom" else self.cmd_in) == 0
                self._say("warning", f"no {self._input_name(what)} "
                          + (f"in the {self.silence(what):.1f} s since start"
                             if never else f"for {self.silence(what):.1f} s")
                          + (": the paper's rule cannot act (check the topic, its QoS and "
                             "the frame)" if what == "odom" else
                             ": nothing to relay to the master's base"))
        return changed

    def _say(self, level: str, text: str) -> None:
        self.notices.append(Notice(level, text))

    def drain_notices(self) -> list[Notice]:
        out, self.notices = self.notices, []
        return out

    # -- status -------------------------------------------------------------------------

    def status_values(self) -> dict[str, str]:
        """``/supervisor/status`` key/values (:data:`apf_multi.wire.names.STATUS_KEYS`)."""
        names = np.array(self.config.names)
        return status_values(master=self.config.master, enabled=self.enabled,
                             boosting=self.boosting, boosts=self.rule.boosts,
                             done=self.rule.done, stuck=list(names[self.stuck]),
                             reached=list(names[self.reached]),
                             no_progress=list(names[self.no_progress]))

    def status_message(self) -> str:
        stuck = ",".join(np.array(self.config.names)[self.stuck])
        if self.silent["odom"]:
            message = f"no {self._input_name('odom')}"
        elif self.stale_said:
            message = "stale master odometry"
        elif self.silent["cmd"]:
            message = f"no {self._input_name('cmd')}"
        elif self.unknown_said:
            message = f"not boosting: unknown {','.join(self.unknown_said)}"
        else:
            message = ("boosting" if self.boosting else "done" if self.rule.done
                       else "watching")
        return message + (f"; stuck: {stuck}" if stuck else "")

    def status_level(self) -> Level:
        missing = (self.silent["odom"] or self.silent["cmd"] or self.stale_said
                   or bool(self.unknown_said))
        return Level.WARN if missing or self.stuck.any() else Level.OK

    def health(self, prefix: str = "supervisor") -> list[HealthStatus]:
        """The ``/diagnostics`` statuses: master odometry, commands, the rule, the fleet."""
        c = self.config
        age = self.stream.age(self.clock())
        if self.silent["odom"]:
            odom_level, odom_msg = Level.ERROR, f"no {self._input_name('odom')}"
        elif not self.stream.heard:
            odom_level, odom_msg = Level.WARN, f"waiting for master {c.pose_kind}"
        elif self.master_stale():
            why = self.stream.why_not_fresh(self.clock(), self.odom_timeout)
            odom_level, odom_msg = Level.WARN, f"master {c.pose_kind}: {why}"
        else:
            odom_level, odom_msg = Level.OK, f"master {c.pose_kind} fresh"
        out = [status(f"{prefix}: master odometry", odom_level, odom_msg, c.master,
                      topic=c.pose_topic, received=self.stream.count,
                      age_s=math.inf if age is None else age,
                      silent_s=self.silence("odom"))]
        if c.relay:
            if self.silent["cmd"]:
                cmd_level, cmd_msg = Level.WARN, f"no {self._input_name('cmd')}"
            else:
                cmd_level, cmd_msg = Level.OK, "relaying the master's commands"
            out.append(status(f"{prefix}: commands", cmd_level, cmd_msg, c.master,
                              input=c.input_topic, output=c.output_topic,
                              received=self.cmd_in, sent=self.cmd_out,
                              silent_s=self.silence("cmd")))
        rule = ("disabled" if not self.enabled else "boosting" if self.boosting
                else "done" if self.rule.done else "watching")
        out.append(status(f"{prefix}: non-minimum speed", Level.OK, rule, c.master,
                          enabled=self.enabled, boosting=self.boosting,
                          boosts=self.rule.boosts, done=self.rule.done,
                          v_min=self.rule.v_min, d_min=self.rule.d_min,
                          distance=self.master_distance))
        values = self.status_values()
        out.append(status(f"{prefix}: fleet", Level.WARN if self.stuck.any() else Level.OK,
                          f"stuck: {values['stuck']}" if values["stuck"] else "no robot stuck",
                          "", stuck=values["stuck"], reached=values["reached"],
                          no_progress=values["no_progress"]))
        return out

