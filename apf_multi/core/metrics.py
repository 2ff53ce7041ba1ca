"""The run summary, computed from a trace, shared by the headless runner and bag analysis.

Both paths build a :class:`~apf_multi.core.runner.Trace` (from the runner's buffers or from
the recorded odometry) and call :func:`summarize`, so their numbers agree by construction.

Definitions:
- ``reached``/``time_to_goal``: first sample within ``control.goal_tolerance`` of the goal;
- ``path_length``: sum of distances between consecutive samples;
- ``min_obstacle_clearance``: smallest disc-to-surface distance over the run (inf: none);
- ``min_separation``: smallest disc-to-disc gap between two robots (negative: overlap);
- ``collisions``: contacts that begin (robot-robot or robot-obstacle pairs going from a gap
  to an overlap), counted once per contact, not once per sample;
- ``stuck_intervals``: the intervals during which a robot not at its goal (farther than
  ``control.goal_tolerance``) stayed slower than ``stuck.speed_fraction * v_max`` for at
  least ``stuck.window`` (:func:`apf_multi.core.supervisor.stuck_intervals`); a robot at
  rest 1.5 m short of its goal is stuck, whatever the supervisor's ``d_min``;
- ``local_minimum``: some instant at which every robot still away from its goal is stuck
  (robots parked at their goals do not hide it; a single trapped robot is one);
- ``deadlocks``: every set of two or more robots away from their goals that are stuck
  together (at the same time, each within ``gains.rho0_robot`` of another of the set) for
  at least ``stuck.window``: ``{"robots": [names], "start": s, "end": s}``, in order of
  start, see :func:`deadlocks`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from apf_multi.core.geometry import obstacle_pairs, robot_pairs
from apf_multi.core.runner import Trace
from apf_multi.core.scenario import Scenario
from apf_multi.core.supervisor import stuck_intervals

_CHUNK_ELEMENTS = 2_000_000


def summarize(
    trace: Trace,
    scenario: Scenario,
    supervisor: bool,
    wall_time: float,
    goals: np.ndarray | None = None,
    boosts: int | None = None,
) -> dict[str, Any]:
    """The summary dict of ``apf-multi run --json`` (``goals`` override the scenario's).

    ``boosts``: samples at which the strategy raised some robot's speed (for the paper's rule
    the master's boosted steps). Without it, the trace's per-sample flag is counted, which is
    that number; callers with a supervisor's own count (one robot) pass it.
    """
    goals = scenario.goals if goals is None else goals
    n = len(trace.names)
    radii = scenario.radii
    pos = trace.pose[:, :, :2]
    dist = np.linalg.norm(pos - goals[None, :, :], axis=2)  # (T, N)
    step_len = np.linalg.norm(np.diff(pos, axis=0), axis=2)  # (T-1, N)
    tol = scenario.control.goal_tolerance
    v_max = scenario.limits.v_max
    clearance, obstacle_contacts = _obstacle_stats(trace, scenario)
    separation, robot_contacts = _robot_stats(trace, radii)
    intervals = [
        stuck_intervals(trace.t, trace.v[:, i], dist[:, i], float(v_max[i]), tol,
                        scenario.stuck)
        for i in range(n)
    ]
    stuck = stuck_mask(trace.t, intervals)
    master = scenario.master_index
    robots = {}
    for i, name in enumerate(trace.names):
        hit = np.flatnonzero(dist[:, i] <= tol)
        robots[name] = {
            "master": master == i,
            "reached": bool(len(hit)),
            "time_to_goal": float(trace.t[hit[0]]) if len(hit) else None,
            "path_length": float(step_len[:, i].sum()),
            "final_distance_to_goal": float(dist[-1, i]),
            "min_obstacle_clearance": _finite_or_none(clearance[i]),
            "stuck_intervals": [[a, b] for a, b in intervals[i]],
        }
    return {
        "scenario": scenario.name,
        "supervisor": bool(supervisor),
        "sim_time": float(trace.t[-1] - trace.t[0]) if len(trace.t) else 0.0,
        "wall_time": float(wall_time),
        "collisions": int(obstacle_contacts + robot_contacts),
        "min_separation": _finite_or_none(separation),
        "local_minimum": local_minimum(stuck, dist > tol),
        "deadlocks": [
            {"robots": [trace.names[i] for i in group], "start": t0, "end": t1}
            for group, t0, t1 in deadlocks(trace.t, stuck, pos, radii,
                                           scenario.gains.rho0_robot, scenario.stuck.window)],
        "boosts": int(trace.boosted.sum()) if boosts is None else int(boosts),
        "robots": robots,
    }


def stuck_mask(t: np.ndarray, intervals: list[list[tuple[float, float]]]) -> np.ndarray:
    """``(T, N)`` booleans: robot ``i`` is inside one of its stuck intervals at sample k."""
    mask = np.zeros((len(t), len(intervals)), dtype=bool)
    for i, spans in enumerate(intervals):
        for a, b in spans:
            mask[np.searchsorted(t, a, "left"):np.searchsorted(t, b, "right"), i] = True
    return mask


def local_minimum(stuck: np.ndarray, away: np.ndarray) -> bool:
    """Some sample at which at least one robot is away from its goal and every robot away
    from its goal is stuck."""
    if not stuck.size:
        return False
    return bool(np.any(away.any(axis=1) & np.all(stuck | ~away, axis=1)))


def deadlocks(t: np.ndarray, stuck: np.ndarray, pos: np.ndarray, radii: np.ndarray,
              reach: float, window: float) -> list[tuple[tuple[int, ...], float, float]]:
    """Groups of two or more robots stuck together: ``(robots, start, end)``.

    Time is cut where the set of stuck robots changes; within each piece the stuck robots
    are linked when their discs come within ``reach`` (the robots' influence distance) at
    one of five samples spread over the piece, and each connected set of two or more is a
    group. Consecutive pieces with the same group extend it; a group counts when it lasts
    ``window``.
    """
    if stuck.shape[1] < 2 or not stuck.any():
        return []
    change = np.flatnonzero(np.any(stuck[1:] != stuck[:-1], axis=1)) + 1
    bounds = np.concatenate([[0], change, [len(t)]])
    open_groups: dict[tuple[int, ...], float] = {}
    last: dict[tuple[int, ...], float] = {}
    found: list[tuple[tuple[int, ...], float, float]] = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        rows = np.flatnonzero(stuck[a])
        groups: set[tuple[int, ...]] = set()
        if len(rows) >= 2:
            # stuck robots barely move: a few samples of the piece are enough
            p = pos[np.unique(np.linspace(a, b - 1, 5).round().astype(int))][:, rows]
            gap = (np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
                   - radii[rows][:, None] - radii[rows][None, :]).min(axis=0)
            groups = {g for g in _components(gap <= reach) if len(g) >= 2}
            groups = {tuple(int(rows[k]) for k in g) for g in groups}
        for g in list(open_groups):
            if g not in groups:
                start = open_groups.pop(g)
                if last[g] - start >= window - 1e-9:
                    found.append((g, start, last[g]))
        for g in groups:
            open_groups.setdefault(g, float(t[a]))
            last[g] = float(t[b - 1])
    for g, start in open_groups.items():
        if last[g] - start >= window - 1e-9:
            found.append((g, start, last[g]))
    return sorted(found, key=lambda x: (x[1], x[0]))


def _components(adjacent: np.ndarray) -> list[tuple[int, ...]]:
    """Connected components of a small symmetric boolean adjacency matrix."""
    n = len(adjacent)
    seen = np.zeros(n, dtype=bool)
    out = []
    for start in range(n):
        if seen[start]:
            continue
        frontier = np.zeros(n, dtype=bool)
        frontier[start] = True
        member = frontier.copy()
        while frontier.any():
            frontier = adjacent[frontier].any(axis=0) & ~member
            member |= frontier
        seen |= member
        out.append(tuple(int(i) for i in np.flatnonzero(member)))
    return out


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _obstacle_stats(trace: Trace, scenario: Scenario) -> tuple[np.ndarray, int]:
    """Per-robot minimum obstacle clearance and the number of contacts that begin."""
    n = len(trace.names)
    best = np.full(n, np.inf)
    obstacles = scenario.obstacles
    if obstacles.count == 0 or len(trace.t) == 0:
        return best, 0
    radii = scenario.radii
    cutoff = scenario.gains.rho0_obstacle
    chunk = max(1, _CHUNK_ELEMENTS // max(1, n * obstacles.count))
    onsets = 0
    previous: np.ndarray | None = None
    for start in range(0, len(trace.t), chunk):
        pos = trace.pose[start : start + chunk, :, :2]
        samples = len(pos)
        flat = pos.reshape(-1, 2)
        pairs = obstacle_pairs(flat, np.tile(radii, samples), obstacles, cutoff)
        robot = pairs.robot % n
        np.minimum.at(best, robot, pairs.clearance)
        touching = np.zeros((samples, n, obstacles.count), dtype=bool)
        inside = pairs.clearance < 0
        touching[pairs.robot[inside] // n, robot[inside], pairs.obstacle[inside]] = True
        onsets += _count_onsets(touching, previous)
        previous = touching[-1]
    return best, onsets


def _robot_stats(trace: Trace, radii: np.ndarray) -> tuple[float, int]:
    """Minimum disc-to-disc gap over the run and the number of robot contacts that begin."""
    n = len(trace.names)
    if n < 2 or len(trace.t) == 0:
        return math.inf, 0
    best = math.inf
    onsets = 0
    in_contact: set[tuple[int, int]] = set()
    dense = n <= 64
    if dense:
        i, j = np.triu_indices(n, k=1)
        chunk = max(1, _CHUNK_ELEMENTS // len(i))
        previous = None
        for start in range(0, len(trace.t), chunk):
            pos = trace.pose[start : start + chunk, :, :2]
            gap = np.linalg.norm(pos[:, i] - pos[:, j], axis=2) - radii[i] - radii[j]
            best = min(best, float(gap.min()))
            touching = gap < 0
            onsets += _count_onsets(touching, previous)
            previous = touching[-1]
        return best, onsets
    cutoff = 10.0 * float(radii.max())
    for k in range(len(trace.t)):
        pairs = robot_pairs(trace.pose[k, :, :2], radii, cutoff)
        if len(pairs.gap):
            best = min(best, float(pairs.gap.min()))
        now = {(int(a), int(b)) for a, b, g in zip(pairs.i, pairs.j, pairs.gap, strict=True)
               if g < 0}
        onsets += len(now - in_contact)
        in_contact = now
    return best, onsets


def _count_onsets(touching: np.ndarray, previous: np.ndarray | None) -> int:
    """Rising edges along axis 0 of a boolean array, continuing from ``previous``."""
    before = np.zeros_like(touching[:1]) if previous is None else previous[None]
    stacked = np.concatenate([before, touching], axis=0)
    return int(np.count_nonzero(stacked[1:] & ~stacked[:-1]))
