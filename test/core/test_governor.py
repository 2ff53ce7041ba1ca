"""The braking governor's robot part for large fleets (pairs from a grid) is exactly the
dense computation: same caps, bit for bit, whichever robots are under way."""

from __future__ import annotations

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
