"""Artificial potential fields of the paper (eq. 1-7), with exact gradients.

Attractive: ``U = 1/2 k rho^2`` with ``rho = |X - X_g|``, so ``F = -k (X - X_g)``.

Repulsive, for clearance ``rho <= rho0``: ``U = 1/2 eta (1/rho - 1/rho0)^2``. Its gradient is
``dU/dX = -eta (1/rho - 1/rho0) (1/rho^2) grad(rho)``, hence
``F = -grad U = eta (1/rho - 1/rho0) / rho^2 * grad(rho)``, pointing away from the obstacle
(the paper's eq. 7 drops the gradient of rho and writes rho for rho0). ``rho`` is the
clearance from the robot's disc to the obstacle's surface; other robots are obstacles with
their own gain and influence distance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.geometry import (
    DENSE_ROBOT_LIMIT,
    Obstacles,
    ObstacleStack,
    as_complex,
    indices,
    obstacle_pairs,
    robot_pairs,
    share_dense,
    surface_distance,
)
from apf_multi.core.types import ComplexArray, FloatArray, IntArray

RHO_FLOOR = 1e-3
"""Clearances are floored here so that a contact gives a large finite push, not inf or NaN."""


@dataclass(frozen=True)
class Gains:
    """Field gains: attraction ``k``; obstacle and robot repulsion ``eta`` within ``rho0``."""

    k_att: float = 1.0
    eta_obstacle: float = 100.0
    rho0_obstacle: float = 5.0
    eta_robot: float = 100.0
    rho0_robot: float = 5.0
    vortex: float = 0.0  # tangential share of every repulsion (the ``vortex`` strategy)


def stack_gains(runs: Sequence[Gains]) -> Gains:
    """The gains of several runs for one dense pass over all of them (a batch, with an
    :class:`~apf_multi.core.geometry.ObstacleStack`): ``k_att`` a ``(B, 1)`` array (against
    ``(B, N)`` forces), the repulsion gains and influence distances ``(B, 1, 1)`` arrays
    (against ``(B, N, O)`` and ``(B, N, N)`` pairs), so each run's numbers are those of its
    own scalars. ``vortex`` (a switch of the pass) must be equal in every run."""
    vortex = runs[0].vortex
    if any(g.vortex != vortex for g in runs):
        raise ValueError("the runs of one field pass need equal vortex shares")
    return Gains(gain_column(runs, "k_att", 1), gain_column(runs, "eta_obstacle", 1, 1),
                 gain_column(runs, "rho0_obstacle", 1, 1), gain_column(runs, "eta_robot", 1, 1),
                 gain_column(runs, "rho0_robot", 1, 1), vortex)


def gain_column(runs: Sequence[Gains], name: str, *shape: int) -> float:
    """The gain ``name`` of several runs as a ``(B, *shape)`` array (typed as the float
    it stands for in each run's arithmetic)."""
    values = np.array([getattr(g, name) for g in runs], dtype=float)
    return cast(float, values.reshape(len(runs), *shape))


def attractive_potential(positions: FloatArray, goals: FloatArray, k_att: float) -> FloatArray:
    diff = positions - goals
    return 0.5 * k_att * (diff[..., 0] ** 2 + diff[..., 1] ** 2)


def repulsive_magnitude(rho: FloatArray, eta: float, rho0: float) -> FloatArray:
    """``eta (1/rho - 1/rho0) / rho^2`` inside the influence distance, else 0."""
    inv = 1.0 / np.maximum(rho, RHO_FLOOR)
    # (1/rho - 1/rho0) is negative exactly when rho > rho0, so clamping it at 0 is the cut-off
    return (eta * np.maximum(inv - 1.0 / rho0, 0.0)) * (inv * inv)


def repulsive_potential(rho: FloatArray, eta: float, rho0: float) -> FloatArray:
    r = np.maximum(rho, RHO_FLOOR)
    return np.where(rho <= rho0, 0.5 * eta * (1.0 / r - 1.0 / rho0) ** 2, 0.0)


DENSE_ELEMENTS = 4096
"""Robot x obstacle-element counts up to this use one dense broadcast (fewer numpy calls);
larger problems first prune to the pairs within the influence distance."""


@dataclass(frozen=True)
class FieldResult:
    """Forces on the requested robots, split by source, as ``(R, 2)`` arrays."""

    total: FloatArray
    attractive: FloatArray
    repulsive: FloatArray


def _xy(z: ComplexArray) -> FloatArray:
    return np.column_stack([z.real, z.imag])


def forces(
    positions: FloatArray,
    goals: FloatArray,
    radii: FloatArray,
    obstacles: Obstacles,
    gains: Gains,
    rows: IntArray | None = None,
) -> FieldResult:
    """Forces on robots ``rows`` (default: all) from their goals, every obstacle and every
    other robot, in one vectorized pass per source. See :func:`field_force`."""
    f_att, f_rep = _field_parts(positions, goals, radii, obstacles, gains, rows)
    return FieldResult(_xy(f_att + f_rep), _xy(f_att), _xy(f_rep))


def field_force(
    positions: FloatArray,
    goals: FloatArray,
    radii: FloatArray,
    obstacles: Obstacles | ObstacleStack,
    gains: Gains,
    rows: IntArray | None = None,
) -> ComplexArray:
    """Total force on robots ``rows`` (default: all) as complex numbers ``Fx + i Fy``.

    This is the planner's hot path. ``goals`` has one row per requested robot. Every robot
    in ``positions`` repels, so a planner passes all robots it knows in a fixed order and
    asks for its own row: the sums then run in the same order as in the headless runner.
    """
    f_att, f_rep = _field_parts(positions, goals, radii, obstacles, gains, rows)
    return f_att + f_rep


def _field_parts(positions: FloatArray, goals: FloatArray, radii: FloatArray,
                 obstacles: Obstacles | ObstacleStack, gains: Gains, rows: IntArray | None
                 ) -> tuple[ComplexArray, ComplexArray]:
    """Attraction and repulsion (complex) on robots ``rows``."""
    z = as_complex(positions)
    own = z if rows is None else z[..., rows]
    own_radii = radii if rows is None else radii[..., rows]
    f_att = -gains.k_att * (own - as_complex(goals))
    return f_att, _repulsion(z, own, radii, own_radii, obstacles, gains, rows)


def _repulsion(z: ComplexArray, own: ComplexArray, radii: FloatArray, own_radii: FloatArray,
               obstacles: Obstacles | ObstacleStack, gains: Gains, rows: IntArray | None
               ) -> ComplexArray:
    push = _obstacle_push(own, own_radii, obstacles, gains.eta_obstacle, gains.rho0_obstacle)
    if z.shape[-1] > 1:
        push = push + robot_push(z, radii, gains.eta_robot, gains.rho0_robot, rows)
    if gains.vortex:
        push = push * (1.0 + 1j * gains.vortex)  # rotate: a tangential (vortex) component
    return push


def _obstacle_push(
    z: ComplexArray, radii: FloatArray, obstacles: Obstacles | ObstacleStack, eta: float,
    rho0: float
) -> ComplexArray:
    """Sum of obstacle repulsions on each robot (complex, one per robot; a batch of runs
    is a leading axis of ``z`` and ``radii`` with an :class:`ObstacleStack`)."""
    return obstacle_pushes(z, radii, obstacles, ((eta, rho0),))[0]


def obstacle_pushes(z: ComplexArray, radii: FloatArray, obstacles: Obstacles | ObstacleStack,
                    terms: Sequence[tuple[float, float]]) -> list[ComplexArray]:
    """The obstacles' repulsion on each robot (the field's obstacle term) under each
    ``(eta, rho0)`` of ``terms``: one surface-distance pass for all of them when the pass
    is dense (a strategy that weighs the walls at two reaches pays for one)."""
    n = z.shape[-1]
    if obstacles.count == 0 or n == 0:
        return [np.zeros(z.shape, dtype=complex) for _ in terms]
    if isinstance(obstacles, Obstacles) and n * obstacles.elements > DENSE_ELEMENTS:
        pushes = []
        for eta, rho0 in terms:
            op = obstacle_pairs(_xy(z), radii, obstacles, rho0, share=True)
            mag = repulsive_magnitude(op.clearance, eta, rho0)
            pushes.append(np.bincount(op.robot, weights=mag * op.normal[:, 0], minlength=n)
                          + 1j * np.bincount(op.robot, weights=mag * op.normal[:, 1],
                                             minlength=n))
        return pushes
    # measured on copies taken first, and kept for the governor, which measures them next
    points, own_radii = z.copy(), radii.copy()
    surface, normal = surface_distance(points[..., None, None], *obstacles.broadcast)
    clearance = surface - own_radii[..., None]
    share_dense(points, own_radii, obstacles, clearance, normal)
    return pushes_of(clearance, normal, terms)


def pushes_of(clearance: FloatArray, normal: ComplexArray,
              terms: Sequence[tuple[float, float]]) -> list[ComplexArray]:
    """The dense pass's obstacle push from every (robot, obstacle) ``clearance`` and its
    unit ``normal`` (``(..., O)``), under each ``(eta, rho0)`` of ``terms``."""
    return [(repulsive_magnitude(clearance, eta, rho0) * normal).sum(axis=-1)
            for eta, rho0 in terms]


def robot_push(
    z: ComplexArray, radii: FloatArray, eta: float, rho0: float, rows: IntArray | None = None
) -> ComplexArray:
    """Sum of the repulsions of all other robots on robots ``rows`` (complex; a batch of
    runs is a leading axis): the field's robot term."""
    n = z.shape[-1]
    if n <= DENSE_ROBOT_LIMIT:
        if rows is None:
            own, own_radii, index = z, radii, indices(n)
        else:
            index = np.asarray(rows)
            own, own_radii = z[..., index], radii[..., index]
        delta = own[..., :, None] - z[..., None, :]
        dist = np.abs(delta)
        mag = repulsive_magnitude(dist - own_radii[..., :, None] - radii[..., None, :], eta,
                                  rho0)
        mag[..., indices(len(index)), index] = 0.0
        push: ComplexArray = (mag / np.maximum(dist, 1e-12) * delta).sum(axis=-1)
        return push
    if z.ndim > 1:
        raise ValueError(f"a batch of runs has at most {DENSE_ROBOT_LIMIT} robots each")
    rp = robot_pairs(_xy(z), radii, rho0, share=True)
    mag = repulsive_magnitude(rp.gap, eta, rho0)  # on i, away from j
    fx, fy = mag * rp.normal[:, 0], mag * rp.normal[:, 1]
    out: ComplexArray = (
        np.bincount(rp.i, weights=fx, minlength=n) - np.bincount(rp.j, weights=fx, minlength=n)
        + 1j * (np.bincount(rp.i, weights=fy, minlength=n)
                - np.bincount(rp.j, weights=fy, minlength=n)))
    return out if rows is None else out[rows]


def potential(
    positions: FloatArray,
    goals: FloatArray,
    radii: FloatArray,
    obstacles: Obstacles,
    gains: Gains,
) -> FloatArray:
    """Each robot's own potential: attraction, obstacles and every robot pair it is in.

    Its negative gradient w.r.t. the robot's own position is the force of :func:`forces`:
    a pair term counts fully for both robots of the pair.
    """
    n = len(positions)
    u = attractive_potential(positions, goals, gains.k_att)
    u = u + _obstacle_potential(positions, radii, obstacles, gains)
    if n > 1:
        rp = robot_pairs(positions, radii, gains.rho0_robot)
        w = repulsive_potential(rp.gap, gains.eta_robot, gains.rho0_robot)
        u = u + np.bincount(rp.i, weights=w, minlength=n)
        u = u + np.bincount(rp.j, weights=w, minlength=n)
    return u


def _obstacle_potential(
    positions: FloatArray, radii: FloatArray, obstacles: Obstacles, gains: Gains
) -> FloatArray:
    """Sum of the obstacle repulsive potentials at each position."""
    if not obstacles.count:
        return np.zeros(len(positions))
    op = obstacle_pairs(positions, radii, obstacles, gains.rho0_obstacle)
    return cast(FloatArray, np.bincount(
        op.robot,
        weights=repulsive_potential(op.clearance, gains.eta_obstacle, gains.rho0_obstacle),
        minlength=len(positions),
    ))


def potential_grid(
    xs: FloatArray,
    ys: FloatArray,
    goal: FloatArray,
    radius: float,
    obstacles: Obstacles,
    gains: Gains,
    others: FloatArray | None = None,
    other_radii: FloatArray | None = None,
) -> FloatArray:
    """Potential a robot of ``radius`` heading for ``goal`` would feel at each grid point.

    Returns an array of shape ``(len(ys), len(xs))`` for contour plots. ``others`` are robot
    positions treated as fixed obstacles.
    """
    gx, gy = np.meshgrid(xs, ys)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    radii = np.full(len(points), float(radius))
    u = attractive_potential(points, np.asarray(goal, dtype=float)[None, :], gains.k_att)
    u = u + _obstacle_potential(points, radii, obstacles, gains)
    if others is not None and len(others):
        others = np.asarray(others, dtype=float).reshape(-1, 2)
        o_r = np.zeros(len(others)) if other_radii is None else np.asarray(other_radii, float)
        delta = points[:, None, :] - others[None, :, :]
        gap = np.linalg.norm(delta, axis=2) - radius - o_r[None, :]
        u = u + repulsive_potential(gap, gains.eta_robot, gains.rho0_robot).sum(axis=1)
    return u.reshape(gy.shape)
