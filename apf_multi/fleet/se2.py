"""Planar rigid transforms (SE(2)): the pose of one frame in another, as ``(x, y, yaw)``.

A fleet puts every robot's pose in one frame (``map``). A robot's wheel odometry is a pose
in its own odometry frame (``robot2/odom``); the fleet file gives where that frame sits in
``map`` (``odom_origin``, the robot's start pose), and :func:`compose` of the two is the
robot's pose in ``map``. Velocities in the robot's base frame (odometry's twist) need no
transform: a forward speed is the same in every frame.

Every function but :func:`interpolate` (a pose track resampled at other times) takes a
single pose ``(3,)`` or many ``(N, 3)`` (numpy broadcasting: one origin with many poses, or
one origin per pose) and returns the same shape; yaws are wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from apf_multi.core.types import FloatArray


def wrap_angle(angle: npt.ArrayLike) -> FloatArray:
    """``angle`` wrapped to ``[-pi, pi)``."""
    a = np.asarray(angle, dtype=float)
    out: FloatArray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out


def compose(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """``a ∘ b``: pose ``b`` (given in frame B) in frame A, where ``a`` is B's pose in A.

    E.g. ``compose(odom_origin, odometry_pose)`` is the robot's pose in the fleet frame.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out: FloatArray = np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)
    return out


def inverse(a: npt.ArrayLike) -> FloatArray:
    """The inverse transform: frame A's pose in frame B when ``a`` is B's pose in A
    (``compose(a, inverse(a))`` is the identity)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = s * a[..., 0] - c * a[..., 1]
    out: FloatArray = np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)
    return out


def interpolate(t: FloatArray, poses: npt.ArrayLike, at: FloatArray) -> FloatArray:
    """Poses ``(T, 3)`` sampled at increasing times ``t`` ``(T,)``, linearly interpolated at
    the times ``at`` ``(K,)``: ``(K, 3)``, held beyond the ends; x and y as they are, the
    heading unwrapped first (it turns the short way between samples). The times are floats:
    give them from a base near them (ns since a first sample; float64 rounds wall-clock ns,
    ~1.7e18, to 256 ns)."""
    p = np.asarray(poses, dtype=float)
    theta = np.unwrap(p[:, 2])
    out: FloatArray = np.stack([np.interp(at, t, p[:, 0]), np.interp(at, t, p[:, 1]),
                                wrap_angle(np.interp(at, t, theta))], axis=-1)
    return out


def relative(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Pose ``b`` seen from pose ``a`` (both in one frame): ``inverse(a) ∘ b``."""
    return compose(inverse(a), b)
