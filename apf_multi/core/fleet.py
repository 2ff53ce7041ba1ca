"""One control step of the fleet: the field's command for every robot, then the strategy's.

:class:`FleetController` is the one place that composes the APF planner
(:func:`plan`) with an escape strategy (:mod:`apf_multi.core.strategies`). The headless
runner calls :meth:`FleetController.step` every step for the whole fleet; a ROS planner
node that runs a planner-side strategy calls it with its view of the fleet and keeps its
own row, so a lockstep ROS run equals the headless one.

Per step, in this order: the strategy's bookkeeping on the true state; the field force at
the observed poses plus the strategy's extra force, turned into ``(v, w)`` (inactive robots
get zero); ``v_nav`` is that linear command; then the strategy's speed rules change
``(v, w)`` and say which robots they boosted.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, cast

import numpy as np

from apf_multi.core import strategies
from apf_multi.core.control import ControlGains, Limits, force_to_command
from apf_multi.core.fields import Gains, field_force
from apf_multi.core.frames import observed_yaw
from apf_multi.core.geometry import Obstacles, ObstacleStack
from apf_multi.core.scenario import Scenario
from apf_multi.core.strategies import Fleet, Strategy, StrategyInfo, StrategyParams
from apf_multi.core.strategies.base import Preparation
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray


def plan(
    pose: FloatArray,
    goals: FloatArray,
    radii: FloatArray,
    obstacles: Obstacles | ObstacleStack,
    gains: Gains,
    control: ControlGains,
    limits: Limits,
    active: BoolArray,
    extra_force: ComplexArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """APF command ``(v, w)`` for every robot; inactive robots (at their goal) get zero.

    ``extra_force`` (complex, one per robot) is added to the field force first. A batch of
    runs is a leading axis of every array, with an :class:`ObstacleStack` and ``limits``
    of shape ``(B, N)``.
    """
    force = field_force(pose[..., :2], goals, radii, obstacles, gains)
    if extra_force is not None:
        force = force + extra_force
    return field_command(force, pose, control, limits, active)


def field_command(force: ComplexArray, pose: FloatArray, control: ControlGains,
                  limits: Limits, active: BoolArray) -> tuple[FloatArray, FloatArray]:
    """The second half of :func:`plan`: the command ``(v, w)`` of the field force ``force``
    at ``pose``; inactive robots get zero."""
    v, w = force_to_command(force, pose[..., 2], control, limits)
    return v * active, w * active


def observe(pose: FloatArray) -> FloatArray:
    """Poses as planners receive them: headings round-tripped through a quaternion."""
    seen = pose.copy()
    seen[..., 2] = observed_yaw(pose[..., 2])
    return seen


def goal_distances(pose: FloatArray, goals: FloatArray) -> FloatArray:
    """Each robot's distance to its goal (``sqrt`` of the squares: hypot rounds apart)."""
    d = pose[..., :2] - goals
    out: FloatArray = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    return out


def scenario_fleet(scenario: Scenario) -> Fleet:
    """The :class:`~apf_multi.core.strategies.Fleet` of a scenario's robots."""
    return Fleet(radii=scenario.radii, limits=scenario.limits, control=scenario.control,
                 gains=scenario.gains, goals=scenario.goals, master=scenario.master_index,
                 obstacles=scenario.obstacles, stuck=scenario.stuck)


class StepResult(NamedTuple):
    """One control step: ``v_nav`` the field's linear command before the strategy's rules,
    ``(v, w)`` the commands after them, ``boosted`` the robots whose speed a rule raised
    (arrays over robots)."""

    v_nav: FloatArray
    v: FloatArray
    w: FloatArray
    boosted: BoolArray

    @property
    def any_boosted(self) -> bool:
        return bool(np.count_nonzero(self.boosted))


