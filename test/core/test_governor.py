"""The braking governor's robot part for large fleets (pairs from a grid) is exactly the
dense computation: same caps, bit for bit, whichever robots are under way; a batch is
governed as each run alone; reusing the field's pair searches changes nothing."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apf_multi.core.geometry import Obstacles
from apf_multi.core.strategies import governor


def _fleet(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 2.0  # dense enough that many pairs are within braking reach
    pose = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n),
                            rng.uniform(-np.pi, np.pi, n)])
    radii = rng.uniform(0.2, 0.6, n)
    v = rng.uniform(0.0, 2.0, n)
    v[rng.random(n) < 0.1] = 0.0
    w = rng.uniform(-2.0, 2.0, n)
    a_max = rng.uniform(0.5, 3.0, n)
    active = rng.random(n) < 0.9
    return pose, radii, v, w, a_max, active


@pytest.mark.parametrize("n,seed", [(65, 0), (150, 1), (400, 2), (1000, 3)])
def test_large_fleet_caps_equal_the_dense_block(monkeypatch: pytest.MonkeyPatch,
                                                n: int, seed: int) -> None:
    pose, radii, v, w, a_max, active = _fleet(n, seed)
    obstacles = Obstacles.build(circles=[((5.0, 5.0), 1.0)])
    sparse = v.copy()
    governor.govern(sparse, pose, radii, a_max, obstacles, active, 0.05, w)
    monkeypatch.setattr(governor, "DENSE_ROBOT_LIMIT", 10**9)
    dense = v.copy()
    governor.govern(dense, pose, radii, a_max, obstacles, active, 0.05, w)
    assert np.array_equal(sparse, dense)
    assert (dense < v).sum() > n // 10, "the case must have binding robot caps"


def _walls(rng: np.random.Generator, side: float) -> Obstacles:
    """Two circles and two boxes (capsules of equal shapes in every run: they stack)."""
    from apf_multi.core.geometry import box_polygon

    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(rng.uniform(0, side, 2), rng.uniform(0, side, 2), rng.uniform(0.3, 1.0, 2),
                   strict=True)]
    boxes = [box_polygon((float(x), float(y)), (float(a), float(b)), float(t)) for x, y, a, b, t
             in zip(rng.uniform(0, side, 2), rng.uniform(0, side, 2), rng.uniform(0.5, 3.0, 2),
                    rng.uniform(0.2, 1.0, 2), rng.uniform(-np.pi, np.pi, 2), strict=True)]
    return Obstacles.build(circles, boxes)


@pytest.mark.parametrize("n", [1, 2, 6])
def test_a_batch_of_runs_is_governed_as_each_run_alone(n: int) -> None:
    """govern_runs (one pass over a batch: dense pairs, those beyond each run's reach
    masked) caps every run's commands as govern does for the run alone, to the bit; each
    run has its own scale (margins, limits, obstacles). Broken once (the robots' room with
    the margin times 1 + 1e-15) it fails."""
    from apf_multi.core.geometry import ObstacleStack

    runs = 40
    rng = np.random.default_rng(n)
    states = []
    for b in range(runs):
        scale = float(rng.uniform(0.2, 3.0))
        pose, radii, v, w, a_max, active = _fleet(n, 100 * n + b)
        pose[:, :2] *= scale
        radii *= scale
        v *= scale
        a_max *= scale
        states.append((pose, radii, v, w, a_max, active, _walls(rng, 2.0 * scale * np.sqrt(n)),
                       0.05 * scale))
    pose, radii, v, w, a_max, active = (np.stack([s[k] for s in states]) for k in range(6))
    margin = np.array([s[7] for s in states])
    batched = v.copy()
    governor.govern_runs(batched, pose, radii, a_max, ObstacleStack.of([s[6] for s in states]),
                         active, margin, w)
    capped = 0
    for b, (p, r, vb, wb, ab, act, obstacles, m) in enumerate(states):
        alone = vb.copy()
        governor.govern(alone, p, r, ab, obstacles, act, m, wb)
        assert np.array_equal(alone, batched[b]), f"run {b}"
        capped += int((alone < vb).sum())
    assert capped > runs * n // 4, "the case must have binding caps"


def _clutter() -> Any:
    """``bench_core.clutter``, the benchmark's large-fleet scene (robots and boxes at
    random), imported from ``benchmarks/``."""
    benchmarks = str(Path(__file__).resolve().parents[2] / "benchmarks")
    sys.path.insert(0, benchmarks)
    try:
        from bench_core import clutter
    finally:
        sys.path.remove(benchmarks)
    return clutter


def _scene(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, Obstacles]:
    """Robots among circles and boxes, dense enough for many pairs at every cut-off, large
    enough that the field searches pairs (a grid) instead of one dense pass."""
    from apf_multi.core.geometry import box_polygon

    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 2.5
    xy = rng.uniform(0, side, (n, 2))
    radii = rng.uniform(0.2, 0.5, n)
    circles = [((float(x), float(y)), float(r)) for x, y, r in
               zip(*rng.uniform(0, side, (2, 40)), rng.uniform(0.2, 1.0, 40), strict=True)]
    centers, sizes = rng.uniform(0, side, (2, 40)), rng.uniform(0.3, 2.0, (2, 40))
    boxes = [box_polygon((float(x), float(y)), (float(a), float(b)), float(t))
             for x, y, a, b, t in zip(*centers, *sizes, rng.uniform(-np.pi, np.pi, 40),
                                      strict=True)]
    return xy, radii, Obstacles.build(circles, boxes)


def _as_set(*columns: np.ndarray) -> set[tuple[float, ...]]:
    return set(zip(*(c.tolist() if c.ndim == 1 else map(tuple, c.tolist()) for c in columns),
                   strict=True))


def _robot_pairs(pairs: object, cutoff: float) -> dict[tuple[int, int], tuple[float, ...]]:
    """Robot pairs by ``(lower, higher)`` index, whichever way round a grid found them
    (the normal then from the higher to the lower), leaving out those within rounding of
    the cut-off: a grid's way round changes a gap's last bit, and such a pair is beyond
    any cap that can bind (:func:`governor.robot_cutoff`)."""
    i, j, gap, normal = (getattr(pairs, name) for name in ("i", "j", "gap", "normal"))
    flip = i > j
    normal = np.where(flip[:, None], -normal, normal)
    return {(int(a), int(b)): (g, *n) for a, b, g, n in
            zip(np.where(flip, j, i), np.where(flip, i, j), gap.tolist(), normal.tolist(),
                strict=True) if abs(g - cutoff) > 1e-9}


def _same_robot_pairs(got: object, own: object, cutoff: float) -> None:
    mine, theirs = _robot_pairs(got, cutoff), _robot_pairs(own, cutoff)
    assert mine.keys() == theirs.keys()
    assert np.allclose([mine[k] for k in theirs], [theirs[k] for k in theirs], rtol=0,
                       atol=1e-12)


def _same_obstacle_pairs(got: object, own: object) -> None:
    assert _as_set(*(getattr(got, k) for k in ("robot", "obstacle", "clearance", "normal"))
                   ) == _as_set(*(getattr(own, k) for k in ("robot", "obstacle", "clearance",
                                                             "normal")))


@pytest.mark.parametrize("n,seed", [(80, 4), (300, 5)])
def test_a_shared_search_gives_the_pairs_a_search_of_its_own_gives(n: int, seed: int) -> None:
    """After the field's search at its cut-off (``share``), ``*_pairs_within`` at a smaller
    cut-off gives the very pairs a search of their own gives (as a set: the governor takes
    a minimum), every value to the bit, for any robots of the obstacle part; at a larger
    cut-off, other radii, other obstacles, or positions changed in place since, it
    searches afresh. Some pairs sit exactly at the smaller cut-off, so the obstacle
    filters' "at most" is checked (a robot pair's gap may differ in its last bit with the
    way round a grid found it: those within rounding of the cut-off are left out of the
    comparison). Broken once each (the cut-off check of the shared search dropped; "at
    most" made "below"; the robots' rows ignored; the robot filter dropped; the radii, the
    obstacles or the positions' copy not checked): fails."""
    from apf_multi.core import geometry

    xy, radii, obstacles = _scene(n, seed)
    rows = np.flatnonzero(np.random.default_rng(seed).random(n) < 0.7)
    for small, large in [(0.4, 1.5), (1.0, 1.0)]:
        rp = geometry.robot_pairs(xy, radii, large, share=True)
        op = geometry.obstacle_pairs(xy, radii, obstacles, large, share=True)
        at_r = float(np.sort(rp.gap)[len(rp.gap) // 3])  # a cut-off some pairs sit on
        at_o = float(np.sort(op.clearance)[len(op.clearance) // 3])
        for cut_r, cut_o in [(small, small), (at_r, at_o)]:
            own_r = geometry.robot_pairs(xy, radii, cut_r)
            assert len(own_r.i) > 10
            _same_robot_pairs(geometry.robot_pairs_within(xy, radii, cut_r), own_r, cut_r)
            own_o = geometry.obstacle_pairs(xy[rows], radii[rows], obstacles, cut_o)
            assert len(own_o.robot) > 10
            _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, radii, obstacles, cut_o,
                                                                rows), own_o)
        # a larger cut-off than the shared search's: searched afresh
        wider = geometry.robot_pairs_within(xy, radii, large + 1.0)
        assert len(wider.i) == len(geometry.robot_pairs(xy, radii, large + 1.0).i) > len(rp.i)
        # other radii, other obstacles: searched afresh
        bigger = radii * 1.5
        _same_robot_pairs(geometry.robot_pairs_within(xy, bigger, small),
                          geometry.robot_pairs(xy, bigger, small), small)
        _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, bigger, obstacles, small, rows),
                             geometry.obstacle_pairs(xy[rows], bigger[rows], obstacles, small))
        _, _, others = _scene(n, seed + 100)
        _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, radii, others, small, rows),
                             geometry.obstacle_pairs(xy[rows], radii[rows], others, small))
    # positions changed in place since the shared search: searched afresh
    moved = xy.copy()
    geometry.robot_pairs(moved, radii, 1.5, share=True)
    geometry.obstacle_pairs(moved, radii, obstacles, 1.5, share=True)
    moved[::2] += 0.3
    _same_robot_pairs(geometry.robot_pairs_within(moved, radii, 0.4),
                      geometry.robot_pairs(moved, radii, 0.4), 0.4)
    _same_obstacle_pairs(geometry.obstacle_pairs_within(moved, radii, obstacles, 0.4, rows),
                         geometry.obstacle_pairs(moved[rows], radii[rows], obstacles, 0.4))


