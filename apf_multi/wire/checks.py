"""The checks every incoming value gets before it can reach a robot.

A decoder either returns plain floats / arrays or raises :class:`BadMessage` naming what is
wrong: NaN, infinity, a value beyond :data:`MAX_COORDINATE` / :data:`MAX_SPEED`, a wrong
frame, bytes that are not plain CDR.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

MAX_COORDINATE = 1e6
"""Positions (m) beyond this magnitude are treated as corrupt input."""
MAX_SPEED = 1e3
"""Linear / angular speeds (m/s, rad/s) beyond this magnitude are treated as corrupt input."""
MAX_QUATERNION = 2.0
"""Quaternion components beyond this magnitude are corrupt (unit quaternions have |q_i| <= 1)."""


class BadMessage(ValueError):
    """An incoming message that must not be used; ``str(exc)`` says why."""


def check_finite(values: Sequence[float] | ArrayLike, what: str, limit: float) -> None:
    """Raise :class:`BadMessage` unless every value is finite and within ``limit``."""
    # a few message fields: no numpy overhead (the comparison is False for NaN)
    if isinstance(values, tuple) and all(-limit <= v <= limit for v in values):
        return
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise BadMessage(f"{what}: not finite ({arr.ravel().tolist()[:8]})")
    if np.any(np.abs(arr) > limit):
        raise BadMessage(f"{what}: beyond {limit:g} ({arr.ravel().tolist()[:8]})")


def check_frame(frame_id: str, expected: str, what: str) -> None:
    if frame_id != expected:
        raise BadMessage(f"{what}: frame {frame_id!r}, expected {expected!r}")


def check_quaternion(q: tuple[float, float, float, float], what: str) -> None:
    check_finite(q, what, MAX_QUATERNION)
    if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] < 1e-12:
        raise BadMessage(f"{what}: zero quaternion")
