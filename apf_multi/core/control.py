"""From a field force to a unicycle command, and the limits a base puts on it.

The paper lets the field set "linear speed and angular velocity": the robot turns toward
the force and drives forward at a speed that grows with the force's magnitude and shrinks
with the heading error. A base then limits speeds and accelerations, the way a real
robot's velocity smoother or motor controller does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apf_multi.core.types import FloatArray

FORCE_DEADBAND = 1e-9
"""Below this force magnitude the heading is undefined and the robot does not turn."""


@dataclass(frozen=True)
class ControlGains:
    """``v = min(v_max, k_v |F|) max(cos e, 0)``, ``w = clip(k_w e)`` with heading error ``e``."""

    k_v: float = 0.5
    k_w: float = 2.0
    goal_tolerance: float = 0.5


@dataclass(frozen=True)
class Limits:
    """Per-robot speed and acceleration limits, arrays of shape (N,)."""

    v_max: FloatArray
    w_max: FloatArray
    a_max: FloatArray
    alpha_max: FloatArray


_TWO_PI = 2.0 * np.pi
WRAP_BY_PARTS = 64
"""From this many angles up, :func:`wrap_angle` takes the floating modulo by parts: it is
slow, and within two turns of the range it is one exact step (``fmod`` of a number smaller
than the divisor is the number; Sterbenz: ``x - 2 pi`` is exact for ``x`` in ``[2 pi,
4 pi)``), so the result is the same to the bit."""


def wrap_angle(angle: FloatArray) -> FloatArray:
    """Wrap to [-pi, pi)."""
    shifted = angle + np.pi
    if np.size(shifted) < WRAP_BY_PARTS:
        small: FloatArray = shifted % _TWO_PI - np.pi
        return small
    low, high = shifted < 0.0, shifted >= _TWO_PI
    wrapped = np.where(low, shifted + _TWO_PI, np.where(high, shifted - _TWO_PI, shifted))
    far = (shifted < -_TWO_PI) | (shifted >= 2.0 * _TWO_PI)
    if far.any():
        wrapped[far] = shifted[far] % _TWO_PI
    out: FloatArray = wrapped - np.pi
    return out


def force_to_command(
    force: np.ndarray, theta: FloatArray, gains: ControlGains, limits: Limits
) -> tuple[FloatArray, FloatArray]:
    """Unicycle command (v, w) for every robot from its force; never reverses (v >= 0).

    ``force`` is complex (``Fx + i Fy``, as :func:`~apf_multi.core.fields.field_force`
    returns it) or an ``(N, 2)`` array.
    """
    if not np.iscomplexobj(force):
        force = force[:, 0] + 1j * force[:, 1]
    magnitude = np.abs(force)
    error = wrap_angle(np.angle(force) - theta)
    v = np.minimum(limits.v_max, gains.k_v * magnitude) * np.maximum(np.cos(error), 0.0)
    w = np.minimum(np.maximum(gains.k_w * error, -limits.w_max), limits.w_max)
    moving = magnitude > FORCE_DEADBAND
    return v * moving, w * moving


def limit_command(
    v_cmd: FloatArray,
    w_cmd: FloatArray,
    v_prev: FloatArray,
    w_prev: FloatArray,
    limits: Limits,
    dt: float | FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Velocities a base reaches in one step: speed limits, then acceleration limits
    (``dt`` a ``(B, 1)`` array for a batch of runs with their own steps)."""
    v_target = np.minimum(np.maximum(v_cmd, -limits.v_max), limits.v_max)
    w_target = np.minimum(np.maximum(w_cmd, -limits.w_max), limits.w_max)
    dv = limits.a_max * dt
    dw = limits.alpha_max * dt
    v = np.minimum(np.maximum(v_target, v_prev - dv), v_prev + dv)
    w = np.minimum(np.maximum(w_target, w_prev - dw), w_prev + dw)
    return v, w
