"""The stepping loop: :class:`BatchSimulation` (the bases, who is under way, the recording,
the end) of one or many runs stepped together, and :func:`run_batch` / :func:`run`, the
headless runner that drives it with one :class:`FleetController` per run.

One step, for every robot of every run at once:

1. each run's strategy does its bookkeeping and says what the field plans with
   (:func:`~apf_multi.core.fleet.prepare_runs`: one call per strategy class over its
   runs; once per run for a strategy with no bookkeeping); the field force at the current
   poses of every run is turned into commands in one pass (:func:`plan` over a run axis,
   runs grouped by obstacle shape, padded when only their counts differ, and gains); the
   strategies' rules change the commands
   (:func:`~apf_multi.core.fleet.steer_runs`, again per class) and the braking governor
   caps them, one pass per group (a run planned alone: :meth:`FleetController.finish`);
2. the bases limit the commands (speeds, accelerations) and integrate the unicycle
   (:meth:`BatchSimulation.step`), and the new samples are recorded.

A batch of one is the headless runner of a single scenario (:func:`run`): the runs of a
batch are independent, every number of a run is computed by the same numpy operations, in
the same order, as when it runs alone, so its trajectory is the same to the bit. A run that
ends leaves the batch (its rows are dropped) and the others go on.

The ROS simulator node drives the same loop with the commands it receives
(:class:`Simulation`, a batch of one), and the planner nodes call the same
:class:`FleetController`, so a lockstep ROS run and this runner produce the same
trajectories.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any, cast

import numpy as np

from apf_multi.core.columns import per_run, take_rows
from apf_multi.core.control import Limits, limit_command
from apf_multi.core.fields import DENSE_ELEMENTS, Gains, field_force, stack_gains
from apf_multi.core.fleet import (
    FleetController,
    StrategyClasses,
    by_strategy_class,
    field_command,
    goal_distances,
    observe,
    prepare_runs,
    steer_runs,
)
from apf_multi.core.geometry import (
    DENSE_ROBOT_LIMIT,
    Obstacles,
    ObstacleStack,
    padded_runs,
    restack,
    stack_key,
)
from apf_multi.core.kinematics import integrate_unicycle
from apf_multi.core.metrics import RunSummary, summarize
from apf_multi.core.scenario import Scenario
from apf_multi.core.strategies import governor
from apf_multi.core.strategies.base import Preparation
from apf_multi.core.supervisor import DeadlockWatch
from apf_multi.core.trace import Trace, TraceRecorder
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray, IntArray


@dataclass
class Base:
    """The simulated robots: poses, the velocities they actually have, and their limits
    (arrays over robots, or over runs and robots for a batch)."""

    pose: FloatArray
    limits: Limits
    v: FloatArray = field(init=False)
    w: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.pose = np.array(self.pose, dtype=float)
        self.v = np.zeros(self.pose.shape[:-1])
        self.w = np.zeros(self.pose.shape[:-1])

    def step(self, v_cmd: FloatArray, w_cmd: FloatArray, dt: float | FloatArray) -> None:
        """Limit the commands and integrate one step of ``dt`` (s; ``(B, 1)`` per run)."""
        self.v, self.w = limit_command(v_cmd, w_cmd, self.v, self.w, self.limits, dt)
        self.pose = integrate_unicycle(self.pose, self.v, self.w, dt)

    def row(self, j: int) -> Base:
        """Run ``j`` of a batch (views of its arrays, no copy)."""
        out = object.__new__(Base)
        out.pose, out.v, out.w = self.pose[j], self.v[j], self.w[j]
        out.limits = Limits(*(getattr(self.limits, f.name)[j] for f in fields(Limits)))
        return out


def stack_limits(limits: Sequence[Limits]) -> Limits:
    """Per-run limits ``(N,)`` as one :class:`Limits` of ``(B, N)`` arrays."""
    return Limits(*(np.stack([getattr(lim, f.name) for lim in limits]) for f in fields(Limits)))


def _take_limits(limits: Limits, keep: BoolArray | IntArray) -> Limits:
    return Limits(*(getattr(limits, f.name)[keep] for f in fields(Limits)))




@dataclass
class RunResult:
    scenario: Scenario
    supervisor: bool
    trace: Trace
    wall_time: float
    boosts: int  # boosted robot-steps (the summary's `boosts` counts boosted samples)
    strategy: str = "paper"
    virtual_obstacles: list[tuple[tuple[float, float], float]] = field(default_factory=list)

    def summary(self) -> RunSummary:
        """The run's summary (``apf-multi run --json`` is its ``to_dict()``)."""
        return summarize(self.trace, self.scenario, self.supervisor, self.wall_time)


