"""Simulated range scans and scan-to-obstacle selection, vectorised (pure numpy, no ROS).

Two halves:

* :func:`cast_rays` / :func:`simulate_scans`: the range along every beam of every robot to
  the nearest obstacle surface (circles, convex-polygon edges) or other robot disc, all
  beams at once (arrays ``(robots, beams, targets)``), as Stage's ranger does. No return
  within ``range_max`` is ``+inf`` (REP 117). A sensor inside an obstacle reads 0.
* :func:`scan_obstacle_points`: the returns of one scan a planner keeps as obstacles.
  ``minima`` (default): a return is kept when no other return within ``merge_distance``
  (m) of its hit point is nearer the sensor. Along a surface the range falls toward the
  surface's nearest point, so a convex obstacle (a wall, a box, a robot) keeps about one
  return: its nearest visible point, which is the point the core's obstacle field uses
  (one repulsion per obstacle), so a wall does not push N times harder because it covers
  N beams. A U-shaped trap keeps one return per arm and its bottom, as the core's three
  boxes would. Returns behind an occluder's shadow are a separate patch (a wall partly
  hidden by a robot counts once per visible piece). ``sectors``: the nearest return in
  each of ``sectors`` equal angular sectors (simpler, but a wall spanning k sectors within
  the influence distance pushes ~k times). Both cap the result at ``max_points`` (nearest
  kept) so the field stays a few dozen circles.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from apf_multi.core.geometry import Obstacles
from apf_multi.core.types import BoolArray, FloatArray, IntArray

_EPS = 1e-12
MAX_PAIRWISE = 1024
"""``minima`` compares returns pairwise; scans with more valid beams are first reduced to
the nearest return in each of this many angular sectors."""


def beam_angles(n_beams: int, angle_min: float = -math.pi,
                fov: float = 2.0 * math.pi) -> tuple[FloatArray, float]:
    """``(angles (B,), increment)``: ``n_beams`` beams from ``angle_min`` over ``fov``.

    A full circle has no duplicate beam at +pi (increment = fov / B); a smaller fov ends
    on ``angle_min + fov`` (increment = fov / (B - 1))."""
    if n_beams < 1:
        raise ValueError(f"n_beams must be >= 1, got {n_beams}")
    full = abs(fov - 2.0 * math.pi) < 1e-9
    inc = fov / n_beams if full or n_beams == 1 else fov / (n_beams - 1)
    angles = cast(FloatArray, angle_min + inc * np.arange(n_beams))
    return angles, inc


def _edges(obstacles: Obstacles) -> tuple[FloatArray, FloatArray]:
    """Real polygon edges as ``(start (E, 2), vector (E, 2))`` (padding dropped)."""
    poly = obstacles.polygon_vertices
    if obstacles.n_polygons == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    k = poly.shape[1]
    vector = np.roll(poly, -1, axis=1) - poly
    real = np.arange(k)[None, :] < obstacles.polygon_sizes[:, None]
    real &= (vector[..., 0] ** 2 + vector[..., 1] ** 2) > _EPS
    return poly[real], vector[real]


def _inside_polygon(origins: FloatArray, obstacles: Obstacles) -> BoolArray:
    """``(R,)`` True where an origin lies inside (or on) a convex polygon."""
    if obstacles.n_polygons == 0:
        return np.zeros(len(origins), dtype=bool)
    poly = obstacles.polygon_vertices
    k = poly.shape[1]
    vector = np.roll(poly, -1, axis=1) - poly
    rel = origins[:, None, None, :] - poly[None]  # (R, P, K, 2)
    cross = vector[None, ..., 0] * rel[..., 1] - vector[None, ..., 1] * rel[..., 0]
    real = (np.arange(k)[None, :] < obstacles.polygon_sizes[:, None]) & (
        (vector[..., 0] ** 2 + vector[..., 1] ** 2) > _EPS)
    cross = np.where(real[None], cross, np.inf)
    inside: BoolArray = (cross.min(axis=2) >= 0.0).any(axis=1)
    return inside


def cast_rays(origins: FloatArray, angles: FloatArray, obstacles: Obstacles,
              discs: FloatArray | None = None, disc_radii: FloatArray | None = None,
              ignore: np.ndarray | None = None, range_max: float = math.inf) -> FloatArray:
    """Range along each ray to the nearest surface, ``(R, B)``; ``+inf`` for no hit.

    ``origins`` (R, 2); ``angles`` (R, B) world angles (or (B,) shared); obstacle circles,
    polygon edges and extra ``discs`` (D, 2) of ``disc_radii`` (D,) are the targets;
    ``ignore`` (R, D) masks discs per origin (a robot does not see its own body). An origin
    inside a target reads 0 on every beam. Hits beyond ``range_max`` become ``+inf``.
    """
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    r_n = len(origins)
    angles = np.broadcast_to(np.asarray(angles, dtype=float), (r_n, np.shape(angles)[-1]))
    dx, dy = np.cos(angles), np.sin(angles)  # (R, B)
    best = np.full(angles.shape, np.inf)

    centers = obstacles.circle_centers
    radii = obstacles.circle_radii
    skip = np.zeros((r_n, len(radii)), dtype=bool)
    if discs is not None and len(discs):
        centers = np.concatenate([centers, np.asarray(discs, dtype=float).reshape(-1, 2)])
        radii = np.concatenate([radii, np.asarray(disc_radii, dtype=float)])
        extra = (np.zeros((r_n, len(discs)), dtype=bool) if ignore is None
                 else np.asarray(ignore, dtype=bool))
        skip = np.concatenate([skip, extra], axis=1)
    if len(radii):
        # |o + t d - c|^2 = r^2  ->  t^2 + 2 b t + c0 = 0, b = d.(o - c), c0 = |o - c|^2 - r^2
        oc = origins[:, None, :] - centers[None, :, :]  # (R, C, 2)
        c0 = oc[..., 0] ** 2 + oc[..., 1] ** 2 - radii[None, :] ** 2  # (R, C)
        b = dx[:, :, None] * oc[:, None, :, 0] + dy[:, :, None] * oc[:, None, :, 1]
        disc = b * b - c0[:, None, :]
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0.0) & (t >= 0.0)
        t = np.where(hit, t, np.inf)
        t = np.where(c0[:, None, :] <= 0.0, 0.0, t)  # origin inside the circle
        t = np.where(skip[:, None, :], np.inf, t)
        best = np.minimum(best, t.min(axis=2))

    start, vector = _edges(obstacles)
    if len(start):
        # o + t d = a + s e:  t = (ao x e) / (d x e),  s = (ao x d) / (d x e)
        ao = start[None, :, :] - origins[:, None, :]  # (R, E, 2)
        ex, ey = vector[:, 0], vector[:, 1]
        denom = dx[:, :, None] * ey[None, None, :] - dy[:, :, None] * ex[None, None, :]
        ok = np.abs(denom) > _EPS
        inv = np.where(ok, 1.0 / np.where(ok, denom, 1.0), 0.0)
        t = (ao[..., 0] * ey - ao[..., 1] * ex)[:, None, :] * inv
        s = (ao[:, None, :, 0] * dy[:, :, None] - ao[:, None, :, 1] * dx[:, :, None]) * inv
        hit = ok & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=2))
        best[_inside_polygon(origins, obstacles)] = 0.0
    best[best > range_max] = np.inf
    return best


def simulate_scans(pose: FloatArray, radii: FloatArray, obstacles: Obstacles,
                   angles: FloatArray, range_max: float = math.inf) -> FloatArray:
    """``(N, B)`` scans of every robot at ``pose`` (N, 3): beams at ``angles`` (B,) relative
    to each heading, from the robot centre; every other robot's disc is a target.

    Evenly spaced full-circle beams (what :func:`beam_angles` gives) take the sparse path:
    each (robot, target) pair only evaluates the beams inside the angular interval the
    target subtends, so the work is O(N x targets + hits) instead of O(N x B x targets)
    (50 robots x 360 beams among case 2's walls: about 3 ms). Other beam sets use
    :func:`cast_rays`."""
    pose = np.asarray(pose, dtype=float).reshape(-1, 3)
    angles = np.asarray(angles, dtype=float)
    radii = np.asarray(radii, dtype=float)
    n, b = len(pose), len(angles)
    inc = float(angles[1] - angles[0]) if b > 1 else 0.0
    uniform = (b > 1 and inc > 0 and abs(inc * b - 2.0 * math.pi) < 1e-9
               and np.allclose(np.diff(angles), inc, rtol=0, atol=1e-12))
    if not uniform:
        world = pose[:, 2:3] + angles[None, :]
        return cast_rays(pose[:, :2], world, obstacles, pose[:, :2], radii,
                         ignore=np.eye(n, dtype=bool), range_max=range_max)
    best = np.full((n, b), np.inf)
    origin = pose[:, :2]
    first = pose[:, 2] + angles[0]  # world angle of beam 0 per robot
    centers = np.concatenate([obstacles.circle_centers, origin])
    c_radii = np.concatenate([obstacles.circle_radii, radii])
    skip = np.concatenate([np.zeros((n, obstacles.n_circles), dtype=bool),
                           np.eye(n, dtype=bool)], axis=1)
    _sparse_circles(best, origin, first, inc, angles, pose[:, 2], centers, c_radii, skip,
                    range_max)
    start, vector = _edges(obstacles)
    if len(start):
        _sparse_edges(best, origin, first, inc, angles, pose[:, 2], start, vector, range_max)
        best[_inside_polygon(origin, obstacles)] = 0.0
    best[best > range_max] = np.inf
    return best


def _beam_runs(lo: IntArray, count: IntArray, b: int) -> tuple[IntArray, IntArray]:
    """``(pair, beam)`` for ``count`` consecutive beams from ``lo`` per pair (mod ``b``)."""
    count = np.maximum(count, 0)
    pair = np.repeat(np.arange(len(lo)), count)
    offset = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return pair, (np.repeat(lo, count) + offset) % b


def _sparse_circles(best: FloatArray, origin: FloatArray, first: FloatArray, inc: float,
                    angles: FloatArray, yaw: FloatArray, centers: FloatArray,
                    radii: FloatArray, skip: BoolArray, range_max: float) -> None:
    rel = centers[None, :, :] - origin[:, None, :]  # (N, C, 2)
    d = np.hypot(rel[..., 0], rel[..., 1])
    inside = (d <= radii[None, :]) & ~skip
    best[inside.any(axis=1)] = 0.0
    r_i, c_i = np.nonzero(~skip & ~inside & (d - radii[None, :] <= range_max))
    if not len(r_i):
        return
    bearing = np.arctan2(rel[r_i, c_i, 1], rel[r_i, c_i, 0]) - first[r_i]
    half = np.arcsin(np.minimum(radii[c_i] / d[r_i, c_i], 1.0))
    lo = np.floor((bearing - half) / inc).astype(np.int64)  # one beam of margin each side
    count = np.ceil((bearing + half) / inc).astype(np.int64) - lo + 1
    pair, beam = _beam_runs(lo, np.minimum(count, len(angles)), len(angles))
    r_p, c_p = r_i[pair], c_i[pair]
    phi = yaw[r_p] + angles[beam]
    oc = -rel[r_p, c_p]
    bb = np.cos(phi) * oc[:, 0] + np.sin(phi) * oc[:, 1]
    disc = bb * bb - (d[r_p, c_p] ** 2 - radii[c_p] ** 2)
    t = -bb - np.sqrt(np.maximum(disc, 0.0))
    t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
    np.minimum.at(best, (r_p, beam), t)


def _sparse_edges(best: FloatArray, origin: FloatArray, first: FloatArray, inc: float,
                  angles: FloatArray, yaw: FloatArray, start: FloatArray, vector: FloatArray,
                  range_max: float) -> None:
    a_rel = start[None, :, :] - origin[:, None, :]  # (N, E, 2)
    b_rel = a_rel + vector[None, :, :]
    # nearest point of each edge: beyond range_max -> no beam can hit it within range
    t_near = np.clip(-(a_rel[..., 0] * vector[:, 0] + a_rel[..., 1] * vector[:, 1])
                     / (vector[:, 0] ** 2 + vector[:, 1] ** 2), 0.0, 1.0)
    near = np.hypot(a_rel[..., 0] + t_near * vector[:, 0], a_rel[..., 1] + t_near * vector[:, 1])
    r_i, e_i = np.nonzero(near <= range_max)
    if not len(r_i):
        return
    phi1 = np.arctan2(a_rel[r_i, e_i, 1], a_rel[r_i, e_i, 0]) - first[r_i]
    phi2 = np.arctan2(b_rel[r_i, e_i, 1], b_rel[r_i, e_i, 0]) - first[r_i]
    span = (phi2 - phi1 + math.pi) % (2.0 * math.pi) - math.pi
    lo_angle = np.where(span >= 0.0, phi1, phi2)
    lo = np.floor(lo_angle / inc).astype(np.int64) - 1
    count = np.ceil(np.abs(span) / inc).astype(np.int64) + 3
    pair, beam = _beam_runs(lo, np.minimum(count, len(angles)), len(angles))
    r_p, e_p = r_i[pair], e_i[pair]
    phi = yaw[r_p] + angles[beam]
    dx, dy = np.cos(phi), np.sin(phi)
    ao = a_rel[r_p, e_p]
    ex, ey = vector[e_p, 0], vector[e_p, 1]
    denom = dx * ey - dy * ex
    ok = np.abs(denom) > _EPS
    inv = np.where(ok, 1.0 / np.where(ok, denom, 1.0), 0.0)
    t = (ao[:, 0] * ey - ao[:, 1] * ex) * inv
    s = (ao[:, 0] * dy - ao[:, 1] * dx) * inv
    t = np.where(ok & (t >= 0.0) & (s >= 0.0) & (s <= 1.0), t, np.inf)
    np.minimum.at(best, (r_p, beam), t)


def valid_returns(ranges: FloatArray, range_min: float, range_max: float) -> BoolArray:
    """Beams with a return: finite and within [range_min, range_max] (REP 117: +-inf and
    NaN are "no return")."""
    r = np.asarray(ranges, dtype=float)
    with np.errstate(invalid="ignore"):
        valid: BoolArray = np.isfinite(r) & (r >= range_min) & (r <= range_max) & (r > 0.0)
    return valid


def scan_obstacle_points(pose: FloatArray, angles: FloatArray, ranges: FloatArray, *,
                         range_min: float, range_max: float,
                         exclude_centers: FloatArray | None = None,
                         exclude_radii: FloatArray | None = None, mode: str = "minima",
                         merge_distance: float = 1.0, sectors: int = 90,
                         max_points: int = 64) -> FloatArray:
    """World points ``(K, 2)`` of the returns of one scan kept as obstacles (module doc).

    ``pose`` (x, y, yaw) of the sensor; ``angles`` (B,) beam angles relative to its
    heading; returns within ``exclude_radii`` of ``exclude_centers`` (known robots) are
    dropped before the selection.
    """
    angles = np.asarray(angles, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    valid = valid_returns(ranges, range_min, range_max)
    r = np.where(valid, ranges, np.inf)
    world = float(pose[2]) + angles
    pts = np.column_stack([pose[0] + np.where(valid, r, 0.0) * np.cos(world),
                           pose[1] + np.where(valid, r, 0.0) * np.sin(world)])
    if exclude_centers is not None and len(exclude_centers) and valid.any():
        c = np.asarray(exclude_centers, dtype=float).reshape(-1, 2)
        d = pts[:, None, :] - c[None, :, :]
        near = (d[..., 0] ** 2 + d[..., 1] ** 2
                <= np.asarray(exclude_radii, dtype=float)[None, :] ** 2).any(axis=1)
        valid &= ~near
        r = np.where(valid, r, np.inf)
    b = len(r)
    if not valid.any():
        return np.zeros((0, 2))
    if mode == "sectors":
        span = max(float(angles.max() - angles.min()), _EPS)
        sector = np.minimum(((angles - angles.min()) / span * sectors).astype(np.int64),
                            sectors - 1)
        order = np.lexsort((r, sector))
        first = np.ones(b, dtype=bool)
        first[1:] = sector[order][1:] != sector[order][:-1]
        keep_idx = order[first]
        keep_idx = keep_idx[valid[keep_idx]]
    elif mode == "minima":
        keep_idx = _nearest_in_neighbourhood(r, pts, valid, merge_distance)
    else:
        raise ValueError(f"mode must be 'minima' or 'sectors', got {mode!r}")
    if len(keep_idx) > max_points:
        keep_idx = keep_idx[np.argsort(r[keep_idx], kind="stable")[:max_points]]
    kept: FloatArray = pts[np.sort(keep_idx)]
    return kept


def _nearest_in_neighbourhood(r: FloatArray, pts: FloatArray, valid: BoolArray,
                              merge_distance: float) -> IntArray:
    """Indices of valid beams with no nearer valid return within ``merge_distance`` (m) of
    their hit point: one return per surface patch, the one nearest the sensor."""
    idx = np.flatnonzero(valid)
    if len(idx) > MAX_PAIRWISE:  # bound the (K, K) matrix: nearest return per sector first
        sector = idx * MAX_PAIRWISE // len(r)
        order = np.lexsort((r[idx], sector))
        first = np.ones(len(idx), dtype=bool)
        first[1:] = sector[order][1:] != sector[order][:-1]
        idx = np.sort(idx[order[first]])
    p, rr = pts[idx], r[idx]
    d = p[:, None, :] - p[None, :, :]
    near = d[..., 0] ** 2 + d[..., 1] ** 2 <= merge_distance ** 2
    # j beats i: nearer, or as near and earlier (a plateau keeps its first beam)
    order = np.arange(len(idx))
    beats = (rr[None, :] < rr[:, None]) | ((rr[None, :] == rr[:, None])
                                           & (order[None, :] < order[:, None]))
    kept: IntArray = idx[~np.any(near & beats, axis=1)]
    return kept
