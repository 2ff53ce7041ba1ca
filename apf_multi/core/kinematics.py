"""Unicycle integration and contact detection for every robot at once."""

from __future__ import annotations

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.geometry import FloatArray, Obstacles, obstacle_pairs, robot_pairs


def integrate_unicycle(pose: FloatArray, v: FloatArray, w: FloatArray, dt: float) -> FloatArray:
    """Advance poses ``(N, 3) = (x, y, theta)`` by one step (midpoint heading)."""
    mid = pose[:, 2] + 0.5 * w * dt
    out = np.empty_like(pose)
    out[:, 0] = pose[:, 0] + v * np.cos(mid) * dt
    out[:, 1] = pose[:, 1] + v * np.sin(mid) * dt
    out[:, 2] = wrap_angle(pose[:, 2] + w * dt)
    return out


def contacts(
    positions: FloatArray, radii: FloatArray, obstacles: Obstacles
) -> tuple[set[tuple[int, int]], set[tuple[int, int]]]:
    """Pairs in contact now: robot-robot ``(i, j)`` and robot-obstacle ``(i, o)``."""
    rp = robot_pairs(positions, radii, 0.0)
    op = obstacle_pairs(positions, radii, obstacles, 0.0)
    robots = {(int(a), int(b)) for a, b in zip(rp.i, rp.j, strict=True)}
    walls = {(int(a), int(b)) for a, b in zip(op.robot, op.obstacle, strict=True)}
    return robots, walls
