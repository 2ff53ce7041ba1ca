"""The run summary, computed from a trace, shared by the headless runner and bag analysis.

Both paths build a :class:`~apf_multi.core.trace.Trace` (from the runner's recorder or from
the recorded odometry) and call :func:`summarize`, so their numbers agree by construction.
The result is a typed :class:`RunSummary`; its :meth:`RunSummary.to_dict` is the JSON of
``apf-multi run --json``.

Definitions:
- ``reached``/``time_to_goal``: first sample within ``control.goal_tolerance`` of the goal;
- ``path_length``: sum of distances between consecutive samples;
- ``min_obstacle_clearance``: smallest disc-to-surface distance over the run (None, null in
  JSON: no obstacle within any influence);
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
from dataclasses import dataclass

import numpy as np

from apf_multi.core.geometry import DENSE_ROBOT_LIMIT, obstacle_pairs
from apf_multi.core.scenario import Scenario
from apf_multi.core.supervisor import stuck_intervals
from apf_multi.core.trace import Trace
from apf_multi.core.types import BoolArray, FloatArray, IntArray, Json

_CHUNK_ELEMENTS = 2_000_000
_PAIR_CHUNK_ELEMENTS = 1 << 15  # robot pairs x samples per step: temporaries stay in cache


@dataclass(frozen=True)
class RobotSummary:
    """One robot's part of a :class:`RunSummary` (see the module docstring)."""

    master: bool
    reached: bool
    time_to_goal: float | None
    path_length: float
    final_distance_to_goal: float
    min_obstacle_clearance: float | None  # None: no obstacle within any influence
    stuck_intervals: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict[str, Json]:
        return {
            "master": self.master,
            "reached": self.reached,
            "time_to_goal": self.time_to_goal,
            "path_length": self.path_length,
            "final_distance_to_goal": self.final_distance_to_goal,
            "min_obstacle_clearance": self.min_obstacle_clearance,
            "stuck_intervals": [[a, b] for a, b in self.stuck_intervals],
        }


@dataclass(frozen=True)
class Deadlock:
    """Robots stuck together (see :func:`deadlocks`), from ``start`` to ``end`` (s)."""

    robots: tuple[str, ...]
    start: float
    end: float

    def to_dict(self) -> dict[str, Json]:
        return {"robots": list(self.robots), "start": self.start, "end": self.end}


@dataclass(frozen=True)
class RunSummary:
    """What one run did: the summary of ``apf-multi run --json`` and ``apf-multi analyze``.

    ``boosts``: samples at which the strategy raised some robot's speed (``None``: not
    known). ``robots`` in the scenario's order.
    """

    scenario: str
    supervisor: bool
    sim_time: float
    wall_time: float
    collisions: int
    min_separation: float | None  # None: fewer than two robots
    local_minimum: bool
    deadlocks: tuple[Deadlock, ...]
    boosts: int | None
    robots: dict[str, RobotSummary]

    @property
    def all_reached(self) -> bool:
        return all(r.reached for r in self.robots.values())

    def to_dict(self) -> dict[str, Json]:
        """The JSON object (key order as ``apf-multi run --json`` prints it)."""
        return {
            "scenario": self.scenario,
            "supervisor": self.supervisor,
            "sim_time": self.sim_time,
            "wall_time": self.wall_time,
            "collisions": self.collisions,
            "min_separation": self.min_separation,
            "local_minimum": self.local_minimum,
            "deadlocks": [d.to_dict() for d in self.deadlocks],
            "boosts": self.boosts,
            "robots": {name: r.to_dict() for name, r in self.robots.items()},
        }


def summarize(
    trace: Trace,
    scenario: Scenario,
    supervisor: bool,
    wall_time: float,
    goals: FloatArray | None = None,
    boosts: int | None = None,
) -> RunSummary:
    """The summary of a run (``goals`` override the scenario's).

    ``boosts``: samples at which the strategy raised some robot's speed (for the paper's rule
    the master's boosted steps). Without it, the trace's per-sample flag is counted, which is
    that number; callers with a supervisor's own count (one robot) pass it.
    """
    goals = scenario.goals if goals is None else goals
    n = len(trace.names)
    radii = scenario.radii
    pos = trace.pose[:, :, :2]
    dist = _distances(pos, goals)  # (T, N)
    step_len = _step_lengths(pos)  # (T-1, N)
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
        robots[name] = RobotSummary(
            master=master == i,
            reached=bool(len(hit)),
            time_to_goal=float(trace.t[hit[0]]) if len(hit) else None,
            path_length=float(step_len[:, i].sum()),
            final_distance_to_goal=float(dist[-1, i]),
            min_obstacle_clearance=_finite_or_none(float(clearance[i])),
            stuck_intervals=tuple(intervals[i]),
        )
    return RunSummary(
        scenario=scenario.name,
        supervisor=bool(supervisor),
        sim_time=float(trace.t[-1] - trace.t[0]) if len(trace.t) else 0.0,
        wall_time=float(wall_time),
        collisions=int(obstacle_contacts + robot_contacts),
        min_separation=_finite_or_none(separation),
        local_minimum=local_minimum(stuck, dist > tol),
        deadlocks=tuple(
            Deadlock(tuple(trace.names[i] for i in group), t0, t1)
            for group, t0, t1 in deadlocks(trace.t, stuck, pos, radii,
                                           scenario.gains.rho0_robot, scenario.stuck.window)),
        boosts=int(trace.boosted.sum()) if boosts is None else int(boosts),
        robots=robots,
    )


