"""``vortex_follow``: three layers.

1. Always, the repulsion between robots still under way is rotated by ``robot_vortex``
   (the keep-right rule of ``vortex``, but walls and robots parked at their goals repel
   plainly, so a corridor wall does not push a robot back).
2. The paper's non-minimum speed on the master (not into something: no boost that is unsafe
   as ``paper_safe`` checks it, nor when the master is cornered); the braking governor
   (:mod:`apf_multi.core.strategies.governor`, on unless ``governor: false``) on every robot.
3. Boundary following, Bug-style, for a robot near an obstacle that has not come
   ``follow_progress`` m closer to its goal for ``follow_window`` s (stuck, or circling
   under the boost). While it follows, its attraction is replaced by a pull of the same
   size along the boundary of the wall it follows that holds half the obstacle influence
   distance of clearance (turning out as the clearance shrinks, in by up to
   ``atan(1 / follow_vortex)`` as it grows), the obstacles repel it only within that half,
   and the master's boost pauses. The followed wall is kept: it is the nearest obstacle
   whose tangent on the robot's side does not point back (more than 90 degrees) against
   the robot's way at the previous step, so a follower that crosses a channel's middle
   does not take the opposite wall, whose tangent points the other way, and circle (a
   wall kept past a nearer one gets a pure along-the-wall pull); the way resets when a
   follow starts and at each turn. It leaves once it is ``follow_leave`` m closer to its
   goal than it ever was (Bug2's leave rule), or where the straight way toward the goal
   opens, free for the influence distance plus a diameter, to a point that much closer
   (TangentBug's), or where that way is clear all the way to the goal: then it drives
   through the opening with the obstacles repelling only within half a radius (the
   probes found room for its disc) for that length.

   Which way: the side whose tangent points toward the goal (the goal's side), so robot 2
   of the paper's case 2 slides toward the door, not away. If that side is wrong (a long
   wall whose door is the other way, a deep cup) the robot turns back after a leg of
   ``max(follow_distance, 3 x its goal distance)`` m of driving, and each later leg is
   twice the one before (the doubling search: an opening at any distance ``L`` along the
   boundary is reached within about ``9 L`` of driving); a leg that stalls (a robot in the
   way) for ``follow_window`` s also turns. The legs are kept until the robot gets closer
   to its goal than it ever was. Legs are metres driven, never seconds.

   The boundary following and the drive through openings weaken the obstacle repulsion:
   they are collision-free with the braking governor (the default); with ``governor:
   false`` they are not.

A batch of runs (:meth:`VortexFollow.prepare_runs`, the batched runner's call) keeps the
bookkeeping in ``(B, N)`` arrays, the same functions as one run's over ``(N,)``
(:func:`_track`, :func:`_end_follows_and_legs`, :func:`_may_follow`), and each run's
arrays are rows of them. The followers' pulls and the drives through openings
(:meth:`VortexFollow._following_pulls`) of runs whose obstacles stack are one dense pass
over all their robots (:func:`_pulls_together`, each run's arithmetic on its rows), and
so are the followers' searches for openings (:meth:`VortexFollow._way_clear`:
:func:`_openings_together`); runs whose obstacles stack with no other's, and the rare
search for a wall to start following (:meth:`VortexFollow._boundary` in
:meth:`VortexFollow._start_following`), run per run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple, Protocol, cast

import numpy as np

from apf_multi.core.fields import (
    DENSE_ELEMENTS,
    gain_column,
    obstacle_pushes,
    pushes_of,
    robot_push,
)
from apf_multi.core.geometry import (
    DENSE_ROBOT_LIMIT,
    DenseClearance,
    ObstaclePairs,
    Obstacles,
    ObstacleStack,
    as_complex,
    dense_clearance,
    obstacle_pairs,
    stack_key,
)
from apf_multi.core.strategies.base import (
    Fleet,
    Preparation,
    Strategy,
    StrategyParams,
    knob,
)
from apf_multi.core.strategies.paper import MasterBoost
from apf_multi.core.strategies.paper_safe import PaperSafeParams
from apf_multi.core.strategies.registry import register
from apf_multi.core.strategies.safety import (
    boost_unsafe,
    boost_unsafe_runs,
    cornered,
    cornered_runs,
)
from apf_multi.core.supervisor import ProgressTracker
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray, IntArray


@lru_cache(maxsize=64)
def _probe_shares(count: int) -> FloatArray:
    """``count`` shares of a probed length from 0 to 1 (read only, shared)."""
    out = np.linspace(0.0, 1.0, count)
    out.flags.writeable = False
    return out


class _FollowArrays(Protocol):
    """The bookkeeping arrays of :class:`VortexFollow`: over robots ``(N,)`` for one run,
    over runs and robots ``(B, N)`` for a batch (:class:`_Stacked`)."""

    pose: FloatArray
    last_xy: FloatArray | None
    leg: FloatArray
    pass_left: FloatArray
    parked: BoolArray
    closest: FloatArray
    progress: ProgressTracker
    leave_at: FloatArray
    leg_length: FloatArray
    leg_progress: ProgressTracker
    side: FloatArray
    way: ComplexArray

    @property
    def following(self) -> BoolArray: ...


class _Knobs(NamedTuple):
    """The parameters the bookkeeping reads: floats for one run, ``(B, 1)`` columns for a
    batch (the same IEEE operations either way)."""

    window: float | FloatArray  # follow_window, less 1e-9
    goal_tolerance: float | FloatArray
    d_min: float | FloatArray


def _track(s: _FollowArrays, k: _Knobs, t: float | FloatArray, pose: FloatArray,
           distance: FloatArray) -> BoolArray:
    """Distances driven, parking, the closest approach and progress; which followers are
    done (came ``follow_leave`` closer than where they began)."""
    s.pose = pose
    xy = pose[..., :2]
    if s.last_xy is not None:
        driven = np.linalg.norm(xy - s.last_xy, axis=-1)
        s.leg += driven * s.following
        s.pass_left -= driven
    s.last_xy = xy.copy()
    s.parked |= distance <= k.goal_tolerance
    s.closest = np.minimum(s.closest, distance)
    s.progress.update(t, distance)
    s.pass_left[s.progress.stalled(t) >= k.window] = 0.0
    done: BoolArray = s.following & (distance < s.leave_at)
    s.leg_length[done] = np.nan  # real progress: the next follow starts afresh
    return done


def _end_follows_and_legs(s: _FollowArrays, k: _Knobs, t: float | FloatArray,
                          distance: FloatArray, done: BoolArray) -> IntArray:
    """Followers ``done`` stop (progress measured afresh from here); a leg ends after its
    length, or when it stalls: turn back, the next leg twice as long (from where the robot
    turns). The turns per run."""
    if done.any():
        s.leave_at[done] = np.inf
        s.progress.restart(done, t, distance)
    following = s.following
    some: BoolArray = np.any(following, axis=-1, keepdims=True)  # runs with a follower
    if not some.any():
        return np.zeros(some.shape[:-1], dtype=np.int64)
    s.leg_progress.update(t, -s.leg, where=some)
    stalled = s.leg_progress.stalled(t) >= k.window
    turn = following & ((s.leg >= s.leg_length) | stalled)
    if turn.any():
        s.side[turn] *= -1.0
        s.leg_length[turn] = np.where(s.leg[turn] >= s.leg_length[turn],
                                      2.0 * s.leg_length[turn],
                                      s.leg_length[turn] + s.leg[turn])
        s.leg[turn] = 0.0
        s.way[turn] = 0.0
        s.leg_progress.restart(turn, t, -s.leg)
    out: IntArray = np.count_nonzero(turn, axis=-1)
    return out


def _may_follow(s: _FollowArrays, k: _Knobs, t: float | FloatArray, distance: FloatArray
                ) -> BoolArray:
    """Robots that may start to follow: not following nor parked, not within ``d_min``,
    and stalled for ``follow_window``."""
    out: BoolArray = (~s.following & ~s.parked & (distance > k.d_min)
                      & (s.progress.stalled(t) >= k.window))
    return out


class _Stacked:
    """The bookkeeping arrays of several :class:`VortexFollow` runs, stacked ``(B, N)``,
    with their parameters as ``(B, 1)`` columns; :meth:`hand_back` makes each run's
    arrays rows of these (views), so what a run then changes in place changes them."""

    ROWS = ("last_xy", "leg", "pass_left", "parked", "closest", "leave_at", "leg_length",
            "side", "way")
    """The run arrays stacked (each run's attribute of that name)."""
    TRACKERS = ("progress", "leg_progress")
    """The run :class:`ProgressTracker` s stacked (their ``best`` and ``since``)."""

    # the types of :class:`_FollowArrays` (set by name in __init__)
    last_xy: FloatArray | None
    leg: FloatArray
    pass_left: FloatArray
    parked: BoolArray
    closest: FloatArray
    leave_at: FloatArray
    leg_length: FloatArray
    side: FloatArray
    way: ComplexArray
    progress: ProgressTracker
    leg_progress: ProgressTracker

    def __init__(self, runs: Sequence[VortexFollow]) -> None:
        def column(values: list[float]) -> FloatArray:
            return np.array(values, dtype=float)[:, None]

        self.pose: FloatArray = np.zeros(0)
        self.runs: list[VortexFollow] = []  # the runs handed back to, and their arrays
        self.handed: list[tuple[np.ndarray | None, ...]] = []
        for name in self.ROWS:
            setattr(self, name, np.stack([getattr(r, name) for r in runs]))
        for name in self.TRACKERS:
            setattr(self, name, _stack_trackers([getattr(r, name) for r in runs]))
        self.knobs = _Knobs(column([r.params.follow_window - 1e-9 for r in runs]),
                            column([r.fleet.control.goal_tolerance for r in runs]),
                            column([r.params.d_min for r in runs]))

    @property
    def following(self) -> BoolArray:
        following: BoolArray = np.isfinite(self.leave_at)
        return following

    def hand_back(self, runs: Sequence[VortexFollow], pose: FloatArray) -> None:
        """Each run's arrays become its rows of these (and the first run keeps these for
        :meth:`of` at the next step)."""
        handed = []
        for j, r in enumerate(runs):
            r.pose = pose[j]
            for name in self.ROWS:
                setattr(r, name, getattr(self, name)[j])
            for name in self.TRACKERS:
                mine, stacked = getattr(r, name), getattr(self, name)
                mine.best, mine.since = stacked.best[j], stacked.since[j]
            handed.append(_handed(r))
        self.runs, self.handed = list(runs), handed
        runs[0]._rows = self

    @classmethod
    def of(cls, runs: Sequence[VortexFollow]) -> _Stacked:
        """The runs' arrays stacked: the ones of the step before while the runs are the
        same and every array of theirs is still the row it was handed back (nothing of
        theirs replaced since), else stacked afresh."""
        kept = runs[0]._rows
        if (kept is not None and len(kept.runs) == len(runs)
                and all(a is b and all(x is y for x, y in zip(_handed(b), rows, strict=True))
                        for a, b, rows in zip(kept.runs, runs, kept.handed, strict=True))):
            return kept
        return cls(runs)


def _handed(run: VortexFollow) -> tuple[np.ndarray | None, ...]:
    """A run's arrays that :class:`_Stacked` stacks (compared by identity)."""
    return (*(getattr(run, name) for name in _Stacked.ROWS),
            *(x for name in _Stacked.TRACKERS
              for x in (getattr(run, name).best, getattr(run, name).since)))


def _robot_vortices(runs: Sequence[VortexFollow]) -> list[ComplexArray]:
    """Each run's :meth:`VortexFollow._robot_vortex`: in one pass over the runs whose
    robots all are under way (the usual case; each with its own gains), the others alone."""
    n = len(runs[0].pose)
    dense = 1 < n <= DENSE_ROBOT_LIMIT
    together = [j for j, r in enumerate(runs)
                if dense and r.params.robot_vortex and not r.parked.any()]
    if len(together) < 2:
        return [r._robot_vortex() for r in runs]
    out = [r._robot_vortex() if j not in together else None for j, r in enumerate(runs)]
    mine = [runs[j] for j in together]
    gains = [r.gains for r in mine]
    push = robot_push(as_complex(np.stack([r.pose[:, :2] for r in mine])),
                      np.stack([r.fleet.radii for r in mine]),
                      gain_column(gains, "eta_robot", 1, 1), gain_column(gains, "rho0_robot", 1, 1))
    extra = np.zeros(push.shape, dtype=complex)
    extra += np.array([1j * r.params.robot_vortex for r in mine])[:, None] * push
    for j, row in zip(together, extra, strict=True):
        out[j] = row
    return cast(list[ComplexArray], out)


def _stacked_groups(runs: Sequence[VortexFollow], candidates: Sequence[int],
                    fits: Callable[[Obstacles], bool]
                    ) -> tuple[list[tuple[list[int], ObstacleStack]], list[int]]:
    """Runs ``candidates`` whose obstacles ``fits`` and stack with another candidate's
    (:func:`~apf_multi.core.geometry.stack_key`), in groups with their obstacles stacked,
    and the other candidates (for their own methods)."""
    keys = [stack_key(r.obstacles) for r in runs]
    by_key: dict[tuple[int, ...], list[int]] = {}
    alone = []
    for j in candidates:
        if fits(runs[j].obstacles):
            by_key.setdefault(keys[j], []).append(j)
        else:
            alone.append(j)
    groups = []
    for key, members in by_key.items():
        if len(members) == 1:
            alone.extend(members)
            continue
        everyone = [j for j, k in enumerate(keys) if k == key]
        stack = _stack_of([runs[j].obstacles for j in everyone])
        if len(members) < len(everyone):
            row = {j: k for k, j in enumerate(everyone)}
            stack = stack.take([row[j] for j in members])
        groups.append((members, stack))
    return groups, alone


def _following_pulls_runs(runs: Sequence[VortexFollow], s: _Stacked,
                          extras: Sequence[ComplexArray], k_att: Sequence[float]
                          ) -> list[ComplexArray]:
    """Each run's :meth:`VortexFollow._following_pulls` on its ``extras`` (its robot
    vortex): runs with neither a follower nor a drive through an opening add nothing;
    runs whose obstacles stack and whose passes are dense (``N x elements`` within
    :data:`DENSE_ELEMENTS`) in one pass (:func:`_pulls_together`), the others alone."""
    out = list(extras)
    following = s.following
    busy = (following | (s.pass_left > 0.0)).any(axis=-1)
    if not busy.any():
        return out
    n = following.shape[-1]
    groups, alone = _stacked_groups(
        runs, np.flatnonzero(busy).tolist(),
        lambda obstacles: bool(obstacles.count) and n * obstacles.elements <= DENSE_ELEMENTS)
    for j in alone:
        out[j] = runs[j]._following_pulls(out[j], k_att[j])
    for members, stack in groups:
        pulls = _pulls_together([runs[j] for j in members], s, np.array(members), stack,
                                [out[j] for j in members], [k_att[j] for j in members])
        for j, pull in zip(members, pulls, strict=True):
            out[j] = pull
    return out


PROBE_ELEMENTS = 1 << 18
"""At most this many probe x obstacle-element pairs in one pass over a batch's probes
(:func:`_openings_together`); more are searched run by run."""


def _leave_through_openings_runs(runs: Sequence[VortexFollow], s: _Stacked,
                                 pose: FloatArray, distance: FloatArray, done: BoolArray
                                 ) -> None:
    """Each run's :meth:`VortexFollow._leave_through_openings` (its rows of ``pose``,
    ``distance`` and ``done``, written in place): runs whose obstacles stack in one pass
    over all their probes (:func:`_openings_together`), the others alone."""
    going = (s.following & ~done).any(axis=-1)
    groups, alone = _stacked_groups(runs, np.flatnonzero(going).tolist(),
                                    lambda obstacles: bool(obstacles.count))
    for members, stack in groups:
        if not _openings_together([runs[j] for j in members], s, np.array(members), stack,
                                  pose, distance, done):
            alone.extend(members)
    for j in sorted(alone):
        runs[j]._leave_through_openings(pose[j], distance[j], done[j])


def _openings_together(runs: Sequence[VortexFollow], s: _Stacked, at: IntArray,
                       obstacles: ObstacleStack, pose: FloatArray, distance: FloatArray,
                       done: BoolArray) -> bool:
    """:meth:`VortexFollow._leave_through_openings` of runs ``at`` (rows of ``s``, ``runs``
    their strategies, ``obstacles`` theirs stacked): every run's followers' probes
    (:meth:`VortexFollow._way_clear`, each run's count of them: a row with fewer repeats
    its last) in one dense pass, the same arithmetic on each probe and obstacle as its
    run's own search. False (nothing done) where that pass would exceed
    :data:`PROBE_ELEMENTS`."""
    run_of, robot = np.nonzero(s.following[at] & ~done[at])
    j_of = at[run_of]
    fleets = [r.fleet for r in runs]
    radii = np.stack([f.radii for f in fleets])[run_of, robot]
    xy = pose[j_of, robot, :2]
    length = np.minimum(distance[j_of, robot],
                        np.array([r._reach() for r in runs])[run_of] + 2.0 * radii)
    most = np.full(len(runs), -np.inf)
    np.maximum.at(most, run_of, length / (0.5 * radii))
    counts = [int(np.ceil(float(m))) + 1 for m in most.tolist()]
    widest = max(counts)
    if len(robot) * widest * obstacles.elements > PROBE_ELEMENTS:
        return False
    share = np.empty((len(robot), widest))
    count_of = np.array(counts)[run_of]
    for count in set(counts):
        shares = _probe_shares(count)
        rows = count_of == count
        share[rows, :count] = shares
        share[rows, count:] = shares[-1]
    probes = _probe_points(xy, np.stack([f.goals for f in fleets])[run_of, robot], length,
                           share)
    measured = dense_clearance(probes, np.repeat(radii[:, None], widest, axis=1),
                               obstacles.take(run_of))
    hit = (measured.bound <= 0.0) & (measured.clearance <= 0.0)  # (rows, probes, obstacles)
    free = ~cast(BoolArray, hit.any(axis=(1, 2)))
    opening = _openings(free, length, distance[j_of, robot], radii, s.leave_at[j_of, robot])
    at_run, at_robot = j_of[opening], robot[opening]
    done[at_run, at_robot] = True
    s.pass_left[at_run, at_robot] = length[opening] + 2.0 * radii[opening]
    return True


def _probe_points(xy: FloatArray, goals: FloatArray, length: FloatArray, share: FloatArray
                  ) -> FloatArray:
    """Disc probes ``(R, C, 2)`` along rows' straight ways from ``xy`` toward ``goals``, at
    ``share`` s of each row's ``length``: ``(C,)`` for every row, or ``(R, C)``."""
    ahead = goals - xy
    ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-12)
    shares = share[None, :, None] if share.ndim == 1 else share[:, :, None]
    out: FloatArray = xy[:, None, :] + (shares * length[:, None, None] * ahead[:, None, :])
    return out