def test_a_large_governed_run_is_the_same_with_the_searches_shared(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The braking governor reuses the field's pair searches (same positions, cut-offs
    within the field's): a governed run of 150 robots among 80 obstacles gives the same
    trajectory, to the bit, as with every search its own; the shared searches served with
    pairs, and the governor capped robots. Broken once each (a shared robot search giving
    no pairs; the obstacle part's rows ignored): fails."""
    from apf_multi.core import geometry
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import parse_scenario

    scenario = parse_scenario(_clutter()(150, 80, seed=3, step=0.05, duration=300 * 0.05))
    served: dict[str, int] = {"robots": 0, "obstacles": 0}
    capped = [0]
    shared, govern = geometry._shared, governor.govern

    def spy(kind: str, *args: object) -> object:
        found = shared(kind, *args)  # type: ignore[arg-type]
        if found is not None and len(getattr(found, "i", getattr(found, "robot", ()))):
            served[kind] += 1
        return found

    def counting(v: np.ndarray, *args: object, **kwargs: object) -> None:
        before = v.copy()
        govern(v, *args, **kwargs)  # type: ignore[arg-type]
        capped[0] += int(np.count_nonzero(v < before))

    monkeypatch.setattr(geometry, "_shared", spy)
    monkeypatch.setattr(governor, "govern", counting)
    with_shared = run(scenario, stop_when_arrived=False)
    assert served["robots"] >= 100 and served["obstacles"] >= 100, served
    assert capped[0] >= 300, capped
    monkeypatch.setattr(geometry, "_shared", lambda *args: None)
    alone = run(scenario, stop_when_arrived=False)
    assert np.array_equal(with_shared.trace.pose, alone.trace.pose)
    assert np.array_equal(with_shared.trace.v, alone.trace.v)


def test_a_dense_field_pass_gives_the_pairs_a_search_of_its_own_gives() -> None:
    """A small fleet's field measures every (robot, obstacle) pair in one dense pass and
    keeps it (:func:`geometry.share_dense`); ``obstacle_pairs_within`` at the same positions
    then gives, for any rows and cut-offs (some pairs sitting on one), the very pairs of a
    search of their own, every value to the bit, served from that pass; positions changed
    in place since, other radii or other obstacles: searched afresh. Broken once each (the
    rows ignored; the field's radii not copied; the served pairs emptied): fails."""
    from apf_multi.core import geometry
    from apf_multi.core.fields import DENSE_ELEMENTS, Gains, forces

    rng = np.random.default_rng(11)
    xy, radii, obstacles = _scene(12, 6)
    assert len(xy) * obstacles.elements <= DENSE_ELEMENTS  # the field's dense pass
    rows = np.flatnonzero(rng.random(len(xy)) < 0.6)
    forces(xy, xy + 1.0, radii, obstacles, Gains())
    kept = geometry._SHARED[("obstacles", xy.tobytes())]
    assert isinstance(kept.found, geometry.DenseSurface)
    every = geometry.obstacle_pairs(xy, radii, obstacles, np.inf)
    at = float(np.sort(every.clearance)[len(every.clearance) // 4])  # a cut-off pairs sit on
    for cut in (0.5, 2.0, at):
        own = geometry.obstacle_pairs(xy[rows], radii[rows], obstacles, cut)
        assert len(own.robot) > 3
        assert geometry._SHARED[("obstacles", xy.tobytes())] is kept  # the field's pass
        _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, radii, obstacles, cut, rows),
                             own)
    _, _, others = _scene(12, 106)
    _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, radii * 1.5, obstacles, 2.0, rows),
                         geometry.obstacle_pairs(xy[rows], radii[rows] * 1.5, obstacles, 2.0))
    _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, radii, others, 2.0, rows),
                         geometry.obstacle_pairs(xy[rows], radii[rows], others, 2.0))
    moved, grown = xy.copy(), radii.copy()
    forces(moved, moved + 1.0, grown, obstacles, Gains())
    moved[::2] += 0.3
    _same_obstacle_pairs(geometry.obstacle_pairs_within(moved, radii, obstacles, 2.0, rows),
                         geometry.obstacle_pairs(moved[rows], radii[rows], obstacles, 2.0))
    forces(xy, xy + 1.0, grown, obstacles, Gains())
    grown[::2] *= 1.5  # the radii written in place after the field's pass
    _same_obstacle_pairs(geometry.obstacle_pairs_within(xy, grown, obstacles, 2.0, rows),
                         geometry.obstacle_pairs(xy[rows], grown[rows], obstacles, 2.0))


