"""Planar heading <-> quaternion, the way odometry messages carry a heading.

The headless runner passes every heading through this round trip before planning, so it
sees the heading a ROS planner decodes from ``nav_msgs/Odometry``. The functions take
scalars or numpy arrays.
"""

from __future__ import annotations

from typing import TypeAlias, cast

import numpy as np
import numpy.typing as npt

from apf_multi.core.types import FloatArray

Quaternion: TypeAlias = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def yaw_to_quaternion(yaw: npt.ArrayLike) -> Quaternion:
    """``(x, y, z, w)`` of a rotation by ``yaw`` about z."""
    half = 0.5 * np.asarray(yaw, dtype=float)
    zero = np.zeros_like(half)
    return zero, zero, np.sin(half), np.cos(half)


def quaternion_to_yaw(x: npt.ArrayLike, y: npt.ArrayLike, z: npt.ArrayLike,
                      w: npt.ArrayLike) -> FloatArray:
    """Heading of a quaternion (its rotation about z; roll and pitch are ignored)."""
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))  # type: ignore[operator]
    return cast(FloatArray, yaw)


def observed_yaw(yaw: npt.ArrayLike) -> FloatArray:
    """The heading a subscriber decodes after ``yaw`` went through an Odometry message:
    :func:`quaternion_to_yaw` of :func:`yaw_to_quaternion`, with its terms in ``x = y = 0``
    folded (``x * y`` is ``+0.0``, ``y * y + z * z`` is ``z * z``), so the same bits in
    fewer array operations (the headless runner's every step)."""
    half = 0.5 * np.asarray(yaw, dtype=float)
    z, w = np.sin(half), np.cos(half)
    out: FloatArray = np.arctan2(2.0 * (w * z + 0.0), 1.0 - 2.0 * (z * z))
    return out