def batch_key(scenario: Scenario) -> tuple[Any, ...]:
    """Scenarios with equal keys can step in one batch: the same number of robots (every
    other parameter, the step, stuck detection and control gains included, is per run)."""
    return (len(scenario.names),)


class BatchSimulation:
    """The stepping loop of ``B`` runs at once (state arrays with a leading run axis).

    At construction and after every :meth:`step` the new sample is taken: recorded (up to
    each run's ``steps`` steps), each robot's goal distance measured, robots within goal
    tolerance marked done (latched until :meth:`set_goal`), and the end of each run checked:
    :attr:`ended` says which runs are over (every robot arrived, the duration, a deadlock)
    and :meth:`end` why. The driver decides whether to stop a run there (:meth:`drop`).

    ``stop_when_arrived`` False: arriving is not an end. ``stop_on_deadlock`` (s): also end
    once every robot under way has been stuck that long. ``record_nav``: the trace keeps the
    planners' ``v_nav`` (a headless run knows it; a simulator that only sees commands not).
    The scenarios must have equal :func:`batch_key`; each run keeps its own step
    (:attr:`dt`, ``(B,)``), so its sample times (:attr:`times`) are its own.
    """

    def __init__(self, scenarios: Sequence[Scenario], *, steps: int | None = None,
                 stop_when_arrived: bool = True, stop_on_deadlock: float | None = None,
                 record_nav: bool = True) -> None:
        self.scenarios = list(scenarios)
        first = self.scenarios[0]
        if any(batch_key(s) != batch_key(first) for s in self.scenarios[1:]):
            raise ValueError("the runs of a batch need equal robot counts (batch_key)")
        runs = len(self.scenarios)
        self.dt: FloatArray = np.array([s.step for s in self.scenarios], dtype=float)
        self._dt = self.dt[:, None]  # (B, 1): against (B, N) arrays
        self.steps: IntArray = np.array([
            int(round(s.duration / s.step)) if steps is None else steps
            for s in self.scenarios], dtype=np.int64)
        self._shortest = int(self.steps.min())  # every run records up to this sample
        self.goals: FloatArray = np.stack([s.goals for s in self.scenarios]).astype(float)
        self.tol: FloatArray = np.array([[s.control.goal_tolerance] for s in self.scenarios])
        self.base = Base(np.stack([s.starts for s in self.scenarios]),
                         stack_limits([s.limits for s in self.scenarios]))
        self.active: BoolArray = np.ones(self.goals.shape[:-1], dtype=bool)
        self.slots: IntArray = np.arange(runs)  # the scenario of each run still in the batch
        self._all_slots = True  # no run has left: every recorder row is a run in order
        self.stop_when_arrived = stop_when_arrived
        d_min = np.array([[s.supervisor.d_min] for s in self.scenarios])
        self.deadlock = (DeadlockWatch(per_run([s.stuck for s in self.scenarios]),
                                       self.base.limits.v_max, d_min, stop_on_deadlock)
                         if stop_on_deadlock else None)
        self.recorder = TraceRecorder(first.names, v_nav=record_nav, runs=runs)
        self.k = 0
        self._deadlocked: BoolArray = np.zeros(runs, dtype=bool)
        self._no_runs: BoolArray = np.zeros(0, dtype=bool)
        self._watched: FloatArray = (self.deadlock.detector.slow_since
                                     if self.deadlock is not None else np.zeros(0))
        self.ended: BoolArray = np.zeros(runs, dtype=bool)
        self._arrived = self._over = self.ended
        self.distance = goal_distances(self.base.pose, self.goals)
        self._sample()

    @property
    def times(self) -> FloatArray:
        """Time of the current sample of each run (s, ``(B,)``: each run has its step)."""
        out: FloatArray = self.k * self.dt
        return out

    @property
    def runs(self) -> int:
        """Runs still in the batch."""
        return len(self.slots)

    def end(self, j: int) -> str | None:
        """Why run ``j`` (of those in the batch) is over at this sample, or None."""
        if self._arrived[j]:
            return "every robot is at its goal"
        if self._over[j]:
            return f"duration {int(self.steps[j]) * float(self.dt[j]):g} s reached"
        if self.deadlock is not None and self._deadlocked[j]:
            return f"deadlock: every robot under way stuck for {self.deadlock.hold:g} s"
        return None

    def set_goal(self, j: int, i: int, goal: tuple[float, float]) -> None:
        """A new goal for robot ``i`` of run ``j``: it is under way again."""
        self.goals[j, i] = goal
        self.active[j, i] = True
        self._update_ends(feed=False)

    def _slots(self, mask: BoolArray) -> IntArray | None:
        """Recorder rows of the runs ``mask`` (None: every row, in order)."""
        return None if self._all_slots and mask.all() else self.slots[mask]

    def step(self, v: FloatArray, w: FloatArray, v_nav: FloatArray | None = None,
             boosted: bool | BoolArray = False) -> None:
        """Apply the commands ``(B, N)`` answering the current sample for one step, take the
        next. ``boosted``: per run, did the strategy raise some robot's command?"""
        if self.k <= self._shortest:  # every run records this sample
            self.recorder.command(v, w, v_nav, boosted, None if self._all_slots else self.slots)
        else:
            rec = self.k <= self.steps
            if rec.any():
                self.recorder.command(v[rec], w[rec], None if v_nav is None else v_nav[rec],
                                      np.broadcast_to(boosted, rec.shape)[rec],
                                      self._slots(rec))
        self.base.step(v, w, self._dt)
        self.k += 1
        self._sample()

    def _sample(self) -> None:
        base, k = self.base, self.k
        if k <= self._shortest:  # every run records this sample
            self.recorder.add(k * self.dt, base.pose, base.v, base.w,
                              None if self._all_slots else self.slots)
        else:
            rec = k <= self.steps
            if rec.any():
                self.recorder.add(k * self.dt[rec], base.pose[rec], base.v[rec], base.w[rec],
                                  self._slots(rec))
        self.distance = goal_distances(base.pose, self.goals)
        self.active &= self.distance > self.tol
        self._update_ends()

    def _update_ends(self, feed: bool = True) -> None:
        """Which runs are over at this sample (``feed``: a new sample for the deadlock
        watch, of the runs not over otherwise; without one its last verdict stands)."""
        none = self._none()
        arrived: BoolArray = (np.asarray(~self.active.any(axis=-1)) if self.stop_when_arrived
                              else none)
        over: BoolArray = (np.asarray(self.k >= self.steps) if self.k >= self._shortest
                           else none)
        ended: BoolArray = arrived | over if self.k >= self._shortest else arrived
        any_ended = bool(ended.any())
        if self.deadlock is not None:
            if feed and (not any_ended or not ended.all()):
                now: Any = self.times[:, None]  # each run's time, against (B, N)
                verdict = self.deadlock.update(now, self.base.v, self.distance, self.active)
                if not any_ended:
                    self._deadlocked = verdict
                else:  # the runs that ended otherwise keep their watch as it was
                    detector, fed = self.deadlock.detector, ~ended
                    detector.slow_since = np.where(fed[:, None], detector.slow_since,
                                                   self._watched)
                    self._deadlocked = np.where(fed, verdict, self._deadlocked)
                self._watched = self.deadlock.detector.slow_since
            if self._deadlocked.any():
                ended = ended | self._deadlocked
                any_ended = True
        self._arrived, self._over, self.ended = arrived, over, ended
        self.any_ended = any_ended

    def _none(self) -> BoolArray:
        """No run (a shared all-False mask: never written)."""
        if len(self._no_runs) != len(self.slots):
            self._no_runs = np.zeros(len(self.slots), dtype=bool)
            self._no_runs.flags.writeable = False
        return self._no_runs

    def drop(self, keep: BoolArray) -> None:
        """Only the runs ``keep`` stay in the batch (the others' traces stay readable)."""
        if keep.all():
            return
        self._all_slots = False
        base = self.base
        base.pose, base.v, base.w = base.pose[keep], base.v[keep], base.w[keep]
        base.limits = _take_limits(base.limits, keep)
        self.slots, self.steps = self.slots[keep], self.steps[keep]
        self.dt = self.dt[keep]
        self._dt = self.dt[:, None]
        self._shortest = int(self.steps.min()) if len(self.steps) else 0
        self.goals, self.tol = self.goals[keep], self.tol[keep]
        self.active, self.distance = self.active[keep], self.distance[keep]
        self._deadlocked, self.ended = self._deadlocked[keep], self.ended[keep]
        self._arrived, self._over = self._arrived[keep], self._over[keep]
        if self.deadlock is not None:
            detector = self.deadlock.detector
            detector.params = take_rows(detector.params, keep)
            detector.slow_since = detector.slow_since[keep]
            self._watched = detector.slow_since
            detector.v_max = detector.v_max[keep]
            detector.d_min = np.asarray(detector.d_min)[keep]

    def trace(self, j: int, copy: bool = False) -> Trace:
        """The samples of run ``j`` (of those in the batch) recorded so far (``copy``:
        its own arrays, not views of the batch's buffers)."""
        slot = int(self.slots[j])
        size = min(self.k, int(self.steps[j])) + 1
        tr = self.recorder.trace(slot, size)
        tr.names = list(self.scenarios[slot].names)
        if copy:
            for f in fields(Trace):
                value = getattr(tr, f.name)
                if isinstance(value, np.ndarray):
                    setattr(tr, f.name, np.ascontiguousarray(value).copy())
        return tr