def _openings(clear: BoolArray, seen: FloatArray, distance: FloatArray, radii: FloatArray,
              leave_at: FloatArray) -> BoolArray:
    """Which rows leave through an opening (:meth:`VortexFollow._leave_through_openings`)."""
    reach = distance - seen + 2.0 * radii
    # (or the goal itself is in sight: within a diameter plus the leave distance of
    # the goal no point of the way is that much closer, yet the way is open)
    out: BoolArray = clear & ((reach < leave_at) | (seen >= distance))
    return out


_STACKS: dict[tuple[int, ...], tuple[list[Obstacles], ObstacleStack]] = {}
""":func:`_stack_of`'s stacks, by the ids of the obstacles stacked (held, so the ids stay
theirs)."""


def _stack_of(obstacles: list[Obstacles]) -> ObstacleStack:
    """``ObstacleStack.of(obstacles)``, kept while a batch's runs plan with the same
    objects."""
    key = tuple(id(o) for o in obstacles)
    kept = _STACKS.get(key)
    if kept is None:
        if len(_STACKS) >= 8:
            _STACKS.clear()
        kept = _STACKS[key] = (obstacles, ObstacleStack.of(obstacles))
    return kept[1]


def _pulls_together(runs: Sequence[VortexFollow], s: _Stacked, at: IntArray,
                    obstacles: ObstacleStack, extras: Sequence[ComplexArray],
                    k_att: Sequence[float]) -> list[ComplexArray]:
    """:meth:`VortexFollow._following_pulls` of runs ``at`` (rows of ``s``, ``runs`` their
    strategies, ``obstacles`` theirs stacked) in one dense pass over all their robots:
    the robots of every run as rows ``b * N + i``, each run's numbers as row columns, the
    same arithmetic on each row as its run's own (elementwise, and sums over a row's
    obstacles of the same layout). Their new ``extras``; ``way`` is written in ``s``."""
    b, n = len(runs), s.following.shape[-1]

    def per_robot(values: Sequence[float]) -> FloatArray:
        return np.repeat(np.array(values, dtype=float), n)

    fleets = [r.fleet for r in runs]
    xy = s.pose[at, :, :2]
    radii = np.stack([f.radii for f in fleets])
    dense = dense_clearance(xy, radii, obstacles)
    o = dense.clearance.shape[-1]
    flat = DenseClearance(dense.clearance.reshape(-1, o), dense.normal.reshape(-1, o),
                          dense.bound.reshape(-1, o))
    reach = per_robot([r._reach() for r in runs])
    hold = 0.5 * reach
    eta = per_robot([r.gains.eta_obstacle for r in runs])
    extra = np.stack(extras).reshape(-1)
    pos = xy.reshape(-1, 2)
    following = s.following[at].reshape(-1)
    rows = np.flatnonzero(following)
    if len(rows):
        way = s.way[at].reshape(-1)
        side = s.side[at].reshape(-1)
        measured = flat.take(rows)
        near, normal, clearance = _nearest_walls(
            measured.pairs(cast(float, reach[rows, None])), len(rows), side[rows], way[rows],
            hold[rows])
        rows, normal, clearance = rows[near], normal[near], clearance[near]
        way[following] = 0.0
        if len(rows):
            goals = np.stack([f.goals for f in fleets]).reshape(-1, 2)[rows]
            mine = pos[rows]
            attraction = per_robot(k_att)[rows] * ((goals[:, 0] - mine[:, 0])
                                                  + 1j * (goals[:, 1] - mine[:, 1]))
            turn_in = per_robot([np.arctan(1.0 / r.params.follow_vortex) for r in runs])
            way[rows] = _turned_way(normal, clearance, side[rows], hold[rows], turn_in[rows])
            held_in = measured.take(near)
            column = cast(float, eta[rows, None])  # each row's own numbers: (R, 1) columns
            walls, held = pushes_of(held_in.clearance, held_in.normal,
                                    ((column, cast(float, reach[rows, None])),
                                     (column, cast(float, hold[rows, None]))))
            extra[rows] += np.abs(attraction) * way[rows] - attraction - walls + held
        s.way[at] = way.reshape(b, n)
    passing = s.pass_left[at] > 0.0
    rows = np.flatnonzero(passing)
    if len(rows):
        close_in = per_robot(0.5 * np.where(passing, radii, np.inf).min(axis=-1))
        through = flat.take(rows)
        column = cast(float, eta[rows, None])
        plain, close = pushes_of(through.clearance, through.normal,
                                 ((column, cast(float, reach[rows, None])),
                                  (column, cast(float, close_in[rows, None]))))
        extra[rows] += close - plain
    return list(extra.reshape(b, n))


