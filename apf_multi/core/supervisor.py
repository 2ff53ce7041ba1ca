"""The paper's non-minimum speed algorithm (:class:`MasterSupervisor`, with the one gate
every caller applies it through), and the fleet's stall bookkeeping, each written once:
stuck (:class:`StuckDetector` online, :func:`stuck_intervals` over a trace), progress
(:class:`ProgressTracker`), deadlock (:class:`DeadlockWatch`) and local minima.

Non-minimum speed (paper, section VI), for the master robot with speed ``v_m`` at distance
``d`` from its goal:

1. compute ``d`` and ``v_m``;
2. if ``d >= d_min`` and ``v_m < v_min`` then ``v_m = v_m + v_min``, else ``v_m = v_m``;
3. if ``d < d_min`` then end.

``v_m`` here is the master's commanded linear speed as its field sets it (the quantity the
paper's loop modifies before the robot tracks it), so the boosted command is at least
``v_min`` whenever the master is ``d_min`` or farther from its goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from apf_multi.core.types import BoolArray, FloatArray, IntArray


def non_minimum_speed(v_m: float, d: float, v_min: float, d_min: float) -> tuple[float, bool]:
    """One application of the rule: returns ``(speed, done)``; ``done`` means step 3 ended it."""
    if d < d_min:
        return v_m, True
    if v_m < v_min:
        return v_m + v_min, False
    return v_m, False


@dataclass
class MasterSupervisor:
    """The rule with its end state latched: once the master is within ``d_min``, it ends."""

    v_min: float
    d_min: float
    done: bool = False
    boosts: int = 0

    def apply(self, v_m: float, d: float) -> tuple[float, bool]:
        """Return the master's speed and whether this call boosted it."""
        if self.done:
            return v_m, False
        speed, self.done = non_minimum_speed(v_m, d, self.v_min, self.d_min)
        boosted = speed != v_m
        self.boosts += int(boosted)
        return speed, boosted

    def command(self, v_m: float, d: float, *, enabled: bool = True,
                driving: bool = True) -> tuple[float, bool]:
        """The master's command through the rule, gated the one way every caller gates it
        (the headless strategies, the supervisor node, a headless bag's status): the rule
        acts only while ``enabled`` and the master is ``driving`` (short of its goal
        tolerance, with fresh odometry); otherwise the command passes unchanged and the
        rule's state is untouched."""
        if not (enabled and driving):
            return v_m, False
        return self.apply(v_m, d)


@dataclass(frozen=True)
class StuckParams:
    """A robot is stuck while ``|v| < speed_fraction * v_max`` for ``window`` seconds while
    farther than ``d_min`` from its goal. Defaults: 5 % of v_max for 5 s."""

    speed_fraction: float = 0.05
    window: float = 5.0


@dataclass
class StuckDetector:
    """Online stuck detector over N robots (used by the supervisor node's status)."""

    params: StuckParams
    v_max: FloatArray
    d_min: float | FloatArray
    slow_since: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.slow_since = np.full(np.shape(self.v_max), np.nan)

    def reset(self) -> None:
        self.slow_since[:] = np.nan

    def update(self, t: float | FloatArray, speed: FloatArray, distance: FloatArray
               ) -> BoolArray:
        """Feed one sample (``t`` each run's time, ``(B, 1)``, for a batch); return the
        boolean stuck mask."""
        slow = _slow(speed, distance, self.v_max, self.params, self.d_min)
        self.slow_since = np.where(slow, np.where(np.isnan(self.slow_since), t, self.slow_since),
                                   np.nan)
        stuck: BoolArray = slow & (t - self.slow_since >= self.params.window - 1e-9)
        return stuck