class FleetController:
    """The fleet's control step under one strategy, with that strategy's run state.

    ``gains``, ``control``, ``limits`` (what the field plans with) start as the fleet's and
    may be replaced at run time (a planner's parameters); :meth:`set_obstacles` gives new
    known obstacles. A new run (e.g. a new goal) is a new controller.
    """

    def __init__(self, fleet: Fleet, strategy: str = strategies.NONE,
                 params: StrategyParams | None = None) -> None:
        self.fleet = fleet
        self.info: StrategyInfo = strategies.get(strategy)
        self.strategy: Strategy[StrategyParams] = self.info.create(fleet, params)
        self.control = fleet.control
        self.limits = fleet.limits
        self.boosts = 0  # boosted robot-steps

    @classmethod
    def for_scenario(cls, scenario: Scenario, enabled: bool = True,
                     strategy: str | None = None) -> FleetController:
        """The scenario's robots under its ``supervisor`` strategy (or ``strategy``), with
        its parameters; ``enabled`` False means ``none``."""
        name = (strategy or scenario.supervisor.strategy) if enabled else strategies.NONE
        return cls(scenario_fleet(scenario), name, scenario.supervisor.params(name))

    @property
    def name(self) -> str:
        return self.info.name

    @property
    def gains(self) -> Gains:
        """The field gains (before the strategy's own change, see :meth:`field_gains`)."""
        return self.strategy.gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self.strategy.gains = gains

    @property
    def field_gains(self) -> Gains:
        """The gains the field plans with under the strategy (``vortex`` rotates them)."""
        return self.strategy.field_gains(self.strategy.gains)

    @property
    def obstacles(self) -> Obstacles:
        """What the field plans with (the known obstacles and any the strategy added)."""
        return self.strategy.obstacles

    def set_obstacles(self, obstacles: Obstacles) -> None:
        """New known obstacles (no-op when they are the same object)."""
        if obstacles is not self.strategy.base_obstacles:
            self.strategy.set_obstacles(obstacles)

    def step(self, t: float, pose: FloatArray, goals: FloatArray, active: BoolArray, *,
             seen: FloatArray | None = None, speed: FloatArray | None = None,
             distance: FloatArray | None = None) -> StepResult:
        """One control step of every robot at time ``t`` (s).

        ``pose`` ``(N, 3)`` and ``speed`` ``(N,)`` are the true state (the strategy's
        bookkeeping; speed defaults to zero: the planner-side strategies do not read it),
        ``seen`` the poses as the planners receive them (default ``pose``), ``distance``
        each robot's distance to its goal (default: from ``pose``), ``active`` the robots
        still under way.
        """
        seen = pose if seen is None else seen
        speed = np.zeros(len(pose)) if speed is None else speed
        distance = goal_distances(pose, goals) if distance is None else distance
        obstacles, gains, extra = self.prepare(t, pose, speed, distance)
        v, w = plan(seen, goals, self.fleet.radii, obstacles, gains, self.control,
                    self.limits, active, extra)
        v_nav = v.copy()
        boosted = self.finish(v, w, seen, distance, active)
        return StepResult(v_nav, v, w, boosted)

    def prepare(self, t: float, pose: FloatArray, speed: FloatArray, distance: FloatArray
                ) -> Preparation:
        """The first half of :meth:`step`: the strategy's bookkeeping on the true state,
        then what the field plans with: obstacles, gains, the strategy's extra force
        (:meth:`Strategy.prepare`; a batched runner calls :func:`prepare_runs`, plans every
        run at once, then :func:`steer_runs`)."""
        return self.strategy.prepare(t, pose, speed, distance)

    def finish(self, v: FloatArray, w: FloatArray, seen: FloatArray, distance: FloatArray,
               active: BoolArray) -> BoolArray:
        """The second half of :meth:`step`: the strategy's command (its speed rules, then
        the braking governor) changes the field's command ``(v, w)`` in place; returns the
        robots they boosted (and counts them). The batched runner calls :func:`steer_runs`
        and governs the runs at once instead, where it can."""
        boosted = self.strategy.command(v, w, seen, distance, active)
        self.boosts += int(np.count_nonzero(boosted))
        return boosted

