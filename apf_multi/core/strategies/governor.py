"""The braking governor: no robot approaches an obstacle (or half the gap to a robot)
faster than it can stop within that clearance less :data:`GOVERNOR_MARGIN`
(``v^2 / 2 a_max``), like Nav2's collision monitor in its "approach" mode.

Every strategy's command goes through it after the strategy's own rules when the
``supervisor:`` key ``governor`` is true (the default; see
:meth:`apf_multi.core.strategies.base.Strategy.command`), so a boost, a vortex or a kick
never adds speed into a corner; ``governor_margin`` is the margin.
"""

from __future__ import annotations

import numpy as np

from apf_multi.core.geometry import Obstacles, obstacle_pairs
from apf_multi.core.types import BoolArray, FloatArray

GOVERNOR_MARGIN = 0.1
"""Clearance (m) the braking governor keeps in reserve: the ``governor_margin`` knob's
default (a scenario without it gets a tenth of its smallest radius,
:mod:`~apf_multi.core.scale`)."""


def govern(v: FloatArray, pose: FloatArray, radii: FloatArray, a_max: FloatArray,
           obstacles: Obstacles, active: BoolArray, margin: float = GOVERNOR_MARGIN) -> None:
    """Cap the linear commands ``v`` of the robots under way, in place (all robots at once;
    pairs only within the largest braking reach)."""
    rows = np.flatnonzero(active & (v > 0))
    if not len(rows):
        return
    pos, a = pose[:, :2], a_max
    heading = np.column_stack([np.cos(pose[rows, 2]), np.sin(pose[rows, 2])])
    reach = float((v[rows] ** 2 / (2.0 * a[rows])).max()) + margin
    limit = np.full(len(rows), np.inf)
    near = obstacle_pairs(pos[rows], radii[rows], obstacles, reach)
    if len(near.robot):
        toward = -np.einsum("ij,ij->i", heading[near.robot], near.normal)
        room = np.maximum(near.clearance - margin, 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[rows][near.robot] * room)
                       / np.maximum(toward, 1e-6), np.inf)
        np.minimum.at(limit, near.robot, cap)
    if len(pose) > 1:
        delta = pos[None, :, :] - pos[rows][:, None, :]  # from each governed robot
        dist = np.linalg.norm(delta, axis=2)
        gap = dist - radii[rows][:, None] - radii[None, :]
        gap[np.arange(len(rows)), rows] = np.inf
        toward = np.einsum("ik,ijk->ij", heading, delta) / np.maximum(dist, 1e-9)
        room = np.maximum(gap / 2.0 - margin, 0.0)
        cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[rows][:, None] * room)
                       / np.maximum(toward, 1e-6), np.inf)
        limit = np.minimum(limit, cap.min(axis=1))
    v[rows] = np.minimum(v[rows], limit)
