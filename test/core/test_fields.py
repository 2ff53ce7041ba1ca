"""Fields: forces are the exact negative gradient of the potentials; dense == pruned paths."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_multi.core import fields
from apf_multi.core.fields import Gains, field_force, forces, potential, potential_grid
from apf_multi.core.geometry import (
    Obstacles,
    box_polygon,
    grid_candidate_pairs,
    obstacle_clearance_matrix,
    robot_pairs,
)


def random_world(rng: np.random.Generator, n_robots: int, n_circles: int, n_polys: int):
    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(rng.uniform(0, 30, n_circles), rng.uniform(0, 30, n_circles),
                   rng.uniform(0.3, 2.0, n_circles), strict=True)]
    polys = []
    for _ in range(n_polys):
        if rng.random() < 0.5:
            polys.append(box_polygon(tuple(rng.uniform(0, 30, 2)), tuple(rng.uniform(0.5, 4, 2)),
                                     float(rng.uniform(0, np.pi))))
        else:  # a random convex polygon: sorted angles on an ellipse
            k = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            c = rng.uniform(0, 30, 2)
            polys.append(c + np.column_stack([rng.uniform(1, 3) * np.cos(ang),
                                              rng.uniform(1, 3) * np.sin(ang)]))
    obstacles = Obstacles.build(circles, polys)
    pos = rng.uniform(-2, 32, (n_robots, 2))
    goals = rng.uniform(0, 30, (n_robots, 2))
    radii = rng.uniform(0.2, 0.8, n_robots)
    return obstacles, pos, goals, radii


def numeric_gradient(pos, goals, radii, obstacles, gains, i, h=1e-6):
    grad = np.zeros(2)
    for axis in range(2):
        plus, minus = pos.copy(), pos.copy()
        plus[i, axis] += h
        minus[i, axis] -= h
        up = potential(plus, goals, radii, obstacles, gains)[i]
        um = potential(minus, goals, radii, obstacles, gains)[i]
        grad[axis] = (up - um) / (2 * h)
    return grad


def far_from_kinks(pos, radii, obstacles, gains, i, margin=0.05) -> bool:
    """Finite differences are meaningless across rho = rho0, rho = 0 and polygon corners'
    medial lines; keep points well inside smooth regions."""
    clear = obstacle_clearance_matrix(pos[i : i + 1], radii[i : i + 1], obstacles)[0]
    if np.any(np.abs(clear - gains.rho0_obstacle) < margin) or np.any(clear < 0.05):
        return False
    gaps = np.linalg.norm(pos - pos[i], axis=1) - radii - radii[i]
    gaps = np.delete(gaps, i)
    return not (np.any(np.abs(gaps - gains.rho0_robot) < margin) or np.any(gaps < 0.05))


def check_gradients(seed: int, n_robots: int, n_circles: int, n_polys: int) -> tuple[int, int]:
    """Compare forces with -grad U at every robot in a smooth region; return how many were
    checked and how many of those felt a repulsion."""
    rng = np.random.default_rng(seed)
    obstacles, pos, goals, radii = random_world(rng, n_robots, n_circles, n_polys)
    gains = Gains(k_att=float(rng.uniform(0.1, 2)), eta_obstacle=float(rng.uniform(1, 50)),
                  rho0_obstacle=float(rng.uniform(1, 6)), eta_robot=float(rng.uniform(1, 50)),
                  rho0_robot=float(rng.uniform(1, 6)))
    result = forces(pos, goals, radii, obstacles, gains)
    total = result.total
    checked = repelled = 0
    for i in range(n_robots):
        if not far_from_kinks(pos, radii, obstacles, gains, i):
            continue
        expected = -numeric_gradient(pos, goals, radii, obstacles, gains, i)
        scale = max(1.0, np.abs(expected).max())
        assert np.allclose(total[i], expected, atol=1e-4 * scale, rtol=1e-4), (i, total[i],
                                                                                expected)
        checked += 1
        repelled += bool(np.any(result.repulsive[i] != 0))
    return checked, repelled


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_robots=st.integers(1, 6),
       n_circles=st.integers(0, 5), n_polys=st.integers(0, 5))
def test_force_is_negative_gradient_of_potential(seed, n_robots, n_circles, n_polys):
    check_gradients(seed, n_robots, n_circles, n_polys)


def test_gradient_check_covers_repulsion():
    """The property test is not vacuous: most robots are checked, many inside influence."""
    counts = np.array([check_gradients(seed, 6, 5, 5) for seed in range(20)])
    checked, repelled = counts.sum(axis=0)
    assert checked >= 60 and repelled >= 30


def test_gradient_check_detects_a_wrong_sign():
    """The property test above can fail: flip the repulsion and it does."""
    rng = np.random.default_rng(3)
    obstacles = Obstacles.build([((0.0, 0.0), 1.0)])
    pos, goals, radii = np.array([[2.0, 0.5]]), np.array([[10.0, 0.0]]), np.array([0.5])
    gains = Gains(rho0_obstacle=3.0)
    good = forces(pos, goals, radii, obstacles, gains)
    wrong = good.attractive - good.repulsive
    expected = -numeric_gradient(pos, goals, radii, obstacles, gains, 0)
    assert np.allclose(good.total[0], expected, rtol=1e-5)
    assert not np.allclose(wrong[0], expected, rtol=1e-2)
    del rng


def test_repulsion_vanishes_beyond_influence_and_points_away():
    obstacles = Obstacles.build([((0.0, 0.0), 1.0)])
    gains = Gains(k_att=0.0, rho0_obstacle=2.0)
    radii = np.array([0.5])
    near = forces(np.array([[2.0, 0.0]]), np.zeros((1, 2)), radii, obstacles, gains).total
    far = forces(np.array([[3.6, 0.0]]), np.zeros((1, 2)), radii, obstacles, gains).total
    assert near[0, 0] > 0 and abs(near[0, 1]) < 1e-12
    assert np.all(far == 0)


def test_polygon_clearance_inside_is_negative():
    obstacles = Obstacles.build(polygons=[box_polygon((0, 0), (4, 2))])
    clear = obstacle_clearance_matrix(np.array([[0.0, 0.0], [0.0, 3.0]]), np.array([0.5, 0.5]),
                                      obstacles)
    assert clear[0, 0] == pytest.approx(-1.5)
    assert clear[1, 0] == pytest.approx(1.5)


@pytest.mark.parametrize("seed", range(5))
def test_dense_and_pruned_paths_agree(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    obstacles, pos, goals, radii = random_world(rng, 80, 10, 10)
    gains = Gains(rho0_obstacle=4.0, rho0_robot=4.0)
    monkeypatch.setattr(fields, "DENSE_ELEMENTS", 10**9)
    dense = field_force(pos, goals, radii, obstacles, gains)
    monkeypatch.setattr(fields, "DENSE_ELEMENTS", 0)
    monkeypatch.setattr(fields, "DENSE_ROBOT_LIMIT", 0)
    pruned = field_force(pos, goals, radii, obstacles, gains)
    assert np.allclose(dense, pruned, rtol=1e-9, atol=1e-9)


def test_one_row_equals_the_full_pass_bit_for_bit():
    """A planner asking for its own row gets exactly the headless runner's number."""
    rng = np.random.default_rng(11)
    obstacles, pos, goals, radii = random_world(rng, 5, 3, 3)
    gains = Gains(rho0_obstacle=6.0, rho0_robot=8.0)
    full = field_force(pos, goals, radii, obstacles, gains)
    for i in range(len(pos)):
        row = field_force(pos, goals[i : i + 1], radii, obstacles, gains, rows=np.array([i]))
        assert row[0] == full[i]