class Simulation:
    """One run's stepping loop: a :class:`BatchSimulation` of one, seen as arrays over its
    robots (what the ROS simulator node drives). :attr:`end` names why the run is over or
    is None; the driver decides whether to stop there (:attr:`done`)."""

    def __init__(self, scenario: Scenario, *, steps: int | None = None,
                 stop_when_arrived: bool = True, stop_on_deadlock: float | None = None,
                 record_nav: bool = True) -> None:
        self.scenario = scenario
        self.batch = BatchSimulation([scenario], steps=steps,
                                     stop_when_arrived=stop_when_arrived,
                                     stop_on_deadlock=stop_on_deadlock, record_nav=record_nav)
        self.dt = scenario.step
        self.steps = int(self.batch.steps[0])
        self.tol = scenario.control.goal_tolerance
        self.stop_when_arrived = stop_when_arrived
        self.deadlock = self.batch.deadlock

    @property
    def k(self) -> int:
        return self.batch.k

    @property
    def t(self) -> float:
        """Time of the current sample (s)."""
        return float(self.batch.times[0])

    @property
    def base(self) -> Base:
        return self.batch.base.row(0)

    @property
    def goals(self) -> FloatArray:
        row: FloatArray = self.batch.goals[0]
        return row

    @property
    def active(self) -> BoolArray:
        row: BoolArray = self.batch.active[0]
        return row

    @property
    def distance(self) -> FloatArray:
        row: FloatArray = self.batch.distance[0]
        return row

    @property
    def end(self) -> str | None:
        return self.batch.end(0)

    @property
    def done(self) -> bool:
        return self.end is not None

    @property
    def recording(self) -> bool:
        """Is the current sample within the run's ``steps`` (and so recorded)?"""
        return self.k <= self.steps

    def set_goal(self, i: int, goal: tuple[float, float]) -> None:
        """A new goal for robot ``i``: it is under way again."""
        self.batch.set_goal(0, i, goal)

    def step(self, v: FloatArray, w: FloatArray, v_nav: FloatArray | None = None,
             boosted: bool = False) -> None:
        """Apply the commands answering the current sample for one step, take the next."""
        self.batch.step(np.asarray(v, dtype=float)[None], np.asarray(w, dtype=float)[None],
                        None if v_nav is None else v_nav[None], boosted)

    def trace(self) -> Trace:
        """The samples recorded so far."""
        return self.batch.trace(0)