def _stack_trackers(trackers: Sequence[ProgressTracker]) -> ProgressTracker:
    """Several runs' trackers as one over ``(B, N)`` (``step`` a ``(B, 1)`` column)."""
    out = ProgressTracker(0, 0.0)
    out.step = cast(float, np.array([tr.step for tr in trackers], dtype=float)[:, None])
    out.best = np.stack([tr.best for tr in trackers])
    out.since = np.stack([tr.since for tr in trackers])
    return out


def _nearest_walls(near: ObstaclePairs, count: int, side: FloatArray,
                   along: ComplexArray | None, hold: float | FloatArray
                   ) -> tuple[BoolArray, ComplexArray, FloatArray]:
    """:meth:`VortexFollow._boundary` from the pairs ``near`` within the influence distance
    of robots ``0 .. count - 1`` (their ``side`` s, ways ``along`` and ``hold`` s, half the
    influence distance: a float, or one per robot for robots of several runs)."""
    normal = np.zeros(count, dtype=complex)
    clearance = np.full(count, np.inf)
    if len(near.robot):
        back = np.zeros(len(near.robot), dtype=bool)
        if along is not None:
            tangent = 1j * side[near.robot] * (near.normal[:, 0] + 1j * near.normal[:, 1])
            back = (np.conj(tangent) * along[near.robot]).real < 0.0
            kept = np.zeros(count, dtype=bool)
            kept[near.robot[~back]] = True
            back &= kept[near.robot]  # a row with only such obstacles keeps them
        # nearest first per robot, the ones pointing back last
        order = np.lexsort((near.clearance, back, near.robot))
        robot = near.robot[order]
        first = np.ones(len(robot), dtype=bool)
        first[1:] = robot[1:] != robot[:-1]
        pick = order[first]
        normal[near.robot[pick]] = near.normal[pick, 0] + 1j * near.normal[pick, 1]
        clearance[near.robot[pick]] = near.clearance[pick]
        if along is not None:  # a wall kept past a nearer one: held, not turned from
            nearest = np.full(count, np.inf)
            np.minimum.at(nearest, near.robot, near.clearance)
            skipped = near.robot[pick[nearest[near.robot[pick]] < near.clearance[pick]]]
            clearance[skipped] = hold if np.ndim(hold) == 0 else cast(FloatArray, hold)[skipped]
    return np.isfinite(clearance), normal, clearance


