"""Unicycle integration for every robot at once (contacts are counted in metrics.py)."""

from __future__ import annotations

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.types import FloatArray


def integrate_unicycle(pose: FloatArray, v: FloatArray, w: FloatArray,
                       dt: float | FloatArray) -> FloatArray:
    """Advance poses ``(..., N, 3) = (x, y, theta)`` by one step (midpoint heading; ``dt``
    a ``(B, 1)`` array for a batch of runs with their own steps)."""
    theta = pose[..., 2]
    mid = theta + 0.5 * w * dt
    out = np.empty_like(pose)
    out[..., 0] = pose[..., 0] + v * np.cos(mid) * dt
    out[..., 1] = pose[..., 1] + v * np.sin(mid) * dt
    out[..., 2] = wrap_angle(theta + w * dt)
    return out