_Group = tuple[list[int] | None, Obstacles | ObstacleStack, Gains]
"""Runs planned in one pass (None: every run of the batch), what they plan with (a stack
of obstacles and per-run gains, :func:`stack_gains`, for a pass over several runs)."""


class _Planner:
    """The passes over the runs of a batch: the field, and the braking governor after each
    run's own rules. Runs whose obstacles stack (and whose vortex share is equal) share
    one dense pass, each with its own gains: equal capsule widths, and obstacle counts
    equal or, up to :data:`~apf_multi.core.geometry.PADDED_COUNT`, padded
    (:meth:`ObstacleStack.padded`: a strategy that drops obstacles keeps its runs in one
    pass); any other run (or a batch of one) is planned alone. The grouping is kept while
    every run plans with the same objects as the step before; planned again, a group's
    stack is rewritten only in the rows of the runs that changed (:func:`restack`)."""

    def __init__(self) -> None:
        self._seen: tuple[int, ...] = ()
        self._groups: list[_Group] = []
        self._keep: list[object] = []  # the objects whose ids _seen holds
        self._fixed: tuple[list[Preparation] | None, int] = (None, 0)  # (list, its length)
        self._steering: _Steering | None = None
        self._stacks: dict[tuple[Any, ...], tuple[list[Obstacles], ObstacleStack]] = {}

    def _plan(self, preps: list[Preparation], n: int
              ) -> list[_Group]:
        by_key: dict[tuple[Any, ...], list[int]] = {}
        for j, (obstacles, gains, _) in enumerate(preps):
            dense = n <= DENSE_ROBOT_LIMIT and n * obstacles.elements <= DENSE_ELEMENTS
            shape = stack_key(obstacles)
            if not dense:
                key: tuple[Any, ...] = ("alone", j)
            elif padded_runs(obstacles, gains.rho0_obstacle):  # counts may differ
                key = ("padded", shape[1:], gains.vortex)
            else:
                key = (shape, gains.vortex)
            by_key.setdefault(key, []).append(j)
        groups: list[_Group] = []
        stacks: dict[tuple[Any, ...], tuple[list[Obstacles], ObstacleStack]] = {}
        for key, rows in by_key.items():
            if key[0] == "alone" or len(rows) == 1:
                groups.extend(([j], preps[j][0], preps[j][1]) for j in rows)
            else:
                members = [preps[j][0] for j in rows]
                stack = restack(members, self._stacks.get(key))
                stacks[key] = (members, stack)
                gains = stack_gains([preps[j][1] for j in rows])
                groups.append((None if len(rows) == len(preps) else rows, stack, gains))
        self._stacks = stacks
        return groups

    def forces(self, seen: FloatArray, goals: FloatArray, radii: FloatArray,
               preps: list[Preparation], fixed: bool = False) -> ComplexArray:
        """The field force on every robot of every run ``(B, N)`` (extra forces added).
        ``fixed``: ``preps`` is a list that holds at every step (only shortened in place
        when runs leave), so the grouping need not be checked again while its length
        stays."""
        runs, n = radii.shape
        if runs == 1:
            obstacles, gains, extra = preps[0]
            if not (len(self._groups) == 1 and self._groups[0][1] is obstacles
                    and self._groups[0][2] is gains):
                self._groups = [([0], obstacles, gains)]
            return _field(seen[0], goals[0], radii[0], obstacles, gains, extra)[None]
        kept, length = self._fixed
        if kept is not preps or length != len(preps):  # (a fixed list is only shortened)
            ids = tuple([id(o) for o, _, _ in preps] + [id(g) for _, g, _ in preps])
            if ids != self._seen:
                self._groups = self._plan(preps, n)
                self._seen, self._keep = ids, [x for prep in preps for x in prep[:2]]
            self._fixed = (preps, len(preps)) if fixed else (None, 0)
        if len(self._groups) == 1 and self._groups[0][0] is None:
            _, stack, gains = self._groups[0]
            force = _field(seen, goals, radii, stack, gains, None)
        else:
            force = np.empty((runs, n), dtype=complex)
            for rows, group_obstacles, group_gains in self._groups:
                if isinstance(group_obstacles, Obstacles):  # alone: as run() plans it
                    (j,) = rows or (0,)
                    force[j] = _field(seen[j], goals[j], radii[j], group_obstacles,
                                      group_gains, None)
                else:
                    at = slice(None) if rows is None else rows
                    force[at] = _field(seen[at], goals[at], radii[at], group_obstacles,
                                       group_gains, None)
        for j, prep in enumerate(preps):
            extra = prep[2]
            if extra is not None:
                force[j] = force[j] + extra
        return force

    def finish(self, fleets: list[FleetController], v: FloatArray, w: FloatArray,
               seen: FloatArray, distance: FloatArray, active: BoolArray,
               radii: FloatArray) -> BoolArray:
        """Each run's strategy rules on its commands ``(v, w)`` (in place, after
        :meth:`forces` of this step), then the braking governor: one pass per stacked
        group (:func:`governor.govern_runs`) for the runs whose strategy's command is its
        rules then the governor, as :meth:`FleetController.finish` applies it otherwise.
        Which runs boosted some robot ``(B,)``."""
        steering = self._steering
        if (steering is None or steering.fleets is not fleets or len(fleets) != steering.runs
                or steering.groups is not self._groups):
            steering = self._steering = _Steering.of(fleets, self._groups)
        boosted = np.zeros(len(fleets), dtype=bool)
        for steered, stack, classes in steering.steered:
            boosted |= steer_runs(fleets, v, w, seen, distance, active, radii, stack, steered,
                                  classes)
        for j in steering.alone:
            f = fleets[j]
            before = f.boosts
            f.finish(v[j], w[j], seen[j], distance[j], active[j])
            boosted[j] = f.boosts != before
        governs, margin, a_max = steering.governs, steering.margin, steering.a_max
        if governs.any():
            for rows, obstacles, _ in self._groups:
                if not isinstance(obstacles, ObstacleStack):
                    continue
                at = slice(None) if rows is None else rows
                if not governs[at].any():
                    continue
                v_at = v if rows is None else v[at]
                governor.govern_runs(v_at, seen[at], radii[at], a_max[at], obstacles,
                                     active[at] & governs[at][:, None], margin[at], w[at])
                if rows is not None:
                    v[at] = v_at
        return boosted