def test_a_small_governed_run_is_the_same_with_the_field_pass_shared(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A room of the scale-free families (four robots, one dense field pass a step) gives
    the same trajectory, to the bit, with the governor's obstacle pairs served from the
    field's pass and with every search its own; the pass served, and the governor capped
    robots by obstacles below what the robot part alone allows. Broken once (the served
    pairs emptied): fails."""
    from apf_multi.core import geometry
    from apf_multi.core.families import generate
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import parse_scenario

    scenario = parse_scenario(generate("room", seed=1, strategy="none"))
    served, capped = [0], [0]
    shared, govern = geometry._shared, governor.govern

    def spy(kind: str, *args: object) -> object:
        found = shared(kind, *args)  # type: ignore[arg-type]
        if isinstance(found, geometry.DenseSurface):
            served[0] += 1
        return found

    def counting(v: np.ndarray, pose: np.ndarray, radii: np.ndarray, a_max: np.ndarray,
                 obstacles: Obstacles, *args: object, **kwargs: object) -> None:
        free = v.copy()  # the caps of the robot part alone
        govern(free, pose, radii, a_max, Obstacles.build([], []), *args,  # type: ignore[arg-type]
               **kwargs)
        govern(v, pose, radii, a_max, obstacles, *args, **kwargs)  # type: ignore[arg-type]
        capped[0] += int(np.count_nonzero(v < free))

    monkeypatch.setattr(geometry, "_shared", spy)
    monkeypatch.setattr(governor, "govern", counting)
    with_shared = run(scenario)
    assert served[0] >= 300, served
    assert capped[0] >= 10, capped
    monkeypatch.setattr(geometry, "_shared", lambda *args: None)
    alone = run(scenario)
    assert np.array_equal(with_shared.trace.pose, alone.trace.pose)
    assert np.array_equal(with_shared.trace.v, alone.trace.v)


def test_a_batch_of_large_fleets_finds_each_runs_field_search(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """In a batch of large fleets each run's field searches, then each run's governor asks:
    with the latest searches kept (:data:`geometry.SHARED_SEARCHES`), every governor
    search of the three runs is served by its own run's field search (the last one alone
    kept served a third of them), and the trajectories are those of every search its own,
    to the bit. Broken once (one search kept): fails."""
    from apf_multi.core import geometry
    from apf_multi.core.runner import run_batch
    from apf_multi.core.scenario import parse_scenario

    scenarios = [parse_scenario(_clutter()(90, 60, seed=seed, step=0.05, duration=40 * 0.05))
                 for seed in (1, 2, 3)]
    asked: dict[str, int] = {"robots": 0, "obstacles": 0}
    served: dict[str, int] = {"robots": 0, "obstacles": 0}
    shared = geometry._shared

    def spy(kind: str, *args: object) -> object:
        found = shared(kind, *args)  # type: ignore[arg-type]
        asked[kind] += 1
        served[kind] += found is not None
        return found

    monkeypatch.setattr(geometry, "_shared", spy)
    with_shared = run_batch(scenarios, stop_when_arrived=False)
    for kind in asked:
        assert asked[kind] >= 3 * 40 and served[kind] == asked[kind], (asked, served)
    monkeypatch.setattr(geometry, "_shared", lambda *args: None)
    alone = run_batch(scenarios, stop_when_arrived=False)
    for mine, theirs in zip(with_shared, alone, strict=True):
        assert np.array_equal(mine.trace.pose, theirs.trace.pose)
        assert np.array_equal(mine.trace.v, theirs.trace.v)


def test_a_batch_governor_takes_the_fields_dense_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch of runs whose obstacles stack: each step's governor pass over the group
    takes the clearances of the field's dense pass at the same positions
    (``geometry.shared_dense``) instead of measuring them again, and every run's
    trajectory is the same, to the bit, as with the governor measuring its own. Broken
    once each (the served normals negated; the served clearances 5 cm larger): fails."""
    from apf_multi.core.runner import run_batch
    from apf_multi.sweep.chunks import _scenario

    scenarios = [_scenario("room", None, seed, "paper") for seed in range(6)]
    served = [0]
    shared = governor.shared_dense

    def spy(*args: object) -> object:
        found = shared(*args)  # type: ignore[arg-type]
        served[0] += found is not None
        return found

    monkeypatch.setattr(governor, "shared_dense", spy)
    with_shared = run_batch(scenarios, stop_on_deadlock=10.0)
    assert served[0] >= 100, served
    monkeypatch.setattr(governor, "shared_dense", lambda *args: None)
    alone = run_batch(scenarios, stop_on_deadlock=10.0)
    for mine, theirs in zip(with_shared, alone, strict=True):
        assert np.array_equal(mine.trace.pose, theirs.trace.pose)
        assert np.array_equal(mine.trace.v, theirs.trace.v)


def test_shared_searches_are_kept_safely_from_many_threads() -> None:
    """Planners in one process may run the field from executor threads: searches kept
    from eight threads at once never break the keeping (an eviction walked the dict while
    another thread added to it: RuntimeError), and the latest kept stay within
    :data:`geometry.SHARED_SEARCHES`. Broken once (no lock): fails."""
    import threading

    from apf_multi.core import geometry

    errors: list[BaseException] = []
    start = threading.Barrier(8)

    def keep(worker: int) -> None:
        start.wait()
        try:
            for k in range(3000):
                points = np.array([[worker, k]], dtype=float)
                geometry._share("obstacles", geometry._Search(
                    points, np.ones(1), 1.0, None, geometry.DenseSurface(np.zeros((1, 0)),
                                                                          np.zeros((1, 0)))))
        except BaseException as exc:  # noqa: BLE001 - what the test looks for
            errors.append(exc)

    threads = [threading.Thread(target=keep, args=(w,)) for w in range(8)]
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(switch)
    assert not errors, errors[:3]
    assert len(geometry._SHARED) <= geometry.SHARED_SEARCHES
