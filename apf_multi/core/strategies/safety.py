"""Geometry checks the boosting strategies share: would a boost run into something, is the
master cornered, and where is free space. Pure functions of the fleet's arrays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from apf_multi.core.fields import Gains, field_force
from apf_multi.core.geometry import Obstacles, obstacle_pairs
from apf_multi.core.types import FloatArray


def boost_unsafe(m: int, v: FloatArray, pose: FloatArray, distance: FloatArray,
                 radii: FloatArray, obstacles: Obstacles, *, v_min: float, d_min: float,
                 safety_distance: float, horizon: float, rule_done: bool) -> bool:
    """Would the boosted master come within ``safety_distance`` of an obstacle or a robot
    within ``horizon`` seconds (straight ahead, five probes)? False when no boost is due."""
    if rule_done or distance[m] < d_min or v[m] >= v_min:
        return False
    travel = (v[m] + v_min) * horizon
    ahead = pose[m, :2] + travel * np.array([np.cos(pose[m, 2]), np.sin(pose[m, 2])])
    probe = np.linspace(0.0, 1.0, 5)[:, None] * (ahead - pose[m, :2]) + pose[m, :2]
    radius = np.full(len(probe), radii[m])
    near = obstacle_pairs(probe, radius, obstacles, safety_distance)
    if len(near.robot):
        return True
    others = np.delete(np.arange(len(pose)), m)
    gaps = (np.linalg.norm(probe[:, None, :] - pose[None, others, :2], axis=2)
            - radii[m] - radii[others][None, :])
    return bool(np.any(gaps < safety_distance))


def cornered(m: int, v: FloatArray, pose: FloatArray, radii: FloatArray, a_max: FloatArray,
             obstacles: Obstacles, *, v_min: float, safety_distance: float) -> bool:
    """Is the master already so close to something that, boosted, it could not stop short
    of it in any direction (``safety_distance`` plus its braking distance)?"""
    speed = float(v[m]) + v_min
    reach = safety_distance + speed * speed / (2.0 * float(a_max[m]))
    here = pose[m : m + 1, :2]
    if len(obstacle_pairs(here, radii[m : m + 1], obstacles, reach).robot):
        return True
    others = np.delete(np.arange(len(pose)), m)
    gaps = np.linalg.norm(pose[others, :2] - here, axis=1) - radii[m] - radii[others]
    return bool(np.any(gaps < reach))


def net_repulsion(m: int, pose: FloatArray, goals: FloatArray, radii: FloatArray,
                  obstacles: Obstacles, gains: Gains) -> complex:
    """The master's net repulsion (complex): it points to free space."""
    no_pull = replace(gains, k_att=0.0)
    return complex(field_force(pose[:, :2], goals[m : m + 1], radii, obstacles, no_pull,
                               rows=np.array([m]))[0])