@dataclass(frozen=True)
class _Steering:
    """How :meth:`_Planner.finish` splits a batch's runs, kept while the runs (the list
    ``fleets``, replaced when runs leave) and their grouping (the list ``groups``, replaced
    when it is planned again) are the same objects: the runs of each stacked group whose
    command is their rules then the governor (steered together, with their stack of
    obstacles), the runs finished alone, and the governor's per-run settings."""

    fleets: list[FleetController]
    runs: int
    groups: list[_Group]
    steered: list[tuple[list[int], ObstacleStack, StrategyClasses]]
    alone: list[int]
    governs: BoolArray
    margin: FloatArray
    a_max: FloatArray

    @classmethod
    def of(cls, fleets: list[FleetController], groups: list[_Group]) -> _Steering:
        governs = np.zeros(len(fleets), dtype=bool)
        margin = np.zeros(len(fleets))
        alone = np.ones(len(fleets), dtype=bool)
        steered_groups: list[tuple[list[int], ObstacleStack, StrategyClasses]] = []
        for rows, obstacles, _ in groups:
            if not isinstance(obstacles, ObstacleStack):
                continue
            members = list(range(len(fleets))) if rows is None else rows
            picked = [k for k, j in enumerate(members)
                      if fleets[j].strategy.command_is_rules_then_governor]
            if not picked:
                continue
            steered = [members[k] for k in picked]
            alone[steered] = False
            for j in steered:
                params = fleets[j].strategy.params
                governs[j], margin[j] = params.governor, params.governor_margin
            stack = obstacles if len(picked) == len(members) else obstacles.take(picked)
            steered_groups.append((steered, stack,
                                   by_strategy_class([fleets[j] for j in steered])))
        a_max = np.stack([f.fleet.limits.a_max for f in fleets])
        return cls(fleets, len(fleets), groups, steered_groups, np.flatnonzero(alone).tolist(),
                   governs, margin, a_max)