class ProgressTracker:
    """When each robot last came ``step`` m closer to its goal than its best so far (arrays
    over robots). A time before the last progress (a restarted clock) counts as progress."""

    def __init__(self, n: int, step: float) -> None:
        self.step = step
        self.best = np.full(n, np.inf)  # closest each robot came to its goal ...
        self.since = np.full(n, np.nan)  # ... and when (s)

    def update(self, t: float | FloatArray, distance: FloatArray,
               rows: IntArray | int | None = None, where: BoolArray | None = None) -> None:
        """Feed the goal distances of robots ``rows`` (default: all) at time ``t``; only
        where ``where`` (default: everywhere). Over runs and robots ``(B, N)``, ``t`` is
        each run's time ``(B, 1)``."""
        at = slice(None) if rows is None else rows
        better = (distance < self.best[at] - self.step) | ~(t >= self.since[at])
        if where is not None:
            better &= where
        self.best[at] = np.where(better, distance, self.best[at])
        self.since[at] = np.where(better, t, self.since[at])

    def restart(self, rows: BoolArray, t: float | FloatArray, distance: FloatArray) -> None:
        """Measure progress of ``rows`` afresh from here (``t`` as in :meth:`update`)."""
        self.best[rows] = distance[rows]
        self.since[rows] = t if np.ndim(t) == 0 else np.broadcast_to(t, rows.shape)[rows]

    def forget(self, rows: IntArray | int) -> None:
        """No progress known for ``rows`` (a new goal)."""
        self.best[rows], self.since[rows] = np.inf, np.nan

    def stalled(self, t: float | FloatArray) -> FloatArray:
        """Seconds since each robot's last progress (NaN: never fed)."""
        out: FloatArray = t - self.since
        return out


class DeadlockWatch:
    """A deadlock: every robot still under way has been stuck for ``hold`` seconds (runs and
    sweeps stop there). Arrays over robots, or over runs and robots (a batch of runs:
    ``v_max`` ``(B, N)``, ``d_min`` a float or ``(B, 1)``)."""

    def __init__(self, params: StuckParams, v_max: FloatArray, d_min: float | FloatArray,
                 hold: float) -> None:
        self.detector = StuckDetector(params, v_max, d_min)
        self.hold = hold

    def update(self, t: float, speed: FloatArray, distance: FloatArray,
               active: BoolArray) -> BoolArray:
        """Feed one sample; is the fleet deadlocked now (one verdict per run: a 0-d array
        for one run)? Every robot under way stuck, and slow for ``hold``."""
        stuck = self.detector.update(t, speed, distance)
        held = t - self.detector.slow_since >= self.hold
        verdict = active.any(axis=-1) & ((stuck & held) | ~active).all(axis=-1)
        return np.asarray(verdict)


def _slow(speed: FloatArray, distance: FloatArray, v_max: FloatArray | float,
          params: StuckParams, d_min: float | FloatArray) -> BoolArray:
    slow: BoolArray = (np.abs(speed) < params.speed_fraction * v_max) & (distance > d_min)
    return slow


def stuck_intervals(
    t: FloatArray,
    speed: FloatArray,
    distance: FloatArray,
    v_max: float,
    d_min: float,
    params: StuckParams,
) -> list[tuple[float, float]]:
    """Intervals ``[t0, t1]`` of one robot's samples during which it was slow and far for at
    least ``window`` seconds (the whole slow run is reported, from its first sample)."""
    slow = _slow(speed, distance, v_max, params, d_min)
    if not slow.any():
        return []
    edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    out = []
    for a, b in zip(starts, stops, strict=True):
        if t[b] - t[a] >= params.window - 1e-9:
            out.append((float(t[a]), float(t[b])))
    return out


def all_stuck_at_once(intervals: list[list[tuple[float, float]]]) -> bool:
    """A local minimum: some instant at which every robot is inside one of its intervals."""
    if not intervals or any(not iv for iv in intervals):
        return False
    common = intervals[0]
    for other in intervals[1:]:
        common = [
            (max(a0, b0), min(a1, b1))
            for a0, a1 in common
            for b0, b1 in other
            if max(a0, b0) <= min(a1, b1)
        ]
        if not common:
            return False
    return True
