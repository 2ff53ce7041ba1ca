"""Scenarios that cannot succeed, found before running them (the load-time warnings).

Each check returns sentences that name the robots; :func:`apf_multi.core.scenario.load_scenario`
attaches them to the scenario and emits them as :class:`ScenarioWarning`. They are
warnings, not errors: a file may describe a failure on purpose.

- **shared goals**: two robots whose discs overlap when both are at their goals;
- **a goal the field holds short**: the repulsion at a goal (obstacles, and the robots
  already parked at their goals) balances the attraction farther than ``goal_tolerance``
  from it (Koren and Borenstein's "goals non-reachable with obstacles nearby"). Walls on
  both sides of a corridor cancel, so this is the net force, not "inside some rho0";
- **a goal no robot fits at / cannot get to**: no path from the robot's start to its goal
  for a disc of its radius (flood fill of a grid of the free space; the grid is read
  generously, so a warning here is certain, while a passage a few centimetres too narrow
  may go unnoticed).
"""

from __future__ import annotations

import numpy as np

from apf_multi.core.fields import Gains, repulsive_magnitude
from apf_multi.core.geometry import FloatArray, Obstacles, obstacle_pairs


class ScenarioWarning(UserWarning):
    """A scenario that loads but cannot succeed as written."""


GRID_CELLS = 200
"""Cells along the longer side of the reachability grid (at most; finer for small worlds)."""


def shared_goals(names: list[str], goals: FloatArray, radii: FloatArray) -> list[str]:
    """Pairs of robots whose discs overlap when both stand at their goals."""
    out = []
    gap = (np.linalg.norm(goals[:, None, :] - goals[None, :, :], axis=2)
           - radii[:, None] - radii[None, :])
    for i, j in zip(*np.nonzero(np.triu(gap < 0, k=1)), strict=True):
        d = float(np.linalg.norm(goals[i] - goals[j]))
        out.append(f"robots {names[i]!r} and {names[j]!r} have goals {d:.3g} m apart, less "
                   f"than their radii ({radii[i] + radii[j]:.3g} m): they cannot both arrive")
    return out


def _push(points: FloatArray, radius: float, obstacles: Obstacles, others: FloatArray,
          other_radii: FloatArray, gains: Gains) -> np.ndarray:
    """Repulsion (complex) on a disc of ``radius`` at each point from the obstacles and from
    robots parked at ``others``."""
    z = np.zeros(len(points), dtype=complex)
    if obstacles.count:
        op = obstacle_pairs(points, np.full(len(points), radius), obstacles,
                            gains.rho0_obstacle)
        mag = repulsive_magnitude(op.clearance, gains.eta_obstacle, gains.rho0_obstacle)
        z += (np.bincount(op.robot, mag * op.normal[:, 0], len(points))
              + 1j * np.bincount(op.robot, mag * op.normal[:, 1], len(points)))
    if len(others):
        delta = points[:, None, :] - others[None, :, :]
        dist = np.linalg.norm(delta, axis=2)
        mag = repulsive_magnitude(dist - radius - other_radii[None, :], gains.eta_robot,
                                  gains.rho0_robot) / np.maximum(dist, 1e-12)
        z += (mag * delta[:, :, 0]).sum(axis=1) + 1j * (mag * delta[:, :, 1]).sum(axis=1)
    return z


def held_short(names: list[str], goals: FloatArray, radii: FloatArray, obstacles: Obstacles,
               gains: Gains, tolerance: float) -> list[str]:
    """Robots whose field balances farther than ``tolerance`` from their goal, with every
    other robot parked at its own goal (the worst case: the last robot to arrive)."""
    out = []
    for i, name in enumerate(names):
        others = np.delete(np.arange(len(names)), i)
        here = _push(goals[i : i + 1], radii[i], obstacles, goals[others], radii[others], gains)
        if abs(here[0]) <= 1e-12:
            continue
        u = here[0] / abs(here[0])
        # the equilibrium on the line the push points along: k delta = push(goal + delta u)
        reach = max(gains.rho0_obstacle, gains.rho0_robot) + radii[i]
        delta = np.linspace(0.0, reach, 400)
        points = goals[i] + delta[:, None] * np.array([u.real, u.imag])
        along = (_push(points, radii[i], obstacles, goals[others], radii[others], gains)
                 * np.conj(u)).real
        balance = np.flatnonzero(gains.k_att * delta >= along)
        short = float(delta[balance[0]]) if len(balance) else reach
        if short > tolerance:
            cause = _cause(goals[i], radii[i], obstacles, goals[others], radii[others],
                           [names[k] for k in others], gains)
            out.append(f"the field holds {name!r} about {short:.2g} m short of its goal "
                       f"(goal_tolerance {tolerance:.3g} m): {cause}")
    return out