def _field(seen: FloatArray, goals: FloatArray, radii: FloatArray,
           obstacles: Obstacles | ObstacleStack, gains: Gains,
           extra: ComplexArray | None) -> ComplexArray:
    force = field_force(seen[..., :2], goals, radii, obstacles, gains)
    if extra is not None:
        force = force + extra
    return force


def run_batch(scenarios: Sequence[Scenario], supervisor: bool | None = None,
              max_steps: int | None = None, stop_when_arrived: bool = True,
              stop_on_deadlock: float | None = None) -> list[RunResult]:
    """Run scenarios to their ends, stepping those of equal :func:`batch_key` together; one
    result per scenario, in order, each equal to what :func:`run` gives it alone
    (``wall_time`` aside: a batched run's is its share of the batch's time).

    ``supervisor`` overrides each scenario's ``supervisor.enabled``. ``stop_on_deadlock``
    (seconds) also ends a run once every robot under way has been stuck that long.
    """
    results: list[RunResult | None] = [None] * len(scenarios)
    batches: dict[tuple[Any, ...], list[int]] = {}
    for i, s in enumerate(scenarios):
        batches.setdefault(batch_key(s), []).append(i)
    for members in batches.values():
        done = _lockstep([scenarios[i] for i in members], supervisor, max_steps,
                         stop_when_arrived, stop_on_deadlock)
        for i, result in zip(members, done, strict=True):
            results[i] = result
    return [r for r in results if r is not None]