def stuck_mask(t: FloatArray, intervals: list[list[tuple[float, float]]]) -> BoolArray:
    """``(T, N)`` booleans: robot ``i`` is inside one of its stuck intervals at sample k."""
    mask = np.zeros((len(t), len(intervals)), dtype=bool)
    for i, spans in enumerate(intervals):
        for a, b in spans:
            mask[np.searchsorted(t, a, "left"):np.searchsorted(t, b, "right"), i] = True
    return mask


def local_minimum(stuck: BoolArray, away: BoolArray) -> bool:
    """Some sample at which at least one robot is away from its goal and every robot away
    from its goal is stuck."""
    if not stuck.size:
        return False
    return bool(np.any(away.any(axis=1) & np.all(stuck | ~away, axis=1)))


def deadlocks(t: FloatArray, stuck: BoolArray, pos: FloatArray, radii: FloatArray,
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


def _components(adjacent: BoolArray) -> list[tuple[int, ...]]:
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


def _obstacle_stats(trace: Trace, scenario: Scenario) -> tuple[FloatArray, int]:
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
    previous: BoolArray | None = None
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


def _planar_norm(dx: FloatArray, dy: FloatArray) -> FloatArray:
    """``sqrt(dx*dx + dy*dy)``, in place in ``dx`` (its first argument is consumed): the
    value ``np.linalg.norm`` gives over a last axis of (dx, dy), bit for bit, without
    building the ``(..., 2)`` array or its temporaries."""
    np.multiply(dx, dx, out=dx)
    dx += dy * dy
    return np.sqrt(dx, out=dx)


def _distances(xy: FloatArray, points: FloatArray) -> FloatArray:
    """``(T, N)`` distances of ``xy`` ``(T, N, 2)`` from ``points`` ``(N, 2)``."""
    return _planar_norm(xy[:, :, 0] - points[:, 0], xy[:, :, 1] - points[:, 1])


def _step_lengths(xy: FloatArray) -> FloatArray:
    """``(T-1, N)`` distances between consecutive samples."""
    return _planar_norm(np.diff(xy[:, :, 0], axis=0), np.diff(xy[:, :, 1], axis=0))


def _robot_stats(trace: Trace, radii: FloatArray) -> tuple[float, int]:
    """Minimum disc-to-disc gap over the run and the number of robot contacts that begin.

    Up to :data:`~apf_multi.core.geometry.DENSE_ROBOT_LIMIT` robots every pair at every
    sample (``(samples, pairs)`` arrays, in chunks); beyond it the pairs within
    ``10 * max(radius)`` of each sample (:func:`_near_pairs`, all samples of a chunk at
    once), as :func:`~apf_multi.core.geometry.robot_pairs` finds them."""
    n = len(trace.names)
    if n < 2 or len(trace.t) == 0:
        return math.inf, 0
    if n > DENSE_ROBOT_LIMIT:
        return _sparse_robot_stats(trace, radii)
    best = math.inf
    onsets = 0
    i, j = np.triu_indices(n, k=1)
    ri, rj = radii[i][:, None], radii[j][:, None]
    x = np.ascontiguousarray(trace.pose[:, :, 0].T)  # (N, T): a pair's row is one gather
    y = np.ascontiguousarray(trace.pose[:, :, 1].T)
    chunk = max(1, _PAIR_CHUNK_ELEMENTS // len(i))
    previous: BoolArray | None = None
    for start in range(0, len(trace.t), chunk):
        xs, ys = x[:, start:start + chunk], y[:, start:start + chunk]
        dx = xs[i] - xs[j]  # (pairs, samples)
        np.multiply(dx, dx, out=dx)
        dy = ys[i] - ys[j]
        np.multiply(dy, dy, out=dy)
        dx += dy  # squared distances, summed as _planar_norm sums them
        # each pair's smallest gap from its smallest squared distance: sqrt and the radii's
        # subtraction are monotonic, so this is the minimum of the gaps, bit for bit
        low = float(((np.sqrt(dx.min(axis=1)) - ri[:, 0]) - rj[:, 0]).min())
        best = min(best, low)
        if low >= 0:  # no contact in this chunk: no onset, none carried over
            previous = None
            continue
        gap = np.sqrt(dx, out=dx)
        gap -= ri
        gap -= rj
        touching = (gap < 0).T
        onsets += _count_onsets(touching, previous)
        previous = touching[-1]
    return best, onsets


def _sparse_robot_stats(trace: Trace, radii: FloatArray) -> tuple[float, int]:
    """:func:`_robot_stats` of many robots: pairs within the cutoff only, chunk by chunk."""
    n = len(trace.names)
    cutoff = 10.0 * float(radii.max())
    best = math.inf
    onsets = 0
    carried = np.zeros(0, np.int64)  # pair codes (i * n + j) in contact at the last sample
    chunk = max(1, _CHUNK_ELEMENTS // (8 * n))
    for start in range(0, len(trace.t), chunk):
        xy = trace.pose[start:start + chunk, :, :2]
        sample, a, b, gap = _near_pairs(xy, radii, cutoff)
        if len(gap):
            best = min(best, float(gap.min()))
        touch = gap < 0
        code = a[touch] * n + b[touch]
        when = sample[touch]
        key = when * (n * n) + code
        # a contact begins when its pair was not in contact at the sample before: the
        # contacts moved one sample on (the last chunk's last ones onto sample 0)
        before = np.concatenate([carried, key + n * n])
        if len(key):
            onsets += int(np.count_nonzero(~np.isin(key, before)))
        last = len(xy) - 1
        carried = np.sort(code[when == last])
    return best, onsets


def _near_pairs(xy: FloatArray, radii: FloatArray, cutoff: float
                ) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """Per sample of ``xy`` ``(S, N, 2)``: the robot pairs ``i < j`` whose gap is at most
    ``cutoff`` - ``(sample, i, j, gap)`` - the pairs and gaps
    :func:`~apf_multi.core.geometry.robot_pairs` gives at each sample, found with one grid
    of cells of side ``cutoff + 2 * max(radius)`` (a pair within the cutoff is in the same
    or an adjacent cell) keyed by sample and cell."""
    samples, n = xy.shape[:2]
    reach = cutoff + 2.0 * float(radii.max())
    flat = xy.reshape(-1, 2)
    if not (np.isfinite(reach) and reach > 0 and np.isfinite(flat).all()):
        i, j = np.triu_indices(n, k=1)
        sample = np.repeat(np.arange(samples), len(i))
        first = np.tile(i, samples)
        second = np.tile(j, samples)
    else:
        cell = np.floor(flat / reach).astype(np.int64)
        cell -= cell.min(axis=0) - 1
        height = int(cell[:, 1].max()) + 3
        width = int(cell[:, 0].max()) + 3
        owner = np.repeat(np.arange(samples, dtype=np.int64), n)
        key = (owner * width + cell[:, 0]) * height + cell[:, 1]
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        firsts, seconds = [], []
        for dx, dy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):  # half the 3x3 block
            target = key + dx * height + dy
            lo = np.searchsorted(sorted_key, target, side="left")
            hi = np.searchsorted(sorted_key, target, side="right")
            counts = hi - lo
            total = int(counts.sum())
            if total == 0:
                continue
            who = np.repeat(np.arange(len(key)), counts)
            offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
            other = order[np.repeat(lo, counts) + offsets]
            if dx == 0 and dy == 0:
                keep = other > who  # same cell: each pair once
                who, other = who[keep], other[keep]
            firsts.append(who)
            seconds.append(other)
        if not firsts:
            empty = np.zeros(0, np.int64)
            return empty, empty, empty, np.zeros(0)
        p = np.concatenate(firsts)
        q = np.concatenate(seconds)
        sample = p // n
        first = np.minimum(p, q) % n
        second = np.maximum(p, q) % n
    s_first = sample * n + first
    s_second = sample * n + second
    dist = _planar_norm(flat[s_first, 0] - flat[s_second, 0],
                        flat[s_first, 1] - flat[s_second, 1])
    gap = dist - radii[first] - radii[second]
    keep = gap <= cutoff
    return sample[keep], first[keep], second[keep], gap[keep]


def _count_onsets(touching: BoolArray, previous: BoolArray | None) -> int:
    """Rising edges along axis 0 of a boolean array, continuing from ``previous``."""
    before = np.zeros_like(touching[:1]) if previous is None else previous[None]
    stacked = np.concatenate([before, touching], axis=0)
    return int(np.count_nonzero(stacked[1:] & ~stacked[:-1]))