def _cause(goal: FloatArray, radius: float, obstacles: Obstacles, others: FloatArray,
           other_radii: FloatArray, other_names: list[str], gains: Gains) -> str:
    """The nearest few obstacles and parked robots inside their influence, nearest first."""
    parts: list[tuple[float, str]] = []
    if obstacles.count:
        op = obstacle_pairs(goal[None, :], np.array([radius]), obstacles, gains.rho0_obstacle)
        parts += [(float(c), f"obstacle {int(o)} is {c:.2g} m from it (rho0_obstacle "
                             f"{gains.rho0_obstacle:.3g} m)")
                  for o, c in zip(op.obstacle, op.clearance, strict=True)]
    if len(others):
        gap = np.linalg.norm(others - goal, axis=1) - radius - other_radii
        parts += [(float(g), f"{n!r}'s goal leaves a {g:.2g} m gap (rho0_robot "
                             f"{gains.rho0_robot:.3g} m)")
                  for g, n in zip(gap, other_names, strict=True) if g < gains.rho0_robot]
    return "; ".join(text for _, text in sorted(parts)[:3]) or "the repulsions do not cancel"


def unreachable(names: list[str], starts: FloatArray, goals: FloatArray, radii: FloatArray,
                obstacles: Obstacles, cells: int = GRID_CELLS) -> list[str]:
    """Robots with no path from start to goal for a disc of their radius."""
    if not obstacles.count:
        return []
    out = []
    for radius in np.unique(radii):
        rows = np.flatnonzero(radii == radius)
        labels, origin, h = _free_components(starts, goals, float(radius), obstacles, cells)
        for i in rows:
            a = _cell(starts[i], origin, h, labels.shape)
            b = _cell(goals[i], origin, h, labels.shape)
            if labels[a] < 0 or labels[b] < 0 or labels[a] != labels[b]:
                out.append(f"{names[i]!r} cannot get from its start to its goal: no path "
                           f"for a disc of radius {radius:.3g} m")
    return out


def _cell(p: FloatArray, origin: FloatArray, h: float, shape: tuple[int, int]
          ) -> tuple[int, int]:
    ix = int(np.clip(np.rint((p[0] - origin[0]) / h), 0, shape[1] - 1))
    iy = int(np.clip(np.rint((p[1] - origin[1]) / h), 0, shape[0] - 1))
    return iy, ix


def _free_components(starts: FloatArray, goals: FloatArray, radius: float,
                     obstacles: Obstacles, cells: int) -> tuple[np.ndarray, FloatArray, float]:
    """Connected components (4-neighbour) of the grid cells where a disc of ``radius`` -
    ``0.71 h`` fits (so every true path maps to free cells): labels, -1 where blocked."""
    corners = [starts[:, :2], goals]
    if obstacles.n_circles:
        c, r = obstacles.circle_centers, obstacles.circle_radii[:, None]
        corners += [c - r, c + r]
    if obstacles.n_polygons:
        corners.append(obstacles.polygon_vertices.reshape(-1, 2))
    pts = np.vstack(corners)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = float((hi - lo).max()) + 4.0 * radius
    h = max(extent / cells, radius / 4.0)
    lo = lo - 2.0 * radius - h
    hi = hi + 2.0 * radius + h
    nx, ny = int(np.ceil((hi[0] - lo[0]) / h)) + 1, int(np.ceil((hi[1] - lo[1]) / h)) + 1
    gx, gy = np.meshgrid(lo[0] + h * np.arange(nx), lo[1] + h * np.arange(ny))
    points = np.column_stack([gx.ravel(), gy.ravel()])
    slack = radius - 0.71 * h
    free = np.ones(len(points), dtype=bool)
    if slack > 0:
        op = obstacle_pairs(points, np.full(len(points), slack), obstacles, 0.0)
        free[op.robot[op.clearance < 0]] = False
    free = free.reshape(ny, nx)
    big = nx * ny
    labels = np.where(free, np.arange(big).reshape(ny, nx), big)
    while True:  # propagate the smallest label through each free component
        new = labels.copy()
        new[1:] = np.minimum(new[1:], labels[:-1])
        new[:-1] = np.minimum(new[:-1], labels[1:])
        new[:, 1:] = np.minimum(new[:, 1:], labels[:, :-1])
        new[:, :-1] = np.minimum(new[:, :-1], labels[:, 1:])
        new = np.where(free, new, big)
        if np.array_equal(new, labels):
            break
        labels = new
    return np.where(free, labels, -1), lo, h
