"""Geometry checks the boosting strategies share: would a boost run into something, is the
master cornered, and where is free space. Pure functions of the fleet's arrays."""

from __future__ import annotations

from dataclasses import replace
from typing import cast

import numpy as np

from apf_multi.core.fields import Gains, field_force
from apf_multi.core.geometry import (
    CapsuleArrays,
    Obstacles,
    ObstacleStack,
    as_complex,
    surface_distance,
)
from apf_multi.core.types import BoolArray, FloatArray, IntArray


def boost_unsafe(m: int, v: FloatArray, pose: FloatArray, distance: FloatArray,
                 radii: FloatArray, obstacles: Obstacles, *, v_min: float, d_min: float,
                 safety_distance: float, horizon: float, rule_done: bool) -> bool:
    """Would the boosted master come within ``safety_distance`` of an obstacle or a robot
    within ``horizon`` seconds (straight ahead, five probes)? False when no boost is due.
    (:func:`boost_unsafe_runs` of one run.)"""
    if rule_done or distance[m] < d_min or v[m] >= v_min:
        return False
    return bool(boost_unsafe_runs(
        np.array([m]), v[None], pose[None], distance[None], radii[None], obstacles.stack,
        v_min=v_min, d_min=d_min, safety_distance=safety_distance, horizon=horizon,
        rule_done=np.zeros(1, dtype=bool))[0])


PROBES = np.linspace(0.0, 1.0, 5)[None, :, None]
"""Where the look-ahead of :func:`boost_unsafe_runs` probes, as fractions of its travel."""


def boost_unsafe_runs(m: IntArray, v: FloatArray, pose: FloatArray, distance: FloatArray,
                      radii: FloatArray, obstacles: ObstacleStack, *,
                      v_min: float | FloatArray, d_min: float | FloatArray,
                      safety_distance: float | FloatArray, horizon: float | FloatArray,
                      rule_done: BoolArray) -> BoolArray:
    """:func:`boost_unsafe` of ``B`` runs at once: ``m`` ``(B,)`` each run's master, ``v``,
    ``distance``, ``radii`` ``(B, N)``, ``pose`` ``(B, N, 3)``, the runs' obstacles
    stacked, the parameters floats or ``(B,)``; ``(B,)``.

    Dense over every probe and obstacle of a run, with the pruning of
    :func:`~apf_multi.core.geometry.obstacle_pairs` as a mask (bounding circles, then the
    clearance), so each run's answer is the one the pruned pass gives."""
    runs = np.arange(len(m))
    v_m, d = v[runs, m], distance[runs, m]
    unsafe = np.zeros(len(m), dtype=bool)
    due = ~rule_done & ~(d < d_min) & ~(v_m >= v_min)
    if not due.any():
        return unsafe
    at = np.flatnonzero(due)
    m_at, here = m[at], pose[at, m[at]]
    r_m = radii[at, m_at]
    cut = np.broadcast_to(safety_distance, len(m))[at][:, None, None]
    travel = (v_m[at] + np.broadcast_to(v_min, len(m))[at]) * np.broadcast_to(horizon,
                                                                             len(m))[at]
    heading = np.stack([np.cos(here[:, 2]), np.sin(here[:, 2])], axis=-1)
    ahead = here[:, :2] + travel[:, None] * heading
    probe = PROBES * (ahead - here[:, :2])[:, None, :] + here[:, None, :2]  # (B', 5, 2)
    hit = np.zeros(len(at), dtype=bool)
    if obstacles.count:
        delta = probe[:, :, None, :] - obstacles.centroid[at][:, None, :, :]
        near = (np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
                - obstacles.bound[at][:, None, :] - r_m[:, None, None]) <= cut
        if near.any():
            caps = cast(CapsuleArrays, tuple(a[at] for a in obstacles.broadcast))
            surface, _ = surface_distance(as_complex(probe)[..., None, None], *caps)
            hit = (near & (surface - r_m[:, None, None] <= cut)).any(axis=(1, 2))
    if pose.shape[1] > 1:
        gaps = (np.linalg.norm(probe[:, :, None, :] - pose[at][:, None, :, :2], axis=-1)
                - r_m[:, None, None] - radii[at][:, None, :])  # (B', 5, N)
        gaps[np.arange(len(at)), :, m_at] = np.inf  # not the master itself
        hit |= (gaps < cut).any(axis=(1, 2))
    unsafe[at] = hit
    return unsafe


def cornered(m: int, v: FloatArray, pose: FloatArray, radii: FloatArray, a_max: FloatArray,
             obstacles: Obstacles, *, v_min: float, safety_distance: float) -> bool:
    """Is the master already so close to something that, boosted, it could not stop short
    of it in any direction (``safety_distance`` plus its braking distance)?
    (:func:`cornered_runs` of one run.)"""
    return bool(cornered_runs(np.array([m]), v[None], pose[None], radii[None], a_max[None],
                              obstacles.stack, v_min=v_min,
                              safety_distance=safety_distance)[0])


def cornered_runs(m: IntArray, v: FloatArray, pose: FloatArray, radii: FloatArray,
                  a_max: FloatArray, obstacles: ObstacleStack, *, v_min: float | FloatArray,
                  safety_distance: float | FloatArray) -> BoolArray:
    """:func:`cornered` of ``B`` runs at once (arrays as :func:`boost_unsafe_runs`'),
    dense over each run's obstacles with :func:`~apf_multi.core.geometry.obstacle_pairs`'
    pruning as a mask; ``(B,)``."""
    runs = np.arange(len(m))
    speed = v[runs, m] + v_min
    reach = safety_distance + speed * speed / (2.0 * a_max[runs, m])
    here, r_m = pose[runs, m, :2], radii[runs, m]
    hit: BoolArray = np.zeros(len(m), dtype=bool)
    if obstacles.count:
        delta = here[:, None, :] - obstacles.centroid
        near = (np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
                - obstacles.bound - r_m[:, None]) <= reach[:, None]
        if near.any():
            caps = cast(CapsuleArrays, tuple(a[:, 0] for a in obstacles.broadcast))
            surface, _ = surface_distance(as_complex(here)[:, None, None], *caps)
            hit = np.any(near & (surface - r_m[:, None] <= reach[:, None]), axis=1)
    if pose.shape[1] > 1:
        gaps = (np.linalg.norm(pose[..., :2] - here[:, None, :], axis=-1)
                - r_m[:, None] - radii)  # (B, N)
        gaps[runs, m] = np.inf  # not the master itself
        hit |= (gaps < reach[:, None]).any(axis=1)
    return hit


def net_repulsion(m: int, pose: FloatArray, goals: FloatArray, radii: FloatArray,
                  obstacles: Obstacles, gains: Gains) -> complex:
    """The master's net repulsion (complex): it points to free space."""
    no_pull = replace(gains, k_att=0.0)
    return complex(field_force(pose[:, :2], goals[m : m + 1], radii, obstacles, no_pull,
                               rows=np.array([m]))[0])