def _lockstep(scenarios: list[Scenario], supervisor: bool | None, max_steps: int | None,
              stop_when_arrived: bool, stop_on_deadlock: float | None) -> list[RunResult]:
    """Run a batch of scenarios of equal :func:`batch_key` in lockstep."""
    uses = [s.supervisor.enabled if supervisor is None else supervisor for s in scenarios]
    fleets = [FleetController.for_scenario(s, use) for s, use in zip(scenarios, uses,
                                                                        strict=True)]
    began = time.perf_counter()
    sim = BatchSimulation(scenarios, steps=max_steps, stop_when_arrived=stop_when_arrived,
                          stop_on_deadlock=stop_on_deadlock)
    radii = np.stack([f.fleet.radii for f in fleets])
    limits = stack_limits([f.limits for f in fleets])
    control = per_run([f.control for f in fleets])
    planner = _Planner()
    live = list(fleets)
    classes = by_strategy_class(live)
    results: list[RunResult | None] = [None] * len(scenarios)
    share = 1.0 / len(scenarios)

    fixed_preps = [f.strategy.fixed_preparation for f in fleets]
    fixed = None if None in fixed_preps else cast(list[Preparation], fixed_preps)
    # ... every run's preparation, when no strategy of the batch prepares anything

    def finish_ended() -> None:
        nonlocal radii, limits, control, live, classes
        if not sim.any_ended:
            return
        wall = (time.perf_counter() - began) * share
        for j in np.flatnonzero(sim.ended):
            slot, fleet = int(sim.slots[j]), live[j]
            results[slot] = RunResult(scenarios[slot], uses[slot], sim.trace(int(j), copy=True),
                                      wall, fleet.boosts, fleet.name,
                                      fleet.strategy.added_obstacles)
        keep = ~sim.ended
        live = [f for f, k in zip(live, keep, strict=True) if k]
        classes = by_strategy_class(live)
        if fixed is not None:
            fixed[:] = [prep for prep, k in zip(fixed, keep, strict=True) if k]
        radii, limits, control = radii[keep], _take_limits(limits, keep), take_rows(control, keep)
        sim.drop(keep)

    finish_ended()
    while sim.runs:
        pose, speed, distance, active = sim.base.pose, sim.base.v, sim.distance, sim.active
        seen = observe(pose)
        preps = fixed if fixed is not None else prepare_runs(live, sim.times, pose, speed,
                                                             distance, classes)
        force = planner.forces(seen, sim.goals, radii, preps, fixed is not None)
        v, w = field_command(force, seen, control, limits, active)
        v_nav = v.copy()
        boosted = planner.finish(live, v, w, seen, distance, active, radii)
        sim.step(v, w, v_nav, boosted)
        finish_ended()
    return [r for r in results if r is not None]


def run(scenario: Scenario, supervisor: bool | None = None, max_steps: int | None = None,
        stop_when_arrived: bool = True, stop_on_deadlock: float | None = None) -> RunResult:
    """Run a scenario to its end: all robots at their goals, or its duration (a batch of
    one of :func:`run_batch`).

    ``supervisor`` overrides the scenario's ``supervisor.enabled``. ``stop_on_deadlock``
    (seconds) also ends the run once every robot under way has been stuck that long.
    """
    return run_batch([scenario], supervisor, max_steps, stop_when_arrived, stop_on_deadlock)[0]
