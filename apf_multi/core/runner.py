"""The stepping loop: :class:`BatchSimulation` (the bases, who is under way, the recording,
the end) of one or many runs stepped together, and :func:`run_batch` / :func:`run`, the
headless runner that drives it with one :class:`FleetController` per run.

One step, for every robot of every run at once:

1. each run's strategy does its bookkeeping and says what the field plans with
   (:meth:`FleetController.prepare`); the field force at the current poses of every run
   is turned into commands in one pass (:func:`plan` over a run axis, runs grouped by
   obstacle shape and gains); each run's strategy changes its commands
   (:meth:`FleetController.finish`);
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
from typing import Any

import numpy as np

from apf_multi.core.control import Limits, limit_command
from apf_multi.core.fields import DENSE_ELEMENTS, Gains
from apf_multi.core.fleet import FleetController, field_command, goal_distances, observe
from apf_multi.core.geometry import DENSE_ROBOT_LIMIT, Obstacles, ObstacleStack, stack_key
from apf_multi.core.kinematics import integrate_unicycle
from apf_multi.core.metrics import RunSummary, summarize
from apf_multi.core.scenario import Scenario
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

    def step(self, v_cmd: FloatArray, w_cmd: FloatArray, dt: float) -> None:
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
    """Scenarios with equal keys can step in one batch: same robots (count and names), step,
    stuck detection and control gains (what the loop applies to every run at once)."""
    return (tuple(scenario.names), scenario.step, scenario.stuck, scenario.control)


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
    The scenarios must have equal :func:`batch_key`.
    """

    def __init__(self, scenarios: Sequence[Scenario], *, steps: int | None = None,
                 stop_when_arrived: bool = True, stop_on_deadlock: float | None = None,
                 record_nav: bool = True) -> None:
        self.scenarios = list(scenarios)
        first = self.scenarios[0]
        if any(batch_key(s) != batch_key(first) for s in self.scenarios[1:]):
            raise ValueError("the runs of a batch need equal robots, step, stuck detection "
                             "and control gains (batch_key)")
        runs = len(self.scenarios)
        self.dt = first.step
        self.steps: IntArray = np.array([
            int(round(s.duration / self.dt)) if steps is None else steps
            for s in self.scenarios], dtype=np.int64)
        self.goals: FloatArray = np.stack([s.goals for s in self.scenarios]).astype(float)
        self.tol: FloatArray = np.array([[s.control.goal_tolerance] for s in self.scenarios])
        self.base = Base(np.stack([s.starts for s in self.scenarios]),
                         stack_limits([s.limits for s in self.scenarios]))
        self.active: BoolArray = np.ones(self.goals.shape[:-1], dtype=bool)
        self.slots: IntArray = np.arange(runs)  # the scenario of each run still in the batch
        self._all_slots = True  # no run has left: every recorder row is a run in order
        self.stop_when_arrived = stop_when_arrived
        d_min = np.array([[s.supervisor.d_min] for s in self.scenarios])
        self.deadlock = (DeadlockWatch(first.stuck, self.base.limits.v_max, d_min,
                                       stop_on_deadlock)
                         if stop_on_deadlock else None)
        self.recorder = TraceRecorder(first.names, v_nav=record_nav, runs=runs)
        self.k = 0
        self._deadlocked: BoolArray = np.zeros(runs, dtype=bool)
        self.ended: BoolArray = np.zeros(runs, dtype=bool)
        self._arrived = self._over = self.ended
        self.distance = goal_distances(self.base.pose, self.goals)
        self._sample()

    @property
    def t(self) -> float:
        """Time of the current sample (s)."""
        return self.k * self.dt

    @property
    def runs(self) -> int:
        """Runs still in the batch."""
        return len(self.slots)

    def end(self, j: int) -> str | None:
        """Why run ``j`` (of those in the batch) is over at this sample, or None."""
        if self._arrived[j]:
            return "every robot is at its goal"
        if self._over[j]:
            return f"duration {int(self.steps[j]) * self.dt:g} s reached"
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
        rec = self.k <= self.steps
        if rec.all():
            self.recorder.command(v, w, v_nav, boosted, self._slots(rec))
        elif rec.any():
            self.recorder.command(v[rec], w[rec], None if v_nav is None else v_nav[rec],
                                  np.broadcast_to(boosted, rec.shape)[rec], self._slots(rec))
        self.base.step(v, w, self.dt)
        self.k += 1
        self._sample()

    def _sample(self) -> None:
        base, k = self.base, self.k
        rec = k <= self.steps
        if rec.all():
            self.recorder.add(k * self.dt, base.pose, base.v, base.w, self._slots(rec))
        elif rec.any():
            self.recorder.add(k * self.dt, base.pose[rec], base.v[rec], base.w[rec],
                              self._slots(rec))
        self.distance = goal_distances(base.pose, self.goals)
        self.active &= self.distance > self.tol
        self._update_ends()

    def _update_ends(self, feed: bool = True) -> None:
        """Which runs are over at this sample (``feed``: a new sample for the deadlock
        watch, of the runs not over otherwise; without one its last verdict stands)."""
        arrived: BoolArray = (np.asarray(~self.active.any(axis=-1)) if self.stop_when_arrived
                              else self._none())
        over = self.k >= self.steps
        ended = arrived | over
        if self.deadlock is not None:
            fed = ~ended
            if feed and fed.any():
                if fed.all():
                    self._deadlocked = self.deadlock.update(self.t, self.base.v,
                                                            self.distance, self.active)
                else:  # the runs that ended otherwise keep their watch as it was
                    detector = self.deadlock.detector
                    before = detector.slow_since
                    verdict = self.deadlock.update(self.t, self.base.v, self.distance,
                                                   self.active)
                    detector.slow_since = np.where(fed[:, None], detector.slow_since, before)
                    self._deadlocked = np.where(fed, verdict, self._deadlocked)
            ended = ended | self._deadlocked
        self._arrived, self._over, self.ended = arrived, over, np.asarray(ended)

    def _none(self) -> BoolArray:
        return np.zeros(len(self.slots), dtype=bool)

    def drop(self, keep: BoolArray) -> None:
        """Only the runs ``keep`` stay in the batch (the others' traces stay readable)."""
        if keep.all():
            return
        self._all_slots = False
        base = self.base
        base.pose, base.v, base.w = base.pose[keep], base.v[keep], base.w[keep]
        base.limits = _take_limits(base.limits, keep)
        self.slots, self.steps = self.slots[keep], self.steps[keep]
        self.goals, self.tol = self.goals[keep], self.tol[keep]
        self.active, self.distance = self.active[keep], self.distance[keep]
        self._deadlocked, self.ended = self._deadlocked[keep], self.ended[keep]
        self._arrived, self._over = self._arrived[keep], self._over[keep]
        if self.deadlock is not None:
            detector = self.deadlock.detector
            detector.slow_since = detector.slow_since[keep]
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
        self.dt = self.batch.dt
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
        return self.batch.t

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


