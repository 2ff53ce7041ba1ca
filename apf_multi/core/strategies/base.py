"""What every escape strategy is made of: its parameters, the fleet it steers, its hooks.

A strategy is a class with a frozen parameters dataclass and three hooks the fleet's control
step calls in this order (see :class:`apf_multi.core.fleet.FleetController`):

1. :meth:`Strategy.before_plan` with the true state (bookkeeping: stuck, progress);
2. :meth:`Strategy.extra_force` adds a force to the field's (complex, one per robot);
3. :meth:`Strategy.command` changes the field's command ``(v, w)`` in place and returns
   which robots it boosted: the strategy's own rules (:meth:`Strategy.steer`, what a
   strategy overrides), then the braking governor when ``governor`` is on.

Its state is arrays over robots, never per-robot objects, so a batch axis can be added.
A batched runner (a sweep chunk's runs) calls the hooks' batch forms once per step for all
runs of a class, :meth:`Strategy.prepare_runs` (hooks 1 and 2) and
:meth:`Strategy.steer_runs` (the rules; the governor is then one pass over the runs); by
default they call each run's hooks, and a class may override them with a vectorized pass
that gives each run, to the bit, what its own hooks give. Such a class names the hooks its
pass stands for (``steer_runs_stands_for``, ``prepare_runs_stands_for``); the runner calls
:meth:`Strategy.steer_batch` / :meth:`Strategy.prepare_batch`, which serve a subclass that
replaced one of them run by run instead. Tests:
test/core/test_batch_hooks.py (batch forms against each run's hooks on random states) and
the batch equality tests of test/core/test_runner.py.

Parameters are the keys of a scenario's ``supervisor:`` block: each field of a parameters
dataclass is a :func:`knob` that carries its range, and scenario validation reads them from
there (:mod:`apf_multi.core.strategies`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Literal, TypeVar

import numpy as np

from apf_multi.core.columns import per_run
from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains
from apf_multi.core.geometry import Obstacles, ObstacleStack
from apf_multi.core.strategies import governor
from apf_multi.core.strategies.governor import GOVERNOR_MARGIN
from apf_multi.core.supervisor import StuckDetector, StuckParams
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray

KnobKind = Literal["positive", "count", "flag"]
"""``positive``: a finite number > 0 (at most 1e6 in magnitude); ``count``: an integer in
``[0, 2**63)`` (seeds); ``flag``: ``true`` or ``false``."""


@dataclass(frozen=True)
class Knob:
    """The range and meaning of one strategy parameter (a ``supervisor:`` key)."""

    kind: KnobKind
    doc: str


def knob(default: float, doc: str, kind: KnobKind = "positive") -> Any:
    """A parameters-dataclass field with its :class:`Knob` (``field(default=...)``)."""
    return dataclasses.field(default=default, metadata={"knob": Knob(kind, doc)})


@dataclass(frozen=True)
class StrategyParams:
    """Base of every strategy's parameters (frozen dataclasses of :func:`knob` fields).

    Every strategy has the braking governor's switch and margin
    (:mod:`apf_multi.core.strategies.governor`): ``governor: true`` (the default) caps each
    robot's speed so it can stop short of whatever it approaches, after the strategy's own
    rules; ``governor: false`` leaves the strategy's command as it is (``paper`` with it off
    is the paper's algorithm as written).
    """

    governor: bool = knob(True, "braking governor on: no robot approaches an obstacle or "
                                "robot faster than it can stop", kind="flag")
    governor_margin: float = knob(GOVERNOR_MARGIN,
                                  "clearance the braking governor keeps in reserve (m)")

    @classmethod
    def knobs(cls) -> dict[str, tuple[float, Knob]]:
        """``{key: (default, Knob)}`` of this strategy's ``supervisor:`` keys."""
        out: dict[str, tuple[float, Knob]] = {}
        for f in dataclasses.fields(cls):
            spec = f.metadata.get("knob")
            if not isinstance(spec, Knob):
                raise TypeError(f"{cls.__name__}.{f.name} is not a knob()")
            out[f.name] = (f.default, spec)  # type: ignore[assignment]
        return out

    @classmethod
    def from_values(cls, values: dict[str, float]) -> StrategyParams:
        """The parameters from a ``supervisor:`` block's values (defaults for the rest;
        keys of other strategies are ignored)."""
        mine: dict[str, Any] = {k: v for k, v in values.items() if k in cls.knobs()}
        return cls(**mine)


