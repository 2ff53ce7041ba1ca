"""Planar heading <-> quaternion, the way odometry messages carry a heading.

The headless runner passes every heading through this round trip before planning, so it
sees the heading a ROS planner decodes from ``nav_msgs/Odometry``. The functions take
scalars or numpy arrays.
"""

from __future__ import annotations

import numpy as np


def yaw_to_quaternion(yaw):
    """``(x, y, z, w)`` of a rotation by ``yaw`` about z."""
    half = 0.5 * np.asarray(yaw, dtype=float)
    zero = np.zeros_like(half)
    return zero, zero, np.sin(half), np.cos(half)


def quaternion_to_yaw(x, y, z, w):
    """Heading of a quaternion (its rotation about z; roll and pitch are ignored)."""
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def observed_yaw(yaw):
    """The heading a subscriber decodes after ``yaw`` went through an Odometry message."""
    return quaternion_to_yaw(*yaw_to_quaternion(yaw))
