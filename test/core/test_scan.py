"""Ray casting and scan-return selection of apf_multi.core.scan against analytic cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_multi.core.geometry import Obstacles, box_polygon
from apf_multi.core.scan import (
    beam_angles,
    cast_rays,
    scan_obstacle_points,
    simulate_scans,
    valid_returns,
)


def cast_rays_reference(origin, angle: float, obstacles: Obstacles, discs=(), disc_radii=(),
                        range_max: float = math.inf) -> float:
    """One ray, one target at a time (plain Python): the test oracle of :func:`cast_rays`."""
    ox, oy = float(origin[0]), float(origin[1])
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    circles = [(tuple(c), float(r)) for c, r in zip(obstacles.circle_centers,
                                                    obstacles.circle_radii, strict=True)]
    circles += [(tuple(c), float(r)) for c, r in zip(discs, disc_radii, strict=True)]
    for (cx, cy), r in circles:
        px, py = ox - cx, oy - cy
        c0 = px * px + py * py - r * r
        if c0 <= 0:
            return 0.0
        b = dx * px + dy * py
        disc = b * b - c0
        if disc >= 0:
            t = -b - math.sqrt(disc)
            if t >= 0:
                best = min(best, t)
    for poly in obstacles.polygons():
        inside = True
        for i in range(len(poly)):
            a, e = poly[i], poly[(i + 1) % len(poly)] - poly[i]
            if e[0] * (oy - a[1]) - e[1] * (ox - a[0]) < 0:
                inside = False
            den = dx * e[1] - dy * e[0]
            if abs(den) <= 1e-12:
                continue
            ax, ay = a[0] - ox, a[1] - oy
            t = (ax * e[1] - ay * e[0]) / den
            s = (ax * dy - ay * dx) / den
            if t >= 0 and 0 <= s <= 1:
                best = min(best, t)
        if inside:
            return 0.0
    return best if best <= range_max else math.inf


def test_beam_angles_full_circle_has_no_duplicate_beam() -> None:
    a, inc = beam_angles(360)
    assert inc == pytest.approx(math.radians(1.0))
    assert a[0] == pytest.approx(-math.pi) and a[-1] == pytest.approx(math.pi - inc)
    a, inc = beam_angles(5, -1.0, 2.0)
    assert a[-1] == pytest.approx(1.0) and inc == pytest.approx(0.5)


def test_circle_straight_ahead_and_off_axis() -> None:
    """A circle of radius 1 at (5, 0): 4 m ahead; a beam at angle a grazing ... hits at
    the smaller root of the quadratic; beams that miss are inf."""
    obs = Obstacles.build([((5.0, 0.0), 1.0)])
    a = np.array([0.0, math.asin(0.5 / 5.0), math.asin(1.0 / 5.0) + 1e-6, math.pi])
    r = cast_rays(np.zeros((1, 2)), a, obs)[0]
    assert r[0] == pytest.approx(4.0, abs=1e-12)
    # analytic: t = 5 cos a - sqrt(1 - 25 sin^2 a)
    expected = 5 * math.cos(a[1]) - math.sqrt(1 - 25 * math.sin(a[1]) ** 2)
    assert r[1] == pytest.approx(expected, abs=1e-12)
    assert math.isinf(r[2]) and math.isinf(r[3])


def test_box_at_an_angle() -> None:
    """An axis-aligned box x in [3, 5], |y| <= 1, beam at 30 deg from a point below: it
    hits the face y = -1 at x = 3 + ... or the face x = 3, computed by hand."""
    obs = Obstacles.build(polygons=[box_polygon((4.0, 0.0), (2.0, 2.0))])
    origin = np.array([[0.0, -3.0]])
    a = math.radians(30.0)
    # bottom face y = -1: t = 2 / sin(30) = 4 -> x = 4 cos 30 = 3.464 in [3, 5]: hit
    r = cast_rays(origin, np.array([a]), obs)[0, 0]
    assert r == pytest.approx(4.0, abs=1e-12)
    # at 45 deg: the bottom face would be hit at x = 2 (miss); face x = 3 at y = 0: t = 3 sqrt2
    r = cast_rays(origin, np.array([math.radians(45.0)]), obs)[0, 0]
    assert r == pytest.approx(3.0 * math.sqrt(2.0), abs=1e-12)
    # a rotated box: beam along its diagonal direction hits the near corner region
    rot = Obstacles.build(polygons=[box_polygon((5.0, 0.0), (2.0, 2.0), math.pi / 4)])
    r = cast_rays(np.zeros((1, 2)), np.array([0.0]), rot)[0, 0]
    assert r == pytest.approx(5.0 - math.sqrt(2.0), abs=1e-12)


def test_nothing_is_inf_and_range_max_cuts() -> None:
    obs = Obstacles.build([((5.0, 0.0), 1.0)])
    a, _ = beam_angles(8)
    assert np.all(np.isinf(cast_rays(np.zeros((1, 2)), a, Obstacles())))
    r = cast_rays(np.zeros((1, 2)), a, obs, range_max=3.9)
    assert np.all(np.isinf(r))
    r = cast_rays(np.zeros((1, 2)), a, obs, range_max=4.0)
    assert r[0, 4] == 4.0 and np.isinf(r[0, :4]).all()


def test_inside_an_obstacle_reads_zero() -> None:
    obs = Obstacles.build([((0.0, 0.0), 1.0)], [box_polygon((10.0, 0.0), (2.0, 2.0))])
    a, _ = beam_angles(16)
    r = cast_rays(np.array([[0.2, 0.0], [10.5, 0.5], [5.0, 0.0]]), a, obs)
    assert np.all(r[0] == 0.0) and np.all(r[1] == 0.0) and np.all(r[2] > 0.0)


def test_vectorised_equals_per_beam_reference() -> None:
    rng = np.random.default_rng(7)
    circles = [((float(x), float(y)), float(rr)) for x, y, rr in
               zip(rng.uniform(-8, 8, 6), rng.uniform(-8, 8, 6), rng.uniform(0.3, 1.5, 6),
                   strict=True)]
    polys = [box_polygon((float(x), float(y)), (float(w), float(h)), float(t)) for x, y, w, h, t
             in zip(rng.uniform(-8, 8, 4), rng.uniform(-8, 8, 4), rng.uniform(0.5, 3, 4),
                    rng.uniform(0.5, 3, 4), rng.uniform(0, 3, 4), strict=True)]
    polys.append(np.array([[0.0, -9.0], [2.0, -10.0], [3.0, -8.0], [1.0, -7.0], [0.0, -8.0]]))
    obs = Obstacles.build(circles, polys)
    pose = np.column_stack([rng.uniform(-9, 9, 5), rng.uniform(-9, 9, 5),
                            rng.uniform(-3, 3, 5)])
    radii = rng.uniform(0.2, 0.6, 5)
    a, _ = beam_angles(180)
    fast = simulate_scans(pose, radii, obs, a, range_max=12.0)
    for i in range(len(pose)):
        others = [k for k in range(len(pose)) if k != i]
        ref = [cast_rays_reference(pose[i, :2], pose[i, 2] + b, obs, pose[others, :2],
                                   radii[others], range_max=12.0) for b in a]
        np.testing.assert_allclose(fast[i], ref, rtol=0, atol=1e-9)
    assert np.isfinite(fast).sum() > 100  # the random world is not empty
    # the dense all-pairs cast (any beam set) agrees with the sparse per-interval one
    world = pose[:, 2:3] + a[None, :]
    dense = cast_rays(pose[:, :2], world, obs, pose[:, :2], radii,
                      ignore=np.eye(len(pose), dtype=bool), range_max=12.0)
    np.testing.assert_allclose(dense, fast, rtol=0, atol=1e-9)
    # non-uniform beams take the dense path
    uneven = np.sort(rng.uniform(-math.pi, math.pi, 50))
    got = simulate_scans(pose[:1], radii[:1], obs, uneven, range_max=12.0)[0]
    ref = [cast_rays_reference(pose[0, :2], pose[0, 2] + u, obs, range_max=12.0)
           for u in uneven]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_fleet_scans_match_the_reference() -> None:
    """40 robots among circles and boxes, 360 beams (the sparse path at scale)."""
    rng = np.random.default_rng(11)
    obs = Obstacles.build([((float(x), float(y)), 1.0) for x, y in
                           zip(rng.uniform(0, 40, 8), rng.uniform(0, 40, 8), strict=True)],
                          [box_polygon((20.0, 20.0), (10.0, 1.0), 0.4)])
    pose = np.column_stack([rng.uniform(0, 40, 40), rng.uniform(0, 40, 40),
                            rng.uniform(-3, 3, 40)])
    radii = np.full(40, 0.4)
    a, _ = beam_angles(360)
    fast = simulate_scans(pose, radii, obs, a, range_max=15.0)
    for i in (0, 7, 23, 39):
        others = [k for k in range(40) if k != i]
        ref = [cast_rays_reference(pose[i, :2], pose[i, 2] + b, obs, pose[others, :2],
                                   radii[others], range_max=15.0) for b in a]
        np.testing.assert_allclose(fast[i], ref, rtol=0, atol=1e-9)


def test_robots_see_each_other_not_themselves() -> None:
    pose = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, math.pi]])
    a = np.array([0.0])
    r = simulate_scans(pose, np.array([0.5, 1.0]), Obstacles(), a)
    assert r[0, 0] == pytest.approx(3.0) and r[1, 0] == pytest.approx(3.5)


def test_valid_returns_rep117() -> None:
    r = np.array([1.0, np.inf, -np.inf, np.nan, 0.05, 31.0, 30.0])
    np.testing.assert_array_equal(valid_returns(r, 0.1, 30.0),
                                  [True, False, False, False, False, False, True])


def test_a_wall_keeps_its_nearest_point_only() -> None:
    """A long wall y = 2 seen from the origin: 'minima' keeps one return, at its foot;
    'sectors' keeps one per sector (the overcounting it documents)."""
    wall = Obstacles.build(polygons=[box_polygon((0.0, 2.5), (40.0, 1.0))])
    a, _ = beam_angles(360)
    r = simulate_scans(np.zeros((1, 3)), np.array([0.5]), wall, a)[0]
    pts = scan_obstacle_points((0.0, 0.0, 0.0), a, r, range_min=0.0, range_max=4.0)
    assert pts.shape == (1, 2)
    np.testing.assert_allclose(pts[0], (0.0, 2.0), atol=1e-9)
    sectors = scan_obstacle_points((0.0, 0.0, 0.0), a, r, range_min=0.0, range_max=4.0,
                                   mode="sectors", sectors=90)
    assert len(sectors) > 10


def test_trap_and_exclusion_and_cap() -> None:
    """A U-trap around the sensor keeps a return per arm and the bottom; returns on a known
    robot's disc are dropped; max_points keeps the nearest."""
    arms = [box_polygon((0.0, 2.5), (6.0, 1.0)), box_polygon((0.0, -2.5), (6.0, 1.0)),
            box_polygon((3.5, 0.0), (1.0, 6.0))]
    obs = Obstacles.build(polygons=arms)
    a, _ = beam_angles(720)
    r = simulate_scans(np.zeros((1, 3)), np.array([0.5]), obs, a)[0]
    pts = scan_obstacle_points((0.0, 0.0, 0.0), a, r, range_min=0.0, range_max=10.0)
    for foot in [(0.0, 2.0), (0.0, -2.0), (3.0, 0.0)]:
        assert np.min(np.linalg.norm(pts - foot, axis=1)) < 1e-9, (foot, pts)
    # a robot of radius 0.5 at (-1.5, 0) is seen, then excluded as a known neighbour
    pose = np.array([[0.0, 0.0, 0.0], [-1.5, 0.0, 0.0]])
    r2 = simulate_scans(pose, np.array([0.5, 0.5]), obs, a)[0]
    seen = scan_obstacle_points((0.0, 0.0, 0.0), a, r2, range_min=0.0, range_max=10.0)
    assert np.min(np.linalg.norm(seen - (-1.0, 0.0), axis=1)) < 1e-9
    kept = scan_obstacle_points((0.0, 0.0, 0.0), a, r2, range_min=0.0, range_max=10.0,
                                exclude_centers=pose[1:, :2], exclude_radii=[0.75])
    assert np.all(np.linalg.norm(kept - (-1.5, 0.0), axis=1) > 0.75)
    one = scan_obstacle_points((0.0, 0.0, 0.0), a, r, range_min=0.0, range_max=10.0,
                               max_points=1)
    np.testing.assert_allclose(one, [(0.0, -2.0)], atol=1e-9)  # nearest (tie: first beam)
    assert scan_obstacle_points((0.0, 0.0, 0.0), a, np.full(720, np.inf), range_min=0.0,
                                range_max=10.0).shape == (0, 2)