@dataclass(frozen=True)
class Fleet:
    """What a strategy knows of the robots it steers; fixed for a run (arrays over robots).

    ``gains`` are the field's (before the strategy's own changes); ``obstacles`` the known
    static ones; ``master`` the robot the paper's rule boosts (None: no master).
    """

    radii: FloatArray
    limits: Limits
    control: ControlGains
    gains: Gains
    goals: FloatArray
    master: int | None
    obstacles: Obstacles
    stuck: StuckParams

    @property
    def n(self) -> int:
        return len(self.radii)


Preparation = tuple[Obstacles, Gains, ComplexArray | None]
"""What a run's field plans a step with: obstacles, gains, the strategy's extra force."""

PREPARE_HOOKS = ("prepare", "before_plan", "field_gains", "extra_force")
"""The hooks :meth:`Strategy.prepare_runs` stands for."""

P = TypeVar("P", bound=StrategyParams, covariant=True)
"""A strategy's parameters type."""


def _defined(cls: type, name: str) -> object:
    """Attribute ``name`` as the first class of ``cls``'s MRO that defines it holds it (the
    function, classmethod or property object itself)."""
    for klass in cls.__mro__:
        if name in vars(klass):
            return vars(klass)[name]
    raise AttributeError(f"{cls.__name__} has no {name!r}")