class _Planner:
    """The field's pass over the runs of a batch: runs whose obstacles stack and whose gains
    are equal share one dense pass; any other run (or a batch of one) is planned alone."""

    def __init__(self) -> None:
        self._stacks: dict[tuple[int, ...], tuple[list[Obstacles], ObstacleStack]] = {}

    def stacked(self, obstacles: list[Obstacles]) -> ObstacleStack:
        key = tuple(id(o) for o in obstacles)
        hit = self._stacks.get(key)
        if hit is None:
            if len(self._stacks) > 64:
                self._stacks.clear()
            hit = (obstacles, ObstacleStack.of(obstacles))  # keeps the objects (their ids)
            self._stacks[key] = hit
        return hit[1]

    def forces(self, seen: FloatArray, goals: FloatArray, radii: FloatArray,
               preps: list[tuple[Obstacles, Gains, ComplexArray | None]]) -> ComplexArray:
        """The field force on every robot of every run ``(B, N)`` (extra forces added)."""
        runs, n = radii.shape
        if runs == 1:
            obstacles, gains, extra = preps[0]
            return _field(seen[0], goals[0], radii[0], obstacles, gains, extra)[None]
        groups: dict[tuple[Any, ...], list[int]] = {}
        for j, (obstacles, gains, _) in enumerate(preps):
            dense = (n <= DENSE_ROBOT_LIMIT
                     and n * obstacles.elements <= DENSE_ELEMENTS)
            key = (stack_key(obstacles), gains) if dense else ("alone", j)
            groups.setdefault(key, []).append(j)
        force = np.empty((runs, n), dtype=complex)
        for key, rows in groups.items():
            if key[0] == "alone":
                (j,) = rows
                obstacles, gains, extra = preps[j]
                force[j] = _field(seen[j], goals[j], radii[j], obstacles, gains, extra)
                continue
            gains = preps[rows[0]][1]
            if len(rows) == runs:
                at: slice | list[int] = slice(None)
            else:
                at = rows
            stack = self.stacked([preps[j][0] for j in rows])
            force[at] = _field(seen[at], goals[at], radii[at], stack, gains, None)
            for j in rows:
                extra = preps[j][2]
                if extra is not None:
                    force[j] = force[j] + extra
        return force


def _field(seen: FloatArray, goals: FloatArray, radii: FloatArray,
           obstacles: Obstacles | ObstacleStack, gains: Gains,
           extra: ComplexArray | None) -> ComplexArray:
    from apf_multi.core.fields import field_force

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
    control = fleets[0].control
    planner = _Planner()
    live = list(fleets)
    results: list[RunResult | None] = [None] * len(scenarios)
    share = 1.0 / len(scenarios)

    def finish_ended() -> None:
        nonlocal radii, limits, live
        if not sim.ended.any():
            return
        wall = (time.perf_counter() - began) * share
        for j in np.flatnonzero(sim.ended):
            slot, fleet = int(sim.slots[j]), live[j]
            results[slot] = RunResult(scenarios[slot], uses[slot], sim.trace(int(j), copy=True),
                                      wall, fleet.boosts, fleet.name,
                                      fleet.strategy.added_obstacles)
        keep = ~sim.ended
        live = [f for f, k in zip(live, keep, strict=True) if k]
        radii, limits = radii[keep], _take_limits(limits, keep)
        sim.drop(keep)

    finish_ended()
    while sim.runs:
        t, pose, speed, distance, active = (sim.t, sim.base.pose, sim.base.v, sim.distance,
                                            sim.active)
        seen = observe(pose)
        preps = [f.prepare(t, pose[j], speed[j], distance[j]) for j, f in enumerate(live)]
        force = planner.forces(seen, sim.goals, radii, preps)
        v, w = field_command(force, seen, control, limits, active)
        v_nav = v.copy()
        boosted = np.zeros(len(live), dtype=bool)
        for j, f in enumerate(live):
            boosted[j] = bool(np.count_nonzero(f.finish(v[j], w[j], seen[j], distance[j],
                                                        active[j])))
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