def _turned_way(normal: ComplexArray, clearance: FloatArray, side: FloatArray,
                hold: float | FloatArray, turn_in: float | FloatArray) -> ComplexArray:
    """:meth:`VortexFollow._way` (``hold``: half the influence distance, ``turn_in``:
    ``atan(1 / follow_vortex)``; floats, or one per robot for robots of several runs)."""
    near = np.clip(clearance / hold, 0.0, 1.0) * (np.pi / 2.0)
    far = np.clip(clearance / hold - 1.0, 0.0, 1.0) * turn_in
    way: ComplexArray = normal * np.exp(1j * side * (near + far))
    return way


@dataclass(frozen=True)
class VortexFollowParams(PaperSafeParams):
    """The master's boost, the keep-right vortex and boundary following."""

    robot_vortex: float = knob(1.0, "tangential share of the repulsion between moving robots")
    follow_vortex: float = knob(3.0, "tangential over normal share of the following pull")
    follow_window: float = knob(3.0, "s without progress before following")
    follow_progress: float = knob(0.25, "m of goal distance that counts as progress")
    follow_leave: float = knob(0.5, "m closer than where following began to stop it")
    follow_distance: float = knob(20.0, "m driven along a boundary before turning back "
                                        "(each later leg twice as long)")


class VortexFollow(Strategy[VortexFollowParams]):
    """Progress bookkeeping, tangential forces, the master's boost and the governor."""

    params_type = VortexFollowParams

    def __init__(self, fleet: Fleet, params: VortexFollowParams) -> None:
        super().__init__(fleet, params)
        self.boost = MasterBoost(fleet, params)
        n = fleet.n
        self.progress = ProgressTracker(n, params.follow_progress)
        self.leave_at = np.full(n, np.inf)  # finite while following
        self.side = np.ones(n)  # +1: boundary on the robot's right, -1: on its left
        self.leg = np.zeros(n)  # m driven on this leg of the follow
        self.leg_length = np.full(n, np.nan)  # NaN: no follow to remember
        self.leg_progress = ProgressTracker(n, params.follow_progress)
        self.parked = np.zeros(n, dtype=bool)
        self.closest = np.full(n, np.inf)  # the closest each robot ever came to its goal
        self.pass_left = np.zeros(n)  # > 0: m left to drive through an opening
        self.way = np.zeros(n, dtype=complex)  # a follower's way at its last step (0: none)
        self.follows = 0  # times some robot started following
        self.turns = 0  # times a follower turned back
        self.pose = np.asarray(fleet.goals, dtype=float)[:, :2]  # replaced in before_plan
        self.last_xy: FloatArray | None = None
        self._rows: _Stacked | None = None  # a batch's arrays, kept by its first run

    def __getstate__(self) -> dict[str, object]:
        """Without the batch's stacked arrays: a copy's arrays are its own, no longer rows
        of them (and a pickle of one run would carry every run's)."""
        return {**self.__dict__, "_rows": None}

    @property
    def following(self) -> BoolArray:
        following: BoolArray = np.isfinite(self.leave_at)
        return following

    def _reach(self) -> float:
        return float(self.gains.rho0_obstacle)

    def _boundary(self, rows: np.ndarray, pose: FloatArray, along: ComplexArray | None = None,
                  dense: DenseClearance | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For robots ``rows``: is an obstacle within the influence distance, the outward
        unit normal of the nearest one (complex) and its clearance (m).

        With ``along`` (each row's way at the step before, complex, 0: none) the nearest
        obstacle whose boundary on the row's side does not point back (its tangent more
        than 90 degrees from that way), if there is one: a follower in a channel keeps the
        wall it follows rather than taking the opposite wall, whose tangent on its side
        points the other way (crossing the channel's middle would reverse it). ``dense``:
        the rows' clearances, measured already (:meth:`_measure`)."""
        normal = np.zeros(len(rows), dtype=complex)
        clearance = np.full(len(rows), np.inf)
        if not len(rows) or not self.obstacles.count:
            return np.zeros(len(rows), dtype=bool), normal, clearance
        near = (dense.pairs(self._reach()) if dense is not None else
                obstacle_pairs(pose[rows, :2], self.fleet.radii[rows], self.obstacles,
                               self._reach()))
        return _nearest_walls(near, len(rows), self.side[rows], along, 0.5 * self._reach())

    def _way_clear(self, rows: np.ndarray, pose: FloatArray, distance: FloatArray
                   ) -> tuple[BoolArray, FloatArray]:
        """For robots ``rows``: is the straight way toward the goal free of obstacles for
        the obstacle influence distance plus a diameter (or to the goal, if nearer), and
        that length (m)? Disc probes at most half a radius apart."""
        xy, radii = pose[rows, :2], self.fleet.radii[rows]
        length = np.minimum(distance[rows], self._reach() + 2.0 * radii)
        free = np.ones(len(rows), dtype=bool)
        if not len(rows) or not self.obstacles.count:
            return free, length
        count = int(np.ceil(float((length / (0.5 * radii)).max()))) + 1
        probes = _probe_points(xy, self.fleet.goals[rows], length, _probe_shares(count))
        owner = np.repeat(np.arange(len(rows)), count)
        hits = obstacle_pairs(probes.reshape(-1, 2), radii[owner], self.obstacles, 0.0)
        free[owner[hits.robot]] = False
        return free, length

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        """Start, turn and stop boundary following from each robot's progress."""
        p = self.params
        knobs = _Knobs(p.follow_window - 1e-9, self.fleet.control.goal_tolerance, p.d_min)
        done = _track(self, knobs, t, pose, distance)
        if (self.following & ~done).any():
            self._leave_through_openings(pose, distance, done)
        self.turns += int(_end_follows_and_legs(self, knobs, t, distance, done))
        candidates = _may_follow(self, knobs, t, distance)
        if candidates.any():
            self._start_following(t, pose, distance, np.flatnonzero(candidates))

    @classmethod
    def prepare_runs(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                     pose: FloatArray, speed: FloatArray, distance: FloatArray
                     ) -> list[Preparation]:
        """:meth:`before_plan` of every run at once (the bookkeeping over ``(B, N)``
        arrays: :class:`_Stacked`; the openings searched over the runs that stack, the
        rare start of a follow per run), then what each run's :meth:`extra_force` gives:
        the robot vortex (:func:`_robot_vortices`) and the followers' pulls
        (:func:`_following_pulls_runs`), over the runs at once."""
        mine = [cast(VortexFollow, r) for r in runs]
        if any(r.last_xy is None for r in mine):  # a run's first step
            return cls.prepare_each(runs, t, pose, speed, distance)
        rows = _Stacked.of(mine)
        tc = t[:, None]
        done = _track(rows, rows.knobs, tc, pose, distance)
        rows.hand_back(mine, pose)
        times = t.tolist()
        _leave_through_openings_runs(mine, rows, pose, distance, done)
        turns = _end_follows_and_legs(rows, rows.knobs, tc, distance, done)
        for j in np.flatnonzero(turns).tolist():
            mine[j].turns += int(turns[j])
        candidates = _may_follow(rows, rows.knobs, tc, distance)
        for j in np.flatnonzero(candidates.any(axis=-1)).tolist():
            mine[j]._start_following(times[j], pose[j], distance[j],
                                     np.flatnonzero(candidates[j]))
        gains = [r.field_gains(r.gains) for r in mine]
        pulls = _following_pulls_runs(mine, rows, _robot_vortices(mine),
                                      [g.k_att for g in gains])
        return [(r.obstacles, g, pull) for r, g, pull in zip(mine, gains, pulls, strict=True)]

    prepare_runs_stands_for = ("prepare", "before_plan", "extra_force", "_robot_vortex",
                               "following", "_following_pulls", "_boundary", "_way",
                               "_wall_pushes", "_measure", "_leave_through_openings",
                               "_way_clear")

    def _leave_through_openings(self, pose: FloatArray, distance: FloatArray,
                                done: BoolArray) -> None:
        """Followers (not ``done``) also stop where the way to the goal opens (a door, a
        wall's end) to a point a diameter closer than the follow's leave distance
        (TangentBug's leave rule; a disc probing into a pocket gets no farther than that
        past the robot's best): marked in ``done``, in place."""
        rows = np.flatnonzero(self.following & ~done)
        clear, seen = self._way_clear(rows, pose, distance)
        opening = _openings(clear, seen, distance[rows], self.fleet.radii[rows],
                            self.leave_at[rows])
        done[rows[opening]] = True
        # through the opening: the walls repel only within half a radius (the probes
        # found room for the disc) for the probed length plus a diameter
        self.pass_left[rows[opening]] = seen[opening] + 2.0 * self.fleet.radii[rows[opening]]

    def _start_following(self, t: float, pose: FloatArray, distance: FloatArray,
                         candidates: np.ndarray) -> None:
        """Robots ``candidates`` (stalled, not following) near an obstacle start to
        follow its boundary."""
        p = self.params
        xy = pose[:, :2]
        near, normal, _ = self._boundary(candidates, pose)
        start = candidates[near]
        if not len(start):
            return
        to_goal = (self.fleet.goals[start, 0] - xy[start, 0]
                   + 1j * (self.fleet.goals[start, 1] - xy[start, 1]))
        tangent = 1j * normal[near]  # side +1's way along the boundary
        toward = (np.conj(tangent) * to_goal).real
        self.side[start] = np.where(toward >= 0.0, 1.0, -1.0)
        # leave closer than the robot ever came before (Bug2's hit point, but a robot that
        # circled before it followed does not leave on the near side of its circle)
        self.leave_at[start] = self.closest[start] - p.follow_leave
        self.leg[start] = 0.0
        self.way[start] = 0.0
        # the first leg: three times the goal distance (the scale of a detour round what
        # stands between), but at least follow_distance; a robot that left through an
        # opening without getting closer keeps the legs it had
        fresh = start[np.isnan(self.leg_length[start])]
        self.leg_length[fresh] = np.maximum(p.follow_distance, 3.0 * distance[fresh])
        self.leg_progress.restart(np.isin(np.arange(len(distance)), start), t, -self.leg)
        self.follows += len(start)

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> ComplexArray | None:
        """The tangential parts (complex, one per robot)."""
        return self._following_pulls(self._robot_vortex(), k_att)

    def _robot_vortex(self) -> ComplexArray:
        """Layer 1: the keep-right share of the repulsion between robots under way
        (complex, one per robot; :func:`_robot_vortices` for several runs at once)."""
        pos = self.pose[:, :2]
        radii = self.fleet.radii
        extra = np.zeros(len(pos), dtype=complex)
        moving = np.flatnonzero(~self.parked)
        if len(moving) > 1 and self.params.robot_vortex:
            push = robot_push(as_complex(pos[moving]), radii[moving], self.gains.eta_robot,
                              self.gains.rho0_robot)
            extra[moving] += 1j * self.params.robot_vortex * push
        return extra

    def _following_pulls(self, extra: ComplexArray, k_att: float) -> ComplexArray:
        """Layer 3's forces added to ``extra`` (in place): the followers' pull along their
        boundary, and the weakened walls of a drive through an opening."""
        pos = self.pose[:, :2]
        radii = self.fleet.radii
        rows = np.flatnonzero(self.following)
        if len(rows):
            dense = self._measure(rows)
            near, normal, clearance = self._boundary(rows, self.pose, self.way[rows], dense)
            rows, normal, clearance = rows[near], normal[near], clearance[near]
            self.way[self.following] = 0.0
            if len(rows):
                # the follower's attraction is replaced by a pull of the attraction's size
                # along the boundary that holds half the influence distance of clearance,
                # and its obstacle repulsion reaches only that far (still a barrier at
                # contact; robots repel it as before)
                goals = self.fleet.goals[rows]
                xy = pos[rows]
                attraction = k_att * ((goals[:, 0] - xy[:, 0]) + 1j * (goals[:, 1] - xy[:, 1]))
                self.way[rows] = self._way(normal, clearance, rows)
                walls, held = self._wall_pushes(xy, radii[rows], 0.5 * self._reach(),
                                                None if dense is None else dense.take(near))
                extra[rows] += np.abs(attraction) * self.way[rows] - attraction - walls + held
        rows = np.flatnonzero(self.pass_left > 0.0)
        if len(rows) and self.obstacles.count:
            plain, close = self._wall_pushes(pos[rows], radii[rows],
                                             0.5 * float(radii[rows].min()))
            extra[rows] += close - plain
        return extra

    def _wall_pushes(self, xy: FloatArray, radii: FloatArray, near: float,
                     dense: DenseClearance | None = None) -> list[ComplexArray]:
        """The obstacles' push (the field's obstacle term) on discs at ``xy``: as the
        field has it, and reaching only ``near`` m (one surface-distance pass; none with
        ``dense``, their clearances measured already)."""
        eta = self.gains.eta_obstacle
        terms = ((eta, self._reach()), (eta, near))
        if dense is not None:
            return pushes_of(dense.clearance, dense.normal, terms)
        return obstacle_pushes(as_complex(xy), radii, self.obstacles, terms)

    def _measure(self, rows: np.ndarray) -> DenseClearance | None:
        """Robots ``rows``' clearance to every obstacle in one pass, where the field's
        obstacle pass is dense for them (else None): what :meth:`_boundary` and
        :meth:`_wall_pushes` would each measure."""
        if not self.obstacles.count or len(rows) * self.obstacles.elements > DENSE_ELEMENTS:
            return None
        return dense_clearance(self.pose[rows, :2], self.fleet.radii[rows], self.obstacles)

    def _way(self, normal: ComplexArray, clearance: FloatArray, rows: np.ndarray
             ) -> ComplexArray:
        """The follower's direction (unit, complex) from the nearest obstacle's outward
        ``normal``: along the boundary on its side at half the influence distance of
        clearance, turning out to straight away as the clearance goes to zero and in by up
        to ``atan(1 / follow_vortex)`` (the tangential share) as it grows to twice that."""
        return _turned_way(normal, clearance, self.side[rows], 0.5 * self._reach(),
                           np.arctan(1.0 / self.params.follow_vortex))

    def _may_boost(self, v: FloatArray, pose: FloatArray, distance: FloatArray,
                   active: BoolArray) -> bool:
        """No boost while the master follows a boundary, nor into something."""
        m, p, f = self.fleet.master, self.params, self.fleet
        if m is None or not active[m]:
            return True  # the rule itself does nothing then
        if self.following[m] or self.pass_left[m] > 0.0:
            return False
        unsafe = boost_unsafe(m, v, pose, distance, f.radii, self.obstacles, v_min=p.v_min,
                              d_min=p.d_min, safety_distance=p.safety_distance,
                              horizon=p.horizon, rule_done=self.boost.rule.done)
        return not (unsafe or cornered(m, v, pose, f.radii, f.limits.a_max, self.obstacles,
                                       v_min=p.v_min, safety_distance=p.safety_distance))

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        if self._may_boost(v, pose, distance, active):
            return self.boost.apply(v, distance, active)
        return np.zeros(len(v), dtype=bool)

    steer_runs_stands_for = ("steer", "_may_boost")

    @classmethod
    def steer_runs(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        """:meth:`steer` of every run at once: :meth:`_may_boost`'s checks over the runs
        (boost_unsafe_runs, cornered_runs), then their masters' rules."""
        mine = [cast(VortexFollow, r) for r in runs]
        masters = [r.fleet.master for r in mine]
        if None in masters:
            return cls.steer_each(runs, v, w, pose, distance, active, radii, obstacles)
        m = np.array(masters)
        at = np.arange(len(m))
        held = np.array([bool(r.following[k] or r.pass_left[k] > 0.0)
                         for r, k in zip(mine, masters, strict=True)])
        params = [r.params for r in mine]
        v_min = np.array([p.v_min for p in params])
        safety = np.array([p.safety_distance for p in params])
        check = active[at, m] & ~held
        blocked = active[at, m] & held
        if check.any():
            a_max = np.stack([r.fleet.limits.a_max for r in mine])
            blocked |= check & (
                boost_unsafe_runs(m, v, pose, distance, radii, obstacles, v_min=v_min,
                                  d_min=np.array([p.d_min for p in params]),
                                  safety_distance=safety,
                                  horizon=np.array([p.horizon for p in params]),
                                  rule_done=np.array([r.boost.rule.done for r in mine]))
                | cornered_runs(m, v, pose, radii, a_max, obstacles, v_min=v_min,
                                safety_distance=safety))
        return MasterBoost.apply_runs([r.boost for r in mine], v, distance, active, blocked)


INFO = register("vortex_follow", VortexFollow, runs_in="planner", boosts="master",
                summary="keep-right vortex, Bug-style boundary following (goal side, "
                        "doubling legs), the master's safe boost")