class Strategy(Generic[P]):
    """Base strategy: plain APF (every hook does nothing). One instance is one run's state
    with its parameters ``params`` (of ``params_type``).

    ``obstacles`` is what the field plans with (a strategy may add to the known ones);
    ``gains`` the field gains the strategy computes its own forces with.
    """

    params_type: ClassVar[type[StrategyParams]] = StrategyParams

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A class that writes a batch form names the hooks it stands for."""
        super().__init_subclass__(**kwargs)
        for batch in ("steer_runs", "prepare_runs"):
            if batch in vars(cls) and f"{batch}_stands_for" not in vars(cls):
                raise TypeError(f"{cls.__name__} overrides {batch}: set {batch}_stands_for "
                                "to the hooks it does the work of")
        cls.batch_forms_held = frozenset(batch for batch in ("steer_runs", "prepare_runs")
                                         if cls.batch_form_holds(batch))

    batch_forms_held: ClassVar[frozenset[str]] = frozenset(("steer_runs", "prepare_runs"))
    """The batch forms that serve this class (:meth:`batch_form_holds`), decided once when
    the class is made: a hook assigned to the class later is not seen."""

    def __init__(self, fleet: Fleet, params: P) -> None:
        self.fleet = fleet
        self.params: P = params
        self.gains = fleet.gains
        self.base_obstacles = fleet.obstacles
        self.obstacles = fleet.obstacles

    def field_gains(self, gains: Gains) -> Gains:
        """The gains the field plans with under this strategy (default: ``gains``)."""
        return gains

    def set_obstacles(self, obstacles: Obstacles) -> None:
        """New known obstacles (e.g. a planner's latest obstacle message)."""
        self.base_obstacles = self.obstacles = obstacles

    @property
    def added_obstacles(self) -> list[tuple[tuple[float, float], float]]:
        """Circles ``((x, y), r)`` the strategy added to the known obstacles."""
        return []

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        """Bookkeeping from the true state: poses ``(N, 3)``, speeds and goal distances."""

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> ComplexArray | None:
        """A force added to the field's (complex, one per robot), or None."""
        return None

    def prepare(self, t: float, pose: FloatArray, speed: FloatArray, distance: FloatArray
                ) -> Preparation:
        """Hooks 1 and 2: :meth:`before_plan`, then what the field plans with: the
        obstacles, the gains (:meth:`field_gains`) and :meth:`extra_force`."""
        self.before_plan(t, pose, speed, distance)
        gains = self.field_gains(self.gains)
        return self.obstacles, gains, self.extra_force(t, distance, gains.k_att)

    prepare_runs_stands_for: ClassVar[tuple[str, ...]] = ()
    """The hooks a class's own :meth:`prepare_runs` does not call but does the work of:
    a subclass that replaces one of them gets each run's :meth:`prepare`."""

    @classmethod
    def prepare_runs(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                     pose: FloatArray, speed: FloatArray, distance: FloatArray
                     ) -> list[Preparation]:
        """:meth:`prepare` of several runs of this class at once: ``t`` ``(B,)`` each
        run's time, ``pose`` ``(B, N, 3)``, ``speed`` and ``distance`` ``(B, N)``; one
        preparation per run. Default: :meth:`prepare_each`. A class overrides it with
        vectorized bookkeeping that gives each run what its own :meth:`prepare` gives, to
        the bit (and sets ``prepare_runs_stands_for``)."""
        return cls.prepare_each(runs, t, pose, speed, distance)

    @classmethod
    def prepare_each(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                     pose: FloatArray, speed: FloatArray, distance: FloatArray
                     ) -> list[Preparation]:
        """Each run's :meth:`prepare` (what a batch form falls back to)."""
        times = t.tolist()
        return [run.prepare(times[j], pose[j], speed[j], distance[j])
                for j, run in enumerate(runs)]

    @classmethod
    def prepare_batch(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                      pose: FloatArray, speed: FloatArray, distance: FloatArray
                      ) -> list[Preparation]:
        """The batched runner's call: :meth:`prepare_runs` where it serves this class
        (:attr:`batch_forms_held`), else :meth:`prepare_each`."""
        form = cls.prepare_runs if "prepare_runs" in cls.batch_forms_held else cls.prepare_each
        return form(runs, t, pose, speed, distance)

    @classmethod
    def keeps_hooks_of(cls, owner: type[Strategy[StrategyParams]], *hooks: str) -> bool:
        """Does this class use ``owner``'s ``hooks`` (no subclass of ``owner`` replaced
        them)? A batch form written for ``owner``'s hooks holds only then. Hooks are
        compared as the classes define them (a classmethod read off a class is a new bound
        method at every read, never the same object)."""
        return all(_defined(cls, h) is _defined(owner, h) for h in hooks)

    @classmethod
    def batch_form_holds(cls, batch: Literal["steer_runs", "prepare_runs"]) -> bool:
        """Does the batch form ``batch`` this class has serve it: has no class below one
        that wrote a form of it (its own, or a parent's that a subclass's form may call
        through ``super()``) replaced a hook that form stands for?"""
        return all(cls.keeps_hooks_of(owner, *vars(owner)[f"{batch}_stands_for"])
                   for owner in cls.__mro__ if batch in vars(owner))

    @property
    def fixed_preparation(self) -> Preparation | None:
        """What :meth:`prepare` gives at every step when that never changes (the class
        has no :meth:`before_plan`, :meth:`extra_force` nor :meth:`field_gains` of its
        own, nor a batch form of :meth:`prepare`), else None: a batched runner then
        prepares once. (It takes ``obstacles`` and ``gains`` to change only through a
        preparation hook; :meth:`set_obstacles` is a planner's, never called within a
        headless run.)"""
        if not type(self).keeps_hooks_of(Strategy, *PREPARE_HOOKS, "prepare_runs",
                                         "prepare_batch", "prepare_each"):
            return None
        return self.obstacles, self.gains, None

    def command(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
                active: BoolArray) -> BoolArray:
        """The strategy's rules (:meth:`steer`), then the braking governor when it is on:
        change the field's command in place; return the robots boosted (raised speed)."""
        boosted = self.steer(v, w, pose, distance, active)
        governor.apply(self.params, v, w, pose, self.fleet.radii, self.fleet.limits.a_max,
                       self.obstacles, active)
        return boosted

    @property
    def governed(self) -> bool:
        """Does :meth:`command` put the strategy's command through the braking governor?"""
        return bool(self.params.governor)

    @property
    def command_is_rules_then_governor(self) -> bool:
        """Is :meth:`command` this class's (:meth:`steer`, then the governor)? Then a batch
        of runs may call :meth:`steer` per run and govern every run at once
        (:func:`~apf_multi.core.strategies.governor.govern_runs`); a strategy that
        overrides :meth:`command` is called whole."""
        return type(self).command is Strategy.command

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        """The strategy's own speed rules, in place; the robots boosted (default: none)."""
        return np.zeros(len(v), dtype=bool)

    steer_runs_stands_for: ClassVar[tuple[str, ...]] = ()
    """The hooks a class's own :meth:`steer_runs` does not call but does the work of: a
    subclass that replaces one of them gets each run's :meth:`steer`."""

    @classmethod
    def steer_runs(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        """:meth:`steer` of several runs of this class at once, in place on ``v``, ``w``
        ``(B, N)`` (``pose`` ``(B, N, 3)``, ``radii`` ``(B, N)``; ``obstacles`` every run's,
        stacked: what each run's field planned with); the robots boosted ``(B, N)``.

        Default: :meth:`steer_each`. A class overrides it with one vectorized pass that
        gives each run the numbers its own :meth:`steer` gives, to the bit (and sets
        ``steer_runs_stands_for``)."""
        return cls.steer_each(runs, v, w, pose, distance, active, radii, obstacles)

    @classmethod
    def steer_each(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        """Each run's :meth:`steer` (what a batch form falls back to)."""
        boosted = np.zeros(v.shape, dtype=bool)
        if cls.steer is Strategy.steer:
            return boosted
        for j, run in enumerate(runs):
            boosted[j] = run.steer(v[j], w[j], pose[j], distance[j], active[j])
        return boosted

    @classmethod
    def steer_batch(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                    w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                    radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        """The batched runner's call, one per step instead of one per run:
        :meth:`steer_runs` where it serves this class (:attr:`batch_forms_held`), else
        :meth:`steer_each`."""
        form = cls.steer_runs if "steer_runs" in cls.batch_forms_held else cls.steer_each
        return form(runs, v, w, pose, distance, active, radii, obstacles)


class NewlyStuck:
    """Which robots became stuck at this sample (:class:`StuckDetector` edges)."""

    def __init__(self, fleet: Fleet, d_min: float) -> None:
        self.detector = StuckDetector(fleet.stuck, fleet.limits.v_max, d_min)
        self.was_stuck = np.zeros(fleet.n, dtype=bool)
        self._batch: _StuckRows | None = None

    def __getstate__(self) -> dict[str, object]:
        """Without the batch's detector: a copy's arrays are its own, no longer rows of
        it (and a pickle of one run would carry every run's state)."""
        return {**self.__dict__, "_batch": None}

    def update(self, t: float, speed: FloatArray, distance: FloatArray) -> BoolArray:
        stuck = self.detector.update(t, speed, distance)
        new: BoolArray = stuck & ~self.was_stuck
        self.was_stuck = stuck
        return new

    @staticmethod
    def update_runs(runs: Sequence[NewlyStuck], t: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> BoolArray:
        """:meth:`update` of several runs at once: ``t`` ``(B, 1)`` each run's time,
        ``speed`` and ``distance`` ``(B, N)``; ``(B, N)``. One :class:`StuckDetector` over
        the runs (parameters as ``(B, 1)`` columns: the same IEEE operations). The first
        run keeps it while the runs are the same (a batch steps them every sample), and
        each run's state is a row of its arrays, written in place, while no one has
        replaced it."""
        kept = runs[0]._batch
        if kept is None or len(kept.runs) != len(runs) or any(
                a is not b or a.detector.slow_since is not since or a.was_stuck is not was
                for a, b, since, was in zip(kept.runs, runs, kept.since_rows, kept.was_rows,
                                            strict=True)):
            kept = runs[0]._batch = _StuckRows.of(runs)
        batch, was_stuck = kept.detector, kept.was_stuck
        state = batch.slow_since
        stuck = batch.update(t, speed, distance)
        new: BoolArray = stuck & ~was_stuck
        np.copyto(state, batch.slow_since)  # the runs' rows, in place
        np.copyto(was_stuck, stuck)
        batch.slow_since = state
        return new


@dataclass(frozen=True)
class _StuckRows:
    """A batch's :class:`StuckDetector` over the runs of :meth:`NewlyStuck.update_runs`,
    whose state arrays' rows are the runs' own (``since_rows``, ``was_rows``: the very
    views each run holds)."""

    runs: list[NewlyStuck]
    detector: StuckDetector
    was_stuck: BoolArray
    since_rows: list[FloatArray]
    was_rows: list[BoolArray]

    @classmethod
    def of(cls, runs: Sequence[NewlyStuck]) -> _StuckRows:
        detectors = [r.detector for r in runs]
        batch = StuckDetector(
            per_run([d.params for d in detectors]), np.stack([d.v_max for d in detectors]),
            np.array([[d.d_min] for d in detectors], dtype=float))
        batch.slow_since = np.stack([d.slow_since for d in detectors])
        was_stuck = np.stack([r.was_stuck for r in runs])
        since_rows, was_rows = list(batch.slow_since), list(was_stuck)
        for r, since, was in zip(runs, since_rows, was_rows, strict=True):
            r.detector.slow_since, r.was_stuck = since, was
        return cls(list(runs), batch, was_stuck, since_rows, was_rows)