@pytest.mark.parametrize("seed", range(4))
def test_grid_neighbour_pairs_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 50, (300, 2))
    radii = np.full(300, 0.5)
    cutoff = 2.0
    pairs = robot_pairs(pos, radii, cutoff)
    got = set(zip(pairs.i.tolist(), pairs.j.tolist(), strict=True))
    i, j = np.triu_indices(300, k=1)
    gap = np.linalg.norm(pos[i] - pos[j], axis=1) - 1.0
    want = {(int(a), int(b)) for a, b in zip(i[gap <= cutoff], j[gap <= cutoff], strict=True)}
    assert {tuple(sorted(p)) for p in got} == want
    gi, gj = grid_candidate_pairs(pos, cutoff + 1.0)
    assert len(set(zip(gi.tolist(), gj.tolist(), strict=True))) == len(gi)  # no duplicates


def test_potential_grid_shape_and_minimum_at_goal():
    obstacles = Obstacles.build([((5.0, 5.0), 1.0)])
    xs, ys = np.linspace(0, 10, 41), np.linspace(0, 8, 33)
    u = potential_grid(xs, ys, np.array([2.0, 2.0]), 0.5, obstacles, Gains(rho0_obstacle=1.0))
    assert u.shape == (33, 41)
    iy, ix = np.unravel_index(np.argmin(u), u.shape)
    assert (xs[ix], ys[iy]) == (2.0, 2.0)


