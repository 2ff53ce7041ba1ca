"""The braking governor: no robot approaches an obstacle (or half the gap to a robot)
faster than it can stop within that clearance less the margin, like Nav2's collision
monitor in its "approach" mode. A robot brakes along its heading: from speed ``v`` it stops
after ``v^2 / 2 a_max``, of which the share ``toward`` (the cosine between its heading and
the direction to the obstacle) closes the clearance, so ``v <= sqrt(2 a_max room / toward)``.

Every strategy's command goes through it after the strategy's own rules when the
``supervisor:`` key ``governor`` is true (the default; see
:meth:`apf_multi.core.strategies.base.Strategy.command`), so a boost, a vortex or a kick
never adds speed into a corner; ``governor_margin`` is the margin.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from apf_multi.core.geometry import (
    DENSE_ROBOT_LIMIT,
    Obstacles,
    ObstacleStack,
    as_complex,
    indices,
    obstacle_pairs_within,
    robot_pairs_within,
    shared_dense,
    surface_distance,
)
from apf_multi.core.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    from apf_multi.core.strategies.base import StrategyParams

GOVERNOR_MARGIN = 0.1
"""Clearance (m) the braking governor keeps in reserve: the ``governor_margin`` knob's
default (a scenario without it gets a tenth of its smallest radius,
:mod:`~apf_multi.core.scale`)."""


def _worst_toward(heading: FloatArray, turn: FloatArray, direction: FloatArray) -> FloatArray:
    """The largest share of a braking path that closes a clearance: the largest cosine
    between ``direction`` (angles toward the obstacles) and the heading as it sweeps from
    ``heading`` through ``heading + turn`` while the robot stops."""
    rel0 = (heading - direction + np.pi) % (2.0 * np.pi) - np.pi
    rel1 = rel0 + turn
    lo, hi = np.minimum(rel0, rel1), np.maximum(rel0, rel1)
    through = ((lo <= 0.0) & (hi >= 0.0)) | (hi >= 2.0 * np.pi) | (lo <= -2.0 * np.pi)
    out: FloatArray = np.where(through, 1.0, np.maximum(np.cos(rel0), np.cos(rel1)))
    return out


def govern(v: FloatArray, pose: FloatArray, radii: FloatArray, a_max: FloatArray,
           obstacles: Obstacles, active: BoolArray, margin: float = GOVERNOR_MARGIN,
           w: FloatArray | None = None) -> None:
    """Cap the linear commands ``v`` of the robots under way, in place (all robots at once;
    pairs only within the largest braking reach).

    With ``w`` (the turn rates commanded with ``v``) the heading keeps turning at that rate
    during the stop (``v / a_max`` s, at most half a turn), and the cap holds for every
    heading it sweeps (a robot that its field is turning into a wall still stops short of
    it); without it, braking straight ahead.
    """
    rows = np.flatnonzero(active & (v > 0))
    if not len(rows):
        return
    pos, a = pose[:, :2], a_max[rows]
    theta = pose[rows, 2]
    turn = (np.zeros(len(rows)) if w is None
            else np.clip(w[rows] * v[rows] / a, -np.pi, np.pi))
    reach = float((v[rows] ** 2 / (2.0 * a)).max()) + margin
    limit = np.full(len(rows), np.inf)
    near = obstacle_pairs_within(pos, radii, obstacles, reach, rows)
    if len(near.robot):
        inward = np.arctan2(-near.normal[:, 1], -near.normal[:, 0])
        toward = _worst_toward(theta[near.robot], turn[near.robot], inward)
        room = np.maximum(near.clearance - margin, 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[near.robot] * room
                                              / np.maximum(toward, 1e-6)), np.inf)
        np.minimum.at(limit, near.robot, cap)
    if len(pose) > DENSE_ROBOT_LIMIT:
        _cap_near_robots(limit, pos, radii, rows, theta, turn, a, margin, reach)
    elif len(pose) > 1:
        delta = pos[None, :, :] - pos[rows][:, None, :]  # from each governed robot
        dist = np.linalg.norm(delta, axis=2)
        gap = dist - radii[rows][:, None] - radii[None, :]
        gap[np.arange(len(rows)), rows] = np.inf
        if not (gap <= robot_cutoff(reach)).any():  # no robot cap can bind
            v[rows] = np.minimum(v[rows], limit)
            return
        toward = _worst_toward(theta[:, None], turn[:, None],
                               np.arctan2(delta[..., 1], delta[..., 0]))
        room = np.maximum(gap / 2.0 - margin, 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[:, None] * room
                                              / np.maximum(toward, 1e-6)), np.inf)
        limit = np.minimum(limit, cap.min(axis=1))
    v[rows] = np.minimum(v[rows], limit)


def govern_runs(v: FloatArray, pose: FloatArray, radii: FloatArray, a_max: FloatArray,
                obstacles: ObstacleStack, active: BoolArray, margin: FloatArray,
                w: FloatArray) -> None:
    """:func:`govern` (with turn rates ``w``) of a batch of runs in one pass, in place on
    ``v`` ``(B, N)``: ``pose`` ``(B, N, 3)``, ``margin`` ``(B,)``, the runs' obstacles
    stacked, at most :data:`DENSE_ROBOT_LIMIT` robots per run (the batched runner's call:
    one pass per step instead of one per run).

    Dense over every (robot, obstacle) and robot pair of a run; a pair :func:`govern` leaves
    out (beyond the run's reach, by the same bounding-circle test and clearance) is masked
    out, and every kept pair's cap is computed by :func:`govern`'s expressions in its order,
    so each run's commands are those it gets alone, to the bit (a minimum is exact in any
    order). A part none of whose pairs can bind (:func:`robot_cutoff`) is skipped."""
    governed = active & (v > 0)
    if not governed.any():
        return
    n = v.shape[-1]
    pos, theta = pose[..., :2], pose[..., 2]
    turn = np.clip(w * v / a_max, -np.pi, np.pi)
    brake = v ** 2 / (2.0 * a_max)
    reach = np.max(brake, axis=-1, where=governed, initial=-np.inf) + margin  # (B,)
    limit = np.full(v.shape, np.inf)
    cut = reach[:, None, None]
    in_reach = governed[..., None]
    if obstacles.count:
        delta = pos[:, :, None, :] - obstacles.centroid[:, None, :, :]
        near = (np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
                - obstacles.bound[:, None, :] - radii[..., None])
        in_reach = in_reach & (near <= cut)
    if obstacles.count and in_reach.any():
        field = shared_dense(pos, radii, obstacles)  # the field's pass at these positions
        if field is not None:
            clearance, normal = field.clearance, field.normal
        else:
            surface, normal = surface_distance(as_complex(pos)[..., None, None],
                                               *obstacles.broadcast)
            clearance = surface - radii[..., None]
        keep = in_reach & (clearance <= cut)
        inward = np.arctan2(-normal.imag, -normal.real)
        toward = _worst_toward(theta[..., None], turn[..., None], inward)
        room = np.maximum(clearance - margin[:, None, None], 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a_max[..., None] * room
                                              / np.maximum(toward, 1e-6)), np.inf)
        limit = np.minimum(limit, np.where(keep, cap, np.inf).min(axis=-1))
    if n > 1:
        delta = pos[:, None, :, :] - pos[:, :, None, :]  # [b, i, j]: from robot i to j
        dist = np.linalg.norm(delta, axis=-1)
        gap = dist - radii[..., :, None] - radii[..., None, :]
        gap[..., indices(n), indices(n)] = np.inf
    if n > 1 and (governed[..., None] & (gap <= robot_cutoff(cut))).any():
        toward = _worst_toward(theta[..., None], turn[..., None],
                               np.arctan2(delta[..., 1], delta[..., 0]))
        room = np.maximum(gap / 2.0 - margin[:, None, None], 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a_max[..., None] * room
                                              / np.maximum(toward, 1e-6)), np.inf)
        limit = np.minimum(limit, cap.min(axis=-1))
    np.copyto(v, np.minimum(v, limit), where=governed)


def robot_cutoff(reach: float | FloatArray) -> Any:
    """The gap beyond which a robot pair's caps cannot bind, for the braking ``reach``
    (the largest braking distance plus the margin): each robot of such a pair has at least
    ``reach - margin >= v^2 / 2 a_max`` of room, so its cap is above ``v``; twice the reach
    with a relative 1e-9 to spare for rounding. Leaving those pairs out gives the dense
    result exactly."""
    return 2.0 * reach * (1.0 + 1e-9) + 1e-9


def _cap_near_robots(limit: FloatArray, pos: FloatArray, radii: FloatArray, rows: IntArray,
                     theta: FloatArray, turn: FloatArray, a: FloatArray, margin: float,
                     reach: float) -> None:
    """The robot part of :func:`govern` for a large fleet, in place on ``limit``: only the
    pairs whose gap is within twice the braking reach (a grid finds them, or the field's
    search at these positions did: :func:`robot_pairs_within`), so a step costs
    O(N) rather than O(N^2). Exactly the dense result: a pair farther apart leaves at least
    ``reach - margin >= v^2 / 2 a_max`` of room to each robot, so its cap is above ``v``
    and cannot bind (the cut-off has a relative 1e-9 to spare for rounding); the pairs kept
    are computed with the dense block's expressions, and a minimum is exact in any order."""
    near = robot_pairs_within(pos, radii, robot_cutoff(reach))
    slot = np.full(len(pos), -1, dtype=np.int64)
    slot[rows] = np.arange(len(rows))
    mine = np.concatenate([near.i, near.j])
    other = np.concatenate([near.j, near.i])
    keep = slot[mine] >= 0
    mine, other = mine[keep], other[keep]
    k = slot[mine]
    delta = pos[other] - pos[mine]
    dist = np.linalg.norm(delta, axis=1)
    gap = dist - radii[mine] - radii[other]
    toward = _worst_toward(theta[k], turn[k], np.arctan2(delta[:, 1], delta[:, 0]))
    room = np.maximum(gap / 2.0 - margin, 0.0)
    cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[k] * room / np.maximum(toward, 1e-6)),
                   np.inf)
    np.minimum.at(limit, k, cap)


def apply(params: StrategyParams, v: FloatArray, w: FloatArray, pose: FloatArray,
          radii: FloatArray, a_max: FloatArray, obstacles: Obstacles, active: BoolArray
          ) -> None:
    """The governor as every strategy's command applies it after its own rules (and a
    supervisor node after the paper's boost): :func:`govern` with the commanded turn rates
    ``w`` and ``params.governor_margin`` when ``params.governor`` is on, else nothing."""
    if params.governor:
        govern(v, pose, radii, a_max, obstacles, active, params.governor_margin, w)