StrategyClasses = dict[type[Strategy[StrategyParams]], list[int]]
"""Controllers' indices by strategy class, in order (:func:`by_strategy_class`)."""


def by_strategy_class(controllers: Sequence[FleetController]) -> StrategyClasses:
    """The controllers' indices by strategy class, in order (a batch keeps it while its
    runs are the same and hands it to :func:`prepare_runs` and :func:`steer_runs`)."""
    by_class: StrategyClasses = {}
    for j, c in enumerate(controllers):
        by_class.setdefault(type(c.strategy), []).append(j)
    return by_class


def prepare_runs(controllers: Sequence[FleetController], t: FloatArray, pose: FloatArray,
                 speed: FloatArray, distance: FloatArray,
                 classes: StrategyClasses | None = None) -> list[Preparation]:
    """:meth:`FleetController.prepare` of several runs at once (``t`` ``(B,)``, the state
    arrays with a leading run axis): each strategy class's hooks in one call over its runs
    (:meth:`Strategy.prepare_batch`); one preparation per run, in order. ``classes``:
    :func:`by_strategy_class` of ``controllers``, when the caller keeps it."""
    by_class = by_strategy_class(controllers) if classes is None else classes
    if len(by_class) == 1:
        ((cls, _),) = by_class.items()
        return cls.prepare_batch([c.strategy for c in controllers], t, pose, speed, distance)
    out: list[Preparation | None] = [None] * len(controllers)
    for cls, rows in by_class.items():
        preps = cls.prepare_batch([controllers[j].strategy for j in rows], t[rows], pose[rows],
                                 speed[rows], distance[rows])
        for j, prep in zip(rows, preps, strict=True):
            out[j] = prep
    assert None not in out, "every run is of some class"
    return cast(list[Preparation], out)


def steer_runs(controllers: Sequence[FleetController], v: FloatArray, w: FloatArray,
               seen: FloatArray, distance: FloatArray, active: BoolArray, radii: FloatArray,
               obstacles: ObstacleStack, rows: Sequence[int] | None = None,
               classes: StrategyClasses | None = None) -> BoolArray:
    """:meth:`FleetController.finish` without the governor (``governor=False``) of several
    runs at once, in place on ``v``, ``w`` ``(B, N)``: each strategy class's rules in one
    call over its runs (:meth:`Strategy.steer_batch`), boosts counted per controller.
    ``rows`` the runs to steer (default: all), ``obstacles`` theirs, stacked in that
    order; ``radii`` ``(B, N)``; ``classes``: :func:`by_strategy_class` of the runs
    steered, when the caller keeps it. Which runs boosted some robot ``(B,)``."""
    members = list(range(len(controllers))) if rows is None else list(rows)
    picked = [controllers[j] for j in members]
    boosted = np.zeros(v.shape, dtype=bool)
    for cls, at in (by_strategy_class(picked) if classes is None else classes).items():
        runs = [picked[k].strategy for k in at]
        if len(at) == len(controllers):  # the whole batch: no copies
            boosted = cls.steer_batch(runs, v, w, seen, distance, active, radii, obstacles)
            continue
        stack = obstacles if len(at) == len(picked) else obstacles.take(at)
        idx = [members[k] for k in at]
        v_at, w_at = v[idx], w[idx]
        boosted[idx] = cls.steer_batch(runs, v_at, w_at, seen[idx], distance[idx],
                                       active[idx], radii[idx], stack)
        v[idx], w[idx] = v_at, w_at
    counts = np.count_nonzero(boosted, axis=-1)
    for j in np.flatnonzero(counts).tolist():
        controllers[j].boosts += int(counts[j])
    out: BoolArray = counts > 0
    return out