def test_obstacle_pairs_through_the_grid_equal_the_dense_pass(monkeypatch):
    """Many robots x obstacles find candidates on a grid of bounding circles; the pairs, in
    the same order, and their clearances and normals equal the dense pass's to the bit."""
    from apf_multi.core import geometry
    from apf_multi.core.geometry import Obstacles, box_polygon, obstacle_pairs

    rng = np.random.default_rng(3)
    for _ in range(8):
        n, m, side = int(rng.integers(100, 800)), int(rng.integers(20, 200)), 150.0
        pos, radii = rng.uniform(0, side, (n, 2)), rng.uniform(0.1, 1.0, n)
        circles = [((float(x), float(y)), float(r)) for x, y, r in
                   zip(*rng.uniform(0, side, (2, m // 2)), rng.uniform(0.2, 3, m // 2),
                       strict=True)]
        boxes = [box_polygon(tuple(rng.uniform(0, side, 2)), tuple(rng.uniform(0.5, 6, 2)),
                             float(rng.uniform(0, 3))) for _ in range(m - m // 2)]
        obstacles, cutoff = Obstacles.build(circles, boxes), float(rng.uniform(0.1, 8.0))
        assert n * m > geometry.GRID_PAIRS
        grid = obstacle_pairs(pos, radii, obstacles, cutoff)
        with monkeypatch.context() as patch:
            patch.setattr(geometry, "GRID_PAIRS", 10**12)
            dense = obstacle_pairs(pos, radii, obstacles, cutoff)
        assert len(dense.robot) > 0
        for name in ("robot", "obstacle", "clearance", "normal"):
            assert np.array_equal(getattr(grid, name), getattr(dense, name)), name


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


@pytest.mark.parametrize("seed", range(6))
def test_dense_clearance_gives_obstacle_pairs_and_the_dense_push_to_the_bit(seed):
    """One measured pass (what vortex_follow shares between its wall search and its wall
    forces) gives exactly what obstacle_pairs and the field's dense obstacle pass give,
    touching and overlapping discs included."""
    from apf_multi.core.fields import obstacle_pushes, pushes_of
    from apf_multi.core.geometry import as_complex, dense_clearance, obstacle_pairs

    rng = np.random.default_rng(seed)
    obstacles, pos, _, radii = random_world(rng, int(rng.integers(1, 30)), 4, 4)
    # some discs just touching an obstacle's bounding circle or surface: the cut-offs' edges
    near = dense_clearance(pos, radii, obstacles)
    radii = np.where(rng.random(len(pos)) < 0.3, radii + near.clearance.min(axis=1), radii)
    dense = dense_clearance(pos, radii, obstacles)
    for cutoff in (0.0, 0.5, 2.0, 6.0, np.inf):
        want, got = obstacle_pairs(pos, radii, obstacles, cutoff), dense.pairs(cutoff)
        for field in ("robot", "obstacle", "clearance", "normal"):
            assert _bits(getattr(got, field)) == _bits(getattr(want, field)), (cutoff, field)
    terms = ((1.0, 2.0), (0.7, 0.6))
    for rows in (np.arange(len(pos)), np.flatnonzero(rng.random(len(pos)) < 0.5)):
        want_push = obstacle_pushes(as_complex(pos[rows]), radii[rows], obstacles, terms)
        got_push = pushes_of(dense.take(rows).clearance, dense.take(rows).normal, terms)
        for a, b in zip(got_push, want_push, strict=True):
            assert _bits(a) == _bits(b)


def _padded_runs(rng: np.random.Generator, runs: int, n: int):
    """Worlds of ``runs`` runs whose obstacle counts differ (1 to PADDED_COUNT: circles and
    boxes, at least one box, so every run's capsules are 4 segments wide), robots among
    them and a few beyond every obstacle's reach."""
    from apf_multi.core.geometry import PADDED_COUNT

    worlds = []
    for count in rng.integers(1, PADDED_COUNT + 1, runs):
        boxes = int(rng.integers(1, count + 1))
        circles = [((float(x), float(y)), float(r)) for x, y, r in zip(
            *rng.uniform(0, 30, (2, count - boxes)), rng.uniform(0.3, 2.0, count - boxes),
            strict=True)]
        polys = [box_polygon(tuple(rng.uniform(0, 30, 2)), tuple(rng.uniform(0.5, 4, 2)),
                             float(rng.uniform(0, np.pi))) for _ in range(boxes)]
        pos = rng.uniform(-2, 32, (n, 2))
        pos[rng.random(n) < 0.2] += 100.0  # nothing within reach: a sum of zeros
        worlds.append((Obstacles.build(circles, polys), pos, rng.uniform(0, 30, (n, 2)),
                       rng.uniform(0.2, 0.8, n)))
    return worlds


@pytest.mark.parametrize("seed", range(8))
def test_a_padded_stack_gives_every_run_its_own_field_and_caps_to_the_bit(seed):
    """Runs whose obstacle counts differ share one dense pass over a padded stack (a
    strategy that drops obstacles, runs of different scenes): each run's force, the
    vortex share too, and its braking caps over the same stack are the ones it gets
    alone, to the bit. Broken once (the phantoms after the run's obstacles, where numpy's
    pairwise sum puts its last terms in other lanes): fails; once more (phantoms at 1e9 m,
    within the reach of a robot that brakes at 1e-10 m/s²): fails."""
    from apf_multi.core.fields import stack_gains
    from apf_multi.core.geometry import ObstacleStack
    from apf_multi.core.strategies import governor

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    worlds = _padded_runs(rng, 12, n)
    obstacles = [w[0] for w in worlds]
    pos, goals, radii = (np.stack([w[k] for w in worlds]) for k in (1, 2, 3))
    stack = ObstacleStack.padded(obstacles)
    assert len({o.count for o in obstacles}) > 1 and stack.padded_to is not None
    for vortex in (0.0, 0.4):
        gains = [Gains(k_att=float(rng.uniform(0.5, 2)), eta_obstacle=float(rng.uniform(10, 200)),
                       rho0_obstacle=float(rng.uniform(1, 8)), vortex=vortex)
                 for _ in worlds]
        together = field_force(pos, goals, radii, stack, stack_gains(gains))
        for j, world in enumerate(worlds):
            alone = field_force(pos[j], goals[j], radii[j], world[0], gains[j])
            assert _bits(together[j]) == _bits(alone), (j, world[0].count)
    pose = np.concatenate([pos, rng.uniform(-np.pi, np.pi, (*radii.shape, 1))], axis=-1)
    v, w = rng.uniform(0, 2, radii.shape), rng.uniform(-1, 1, radii.shape)
    a_max, margin = rng.uniform(0.5, 3, radii.shape), rng.uniform(0.0, 0.3, len(worlds))
    a_max[rng.random(radii.shape) < 0.2] = 1e-10  # a braking reach of ~1e10 m: no phantom in it
    active = rng.random(radii.shape) < 0.9
    capped = v.copy()
    governor.govern_runs(capped, pose, radii, a_max, stack, active, margin, w)
    for j, world in enumerate(worlds):
        alone = v[j].copy()
        governor.govern(alone, pose[j], radii[j], a_max[j], world[0], active[j],
                        float(margin[j]), w[j])
        assert _bits(capped[j]) == _bits(alone), j
    assert not np.array_equal(capped, v)  # some caps bind
    # a robot braking at 1e-10 m/s² heading for the phantoms' corner, its obstacles behind
    few, more = (Obstacles.build([((-5.0, float(k)), 1.0) for k in range(c)]) for c in (1, 5))
    pose = np.array([[[0.0, 0.0, np.pi / 4]]] * 2)
    capped = np.ones((2, 1))
    governor.govern_runs(capped, pose, np.full((2, 1), 0.3), np.full((2, 1), 1e-10),
                         ObstacleStack.padded([few, more]), np.ones((2, 1), dtype=bool),
                         np.full(2, 0.1), np.zeros((2, 1)))
    assert np.array_equal(capped, np.ones((2, 1)))  # as alone: nothing ahead


def test_a_stack_built_again_rewrites_only_the_runs_that_changed():
    """A batch planned again after some runs' obstacles changed reuses the earlier stack
    (copies, the changed rows written): the same arrays as a stack built afresh, the
    earlier stack untouched, and the earlier stack itself when nothing changed; a changed
    layout (another padded width) is built afresh. Broken once (the changed rows not
    written): fails."""
    from apf_multi.core.geometry import ObstacleStack, padded_width, restack

    rng = np.random.default_rng(3)
    obstacles = [w[0] for w in _padded_runs(rng, 6, 2)]
    first = restack(obstacles)
    before = [a.copy() for a in first.broadcast]
    assert restack(list(obstacles), (obstacles, first)) is first
    changed = list(obstacles)
    extra = ((float(rng.uniform(0, 30)), 1.0), 0.5)
    for j in (1, 4):
        base = obstacles[j]
        circles = [((float(c[0]), float(c[1])), float(r))
                   for c, r in zip(base.circle_centers, base.circle_radii, strict=True)]
        changed[j] = Obstacles.build([*circles, extra], base.polygons())
    assert padded_width([o.count for o in changed]) == first.padded_to  # reused, not rebuilt
    again = restack(changed, (obstacles, first))
    fresh = (ObstacleStack.padded(changed) if len({o.count for o in changed}) > 1
             else ObstacleStack.of(changed))
    assert again.padded_to == fresh.padded_to and again.count == fresh.count
    for a, b in zip((*again.broadcast, again.centroid, again.bound),
                    (*fresh.broadcast, fresh.centroid, fresh.bound), strict=True):
        assert _bits(a) == _bits(b)
    assert all(_bits(a) == _bits(b) for a, b in zip(first.broadcast, before, strict=True))
